//! gasfx: a node-graph FX tool for gas at low and high speeds, after Gao, Li, Hu and
//! Barsky, "Simulating Gaseous Fluids with Low and High Speeds" (Pacific Graphics 2009).

// Load and compile errors carry file, position, node, parameter and a hint: they are
// large, and they are the cold path, so boxing them would only add noise.
#![allow(clippy::result_large_err)]

pub mod bench;
pub mod checkpoint;
pub mod compile;
pub mod edit;
pub mod export;
pub mod farm;
pub mod fidelity;
pub mod flipbook;
pub mod graph;
#[cfg(feature = "gui")]
pub mod gui;
pub mod hugepages;
pub mod live;
pub mod nodes;
pub mod render;
pub mod render_cache;
pub mod runtime;
pub mod schedule;
pub mod sim;
pub mod tracks;
pub mod volume;
pub mod wedge;
