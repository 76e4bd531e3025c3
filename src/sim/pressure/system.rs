//! The linear system of one multigrid level: which cells are unknowns, the diagonal of
//! the 7-point operator (open-face counts, or face fractions on a coarse level whose
//! faces are partly blocked), the stencil cell by cell (the definition the row kernels
//! of `rows` reproduce), and the operator applied to a whole level (`residual`).

use super::rows::{residual_row, row_diag, row_nb_sums};
use super::{Sides, serial_slabs};
use crate::sim::field::{Dims, SUM_CHUNK, SharedMut, det_dot};
use crate::sim::simd::chunk_dot;
use rayon::prelude::*;

/// A level's input mask: a cell held at a pressure its caller gives (a Dirichlet cell
/// inside the domain: not an unknown, counted in its fluid neighbours' diagonals like an
/// open side, and its value moved to their right-hand sides by the caller). The other
/// values: 1 fluid (an unknown), 0 solid.
pub const HELD: u8 = 2;

/// What `mg::coarsen` says of a coarse cell whose children are all fluid.
pub(super) const WHOLE: u8 = 1;

/// One multigrid level: its cells, which are fluid, and the stencil diagonal.
#[derive(Debug, Clone)]
pub(super) struct Level {
    pub(super) dims: Dims,
    /// 1 = fluid (an unknown), 0 = solid / not part of the system.
    pub(super) fluid: Vec<u8>,
    /// The input mask with its `HELD` cells, kept only where the level has some (its
    /// faces' weights need them: a face between fluid and a held cell is open); empty
    /// otherwise.
    pub(super) held: Vec<u8>,
    /// Per row (j + ny·k), the cells [s0, s1) the row kernels visit: its fluid cells and
    /// one more either side (so that the span's fluid cells never lie at its ends
    /// inside the row), the whole row where that would be under 3 cells, (0, 0) for a
    /// row without fluid. Outside it a row's x and r are 0 (`Level::find_spans`).
    pub(super) spans: Vec<(usize, usize)>,
    /// Diagonal of the plain operator (a count of open faces, 0..=6, so a byte holds it
    /// exactly: a quarter of the memory and bandwidth of f32); 0 outside the fluid.
    /// Empty on a level with `weights`, whose diagonal is `Weights::diag`.
    pub(super) diag: Vec<u8>,
    pub(super) x: Vec<f32>,
    pub(super) b: Vec<f32>,
    pub(super) r: Vec<f32>,
    /// Face weights of a coarse level whose faces are partly blocked (see `Weights`);
    /// None where the plain operator is exact (every face fully open or fully shut).
    pub(super) weights: Option<Weights>,
}

/// The operator of a coarse level as face fractions: `w[a]` (laid out like the velocity
/// component a, one more layer along a) holds for each coarse face the fraction of the
/// fine faces under it that are open (fluid on both sides, or fluid against an open
/// side), and `diag` their sum per cell. A thin channel of the fine grid then stays a
/// thin connection on the coarse levels instead of a cell-wide one; where every fraction
/// is 0 or 1 and matches the plain operator the level keeps the plain (fast) path.
#[derive(Debug, Clone)]
pub(super) struct Weights {
    pub(super) w: [Vec<f32>; 3],
    pub(super) diag: Vec<f32>,
}

/// Weight of face `fi` (an index triple of `d.face(a)`) in the plain operator on the
/// input mask `fluid` (0, 1 or `HELD`): 1 between two fluid cells, between a fluid and a
/// held cell and between a fluid cell and an open side, else 0 (the counts `build_diag`
/// adds up).
pub(super) fn plain_face_weight(
    d: Dims,
    fluid: &[u8],
    a: usize,
    fi: [usize; 3],
    open: &Sides,
) -> f32 {
    // the cell `back` layers below the face along a
    let cell = |back: usize| {
        let mut c = fi;
        c[a] -= back;
        fluid[d.idx(c[0], c[1], c[2])]
    };
    let open_face = if fi[a] == 0 {
        open[2 * a] && cell(0) == 1
    } else if fi[a] == d.axis_len(a) {
        open[2 * a + 1] && cell(1) == 1
    } else {
        let (lo, hi) = (cell(1), cell(0));
        (lo == 1 && hi != 0) || (lo != 0 && hi == 1)
    };
    f32::from(u8::from(open_face))
}

impl Level {
    /// Weight of face `fi` (an index triple of `dims.face(a)`) of this level.
    fn face_weight(&self, a: usize, fi: [usize; 3], open: &Sides) -> f32 {
        match &self.weights {
            Some(w) => w.w[a][self.dims.face(a).idx(fi[0], fi[1], fi[2])],
            None if self.held.is_empty() => plain_face_weight(self.dims, &self.fluid, a, fi, open),
            None => plain_face_weight(self.dims, &self.held, a, fi, open),
        }
    }

    /// Face fractions of the level of dims `cd` made from this one, with the count of
    /// faces whose fraction differs from the plain operator's on `cfluid` (with `count`;
    /// else 1 for any); None when there are none (every fraction 0 or 1 and as the plain
    /// operator has it).
    /// `whole[c]`: `WHOLE` where every child of coarse cell c is fluid on this level,
    /// `HELD` where every one is held, else 0.
    pub(super) fn coarse_weights(
        &self,
        cd: Dims,
        cfluid: &[u8],
        whole: &[u8],
        open: &Sides,
        count: bool,
    ) -> Option<(Weights, usize)> {
        let whole = |c: usize| whole[c];
        let w: [Vec<f32>; 3] = std::array::from_fn(|a| {
            (0..cd.face(a).len())
                .into_par_iter()
                .map(|f| self.coarse_face_weight(cd, &whole, a, f, open))
                .collect()
        });
        let diag: Vec<f32> = (0..cd.len())
            .into_par_iter()
            .map(|c| weighted_diag(cd, &w, cfluid, c))
            .collect();
        let differs = |a: usize, f: usize| {
            let (i, j, k) = cd.face(a).ijk(f);
            w[a][f] != plain_face_weight(cd, cfluid, a, [i, j, k], open)
        };
        let inexact: usize = if count {
            (0..3)
                .map(|a| {
                    (0..cd.face(a).len())
                        .into_par_iter()
                        .filter(|&f| differs(a, f))
                        .count()
                })
                .sum()
        } else {
            // whether there is one is enough (the search stops at the first)
            usize::from(
                (0..3).any(|a| (0..cd.face(a).len()).into_par_iter().any(|f| differs(a, f))),
            )
        };
        (inexact > 0).then_some((Weights { w, diag }, inexact))
    }

    /// The fraction of the fine faces under face `f` of `cd.face(a)` (the coarse level
    /// of dims `cd` made from this one) that are open; `whole(c)`: `WHOLE` where every
    /// child of coarse cell c is fluid on this level, `HELD` where every one is held
    /// (on a plain level a face with all four fine faces under it between two such
    /// cells has them all open, weight 1, but between two held ones all shut, 0).
    #[inline(always)]
    pub(super) fn coarse_face_weight(
        &self,
        cd: Dims,
        whole: &impl Fn(usize) -> u8,
        a: usize,
        f: usize,
        open: &Sides,
    ) -> f32 {
        let fd = self.dims;
        let (b1, b2) = ((a + 1) % 3, (a + 2) % 3);
        let (i, j, k) = cd.face(a).ijk(f);
        let ci = [i, j, k];
        // inside the box between two wholly fluid cells (most of the faces)
        if self.weights.is_none()
            && ci[a] > 0
            && ci[a] < cd.axis_len(a)
            && 2 * ci[b1] + 1 < fd.axis_len(b1)
            && 2 * ci[b2] + 1 < fd.axis_len(b2)
        {
            let hi = cd.idx(i, j, k);
            let lo = hi - [1, cd.nx, cd.slab()][a];
            match (whole(lo), whole(hi)) {
                (WHOLE, WHOLE) | (WHOLE, HELD) | (HELD, WHOLE) => return 1.0,
                (HELD, HELD) => return 0.0,
                _ => {}
            }
        }
        let mut sum = 0.0f32;
        for o1 in 0..2 {
            for o2 in 0..2 {
                let mut fi = [0; 3];
                fi[a] = (2 * ci[a]).min(fd.axis_len(a));
                fi[b1] = 2 * ci[b1] + o1;
                fi[b2] = 2 * ci[b2] + o2;
                if fi[b1] < fd.axis_len(b1) && fi[b2] < fd.axis_len(b2) {
                    sum += self.face_weight(a, fi, open);
                }
            }
        }
        sum / 4.0
    }

    /// The plain level on the input mask `fluid` (0, 1 or `HELD`).
    pub(super) fn new(dims: Dims, fluid: Vec<u8>, open: &Sides) -> Self {
        let diag = build_diag(dims, &fluid, open);
        // A fluid cell whose every neighbour is solid or a closed side has no equation:
        // drop it from the system so the operator stays non-singular on that cell.
        let unknowns: Vec<u8> = fluid
            .par_iter()
            .zip(&diag)
            .map(|(&f, &d)| u8::from(f == 1 && d > 0))
            .collect();
        let mut lv = Self {
            dims,
            held: held_input(fluid),
            fluid: unknowns,
            diag,
            spans: Vec::new(),
            x: Vec::new(),
            b: Vec::new(),
            r: Vec::new(),
            weights: None,
        };
        lv.find_spans();
        lv
    }

    /// A coarse level with face fractions `w` (see `Weights`): cells without an open
    /// face leave the system.
    pub(super) fn weighted(dims: Dims, fluid: Vec<u8>, w: Weights) -> Self {
        let unknowns: Vec<u8> = fluid
            .iter()
            .zip(&w.diag)
            .map(|(&f, &d)| u8::from(f == 1 && d > 0.0))
            .collect();
        let mut lv = Self {
            dims,
            diag: Vec::new(),
            held: held_input(fluid),
            fluid: unknowns,
            spans: Vec::new(),
            x: Vec::new(),
            b: Vec::new(),
            r: Vec::new(),
            weights: Some(w),
        };
        lv.find_spans();
        lv
    }

    /// The rows' fluid spans (`spans`) from `fluid`.
    pub(super) fn find_spans(&mut self) {
        let nx = self.dims.nx;
        self.spans = self
            .fluid
            .par_chunks(nx)
            .map(|row| {
                let Some(a) = row.iter().position(|&f| f != 0) else {
                    return (0, 0);
                };
                let b = row.iter().rposition(|&f| f != 0).unwrap_or(a) + 1;
                let (s0, s1) = (a.saturating_sub(1), (b + 1).min(nx));
                if s1 - s0 < 3 { (0, nx) } else { (s0, s1) }
            })
            .collect();
    }

    /// Gives the level its vectors x, b and r: `old`'s where it has them at this size
    /// (the passes write each before they read it), else zeroed ones.
    pub(super) fn take_vectors(&mut self, old: Option<&mut Level>) {
        let n = self.dims.len();
        let take = |v: Option<&mut Vec<f32>>| match v {
            Some(v) if v.len() == n => std::mem::take(v),
            _ => vec![0.0; n],
        };
        match old {
            Some(o) => {
                self.x = take(Some(&mut o.x));
                self.b = take(Some(&mut o.b));
                self.r = take(Some(&mut o.r));
            }
            None => (self.x, self.b, self.r) = (take(None), take(None), take(None)),
        }
    }
}

/// Weighted neighbour sum of cell (i, j, k) of a level with face fractions, in
/// `nb_sum_by`'s order.
#[inline(always)]
pub(super) fn weighted_nb_sum(
    d: Dims,
    w: &Weights,
    p: impl Fn(usize) -> f32,
    (i, j, k): (usize, usize, usize),
    c: usize,
) -> f32 {
    let [wx, wy, wz] = &w.w;
    let (fx, fy, fz) = (d.face(0), d.face(1), d.face(2));
    let mut s = 0.0;
    if i > 0 {
        s += wx[fx.idx(i, j, k)] * p(c - 1);
    }
    if i + 1 < d.nx {
        s += wx[fx.idx(i + 1, j, k)] * p(c + 1);
    }
    if j > 0 {
        s += wy[fy.idx(i, j, k)] * p(c - d.nx);
    }
    if j + 1 < d.ny {
        s += wy[fy.idx(i, j + 1, k)] * p(c + d.nx);
    }
    if k > 0 {
        s += wz[fz.idx(i, j, k)] * p(c - d.slab());
    }
    if k + 1 < d.nz {
        s += wz[fz.idx(i, j, k + 1)] * p(c + d.slab());
    }
    s
}

/// The input mask where it holds a `HELD` cell (a level keeps it), else nothing.
fn held_input(fluid: Vec<u8>) -> Vec<u8> {
    if fluid.par_iter().any(|&f| f == HELD) {
        fluid
    } else {
        Vec::new()
    }
}

fn build_diag(d: Dims, fluid: &[u8], open: &Sides) -> Vec<u8> {
    let mut diag = vec![0u8; d.len()];
    diag.par_chunks_mut(d.slab())
        .enumerate()
        .for_each(|(k, slab)| {
            for j in 0..d.ny {
                for i in 0..d.nx {
                    slab[j * d.nx + i] = plain_diag(d, fluid, open, (i, j, k));
                }
            }
        });
    diag
}

/// The plain operator's diagonal at cell (i, j, k) of the input mask `fluid`: its fluid
/// and held neighbours and open sides (0 outside the fluid).
#[inline(always)]
pub(super) fn plain_diag(
    d: Dims,
    fluid: &[u8],
    open: &Sides,
    (i, j, k): (usize, usize, usize),
) -> u8 {
    let c = d.idx(i, j, k);
    if fluid[c] != 1 {
        return 0;
    }
    let mut n = 0u8;
    let mut side = |inside: bool, nb: usize, open_side: bool| {
        if inside {
            n += u8::from(fluid[nb] != 0);
        } else if open_side {
            n += 1;
        }
    };
    side(i > 0, c.wrapping_sub(1), open[0]);
    side(i + 1 < d.nx, c + 1, open[1]);
    side(j > 0, c.wrapping_sub(d.nx), open[2]);
    side(j + 1 < d.ny, c + d.nx, open[3]);
    side(k > 0, c.wrapping_sub(d.slab()), open[4]);
    side(k + 1 < d.nz, c + d.slab(), open[5]);
    n
}

/// A weighted level's diagonal at cell c: the fractions of its faces (0 outside the
/// fluid of the input mask `cfluid`).
#[inline(always)]
pub(super) fn weighted_diag(cd: Dims, w: &[Vec<f32>; 3], cfluid: &[u8], c: usize) -> f32 {
    if cfluid[c] != 1 {
        return 0.0;
    }
    let (i, j, k) = cd.ijk(c);
    let mut s = 0.0;
    for (a, wa) in w.iter().enumerate() {
        let f = cd.face(a);
        let mut hi = [i, j, k];
        hi[a] += 1;
        s += wa[f.idx(i, j, k)] + wa[f.idx(hi[0], hi[1], hi[2])];
    }
    s
}

/// Whether row (j, k) is away from the y and z faces (callers hoist this out of their
/// i loops, so that only i is tested per cell).
#[inline(always)]
pub(super) fn inner_row(d: Dims, j: usize, k: usize) -> bool {
    j > 0 && j + 1 < d.ny && k > 0 && k + 1 < d.nz
}

/// Sum of the in-domain neighbour values of cell (i, j, k) (non-fluid cells hold zero),
/// reading values through `p`; `inner` is `inner_row(d, j, k)`.
#[inline(always)]
pub(super) fn nb_sum_by(
    d: Dims,
    p: impl Fn(usize) -> f32,
    (i, j, k): (usize, usize, usize),
    c: usize,
    inner: bool,
) -> f32 {
    if inner && i > 0 && i + 1 < d.nx {
        // interior: no edge tests (the common case)
        return p(c - 1) + p(c + 1) + p(c - d.nx) + p(c + d.nx) + p(c - d.slab()) + p(c + d.slab());
    }
    let mut s = 0.0;
    if i > 0 {
        s += p(c - 1);
    }
    if i + 1 < d.nx {
        s += p(c + 1);
    }
    if j > 0 {
        s += p(c - d.nx);
    }
    if j + 1 < d.ny {
        s += p(c + d.nx);
    }
    if k > 0 {
        s += p(c - d.slab());
    }
    if k + 1 < d.nz {
        s += p(c + d.slab());
    }
    s
}

#[inline(always)]
pub(super) fn nb_sum(d: Dims, p: &[f32], ijk: (usize, usize, usize), c: usize, inner: bool) -> f32 {
    nb_sum_by(d, |n| p[n], ijk, c, inner)
}

/// out = b − A x (or A x when `b` is None), zero outside the fluid (`weights` for a
/// level with face fractions, then `diag` is unused); then `after(k, slab)` on each
/// finished z-slab of `out` while it is in cache. Returns what `after` gave, by slab.
#[allow(clippy::too_many_arguments)]
pub(super) fn residual<R: Send>(
    d: Dims,
    diag: &[u8],
    weights: Option<&Weights>,
    fluid: &[u8],
    spans: &[(usize, usize)],
    x: &[f32],
    b: Option<&[f32]>,
    out: &mut [f32],
    after: impl Fn(usize, &[f32]) -> R + Sync,
) -> Vec<R> {
    let nx = d.nx;
    out.par_chunks_mut(d.slab())
        .with_min_len(serial_slabs(d))
        .enumerate()
        .map_init(
            || vec![0.0f32; nx],
            |nb, (k, slab)| {
                for j in 0..d.ny {
                    let row = d.idx(0, j, k);
                    let o = &mut slab[j * nx..(j + 1) * nx];
                    if nx < 3 {
                        for (i, o) in o.iter_mut().enumerate() {
                            let c = row + i;
                            *o = if fluid[c] == 0 {
                                0.0
                            } else {
                                let ax = match weights {
                                    Some(w) => {
                                        w.diag[c] * x[c]
                                            - weighted_nb_sum(d, w, |n| x[n], (i, j, k), c)
                                    }
                                    None => {
                                        f32::from(diag[c]) * x[c]
                                            - nb_sum(d, x, (i, j, k), c, inner_row(d, j, k))
                                    }
                                };
                                b.map_or(ax, |b| b[c] - ax)
                            };
                        }
                        continue;
                    }
                    // the row's fluid span; 0 outside it
                    let (s0, s1) = spans[j + d.ny * k];
                    o[..s0].fill(0.0);
                    o[s1..].fill(0.0);
                    if s0 == s1 {
                        continue;
                    }
                    let dg = row_diag(d, diag, weights, j, k).span((s0, s1));
                    let nb = &mut nb[..s1 - s0];
                    row_nb_sums(d, x, (j, k), (s0, s1), dg, nb);
                    let (a, z) = (row + s0, row + s1);
                    residual_row(
                        &mut o[s0..s1],
                        &x[a..z],
                        nb,
                        dg,
                        b.map(|b| &b[a..z]),
                        &fluid[a..z],
                    );
                }
                after(k, slab)
            },
        )
        .collect()
}

/// The finest-level `residual` into `out` and Σ outᵢ·withᵢ (Σ outᵢ² without `with`) as
/// `det_sum` forms it (same chunks, same order, so the same bits), each slab's chunks
/// summed into `slots` (one per chunk, the solver's `dots`) right after the slab is
/// written; with no slots (slabs not whole chunks) a separate pass.
#[allow(clippy::too_many_arguments)]
pub(super) fn residual_dot(
    d: Dims,
    diag: &[u8],
    fluid: &[u8],
    spans: &[(usize, usize)],
    x: &[f32],
    b: Option<&[f32]>,
    out: &mut [f32],
    with: Option<&[f32]>,
    slots: &mut [f64],
) -> f64 {
    let ns = d.slab();
    if slots.is_empty() {
        residual(d, diag, None, fluid, spans, x, b, out, |_, _| ());
        let out = &*out;
        return det_dot(out, with.unwrap_or(out));
    }
    let per_slab = ns / SUM_CHUNK;
    assert!(
        ns.is_multiple_of(SUM_CHUNK) && slots.len() == d.nz * per_slab,
        "residual_dot: one slot per chunk of whole-chunk slabs"
    );
    let sp = SharedMut(slots.as_mut_ptr());
    residual(d, diag, None, fluid, spans, x, b, out, |k, slab| {
        for (c, ch) in slab.chunks(SUM_CHUNK).enumerate() {
            let lo = k * ns + c * SUM_CHUNK;
            let v = chunk_dot(ch, with.map_or(ch, |w| &w[lo..lo + ch.len()]));
            // SAFETY: slot k·per_slab + c (< slots.len(), asserted) belongs to slab k,
            // which exactly one task finishes
            unsafe { *sp.at(k * per_slab + c) = v };
        }
    });
    slots.iter().sum()
}
