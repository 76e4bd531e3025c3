//! `merge`: the output density, grid smoke plus the fast particles' splat (§3.4 step 4).

use super::param::{input, output};
use super::{Cx, Density, LIVE, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};

pub const KIND: &str = "merge";

params! {
    pub struct Params {
        include_particles: bool = b(true, LIVE, "add the smoke of particles not yet converted"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "output",
        description: "Output density: grid smoke plus the fast particles' smoke splat (§3.4 step 4).",
        inputs: vec![input("grid", PortType::Grid, true, false, "the grid")],
        outputs: vec![output("density", PortType::Density, "merged density")],
        params: Params::specs(),
    }
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    Ok(Value::Density(Density {
        include_particles: p.include_particles,
    }))
}
