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
use mg::hierarchy;
use rayon::prelude::*;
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

impl Default for SolveParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-5,
            max_iterations: 200,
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
}

impl PoissonSolver {
    /// `fluid[c] = 1` for cells that are unknowns (not solid).
    pub fn new(dims: Dims, fluid: &[u8], open: Sides) -> Self {
        let fluid = without_sealed_pockets(dims, fluid, &open);
        let (mut levels, transfers) = hierarchy(dims, &fluid, &open);
        // the finest level's b, x and r are the CG's r, z and q, lent for each V-cycle
        // (`precondition`)
        if let Some(l0) = levels.first_mut() {
            (l0.b, l0.x, l0.r) = (Vec::new(), Vec::new(), Vec::new());
        }
        let n = dims.len();
        Self {
            levels,
            transfers,
            open,
            r: vec![0.0; n],
            z: vec![0.0; n],
            s: vec![0.0; n],
            q: vec![0.0; n],
            dots: if dims.slab().is_multiple_of(SUM_CHUNK) {
                vec![0.0; n / SUM_CHUNK]
            } else {
                Vec::new()
            },
        }
    }

    /// Bytes of the hierarchy and the CG vectors (not the transfer tables, which are per
    /// row of a level, not per cell).
    pub fn bytes(&self) -> usize {
        let f = |v: &Vec<f32>| v.len() * 4;
        self.levels
            .iter()
            .map(|l| {
                l.fluid.len()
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
        !self.open.iter().any(|&o| o)
    }

    /// Solves `A p = b` starting from the given `p`. Entries of `b` outside the fluid are
    /// ignored; `p` is zero there on return.
    /// `b` is used as scratch: it is masked to the fluid (and, for a closed box, made
    /// mean-free) in place, which saves a copy of the right-hand side per solve.
    pub fn solve(&mut self, b: &mut [f32], p: &mut [f32], params: SolveParams) -> SolveStats {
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
        residual(lv.dims, &lv.diag, None, &lv.fluid, x, None, out, |_, _| ());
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

/// `fluid` less the sealed pockets: fluid regions (6-connected) that no open side bounds
/// have a singular system (their pressure is defined up to a constant, and a right-hand
/// side with a mean makes CG diverge), like air sealed between a coarse grid's solid
/// cells. They leave the system as a single sealed cell already does; their faces keep
/// the velocity advection gave them. With every side closed the largest region stays:
/// removing the mean fixes its constant.
fn without_sealed_pockets(d: Dims, fluid: &[u8], open: &Sides) -> Vec<u8> {
    // without a solid cell the fluid is one region, which keeps every cell (bounded by
    // an open side, or the largest when every side is closed): no fill to run
    if fluid.par_iter().all(|&f| f != 0) {
        return fluid.to_vec();
    }
    let n = d.len();
    let mut label = vec![u32::MAX; n];
    // per region: cells, and whether an open side bounds it
    let mut regions: Vec<(usize, bool)> = Vec::new();
    let mut stack = Vec::new();
    let len = [d.nx, d.ny, d.nz];
    let stride = [1, d.nx, d.nx * d.ny];
    for seed in 0..n {
        if fluid[seed] == 0 || label[seed] != u32::MAX {
            continue;
        }
        let id = regions.len() as u32;
        let (mut cells, mut open_side) = (0usize, false);
        label[seed] = id;
        stack.push(seed);
        while let Some(c) = stack.pop() {
            cells += 1;
            let (i, j, k) = d.ijk(c);
            let at = [i, j, k];
            for a in 0..3 {
                if at[a] == 0 {
                    open_side |= open[2 * a];
                } else if fluid[c - stride[a]] != 0 && label[c - stride[a]] == u32::MAX {
                    label[c - stride[a]] = id;
                    stack.push(c - stride[a]);
                }
                if at[a] + 1 == len[a] {
                    open_side |= open[2 * a + 1];
                } else if fluid[c + stride[a]] != 0 && label[c + stride[a]] == u32::MAX {
                    label[c + stride[a]] = id;
                    stack.push(c + stride[a]);
                }
            }
        }
        regions.push((cells, open_side));
    }
    let all_closed = !open.iter().any(|&o| o);
    // the first of the largest, so the choice does not depend on anything but the mask
    let largest = regions
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.0.cmp(&b.1.0).then(b.0.cmp(&a.0)))
        .map(|(i, _)| i as u32);
    fluid
        .iter()
        .zip(&label)
        .map(|(&f, &l)| {
            let kept = f != 0 && (regions[l as usize].1 || (all_closed && Some(l) == largest));
            u8::from(kept)
        })
        .collect()
}
