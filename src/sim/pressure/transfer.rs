//! Multigrid transfers between a level and the next coarser one: trilinear prolongation
//! (weights ¾ ¼ per axis) and restriction as its scaled transpose (½ Pᵀ), row by row
//! with the regular ¼ ¾ ¾ ¼ pattern spelled out so that the loops vectorise.

use super::rows::select;
use super::serial_slabs;
use crate::sim::field::Dims;
use crate::sim::simd::avx2_dispatch;
use rayon::prelude::*;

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
pub(super) struct Transfer {
    par: [Vec<[(usize, f32); 2]>; 3],
    chi: [Vec<Vec<(usize, f32)>>; 3],
    /// Coarse x indices whose children are the regular four, 2i−1 … 2i+2 with weights
    /// ¼ ¾ ¾ ¼ (all but the ends).
    regular_x: std::ops::Range<usize>,
}

impl Transfer {
    pub(super) fn new(f: Dims, c: Dims) -> Self {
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
pub(super) fn restrict(
    t: &Transfer,
    fd: Dims,
    cd: Dims,
    fr: &[f32],
    cfluid: &[u8],
    cb: &mut [f32],
) {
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
pub(super) struct Coarse<'a> {
    pub(super) t: &'a Transfer,
    pub(super) dims: Dims,
    pub(super) x: &'a [f32],
}

/// Adds the trilinear prolongation of the coarse x into fine z-slab k (`slab`) on fluid
/// cells; `tmp` holds at least a fine row.
/// Row by row over the four coarse rows a fine row reads; each cell sums its 8 terms in
/// the order z, y, x. The weights are products of ¼ and ¾, exact in f32, so forming them
/// per row instead of per term gives the same values. Away from the ends of a row the
/// even and odd fine cells are formed apart (consecutive coarse values each, so the loops
/// vectorise) and then interleaved.
pub(super) fn prolong_slab(
    c: Coarse,
    fd: Dims,
    ffluid: &[u8],
    k: usize,
    slab: &mut [f32],
    tmp: &mut [f32],
) {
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

avx2_dispatch! {
    fn prolong_row(rows: &[(&[f32], f32); 4], se: &mut [f32], so: &mut [f32], out: &mut [f32], fl: &[u8]) => prolong_row_body;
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

#[cfg(test)]
mod tests {
    use super::*;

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
