//! `camera`: where the render looks from and how its lens and shutter photograph the
//! gas (position, target and field of view keyable; depth of field; motion blur).

use super::param::{BIG, output};
use super::{Cx, LIVE, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use glam::Vec3;

pub const KIND: &str = "camera";

params! {
    pub struct Params {
        position: Vec3 = v3([0.5, 0.5, 2.0], -BIG, BIG, "m", LIVE, "eye position (keyable: a camera move)"),
        target: Vec3 = v3([0.5, 0.5, 0.5], -BIG, BIG, "m", LIVE, "point looked at (keyable)"),
        fov: f32 = f(40.0, 1.0, 170.0, "deg", LIVE, "vertical field of view (keyable: a zoom)"),
        aperture: f32 = f(0.0, 0.0, 10.0, "m", LIVE, "depth of field: the lens's radius (0: a pinhole, everything sharp); blur needs several samples a pixel (render.samples)"),
        focus_distance: f32 = f(0.0, 0.0, BIG, "m", LIVE, "distance to the plane in focus (0: the target's)"),
        shutter: f32 = f(0.0, 0.0, 2.0, "frames", LIVE, "motion blur: how long the shutter is open, centred on the frame (0: off; 0.5: a 180-degree shutter); each ray sees the gas carried by its velocity to its moment, as Cycles blurs a VDB by its vel grid; smooth with several samples a pixel"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "output",
        description: "The camera a render node takes: position, target and field of view (keyable), a thin lens for depth of field, and a shutter for motion blur from the gas's velocity.",
        inputs: vec![],
        outputs: vec![output("camera", PortType::Camera, "the camera")],
        params: Params::specs(),
    }
}

/// What a camera node gives its render node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    pub target: Vec3,
    pub fov: f32,
    pub aperture: f32,
    pub focus_distance: f32,
    pub shutter: f32,
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    Ok(Value::Camera(Camera {
        position: p.position,
        target: p.target,
        fov: p.fov,
        aperture: p.aperture,
        focus_distance: p.focus_distance,
        shutter: p.shutter,
    }))
}
