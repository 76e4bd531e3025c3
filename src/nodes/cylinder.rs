//! `cylinder`: a capped cylinder shape.

use super::param::{BIG, shape_output};
use super::{Cx, RESET, Value};
use crate::graph::{GraphError, Node, NodeSpec};
use crate::sim::shapes::Shape;
use glam::Vec3;

pub const KIND: &str = "cylinder";

params! {
    pub struct Params {
        center: Vec3 = v3([0.5, 0.5, 0.5], -BIG, BIG, "m", RESET, "centre"),
        axis: Vec3 = v3([0.0, 1.0, 0.0], -1.0, 1.0, "", RESET, "axis direction (normalised)"),
        radius: f32 = f(0.05, 0.0, BIG, "m", RESET, "radius"),
        half_height: f32 = f(0.1, 0.0, BIG, "m", RESET, "half length along the axis"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "shapes",
        description: "A capped cylinder.",
        inputs: vec![],
        outputs: shape_output(),
        params: Params::specs(),
    }
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    Ok(Value::Shape(Shape::Cylinder {
        center: p.center,
        axis: p.axis,
        radius: p.radius,
        half_height: p.half_height,
    }))
}
