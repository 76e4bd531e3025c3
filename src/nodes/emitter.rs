//! `emitter`: SPH particles born each particle substep and/or in one burst, from a moving
//! shape (§3.4 step 1).

use super::param::{BIG, input, output};
use super::{Choice, Cx, LIVE, RESET, TRACK, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::emitter::{EmitShape, EmitterParams};
use glam::Vec3;

pub const KIND: &str = "emitter";

choice! {
    /// Where particles are born around the emitter's position.
    pub enum ShapeKind { Point = "point", Disc = "disc", Sphere = "sphere", Box = "box", MeshSurface = "mesh_surface", MeshVolume = "mesh_volume" }
}

params! {
    pub struct Params {
        shape: ShapeKind = choice(ShapeKind::Disc, RESET, "where particles are born around the position; mesh_surface / mesh_volume: on or in the mesh wired into `mesh` (surface particles leave along its normal)"),
        radius: f32 = f(0.01, 0.0, 10.0, "m", LIVE, "radius of the disc or sphere shape"),
        half_extent: Vec3 = v3([0.01, 0.01, 0.01], 0.0, 10.0, "m", LIVE, "half size of the box shape"),
        position: Vec3 = v3([0.5, 0.1, 0.5], -BIG, BIG, "m", TRACK, "position at time 0; key it for a path (evaluated at every particle substep); with `follow`, in the followed shape's frame"),
        velocity: Vec3 = v3([0.0, 0.0, 0.0], -BIG, BIG, "m/s", RESET, "emitter velocity (a moving source such as a rising rocket)"),
        acceleration: Vec3 = v3([0.0, 0.0, 0.0], -BIG, BIG, "m/s²", RESET, "emitter acceleration"),
        direction: Vec3 = v3([0.0, 1.0, 0.0], -1.0, 1.0, "", LIVE, "emission direction (normalised)"),
        speed: f32 = f(3.5, 0.0, 1000.0, "m/s", RESET, "initial particle speed relative to the emitter; sets the substep count"),
        spread: f32 = f(5.0, 0.0, 180.0, "deg", LIVE, "half-angle of the emission cone"),
        rate: i64 = i(40, 0, 100_000, "1/substep", LIVE, "particles emitted per particle substep"),
        burst: i64 = i(0, 0, 10_000_000, "", RESET, "particles emitted once at the start frame"),
        temperature: f32 = f(10.0, -1e4, 1e5, "K", LIVE, "particle temperature above ambient"),
        start_frame: i64 = i(1, 1, 1_000_000, "frame", RESET, "first frame of emission (frame 1 is the first step)"),
        end_frame: i64 = i(-1, -1, 1_000_000, "frame", RESET, "last frame of emission (-1 = forever)"),
        seed: i64 = i(1, 0, i64::MAX, "", RESET, "random seed of the emission pattern"),
        ambient: f32 = f(1.0, 0.0, 1.0, "", RESET, "rest density of the particles' pressure (eq 7) as a fraction of their density at birth: 1 = the gas leaves at ambient pressure (an exhaust pushes only where it is compressed further), 0 = compressed gas that expands (a burst explodes)"),
        fuel: f32 = f(0.0, 0.0, 1e3, "per mass", LIVE, "fuel each particle carries, per unit of its mass (like the converter's alpha for smoke); it burns with a combustion node on the grid"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "particles",
        description: "Emits SPH particles every particle substep and/or in one burst, from a moving shape.",
        inputs: vec![
            input(
                "follow",
                PortType::Obstacles,
                false,
                false,
                "a moving shape (a transform) the emitter moves and turns with: a rocket's nozzle on its body",
            ),
            input(
                "mesh",
                PortType::Obstacles,
                false,
                false,
                "the mesh node to emit from (shape mesh_surface or mesh_volume)",
            ),
        ],
        outputs: vec![output(
            "particles",
            PortType::Particles,
            "newly emitted particles",
        )],
        params: Params::specs(),
    }
}

impl Params {
    pub fn emitter(&self) -> EmitterParams {
        let shape = match self.shape {
            ShapeKind::Point => EmitShape::Point,
            ShapeKind::Disc => EmitShape::Disc {
                radius: self.radius,
            },
            ShapeKind::Sphere => EmitShape::Sphere {
                radius: self.radius,
            },
            ShapeKind::Box => EmitShape::Box {
                half: self.half_extent,
            },
            // the mesh comes from the `mesh` input (`compile`)
            ShapeKind::MeshSurface | ShapeKind::MeshVolume => EmitShape::Point,
        };
        EmitterParams {
            shape,
            position: self.position,
            velocity: self.velocity,
            acceleration: self.acceleration,
            direction: self.direction,
            speed: self.speed,
            spread_deg: self.spread,
            rate: self.rate as u32,
            burst: self.burst as u32,
            temperature: self.temperature,
            start_frame: self.start_frame,
            end_frame: self.end_frame,
            seed: self.seed as u64,
            ambient: self.ambient,
            fuel: self.fuel,
            path: None,
            parent: None,
        }
    }
}

/// [`super::NodeKind::retune`]: emitter `index` rebuilt from the parameters, keeping what
/// `compile` added from the inputs (the mesh, the keyed path, the followed motion).
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, index: usize) {
    let e = &mut s.emitters[index];
    let mut new = Params::read(n).emitter();
    if matches!(e.shape, EmitShape::Mesh { .. }) {
        new.shape = std::mem::replace(&mut e.shape, EmitShape::Point);
    }
    new.path = e.path.take();
    new.parent = e.parent.take();
    *e = new;
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let mut e = p.emitter();
    let wants_mesh = matches!(p.shape, ShapeKind::MeshSurface | ShapeKind::MeshVolume);
    match (cx.shape(n, "mesh")?, wants_mesh) {
        (Some(s), true) => {
            let Some(mesh) = s.mesh().filter(|_| s.motion().is_none()) else {
                return Err(cx.structure(
                    &n.id,
                    "the emitter's `mesh` input is not a mesh node",
                    "wire a mesh node's output into `mesh` (to move it, wire a transform into `follow`)",
                ));
            };
            e.shape = EmitShape::Mesh {
                mesh: mesh.clone(),
                volume: p.shape == ShapeKind::MeshVolume,
            };
        }
        (None, true) => {
            return Err(cx
                .structure(
                    &n.id,
                    format!("shape {} needs a mesh", p.shape.name()),
                    "wire a mesh node's output into the emitter's `mesh` input",
                )
                .param("shape"));
        }
        (Some(_), false) => {
            return Err(cx
                .structure(
                    &n.id,
                    "a mesh is wired into `mesh` but the shape is not mesh_surface or mesh_volume",
                    "set shape to \"mesh_surface\" or \"mesh_volume\", or remove the link",
                )
                .param("shape"));
        }
        (None, false) => {}
    }
    if n.curve("position").is_some() {
        e.path = Some(cx.track(n, "position"));
    }
    if let Some(shape) = cx.shape(n, "follow")? {
        let Some(motion) = shape.motion() else {
            return Err(cx.structure(
                &n.id,
                "the emitter follows a shape that does not move",
                "wire the output of a transform node into `follow`",
            ));
        };
        e.parent = Some(motion.clone());
    }
    Ok(Value::Emitter(e))
}
