//! `sphere`: a sphere shape.

use super::param::{BIG, shape_output};
use super::{Cx, RESET, Value};
use crate::graph::{GraphError, Node, NodeSpec};
use crate::sim::shapes::Shape;
use glam::Vec3;

pub const KIND: &str = "sphere";

params! {
    pub struct Params {
        center: Vec3 = v3([0.5, 0.5, 0.5], -BIG, BIG, "m", RESET, "centre"),
        radius: f32 = f(0.1, 0.0, BIG, "m", RESET, "radius"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "shapes",
        description: "A sphere.",
        inputs: vec![],
        outputs: shape_output(),
        params: Params::specs(),
    }
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    Ok(Value::Shape(Shape::Sphere {
        center: p.center,
        radius: p.radius,
    }))
}
