//! The multigrid preconditioner: the level hierarchy and one symmetric V-cycle
//! (red-black smoothing, restriction of the residual, the coarse correction and its
//! prolongation), M⁻¹ of the CG in `cg`.

use super::smoother::{Pass, passes, smooth, smooth_dot};
use super::system::{HELD, Level, WHOLE, Weights, plain_diag, plain_face_weight, weighted_diag};
use super::transfer::{Coarse, Transfer, restrict};
use super::{PoissonSolver, Sides};
use crate::sim::field::Dims;
use rayon::prelude::*;

/// Red-black sweeps (a black then a red pass each) before and after the coarse
/// correction on each level, and on the coarsest level, which they solve.
const SWEEPS: usize = 2;
const COARSE_SWEEPS: usize = 24;

/// What each level of a hierarchy was made from, kept by a solver that is rebuilt
/// (a moving solid) so the next rebuild can redo only the cells that changed
/// (`update`).
#[derive(Debug, Clone)]
pub(super) struct Inputs {
    /// Per level, the cells offered as fluid (before those without an open face leave).
    pub(super) fluid: Vec<Vec<u8>>,
    /// Per level, the faces whose fraction differs from the plain operator's (0 on a
    /// plain level).
    inexact: Vec<usize>,
}

impl Inputs {
    pub(super) fn bytes(&self) -> usize {
        self.fluid.iter().map(Vec::len).sum::<usize>() + self.inexact.len() * 8
    }
}

/// Coarse cell c of `cd`, made from level `f`: its input (1 where any of its children
/// is fluid, else `HELD` where one is held, else 0), and what all of them are (`WHOLE`
/// fluid, `HELD` every one, else 0).
#[inline(always)]
fn coarsen(f: &Level, cd: Dims, c: usize) -> (u8, u8) {
    let fd = f.dims;
    let (ci, cj, ck) = cd.ijk(c);
    let (mut any, mut all, mut held, mut all_held) = (false, true, false, true);
    for k in 2 * ck..(2 * ck + 2).min(fd.nz) {
        for j in 2 * cj..(2 * cj + 2).min(fd.ny) {
            for i in 2 * ci..(2 * ci + 2).min(fd.nx) {
                let n = fd.idx(i, j, k);
                let fl = f.fluid[n] != 0;
                let h = f.held.get(n) == Some(&HELD);
                any |= fl;
                all &= fl;
                held |= h;
                all_held &= h;
            }
        }
    }
    let input = if any {
        1
    } else if held {
        HELD
    } else {
        0
    };
    let whole = if all {
        WHOLE
    } else if all_held {
        HELD
    } else {
        0
    };
    (input, whole)
}

/// The dims of the level below `fd`.
fn coarser(fd: Dims) -> Option<Dims> {
    (fd.nx.min(fd.ny).min(fd.nz) > 4 && fd.len() > 512)
        .then(|| Dims::new(fd.nx.div_ceil(2), fd.ny.div_ceil(2), fd.nz.div_ceil(2)))
}

/// The level hierarchy on `fluid` and the transfer tables between consecutive levels:
/// each coarse level has half the cells per axis (rounded up), down to a level with 4
/// cells along an axis or 512 cells in all. The levels have no vectors yet
/// (`Level::take_vectors`). With `inputs`, also what `update` needs (else their
/// counts of inexact faces are only 0 or 1: a solver built once need not count).
pub(super) fn hierarchy(
    dims: Dims,
    fluid: &[u8],
    open: &Sides,
    inputs_wanted: bool,
) -> (Vec<Level>, Vec<Transfer>, Inputs) {
    let mut levels = vec![Level::new(dims, fluid.to_vec(), open)];
    let mut transfers = Vec::new();
    let mut inputs = Inputs {
        fluid: if inputs_wanted {
            vec![fluid.to_vec()]
        } else {
            Vec::new()
        },
        inexact: vec![0],
    };
    while let Some(cd) = coarser(levels.last().unwrap().dims) {
        let f = levels.last().unwrap();
        // A coarse cell is fluid when any of its children is (cell by cell, in parallel),
        // and `whole` when all of them are.
        let (cf, whole): (Vec<u8>, Vec<u8>) = (0..cd.len())
            .into_par_iter()
            .map(|c| coarsen(f, cd, c))
            .unzip();
        transfers.push(Transfer::new(f.dims, cd));
        if inputs_wanted {
            inputs.fluid.push(cf.clone());
        }
        let lv = match f.coarse_weights(cd, &cf, &whole, open, inputs_wanted) {
            Some((w, inexact)) => {
                inputs.inexact.push(inexact);
                Level::weighted(cd, cf, w)
            }
            None => {
                inputs.inexact.push(0);
                Level::new(cd, cf, open)
            }
        };
        levels.push(lv);
    }
    (levels, transfers, inputs)
}

/// A box of cells: from `lo` to `hi` (exclusive) per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Region {
    lo: [usize; 3],
    hi: [usize; 3],
}

impl Region {
    fn grown(self, d: Dims) -> Self {
        Region {
            lo: self.lo.map(|x| x.saturating_sub(1)),
            hi: [0, 1, 2].map(|a| (self.hi[a] + 1).min(d.axis_len(a))),
        }
    }
    /// The cells of the level below (dims `cd`) that hold one of these.
    fn halved(self, cd: Dims) -> Self {
        Region {
            lo: self.lo.map(|x| x / 2),
            hi: [0, 1, 2].map(|a| self.hi[a].div_ceil(2).min(cd.axis_len(a))),
        }
    }
    fn cells(self, d: Dims) -> impl Iterator<Item = (usize, usize, usize, usize)> {
        let Region { lo, hi } = self;
        (lo[2]..hi[2]).flat_map(move |k| {
            (lo[1]..hi[1]).flat_map(move |j| (lo[0]..hi[0]).map(move |i| (i, j, k, d.idx(i, j, k))))
        })
    }
    /// The faces along `a` of these cells (both sides of each), as indices of `d.face(a)`.
    fn faces(self, d: Dims, a: usize) -> impl Iterator<Item = ([usize; 3], usize)> {
        let fd = d.face(a);
        let mut hi = self.hi;
        hi[a] += 1;
        Region { lo: self.lo, hi }
            .cells(fd)
            .map(|(i, j, k, f)| ([i, j, k], f))
    }
}

/// The box around the cells where `a` and `b` differ, None where they agree.
fn changed(d: Dims, a: &[u8], b: &[u8]) -> Option<Region> {
    let per_slab: Vec<Option<Region>> = a
        .par_chunks(d.slab())
        .zip(b.par_chunks(d.slab()))
        .enumerate()
        .map(|(k, (sa, sb))| {
            let mut r: Option<Region> = None;
            for (n, _) in sa.iter().zip(sb).enumerate().filter(|(_, (x, y))| x != y) {
                let (i, j) = (n % d.nx, n / d.nx);
                let r = r.get_or_insert(Region {
                    lo: [i, j, k],
                    hi: [i + 1, j + 1, k + 1],
                });
                r.lo[0] = r.lo[0].min(i);
                r.lo[1] = r.lo[1].min(j);
                r.hi[0] = r.hi[0].max(i + 1);
                r.hi[1] = r.hi[1].max(j + 1);
            }
            r
        })
        .collect();
    per_slab.into_iter().flatten().reduce(|a, b| Region {
        lo: [0, 1, 2].map(|x| a.lo[x].min(b.lo[x])),
        hi: [0, 1, 2].map(|x| a.hi[x].max(b.hi[x])),
    })
}

/// Brings `levels` (made from `inputs`) to the new `fluid` by redoing only what the
/// cells that changed touch, level by level: a changed box grown by a cell gives the
/// diagonals and the equations that changed, halved it gives the coarse cells whose
/// children changed, whose faces and their neighbours' diagonals are redone. The same
/// per-cell and per-face functions as `hierarchy`, so the same values bit for bit
/// (tested). False, with the levels part-updated, where a coarse level would change
/// between the plain and the weighted operator: then the caller builds anew.
pub(super) fn update(
    levels: &mut [Level],
    inputs: &mut Inputs,
    fluid: Vec<u8>,
    open: &Sides,
) -> bool {
    let d = levels[0].dims;
    let Some(first) = changed(d, &inputs.fluid[0], &fluid) else {
        return true;
    };
    inputs.fluid[0] = fluid;
    let mut region = first.grown(d);
    {
        let (lv, input) = (&mut levels[0], &inputs.fluid[0]);
        for (i, j, k, c) in region.cells(d) {
            let diag = plain_diag(d, input, open, (i, j, k));
            lv.diag[c] = diag;
            lv.fluid[c] = u8::from(input[c] == 1 && diag > 0);
        }
    }
    for l in 1..levels.len() {
        let (fine, coarse) = levels.split_at_mut(l);
        let (f, lv) = (&fine[l - 1], &mut coarse[0]);
        let cd = lv.dims;
        let cells = region.halved(cd);
        let around = cells.grown(cd);
        let whole = |c: usize| coarsen(f, cd, c).1;
        let input = &mut inputs.fluid[l];
        // the faces of the changed cells: those that differed from the plain operator
        let inexact = |input: &[u8], w: &Weights| -> usize {
            (0..3)
                .map(|a| {
                    cells
                        .faces(cd, a)
                        .filter(|&(fi, f)| w.w[a][f] != plain_face_weight(cd, input, a, fi, open))
                        .count()
                })
                .sum()
        };
        match &mut lv.weights {
            Some(w) => {
                let before = inexact(input, w);
                for (_, _, _, c) in cells.cells(cd) {
                    input[c] = coarsen(f, cd, c).0;
                }
                for a in 0..3 {
                    for (_, face) in cells.faces(cd, a) {
                        w.w[a][face] = f.coarse_face_weight(cd, &whole, a, face, open);
                    }
                }
                let now = inexact(input, w);
                // (a count that would go below zero cannot happen; were it to, build anew)
                match (inputs.inexact[l] + now).checked_sub(before) {
                    Some(n) if n > 0 => inputs.inexact[l] = n,
                    _ => return false,
                }
                for (_, _, _, c) in around.cells(cd) {
                    w.diag[c] = weighted_diag(cd, &w.w, input, c);
                    lv.fluid[c] = u8::from(input[c] == 1 && w.diag[c] > 0.0);
                }
            }
            None => {
                for (_, _, _, c) in cells.cells(cd) {
                    input[c] = coarsen(f, cd, c).0;
                }
                for a in 0..3 {
                    for (fi, face) in cells.faces(cd, a) {
                        let w = f.coarse_face_weight(cd, &whole, a, face, open);
                        if w != plain_face_weight(cd, input, a, fi, open) {
                            return false;
                        }
                    }
                }
                for (i, j, k, c) in around.cells(cd) {
                    let diag = plain_diag(cd, input, open, (i, j, k));
                    lv.diag[c] = diag;
                    lv.fluid[c] = u8::from(input[c] == 1 && diag > 0);
                }
            }
        }
        region = around;
    }
    true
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
