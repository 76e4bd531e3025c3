//! `sph`: the variable-radius SPH of the fast gas (§3.1, eqs 3–7), fed by emitters.

use super::param::{input, output};
use super::{Cx, LIVE, ParticleChain, RESET, SubstepRule, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::sph::SphParams;

pub const KIND: &str = "sph";

params! {
    pub struct Params {
        r0: f32 = f(0.015, 1e-5, 10.0, "m", RESET, "initial kernel radius r_0 (Table 2)"),
        kr: f32 = f(1.0, 0.1, 10.0, "", RESET, "radius scale k_r of eq 6"),
        max_radius_factor: f32 = f(2.0, 1.0, 10.0, "", RESET, "cap on the radius as a multiple of r_0"),
        kp: f32 = f(1.0, 0.0, 1e6, "", LIVE, "pressure constant k_p of eq 7"),
        rho0: f32 = f(0.0, 0.0, 1e12, "mass/m³", LIVE, "reference density ρ_0 of eq 7, added to each particle's ambient share of its birth density (the emitter's `ambient`)"),
        viscosity: f32 = f(80.0, 0.0, 1e6, "", LIVE, "viscosity μ of eq 5 (Table 2's ν)"),
        mass: f32 = f(1.0, 1e-9, 1e9, "mass unit", RESET, "particle mass m (the paper's unit)"),
        substep_cells: f32 = f(5.0, 0.1, 100.0, "cells", RESET, "substeps are chosen so the fastest emitted particle moves at most this many cells per substep"),
        min_substeps: i64 = i(3, 1, 100, "", RESET, "fewest particle substeps per grid step (paper: 3)"),
        max_substeps: i64 = i(10, 1, 100, "", RESET, "most particle substeps per grid step (paper: 10)"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "particles",
        description: "Variable-radius SPH for the fast gas (paper §3.1, eqs 3–7).",
        inputs: vec![
            input(
                "particles",
                PortType::Particles,
                true,
                true,
                "emitters feeding the particle system",
            ),
            input(
                "obstacles",
                PortType::Obstacles,
                false,
                false,
                "solids the particles bounce off",
            ),
        ],
        outputs: vec![output(
            "particles",
            PortType::Particles,
            "the simulated particles",
        )],
        params: Params::specs(),
    }
}

/// The SPH parameters of an `sph` node with every parameter at its default.
pub fn defaults() -> SphParams {
    Params::read(&Node::new(KIND, KIND).expect("a registered kind")).sph()
}

impl Params {
    pub fn sph(&self) -> SphParams {
        SphParams {
            r0: self.r0,
            kr: self.kr,
            max_radius_factor: self.max_radius_factor,
            kp: self.kp,
            rho0: self.rho0,
            viscosity: self.viscosity,
            mass: self.mass,
        }
    }
}

/// [`super::NodeKind::retune`]: the SPH parameters.
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, _: usize) {
    s.sph = Some(Params::read(n).sph());
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let obstacles = cx.shape(n, "obstacles")?;
    let mut emitters = Vec::new();
    let mut emitter_ids = Vec::new();
    for (id, v) in cx.inputs(n, "particles")? {
        match v {
            Value::Emitter(e) => {
                emitter_ids.push(id);
                emitters.push(e);
            }
            _ => {
                let kind = cx.graph.node(&id).map_or("?", |u| u.kind.as_str());
                return Err(cx.structure(
                    &id,
                    format!("`sph.particles` must come from emitters, not `{kind}`"),
                    "connect emitter nodes to the SPH node",
                ));
            }
        }
    }
    Ok(Value::Particles(ParticleChain {
        sph: p.sph(),
        substeps: SubstepRule {
            cells_per_substep: p.substep_cells,
            min: p.min_substeps as usize,
            max: p.max_substeps.max(p.min_substeps) as usize,
        },
        obstacles,
        emitters,
        emitter_ids,
        drag: None,
        convert: None,
        cell_mass: 1.0,
        ids: vec![n.id.clone()],
    }))
}
