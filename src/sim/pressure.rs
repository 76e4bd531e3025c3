//! Pressure Poisson solve: matrix-free conjugate gradients preconditioned by one
//! geometric multigrid V-cycle (McAdams, Sifakis and Teran 2010 style), on the cell grid
//! with solid cells (Neumann) and open (p = 0) or closed domain sides.
//!
//! The operator is the unscaled 7-point `-Δ`: `(A p)_c = d_c p_c − Σ_fluid-nb p_nb`, where
//! `d_c` counts the neighbours that are fluid or an open domain side. Values in non-fluid
//! cells are kept at zero so the stencil needs no branches on cell type.

use super::field::{Dims, SUM_CHUNK, SharedMut, avx2, chunk_dot, det_dot, det_sum};
use rayon::prelude::*;

/// Side flags: `open[2*axis + (0 for −, 1 for +)]`.
pub type Sides = [bool; 6];

/// One multigrid level: its cells, which are fluid, and the stencil diagonal.
#[derive(Debug, Clone)]
struct Level {
    dims: Dims,
    /// 1 = fluid (an unknown), 0 = solid / not part of the system.
    fluid: Vec<u8>,
    /// Diagonal of the plain operator (a count of open faces, 0..=6, so a byte holds it
    /// exactly: a quarter of the memory and bandwidth of f32); 0 outside the fluid.
    /// Empty on a level with `weights`, whose diagonal is `Weights::diag`.
    diag: Vec<u8>,
    x: Vec<f32>,
    b: Vec<f32>,
    r: Vec<f32>,
    /// Face weights of a coarse level whose faces are partly blocked (see `Weights`);
    /// None where the plain operator is exact (every face fully open or fully shut).
    weights: Option<Weights>,
}

/// The operator of a coarse level as face fractions: `w[a]` (laid out like the velocity
/// component a, one more layer along a) holds for each coarse face the fraction of the
/// fine faces under it that are open (fluid on both sides, or fluid against an open
/// side), and `diag` their sum per cell. A thin channel of the fine grid then stays a
/// thin connection on the coarse levels instead of a cell-wide one; where every fraction
/// is 0 or 1 and matches the plain operator the level keeps the plain (fast) path.
#[derive(Debug, Clone)]
struct Weights {
    w: [Vec<f32>; 3],
    diag: Vec<f32>,
}

/// Weight of face `fi` (an index triple of `d.face(a)`) in the plain operator on `fluid`:
/// 1 between two fluid cells and between a fluid cell and an open side, else 0 (the
/// counts `build_diag` adds up).
fn plain_face_weight(d: Dims, fluid: &[u8], a: usize, fi: [usize; 3], open: &Sides) -> f32 {
    // the cell `back` layers below the face along a
    let cell = |back: usize| {
        let mut c = fi;
        c[a] -= back;
        fluid[d.idx(c[0], c[1], c[2])] != 0
    };
    let open_face = if fi[a] == 0 {
        open[2 * a] && cell(0)
    } else if fi[a] == d.axis_len(a) {
        open[2 * a + 1] && cell(1)
    } else {
        cell(0) && cell(1)
    };
    f32::from(u8::from(open_face))
}

impl Level {
    /// Weight of face `fi` (an index triple of `dims.face(a)`) of this level.
    fn face_weight(&self, a: usize, fi: [usize; 3], open: &Sides) -> f32 {
        match &self.weights {
            Some(w) => w.w[a][self.dims.face(a).idx(fi[0], fi[1], fi[2])],
            None => plain_face_weight(self.dims, &self.fluid, a, fi, open),
        }
    }

    /// Face fractions of the level of dims `cd` made from this one, or None when they
    /// are all 0 or 1 and agree with the plain operator on `cfluid`.
    fn coarse_weights(&self, cd: Dims, cfluid: &[u8], open: &Sides) -> Option<Weights> {
        let fd = self.dims;
        let w: [Vec<f32>; 3] = std::array::from_fn(|a| {
            let cf = cd.face(a);
            let (b1, b2) = ((a + 1) % 3, (a + 2) % 3);
            (0..cf.len())
                .map(|f| {
                    let (i, j, k) = cf.ijk(f);
                    let ci = [i, j, k];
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
                })
                .collect()
        });
        let diag: Vec<f32> = (0..cd.len())
            .map(|c| {
                if cfluid[c] == 0 {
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
            })
            .collect();
        let exact = (0..3).all(|a| {
            let cf = cd.face(a);
            (0..cf.len()).all(|f| {
                let (i, j, k) = cf.ijk(f);
                w[a][f] == plain_face_weight(cd, cfluid, a, [i, j, k], open)
            })
        });
        (!exact).then_some(Weights { w, diag })
    }

    fn new(dims: Dims, fluid: Vec<u8>, open: &Sides) -> Self {
        let diag = build_diag(dims, &fluid, open);
        // A fluid cell whose every neighbour is solid or a closed side has no equation:
        // drop it from the system so the operator stays non-singular on that cell.
        let fluid: Vec<u8> = fluid
            .iter()
            .zip(&diag)
            .map(|(&f, &d)| u8::from(f == 1 && d > 0))
            .collect();
        let n = dims.len();
        Self {
            dims,
            fluid,
            diag,
            x: vec![0.0; n],
            b: vec![0.0; n],
            r: vec![0.0; n],
            weights: None,
        }
    }

    /// A coarse level with face fractions `w` (see `Weights`): cells without an open
    /// face leave the system.
    fn weighted(dims: Dims, fluid: Vec<u8>, w: Weights) -> Self {
        let fluid: Vec<u8> = fluid
            .iter()
            .zip(&w.diag)
            .map(|(&f, &d)| u8::from(f == 1 && d > 0.0))
            .collect();
        let n = dims.len();
        Self {
            dims,
            diag: Vec::new(),
            fluid,
            x: vec![0.0; n],
            b: vec![0.0; n],
            r: vec![0.0; n],
            weights: Some(w),
        }
    }
}

/// Weighted neighbour sum of cell (i, j, k) of a level with face fractions, in
/// `nb_sum_by`'s order.
#[inline(always)]
fn weighted_nb_sum(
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

fn build_diag(d: Dims, fluid: &[u8], open: &Sides) -> Vec<u8> {
    let mut diag = vec![0u8; d.len()];
    diag.par_chunks_mut(d.slab())
        .enumerate()
        .for_each(|(k, slab)| {
            for j in 0..d.ny {
                for i in 0..d.nx {
                    let c = d.idx(i, j, k);
                    if fluid[c] == 0 {
                        continue;
                    }
                    let mut n = 0u8;
                    let mut side = |inside: bool, nb: usize, open_side: bool| {
                        if inside {
                            n += fluid[nb];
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
                    slab[j * d.nx + i] = n;
                }
            }
        });
    diag
}

/// Whether row (j, k) is away from the y and z faces (callers hoist this out of their
/// i loops, so that only i is tested per cell).
#[inline(always)]
fn inner_row(d: Dims, j: usize, k: usize) -> bool {
    j > 0 && j + 1 < d.ny && k > 0 && k + 1 < d.nz
}

/// Sum of the in-domain neighbour values of cell (i, j, k) (non-fluid cells hold zero),
/// reading values through `p`; `inner` is `inner_row(d, j, k)`.
#[inline(always)]
fn nb_sum_by(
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
fn nb_sum(d: Dims, p: &[f32], ijk: (usize, usize, usize), c: usize, inner: bool) -> f32 {
    nb_sum_by(d, |n| p[n], ijk, c, inner)
}

/// Levels below this many cells are smoothed on the calling thread: their passes are
/// too short to pay for a parallel split (the result is the same either way).
const SERIAL_BELOW: usize = 1 << 15;

/// The fewest z-slabs of `d` a parallel task takes: a level under `SERIAL_BELOW` cells
/// is one task, run on the calling thread without waking the others.
fn serial_slabs(d: Dims) -> usize {
    SERIAL_BELOW.div_ceil(d.slab())
}

/// The five rows of `x` around interior row (j, k) that the 7-point stencil reads: the
/// row itself (for x−, x+), y−, y+, z−, z+ (each `nx` long).
#[inline(always)]
fn stencil_rows(x: &[f32], d: Dims, row: usize) -> [&[f32]; 5] {
    let (nx, s) = (d.nx, d.slab());
    [
        &x[row..row + nx],
        &x[row - nx..row],
        &x[row + nx..row + 2 * nx],
        &x[row - s..row - s + nx],
        &x[row + s..row + s + nx],
    ]
}

/// The neighbour sum of cell i of an interior row, in `nb_sum_by`'s order.
#[inline(always)]
fn row_nb([xc, ym, yp, zm, zp]: &[&[f32]; 5], i: usize) -> f32 {
    xc[i - 1] + xc[i + 1] + ym[i] + yp[i] + zm[i] + zp[i]
}

/// The face-fraction rows around interior row (j, k) of a weighted level, in
/// `weighted_nb_sum`'s order: x faces (nx + 1 long, face i is the low face of cell i),
/// y−, y+, z−, z+ (nx long each).
#[inline(always)]
fn weight_rows<'a>(w: &'a Weights, d: Dims, j: usize, k: usize) -> [&'a [f32]; 5] {
    let (fx, fy, fz) = (d.face(0), d.face(1), d.face(2));
    let nx = d.nx;
    let at = |v: &'a [f32], o: usize, n: usize| &v[o..o + n];
    [
        at(&w.w[0], fx.idx(0, j, k), nx + 1),
        at(&w.w[1], fy.idx(0, j, k), nx),
        at(&w.w[1], fy.idx(0, j + 1, k), nx),
        at(&w.w[2], fz.idx(0, j, k), nx),
        at(&w.w[2], fz.idx(0, j, k + 1), nx),
    ]
}

/// The weighted neighbour sum of cell i of an interior row, in `weighted_nb_sum`'s order.
#[inline(always)]
fn weighted_row_nb(
    [wx, wym, wyp, wzm, wzp]: &[&[f32]; 5],
    [xc, ym, yp, zm, zp]: &[&[f32]; 5],
    i: usize,
) -> f32 {
    let mut s = 0.0f32;
    s += wx[i] * xc[i - 1];
    s += wx[i + 1] * xc[i + 1];
    s += wym[i] * ym[i];
    s += wyp[i] * yp[i];
    s += wzm[i] * zm[i];
    s += wzp[i] * zp[i];
    s
}

/// Declares `fn $name(args)` that runs `$body(args)` compiled for AVX2 (8 lanes instead
/// of SSE's 4) where the CPU has it (`avx2`), else the portable build of the same code.
/// The row loops below use IEEE adds, multiplies and divides only (no FMA), so both
/// builds give the same bits.
macro_rules! avx2_dispatch {
    ($(fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $body:ident;)*) => {$(
        fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                unsafe fn fast($($arg: $ty),*) {
                    $body($($arg),*)
                }
                if avx2() {
                    // SAFETY: the CPU has AVX2 (checked by `avx2`).
                    return unsafe { fast($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    )*};
}

avx2_dispatch! {
    fn inner_nb(rows: &[&[f32]; 5], dg: RowDiag, nb: &mut [f32]) => inner_nb_body;
    fn residual_row(o: &mut [f32], xc: &[f32], nb: &[f32], dg: RowDiag, b: Option<&[f32]>, fl: &[u8]) => residual_row_body;
    fn store_colour(o: &mut [f32], t: &[f32], fl: &[u8], first: usize) => store_colour_body;
    fn first_red_row(row: &mut [f32], bb: &[f32], dg: RowDiag, fl: &[u8], first: u32) => first_red_row_body;
    fn finish_smooth_row(bb: &[f32], dg: RowDiag, t: &mut [f32]) => finish_smooth_row_body;
    fn prolong_row(rows: &[(&[f32], f32); 4], se: &mut [f32], so: &mut [f32], out: &mut [f32], fl: &[u8]) => prolong_row_body;
}

/// The diagonal of an interior row: the plain operator's bytes, or a face-fraction
/// level's weight rows (`weight_rows`) and sums.
#[derive(Clone, Copy)]
enum RowDiag<'a> {
    Plain(&'a [u8]),
    Weighted([&'a [f32]; 5], &'a [f32]),
}

/// out = b − A x (or A x when `b` is None), zero outside the fluid (`weights` for a
/// level with face fractions, then `diag` is unused); then `after(k, slab)` on each
/// finished z-slab of `out` while it is in cache. Returns what `after` gave, by slab.
#[allow(clippy::too_many_arguments)]
fn residual<R: Send>(
    d: Dims,
    diag: &[u8],
    weights: Option<&Weights>,
    fluid: &[u8],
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
                    let dg = row_diag(d, diag, weights, j, k);
                    let nb = &mut nb[..nx];
                    row_nb_sums(d, x, j, k, dg, nb);
                    let fl = &fluid[row..row + nx];
                    residual_row(
                        o,
                        &x[row..row + nx],
                        nb,
                        dg,
                        b.map(|b| &b[row..row + nx]),
                        fl,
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
fn residual_dot(
    d: Dims,
    diag: &[u8],
    fluid: &[u8],
    x: &[f32],
    b: Option<&[f32]>,
    out: &mut [f32],
    with: Option<&[f32]>,
    slots: &mut [f64],
) -> f64 {
    let ns = d.slab();
    if slots.is_empty() {
        residual(d, diag, None, fluid, x, b, out, |_, _| ());
        let out = &*out;
        return det_dot(out, with.unwrap_or(out));
    }
    let per_slab = ns / SUM_CHUNK;
    assert!(
        ns.is_multiple_of(SUM_CHUNK) && slots.len() == d.nz * per_slab,
        "residual_dot: one slot per chunk of whole-chunk slabs"
    );
    let sp = SharedMut(slots.as_mut_ptr());
    residual(d, diag, None, fluid, x, b, out, |k, slab| {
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

/// The diagonal of row (j, k): the plain operator's bytes, or the level's face-fraction
/// rows and sums.
#[inline(always)]
fn row_diag<'a>(
    d: Dims,
    diag: &'a [u8],
    weights: Option<&'a Weights>,
    j: usize,
    k: usize,
) -> RowDiag<'a> {
    let c0 = d.idx(0, j, k);
    match weights {
        Some(w) => RowDiag::Weighted(weight_rows(w, d, j, k), &w.diag[c0..c0 + d.nx]),
        None => RowDiag::Plain(&diag[c0..c0 + d.nx]),
    }
}

/// nb[i] = the (weighted) neighbour sum of every cell of row (j, k) of `x`, as
/// `nb_sum_by` / `weighted_nb_sum` form it (nx ≥ 3).
#[inline(always)]
fn row_nb_sums(d: Dims, x: &[f32], j: usize, k: usize, dg: RowDiag, nb: &mut [f32]) {
    let (nx, row) = (d.nx, d.idx(0, j, k));
    if inner_row(d, j, k) {
        let rows = stencil_rows(x, d, row);
        inner_nb(&rows, dg, nb);
    } else {
        let present = [
            (j > 0).then(|| &x[row - nx..row]),
            (j + 1 < d.ny).then(|| &x[row + nx..row + 2 * nx]),
            (k > 0).then(|| &x[row - d.slab()..row - d.slab() + nx]),
            (k + 1 < d.nz).then(|| &x[row + d.slab()..row + d.slab() + nx]),
        ];
        edge_nb(&x[row..row + nx], present, dg, nb);
    }
}

/// Neighbour sums of an interior row (`stencil_rows`): the vectorised interior and the
/// two ends, which lack the x− or x+ neighbour and sum from 0 as `nb_sum_by` does.
// the stencil reads i − 1, i, i + 1: the index form is the plain one here
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn inner_nb_body(rows: &[&[f32]; 5], dg: RowDiag, nb: &mut [f32]) {
    let nx = nb.len();
    match dg {
        RowDiag::Plain(_) => {
            for i in 1..nx - 1 {
                nb[i] = row_nb(rows, i);
            }
        }
        RowDiag::Weighted(wr, _) => {
            for i in 1..nx - 1 {
                nb[i] = weighted_row_nb(&wr, rows, i);
            }
        }
    }
    for i in [0, nx - 1] {
        nb[i] = end_nb(rows, dg, i);
    }
}

/// The neighbour sum of end cell i (0 or nx − 1) of an interior row.
#[inline(always)]
fn end_nb(rows: &[&[f32]; 5], dg: RowDiag, i: usize) -> f32 {
    let [xc, ym, yp, zm, zp] = rows;
    let nb = if i == 0 { 1 } else { i - 1 };
    let mut s = 0.0f32;
    match dg {
        RowDiag::Plain(_) => {
            s += xc[nb];
            s += ym[i];
            s += yp[i];
            s += zm[i];
            s += zp[i];
        }
        RowDiag::Weighted([wx, wym, wyp, wzm, wzp], _) => {
            // the x face between i and nb: i + 1 for nb = i + 1, i for nb = i − 1
            s += wx[i.max(nb)] * xc[nb];
            s += wym[i] * ym[i];
            s += wyp[i] * yp[i];
            s += wzm[i] * zm[i];
            s += wzp[i] * zp[i];
        }
    }
    s
}

/// Neighbour sums of a row on the y or z faces of the level (the y/z neighbour rows
/// outside are None): from 0, x−, x+, then the rows present, as `nb_sum_by` /
/// `weighted_nb_sum` add them, formed as a few passes over the row.
fn edge_nb(xc: &[f32], present: [Option<&[f32]>; 4], dg: RowDiag, t: &mut [f32]) {
    let nx = t.len();
    match dg {
        RowDiag::Plain(_) => {
            t[0] = 0.0 + xc[1];
            for i in 1..nx - 1 {
                t[i] = (0.0 + xc[i - 1]) + xc[i + 1];
            }
            t[nx - 1] = 0.0 + xc[nx - 2];
            for r in present.iter().flatten() {
                for (t, &r) in t.iter_mut().zip(r.iter()) {
                    *t += r;
                }
            }
        }
        RowDiag::Weighted(wr, _) => {
            let wx = wr[0];
            t[0] = 0.0 + wx[1] * xc[1];
            for i in 1..nx - 1 {
                t[i] = (0.0 + wx[i] * xc[i - 1]) + wx[i + 1] * xc[i + 1];
            }
            t[nx - 1] = 0.0 + wx[nx - 1] * xc[nx - 2];
            for (r, w) in present.iter().zip(&wr[1..]) {
                if let Some(r) = r {
                    for ((t, &r), &w) in t.iter_mut().zip(r.iter()).zip(w.iter()) {
                        *t += w * r;
                    }
                }
            }
        }
    }
}

/// o = b − (d x − nb) (or d x − nb without b) on fluid cells, 0 elsewhere.
#[inline(always)]
fn residual_row_body(
    o: &mut [f32],
    xc: &[f32],
    nb: &[f32],
    dg: RowDiag,
    b: Option<&[f32]>,
    fl: &[u8],
) {
    macro_rules! rows {
        ($dg:expr, $conv:expr) => {
            match b {
                Some(b) => {
                    for (((((o, &x), &n), &d), &b), &f) in
                        o.iter_mut().zip(xc).zip(nb).zip($dg).zip(b).zip(fl)
                    {
                        let ax = $conv(d) * x - n;
                        *o = select(f != 0, b - ax, 0.0);
                    }
                }
                None => {
                    for ((((o, &x), &n), &d), &f) in o.iter_mut().zip(xc).zip(nb).zip($dg).zip(fl) {
                        let ax = $conv(d) * x - n;
                        *o = select(f != 0, ax, 0.0);
                    }
                }
            }
        };
    }
    match dg {
        RowDiag::Plain(dg) => rows!(dg, f32::from),
        RowDiag::Weighted(_, wd) => rows!(wd, |d: f32| d),
    }
}

/// `if take { a } else { b }` as bit operations, so that loops of it vectorise (the
/// compiler keeps a branch or a scalar cmov for the plain `if`).
#[inline(always)]
fn select(take: bool, a: f32, b: f32) -> f32 {
    let m = (take as u32).wrapping_neg();
    f32::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

/// o[i] = t[i] on the cells of colour parity `first` that are fluid (a blend,
/// branch-free).
#[inline(always)]
fn store_colour_body(o: &mut [f32], t: &[f32], fl: &[u8], first: usize) {
    let first = first as u32;
    for (i, ((o, &t), &f)) in o.iter_mut().zip(t).zip(fl).enumerate() {
        let take = ((i as u32 & 1) == first) & (f != 0);
        *o = select(take, t, *o);
    }
}

/// A row of `Pass::FirstRed`: (b + 0)/d on the fluid cells of parity `first`, else 0.
#[inline(always)]
fn first_red_row_body(row: &mut [f32], bb: &[f32], dg: RowDiag, fl: &[u8], first: u32) {
    let red = |i: usize, f: u8| ((i as u32 & 1) == first) & (f != 0);
    match dg {
        RowDiag::Plain(dg) => {
            for (i, (((x, &b), &d), &f)) in row.iter_mut().zip(bb).zip(dg).zip(fl).enumerate() {
                *x = select(red(i, f), (b + 0.0) / f32::from(d), 0.0);
            }
        }
        RowDiag::Weighted(_, wd) => {
            for (i, (((x, &b), &d), &f)) in row.iter_mut().zip(bb).zip(wd).zip(fl).enumerate() {
                *x = select(red(i, f), (b + 0.0) / d, 0.0);
            }
        }
    }
}

/// Red-black sweeps (a black then a red pass each) before and after the coarse
/// correction on each level, and on the coarsest level, which they solve.
const SWEEPS: usize = 2;
const COARSE_SWEEPS: usize = 24;

/// A sequence of N smoothing passes on the stack (no allocation in the V-cycle): `first`
/// and `last` where given, colour passes alternating from black in the slots between.
fn passes<'a, const N: usize>(first: Option<Pass<'a>>, last: Option<Pass<'a>>) -> [Pass<'a>; N] {
    let mut out = [Pass::Colour(1); N];
    let (lo, hi) = (
        usize::from(first.is_some()),
        N - usize::from(last.is_some()),
    );
    for (n, p) in out[lo..hi].iter_mut().enumerate() {
        *p = Pass::Colour((1 + n) % 2);
    }
    if let Some(f) = first {
        out[0] = f;
    }
    if let Some(l) = last {
        out[N - 1] = l;
    }
    out
}

/// One smoothing pass of a fused sequence (see `smooth`).
#[derive(Clone, Copy)]
enum Pass<'a> {
    /// The first red pass from x = 0: every neighbour is zero, so a red fluid cell gets
    /// (b + 0)/d (the value a red pass computes, sum of zeros included) and every other
    /// cell 0. Saves clearing x and reading the stencil.
    FirstRed,
    /// A Gauss–Seidel pass over the cells of this colour ((i+j+k) mod 2), in place: it
    /// writes cells of one colour and reads only cells of the other, so its result does
    /// not depend on the order of the cells.
    Colour(usize),
    /// r = b − A x of the x the passes before left, into the level's r: the V-cycle's
    /// residual as the last pass of the pre-smoothing sweep (x is still in cache).
    Residual,
    /// x += the trilinear prolongation of the coarse level's x, on fluid cells: the
    /// V-cycle's correction as the first pass of the post-smoothing sweep (it reads
    /// nothing of this level but the slab it writes).
    Prolong(Coarse<'a>),
}

/// Runs pass `pass` on z-slab `k` of the level whose x is at `x`. Inside an interior
/// row the new value is computed for every cell (a branch-free loop the compiler
/// vectorises) and stored only into the fluid cells of the colour; the values for the
/// other cells are thrown away.
///
/// # Safety
/// `x` and `r` point at the level's x and r; while this runs no other thread may write
/// slabs k − 1 … k + 1 of x or read slab k of x or r (`smooth`'s schedule guarantees it).
unsafe fn smooth_slab(lv: &Level, [x, r]: [SharedMut; 2], pass: Pass, k: usize, tmp: &mut [f32]) {
    let d = lv.dims;
    let (nx, ns) = (d.nx, d.slab());
    let (diag, fluid, b) = (&lv.diag, &lv.fluid, &lv.b);
    let weights = lv.weights.as_ref();
    // SAFETY: see the function's contract; all three slabs lie inside x.
    let own = unsafe { std::slice::from_raw_parts_mut(x.at(k * ns), ns) };
    let base = k * ns;
    let colour = match pass {
        Pass::FirstRed => {
            for (j, row) in own.chunks_mut(nx).enumerate() {
                let c0 = base + j * nx;
                let first = ((j + k) % 2) as u32;
                let (fl, bb) = (&fluid[c0..c0 + nx], &b[c0..c0 + nx]);
                first_red_row(row, bb, row_diag(d, diag, weights, j, k), fl, first);
            }
            return;
        }
        Pass::Prolong(c) => {
            prolong_slab(c, d, fluid, k, own, tmp);
            return;
        }
        Pass::Colour(c) => Some(c),
        Pass::Residual => None,
    };
    // SAFETY: as for `own`; only a residual pass writes r.
    let out = unsafe { std::slice::from_raw_parts_mut(r.at(k * ns), ns) };
    let near = |kk: usize| unsafe { std::slice::from_raw_parts(x.at(kk * ns), ns) };
    let below = if k > 0 { near(k - 1) } else { &[][..] };
    let above = if k + 1 < d.nz { near(k + 1) } else { &[][..] };
    for j in 0..d.ny {
        let inner = inner_row(d, j, k);
        let row = j * nx;
        let first = (colour.unwrap_or(0) + j + k) % 2;
        let get_at = |own: &[f32], n: usize| {
            if n < base {
                below[n + ns - base]
            } else if n >= base + ns {
                above[n - base - ns]
            } else {
                own[n - base]
            }
        };
        let update = |own: &mut [f32], i: usize| {
            let c = base + row + i;
            if fluid[c] == 0 {
                return;
            }
            let get = |n: usize| get_at(own, n);
            let v = match weights {
                Some(w) => (b[c] + weighted_nb_sum(d, w, get, (i, j, k), c)) / w.diag[c],
                None => (b[c] + nb_sum_by(d, get, (i, j, k), c, inner)) / f32::from(diag[c]),
            };
            own[row + i] = v;
        };
        if nx < 3 {
            match colour {
                Some(_) => {
                    for i in (first..nx).step_by(2) {
                        update(own, i);
                    }
                }
                None => {
                    for i in 0..nx {
                        let c = base + row + i;
                        let get = |n: usize| get_at(own, n);
                        out[row + i] = if fluid[c] == 0 {
                            0.0
                        } else {
                            let ax = match weights {
                                Some(w) => {
                                    w.diag[c] * get(c) - weighted_nb_sum(d, w, get, (i, j, k), c)
                                }
                                None => {
                                    f32::from(diag[c]) * get(c)
                                        - nb_sum_by(d, get, (i, j, k), c, inner)
                                }
                            };
                            b[c] - ax
                        };
                    }
                }
            }
            continue;
        }
        {
            let c0 = base + row;
            let dg = row_diag(d, diag, weights, j, k);
            let (bb, t) = (&b[c0..c0 + nx], &mut tmp[..nx]);
            if inner {
                let rows = [
                    &own[row..row + nx],
                    &own[row - nx..row],
                    &own[row + nx..row + 2 * nx],
                    &below[row..row + nx],
                    &above[row..row + nx],
                ];
                inner_nb(&rows, dg, t);
            } else {
                let present = [
                    (j > 0).then(|| &own[row - nx..row]),
                    (j + 1 < d.ny).then(|| &own[row + nx..row + 2 * nx]),
                    (k > 0).then(|| &below[row..row + nx]),
                    (k + 1 < d.nz).then(|| &above[row..row + nx]),
                ];
                edge_nb(&own[row..row + nx], present, dg, t);
            }
            let fl = &fluid[c0..c0 + nx];
            match colour {
                Some(_) => {
                    finish_smooth_row(bb, dg, t);
                    store_colour(&mut own[row..row + nx], t, fl, first);
                }
                None => {
                    let o = &mut out[row..row + nx];
                    residual_row(o, &own[row..row + nx], t, dg, Some(bb), fl);
                }
            }
        }
    }
}

/// t = (b + t)/d over a row whose neighbour sums are in t (every cell, its colour or
/// not: a branch-free loop that vectorises).
#[inline(always)]
fn finish_smooth_row_body(bb: &[f32], dg: RowDiag, t: &mut [f32]) {
    match dg {
        RowDiag::Plain(dg) => {
            for ((t, &b), &d) in t.iter_mut().zip(bb).zip(dg) {
                *t = (b + *t) / f32::from(d);
            }
        }
        RowDiag::Weighted(_, wd) => {
            for ((t, &b), &d) in t.iter_mut().zip(bb).zip(wd) {
                *t = (b + *t) / d;
            }
        }
    }
}

/// Runs a sequence of smoothing passes over the level, fused into one sweep through
/// memory (temporal blocking by z-slabs): pass p runs on slab k once pass p − 1 has
/// run on slabs k − 1 … k + 1, so a wavefront (step t: pass p on slab t − p) keeps the
/// few slabs in flight in cache instead of streaming the level once per pass.
///
/// Each pass on a slab is a fixed function of values that are final for it, so any order
/// that respects those dependencies gives the same bits: the thread count and the block
/// split do not change the result. That holds because of what the passes read: a colour
/// pass reads only the other colour of its neighbour slabs (which a neighbour one pass
/// ahead has not changed: it wrote this colour), `FirstRed` and `Prolong` read no
/// neighbour slab of x, and `Residual` writes no x. In parallel the slabs are cut into
/// two blocks per thread. Phase 1: each block runs the wavefront over the slabs it can reach without
/// touching a neighbouring block's (pass p on slabs k0 + 1 + p … k1 − 1 − p, a
/// trapezoid; the domain's ends do not shrink). Phase 2: the triangles left around each
/// cut (pass p on k0 − p … k0 + p), in pass order, in parallel; blocks are at least two
/// passes' worth of slabs long so that no two triangles touch each other's slabs.
fn smooth(lv: &mut Level, passes: &[Pass]) {
    smooth_dot(lv, passes, None);
}

/// `smooth`, and with `dots` Σ xᵢ·bᵢ of the result per `SUM_CHUNK` chunk (slab k's
/// chunks at `k · slab/SUM_CHUNK …`), each slab's right after its last pass, while it is
/// still in cache (the slab length must be a multiple of `SUM_CHUNK`). CG's r·z: adding
/// the slots in order gives `det_dot(b, x)`'s bits.
fn smooth_dot(lv: &mut Level, passes: &[Pass], dots: Option<&mut [f64]>) {
    let d = lv.dims;
    let (nz, np, ns) = (d.nz, passes.len(), d.slab());
    let per_slab = ns / SUM_CHUNK;
    if let Some(dots) = &dots {
        assert!(
            ns.is_multiple_of(SUM_CHUNK) && dots.len() == nz * per_slab,
            "smooth_dot: slabs must be whole chunks, one slot per chunk"
        );
    }
    let dots = dots.map(|v| SharedMut(v.as_mut_ptr()));
    let ptrs = [SharedMut(lv.x.as_mut_ptr()), SharedMut(lv.r.as_mut_ptr())];
    let lv = &*lv;
    // SAFETY (all calls below): the schedule above; a thread writes slab k only while
    // no other thread reads or writes slabs k − 1 … k + 1. The last pass on slab k is
    // the last write to it, so its dots read a final slab; each slot is written once.
    let run = |p: usize, k: usize, tmp: &mut [f32]| unsafe {
        smooth_slab(lv, ptrs, passes[p], k, tmp);
        if let (Some(dots), true) = (dots, p + 1 == np) {
            let x = std::slice::from_raw_parts(ptrs[0].at(k * ns), ns);
            let b = &lv.b[k * ns..(k + 1) * ns];
            for (c, (xc, bc)) in x.chunks(SUM_CHUNK).zip(b.chunks(SUM_CHUNK)).enumerate() {
                *dots.at(k * per_slab + c) = chunk_dot(bc, xc);
            }
        }
    };
    let wave = |lo: &dyn Fn(usize) -> usize, hi: &dyn Fn(usize) -> usize, tmp: &mut [f32]| {
        // inclusive ranges lo(p) ..= hi(p) of slabs for pass p; empty when lo > hi
        for t in lo(0)..=hi(0) + np - 1 {
            for p in 0..np.min(t + 1) {
                let k = t - p;
                if k >= lo(p) && k <= hi(p) {
                    run(p, k, tmp);
                }
            }
        }
    };
    let blocks = if d.len() < SERIAL_BELOW {
        1
    } else {
        (2 * rayon::current_num_threads())
            .min(nz / (2 * np + 2))
            .max(1)
    };
    if blocks == 1 {
        let mut tmp = vec![0.0; d.nx];
        wave(&|_| 0, &|_| nz - 1, &mut tmp);
        return;
    }
    let start = |b: usize| b * nz / blocks;
    (0..blocks).into_par_iter().for_each_init(
        || vec![0.0; d.nx],
        |tmp, b| {
            let (k0, k1) = (start(b), start(b + 1));
            let lo = |p: usize| if b == 0 { 0 } else { k0 + 1 + p };
            let hi = |p: usize| if b + 1 == blocks { nz - 1 } else { k1 - 1 - p };
            wave(&lo, &hi, tmp);
        },
    );
    (1..blocks).into_par_iter().for_each_init(
        || vec![0.0; d.nx],
        |tmp, b| {
            let k0 = start(b);
            for p in 0..np {
                for k in k0 - p..=k0 + p {
                    run(p, k, tmp);
                }
            }
        },
    );
}

/// 1-D prolongation weights: for each fine index, its two coarse parents (clamped).
fn parents(i: usize, nc: usize) -> [(usize, f32); 2] {
    let c = i / 2;
    let other = if i.is_multiple_of(2) {
        c.saturating_sub(1)
    } else {
        (c + 1).min(nc - 1)
    };
    [(c.min(nc - 1), 0.75), (other, 0.25)]
}

/// Per coarse index, the fine indices that prolong from it with their weights (the
/// transpose of `parents`, so restriction is exactly ½ Pᵀ).
fn children(nf: usize, nc: usize) -> Vec<Vec<(usize, f32)>> {
    let mut out = vec![Vec::new(); nc];
    for i in 0..nf {
        for (c, w) in parents(i, nc) {
            match out[c].iter_mut().find(|(f, _)| *f == i) {
                Some(e) => e.1 += w,
                None => out[c].push((i, w)),
            }
        }
    }
    out
}

/// Restriction and prolongation tables between two levels.
#[derive(Debug, Clone)]
struct Transfer {
    par: [Vec<[(usize, f32); 2]>; 3],
    chi: [Vec<Vec<(usize, f32)>>; 3],
    /// Coarse x indices whose children are the regular four, 2i−1 … 2i+2 with weights
    /// ¼ ¾ ¾ ¼ (all but the ends).
    regular_x: std::ops::Range<usize>,
}

impl Transfer {
    fn new(f: Dims, c: Dims) -> Self {
        let p = |nf: usize, nc: usize| (0..nf).map(|i| parents(i, nc)).collect::<Vec<_>>();
        let chi_x = children(f.nx, c.nx);
        let regular = |i: usize| {
            i > 0
                && chi_x[i]
                    == [
                        (2 * i - 1, 0.25),
                        (2 * i, 0.75),
                        (2 * i + 1, 0.75),
                        (2 * i + 2, 0.25),
                    ]
        };
        let lo = (0..c.nx).find(|&i| regular(i)).unwrap_or(c.nx);
        let hi = (lo..c.nx).find(|&i| !regular(i)).unwrap_or(c.nx);
        Self {
            par: [p(f.nx, c.nx), p(f.ny, c.ny), p(f.nz, c.nz)],
            chi: [chi_x, children(f.ny, c.ny), children(f.nz, c.nz)],
            regular_x: lo..hi,
        }
    }
}

/// Restriction of the fine residual `fr` into the coarse right-hand side `cb` (½ Pᵀ),
/// zero outside the coarse fluid. Row by row: each (z, y) pair of fine rows is added into
/// the whole coarse row, so every coarse cell sums its 64 terms in the order z, y, x, as
/// a per-cell loop would.
fn restrict(t: &Transfer, fd: Dims, cd: Dims, fr: &[f32], cfluid: &[u8], cb: &mut [f32]) {
    let r = t.regular_x.clone();
    let half = fd.nx.div_ceil(2);
    cb.par_chunks_mut(cd.slab())
        .with_min_len(serial_slabs(cd))
        .enumerate()
        .for_each_init(
            || (vec![0.0f32; half], vec![0.0f32; half]),
            |(ev, od), (kc, slab)| {
                for jc in 0..cd.ny {
                    let acc = &mut slab[jc * cd.nx..(jc + 1) * cd.nx];
                    acc.fill(0.0);
                    for &(kf, wz) in &t.chi[2][kc] {
                        for &(jf, wy) in &t.chi[1][jc] {
                            let wyz = wy * wz;
                            let base = fd.idx(0, jf, kf);
                            let row = &fr[base..base + fd.nx];
                            for ic in (0..r.start).chain(r.end..cd.nx) {
                                for &(iff, wx) in &t.chi[0][ic] {
                                    acc[ic] += wx * wyz * row[iff];
                                }
                            }
                            if r.is_empty() {
                                continue;
                            }
                            // ¼ ¾ ¾ ¼ from 2i−1 … 2i+2, (w·wyz)·r as above: the row split
                            // into even and odd cells first, so that the loop reads
                            // consecutive values and vectorises (same terms, same order)
                            let pairs = fd.nx / 2;
                            let (ev2, od2) = (&mut ev[..pairs], &mut od[..pairs]);
                            let row2 = &row[..2 * pairs];
                            for m in 0..pairs {
                                ev2[m] = row2[2 * m];
                                od2[m] = row2[2 * m + 1];
                            }
                            if fd.nx % 2 == 1 {
                                ev[pairs] = row[fd.nx - 1];
                            }
                            let (q, h) = (0.25 * wyz, 0.75 * wyz);
                            let n = r.len();
                            let (o_lo, e_c, o_c, e_hi) = (
                                &od[r.start - 1..r.start - 1 + n],
                                &ev[r.start..r.start + n],
                                &od[r.start..r.start + n],
                                &ev[r.start + 1..r.start + 1 + n],
                            );
                            for (m, a) in acc[r.clone()].iter_mut().enumerate() {
                                *a += q * o_lo[m];
                                *a += h * e_c[m];
                                *a += h * o_c[m];
                                *a += q * e_hi[m];
                            }
                        }
                    }
                    let cf = &cfluid[cd.idx(0, jc, kc)..cd.idx(0, jc, kc) + cd.nx];
                    for (a, &f) in acc.iter_mut().zip(cf) {
                        *a = if f == 0 { 0.0 } else { 0.5 * *a };
                    }
                }
            },
        );
}

/// The coarse level a `Pass::Prolong` reads: its x and dims, and the transfer tables.
#[derive(Clone, Copy)]
struct Coarse<'a> {
    t: &'a Transfer,
    dims: Dims,
    x: &'a [f32],
}

/// Adds the trilinear prolongation of the coarse x into fine z-slab k (`slab`) on fluid
/// cells; `tmp` holds at least a fine row.
/// Row by row over the four coarse rows a fine row reads; each cell sums its 8 terms in
/// the order z, y, x. The weights are products of ¼ and ¾, exact in f32, so forming them
/// per row instead of per term gives the same values. Away from the ends of a row the
/// even and odd fine cells are formed apart (consecutive coarse values each, so the loops
/// vectorise) and then interleaved.
fn prolong_slab(c: Coarse, fd: Dims, ffluid: &[u8], k: usize, slab: &mut [f32], tmp: &mut [f32]) {
    let (t, cd, cx) = (c.t, c.dims, c.x);
    // fine cells 2m and 2m + 1 for m in 1..hi have the unclamped parents m, m ∓ 1
    let hi = (cd.nx.saturating_sub(1)).min(fd.nx / 2).max(1);
    let n = hi - 1;
    let (se, rest) = tmp.split_at_mut(n);
    let so = &mut rest[..n];
    for j in 0..fd.ny {
        let mut rows = [(&cx[..0], 0.0f32); 4];
        let mut nr = 0;
        for &(kc, wz) in &t.par[2][k] {
            for &(jc, wy) in &t.par[1][j] {
                let base = cd.idx(0, jc, kc);
                rows[nr] = (&cx[base..base + cd.nx], wy * wz);
                nr += 1;
            }
        }
        let fl = &ffluid[fd.idx(0, j, k)..fd.idx(0, j, k) + fd.nx];
        let out = &mut slab[j * fd.nx..(j + 1) * fd.nx];
        let cell = |i: usize| {
            let [(i0, w0), (i1, w1)] = t.par[0][i];
            let mut s = 0.0f32;
            for &(row, wyz) in &rows {
                s += w0 * wyz * row[i0];
                s += w1 * wyz * row[i1];
            }
            s
        };
        if n > 0 {
            prolong_row(&rows, se, so, &mut out[2..2 + 2 * n], &fl[2..2 + 2 * n]);
        }
        for i in (0..2.min(fd.nx)).chain((2 + 2 * n).max(2)..fd.nx) {
            if fl[i] != 0 {
                out[i] += cell(i);
            }
        }
    }
}

/// The regular part of a fine row of `prolong_slab`: fine cells 2m + 2 (even, parents
/// m + 1 and m) and 2m + 3 (odd, parents m + 1 and m + 2) for m < n, formed apart in
/// `se`/`so` (consecutive coarse values, so the loops vectorise) and interleaved into
/// `out` on the fluid cells.
#[inline(always)]
fn prolong_row_body(
    rows: &[(&[f32], f32); 4],
    se: &mut [f32],
    so: &mut [f32],
    out: &mut [f32],
    fl: &[u8],
) {
    let n = se.len();
    se.fill(0.0);
    so.fill(0.0);
    for &(row, wyz) in rows {
        let (a, b) = (0.75 * wyz, 0.25 * wyz);
        let (lo, c, up) = (&row[0..n], &row[1..1 + n], &row[2..2 + n]);
        for m in 0..n {
            se[m] += a * c[m];
            se[m] += b * lo[m];
            so[m] += a * c[m];
            so[m] += b * up[m];
        }
    }
    for (((o, f), &e), &od) in out
        .chunks_exact_mut(2)
        .zip(fl.chunks_exact(2))
        .zip(&*se)
        .zip(&*so)
    {
        o[0] = select(f[0] != 0, o[0] + e, o[0]);
        o[1] = select(f[1] != 0, o[1] + od, o[1]);
    }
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
        let mut levels = vec![Level::new(dims, fluid.to_vec(), &open)];
        let mut transfers = Vec::new();
        loop {
            let f = levels.last().unwrap();
            let fd = f.dims;
            if fd.nx.min(fd.ny).min(fd.nz) <= 4 || fd.len() <= 512 {
                break;
            }
            let cd = Dims::new(fd.nx.div_ceil(2), fd.ny.div_ceil(2), fd.nz.div_ceil(2));
            // A coarse cell is fluid when any of its children is.
            let mut cf = vec![0u8; cd.len()];
            for c in 0..fd.len() {
                if f.fluid[c] != 0 {
                    let (i, j, k) = fd.ijk(c);
                    cf[cd.idx(i / 2, j / 2, k / 2)] = 1;
                }
            }
            transfers.push(Transfer::new(fd, cd));
            let lv = match f.coarse_weights(cd, &cf, &open) {
                Some(w) => Level::weighted(cd, cf, w),
                None => Level::new(cd, cf, &open),
            };
            levels.push(lv);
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

    /// Applies `x = M⁻¹ r` (one symmetric V-cycle) using the finest level's `b` as input;
    /// with `dots`, also b·x per chunk as `smooth_dot` forms it (finest level only).
    fn vcycle(&mut self, l: usize, dots: Option<&mut [f64]>) {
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
        // it is still above, CG restarts from it (rarely: aiming the recurrence at half
        // the tolerance instead cost the jet, arch and rocket up to one iteration a step
        // for no restart saved).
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

    /// Preconditioned CG from the residual in `self.r`; returns the iterations used.
    fn cg(&mut self, p: &mut [f32], bnorm: f64, tolerance: f64, max_iterations: usize) -> usize {
        let d = self.levels[0].dims;
        let mut it = 0;
        let mut rz = self.precondition();
        self.s.copy_from_slice(&self.z);
        while it < max_iterations {
            it += 1;
            let lv0 = &self.levels[0];
            let sq = residual_dot(
                d,
                &lv0.diag,
                &lv0.fluid,
                &self.s,
                None,
                &mut self.q,
                Some(&self.s),
                &mut self.dots,
            );
            if sq <= 0.0 {
                break;
            }
            let alpha = (rz / sq) as f32;
            let (s, q) = (&self.s, &self.q);
            // p += αs, r −= αq and ‖r‖² in one pass, over det_sum's chunks (same bits)
            let partial: Vec<f64> = p
                .par_chunks_mut(SUM_CHUNK)
                .zip(self.r.par_chunks_mut(SUM_CHUNK))
                .enumerate()
                .map(|(c, (pc, rc))| {
                    let lo = c * SUM_CHUNK;
                    let (sc, qc) = (&s[lo..lo + pc.len()], &q[lo..lo + pc.len()]);
                    for (((pv, rv), &sv), &qv) in pc.iter_mut().zip(rc.iter_mut()).zip(sc).zip(qc) {
                        *pv += alpha * sv;
                        *rv -= alpha * qv;
                    }
                    chunk_dot(rc, rc)
                })
                .collect();
            let rnorm = partial.iter().sum::<f64>().sqrt();
            if rnorm / bnorm <= tolerance {
                break;
            }
            let rz_new = self.precondition();
            let beta = (rz_new / rz) as f32;
            rz = rz_new;
            let z = &self.z;
            self.s
                .par_iter_mut()
                .zip(z.par_iter())
                .with_min_len(4096)
                .for_each(|(sv, &zv)| *sv = zv + beta * *sv);
        }
        it
    }

    /// z = M⁻¹ r; returns r·z (`det_dot(r, z)`'s bits).
    fn precondition(&mut self) -> f64 {
        // the V-cycle reads the finest level's b and leaves its result in x: lend it r
        // and take x as z instead of copying (the V-cycle clears x first)
        std::mem::swap(&mut self.levels[0].b, &mut self.r);
        // r·z summed by the V-cycle's last pass as it leaves each slab, where it can
        // (z is final there: a closed box still removes z's mean afterwards)
        let mut dots = std::mem::take(&mut self.dots);
        let fused = !dots.is_empty() && !self.all_closed();
        self.vcycle(0, fused.then_some(&mut dots[..]));
        std::mem::swap(&mut self.levels[0].b, &mut self.r);
        std::mem::swap(&mut self.z, &mut self.levels[0].x);
        if self.all_closed() {
            let fluid = std::mem::take(&mut self.levels[0].fluid);
            remove_mean(&mut self.z, &fluid);
            self.levels[0].fluid = fluid;
        }
        let rz = if fused {
            dots.iter().sum()
        } else {
            det_dot(&self.r, &self.z)
        };
        self.dots = dots;
        rz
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::field::on_threads;

    fn random_rhs(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 33) as f32 / (1u64 << 31) as f32) - 0.5
            })
            .collect()
    }

    fn iterations_for(n: usize) -> usize {
        let d = Dims::new(n, n, n);
        let mut fluid = vec![1u8; d.len()];
        // a solid block in the middle, so the hierarchy has to cope with obstacles
        for k in n / 3..n / 2 {
            for j in n / 3..2 * n / 3 {
                for i in n / 4..n / 2 {
                    fluid[d.idx(i, j, k)] = 0;
                }
            }
        }
        let mut open = [false; 6];
        open[3] = true; // open top, like a smoke scene
        let mut solver = PoissonSolver::new(d, &fluid, open);
        let b = random_rhs(d.len(), 7);
        let mut p = vec![0.0; d.len()];
        let st = solver.solve(&mut b.clone(), &mut p, SolveParams::default());
        assert!(st.relative_residual <= 1e-5, "{st:?}");
        // Check the reported residual independently.
        let mut ap = vec![0.0; d.len()];
        solver.apply(&p, &mut ap);
        let (mut rr, mut bb) = (0.0f64, 0.0f64);
        for c in 0..d.len() {
            if solver.fluid()[c] != 0 {
                rr += ((b[c] - ap[c]) as f64).powi(2);
                bb += (b[c] as f64).powi(2);
            }
        }
        assert!((rr / bb).sqrt() <= 1.01e-5);
        st.iterations
    }

    #[test]
    fn mgpcg_converges_with_flat_iteration_count() {
        let small = iterations_for(32);
        let large = iterations_for(64);
        eprintln!("MGPCG iterations: 32³ {small}, 64³ {large}");
        assert!(small <= 20, "32³ took {small} iterations");
        assert!(large <= small + 3, "32³: {small}, 64³: {large}");
    }

    /// A wall across the box with a one-cell slit (the rocket's underground channel in
    /// miniature): the coarse levels carry the slit as face fractions, which takes 13
    /// iterations at 64³ where the plain coarse operator took 21 (the open box: 8). A box
    /// without solids keeps the plain operator on every level.
    #[test]
    fn a_thin_slit_keeps_the_iteration_count_low() {
        let n = 64;
        let d = Dims::new(n, n, n);
        let mut fluid = vec![1u8; d.len()];
        for k in 0..n {
            for i in 0..n {
                for j in n / 3..n / 3 + 3 {
                    if i != n / 2 + 1 {
                        fluid[d.idx(i, j, k)] = 0;
                    }
                }
            }
        }
        let mut open = [false; 6];
        open[3] = true;
        let mut solver = PoissonSolver::new(d, &fluid, open);
        let mut b = random_rhs(d.len(), 5);
        let mut p = vec![0.0; d.len()];
        let st = solver.solve(&mut b, &mut p, SolveParams::default());
        eprintln!("slit 64³: {st:?}");
        assert!(solver.levels[1..].iter().any(|l| l.weights.is_some()));
        assert!(st.relative_residual <= 1e-5, "{st:?}");
        assert!(st.iterations <= 15, "{st:?}");
        let plain = PoissonSolver::new(d, &vec![1u8; d.len()], open);
        assert!(plain.levels.iter().all(|l| l.weights.is_none()));
    }

    /// The level's smoothing passes and residual one cell at a time, straight from the
    /// definitions (`nb_sum` / `weighted_nb_sum`): the reference of the row kernels.
    fn reference_pass(lv: &mut Level, pass: Pass) {
        let d = lv.dims;
        for c in 0..d.len() {
            let (i, j, k) = d.ijk(c);
            let red = (i + j + k) % 2 == 0;
            let diag = |c: usize| match &lv.weights {
                Some(w) => w.diag[c],
                None => f32::from(lv.diag[c]),
            };
            match pass {
                Pass::FirstRed => {
                    lv.x[c] = if red && lv.fluid[c] != 0 {
                        (lv.b[c] + 0.0) / diag(c)
                    } else {
                        0.0
                    };
                }
                Pass::Colour(col) if (i + j + k) % 2 == col && lv.fluid[c] != 0 => {
                    let nb = match &lv.weights {
                        Some(w) => weighted_nb_sum(d, w, |n| lv.x[n], (i, j, k), c),
                        None => nb_sum(d, &lv.x, (i, j, k), c, inner_row(d, j, k)),
                    };
                    lv.x[c] = (lv.b[c] + nb) / diag(c);
                }
                Pass::Colour(_) => {}
                Pass::Prolong(_) => unreachable!("the prolongation test forms it itself"),
                Pass::Residual => {
                    lv.r[c] = if lv.fluid[c] == 0 {
                        0.0
                    } else {
                        let ax = match &lv.weights {
                            Some(w) => {
                                w.diag[c] * lv.x[c]
                                    - weighted_nb_sum(d, w, |n| lv.x[n], (i, j, k), c)
                            }
                            None => {
                                f32::from(lv.diag[c]) * lv.x[c]
                                    - nb_sum(d, &lv.x, (i, j, k), c, inner_row(d, j, k))
                            }
                        };
                        lv.b[c] - ax
                    };
                }
            }
        }
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn fused_smoothing_and_the_residual_equal_the_per_cell_definitions_bit_for_bit() {
        // a plain level with scattered solids and a level with face fractions (the first
        // coarse level of a 64³ box with a slit wall)
        let d = Dims::new(41, 36, 48);
        let mut fluid: Vec<u8> = random_rhs(d.len(), 9)
            .iter()
            .map(|&r| u8::from(r > -0.35))
            .collect();
        fluid[d.idx(5, 5, 5)] = 1;
        let plain = PoissonSolver::new(d, &fluid, [true, false, false, true, false, true]);
        let n = 64;
        let sd = Dims::new(n, n, n);
        let mut slit = vec![1u8; sd.len()];
        for (c, f) in slit.iter_mut().enumerate() {
            let (i, j, _) = sd.ijk(c);
            if (n / 3..n / 3 + 3).contains(&j) && i != n / 2 + 1 {
                *f = 0;
            }
        }
        let weighted = PoissonSolver::new(sd, &slit, [false, false, false, true, false, false]);
        let passes = [
            Pass::FirstRed,
            Pass::Colour(1),
            Pass::Colour(0),
            Pass::Colour(1),
            Pass::Residual,
        ];
        assert!(
            plain.levels[0].weights.is_none() && weighted.levels[1].weights.is_some(),
            "one plain level and one with face fractions are under test"
        );
        for mut lv in [plain.levels[0].clone(), weighted.levels[1].clone()] {
            assert!(
                lv.dims.len() >= SERIAL_BELOW,
                "the parallel schedule is under test"
            );
            lv.b = random_rhs(lv.dims.len(), 11);
            let mut want = lv.clone();
            for &p in &passes {
                reference_pass(&mut want, p);
            }
            for &p in &[Pass::Colour(0), Pass::Colour(1)] {
                reference_pass(&mut want, p);
            }
            for threads in [1, 2, 3, 4] {
                let mut got = lv.clone();
                on_threads(threads, || {
                    smooth(&mut got, &passes);
                    smooth(&mut got, &[Pass::Colour(0), Pass::Colour(1)]);
                });
                assert_eq!(
                    bits(&got.x),
                    bits(&want.x),
                    "{threads} threads, weighted: {}",
                    lv.weights.is_some()
                );
                assert_eq!(
                    bits(&got.r),
                    bits(&want.r),
                    "{threads} threads: residual pass"
                );
            }
            // the residual against b − A x cell by cell
            let x = want.x.clone();
            let mut r = vec![0.0; x.len()];
            residual(
                lv.dims,
                &lv.diag,
                lv.weights.as_ref(),
                &lv.fluid,
                &x,
                Some(&lv.b),
                &mut r,
                |_, _| (),
            );
            let dd = lv.dims;
            for c in 0..dd.len() {
                let (i, j, k) = dd.ijk(c);
                let want_r = if lv.fluid[c] == 0 {
                    0.0
                } else {
                    match &lv.weights {
                        Some(w) => {
                            lv.b[c]
                                - (w.diag[c] * x[c]
                                    - weighted_nb_sum(dd, w, |n| x[n], (i, j, k), c))
                        }
                        None => {
                            lv.b[c]
                                - (f32::from(lv.diag[c]) * x[c]
                                    - nb_sum(dd, &x, (i, j, k), c, inner_row(dd, j, k)))
                        }
                    }
                };
                assert_eq!(
                    r[c].to_bits(),
                    want_r.to_bits(),
                    "residual at {:?}",
                    (i, j, k)
                );
            }
        }
    }

    #[test]
    fn r_dot_z_summed_by_the_last_pass_equals_its_own_pass_bit_for_bit() {
        // slabs of 64 × 64 = one SUM_CHUNK; scattered solids, one open side
        let d = Dims::new(64, 64, 40);
        let fluid: Vec<u8> = random_rhs(d.len(), 31)
            .iter()
            .map(|&r| u8::from(r > -0.4))
            .collect();
        let open = [false, false, false, true, false, false];
        let solver = PoissonSolver::new(d, &fluid, open);
        assert_eq!(solver.dots.len(), d.len() / SUM_CHUNK);
        let mut lv = solver.levels[0].clone();
        lv.b = random_rhs(d.len(), 32);
        let passes = [
            Pass::FirstRed,
            Pass::Colour(1),
            Pass::Colour(0),
            Pass::Colour(1),
        ];
        for threads in [1, 2, 3] {
            let mut got = lv.clone();
            let mut dots = vec![f64::NAN; d.len() / SUM_CHUNK];
            on_threads(threads, || smooth_dot(&mut got, &passes, Some(&mut dots)));
            let want = det_dot(&got.b, &got.x);
            let sum: f64 = dots.iter().sum();
            assert_eq!(sum.to_bits(), want.to_bits(), "{threads} threads");
        }
        // a whole solve: fused r·z against the separate pass (the solver without slots)
        let b = random_rhs(d.len(), 33);
        let params = SolveParams {
            tolerance: 1e-6,
            max_iterations: 40,
        };
        let run = |fused: bool| {
            let mut s = solver.clone();
            if !fused {
                s.dots.clear();
            }
            let (mut bb, mut p) = (b.clone(), vec![0.0; d.len()]);
            let stats = s.solve(&mut bb, &mut p, params);
            (stats.iterations, bits(&p))
        };
        let (fused, separate) = (run(true), run(false));
        assert!(fused.0 > 2, "{} iterations", fused.0);
        assert_eq!(fused, separate);
    }

    #[test]
    fn the_fused_prolongation_pass_equals_prolongation_then_smoothing() {
        let n = 48;
        let d = Dims::new(n, n + 2, n - 3);
        let mut fluid = vec![1u8; d.len()];
        for (c, f) in fluid.iter_mut().enumerate() {
            let (i, j, _) = d.ijk(c);
            if j == n / 3 && i != 7 {
                *f = 0;
            }
        }
        let solver = PoissonSolver::new(d, &fluid, [false, false, false, true, false, false]);
        let (fine, coarse) = (&solver.levels[0], &solver.levels[1]);
        let cx = random_rhs(coarse.dims.len(), 21);
        let c = Coarse {
            t: &solver.transfers[0],
            dims: coarse.dims,
            x: &cx,
        };
        let mut lv = fine.clone();
        lv.b = random_rhs(d.len(), 22);
        lv.x = random_rhs(d.len(), 23);
        let mut want = lv.clone();
        let mut tmp = vec![0.0; d.nx];
        for (k, slab) in want.x.chunks_mut(d.slab()).enumerate() {
            prolong_slab(c, d, &fine.fluid, k, slab, &mut tmp);
        }
        for p in [Pass::Colour(1), Pass::Colour(0)] {
            reference_pass(&mut want, p);
        }
        for threads in [1, 2, 3] {
            let mut got = lv.clone();
            on_threads(threads, || {
                smooth(
                    &mut got,
                    &[Pass::Prolong(c), Pass::Colour(1), Pass::Colour(0)],
                )
            });
            assert_eq!(bits(&got.x), bits(&want.x), "{threads} threads");
        }
    }

    #[test]
    fn closed_box_is_solved_up_to_a_constant() {
        let d = Dims::new(16, 16, 16);
        let fluid = vec![1u8; d.len()];
        let mut solver = PoissonSolver::new(d, &fluid, [false; 6]);
        let mut b = random_rhs(d.len(), 3);
        remove_mean(&mut b, &fluid);
        let mut p = vec![0.0; d.len()];
        let st = solver.solve(&mut b, &mut p, SolveParams::default());
        assert!(st.relative_residual <= 1e-5, "{st:?}");
    }

    #[test]
    fn transfer_weights_are_transposes() {
        for (nf, nc) in [(8, 4), (9, 5), (5, 3)] {
            let ch = children(nf, nc);
            for i in 0..nf {
                for (c, _) in parents(i, nc) {
                    assert!(ch[c].iter().any(|&(f, _)| f == i));
                }
                let total: f32 = parents(i, nc).iter().map(|p| p.1).sum();
                assert_eq!(total, 1.0);
            }
            let sum: f32 = ch.iter().flatten().map(|p| p.1).sum();
            assert_eq!(sum, nf as f32);
        }
    }
}
