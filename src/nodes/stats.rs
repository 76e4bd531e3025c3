//! `stats`: per-frame figures as JSON lines.

use super::param::input;
use super::{Cx, Output, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};

pub const KIND: &str = "stats";

params! {
    pub struct Params {
        file: String = text("stats.jsonl", "file name under the output folder"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "output",
        description: "Per-frame figures (particles, smoke, energy, momentum, divergence, solver) as JSON lines.",
        inputs: vec![input("grid", PortType::Grid, true, false, "the grid")],
        outputs: vec![],
        params: Params::specs(),
    }
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    Ok(Value::Output(Output::Stats(Params::read(n).file)))
}
