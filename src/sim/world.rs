//! The frame step of Gao et al. 2009 §3.4: sources and force fields, K particle substeps
//! (each in as many SPH iterations of density and radius, SPH and drag forces, leap-frog
//! and collisions as the SPH's stability asks, then the substep's emission, continuous in
//! time, and conversion), the fast particles' render splat, one grid step, and a report.
//! Each stage is named and timed.

use super::Dims;
use super::active;
use super::channels::Channel;
use super::coupling::{self, Transfer};
use super::emitter::Emitter;
use super::error::SimError;
use super::field::det_total;
use super::grid::{Boundary, GridParams, GridSolver, GridState, Merged, SolidMove};
use super::memory;
use super::shapes::Shape;
use super::sph::{self, NeighbourGrid, Particles};
use super::stages::Stages;
use super::tiles::TILE;
use super::window::{self, Need, NeedSink, Tiles, Window};
use glam::Vec3;
use rayon::prelude::*;

use std::time::Instant;

pub use super::setup::{
    Animate, DivergenceSource, GridSource, SimulationSetup, substeps_for_speed,
};

pub use super::report::FrameReport;
use super::report::MAX_SPH_ITERATIONS;

/// Burns the particles' fuel where they are hot enough, as the grid burns its own
/// ([`super::grid::Combustion`]): the burnt fuel heats the particle (to at most the
/// flame temperature) and becomes its flame and soot; its expansion is asked of the
/// grid's next projection around the particle, and the smoke it makes goes to the
/// grid there (a particle's own smoke is its fixed α m of eq 14, so what burning adds
/// lives on the grid, where the same fuel burnt would have put it).
pub fn burn_particles(
    ps: &mut Particles,
    grid: &mut GridState,
    gp: &GridParams,
    cb: &super::grid::Combustion,
    dt: f32,
    mass: f32,
) {
    let fade = (-dt / cb.flame_lifetime.max(1e-6)).exp();
    let [fuel, flame, soot] = ps
        .carried
        .many_mut([Channel::Fuel, Channel::Flame, Channel::Soot]);
    for i in 0..ps.x.len() {
        flame[i] *= fade;
        if fuel[i] <= 0.0 {
            continue;
        }
        let b = fuel[i] * cb.burnt_fraction(ps.temperature[i], dt);
        if b > 0.0 {
            fuel[i] -= b;
            ps.temperature[i] = cb.heated(ps.temperature[i], b);
            flame[i] += cb.flame * b;
            soot[i] += cb.soot * b;
            // trilinear over the 8 cells around it: a smooth expansion source
            let smoke = &mut grid.scalars[Channel::Smoke];
            let burnt = &mut grid.burnt;
            trilinear(gp, ps.x[i], |c, w| {
                burnt[c] += w * b * mass;
                if cb.smoke != 0.0 {
                    smoke[c] += w * cb.smoke * b * mass;
                }
            });
        }
    }
}

/// Calls `f(cell, weight)` for the 8 cell centres around world point `x` with their
/// trilinear weights (clamped into the grid; the weights sum to 1).
fn trilinear(gp: &GridParams, x: Vec3, mut f: impl FnMut(usize, f32)) {
    let d = gp.dims;
    let g = gp.to_grid(x) - 0.5;
    let top = Vec3::new(d.nx as f32, d.ny as f32, d.nz as f32) - 1.0;
    let g = g.clamp(Vec3::ZERO, top);
    let base = g.floor().min((top - 1.0).max(Vec3::ZERO));
    let fr = g - base;
    let (bi, bj, bk) = (base.x as usize, base.y as usize, base.z as usize);
    for corner in 0..8 {
        let o = [corner & 1, (corner >> 1) & 1, corner >> 2];
        let (ci, cj, ck) = (
            (bi + o[0]).min(d.nx - 1),
            (bj + o[1]).min(d.ny - 1),
            (bk + o[2]).min(d.nz - 1),
        );
        let w = (0..3)
            .map(|a| if o[a] == 1 { fr[a] } else { 1.0 - fr[a] })
            .product::<f32>();
        f(d.idx(ci, cj, ck), w);
    }
}

/// A running simulation: state plus the solvers' scratch.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub setup: SimulationSetup,
    /// The setup it was built with: what identifies its checkpoints (keyed parameters
    /// and live edits change `setup` as it runs, not this).
    base: SimulationSetup,
    pub grid: GridState,
    pub particles: Particles,
    pub emitters: Vec<Emitter>,
    /// Frames completed.
    pub frame: i64,
    solver: GridSolver,
    neighbours: NeighbourGrid,
    acc: Vec<Vec3>,
    transfer: Vec<Transfer>,
    /// Per-particle transfer lists of the render splat (one batch, reused).
    splat_lists: Vec<coupling::SplatRuns>,
    merged: Merged,
    /// `set_memory_limit`.
    memory_limit: Option<u64>,
    /// `set_hold_tiles`.
    hold_tiles: bool,
    /// With moving obstacles: the still obstacles' cells and the moving part.
    fixed_solid: Vec<u8>,
    mover: Option<Shape>,
    /// The part of the box that is simulated: all of it, or with `GridParams::sparse` a
    /// window that follows the gas (`sim::window`).
    window: Window,
}

impl Simulation {
    pub fn new(setup: SimulationSetup) -> Self {
        let bx = setup.grid.dims;
        // a sparse simulation starts on one tile and fits its window below, before it
        // allocates anything the size of the box
        let window = match setup.grid.sparse {
            None => Window::full(bx),
            Some(_) => Window {
                offset: [0; 3],
                dims: Dims::new(bx.nx.min(TILE), bx.ny.min(TILE), bx.nz.min(TILE)),
            },
        };
        let wp = window.params(&setup.grid);
        let mut grid = GridState::with_fire(wp.dims, setup.grid.combustion.is_some());
        if let Some(shape) = &setup.obstacles {
            grid.rasterize_solids(&wp, shape);
        }
        let (still, mover) = match &setup.obstacles {
            Some(s) if s.moves() => s.split_moving(),
            _ => (None, None),
        };
        let fixed_solid = match (&mover, still) {
            (Some(_), Some(s)) => super::grid::solid_mask(&wp, &s),
            (Some(_), None) => vec![0; wp.dims.len()],
            _ => Vec::new(),
        };
        let mut solver = GridSolver::new(wp, &grid);
        solver.far = far_field(&setup.grid, &window, setup.obstacles.as_ref());
        let emitters = setup.emitters.iter().cloned().map(Emitter::new).collect();
        let mut sim = Self {
            grid,
            particles: Particles::with_fire(setup.grid.combustion.is_some()),
            emitters,
            frame: 0,
            solver,
            neighbours: NeighbourGrid::default(),
            acc: Vec::new(),
            transfer: Vec::new(),
            splat_lists: Vec::new(),
            merged: Merged::default(),
            fixed_solid,
            mover,
            window,
            memory_limit: None,
            hold_tiles: window::tiles_requested(),
            base: setup.clone(),
            setup,
        };
        sim.place_moving_solids();
        // the first window holds the sources and emitters; one past the memory stays a
        // tile here, and the first step's fit reports it as an error
        let _ = sim.fit_window(0, 0.0);
        // output fields on the grid from the start (zeros until the first frame)
        sim.reset_output();
        sim
    }

    /// Bytes the grid may hold at most: a sparse window that would grow past it stops
    /// the step with `SimError::Memory` instead of running the machine out of memory.
    /// None (the default): what the system has available when the window grows
    /// (`memory::available`), plus what the window holds then.
    /// Whether a sparse window's tiles without gas, particles or sources are held at
    /// the far field's pressure and velocity (`window::Tiles`; the default is
    /// `window::tiles_requested`, the experimental `GASFX_SPARSE_TILES=1`). Takes effect
    /// at the next grid step.
    pub fn set_hold_tiles(&mut self, on: bool) {
        self.hold_tiles = on;
        if !on {
            self.solver.set_tiles(None);
        }
    }

    pub fn set_memory_limit(&mut self, bytes: Option<u64>) {
        self.memory_limit = bytes;
    }

    /// Bytes the grid side holds: the state, the solver's hierarchy and scratch, and the
    /// merged output fields (not the particles, a few MB at most in the shipped scenes).
    pub fn grid_bytes(&self) -> usize {
        self.grid_bytes_by_part().iter().map(|(_, b)| b).sum()
    }

    /// [`Simulation::grid_bytes`] by part: the state (with a moving solid's fixed mask),
    /// the solver's scratch and masks, its Poisson levels, a sparse window's far field,
    /// and the output fields (between frames held in the solver's lent temporaries).
    pub fn grid_bytes_by_part(&self) -> [(&'static str, usize); 5] {
        let m = &self.merged;
        let poisson = self.solver.poisson_bytes();
        let far = self
            .solver
            .far
            .as_ref()
            .map_or(0, super::grid::FarField::bytes);
        [
            ("state", self.grid.bytes() + self.fixed_solid.len()),
            ("scratch", self.solver.bytes() - poisson - far),
            ("poisson", poisson),
            ("far field", far),
            // (the output's arrays are the solver's cell temporaries, lent: their room)
            (
                "output",
                4 * m.fields.iter().map(|(_, v)| v.capacity()).sum::<usize>(),
            ),
        ]
    }

    /// The part of the box being simulated (the whole box unless the grid is sparse).
    pub fn window(&self) -> &Window {
        &self.window
    }

    /// The parameters of the grid being simulated: the box's, or the window's (its
    /// cells, corner and sides) in a sparse simulation. The state's fields, the merged
    /// output and the solid mask are laid out on these.
    pub fn grid_params(&self) -> &GridParams {
        &self.solver.params
    }

    /// What a sparse simulation must cover for the grid step that starts at `t0`: the
    /// gas, the particles and where they fly in the step, and the active sources and
    /// emitters (in the box's cells).
    fn sparse_need(&self, tolerance: f32, t0: f32) -> Need {
        let mut need = Need::EMPTY;
        self.sparse_need_into(tolerance, t0, &mut need);
        need
    }

    /// What grid step `t0` must simulate (the gas above `tolerance` of each channel's
    /// maximum, the particles, the active sources and emitters) into `need`: one box
    /// (`Need`) or the window's tiles (`window::Tiles`).
    fn sparse_need_into(&self, tolerance: f32, t0: f32, need: &mut impl NeedSink) {
        let bx = &self.setup.grid;
        let dt = bx.dt;
        need.add_gas(&self.grid, &self.window, tolerance);
        let rt = self.setup.coupling.convert.map_or(0.0, |c| c.rt);
        let reach = self.setup.sph.map_or(0.0, |s| sph::max_radius(&s)).max(rt) + bx.dx;
        need.add_particles(bx, &self.particles.x, &self.particles.v, dt, reach);
        let on = |start: f32, end: f32| active(t0, start, end) || active(t0 + dt, start, end);
        for shape in self
            .setup
            .sources
            .iter()
            .filter(|s| on(s.start, s.end))
            .map(|s| &s.shape)
            .chain(
                self.setup
                    .divergence_sources
                    .iter()
                    .filter(|s| on(s.start, s.end))
                    .map(|s| &s.shape),
            )
        {
            let (lo, hi) = shape.bounds_at(0.0);
            need.add_world(bx, lo, hi);
        }
        let frame_time = self.frame_time();
        let frame = (f64::from(t0) / f64::from(frame_time.max(1e-9))).floor() as i64 + 1;
        for e in self
            .emitters
            .iter()
            .filter(|e| e.active(frame) || e.active(frame + 1))
        {
            let (lo, hi) = e.bounds(t0, dt, frame_time);
            need.add_world(bx, lo - reach, hi + reach);
        }
    }

    /// Moves a sparse simulation's window to cover what grid step `step` (starting at
    /// `t0`) must simulate (`window::Window::fit`); nothing for a dense one.
    /// A window that would outgrow the memory (`check_memory`) is refused.
    fn fit_window(&mut self, step: u64, t0: f32) -> Result<(), SimError> {
        let Some(sp) = self.setup.grid.sparse else {
            return Ok(());
        };
        let need = self.sparse_need(sp.tolerance, t0);
        // gas must not cross the margin in one step: at least a tile on every side, and
        // on each side what the air fastest toward it crosses in a step (a jet's core
        // widens the margin it points at, not the others)
        let bx = &self.setup.grid;
        let mut margin = [window::MARGIN; 6];
        for a in 0..3 {
            let (up, down) = self
                .grid
                .face_array(a)
                .par_chunks(1 << 16)
                .map(|c| {
                    c.iter()
                        .fold((0.0f32, 0.0f32), |(p, n), &x| (p.max(x), n.max(-x)))
                })
                .reduce(|| (0.0, 0.0), |x, y| (x.0.max(y.0), x.1.max(y.1)));
            let cells = |v: f32| (v * bx.dt / bx.dx).ceil().min(1e6) as usize + 1;
            margin[2 * a] = margin[2 * a].max(cells(down));
            margin[2 * a + 1] = margin[2 * a + 1].max(cells(up));
        }
        let to = self.window.fit(&need, bx.dims, margin, sp.padding);
        if to.dims.len() > self.window.dims.len() {
            self.check_memory(&to)?;
        }
        if to != self.window {
            self.set_window(to, step);
        }
        if self.hold_tiles && self.solver.far.is_some() {
            // the window's tiles without gas, particles or sources, beyond the margin,
            // are held at the far field's pressure and velocity
            let mut tiles = Tiles::new(&self.window);
            self.sparse_need_into(sp.tolerance, t0, &mut tiles);
            tiles.grow(margin);
            self.solver.set_tiles(Some(tiles));
        }
        Ok(())
    }

    /// Whether the grid on window `to` fits the memory limit (`set_memory_limit`): its
    /// bytes from those a cell holds now (`grid_bytes`, which counts every channel and
    /// solver array), against the limit, or what the system has available plus what the
    /// current window frees when it is replaced.
    fn check_memory(&self, to: &Window) -> Result<(), SimError> {
        let parts = self.grid_bytes_by_part();
        let held = parts.iter().map(|(_, b)| b).sum::<usize>() as u64;
        let cells = self.grid.dims.len();
        // the far field's coarse grid is the box's, whatever the window's size
        let far = parts[3].1 as u64;
        match memory::window(held, far, cells, to.dims.len(), self.memory_limit) {
            Some(s) => {
                let d = to.dims;
                Err(SimError::Memory {
                    cells: [d.nx, d.ny, d.nz],
                    need: s.need,
                    limit: s.limit,
                    limit_from: s.limit_from,
                })
            }
            None => Ok(()),
        }
    }

    /// Moves the state onto window `to` (`window::resize`) and builds what depends on
    /// the cells for it: solids, the solver and its hierarchy. The live parameters in
    /// force are kept. `step`: the grid step about to run, where moving solids are put.
    pub fn set_window(&mut self, to: Window, step: u64) {
        let mut base = self.solver.params.clone();
        let bx = &self.setup.grid;
        (base.dims, base.origin, base.boundary) = (bx.dims, bx.origin, bx.boundary);
        let wp = to.params(&base);
        // the old solver's scratch and hierarchy go before the new state and solver are
        // built, so a resize never holds both (a tile's solver stands in meanwhile)
        let b = base.dims;
        let tile = Window {
            offset: [0; 3],
            dims: Dims::new(b.nx.min(TILE), b.ny.min(TILE), b.nz.min(TILE)),
        };
        let far = self.solver.far.take();
        self.solver = GridSolver::new(tile.params(&base), &GridState::new(tile.dims));
        // the output too (the last frame's, or this frame's zeroed splat: a window is
        // fitted at the start of a cycle, before the last cycle splats the particles)
        self.merged = Merged::default();
        let old = std::mem::replace(&mut self.grid, GridState::new(Dims::new(0, 0, 0)));
        self.grid = window::resize(old, &self.window, &to);
        if let Some(f) = &far {
            f.fill_new(
                &mut self.grid,
                (self.window.offset, self.window.dims),
                (to.offset, to.dims),
            );
        }
        match &self.setup.obstacles {
            Some(shape) if self.mover.is_some() => {
                // the still part; the moving one is placed where it is now below
                self.fixed_solid = match shape.split_moving().0 {
                    Some(s) => super::grid::solid_mask(&wp, &s),
                    None => vec![0; wp.dims.len()],
                };
                self.grid.solid.clone_from(&self.fixed_solid);
            }
            Some(shape) => self.grid.rasterize_solids(&wp, shape),
            None => {}
        }
        self.solver = GridSolver::new(wp.clone(), &self.grid);
        self.solver.far = match far {
            Some(f) => f.retarget(&base, to.offset, to.dims),
            None => far_field(&base, &to, self.setup.obstacles.as_ref()),
        };
        self.window = to;
        self.reset_output();
        if self.mover.is_some() {
            self.move_solids(&wp, step, false);
        }
    }

    /// The setup the simulation was built with (checkpoints are identified by it).
    pub fn identity(&self) -> &SimulationSetup {
        &self.base
    }

    /// Seconds per animation frame.
    pub fn frame_time(&self) -> f32 {
        self.setup.grid.dt * self.setup.grid_steps_per_frame.max(1) as f32
    }

    /// Moves the grid's solids to where they are at the end of grid step `step` (counted
    /// from 0 over the whole run), their faces given the solid's velocity in the middle of
    /// the next step, which advects and projects with them (`push`: the gas they now cover
    /// is pushed out; the step has already carried the gas in front of them along). The
    /// moment is computed from the step count in f64, the same way for a run and for a
    /// restored state, so a resume places them on the same bits.
    fn move_solids(&mut self, gp: &GridParams, step: u64, push: bool) -> SolidMove {
        let Some(shape) = &self.mover else {
            return SolidMove::default();
        };
        let spf = self.setup.grid_steps_per_frame.max(1) as f64;
        let at = step as f64 / spf;
        let next = (step as f64 + 0.5) / spf;
        let posed = shape.at(at);
        self.grid.move_solids(
            gp,
            &self.fixed_solid,
            &posed,
            |p| shape.velocity(p, next),
            push,
        )
    }

    /// Grid steps taken by the end of frame `frame`.
    fn steps_by(&self, frame: i64) -> u64 {
        frame.max(0) as u64 * self.setup.grid_steps_per_frame.max(1) as u64
    }

    /// Places moving solids where the last step left them (a new or a restored state).
    pub fn place_moving_solids(&mut self) {
        if self.mover.is_some() {
            let gp = self.solver.params.clone();
            self.move_solids(&gp, self.steps_by(self.frame), false);
        }
    }

    /// Whether a state saved on window `w` fits this simulation: inside the box, and
    /// the whole box unless the grid is sparse (checkpoints and render caches ask).
    pub fn takes_window(&self, w: &Window) -> bool {
        let bx = self.setup.grid.dims;
        w.fits(bx) && (self.setup.grid.sparse.is_some() || *w == Window::full(bx))
    }

    /// The far air's coarse velocity (`grid::FarField`), where the window has one.
    pub fn far_velocity(&self) -> Option<[&[f32]; 3]> {
        self.solver.far.as_ref().map(|f| f.velocity())
    }

    /// The lengths of the far air's velocity arrays around window `w`, where it would
    /// have one (a checkpoint's are checked against them).
    pub fn far_lengths(&self, w: &Window) -> Option<[usize; 3]> {
        let g = &self.setup.grid;
        g.sparse.filter(|s| s.far_field)?;
        super::grid::FarField::lengths(g, w.offset, w.dims)
    }

    /// Sets the far air's velocity (a checkpoint's, of the lengths `far_lengths` gives).
    pub fn set_far_velocity(&mut self, v: Option<[Vec<f32>; 3]>) {
        if let (Some(f), Some(v)) = (&mut self.solver.far, v) {
            f.set_velocity(v);
        }
    }

    /// Puts the simulation on window `w` for a state saved at the end of frame `frame`
    /// (a restore; nothing where it is there already).
    pub fn restore_window(&mut self, w: Window, frame: i64) {
        if w != self.window {
            self.set_window(w, self.steps_by(frame));
        }
    }

    /// Simulated seconds at the end of the last frame.
    /// The active tiles of the last frame (`air`: moving air counts too), as
    /// `gasfx bench --activity` reports them.
    pub fn activity(&self, air: bool) -> super::tiles::Activity {
        super::tiles::Activity::of(
            &self.grid,
            self.grid_params(),
            &self.particles.x,
            &self.setup.sources,
            self.time() as f32,
            air,
        )
    }

    pub fn time(&self) -> f64 {
        self.frame as f64
            * self.setup.grid.dt as f64
            * self.setup.grid_steps_per_frame.max(1) as f64
    }

    fn masses(&self) -> coupling::Masses {
        coupling::Masses {
            particle: self.setup.sph.map_or(1.0, |s| s.mass),
            cell: self.setup.coupling.cell_mass,
        }
    }

    /// Parameters that may change between frames without a reset (live edits).
    pub fn grid_params_mut(&mut self) -> &mut GridParams {
        &mut self.solver.params
    }

    /// Takes the parameters of `setup` for the frames to come, keeping the state (fields,
    /// particles, emitter random streams). `setup` must have the same structure (grid
    /// size, node chain, obstacles): `compile::change_cost` says `Live` for such edits.
    pub fn apply_live(&mut self, setup: SimulationSetup) -> Result<(), String> {
        let same = setup.grid.dims == self.setup.grid.dims
            && setup.emitters.len() == self.emitters.len()
            && setup.sph.is_some() == self.setup.sph.is_some()
            && setup.obstacles == self.setup.obstacles
            && setup.sources.len() == self.setup.sources.len()
            && setup.divergence_sources.len() == self.setup.divergence_sources.len()
            && setup.forces.len() == self.setup.forces.len()
            && setup.grid.combustion.is_some() == self.setup.grid.combustion.is_some();
        if !same {
            return Err("the new setup differs in structure; reset the simulation".into());
        }
        self.setup = setup;
        self.took_setup();
        Ok(())
    }

    /// Recomputes the frame's output density (grid smoke + the splat of the particles
    /// alive) from the state alone, e.g. after a checkpoint was restored. Gives the same
    /// bits the frame step produced.
    pub fn rebuild_output(&mut self) {
        self.reset_output();
        if let (Some(sp), Some(cp)) = (self.setup.sph, self.setup.coupling.convert) {
            coupling::splat_render_density(
                &self.particles,
                &self.grid,
                &mut self.merged,
                &self.solver.params,
                cp.alpha,
                sp.mass,
                &mut self.splat_lists,
            );
        }
        self.grid.merge_splat(&mut self.merged);
    }

    /// Zeroes the output fields on the window for the frame's splat (`Merged::reset`).
    fn reset_output(&mut self) {
        let fire = self.setup.grid.combustion.is_some();
        self.merged.reset(self.grid.dims.len(), fire);
    }

    /// The merged output density of the last frame (grid smoke + render splat).
    pub fn merged_density(&self) -> &[f32] {
        self.merged.density()
    }

    /// Every merged output field of the last frame (grid + render splat).
    pub fn merged(&self) -> &Merged {
        &self.merged
    }

    /// Takes output fields read from a render cache (`render_cache::restore`), for the
    /// outputs to draw; the state behind them is not restored.
    pub fn set_merged(&mut self, merged: Merged) {
        self.merged = merged;
    }

    /// Advances one animation frame: `grid_steps_per_frame` cycles of (particle phase,
    /// grid step), then the merged output.
    pub fn step_frame(&mut self) -> Result<FrameReport, SimError> {
        self.step_frame_with(None)
    }

    /// [`Simulation::step_frame`] with the keyed live parameters evaluated in time:
    /// `animate(f, setup)` sets them to their values at the fractional frame `f`, at the
    /// start of every particle substep and grid step. A step that starts at time t
    /// sees frame f = t / frame duration, the clock that motions and the pictures use too
    /// (frame F is shown at time F × the frame duration): a value keyed at F holds from
    /// that moment on, and between keys the values move at every substep.
    pub fn step_frame_with(
        &mut self,
        animate: Option<&Animate<'_>>,
    ) -> Result<FrameReport, SimError> {
        let mut rep = FrameReport {
            frame: self.frame + 1,
            ..Default::default()
        };
        let gp = self.solver.params.clone();
        let t0 = self.time() as f32;
        let mut stages = Stages::default();
        // the last frame's output arrays back to the solver's cell temporaries, which
        // the frame's last step lends again (`GridSolver::lend_output`)
        self.solver.reclaim_output(&mut self.merged);
        let cycles = self.setup.grid_steps_per_frame.max(1);
        for c in 0..cycles {
            let step = self.cycle(
                self.frame.max(0) as u64 * cycles as u64 + c as u64,
                t0 + c as f32 * gp.dt,
                c == 0,
                c + 1 == cycles,
                &mut rep,
                &mut stages,
                animate,
            );
            if let Err(e) = step {
                // a failed frame leaves zeroed outputs of the window, not none, and none
                // of its step's effective pressure or divergence targets (lists by cell
                // of this window) for a frame tried again, which may move the window
                self.reset_output();
                self.grid.effective_pressure.clear();
                self.grid.divergence_target.clear();
                return Err(e);
            }
        }

        // (4) output
        self.grid.merge_splat(&mut self.merged);
        self.frame += 1;
        let dx3 = (gp.dx as f64).powi(3);
        let m = self.merged.density();
        rep.smoke_total = det_total(m) * dx3;
        let mass = self.setup.sph.map_or(1.0, |s| s.mass);
        let mg = self.setup.coupling.cell_mass as f64;
        rep.kinetic_energy = self.grid.kinetic_energy(mg) + self.particles.kinetic_energy(mass);
        let pg = self.grid.momentum(mg);
        let pp = self.particles.momentum(mass);
        let far = self.solver.far.as_ref().map_or([0.0; 3], |f| f.outside);
        rep.momentum = [0, 1, 2].map(|a| pg[a] + pp[a] + far[a] * mg);
        rep.particles = self.particles.len();
        rep.cells = self.grid.dims.len();
        rep.held_cells = self.solver.held_cells();
        rep.grid_bytes = self.grid_bytes();
        rep.window = self.setup.grid.sparse.map(|_| {
            let (o, d) = (self.window.offset, self.window.dims);
            [o[0], o[1], o[2], d.nx, d.ny, d.nz]
        });
        rep.time = self.time();
        rep.stages = stages.to_named();
        Ok(rep)
    }

    /// Sets the keyed parameters to their values for the step that starts at `t`.
    fn animate_at(&mut self, animate: Option<&Animate<'_>>, t: f32) {
        let Some(a) = animate else {
            return;
        };
        let f = f64::from(t) / f64::from(self.frame_time().max(1e-9));
        a(f, &mut self.setup);
        self.took_setup();
    }

    /// Hands a changed setup's live parameters to the solver and the emitters.
    fn took_setup(&mut self) {
        self.solver.params = self.window.params(&self.setup.grid);
        for (e, p) in self.emitters.iter_mut().zip(&self.setup.emitters) {
            e.params = p.clone();
        }
    }

    /// One grid step with its particle substeps (§3.4 steps 1–3).
    /// `step`: the grid step's number over the run (from 0), `t0` its start time.
    #[allow(clippy::too_many_arguments)]
    fn cycle(
        &mut self,
        step: u64,
        t0: f32,
        first: bool,
        last: bool,
        rep: &mut FrameReport,
        stages: &mut Stages,
        animate: Option<&Animate<'_>>,
    ) -> Result<(), SimError> {
        self.animate_at(animate, t0);
        let t = Instant::now();
        self.fit_window(step, t0)?;
        if self.setup.grid.sparse.is_some() {
            rep.grid_seconds += stages.add("window", t);
        }
        let gp = &self.solver.params.clone();
        let t = Instant::now();
        self.apply_sources(gp, t0);
        if !self.setup.forces.is_empty() {
            for f in &self.setup.forces {
                f.apply(&mut self.grid, gp, t0);
                if let Some(far) = &mut self.solver.far {
                    f.apply_far(far, gp.dt, t0);
                }
            }
            // the particles' drag and conversion read these faces before the grid step
            self.grid.zero_solid_faces(gp);
        }
        rep.grid_seconds += stages.add("sources", t);
        if self.setup.sph.is_some() {
            self.particle_phase(gp, t0, first, rep, stages, animate)?;
        }
        self.grid_phase(gp, step, t0, last, rep, stages)
    }

    /// The grid step's K particle substeps (§3.4 steps 1–2): SPH iterations, emission,
    /// burning, conversion.
    fn particle_phase(
        &mut self,
        gp: &GridParams,
        t0: f32,
        first: bool,
        rep: &mut FrameReport,
        stages: &mut Stages,
        animate: Option<&Animate<'_>>,
    ) -> Result<(), SimError> {
        if let Some(mut sp) = self.setup.sph {
            let k = self.setup.substeps.max(1);
            let dtp = gp.dt / k as f32;
            for s in 0..k {
                let ts = t0 + s as f32 * dtp;
                // keyed values move at every substep (the first took the step's)
                let keyed;
                let gp = if s > 0 && animate.is_some() {
                    self.animate_at(animate, ts);
                    sp = self.setup.sph.unwrap_or(sp);
                    keyed = self.solver.params.clone();
                    &keyed
                } else {
                    gp
                };
                self.sph_iterations(gp, &sp, ts, dtp, rep, stages);
                self.emit_burn_convert(gp, &sp, ts, dtp, first && s == 0, rep, stages);
            }
            for (i, v) in self.particles.v.iter().enumerate() {
                if !v.is_finite() || !self.particles.x[i].is_finite() {
                    return Err(SimError::NonFinite {
                        stage: "particles",
                        field: "velocity",
                        index: i,
                    });
                }
            }
        }
        Ok(())
    }

    /// The grid step (§3.4 step 3): divergence sources, the solver, then moving solids.
    /// After the frame's `last` step, the output fields and the particles' render splat
    /// into them, before the solids move (the splat sees the mask the particles did).
    fn grid_phase(
        &mut self,
        gp: &GridParams,
        step: u64,
        t0: f32,
        last: bool,
        rep: &mut FrameReport,
        stages: &mut Stages,
    ) -> Result<(), SimError> {
        let t = Instant::now();
        for ds in &self.setup.divergence_sources {
            if active(t0, ds.start, ds.end) {
                let d = gp.dims;
                for c in 0..d.len() {
                    let (i, j, k) = d.ijk(c);
                    if ds.shape.contains(gp.cell_center(i, j, k)) && self.grid.solid[c] == 0 {
                        self.grid.divergence_target.push((c as u32, ds.divergence));
                    }
                }
            }
        }
        let g = self
            .solver
            .step(&mut self.grid, self.setup.coupling.cell_mass)?;
        rep.grid_seconds += t.elapsed().as_secs_f64();
        stages.merge(&g.stages);
        if last {
            let fire = self.setup.grid.combustion.is_some();
            self.solver.lend_output(&mut self.merged, fire);
            if let Some(sp) = self.setup.sph {
                // the render splat shows the particles alive at the end of the frame
                let t = Instant::now();
                if let Some(cp) = self.setup.coupling.convert {
                    coupling::splat_render_density(
                        &self.particles,
                        &self.grid,
                        &mut self.merged,
                        gp,
                        cp.alpha,
                        sp.mass,
                        &mut self.splat_lists,
                    );
                }
                rep.sph_seconds += stages.add("splat", t);
            }
        }
        if self.mover.is_some() {
            let t = Instant::now();
            let moved = self.move_solids(gp, step + 1, true);
            rep.solid_covered += moved.covered;
            rep.solid_stranded += moved.stranded;
            rep.grid_seconds += stages.add("solids", t);
        }
        rep.cancelled_expansion += g.cancelled_expansion;
        rep.solid_budget = rep.solid_budget.max(g.solid_budget);
        rep.pressure_iterations = rep.pressure_iterations.max(g.pressure.iterations);
        rep.pressure_residual = rep.pressure_residual.max(g.pressure.relative_residual);
        rep.max_divergence = rep.max_divergence.max(g.max_divergence);
        Ok(())
    }

    /// One particle substep of `dtp` from `ts` in as many SPH iterations as the force
    /// condition asks (Monaghan 1992: Δt ≤ 0.25 √(r_i / |a_i|)): where pressure peaks,
    /// the substep is taken in several iterations (at most `MAX_SPH_ITERATIONS`, which
    /// then share it); emission and conversion stay once a substep.
    fn sph_iterations(
        &mut self,
        gp: &GridParams,
        sp: &sph::SphParams,
        ts: f32,
        dtp: f32,
        rep: &mut FrameReport,
        stages: &mut Stages,
    ) {
        let sp = *sp;
        let mut left = dtp;
        for iteration in 1.. {
            let t = Instant::now();
            self.neighbours
                .build(&self.particles.x, sph::max_radius(&sp));
            sph::density_and_radius(&mut self.particles, &self.neighbours, &sp);
            rep.sph_seconds += stages.add("density", t);
            let t = Instant::now();
            sph::sph_accelerations(&self.particles, &self.neighbours, &sp, &mut self.acc);
            let stable = sph::stable_step(&self.particles, &self.acc, &sp);
            // the iterations left share what is left of the substep, so a cap
            // reached never leaves one long step at the end
            let step = if stable >= left {
                left
            } else {
                let allowed = (MAX_SPH_ITERATIONS + 1 - iteration).max(1) as f32;
                left / (left / stable).ceil().min(allowed)
            };
            if step > stable * (1.0 + 1e-5) {
                // the cap binds: this iteration is longer than the stable step
                rep.sph_capped += 1;
            }
            if let Some(dp) = self.setup.coupling.drag {
                let masses = self.masses();
                coupling::drag(
                    &self.particles,
                    &mut self.grid,
                    gp,
                    &dp,
                    masses,
                    step,
                    &mut self.acc,
                );
            }
            rep.sph_seconds += stages.add("sph_forces", t);
            let t = Instant::now();
            let now = ts + (dtp - left) + step;
            self.integrate(gp, step, now, rep);
            rep.sph_seconds += stages.add("integrate", t);
            rep.sph_iterations += 1;
            left -= step;
            if left <= 1e-6 * dtp {
                break;
            }
        }
    }

    /// The substep's emission (continuous in time), the particles' burning and the
    /// conversion of slow particles into the grid.
    #[allow(clippy::too_many_arguments)]
    fn emit_burn_convert(
        &mut self,
        gp: &GridParams,
        sp: &sph::SphParams,
        ts: f32,
        dtp: f32,
        first: bool,
        rep: &mut FrameReport,
        stages: &mut Stages,
    ) {
        // emission is continuous in time: each particle of this substep is born at
        // its own moment inside it and has flown the rest of it when it appears,
        // so a jet is a stream, not a stack of discs one substep apart
        let t = Instant::now();
        let born = self.particles.len();
        let frame_time = self.frame_time();
        for e in &mut self.emitters {
            rep.emitted += e.emit(
                &mut self.particles,
                self.frame + 1,
                first,
                ts,
                dtp,
                sp.r0,
                frame_time,
            );
        }
        // they have flown part of the substep: out of solids and sides like the rest
        self.confine(gp, born, ts + dtp, rep);
        rep.sph_seconds += stages.add("emit", t);
        if let Some(cb) = gp.combustion {
            let t = Instant::now();
            burn_particles(&mut self.particles, &mut self.grid, gp, &cb, dtp, sp.mass);
            rep.sph_seconds += stages.add("burn", t);
        }
        let t = Instant::now();
        if let Some(cp) = self.setup.coupling.convert {
            rep.converted += self.convert(gp, &cp);
        }
        rep.sph_seconds += stages.add("convert", t);
    }

    fn apply_sources(&mut self, gp: &GridParams, t: f32) {
        let d = gp.dims;
        // the projection already left solid faces at zero; only an injection (or a force
        // field, which zeroes them itself) can undo that
        if !self.setup.sources.iter().any(|s| active(t, s.start, s.end)) {
            return;
        }
        for src in &self.setup.sources {
            if !active(t, src.start, src.end) {
                continue;
            }
            for c in 0..d.len() {
                let (i, j, k) = d.ijk(c);
                if self.grid.solid[c] != 0 || !src.shape.contains(gp.cell_center(i, j, k)) {
                    continue;
                }
                self.grid.scalars[Channel::Smoke][c] += src.smoke_rate * gp.dt;
                let t = &mut self.grid.scalars[Channel::Temperature][c];
                *t = t.max(src.temperature);
                if src.fuel_rate != 0.0 && self.grid.scalars.has(Channel::Fuel) {
                    self.grid.scalars[Channel::Fuel][c] += src.fuel_rate * gp.dt;
                }
                if src.velocity != Vec3::ZERO {
                    for axis in 0..3 {
                        let fd = d.face(axis);
                        let mut hi = [i, j, k];
                        hi[axis] += 1;
                        let arr = self.grid.face_array_mut(axis);
                        arr[fd.idx(i, j, k)] = src.velocity[axis];
                        arr[fd.idx(hi[0], hi[1], hi[2])] = src.velocity[axis];
                    }
                }
            }
        }
        self.grid.zero_solid_faces(gp);
    }

    /// Leap-frog (kick then drift), obstacle collisions, domain sides.
    /// `now`: the time the step ends at (where moving obstacles are then).
    fn integrate(&mut self, gp: &GridParams, dt: f32, now: f32, rep: &mut FrameReport) {
        let ps = &mut self.particles;
        for i in 0..ps.len() {
            ps.v[i] += self.acc[i] * dt;
            ps.x[i] += ps.v[i] * dt;
            ps.age[i] += dt;
        }
        self.confine(gp, 0, now, rep);
    }

    /// Obstacle collisions and domain sides for particles `from..` at time `now`: pushed
    /// out of solids (where a moving solid is then, and given at least its normal
    /// velocity), stopped at closed sides, lost through open ones.
    fn confine(&mut self, gp: &GridParams, from: usize, now: f32, rep: &mut FrameReport) {
        let frame = f64::from(now / self.frame_time().max(1e-9));
        let ps = &mut self.particles;
        if let Some(shape) = &self.setup.particle_obstacles {
            let skin = 0.25 * gp.dx;
            if shape.moves() {
                let posed = shape.at(frame);
                sph::collide(ps, &posed, skin, from, |p| shape.velocity(p, frame));
            } else {
                sph::collide(ps, shape, skin, from, |_| Vec3::ZERO);
            }
        }
        // the box's sides: a sparse window's own sides inside it are passed freely
        let bx = &self.setup.grid;
        let lo = bx.origin;
        let hi = bx.origin + bx.extent();
        let mut keep = vec![true; ps.len()];
        let mut lost = 0;
        for ((kept, x), v) in keep[from..]
            .iter_mut()
            .zip(ps.x[from..].iter_mut())
            .zip(ps.v[from..].iter_mut())
        {
            for a in 0..3 {
                let (l, h) = (lo[a], hi[a]);
                let side = if x[a] < l {
                    Some(0)
                } else if x[a] > h {
                    Some(1)
                } else {
                    None
                };
                if let Some(s) = side {
                    if bx.boundary[2 * a + s] == Boundary::Open {
                        *kept = false;
                    } else {
                        x[a] = x[a].clamp(l, h);
                        v[a] = 0.0;
                    }
                }
            }
            if !*kept {
                lost += 1;
            }
        }
        if lost > 0 {
            ps.retain_mask(&keep);
        }
        rep.lost += lost;
    }

    /// Converts every particle slower than the threshold (and old enough), in order; the
    /// speeds are all taken before the first conversion changes the grid.
    fn convert(&mut self, gp: &GridParams, cp: &coupling::ConvertParams) -> usize {
        let vmin = cp.threshold * gp.dx / gp.dt;
        let masses = self.masses();
        let ps = &self.particles;
        let grid = &self.grid;
        let speed = |i: usize| match cp.criterion {
            coupling::SpeedCriterion::Relative => {
                (ps.v[i] - grid.velocity_at(gp, ps.x[i])).length()
            }
            coupling::SpeedCriterion::Absolute => ps.v[i].length(),
        };
        let keep: Vec<bool> = (0..ps.len())
            .map(|i| ps.age[i] < cp.min_age || speed(i) >= vmin)
            .collect();
        let mut count = 0;
        for (i, _) in keep.iter().enumerate().filter(|(_, k)| !**k) {
            coupling::convert_particle(
                &self.particles,
                i,
                &mut self.grid,
                gp,
                cp,
                masses,
                &mut self.transfer,
            );
            count += 1;
        }
        if count > 0 {
            self.particles.retain_mask(&keep);
        }
        count
    }
}

/// The far field of a sparse simulation's window (`grid::FarField`), where it is on and
/// the window leaves some of the box out.
fn far_field(
    box_: &GridParams,
    w: &Window,
    obstacles: Option<&Shape>,
) -> Option<super::grid::FarField> {
    let on = box_.sparse.is_some_and(|s| s.far_field);
    // the still obstacles (a moving one is left out of the far air)
    let still = obstacles.and_then(|o| {
        if o.moves() {
            o.split_moving().0
        } else {
            Some(o.clone())
        }
    });
    on.then(|| super::grid::FarField::new(box_, w.offset, w.dims, still.as_ref()))
        .flatten()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::coupling::{ConvertParams, CouplingParams, SpeedCriterion};
    use crate::sim::field::Dims;

    /// A particle above the threshold speed (2 m/s against 5 dx/Δt = 1.17 m/s) carried
    /// by gas that moves as it does: the fast part of the flow no longer, it is converted
    /// when the threshold is held against its speed through the gas, and kept when held
    /// against its speed over the ground; a particle crossing still gas is kept by both.
    #[test]
    fn the_relative_criterion_converts_particles_that_move_with_their_gas() {
        let grid = GridParams::new(Dims::new(12, 12, 12), 0.0078);
        let cp = |criterion| ConvertParams {
            threshold: 5.0,
            criterion,
            rt: 0.015,
            alpha: 0.6,
            beta: 0.2,
            min_age: 0.0,
        };
        let setup = SimulationSetup {
            sph: Some(crate::nodes::sph::defaults()),
            coupling: CouplingParams {
                drag: None,
                convert: None,
                cell_mass: 1.0,
            },
            ..SimulationSetup::grid_only(grid)
        };
        let at = Vec3::splat(6.0 * 0.0078);
        for (wind, criterion, converted) in [
            (2.0, SpeedCriterion::Relative, 1),
            (2.0, SpeedCriterion::Absolute, 0),
            (0.0, SpeedCriterion::Relative, 0),
            (0.0, SpeedCriterion::Absolute, 0),
        ] {
            let mut sim = Simulation::new(setup.clone());
            sim.grid.v.fill(wind);
            sim.particles.push(at, Vec3::new(0.0, 2.0, 0.0), 0.015, 0.0);
            let gp = sim.setup.grid.clone();
            let n = sim.convert(&gp, &cp(criterion));
            assert_eq!(n, converted, "wind {wind}, {criterion:?}");
            assert_eq!(sim.particles.len(), 1 - converted);
        }
    }

    /// The frame's output fields are made in the solver's cell temporaries (lent from the
    /// end of the frame's last step to the start of the next): whole after every frame,
    /// holding no memory of their own, and zeroed, not missing, after a failed frame.
    #[test]
    fn the_outputs_live_in_the_solvers_temporaries_between_frames() {
        let d = Dims::new(12, 10, 8);
        let mut gp = GridParams::new(d, 0.01);
        // (open sides and no solids: no blocked faces, whose runs the first step finds)
        gp.boundary = [Boundary::Open; 6];
        let mut sim = Simulation::new(SimulationSetup::grid_only(gp));
        let n = d.len();
        let fresh = sim.grid_bytes();
        for c in [5, 200, 700] {
            sim.grid.scalars[Channel::Smoke][c] = 1.0;
        }
        for _ in 0..3 {
            sim.step_frame().unwrap();
            // smoke and temperature: 4 bytes a cell each no longer held twice
            assert_eq!(fresh - sim.grid_bytes(), 8 * n);
            let m = sim.merged();
            assert_eq!(m.density().len(), n);
            // no particles: the output density is the grid's smoke
            assert_eq!(m.density(), &sim.grid.scalars[Channel::Smoke][..]);
            assert_eq!(m.channel(Channel::Temperature).map(<[f32]>::len), Some(n));
        }
        sim.grid.scalars[Channel::Smoke][17] = f32::NAN;
        // what a conversion and a divergence source would have left for the step
        sim.grid.effective_pressure.push((3, 0.5));
        sim.grid.divergence_target.push((4, 0.5));
        assert!(sim.step_frame().is_err());
        let m = sim.merged();
        assert_eq!(m.density().len(), n);
        assert!(m.density().iter().all(|&v| v == 0.0));
        // nor does the failed step's list by cell outlive it (a window may move)
        assert!(sim.grid.effective_pressure.is_empty() && sim.grid.divergence_target.is_empty());
    }
}
