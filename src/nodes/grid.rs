//! `grid`: the incompressible MAC grid of the slow gas (§3.2), and the root of the
//! schedule: its inputs bring the particle chain, the solids and the sources.

use super::param::{BIG, input, output};
use super::{Cx, GridPart, LIVE, ParticleChain, RESET, Source, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::advect::Scheme;
use crate::sim::coupling::CouplingParams;
use crate::sim::grid::{Boundary, GridParams};
use crate::sim::pressure::SolveParams;
use crate::sim::window::Sparse;
use crate::sim::world::substeps_for_speed;
use crate::sim::{Dims, SimulationSetup};
use glam::Vec3;

pub const KIND: &str = "grid";

choice! {
    /// What a side of the domain does.
    pub enum Side { Open = "open", Closed = "closed" }
}

choice! {
    pub enum Advection { MacCormack = "maccormack", SemiLagrangian = "semi_lagrangian" }
}

params! {
    pub struct Params {
        resolution: [i64; 3] = int3([64, 64, 64], 4, 1024, "cells", RESET, "cells along x, y, z"),
        dx: f32 = f(0.0156, 1e-5, 100.0, "m", RESET, "cell size (Table 2)"),
        origin: Vec3 = v3([0.0, 0.0, 0.0], -BIG, BIG, "m", RESET, "world position of the domain's minimum corner"),
        dt: f32 = f(1.0 / 30.0, 1e-5, 1.0, "s", RESET, "grid time step (the paper: one animation frame)"),
        steps_per_frame: i64 = i(1, 1, 64, "", RESET, "grid steps per animation frame (3 with dt = 1/90 for 30 frames per second)"),
        buoyancy_smoke: f32 = f(0.0, -1e3, 1e3, "m/s² per density", LIVE, "downward pull of smoke"),
        buoyancy_temperature: f32 = f(0.02, -1e3, 1e3, "m/s²/K", LIVE, "upward push of temperature"),
        vorticity: f32 = f(0.05, 0.0, 100.0, "", LIVE, "vorticity confinement ε (Table 2's τ, as we read it)"),
        temperature_diffusion: f32 = f(0.0, 0.0, 10.0, "m²/s", LIVE, "k_T of eq 10"),
        smoke_dissipation: f32 = f(0.0, 0.0, 100.0, "1/s", LIVE, "exponential smoke decay"),
        cooling: f32 = f(0.0, 0.0, 100.0, "1/s", LIVE, "exponential cooling toward ambient"),
        advection: Advection = choice(Advection::MacCormack, LIVE, "advection scheme"),
        pressure_tolerance: f32 = f(SolveParams::DEFAULT_TOLERANCE, 1e-12, 1.0, "", LIVE, "relative residual at which the pressure solve stops"),
        pressure_max_iterations: i64 = i(SolveParams::DEFAULT_MAX_ITERATIONS as i64, 1, 100_000, "", LIVE, "cap on pressure iterations"),
        boundary_x_min: Side = choice(Side::Open, RESET, "the −x side"),
        boundary_x_max: Side = choice(Side::Open, RESET, "the +x side"),
        boundary_y_min: Side = choice(Side::Closed, RESET, "the −y side (the ground)"),
        boundary_y_max: Side = choice(Side::Open, RESET, "the +y side"),
        boundary_z_min: Side = choice(Side::Open, RESET, "the −z side"),
        boundary_z_max: Side = choice(Side::Open, RESET, "the +z side"),
        sparse: bool = b(false, RESET, "simulate only the part of the box that holds gas: a window of 8³ tiles that follows the gas, particles, sources and emitters; the box may then be far larger (up to 1024³) and costs what the window holds; outside it the air moves on a coarse grid over the box (sparse_far_field) or, without that, is still at ambient pressure"),
        sparse_tolerance: f32 = f(Sparse::DEFAULT_TOLERANCE, 1e-9, 0.1, "", RESET, "with sparse: a cell holds gas where a channel exceeds this fraction of its maximum"),
        sparse_padding: i64 = i(crate::sim::window::PADDING as i64, 1, 256, "cells", RESET, "with sparse: still air kept around what is simulated (beyond a margin of a tile, or what the air crosses in a step; at least a sixteenth of the extent wanted along the axis as it grows); more keeps the window's open sides farther from the gas, closer to the dense result, for more cells"),
        sparse_far_field: bool = b(true, RESET, "with sparse: the air outside the window moves on a coarse grid over the whole box (it keeps its motion, feels the walls and the wind, and its momentum counts in the stats); off, the window's sides open onto still air at ambient pressure, as before format 7"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "grid",
        description: "Incompressible MAC grid for the slow gas (§3.2): forces, MacCormack advection, diffusion, MGPCG projection.",
        inputs: vec![
            input(
                "particles",
                PortType::Particles,
                false,
                false,
                "coupled particles (drag reaction and conversion)",
            ),
            input(
                "obstacles",
                PortType::Obstacles,
                false,
                false,
                "solid cells",
            ),
            input(
                "sources",
                PortType::Sources,
                false,
                true,
                "grid sources, divergence sources and force fields",
            ),
        ],
        outputs: vec![output(
            "grid",
            PortType::Grid,
            "the grid state after the step",
        )],
        params: Params::specs(),
    }
}

fn side(s: Side) -> Boundary {
    match s {
        Side::Open => Boundary::Open,
        Side::Closed => Boundary::Closed,
    }
}

impl Params {
    /// Grid parameters with the resolution multiplied by `scale` and the domain kept (dx
    /// grows as the resolution shrinks).
    pub fn grid_params(&self, scale: f32) -> GridParams {
        let res = self.resolution;
        let scaled = res.map(|r| ((r as f32 * scale).round() as usize).max(4));
        let dx = self.dx * res[0] as f32 / scaled[0] as f32;
        let mut p = GridParams::new(Dims::new(scaled[0], scaled[1], scaled[2]), dx);
        p.deposit = (self.dx / dx).powi(3);
        p.origin = self.origin;
        p.dt = self.dt;
        self.set_live(&mut p);
        p.boundary = [
            side(self.boundary_x_min),
            side(self.boundary_x_max),
            side(self.boundary_y_min),
            side(self.boundary_y_max),
            side(self.boundary_z_min),
            side(self.boundary_z_max),
        ];
        p.sparse = self.sparse.then_some(Sparse {
            tolerance: self.sparse_tolerance,
            padding: self.sparse_padding as usize,
            far_field: self.sparse_far_field,
        });
        p
    }

    /// The live parameters (forces, dissipation, advection, the pressure solve) into `p`.
    fn set_live(&self, p: &mut GridParams) {
        p.buoyancy_smoke = self.buoyancy_smoke;
        p.buoyancy_temperature = self.buoyancy_temperature;
        p.vorticity = self.vorticity;
        p.temperature_diffusion = self.temperature_diffusion;
        p.smoke_dissipation = self.smoke_dissipation;
        p.cooling = self.cooling;
        p.advection = match self.advection {
            Advection::MacCormack => Scheme::MacCormack,
            Advection::SemiLagrangian => Scheme::SemiLagrangian,
        };
        p.pressure = SolveParams {
            tolerance: self.pressure_tolerance as f64,
            max_iterations: self.pressure_max_iterations as usize,
        };
    }
}

/// [`super::NodeKind::retune`]: the live parameters into the setup's grid.
pub fn retune(n: &Node, s: &mut SimulationSetup, _: usize) {
    Params::read(n).set_live(&mut s.grid);
}

/// Particle substeps a grid step for the chain's fastest emitter: its particles' speed
/// plus the emitter's own motion (its velocity, its keyed path and the shape it follows).
fn substeps(c: &ParticleChain, gp: &GridParams, frame_time: f32) -> usize {
    let fastest = c
        .emitters
        .iter()
        .map(|e| {
            let path = e
                .path
                .as_ref()
                .map_or(0.0, |t| t.max_rate() / frame_time.max(1e-9));
            let parent = e.parent.as_ref().map_or(0.0, |m| m.max_speed());
            e.speed + e.velocity.length() + path + parent
        })
        .fold(0.0f32, f32::max);
    substeps_for_speed(
        fastest,
        gp.dt,
        gp.dx,
        c.substeps.cells_per_substep,
        c.substeps.min,
        c.substeps.max,
    )
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let mut gp = p.grid_params(cx.scale);
    let obstacles = cx.shape(n, "obstacles")?;

    let mut sources = Vec::new();
    let mut divergence_sources = Vec::new();
    let mut forces = Vec::new();
    let mut slots = vec![(n.id.clone(), 0)];
    for (id, v) in cx.inputs(n, "sources")? {
        match v {
            Value::Source(Source::Injection(s)) => {
                slots.push((id, sources.len()));
                sources.push(s);
            }
            Value::Source(Source::Divergence(s)) => {
                slots.push((id, divergence_sources.len()));
                divergence_sources.push(s);
            }
            Value::Source(Source::Force(f)) => {
                slots.push((id, forces.len()));
                forces.push(f);
            }
            Value::Source(Source::Combustion(c)) => {
                slots.push((id.clone(), 0));
                if gp.combustion.is_some() {
                    return Err(cx.structure(
                        &id,
                        format!("`{}.sources` has two combustion nodes", n.id),
                        "keep one combustion node per grid (its parameters apply to all fuel)",
                    ));
                }
                gp.combustion = Some(c);
            }
            other => {
                return Err(cx.structure(
                    &id,
                    format!(
                        "`{}.sources` takes grid sources, not {}",
                        n.id,
                        other.what()
                    ),
                    "connect grid_source, divergence_source, force (wind, turbulence) or combustion nodes",
                ));
            }
        }
    }

    let chain = cx.chain(n, "particles")?;
    let substeps = chain
        .as_ref()
        .map_or(1, |c| substeps(c, &gp, cx.frame_time()));
    let (sph, coupling, emitters, particle_obstacles, ids, emitter_ids) = match chain {
        Some(c) => (
            Some(c.sph),
            CouplingParams {
                drag: c.drag,
                convert: c.convert,
                cell_mass: c.cell_mass,
            },
            c.emitters,
            c.obstacles,
            c.ids.into_iter().rev().collect(),
            c.emitter_ids,
        ),
        None => (
            None,
            CouplingParams {
                drag: None,
                convert: None,
                cell_mass: 1.0,
            },
            Vec::new(),
            None,
            Vec::new(),
            Vec::new(),
        ),
    };
    Ok(Value::Grid(Box::new(GridPart {
        setup: SimulationSetup {
            grid: gp,
            sph,
            coupling,
            emitters,
            substeps,
            grid_steps_per_frame: p.steps_per_frame as usize,
            obstacles,
            particle_obstacles,
            sources,
            divergence_sources,
            forces,
        },
        slots: slots
            .into_iter()
            .chain(ids.iter().map(|id| (id.clone(), 0)))
            .chain(emitter_ids.iter().cloned().zip(0..))
            .collect(),
        chain: ids,
        emitters: emitter_ids,
    })))
}
