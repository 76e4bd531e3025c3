//! `transform`: moves a shape rigidly over time (keyed translation and rotation about a
//! pivot, plus a constant velocity and acceleration): a moving obstacle. The grid gives
//! the faces of its cells the solid's velocity, particles are pushed out along its moving
//! surface, and emitters can follow it (their `follow` input).

use super::param::{BIG, input, shape_output};
use super::{Cx, RESET, TRACK, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::motion::Motion;
use crate::sim::shapes::Shape;
use glam::Vec3;

pub const KIND: &str = "transform";

params! {
    pub struct Params {
        translate: Vec3 = v3([0.0, 0.0, 0.0], -BIG, BIG, "m", TRACK, "offset of the shape; key it to move the shape along a path"),
        rotate: Vec3 = v3([0.0, 0.0, 0.0], -1e5, 1e5, "deg", TRACK, "Euler angles about the pivot, applied X then Y then Z; key it to turn the shape"),
        pivot: Vec3 = v3([0.5, 0.5, 0.5], -BIG, BIG, "m", RESET, "the point the rotation turns about (it moves with the translation)"),
        velocity: Vec3 = v3([0.0, 0.0, 0.0], -BIG, BIG, "m/s", RESET, "constant velocity added to the translation"),
        acceleration: Vec3 = v3([0.0, 0.0, 0.0], -BIG, BIG, "m/s²", RESET, "constant acceleration added to the translation (a rocket lifting off)"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "shapes",
        description: "Moves a shape over time: keyed translation and rotation about a pivot, plus a velocity and acceleration. A moving obstacle pushes the gas and the particles it meets; emitters can follow it.",
        inputs: vec![input(
            "shape",
            PortType::Obstacles,
            true,
            false,
            "the shape to move",
        )],
        outputs: shape_output(),
        params: Params::specs(),
    }
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let shape = cx.required_shape(n, "shape")?;
    let motion = Motion {
        translation: cx.track(n, "translate"),
        rotation: cx.track(n, "rotate"),
        pivot: p.pivot,
        velocity: p.velocity,
        acceleration: p.acceleration,
        frame_time: cx.frame_time(),
    };
    Ok(Value::Shape(Shape::Transform {
        shape: Box::new(shape),
        motion,
    }))
}
