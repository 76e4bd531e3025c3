//! `box`: an oriented box shape.

use super::param::{BIG, shape_output};
use super::{Cx, RESET, Value};
use crate::graph::{GraphError, Node, NodeSpec};
use crate::sim::shapes::Shape;
use glam::Vec3;

pub const KIND: &str = "box";

params! {
    pub struct Params {
        center: Vec3 = v3([0.5, 0.5, 0.5], -BIG, BIG, "m", RESET, "centre"),
        half_extent: Vec3 = v3([0.1, 0.1, 0.1], 0.0, BIG, "m", RESET, "half size along each local axis"),
        rotation: Vec3 = v3([0.0, 0.0, 0.0], -360.0, 360.0, "deg", RESET, "Euler angles, applied X then Y then Z"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "shapes",
        description: "An oriented box.",
        inputs: vec![],
        outputs: shape_output(),
        params: Params::specs(),
    }
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    Ok(Value::Shape(Shape::Box {
        center: p.center,
        half: p.half_extent,
        rotation_deg: p.rotation,
    }))
}
