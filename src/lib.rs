//! gasfx: a node-graph FX tool for gas at low and high speeds, after Gao, Li, Hu and
//! Barsky, "Simulating Gaseous Fluids with Low and High Speeds" (Pacific Graphics 2009).

pub mod compile;
pub mod export;
pub mod graph;
pub mod render;
pub mod runtime;
pub mod sim;
