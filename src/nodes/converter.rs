//! `converter`: slow particles become grid velocity, smoke, temperature and effective
//! pressure (eqs 11–15).

use super::param::chain_ports;
use super::{Cx, LIVE, Value};
use crate::graph::{GraphError, Node, NodeSpec};
use crate::sim::coupling::{ConvertParams, SpeedCriterion};

pub const KIND: &str = "converter";

choice! {
    /// Which speed the threshold is held against (`SpeedCriterion`).
    pub enum Speed { Relative = "relative", Absolute = "absolute" }
}

params! {
    pub struct Params {
        threshold: f32 = f(5.0, 0.0, 1e3, "dx/Δt", LIVE, "particles slower than threshold·dx/Δt_grid are converted"),
        speed: Speed = choice(Speed::Relative, LIVE, "the speed held against the threshold: `relative`, through the grid gas around the particle |v − ū|; `absolute`, over the ground |v| (files before version 5)"),
        rt: f32 = f(0.015, 1e-5, 10.0, "m", LIVE, "transfer radius r_t (Table 2)"),
        alpha: f32 = f(0.6, 0.0, 1e6, "1/mass", LIVE, "smoke per unit mass α (eq 14)"),
        beta: f32 = f(0.2, 0.0, 1e6, "m²/s² per mass", LIVE, "effective pressure per unit mass β (eq 13)"),
        cell_mass: f32 = f(1.0, 1e-9, 1e9, "mass unit", LIVE, "constant cell fluid mass m_g (eqs 12, 15)"),
        min_age: f32 = f(1.0 / 30.0, 0.0, 100.0, "s", LIVE, "particles younger than this are not converted"),
    }
}

pub fn spec() -> NodeSpec {
    let (inputs, outputs) = chain_ports("particles to convert", "the particles still fast");
    NodeSpec {
        kind: KIND,
        category: "coupling",
        description: "Converts slow particles into grid velocity, smoke, temperature and effective pressure (eqs 11–15).",
        inputs,
        outputs,
        params: Params::specs(),
    }
}

impl Params {
    fn convert(&self) -> ConvertParams {
        ConvertParams {
            threshold: self.threshold,
            criterion: match self.speed {
                Speed::Relative => SpeedCriterion::Relative,
                Speed::Absolute => SpeedCriterion::Absolute,
            },
            rt: self.rt,
            alpha: self.alpha,
            beta: self.beta,
            min_age: self.min_age,
        }
    }
}

/// [`super::NodeKind::retune`]: the conversion and the cell mass.
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, _: usize) {
    let p = Params::read(n);
    s.coupling.convert = Some(p.convert());
    s.coupling.cell_mass = p.cell_mass;
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let mut chain = cx.required_chain(n)?;
    if chain.convert.is_some() {
        return Err(cx.misplaced(&n.id));
    }
    chain.convert = Some(p.convert());
    chain.cell_mass = p.cell_mass;
    chain.ids.push(n.id.clone());
    Ok(Value::Particles(chain))
}
