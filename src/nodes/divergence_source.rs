//! `divergence_source`: Feldman et al. 2003's artificial divergence inside a shape, the
//! paper's grid-only baseline for the Arch.

use super::param::source_ports;
use super::{Cx, LIVE, RESET, Source, Value};
use crate::graph::{GraphError, Node, NodeSpec};
use crate::sim::shapes::Shape;
use crate::sim::world::DivergenceSource;

pub const KIND: &str = "divergence_source";

params! {
    pub struct Params {
        divergence: f32 = f(10.0, -1e6, 1e6, "1/s", LIVE, "target ∇·u inside the shape"),
        start: f32 = f(0.0, 0.0, 1e6, "s", RESET, "when the source switches on"),
        end: f32 = f(0.5, -1.0, 1e6, "s", RESET, "when it switches off (-1: never)"),
    }
}

pub fn spec() -> NodeSpec {
    let (inputs, outputs) = source_ports();
    NodeSpec {
        kind: KIND,
        category: "grid",
        description: "Artificial divergence inside a shape (Feldman et al. 2003), the paper's grid-only baseline.",
        inputs,
        outputs,
        params: Params::specs(),
    }
}

impl Params {
    fn source(&self, shape: Shape) -> DivergenceSource {
        DivergenceSource {
            shape,
            divergence: self.divergence,
            start: self.start,
            end: self.end,
        }
    }
}

/// [`super::NodeKind::retune`]: divergence source `index`, in the shape it was compiled
/// with.
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, index: usize) {
    let old = &mut s.divergence_sources[index];
    let shape = std::mem::replace(&mut old.shape, Shape::Union(Vec::new()));
    *old = Params::read(n).source(shape);
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let shape = cx.required_shape(n, "shape")?;
    Ok(Value::Source(Source::Divergence(
        Params::read(n).source(shape),
    )))
}
