//! `divergence_source`: Feldman et al. 2003's artificial divergence inside a shape, the
//! paper's grid-only baseline for the Arch.

use super::param::source_ports;
use super::{Cx, LIVE, RESET, Source, Value};
use crate::graph::{GraphError, Node, NodeSpec};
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

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    Ok(Value::Source(Source::Divergence(DivergenceSource {
        shape: cx.required_shape(n, "shape")?,
        divergence: p.divergence,
        start: p.start,
        end: p.end,
    })))
}
