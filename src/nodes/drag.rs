//! `drag`: the drag between particles and grid (eq 8); its reaction goes to the grid.

use super::param::chain_ports;
use super::{Cx, LIVE, Value};
use crate::graph::{GraphError, Node, NodeSpec};
use crate::sim::coupling::DragParams;

pub const KIND: &str = "drag";

params! {
    pub struct Params {
        kd: f32 = f(3.2, 0.0, 1e4, "1/m", LIVE, "drag coefficient k_d (Table 2)"),
    }
}

pub fn spec() -> NodeSpec {
    let (inputs, outputs) = chain_ports("particles to couple", "the coupled particles");
    NodeSpec {
        kind: KIND,
        category: "coupling",
        description: "Drag between particles and grid (eq 8); the reaction goes to the grid cell holding the particle.",
        inputs,
        outputs,
        params: Params::specs(),
    }
}

/// [`super::NodeKind::retune`]: the drag coefficient.
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, _: usize) {
    s.coupling.drag = Some(Params::read(n).drag());
}

impl Params {
    fn drag(&self) -> DragParams {
        DragParams { kd: self.kd }
    }
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let mut chain = cx.required_chain(n)?;
    // drag acts on the particles of the sph node; after a converter or a second drag
    // it would stand out of the paper's order
    if chain.drag.is_some() || chain.convert.is_some() {
        return Err(cx.misplaced(&n.id));
    }
    chain.drag = Some(p.drag());
    chain.ids.push(n.id.clone());
    Ok(Value::Particles(chain))
}
