//! Keyed live parameters compiled once into tracks the solver evaluates in time.
//!
//! Compiling a graph records where each node's part of the simulation setup lives (its
//! slot: `GridPart::slots`). A node whose live parameters are keyed becomes a track: the
//! node with its curves and its slot. At the start of every grid step and particle
//! substep the solver asks for the setup at that moment's (fractional) frame; each track
//! evaluates its node's curves there and writes the parameters into its slot through its
//! kind's `retune`, the function its `compile` builds that part with. Nothing is
//! recompiled and nothing can fail: keyed values are clamped to their ranges when they
//! are evaluated, and the structure (shapes, meshes, paths, the substep count) is the
//! compiled one. The outputs' keyed parameters (a camera, an exposure) are evaluated once
//! a frame instead (`Executor::step`).

use crate::graph::{Graph, Node};
use crate::nodes::{Retune, find_kind};
use crate::sim::SimulationSetup;

/// The keyed simulation nodes of a compiled graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracks {
    keyed: Vec<Keyed>,
}

#[derive(Debug, Clone, PartialEq)]
struct Keyed {
    /// The node as the graph holds it: constants and curves.
    node: Node,
    /// Its place among its kind's entries of the setup.
    index: usize,
}

/// The kind's retune, where it has live simulation parameters.
fn retune(n: &Node) -> Option<Retune> {
    find_kind(&n.kind).and_then(|k| k.retune)
}

/// Whether `n` has keyed live parameters that only the outputs read (a camera, a render,
/// a merge's particles switch): evaluated once a frame, not by the solver.
pub fn keys_outputs(n: &Node) -> bool {
    n.keys_live() && retune(n).is_none()
}

impl Tracks {
    /// The tracks of the nodes in `slots` (a compiled setup's) whose live parameters are
    /// keyed in `g`; None where there are none.
    pub fn new(g: &Graph, slots: &[(String, usize)]) -> Option<Self> {
        let keyed: Vec<Keyed> = slots
            .iter()
            .filter_map(|(id, index)| {
                let n = g.node(id)?;
                (n.keys_live() && retune(n).is_some()).then(|| Keyed {
                    node: n.clone(),
                    index: *index,
                })
            })
            .collect();
        (!keyed.is_empty()).then_some(Self { keyed })
    }

    /// Sets every keyed parameter in `setup` to its value at `frame`.
    pub fn apply(&self, frame: f64, setup: &mut SimulationSetup) {
        for k in &self.keyed {
            let retune = retune(&k.node).expect("a track's kind retunes");
            retune(&k.node.at_frame(frame), setup, k.index);
        }
    }

    /// The ids of the nodes it sets.
    pub fn nodes(&self) -> impl Iterator<Item = &str> {
        self.keyed.iter().map(|k| k.node.id.as_str())
    }
}
