//! The grid step (`GridSolver`): its stages in order, the solver's scratch memory, and
//! the pressure projection.

use super::*;
use crate::sim::channels;
use crate::sim::error::{SimError, check_finite, check_finite_cells};
use crate::sim::field::Dims;
use crate::sim::pressure::{HELD, PoissonSolver, SolveStats};
use crate::sim::stages::Stages;
use crate::sim::window::Tiles;
use rayon::prelude::*;
use std::time::Instant;

/// What one grid step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GridStepReport {
    pub pressure: SolveStats,
    /// max |∇·u| (1/s) after projection over cells untouched by effective pressure or
    /// divergence targets (neither in the cell nor in a face neighbour).
    pub max_divergence: f64,
    /// Volume (m³) of divergence targets the projection could not honour this step:
    /// all of them in a box closed on every side (the solve removes their mean), those
    /// in pockets sealed by solids (which leave the solve).
    pub cancelled_expansion: f64,
    /// The gas the moving solids' budget added or took next to them this step, as a
    /// fraction of the gas there (`budget.rs`; 0 while nothing moves).
    pub solid_budget: f64,
    /// Seconds per stage, in order.
    pub stages: Stages,
}

/// The length of the largest face array of `d`: the room every cell temporary is given,
/// so that it can hold a velocity component in turn (`GridSolver::advect`).
pub(super) fn face_room(d: Dims) -> usize {
    (0..3).map(|a| d.face(a).len()).max().unwrap_or(0)
}

/// Makes `v` `len` values long (new values zero) with room for `room`, reserving exactly:
/// a temporary that grows to a face array's length must not double its capacity.
pub(super) fn fit(v: &mut Vec<f32>, len: usize, room: usize) {
    if v.capacity() < room {
        v.reserve_exact(room - v.len());
    }
    v.resize(len, 0.0);
}

/// `list`'s values summed per cell into `out`, by cell: each cell's in the list's order
/// (a stable sort keeps it) from 0, as an array zeroed and added to in that order would
/// hold them. A step's lists are a few cells, not an array the grid's size.
fn sum_by_cell(out: &mut Vec<(u32, f32)>, list: &[(u32, f32)]) {
    out.clear();
    out.extend_from_slice(list);
    out.sort_by_key(|&(c, _)| c);
    out.dedup_by(|next, kept| {
        let same = next.0 == kept.0;
        if same {
            kept.1 += next.1;
        }
        same
    });
    for t in out.iter_mut() {
        t.1 += 0.0;
    }
}

/// The solid cells of `solid`, in cell order (each slab's in parallel).
fn solid_cells(d: Dims, solid: &[u8]) -> Vec<u32> {
    let parts: Vec<Vec<u32>> = solid
        .par_chunks(d.slab().max(1))
        .enumerate()
        .map(|(k, slab)| {
            let base = k * d.slab();
            (0..slab.len())
                .filter(|&n| slab[n] != 0)
                .map(|n| (base + n) as u32)
                .collect()
        })
        .collect();
    parts.concat()
}

/// Whether the cells nonzero in `solid` are `cells` (sorted): the same count and every
/// listed cell nonzero, slab by slab in parallel.
pub(super) fn same_solids(d: Dims, solid: &[u8], cells: &[u32]) -> bool {
    let slab = d.slab().max(1);
    let counts_match = solid.par_chunks(slab).enumerate().all(|(k, s)| {
        let base = k * slab;
        let lo = cells.partition_point(|&c| (c as usize) < base);
        let hi = cells.partition_point(|&c| (c as usize) < base + s.len());
        let listed = &cells[lo..hi];
        let count = s.iter().map(|&v| usize::from(v != 0)).sum::<usize>();
        count == listed.len() && listed.iter().all(|&c| s[c as usize - base] != 0)
    });
    counts_match && cells.last().is_none_or(|&c| (c as usize) < solid.len())
}

/// How many cell temporaries the solver keeps (at least four; two per channel).
pub(super) const CELL_TMP: usize = if 2 * channels::COUNT > 4 {
    2 * channels::COUNT
} else {
    4
};

/// The grid solver: owns its parameters, the Poisson hierarchy and scratch arrays only.
#[derive(Debug, Clone)]
pub struct GridSolver {
    pub params: GridParams,
    pub(super) poisson: PoissonSolver,
    /// The solid cells of the mask the hierarchy was built for (cells nonzero in it: all
    /// the build depends on; `same_solids` holds a mask to it instead of a copy of the
    /// mask), where advection's results are cleared.
    pub(super) solid_cells: Vec<u32>,
    /// Stencil base of each backtraced point (u32, seen through `bytemuck`), one per
    /// sample of the largest layout; f32 so that it can be lent to the pressure solve
    /// as one of its CG vectors (`project_built`).
    pub(super) bases: Vec<f32>,
    /// Cell temporaries, each with room for a face array: two per channel for
    /// advection, which then holds the new velocity in them; the curl; the projection's
    /// right-hand side and total pressure.
    pub(super) cell_tmp: [Vec<f32>; CELL_TMP],
    /// How many of `cell_tmp` are in use (two per channel present, at least four).
    temps: usize,
    /// The step's divergence targets summed per cell, by cell (`projection_rhs`).
    pub(super) targets: Vec<(u32, f32)>,
    /// The step's effective pressure (eq 13) summed per cell, by cell (`projection_rhs`).
    pub(super) effective: Vec<(u32, f32)>,
    /// The faces `zero_solid_faces` zeroes, per axis (`blocked_runs`), for the solid mask
    /// `solid_cells` and the closed sides `blocked_closed` (None: not yet found).
    pub(super) blocked: [Vec<(u32, u32)>; 3],
    pub(super) blocked_closed: Option<[bool; 6]>,
    /// A sparse window's far field (`far.rs`): the ghost pressures of its sides inside
    /// the box; None for the whole box, or where it is off (`Sparse::far_field`).
    pub far: Option<FarField>,
    /// The window's tiles that are simulated (`window::tiles_requested`); the others are held
    /// at the far field's pressure and velocity. None: every cell is simulated.
    tiles: Option<Tiles>,
    /// With `tiles`: the Poisson solver's input mask (0 solid, 1 fluid, `HELD`) it was
    /// built on; empty without.
    input: Vec<u8>,
    /// Whether `tiles` changed since the solver was built for them.
    tiles_changed: bool,
}

impl GridSolver {
    pub fn new(params: GridParams, state: &GridState) -> Self {
        let d = params.dims;
        let fluid: Vec<u8> = state.solid.iter().map(|&s| u8::from(s == 0)).collect();
        // its CG vectors are lent by the solver's scratch at each solve (`project_built`)
        let poisson = PoissonSolver::lent(d, &fluid, params.open_sides());
        let temps = (2 * state.scalars.count()).max(4);
        Self {
            poisson,
            solid_cells: solid_cells(d, &state.solid),
            bases: vec![0.0; face_room(d)],
            // two per channel present (absent channels' pairs stay empty), at least four
            temps,
            cell_tmp: std::array::from_fn(|i| {
                if i < temps {
                    // a zeroed allocation (pages zeroed when first touched) with room
                    let mut t = vec![0.0; face_room(d)];
                    t.truncate(d.len());
                    t
                } else {
                    Vec::new()
                }
            }),
            blocked: Default::default(),
            blocked_closed: None,
            far: None,
            tiles: None,
            input: Vec::new(),
            tiles_changed: false,
            targets: Vec::new(),
            effective: Vec::new(),
            params,
        }
    }

    /// Makes the frame's output fields (`Merged::reset_with`) on the cell temporaries,
    /// free from the end of a step until the next, which takes them back
    /// (`reclaim_output`): the output holds no arrays of its own (8 bytes a cell for
    /// the Jet's two channels).
    pub fn lend_output(&mut self, merged: &mut Merged, fire: bool) {
        merged.reset_with(self.params.dims.len(), fire, &mut self.cell_tmp);
    }

    /// Takes back what `lend_output` lent, before a step: the output's arrays fill the
    /// empty cell temporaries (fresh ones where the output was replaced), and the
    /// output is left empty until the step's end makes it again.
    pub fn reclaim_output(&mut self, merged: &mut Merged) {
        let d = self.params.dims;
        let (n, room) = (d.len(), face_room(d));
        let mut back = std::mem::take(&mut merged.fields);
        let mut given = back
            .iter_mut()
            .map(|(_, v)| std::mem::take(v))
            .filter(|v| !v.is_empty());
        for t in self.cell_tmp.iter_mut().take(self.temps) {
            if t.is_empty() {
                *t = given.next().unwrap_or_else(|| {
                    // a zeroed allocation with room, as `new` makes them
                    let mut t = vec![0.0; room];
                    t.truncate(n);
                    t
                });
                fit(t, n, room);
            }
        }
    }

    /// Bytes of its Poisson solver's levels (part of `bytes`).
    pub fn poisson_bytes(&self) -> usize {
        self.poisson.bytes()
    }

    /// Bytes of the solver's hierarchy and scratch.
    pub fn bytes(&self) -> usize {
        self.poisson.bytes()
            + self.solid_cells.len() * 4
            + self.bases.len() * 4
            // the room each temporary is given (`face_room`), not its capacity, which a
            // restored state's arrays lack until their first step: the same count
            // whatever the run's history
            + self.cell_tmp.iter().filter(|t| !t.is_empty()).count()
                * face_room(self.params.dims)
                * 4
            + self.blocked.iter().map(|b| b.len() * 8).sum::<usize>()
            + self.far.as_ref().map_or(0, FarField::bytes)
            + self.input.len()
    }

    /// Rebuilds the solver for a changed solid mask, and the blocked-face runs for
    /// changed closed sides.
    /// Whether it rebuilt.
    pub(super) fn ensure_built(&mut self, s: &GridState) -> bool {
        let d = self.params.dims;
        let solids = s.solid.len() != d.len() || !same_solids(d, &s.solid, &self.solid_cells);
        let rebuild = solids || self.tiles_changed;
        if rebuild {
            // what depends on the mask; the scratch buffers are kept (each pass writes
            // them before reading), so a moving solid does not reallocate them each step
            let fluid: Vec<u8> = match &self.tiles {
                Some(t) => t.input(&s.solid),
                None => s.solid.par_iter().map(|&c| u8::from(c == 0)).collect(),
            };
            self.input = if self.tiles.is_some() {
                fluid.clone()
            } else {
                Vec::new()
            };
            self.tiles_changed = false;
            if self.poisson.dims() == d && self.poisson.open() == self.params.open_sides() {
                self.poisson.rebuild(&fluid);
            } else {
                self.poisson = PoissonSolver::lent(d, &fluid, self.params.open_sides());
            }
            if solids {
                self.solid_cells = solid_cells(d, &s.solid);
                self.blocked_closed = None;
            }
        }
        self.refresh_blocked(&s.solid);
        rebuild
    }

    /// Holds the window's tiles that `tiles` leaves off at the far field's pressure and
    /// velocity from the next projection on (None: every cell simulated again). Needs
    /// the far field; the solver is rebuilt where they changed.
    pub fn set_tiles(&mut self, tiles: Option<Tiles>) {
        let tiles = tiles.filter(|t| t.dims == self.params.dims && self.far.is_some());
        if tiles != self.tiles {
            self.tiles = tiles;
            self.tiles_changed = true;
        }
    }

    /// Cells held at the far field (`set_tiles`) in the solver as last built.
    pub fn held_cells(&self) -> usize {
        self.input.par_iter().filter(|&&c| c == HELD).count()
    }

    /// Finds `blocked` where the solid mask (`solid`, the one built for) or the closed
    /// sides changed.
    pub(super) fn refresh_blocked(&mut self, solid: &[u8]) {
        let closed = self.params.boundary.map(|b| b == Boundary::Closed);
        if self.blocked_closed != Some(closed) {
            let d = self.params.dims;
            let mask = &mut self.cell_tmp[0];
            self.blocked = [0, 1, 2].map(|a| blocked_runs(d, a, solid, closed, mask));
            self.blocked_closed = Some(closed);
        }
    }

    /// One grid step (§3.4 step 3): burning and body forces, advection, temperature
    /// diffusion, projection with the effective pressure. Clears the frame accumulators.
    /// `cell_mass`: the fluid mass of a cell (the coupling's m_g; 1 without particles),
    /// which the heat of burning is spread over.
    pub fn step(&mut self, s: &mut GridState, cell_mass: f32) -> Result<GridStepReport, SimError> {
        let t = Instant::now();
        let rebuilt = self.ensure_built(s);
        let mut rep = GridStepReport::default();
        if rebuilt {
            // a moving solid changes the mask each step: the solver is rebuilt for it
            rep.stages.add("rebuild", t);
        }
        let mut stage = |name: &'static str, t: Instant| {
            rep.stages.add(name, t);
        };

        let t = Instant::now();
        if self.params.combustion.is_some() {
            self.burn(s, cell_mass);
        }
        // sources, conversion and burning wrote the channels: catch their NaN by name
        for (c, f) in s.scalars.iter() {
            check_finite("forces", c.name, f)?;
        }
        check_finite_cells("forces", "effective_pressure", &s.effective_pressure)?;
        self.body_forces(s);
        zero_blocked(&self.blocked, s);
        for (a, name) in ["u", "v", "w"].iter().enumerate() {
            check_finite("forces", name, s.face_array(a))?;
        }
        stage("forces", t);

        let t = Instant::now();
        rep.solid_budget = self.advect(s);
        zero_blocked(&self.blocked, s);
        for (a, name) in ["u", "v", "w"].iter().enumerate() {
            check_finite("advection", name, s.face_array(a))?;
        }
        for (c, f) in s.scalars.iter() {
            check_finite("advection", c.name, f)?;
        }
        stage("advection", t);

        let t = Instant::now();
        self.diffuse(s);
        self.decay(s);
        for (c, f) in s.scalars.iter() {
            if self.params.rate(c.diffusion) > 0.0 || self.params.rate(c.decay) > 0.0 {
                check_finite("diffusion", c.name, f)?;
            }
        }
        stage("diffusion", t);

        let t = Instant::now();
        rep.cancelled_expansion = self.cancelled_expansion(s);
        let (solve, maxdiv) = self.project_built(s);
        check_finite("projection", "pressure", &s.pressure)?;
        for (a, name) in ["u", "v", "w"].iter().enumerate() {
            check_finite("projection", name, s.face_array(a))?;
        }
        // a sparse window's far field on a line of its own, out of the projection's time
        let far = self.far.as_ref().map_or(0.0, |f| f.seconds);
        rep.stages
            .push("projection", t.elapsed().as_secs_f64() - far);
        if far > 0.0 {
            rep.stages.push("far_field", far);
        }
        rep.pressure = solve;
        rep.max_divergence = maxdiv;
        s.effective_pressure.clear();
        s.divergence_target.clear();
        Ok(rep)
    }

    /// Pressure projection with the effective pressure of eq 13: solve `A p = b`, then
    /// subtract `Δt/dx ∇(p + Δp)` from the face velocities. Returns the solve statistics
    /// and the largest remaining divergence over cells without effective pressure.
    pub fn project(&mut self, s: &mut GridState) -> (SolveStats, f64) {
        self.ensure_built(s);
        self.project_built(s)
    }

    /// `project` once the solver is built for `s`'s solids (`ensure_built`).
    pub(super) fn project_built(&mut self, s: &mut GridState) -> (SolveStats, f64) {
        self.projection_rhs(s);
        // the CG's vectors: the three other cell temporaries and the advection's bases,
        // all free until the next step (the gradient's total is written after the solve)
        let [rhs, t1, t2, t3, ..] = &mut self.cell_tmp;
        if let Some(far) = &mut self.far {
            let (p, t) = (&self.params, Instant::now());
            let held = self.tiles.as_ref().map(|t| (&self.input[..], t));
            far.apply(rhs, s, self.poisson.fluid(), held, (p.dx, p.dt), p.pressure);
            far.seconds = t.elapsed().as_secs_f64();
        }
        let d = self.params.dims;
        let (n, room) = (d.len(), face_room(d));
        for t in [&mut *t1, &mut *t2, &mut *t3, &mut self.bases] {
            fit(t, n, room);
        }
        let stats = self.poisson.solve_lent(
            rhs,
            &mut s.pressure,
            self.params.pressure,
            [t1, t2, t3, &mut self.bases],
        );
        fit(&mut self.bases, room, room);
        self.subtract_gradient(s);
        if let Some(far) = &mut self.far {
            let t = Instant::now();
            if let Some(tiles) = &self.tiles {
                far.fill_held(s, &self.input, tiles);
                zero_blocked(&self.blocked, s);
            }
            far.after(s);
            far.seconds += t.elapsed().as_secs_f64();
        }
        (stats, self.max_divergence(s))
    }

    /// Volume (m³) the step's divergence targets ask for that the solve cannot give:
    /// every target when no side is open (a closed box cannot grow; the solve takes the
    /// mean of its right-hand side out), and targets in cells outside the solve's fluid
    /// that are not solid (pockets sealed by solids). Summed in f64 in the targets' order.
    fn cancelled_expansion(&self, s: &GridState) -> f64 {
        let p = &self.params;
        let all_closed = !p.open_sides().iter().any(|&o| o);
        let volume = (p.dx as f64).powi(3) * p.dt as f64;
        s.divergence_target
            .iter()
            .filter(|&&(c, _)| {
                let c = c as usize;
                let fluid = self.poisson.fluid()[c] != 0;
                let held = self.input.get(c) == Some(&HELD);
                let sealed = !fluid && s.solid[c] == 0 && !held;
                sealed || (all_closed && fluid)
            })
            .map(|&(_, dv)| dv as f64 * volume)
            .sum()
    }

    /// The divergence targets summed per cell (`targets`, by cell), and the pressure
    /// system's right-hand side into the first cell temporary (free until the next step).
    fn projection_rhs(&mut self, s: &GridState) {
        let p = &self.params;
        let d = p.dims;
        let (dx, dt) = (p.dx, p.dt);
        let fluid = self.poisson.fluid();
        sum_by_cell(&mut self.targets, &s.divergence_target);
        sum_by_cell(&mut self.effective, &s.effective_pressure);
        let [rhs, ..] = &mut self.cell_tmp;
        let (u, v, w) = (&s.u, &s.v, &s.w);
        rhs.par_chunks_mut(d.slab())
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..d.ny {
                    let flux_out = flux_row(d, u, v, w, j, k);
                    for i in 0..d.nx {
                        let c = d.idx(i, j, k);
                        // A p = −(dx/Δt)(flux − target·dx), the targets' cells below
                        slab[j * d.nx + i] = if fluid[c] != 0 {
                            -(dx / dt) * flux_out(i)
                        } else {
                            0.0
                        };
                    }
                }
            });
        for &(c, t) in &self.targets {
            let c = c as usize;
            if fluid[c] != 0 {
                let (i, j, k) = d.ijk(c);
                rhs[c] = -(dx / dt) * (flux_row(d, u, v, w, j, k)(i) - t * dx);
            }
        }
    }

    /// u −= Δt/dx ∇(solved + effective pressure), the total pressure in the fourth cell
    /// temporary; faces against solids and closed sides zeroed.
    fn subtract_gradient(&mut self, s: &mut GridState) {
        let p = &self.params;
        let d = p.dims;
        let (dx, dt) = (p.dx, p.dt);
        let fluid = self.poisson.fluid();
        let [_, _, _, total, ..] = &mut self.cell_tmp;
        // p + Δp: Δp is zero but in the few cells of `effective` (p + 0.0 is what an
        // array of zeros gave)
        total
            .par_iter_mut()
            .zip(s.pressure.par_iter())
            .zip(fluid.par_iter())
            .with_min_len(4096)
            .for_each(|((t, a), &f)| *t = if f != 0 { a + 0.0 } else { 0.0 });
        for &(c, e) in &self.effective {
            let c = c as usize;
            if fluid[c] != 0 {
                total[c] = s.pressure[c] + e;
            }
        }
        let total = &*total;
        let scale = dt / dx;
        let open = p.open_sides();
        let far = self.far.as_ref();
        let held = (!self.input.is_empty()).then_some(&self.input[..]);
        for axis in 0..3 {
            for_each_face_row(
                d,
                axis,
                s.face_array_mut(axis),
                |faces, lo, hi| {
                    let n = faces.len();
                    let (fl, fh) = (&fluid[lo..lo + n], &fluid[hi..hi + n]);
                    let (tl, th) = (&total[lo..lo + n], &total[hi..hi + n]);
                    let Some((h, far)) = held.zip(far) else {
                        for (i, o) in faces.iter_mut().enumerate() {
                            let g = *o - scale * (th[i] - tl[i]);
                            // fluid on both sides: the gradient; fluid on one side: a
                            // face against a solid, no flow through it; none: untouched
                            *o = if (fl[i] & fh[i]) != 0 {
                                g
                            } else if (fl[i] | fh[i]) != 0 {
                                0.0
                            } else {
                                *o
                            };
                        }
                        return;
                    };
                    // with held cells: a face between fluid and a held cell takes the
                    // gradient to the far field's pressure there (a held cell's total
                    // is 0); the faces of held cells alone are the far field's
                    // (`FarField::fill_held`, after)
                    let (hl, hh) = (&h[lo..lo + n], &h[hi..hi + n]);
                    for (i, o) in faces.iter_mut().enumerate() {
                        *o = if (fl[i] & fh[i]) != 0 {
                            *o - scale * (th[i] - tl[i])
                        } else if fl[i] != 0 && hh[i] == HELD {
                            *o - scale * (far.cell_pressure(hi + i) - tl[i])
                        } else if fh[i] != 0 && hl[i] == HELD {
                            *o - scale * (th[i] - far.cell_pressure(lo + i))
                        } else if (fl[i] | fh[i]) != 0 {
                            0.0
                        } else {
                            *o
                        };
                    }
                },
                |o, c, upper| {
                    let side = 2 * axis + usize::from(upper);
                    if open[side] && fluid[c] != 0 {
                        // the pressure beyond: ambient (0), or the far field's
                        let beyond = far.map_or(0.0, |f| f.ghost(side, c));
                        if upper {
                            *o += scale * (total[c] - beyond);
                        } else {
                            *o -= scale * (total[c] - beyond);
                        }
                    }
                },
            );
        }
        zero_blocked(&self.blocked, s);
    }

    /// max |∇·u| (1/s) over the fluid cells that neither carry effective pressure or a
    /// divergence target (`targets`) nor have a face neighbour that does.
    fn max_divergence(&mut self, s: &GridState) -> f64 {
        let d = self.params.dims;
        let dx = self.params.dx;
        let fluid = self.poisson.fluid();
        let (u, v, w) = (&s.u, &s.v, &s.w);
        // Δp in a cell also changes the flux of its six neighbours (u −= Δt/dx ∇Δp), so a
        // cell is excluded when it or a face neighbour carries effective pressure or a
        // divergence target: the touched cells as 0/1 into the advection's base scratch,
        // then per row their union with the neighbours' (row loops that vectorise)
        let touched: &mut [u32] = bytemuck::cast_slice_mut(&mut self.bases[..d.len()]);
        touched
            .par_iter_mut()
            .with_min_len(4096)
            .for_each(|t| *t = 0);
        for &(c, g) in self.effective.iter().chain(&self.targets) {
            if g != 0.0 {
                touched[c as usize] = 1;
            }
        }
        let touched = &*touched;
        let nx = d.nx;
        // by rows (max is order independent, so any split gives the same value; the max
        // of the f32 values is the max of their f64 conversions)
        (0..d.nz)
            .into_par_iter()
            .map_init(
                || vec![0u32; nx],
                |near, k| {
                    let mut m = 0.0f32;
                    for j in 0..d.ny {
                        let c0 = d.idx(0, j, k);
                        let t = &touched[c0..c0 + nx];
                        near.copy_from_slice(t);
                        for i in 1..nx {
                            near[i] |= t[i - 1];
                        }
                        for i in 0..nx - 1 {
                            near[i] |= t[i + 1];
                        }
                        let others = [
                            (j > 0).then(|| c0 - nx),
                            (j + 1 < d.ny).then(|| c0 + nx),
                            (k > 0).then(|| c0 - d.slab()),
                            (k + 1 < d.nz).then(|| c0 + d.slab()),
                        ];
                        for c in others.into_iter().flatten() {
                            for (n, &o) in near.iter_mut().zip(&touched[c..c + nx]) {
                                *n |= o;
                            }
                        }
                        let flux_out = flux_row(d, u, v, w, j, k);
                        let fl = &fluid[c0..c0 + nx];
                        for i in 0..nx {
                            if fl[i] != 0 && near[i] == 0 {
                                m = m.max((flux_out(i) / dx).abs());
                            }
                        }
                    }
                    m as f64
                },
            )
            .reduce(|| 0.0, f64::max)
    }
}
