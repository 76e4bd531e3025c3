//! `union`: the union of several shapes.

use super::param::{input, shape_output};
use super::{Cx, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::shapes::Shape;

pub const KIND: &str = "union";

params! {
    pub struct Params {}
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "shapes",
        description: "The union of several shapes.",
        inputs: vec![input(
            "shapes",
            PortType::Obstacles,
            true,
            true,
            "shapes to join",
        )],
        outputs: shape_output(),
        params: Params::specs(),
    }
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let parts = cx
        .inputs(n, "shapes")?
        .into_iter()
        .map(|w| cx.as_shape(w))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Value::Shape(Shape::Union(parts)))
}
