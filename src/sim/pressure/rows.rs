//! The operator's row kernels: the neighbour sums and the residual of one x-row of a
//! level at a time, as branch-free loops over row slices that the compiler vectorises
//! (built for AVX2 where the CPU has it, `simd::avx2_dispatch`), in the order of the
//! per-cell definitions of `system`, so the same bits.

use super::system::{Weights, inner_row};
use crate::sim::field::Dims;
use crate::sim::simd::avx2_dispatch;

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

avx2_dispatch! {
    pub(super) fn inner_nb(rows: &[&[f32]; 5], dg: RowDiag, nb: &mut [f32]) => inner_nb_body;
    pub(super) fn residual_row(o: &mut [f32], xc: &[f32], nb: &[f32], dg: RowDiag, b: Option<&[f32]>, fl: &[u8]) => residual_row_body;
}

/// The diagonal of an interior row: the plain operator's bytes, or a face-fraction
/// level's weight rows (`weight_rows`) and sums.
#[derive(Clone, Copy)]
pub(super) enum RowDiag<'a> {
    Plain(&'a [u8]),
    Weighted([&'a [f32]; 5], &'a [f32]),
}

impl<'a> RowDiag<'a> {
    /// The part of the row's diagonal for its cells [s0, s1) (a row's fluid span,
    /// `Level::span`).
    #[inline(always)]
    pub(super) fn span(self, (s0, s1): (usize, usize)) -> RowDiag<'a> {
        match self {
            RowDiag::Plain(d) => RowDiag::Plain(&d[s0..s1]),
            RowDiag::Weighted([wx, a, b, c, e], wd) => RowDiag::Weighted(
                [
                    &wx[s0..s1 + 1],
                    &a[s0..s1],
                    &b[s0..s1],
                    &c[s0..s1],
                    &e[s0..s1],
                ],
                &wd[s0..s1],
            ),
        }
    }
}

/// The diagonal of row (j, k): the plain operator's bytes, or the level's face-fraction
/// rows and sums.
#[inline(always)]
pub(super) fn row_diag<'a>(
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

/// nb[i] = the (weighted) neighbour sum of the cells [s0, s1) of row (j, k) of `x` (`dg`
/// and `nb` of that span), as `nb_sum_by` / `weighted_nb_sum` form it: the same values
/// as over the whole row on every cell but the span's two ends where those lie inside
/// the row (a fluid span has a non-fluid cell at either end, `Level::span`; s1 − s0 ≥ 3).
#[inline(always)]
pub(super) fn row_nb_sums(
    d: Dims,
    x: &[f32],
    (j, k): (usize, usize),
    (s0, s1): (usize, usize),
    dg: RowDiag,
    nb: &mut [f32],
) {
    let (nx, row, n) = (d.nx, d.idx(s0, j, k), s1 - s0);
    if inner_row(d, j, k) {
        let s = d.slab();
        let rows = [
            &x[row..row + n],
            &x[row - nx..row - nx + n],
            &x[row + nx..row + nx + n],
            &x[row - s..row - s + n],
            &x[row + s..row + s + n],
        ];
        inner_nb(&rows, dg, nb);
    } else {
        let present = [
            (j > 0).then(|| &x[row - nx..row - nx + n]),
            (j + 1 < d.ny).then(|| &x[row + nx..row + nx + n]),
            (k > 0).then(|| &x[row - d.slab()..row - d.slab() + n]),
            (k + 1 < d.nz).then(|| &x[row + d.slab()..row + d.slab() + n]),
        ];
        edge_nb(&x[row..row + n], present, dg, nb);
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
pub(super) fn edge_nb(xc: &[f32], present: [Option<&[f32]>; 4], dg: RowDiag, t: &mut [f32]) {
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
pub(super) fn select(take: bool, a: f32, b: f32) -> f32 {
    let m = (take as u32).wrapping_neg();
    f32::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}
