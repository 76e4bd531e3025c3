//! Pressure Poisson solve: matrix-free conjugate gradients preconditioned by one
//! geometric multigrid V-cycle (McAdams, Sifakis and Teran 2010 style), on the cell grid
//! with solid cells (Neumann) and open (p = 0) or closed domain sides.
//!
//! The operator is the unscaled 7-point `-Δ`: `(A p)_c = d_c p_c − Σ_fluid-nb p_nb`, where
//! `d_c` counts the neighbours that are fluid or an open domain side. Values in non-fluid
//! cells are kept at zero so the stencil needs no branches on cell type.
//!
//! By concern, as jet's MGPCG (Kim, fluid-engine-dev) splits it: `system` the level's
//! linear system and the operator, `rows` its row kernels, `smoother` the red-black
//! passes, `transfer` restriction and prolongation, `mg` the hierarchy and V-cycle, `cg`
//! the preconditioned CG; this module the solver, its settings and what a solve reports.

mod cg;
mod mg;
mod rows;
mod smoother;
mod system;
#[cfg(test)]
mod tests;
mod transfer;

use super::field::{Dims, SUM_CHUNK, det_dot, det_sum};
use mg::{Inputs, hierarchy, update};
use rayon::prelude::*;
pub use system::HELD;
use system::{Level, residual, residual_dot};
use transfer::Transfer;

/// Side flags: `open[2*axis + (0 for −, 1 for +)]`.
pub type Sides = [bool; 6];

/// Levels below this many cells are smoothed on the calling thread: their passes are
/// too short to pay for a parallel split (the result is the same either way).
const SERIAL_BELOW: usize = 1 << 15;

/// The fewest z-slabs of `d` a parallel task takes: a level under `SERIAL_BELOW` cells
/// is one task, run on the calling thread without waking the others.
fn serial_slabs(d: Dims) -> usize {
    SERIAL_BELOW.div_ceil(d.slab())
}

/// Settings of the solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveParams {
    /// Stop when ‖b − A p‖₂ / ‖b‖₂ falls below this (dot products in f64). Default 1e-5.
    pub tolerance: f64,
    /// Give up after this many CG iterations. Default 200.
    pub max_iterations: usize,
}

impl SolveParams {
    /// The grid node's defaults (its `pressure_tolerance` and `pressure_max_iterations`
    /// read them from here: one home).
    pub const DEFAULT_TOLERANCE: f64 = 1e-5;
    pub const DEFAULT_MAX_ITERATIONS: usize = 200;
}

impl Default for SolveParams {
    fn default() -> Self {
        Self {
            tolerance: Self::DEFAULT_TOLERANCE,
            max_iterations: Self::DEFAULT_MAX_ITERATIONS,
        }
    }
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveStats {
    pub iterations: usize,
    /// Final true relative residual ‖b − A p‖ / ‖b‖ (0 for b = 0).
    pub relative_residual: f64,
}

/// The solver with its hierarchy and scratch vectors; rebuilt when the solid mask changes.
#[derive(Debug, Clone)]
pub struct PoissonSolver {
    levels: Vec<Level>,
    transfers: Vec<Transfer>,
    open: Sides,
    /// CG vectors on the finest level.
    r: Vec<f32>,
    z: Vec<f32>,
    s: Vec<f32>,
    q: Vec<f32>,
    /// r·z per `SUM_CHUNK` chunk from the V-cycle's last pass (`smooth_dot`); empty where
    /// the finest slab is not a whole number of chunks (then r·z is its own pass).
    dots: Vec<f64>,
    /// What the levels were made from, once the solver has been rebuilt (a moving
    /// solid): the next rebuild redoes only what changed (`mg::update`).
    inputs: Option<Inputs>,
    /// Whether the finest level holds `HELD` cells (then the system is not singular
    /// even in a closed box).
    held: bool,
}

impl PoissonSolver {
    /// `fluid[c] = 1` for cells that are unknowns, 0 for solid ones, and [`HELD`] for
    /// cells held at a pressure the caller gives (Dirichlet cells inside the domain, as
    /// an open side is outside it: `A p = b` on the unknowns with the held cells counted
    /// in their neighbours' diagonals; the caller adds each held neighbour's pressure
    /// to a cell's `b`, and `p` is 0 at the held cells on return).
    pub fn new(dims: Dims, fluid: &[u8], open: Sides) -> Self {
        let mut s = Self::lent(dims, fluid, open);
        let n = dims.len();
        for v in [&mut s.r, &mut s.z, &mut s.s, &mut s.q] {
            *v = vec![0.0; n];
        }
        s
    }

    /// The solver of [`PoissonSolver::new`] without CG vectors of its own: each solve
    /// is lent four arrays of the grid's length by its caller (`solve_lent`), whose
    /// scratch is free while it runs (the grid solver's cell temporaries: 16 bytes a
    /// cell less). A plain `solve` on it makes four for that solve.
    pub fn lent(dims: Dims, fluid: &[u8], open: Sides) -> Self {
        debug_assert!(fluid.iter().all(|&f| f <= HELD), "a mask of 0, 1 and HELD");
        // (held cells always bound their region, so the pockets' removal keeps them all)
        let held = has_held(fluid);
        let fluid = without_sealed_pockets(dims, fluid, &open, held);
        let (mut levels, transfers, _) = hierarchy(dims, &fluid, &open, false);
        // the finest level's b, x and r are the CG's r, z and q, lent for each V-cycle
        // (`precondition`): only the coarse levels have their own
        for l in levels.iter_mut().skip(1) {
            l.take_vectors(None);
        }
        let n = dims.len();
        Self {
            levels,
            transfers,
            open,
            r: Vec::new(),
            z: Vec::new(),
            s: Vec::new(),
            q: Vec::new(),
            dots: if dims.slab().is_multiple_of(SUM_CHUNK) {
                vec![0.0; n / SUM_CHUNK]
            } else {
                Vec::new()
            },
            inputs: None,
            held,
        }
    }

    /// The solver for a new `fluid` mask of the same dims (a moving solid, every step):
    /// the same as [`PoissonSolver::new`], keeping the vectors it has (each pass writes
    /// them before reading), so the step does not fault in fresh pages for them. The
    /// first rebuild builds anew and keeps what the levels were made from; later ones
    /// redo only the cells the change touches on each level (`mg::update`: the same
    /// values, tested), unless a coarse level changes between the plain and the
    /// weighted operator.
    pub fn rebuild(&mut self, fluid: &[u8]) {
        debug_assert!(fluid.iter().all(|&f| f <= HELD), "a mask of 0, 1 and HELD");
        let dims = self.levels[0].dims;
        let held = has_held(fluid);
        let fluid = without_sealed_pockets(dims, fluid, &self.open, held);
        // held cells change from step to step where they are used (the sparse window's
        // tiles without gas): the hierarchy is built anew for them, not updated
        let update_from = if held || self.held {
            None
        } else {
            self.inputs.as_mut()
        };
        self.held = held;
        let fluid = match update_from {
            Some(inputs) => {
                if update(&mut self.levels, inputs, fluid, &self.open) {
                    for lv in &mut self.levels {
                        lv.find_spans();
                    }
                    return;
                }
                // (update keeps the new mask as the finest level's input)
                std::mem::take(&mut inputs.fluid[0])
            }
            None => fluid,
        };
        let (mut levels, transfers, inputs) = hierarchy(dims, &fluid, &self.open, !held);
        let mut old = std::mem::take(&mut self.levels);
        for (l, lv) in levels.iter_mut().enumerate().skip(1) {
            lv.take_vectors(old.get_mut(l));
        }
        self.levels = levels;
        self.transfers = transfers;
        self.inputs = (!held).then_some(inputs);
    }

    /// Bytes of the hierarchy and the CG vectors (not the transfer tables, which are per
    /// row of a level, not per cell).
    pub fn bytes(&self) -> usize {
        let f = |v: &Vec<f32>| v.len() * 4;
        self.levels
            .iter()
            .map(|l| {
                l.fluid.len()
                    + l.held.len()
                    + l.spans.len() * std::mem::size_of::<(usize, usize)>()
                    + l.diag.len()
                    + f(&l.x)
                    + f(&l.b)
                    + f(&l.r)
                    + l.weights
                        .as_ref()
                        .map_or(0, |w| w.w.iter().map(f).sum::<usize>() + f(&w.diag))
            })
            .sum::<usize>()
            + f(&self.r)
            + f(&self.z)
            + f(&self.s)
            + f(&self.q)
            + self.dots.len() * 8
            + self.inputs.as_ref().map_or(0, Inputs::bytes)
    }

    /// The grid it solves on.
    pub fn dims(&self) -> Dims {
        self.levels[0].dims
    }

    /// The sides it was built with open.
    pub fn open(&self) -> Sides {
        self.open
    }

    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    /// Cells that are unknowns of the system (fluid and not isolated).
    pub fn fluid(&self) -> &[u8] {
        &self.levels[0].fluid
    }

    /// True when no side is open: the system is singular (pressure up to a constant) and
    /// the right-hand side is projected onto the range.
    fn all_closed(&self) -> bool {
        !self.held && !self.open.iter().any(|&o| o)
    }

    /// Solves `A p = b` starting from the given `p`. Entries of `b` outside the fluid are
    /// ignored; `p` is zero there on return.
    /// `b` is used as scratch: it is masked to the fluid (and, for a closed box, made
    /// mean-free) in place, which saves a copy of the right-hand side per solve.
    pub fn solve(&mut self, b: &mut [f32], p: &mut [f32], params: SolveParams) -> SolveStats {
        let n = self.dims().len();
        if self.r.len() != n {
            // a solver that is lent its vectors, asked to solve on its own
            let mut own: [Vec<f32>; 4] = std::array::from_fn(|_| vec![0.0; n]);
            let [r, z, s, q] = &mut own;
            return self.solve_lent(b, p, params, [r, z, s, q]);
        }
        self.solve_owned(b, p, params)
    }

    /// [`PoissonSolver::solve`] with the CG's four vectors lent by the caller (each of
    /// the grid's length; what they hold is overwritten, and they come back holding
    /// scratch). The same arithmetic as with its own: the same bits.
    pub fn solve_lent(
        &mut self,
        b: &mut [f32],
        p: &mut [f32],
        params: SolveParams,
        lent: [&mut Vec<f32>; 4],
    ) -> SolveStats {
        let n = self.dims().len();
        assert!(
            lent.iter().all(|v| v.len() == n),
            "solve_lent: each lent vector must have one value per cell ({n})"
        );
        let mut lent = lent;
        let swap = |me: &mut Self, lent: &mut [&mut Vec<f32>; 4]| {
            for (mine, theirs) in [&mut me.r, &mut me.z, &mut me.s, &mut me.q]
                .into_iter()
                .zip(lent.iter_mut())
            {
                std::mem::swap(mine, *theirs);
            }
        };
        swap(self, &mut lent);
        let stats = self.solve_owned(b, p, params);
        swap(self, &mut lent);
        stats
    }

    fn solve_owned(&mut self, b: &mut [f32], p: &mut [f32], params: SolveParams) -> SolveStats {
        let d = self.levels[0].dims;
        assert!(
            b.len() == d.len() && p.len() == d.len(),
            "solve: b and p must have one value per cell ({})",
            d.len()
        );
        let fluid = &self.levels[0].fluid;
        b.par_iter_mut()
            .zip(p.par_iter_mut())
            .zip(fluid.par_iter())
            .with_min_len(4096)
            .for_each(|((bv, pv), &f)| {
                if f == 0 {
                    *bv = 0.0;
                    *pv = 0.0;
                }
            });
        if self.all_closed() {
            remove_mean(b, fluid);
        }
        let b = &*b;
        let bnorm = det_dot(b, b).sqrt();
        if bnorm == 0.0 {
            p.iter_mut().for_each(|v| *v = 0.0);
            return SolveStats::default();
        }
        // CG stops when its recurrence residual (f64 dots) reaches the tolerance; that
        // drifts from the true one in f32, so the true residual b − A p decides, and if
        // it is still above, CG restarts from it (rarely; why the recurrence aims at the
        // tolerance itself and not below it: BENCHMARKS.md).
        let mut it = 0;
        loop {
            let lv0 = &self.levels[0];
            let true_r = residual_dot(
                d,
                &lv0.diag,
                &lv0.fluid,
                &lv0.spans,
                p,
                Some(b),
                &mut self.r,
                None,
                &mut self.dots,
            )
            .sqrt()
                / bnorm;
            if true_r <= params.tolerance || it >= params.max_iterations {
                return SolveStats {
                    iterations: it,
                    relative_residual: true_r,
                };
            }
            let used = self.cg(p, bnorm, params.tolerance, params.max_iterations - it);
            if used == 0 {
                // breakdown (no descent direction): report what we have
                return SolveStats {
                    iterations: it,
                    relative_residual: true_r,
                };
            }
            it += used;
        }
    }

    /// `out = A x` on the finest level (for tests and diagnostics).
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        let lv = &self.levels[0];
        residual(
            lv.dims,
            &lv.diag,
            None,
            &lv.fluid,
            &lv.spans,
            x,
            None,
            out,
            |_, _| (),
        );
    }
}

fn remove_mean(v: &mut [f32], fluid: &[u8]) {
    let n = v.len();
    let count = det_sum(n, |i| fluid[i] as f64);
    if count == 0.0 {
        return;
    }
    let mean = (det_sum(n, |i| if fluid[i] != 0 { v[i] as f64 } else { 0.0 }) / count) as f32;
    for (x, &f) in v.iter_mut().zip(fluid) {
        if f != 0 {
            *x -= mean;
        }
    }
}

/// Whether an input mask holds a `HELD` cell.
fn has_held(fluid: &[u8]) -> bool {
    fluid.par_iter().any(|&f| f == HELD)
}

/// `fluid` less the sealed pockets: fluid regions (6-connected) that no open side or
/// held cell bounds
/// have a singular system (their pressure is defined up to a constant, and a right-hand
/// side with a mean makes CG diverge), like air sealed between a coarse grid's solid
/// cells. They leave the system as a single sealed cell already does; their faces keep
/// the velocity advection gave them. With every side closed the largest region stays:
/// removing the mean fixes its constant.
/// `held`: whether `fluid` holds a `HELD` cell.
fn without_sealed_pockets(d: Dims, fluid: &[u8], open: &Sides, held: bool) -> Vec<u8> {
    // without a solid cell the fluid is one region, which keeps every cell (bounded by
    // an open side, or the largest when every side is closed): no fill to run
    if fluid.par_iter().all(|&f| f != 0) {
        return fluid.to_vec();
    }
    // The regions as unions of runs (maximal rows of fluid along x): a run joins the
    // runs it overlaps in the rows below it along y and z. Far fewer runs than cells, so
    // this takes a pass over the mask (in parallel by row) and a union-find over the
    // runs instead of a flood fill cell by cell (a moving solid rebuilds every step).
    let (nx, ny, nz) = (d.nx, d.ny, d.nz);
    let row_runs: Vec<Vec<(u32, u32)>> = (0..ny * nz)
        .into_par_iter()
        .map(|r| {
            let row = &fluid[r * nx..(r + 1) * nx];
            let mut runs = Vec::new();
            let mut i = 0;
            while i < nx {
                if row[i] == 0 {
                    i += 1;
                    continue;
                }
                let start = i;
                while i < nx && row[i] != 0 {
                    i += 1;
                }
                runs.push((start as u32, i as u32));
            }
            runs
        })
        .collect();
    let mut first = Vec::with_capacity(row_runs.len() + 1);
    first.push(0usize);
    for r in &row_runs {
        first.push(first.last().unwrap() + r.len());
    }
    let runs: Vec<(u32, u32)> = row_runs.into_iter().flatten().collect();
    let mut parent: Vec<u32> = (0..runs.len() as u32).collect();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let up = parent[parent[x as usize] as usize];
            parent[x as usize] = up;
            x = up;
        }
        x
    }
    // joins the runs of rows `a` and `b` that share a face
    let join = |a: usize, b: usize, parent: &mut Vec<u32>| {
        let (ra, rb) = (first[a]..first[a + 1], first[b]..first[b + 1]);
        let (mut x, mut y) = (ra.start, rb.start);
        while x < ra.end && y < rb.end {
            let (p, q) = (runs[x], runs[y]);
            if p.0 < q.1 && q.0 < p.1 {
                let (u, v) = (root(parent, x as u32), root(parent, y as u32));
                // the smaller run index is the root: the same tree whatever the order
                if u != v {
                    let (lo, hi) = (u.min(v), u.max(v));
                    parent[hi as usize] = lo;
                }
            }
            if p.1 < q.1 { x += 1 } else { y += 1 }
        }
    };
    for k in 0..nz {
        for j in 0..ny {
            let r = j + ny * k;
            if j > 0 {
                join(r, r - 1, &mut parent);
            }
            if k > 0 {
                join(r, r - ny, &mut parent);
            }
        }
    }
    // per region (its root, the run with the first cell): cells and an open side
    let mut cells = vec![0usize; runs.len()];
    let mut open_side = vec![false; runs.len()];
    let mut run_root = vec![0u32; runs.len()];
    for k in 0..nz {
        for j in 0..ny {
            let r = j + ny * k;
            let row_side = (j == 0 && open[2])
                || (j + 1 == ny && open[3])
                || (k == 0 && open[4])
                || (k + 1 == nz && open[5]);
            for x in first[r]..first[r + 1] {
                let (a, b) = runs[x];
                let g = root(&mut parent, x as u32) as usize;
                run_root[x] = g as u32;
                cells[g] += (b - a) as usize;
                let held = fluid[r * nx + a as usize..r * nx + b as usize].contains(&HELD);
                open_side[g] |=
                    held || row_side || (a == 0 && open[0]) || (b as usize == nx && open[1]);
            }
        }
    }
    // (with held cells every region must touch one or an open side: none is kept for
    // its size, as the solve then takes no mean out)
    let all_closed = !open.iter().any(|&o| o) && !held;
    // the first of the largest (the region of the lowest cell among them), so the choice
    // does not depend on anything but the mask
    let largest = (0..runs.len())
        .filter(|&g| run_root[g] as usize == g)
        .max_by(|&a, &b| cells[a].cmp(&cells[b]).then(b.cmp(&a)));
    let kept: Vec<bool> = run_root
        .iter()
        .map(|&g| open_side[g as usize] || (all_closed && Some(g as usize) == largest))
        .collect();
    let mut out = vec![0u8; d.len()];
    out.par_chunks_mut(nx).enumerate().for_each(|(r, row)| {
        for x in first[r]..first[r + 1] {
            if kept[x] {
                let (a, b) = runs[x];
                let (a, b) = (a as usize, b as usize);
                row[a..b].copy_from_slice(&fluid[r * nx + a..r * nx + b]);
            }
        }
    });
    out
}
