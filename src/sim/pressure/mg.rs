//! The multigrid preconditioner: the level hierarchy and one symmetric V-cycle
//! (red-black smoothing, restriction of the residual, the coarse correction and its
//! prolongation), M⁻¹ of the CG in `cg`.

use super::smoother::{Pass, passes, smooth, smooth_dot};
use super::system::Level;
use super::transfer::{Coarse, Transfer, restrict};
use super::{PoissonSolver, Sides};
use crate::sim::field::Dims;
use rayon::prelude::*;

/// Red-black sweeps (a black then a red pass each) before and after the coarse
/// correction on each level, and on the coarsest level, which they solve.
const SWEEPS: usize = 2;
const COARSE_SWEEPS: usize = 24;

/// The level hierarchy on `fluid` and the transfer tables between consecutive levels:
/// each coarse level has half the cells per axis (rounded up), down to a level with 4
/// cells along an axis or 512 cells in all. The levels have no vectors yet
/// (`Level::take_vectors`).
pub(super) fn hierarchy(dims: Dims, fluid: &[u8], open: &Sides) -> (Vec<Level>, Vec<Transfer>) {
    let mut levels = vec![Level::new(dims, fluid.to_vec(), open)];
    let mut transfers = Vec::new();
    loop {
        let f = levels.last().unwrap();
        let fd = f.dims;
        if fd.nx.min(fd.ny).min(fd.nz) <= 4 || fd.len() <= 512 {
            break;
        }
        let cd = Dims::new(fd.nx.div_ceil(2), fd.ny.div_ceil(2), fd.nz.div_ceil(2));
        // A coarse cell is fluid when any of its children is (cell by cell, in parallel:
        // a moving solid rebuilds the hierarchy every step).
        // (and `whole` when all of them are)
        let (cf, whole): (Vec<u8>, Vec<u8>) = (0..cd.len())
            .into_par_iter()
            .map(|c| {
                let (ci, cj, ck) = cd.ijk(c);
                let (mut any, mut all) = (false, true);
                for k in 2 * ck..(2 * ck + 2).min(fd.nz) {
                    for j in 2 * cj..(2 * cj + 2).min(fd.ny) {
                        for i in 2 * ci..(2 * ci + 2).min(fd.nx) {
                            let fl = f.fluid[fd.idx(i, j, k)] != 0;
                            any |= fl;
                            all &= fl;
                        }
                    }
                }
                (u8::from(any), u8::from(all))
            })
            .unzip();
        transfers.push(Transfer::new(fd, cd));
        let lv = match f.coarse_weights(cd, &cf, &whole, open) {
            Some(w) => Level::weighted(cd, cf, w),
            None => Level::new(cd, cf, open),
        };
        levels.push(lv);
    }
    (levels, transfers)
}

impl PoissonSolver {
    /// Applies `x = M⁻¹ r` (one symmetric V-cycle) using the finest level's `b` as input;
    /// with `dots`, also b·x per chunk as `smooth_dot` forms it (finest level only).
    pub(super) fn vcycle(&mut self, l: usize, dots: Option<&mut [f64]>) {
        let last = self.levels.len() - 1;
        let lv = &mut self.levels[l];
        // x starts at zero, so the first red pass is b/d on red cells (Pass::FirstRed)
        if l == last {
            smooth(
                lv,
                &passes::<{ 2 * COARSE_SWEEPS }>(Some(Pass::FirstRed), None),
            );
            // the first sequence ended on black: go on from red (a second black pass
            // in a row would recompute the same values)
            smooth_dot(
                lv,
                &passes::<{ 2 * COARSE_SWEEPS - 1 }>(Some(Pass::Colour(0)), None),
                dots,
            );
            return;
        }
        smooth(
            lv,
            &passes::<{ 2 * SWEEPS + 1 }>(Some(Pass::FirstRed), Some(Pass::Residual)),
        );
        // restrict r (fine) into b (coarse)
        {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&fine[l], &mut coarse[0]);
            restrict(&self.transfers[l], f.dims, c.dims, &f.r, &c.fluid, &mut c.b);
        }
        self.vcycle(l + 1, None);
        // post-smoothing, whose first pass adds the prolonged coarse x into the fine x
        {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&mut fine[l], &coarse[0]);
            let coarse = Coarse {
                t: &self.transfers[l],
                dims: c.dims,
                x: &c.x,
            };
            smooth_dot(
                f,
                &passes::<{ 2 * SWEEPS + 1 }>(Some(Pass::Prolong(coarse)), None),
                dots,
            );
        }
    }
}
