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

use crate::graph::Node;
use crate::sim::SimulationSetup;

/// Sets a node's live parameters, as the node holds them (evaluated at a frame), into the
/// part of the setup the node compiled into, the same way its `compile` does. `index` is
/// the node's place among its kind's entries (the emitter's in `emitters`, the force's in
/// `forces`, 0 for one of a kind). Each node kind with live simulation parameters has one
/// (`nodes::NodeKind::retune`).
pub type Retune = fn(&Node, &mut SimulationSetup, usize);

/// The keyed simulation nodes of a compiled graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracks {
    keyed: Vec<Keyed>,
}

/// One keyed node: the node as the graph holds it (constants and curves), its place
/// among its kind's entries of the setup, and its kind's retune.
#[derive(Debug, Clone)]
pub struct Keyed {
    pub node: Node,
    pub index: usize,
    pub retune: Retune,
}

/// (The retune follows from the node's kind.)
impl PartialEq for Keyed {
    fn eq(&self, other: &Self) -> bool {
        self.node == other.node && self.index == other.index
    }
}

impl Tracks {
    /// Tracks of `keyed` (compile builds them from `GridPart::slots`); None if empty.
    pub fn new(keyed: Vec<Keyed>) -> Option<Self> {
        (!keyed.is_empty()).then_some(Self { keyed })
    }

    /// Sets every keyed parameter in `setup` to its value at `frame`.
    pub fn apply(&self, frame: f64, setup: &mut SimulationSetup) {
        for k in &self.keyed {
            (k.retune)(&k.node.at_frame(frame), setup, k.index);
        }
    }

    /// The ids of the nodes it sets.
    pub fn nodes(&self) -> impl Iterator<Item = &str> {
        self.keyed.iter().map(|k| k.node.id.as_str())
    }
}
