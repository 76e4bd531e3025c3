//! The grid's parameters: the box, its cells and sides, the forces and decay rates,
//! and how fuel burns (`Combustion`).

use crate::sim::advect::Scheme;
use crate::sim::channels::Rate;
use crate::sim::field::Dims;
use crate::sim::pressure::SolveParams;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Behaviour of one side of the domain box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Boundary {
    /// Free outflow: pressure is zero just outside, gas may leave.
    #[default]
    Open,
    /// A wall: no flow through the side.
    Closed,
}

/// Grid solver parameters. y is up.
#[derive(Debug, Clone, PartialEq)]
pub struct GridParams {
    /// Cells along x, y, z.
    pub dims: Dims,
    /// Cell size in metres (the paper's dx, Table 2).
    pub dx: f32,
    /// World position of the domain's minimum corner, metres.
    pub origin: Vec3,
    /// Grid time step in seconds; the paper uses the frame time, 1/30.
    pub dt: f32,
    /// Downward acceleration per unit of smoke density, m/s² (Fedkiw's α).
    pub buoyancy_smoke: f32,
    /// Upward acceleration per kelvin above ambient, m/s²/K (Fedkiw's β).
    pub buoyancy_temperature: f32,
    /// Vorticity confinement ε (dimensionless; force = ε dx (N × ω)).
    pub vorticity: f32,
    /// Temperature diffusion k_T of eq 10, m²/s.
    pub temperature_diffusion: f32,
    /// Exponential smoke decay rate, 1/s (0: smoke is conserved).
    pub smoke_dissipation: f32,
    /// Exponential cooling of temperature toward ambient, 1/s.
    pub cooling: f32,
    pub advection: Scheme,
    pub pressure: SolveParams,
    /// −x, +x, −y, +y, −z, +z.
    pub boundary: [Boundary; 6],
    /// Burning of fuel (the fuel and flame channels exist only with it).
    pub combustion: Option<Combustion>,
    /// Simulate only a window of the box that follows the gas (`sim::window`); None:
    /// the whole box.
    pub sparse: Option<Sparse>,
    /// What a particle leaves in a cell (smoke α m_j, the channels it carries, in the
    /// conversion and the render splat) is multiplied by this: the graph's cell volume
    /// over this grid's, (dx_graph / dx)³. A `--scale 0.5` proxy's cells hold 8× the
    /// volume, so the same particle leaves an eighth of the density in each and the
    /// proxy holds as much smoke per cubic metre as the full resolution: it renders as
    /// opaque and, where the fuel burns, as bright (1 at the graph's own resolution).
    pub deposit: f32,
}

/// How fuel burns, on the grid and on the particles: where the temperature is at or above
/// `ignition`, a fraction 1 − e^(−burn_rate·Δt) of the fuel burns each step, and each unit
/// burnt adds `heat` kelvin, `smoke` of smoke density, `soot` of soot, `flame` of flame,
/// and makes the gas
/// expand: the projection is asked for a divergence of `expansion` per unit burnt per
/// second. Flame fades as e^(−t / flame_lifetime).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Combustion {
    /// Kelvin above ambient.
    pub ignition: f32,
    /// 1/s.
    pub burn_rate: f32,
    /// Kelvin per unit of fuel burnt (per unit of mass: a cell's fuel over its fluid mass).
    pub heat: f32,
    /// Kelvin above ambient that burning heats the gas to at most (the adiabatic flame
    /// temperature less the ambient).
    pub max_temperature: f32,
    /// Smoke density per unit of fuel burnt.
    pub smoke: f32,
    /// Soot (the soot channel's density) per unit of fuel burnt.
    pub soot: f32,
    /// Flame per unit of fuel burnt.
    pub flame: f32,
    /// Seconds.
    pub flame_lifetime: f32,
    /// Divergence (1/s) per unit of fuel burnt per second.
    pub expansion: f32,
}

impl Combustion {
    /// The fraction of the fuel at `temperature` that burns in `dt`.
    #[inline]
    pub fn burnt_fraction(&self, temperature: f32, dt: f32) -> f32 {
        if temperature >= self.ignition {
            1.0 - (-self.burn_rate * dt).exp()
        } else {
            0.0
        }
    }

    /// Temperature (above ambient) of gas at `t` after burning `burnt` units of fuel per
    /// unit of its mass: `heat` each, but never past `max_temperature` (gas already hotter
    /// keeps its own). The one rule for the grid's cells and the particles alike.
    #[inline]
    pub fn heated(&self, t: f32, burnt: f32) -> f32 {
        if t >= self.max_temperature {
            t
        } else {
            (t + self.heat * burnt).min(self.max_temperature)
        }
    }
}

impl GridParams {
    /// The value of a channel's decay or diffusion rate (`ChannelSpec::decay`,
    /// `ChannelSpec::diffusion`).
    pub fn rate(&self, r: Rate) -> f32 {
        match r {
            Rate::Zero => 0.0,
            Rate::SmokeDissipation => self.smoke_dissipation,
            Rate::Cooling => self.cooling,
            Rate::TemperatureDiffusion => self.temperature_diffusion,
            Rate::FlameFade => self
                .combustion
                .map_or(0.0, |c| 1.0 / c.flame_lifetime.max(1e-6)),
        }
    }

    /// A grid of `dims` cells of `dx` metres with no forces (no buoyancy, no vorticity
    /// confinement), no decay and no combustion, closed at the ground and open on its
    /// other sides, stepped once per frame at 30 frames a second. The `grid` node's
    /// defaults (its `params!`, `nodes/grid.rs`) are the ones a graph gets; this is the
    /// bare solver the tests and benchmarks set up as they need.
    pub fn new(dims: Dims, dx: f32) -> Self {
        let mut boundary = [Boundary::Open; 6];
        boundary[2] = Boundary::Closed; // the ground
        Self {
            dims,
            dx,
            origin: Vec3::ZERO,
            dt: 1.0 / 30.0,
            buoyancy_smoke: 0.0,
            buoyancy_temperature: 0.0,
            vorticity: 0.0,
            temperature_diffusion: 0.0,
            smoke_dissipation: 0.0,
            cooling: 0.0,
            advection: Scheme::MacCormack,
            pressure: SolveParams::default(),
            boundary,
            combustion: None,
            sparse: None,
            deposit: 1.0,
        }
    }
    pub fn open_sides(&self) -> [bool; 6] {
        self.boundary.map(|b| b == Boundary::Open)
    }
    /// Grid-space coordinates (in cells) of a world point.
    #[inline]
    pub fn to_grid(&self, p: Vec3) -> Vec3 {
        (p - self.origin) / self.dx
    }
    /// World position of the centre of cell (i, j, k).
    #[inline]
    pub fn cell_center(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.origin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * self.dx
    }
    pub fn extent(&self) -> Vec3 {
        Vec3::new(
            self.dims.nx as f32,
            self.dims.ny as f32,
            self.dims.nz as f32,
        ) * self.dx
    }
}

/// How a sparse simulation follows its gas.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sparse {
    /// A cell holds gas where a channel's magnitude exceeds this fraction of the
    /// channel's maximum over the window.
    pub tolerance: f32,
    /// Cells of air kept beyond the margin on every side: the slack a grown side takes
    /// at once (and half the excess a side may hold before it shrinks). More padding
    /// keeps the window's open sides farther from the gas, closer to what a dense box
    /// gives, for more cells.
    pub padding: usize,
    /// Whether the air outside the window takes part on a coarse grid over the whole box
    /// (`grid::FarField`: it keeps its motion, feels the walls and the wind); without it
    /// the window's sides inside the box open onto still air at ambient pressure.
    pub far_field: bool,
}

impl Sparse {
    /// The grid node's default `sparse_tolerance` (read from here: one home; its
    /// `sparse_padding` is `window::PADDING`).
    pub const DEFAULT_TOLERANCE: f64 = 1e-5;
}

/// The window's defaults, the grid node's: a tile of padding (`window::PADDING`).
impl Default for Sparse {
    fn default() -> Self {
        Self {
            tolerance: Self::DEFAULT_TOLERANCE as f32,
            padding: crate::sim::window::PADDING,
            far_field: true,
        }
    }
}
