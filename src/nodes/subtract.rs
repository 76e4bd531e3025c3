//! `subtract`: a shape with another carved out of it.

use super::param::{input, shape_output};
use super::{Cx, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::shapes::Shape;

pub const KIND: &str = "subtract";

params! {
    pub struct Params {}
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "shapes",
        description: "A shape with another carved out of it (e.g. a channel in the ground).",
        inputs: vec![
            input(
                "base",
                PortType::Obstacles,
                true,
                false,
                "the shape to carve",
            ),
            input("cut", PortType::Obstacles, true, false, "the part removed"),
        ],
        outputs: shape_output(),
        params: Params::specs(),
    }
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let base = cx.required_shape(n, "base")?;
    let cut = cx.required_shape(n, "cut")?;
    Ok(Value::Shape(Shape::Subtract {
        base: Box::new(base),
        cut: Box::new(cut),
    }))
}
