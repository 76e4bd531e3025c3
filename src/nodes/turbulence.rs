//! `turbulence`: a swirling, divergence-free noise force on the grid's air.

use super::param::output;
use super::{Cx, LIVE, RESET, Source, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::forces::{Force, Turbulence};

pub const KIND: &str = "turbulence";

params! {
    pub struct Params {
        amplitude: f32 = f(1.0, 0.0, 1e4, "m/s²", LIVE, "root-mean-square acceleration of the noise"),
        scale: f32 = f(0.2, 1e-4, 1e4, "m", LIVE, "size of the swirls (wavelength); keep it several cells wide"),
        period: f32 = f(1.0, 1e-3, 1e4, "s", LIVE, "time over which the swirl pattern changes"),
        modes: i64 = i(16, 1, 256, "", LIVE, "number of random Fourier modes (more: less regular, slower)"),
        seed: i64 = i(1, 0, i64::MAX, "", LIVE, "random seed of the pattern"),
        start: f32 = f(0.0, 0.0, 1e6, "s", RESET, "when the turbulence starts"),
        end: f32 = f(-1.0, -1.0, 1e6, "s", RESET, "when it stops (-1: never)"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "grid",
        description: "Turbulence: a smooth, divergence-free random acceleration (random Fourier modes) that breaks plumes and smoke into swirls.",
        inputs: vec![],
        outputs: vec![output(
            "sources",
            PortType::Sources,
            "the turbulence, for the grid's sources",
        )],
        params: Params::specs(),
    }
}

impl Params {
    fn force(&self) -> Force {
        Force::Turbulence(Turbulence {
            amplitude: self.amplitude,
            scale: self.scale,
            period: self.period,
            modes: self.modes as u32,
            seed: self.seed as u64,
            start: self.start,
            end: self.end,
        })
    }
}

/// [`super::NodeKind::retune`]: force `index`.
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, index: usize) {
    s.forces[index] = Params::read(n).force();
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    Ok(Value::Source(Source::Force(Params::read(n).force())))
}
