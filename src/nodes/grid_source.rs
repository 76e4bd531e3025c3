//! `grid_source`: smoke, temperature, fuel and/or velocity injected into the cells of a shape.

use super::param::{BIG, source_ports};
use super::{Cx, LIVE, RESET, Source, Value};
use crate::graph::{GraphError, Node, NodeSpec};
use crate::sim::shapes::Shape;
use crate::sim::world::GridSource;
use glam::Vec3;

pub const KIND: &str = "grid_source";

params! {
    pub struct Params {
        smoke_rate: f32 = f(1.0, 0.0, 1e6, "1/s", LIVE, "smoke density added per second"),
        temperature: f32 = f(0.0, 0.0, 1e5, "K", LIVE, "temperature the cells are raised to"),
        fuel_rate: f32 = f(0.0, 0.0, 1e6, "1/s", LIVE, "fuel density added per second (burns with a combustion node)"),
        velocity: Vec3 = v3([0.0, 0.0, 0.0], -BIG, BIG, "m/s", LIVE, "velocity imposed inside (zero: none)"),
        start: f32 = f(0.0, 0.0, 1e6, "s", RESET, "when the source switches on"),
        end: f32 = f(-1.0, -1.0, 1e6, "s", RESET, "when it switches off (-1: never)"),
    }
}

pub fn spec() -> NodeSpec {
    let (inputs, outputs) = source_ports();
    NodeSpec {
        kind: KIND,
        category: "grid",
        description: "Injects smoke, temperature, fuel and/or velocity into the grid cells inside a shape.",
        inputs,
        outputs,
        params: Params::specs(),
    }
}

impl Params {
    fn source(&self, shape: Shape) -> GridSource {
        GridSource {
            shape,
            smoke_rate: self.smoke_rate,
            temperature: self.temperature,
            fuel_rate: self.fuel_rate,
            velocity: self.velocity,
            start: self.start,
            end: self.end,
        }
    }
}

/// [`super::NodeKind::retune`]: source `index`, in the shape it was compiled with.
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, index: usize) {
    let old = &mut s.sources[index];
    let shape = std::mem::replace(&mut old.shape, Shape::Union(Vec::new()));
    *old = Params::read(n).source(shape);
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let shape = cx.required_shape(n, "shape")?;
    Ok(Value::Source(Source::Injection(
        Params::read(n).source(shape),
    )))
}
