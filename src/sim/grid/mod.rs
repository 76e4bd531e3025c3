//! The low-speed gas: an incompressible, inviscid MAC grid (Fedkiw, Stam and Jensen 2001)
//! with smoke and temperature, the grid half of Gao et al. 2009 §3.2. State, parameters and
//! the solver's scratch memory are separate types.
//!
//! `params.rs` (what the grid is), `state.rs` (what evolves on it), `merged.rs` (the
//! frame's output fields), `solids.rs` (moving solids), `solver.rs` (the step in order
//! and the projection), `sources.rs` (burning, reaction drag, buoyancy, vorticity
//! confinement), `transport.rs` (advection, diffusion, decay), `budget.rs` (the gas budget that
//! keeps advection next to a moving solid conservative), `faces.rs` (face-row
//! loops and masks).

mod budget;
mod faces;
mod far;
mod merged;
mod params;
mod solids;
mod solver;
mod sources;
mod state;
mod transport;

#[cfg(test)]
mod tests;

// the stages' shared helpers, for every file of the grid
use faces::*;
use solver::{face_room, fit};
use transport::*;

pub use far::FarField;
pub use merged::Merged;
pub use params::{Boundary, Combustion, GridParams, Sparse};
pub use solids::SolidMove;
pub use solver::{GridSolver, GridStepReport};
pub use state::{GridState, solid_mask};
