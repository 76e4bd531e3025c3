//! What a frame step reports (`FrameReport`, the `stats.jsonl` record) and the warnings
//! a user should hear about it.

use serde::{Deserialize, Serialize};

/// Most SPH iterations in one particle substep (the last takes what is left).
pub(super) const MAX_SPH_ITERATIONS: usize = 16;

/// Per-frame figures (the `stats.jsonl` record).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameReport {
    pub frame: i64,
    /// Simulated time at the end of the frame, seconds.
    pub time: f64,
    pub particles: usize,
    pub emitted: usize,
    pub converted: usize,
    /// Particles that left through an open side this frame.
    pub lost: usize,
    /// Grid cells simulated at the end of the frame: the box's, or a sparse
    /// simulation's window (`sim::window`).
    pub cells: usize,
    /// A sparse simulation's window at the end of the frame: its first cell in the box
    /// and its cells along x, y, z (None for a dense one).
    pub window: Option<[usize; 6]>,
    /// Of `cells`, those held at the far field's pressure and velocity at the end of the
    /// frame (a window's tiles without gas, `window::tiles_requested`); 0, and left out
    /// of `stats.jsonl`, where none are.
    #[serde(default)]
    pub held_cells: usize,
    /// Bytes the grid holds at the end of the frame (`Simulation::grid_bytes`: state,
    /// solver, output fields).
    pub grid_bytes: usize,
    /// Σ merged density · dx³.
    pub smoke_total: f64,
    /// Grid (½ m_g Σ u²) plus particle (½ m Σ v²) kinetic energy.
    pub kinetic_energy: f64,
    /// Grid plus particle momentum.
    pub momentum: [f64; 3],
    pub max_divergence: f64,
    pub pressure_iterations: usize,
    /// SPH iterations this frame (K substeps, more where the SPH's stability asks).
    pub sph_iterations: usize,
    /// SPH iterations this frame that were longer than the force or Courant condition
    /// allows because a substep reached `MAX_SPH_ITERATIONS` (0 in a stable run).
    #[serde(default)]
    pub sph_capped: usize,
    /// Volume (m³) of expansion the projection could not honour this frame: divergence
    /// targets (burning, divergence sources) in a box closed on every side, whose solve
    /// takes the mean out, or in pockets sealed by solids, which leave the solve.
    #[serde(default)]
    pub cancelled_expansion: f64,
    /// Cells a moving solid covered this frame, whose gas it pushed out.
    #[serde(default)]
    pub solid_covered: usize,
    /// Of those, cells with no fluid cell near enough to take their gas: gas lost to the
    /// moving solid this frame (`SolidMove::stranded`).
    #[serde(default)]
    pub solid_stranded: usize,
    /// The largest fraction of the gas next to the moving solids that their budget added
    /// or took in one grid step of the frame (`grid/budget.rs`: the advection there is
    /// not conservative, the budget makes it so; 0 while nothing moves).
    #[serde(default)]
    pub solid_budget: f64,
    pub pressure_residual: f64,
    pub sph_seconds: f64,
    pub grid_seconds: f64,
    /// Seconds per named stage, in order.
    pub stages: Vec<(String, f64)>,
}

impl FrameReport {
    /// What a user should hear about this frame: a substep the SPH could not take stably
    /// within `MAX_SPH_ITERATIONS`, an expansion the closed box or a sealed pocket
    /// cancelled.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.sph_capped > 0 {
            w.push(format!(
                "{} SPH iterations took longer than the stable step (the cap of {MAX_SPH_ITERATIONS} iterations a substep bound); raise the SPH node's min_substeps or lower kp",
                self.sph_capped
            ));
        }
        if self.cancelled_expansion != 0.0 {
            w.push(format!(
                "{:.3e} m³ of expansion (burning, divergence sources) was cancelled: the gas cannot expand in a box closed on every side or in a pocket sealed by solids; open a side of the grid node (boundary_*) or the pocket",
                self.cancelled_expansion
            ));
        }
        w
    }
}
