//! The physics of Gao et al. 2009: MAC grid, SPH particles, their coupling, and the
//! per-frame step that ties them together. Knows nothing of graphs, files or GUI.

pub mod advect;
pub mod channels;
pub mod coupling;
pub mod emitter;
pub mod error;
pub mod field;
pub mod forces;
pub mod grid;
pub mod kernels;
pub mod memory;
pub mod motion;
pub mod pressure;
pub mod report;
pub mod setup;
pub mod shapes;
pub mod simd;
pub mod sph;
pub mod stages;
pub mod tiles;
pub mod window;
pub mod world;

pub use error::SimError;

/// Whether a source or force field that acts while start ≤ t < end (seconds; end < 0:
/// forever) is on at time `t`.
pub fn active(t: f32, start: f32, end: f32) -> bool {
    t >= start && (end < 0.0 || t < end)
}
pub use field::Dims;
pub use grid::{Boundary, GridParams, GridState};
pub use world::{FrameReport, Simulation, SimulationSetup};
