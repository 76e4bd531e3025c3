//! The red-black Gauss–Seidel smoother of the V-cycle: the passes a sweep is made of,
//! their row kernels, and the temporal blocking that fuses a sequence of passes into one
//! sweep through memory, in parallel with the same bits for any thread count.

use super::SERIAL_BELOW;
use super::rows::{RowDiag, edge_nb, inner_nb, residual_row, row_diag, select};
use super::system::{Level, inner_row, nb_sum_by, weighted_nb_sum};
use super::transfer::{Coarse, prolong_slab};
use crate::sim::field::{SUM_CHUNK, SharedMut};
use crate::sim::simd::{avx2_dispatch, chunk_dot};
use rayon::prelude::*;

/// A sequence of N smoothing passes on the stack (no allocation in the V-cycle): `first`
/// and `last` where given, colour passes alternating from black in the slots between.
pub(super) fn passes<'a, const N: usize>(
    first: Option<Pass<'a>>,
    last: Option<Pass<'a>>,
) -> [Pass<'a>; N] {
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
pub(super) enum Pass<'a> {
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

/// The first red pass of slab k from x = 0 (`first_red_row` per row) into `own`.
fn first_red_slab(lv: &Level, k: usize, own: &mut [f32]) {
    let d = lv.dims;
    let (nx, base) = (d.nx, k * d.slab());
    let (diag, fluid, b) = (&lv.diag, &lv.fluid, &lv.b);
    let weights = lv.weights.as_ref();
    for (j, row) in own.chunks_mut(nx).enumerate() {
        let c0 = base + j * nx;
        // the row's fluid span (`Level::spans`), 0 outside it
        let (s0, s1) = if nx < 3 {
            (0, nx)
        } else {
            lv.spans[j + d.ny * k]
        };
        row[..s0].fill(0.0);
        row[s1..].fill(0.0);
        if s0 == s1 {
            continue;
        }
        let first = ((j + k + s0) % 2) as u32;
        let (fl, bb) = (&fluid[c0 + s0..c0 + s1], &b[c0 + s0..c0 + s1]);
        let dg = row_diag(d, diag, weights, j, k);
        let dg = if nx < 3 { dg } else { dg.span((s0, s1)) };
        first_red_row(&mut row[s0..s1], bb, dg, fl, first);
    }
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
            first_red_slab(lv, k, own);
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
            // the row's fluid span (`Level::spans`): the cells outside it are not fluid,
            // so a colour pass leaves them and the residual is 0 there
            let (s0, s1) = lv.spans[j + d.ny * k];
            if colour.is_none() {
                out[row..row + s0].fill(0.0);
                out[row + s1..row + nx].fill(0.0);
            }
            if s0 == s1 {
                continue;
            }
            let (n, first) = (s1 - s0, (first + s0) % 2);
            let (c0, row) = (base + row + s0, row + s0);
            let dg = row_diag(d, diag, weights, j, k).span((s0, s1));
            let (bb, t) = (&b[c0..c0 + n], &mut tmp[..n]);
            if inner {
                let rows = [
                    &own[row..row + n],
                    &own[row - nx..row - nx + n],
                    &own[row + nx..row + nx + n],
                    &below[row..row + n],
                    &above[row..row + n],
                ];
                inner_nb(&rows, dg, t);
            } else {
                let present = [
                    (j > 0).then(|| &own[row - nx..row - nx + n]),
                    (j + 1 < d.ny).then(|| &own[row + nx..row + nx + n]),
                    (k > 0).then(|| &below[row..row + n]),
                    (k + 1 < d.nz).then(|| &above[row..row + n]),
                ];
                edge_nb(&own[row..row + n], present, dg, t);
            }
            let fl = &fluid[c0..c0 + n];
            match colour {
                Some(_) => {
                    finish_smooth_row(bb, dg, t);
                    store_colour(&mut own[row..row + n], t, fl, first);
                }
                None => {
                    let o = &mut out[row..row + n];
                    residual_row(o, &own[row..row + n], t, dg, Some(bb), fl);
                }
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
pub(super) fn smooth(lv: &mut Level, passes: &[Pass]) {
    smooth_dot(lv, passes, None);
}

/// `smooth`, and with `dots` Σ xᵢ·bᵢ of the result per `SUM_CHUNK` chunk (slab k's
/// chunks at `k · slab/SUM_CHUNK …`), each slab's right after its last pass, while it is
/// still in cache (the slab length must be a multiple of `SUM_CHUNK`). CG's r·z: adding
/// the slots in order gives `det_dot(b, x)`'s bits.
pub(super) fn smooth_dot(lv: &mut Level, passes: &[Pass], dots: Option<&mut [f64]>) {
    let d = lv.dims;
    // the raw writes below need whole arrays (the finest level's x is lent by the CG)
    assert!(
        lv.x.len() == d.len() && lv.r.len() == d.len() && lv.b.len() == d.len(),
        "smooth_dot: x, r and b must have one value per cell"
    );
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

avx2_dispatch! {
    fn store_colour(o: &mut [f32], t: &[f32], fl: &[u8], first: usize) => store_colour_body;
    fn first_red_row(row: &mut [f32], bb: &[f32], dg: RowDiag, fl: &[u8], first: u32) => first_red_row_body;
    fn finish_smooth_row(bb: &[f32], dg: RowDiag, t: &mut [f32]) => finish_smooth_row_body;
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
