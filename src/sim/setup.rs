//! What a simulation is built from (`SimulationSetup`: the grid, the particle chain,
//! sources, obstacles, force fields, coupling), which the graph compiles into.

use super::coupling::CouplingParams;
use super::forces::Force;
use super::grid::GridParams;
use super::shapes::Shape;
use super::sph::SphParams;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Injection of smoke, temperature or velocity into the cells inside a shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridSource {
    pub shape: Shape,
    /// Smoke density added per second.
    pub smoke_rate: f32,
    /// Temperature (K above ambient) the cells are raised to (never lowered).
    pub temperature: f32,
    /// Fuel density added per second (where the grid burns).
    pub fuel_rate: f32,
    /// Velocity imposed on the faces inside the shape, m/s (zero = leave as is).
    pub velocity: Vec3,
    /// Active while start ≤ t < end (seconds); end < 0 = forever.
    pub start: f32,
    pub end: f32,
}

/// Feldman et al. 2003 artificial divergence inside a shape (the paper's grid-only
/// baseline for the Arch).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DivergenceSource {
    pub shape: Shape,
    /// Target ∇·u in the cells inside, 1/s.
    pub divergence: f32,
    pub start: f32,
    pub end: f32,
}

/// Everything needed to build a simulation: what the graph compiler produces.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationSetup {
    pub grid: GridParams,
    pub sph: Option<SphParams>,
    pub coupling: CouplingParams,
    pub emitters: Vec<super::emitter::EmitterParams>,
    /// Particle substeps per grid step (K).
    pub substeps: usize,
    /// Grid steps per animation frame (1 in the paper's hybrid runs; 3 for Fig 3c's
    /// grid-only Δt = 1/90 at 30 frames per second).
    pub grid_steps_per_frame: usize,
    /// Solids of the grid.
    pub obstacles: Option<Shape>,
    /// Solids the particles collide with (usually the same shapes).
    pub particle_obstacles: Option<Shape>,
    pub sources: Vec<GridSource>,
    pub divergence_sources: Vec<DivergenceSource>,
    /// Force fields (wind…) applied to the grid each step.
    pub forces: Vec<Force>,
}

/// Sets the keyed parameters of a setup to their values at a fractional frame
/// (`tracks::Tracks::apply`; [`Simulation::step_frame_with`]).
pub type Animate<'a> = dyn Fn(f64, &mut SimulationSetup) + 'a;

impl SimulationSetup {
    /// A grid-only setup: no particles, obstacles, sources or forces (tests, benches).
    pub fn grid_only(grid: GridParams) -> Self {
        Self {
            grid,
            sph: None,
            coupling: CouplingParams {
                drag: None,
                convert: None,
                cell_mass: 1.0,
            },
            emitters: Vec::new(),
            substeps: 1,
            grid_steps_per_frame: 1,
            obstacles: None,
            particle_obstacles: None,
            sources: Vec::new(),
            divergence_sources: Vec::new(),
            forces: Vec::new(),
        }
    }
}

/// Substep count from the fastest emitter speed (§3.4: the particle step is 1/10 to 1/3
/// of the grid step "depending on initial particle velocity"): enough substeps that a
/// particle at that speed moves at most `cells_per_substep` cells, clamped to [min, max].
pub fn substeps_for_speed(
    speed: f32,
    dt: f32,
    dx: f32,
    cells_per_substep: f32,
    min: usize,
    max: usize,
) -> usize {
    // a hair below the exact ratio so 3.0000001 (float noise) still gives 3
    let k = (speed * dt / (cells_per_substep * dx) - 1e-4).ceil();
    (k.max(0.0) as usize).clamp(min, max)
}
