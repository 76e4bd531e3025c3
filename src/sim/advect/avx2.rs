//! The row kernels with AVX2, 8 samples at a time: the same operations in the same order
//! as `forward_sample` / `backward_sample` (no fused multiply-adds), so the same bits.
//! The first RK2 stage uses the full 8-corner stencil where the scalar code skips the
//! zero-weight corners; the two differ at most in the sign of a zero, which moves no
//! point (see `sample_sparse`). Written by hand: no crate vectorises gathers like these.

use super::{Ctx, Dims, LatticeAxes, Layout, SharedMut, corner_offsets};
use std::arch::x86_64::*;

#[derive(Clone, Copy)]
struct V3 {
    x: __m256,
    y: __m256,
    z: __m256,
}

/// One axis of `stencil`: clamped coordinate → (lower index, weight).
#[inline]
#[target_feature(enable = "avx2")]
fn axis(p: __m256, n: usize) -> (__m256i, __m256) {
    // max(p, 0) returns 0 for a NaN p, like f32::max; n − 1 through i32 (n < 2³¹,
    // asserted by `advect`): the same value in one conversion, not the u64 sequence
    let f = _mm256_min_ps(
        _mm256_max_ps(p, _mm256_setzero_ps()),
        _mm256_set1_ps((n - 1) as i32 as f32),
    );
    let i = _mm256_min_epi32(_mm256_cvttps_epi32(f), _mm256_set1_epi32((n - 2) as i32));
    (i, _mm256_sub_ps(f, _mm256_cvtepi32_ps(i)))
}

/// `stencil` for 8 points: base indices and weights.
#[inline]
#[target_feature(enable = "avx2")]
fn stencil(l: Layout, g: V3) -> (__m256i, V3) {
    let d = l.dims;
    let x = axis(_mm256_sub_ps(g.x, _mm256_set1_ps(l.offset.x)), d.nx);
    let y = axis(_mm256_sub_ps(g.y, _mm256_set1_ps(l.offset.y)), d.ny);
    let z = axis(_mm256_sub_ps(g.z, _mm256_set1_ps(l.offset.z)), d.nz);
    combine(d, [x, y, z])
}

/// The stencil of array dims `d` from its three axes (`axis`).
#[inline]
#[target_feature(enable = "avx2")]
fn combine(d: Dims, [(ix, tx), (iy, ty), (iz, tz)]: [(__m256i, __m256); 3]) -> (__m256i, V3) {
    let yz = _mm256_add_epi32(iy, _mm256_mullo_epi32(iz, _mm256_set1_epi32(d.ny as i32)));
    let b = _mm256_add_epi32(ix, _mm256_mullo_epi32(yz, _mm256_set1_epi32(d.nx as i32)));
    (
        b,
        V3 {
            x: tx,
            y: ty,
            z: tz,
        },
    )
}

#[inline]
#[target_feature(enable = "avx2")]
fn lerp(a: __m256, b: __m256, t: __m256) -> __m256 {
    _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), t))
}

/// The 8 corners of each of 8 stencils. Where the 8 bases are consecutive (the 8
/// points lie in 8 neighbouring cells of a row: every lattice point, and most
/// backtraced ones where the flow is slow or uniform) each corner is one contiguous
/// load instead of a gather; the values are the same either way.
///
/// `LOADS`: fetch each lane's pair with its own 8-byte load instead of a gather (the
/// same values; `Kernel::Loads`, for CPUs whose gathers are microcoded and slow).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn corners<const LOADS: bool>(f: &[f32], b: __m256i, offs: &[usize; 8]) -> [__m256; 8] {
    if let Some(b0) = consecutive(b) {
        // SAFETY: lanes 0..8 of each corner are the valid indices b0+o .. b0+o+8
        return offs.map(|o| unsafe { _mm256_loadu_ps(f.as_ptr().add(b0 + o)) });
    }
    // Otherwise the two corners of each x-pair (o, o + 1) sit next to each other:
    // one 8-byte gather per lane fetches both (four gathers of 4 × 8 bytes per pair
    // of corners instead of two of 8 × 4 bytes: half the loads), and two shuffles
    // sort the pairs back into the two corners. The same values as per-corner
    // gathers.
    debug_assert!((0..4).all(|m| offs[2 * m + 1] == offs[2 * m] + 1));
    let p = f.as_ptr() as *const f64;
    let (lo, hi) = (_mm256_castsi256_si128(b), _mm256_extracti128_si256::<1>(b));
    let lanes = lanes_of(b);
    let mut out = [_mm256_setzero_ps(); 8];
    for m in 0..4 {
        let o = _mm_set1_epi32(offs[2 * m] as i32);
        // SAFETY: for every lane, b + o and b + o + 1 are corners of its stencil,
        // inside f (scale 4: the indices count f32s)
        let (a, c) = unsafe {
            if LOADS {
                // lanes (0, 1 | 2, 3) and (4, 5 | 6, 7), as the gathers lay them out
                // (unaligned reads: a pair starts at any f32, not on 8 bytes)
                let pair = |l: usize| {
                    (f.as_ptr().add(lanes[l] as usize + offs[2 * m]) as *const f64).read_unaligned()
                };
                let two = |l: usize| _mm_set_pd(pair(l + 1), pair(l));
                (
                    _mm256_castpd_ps(_mm256_set_m128d(two(2), two(0))),
                    _mm256_castpd_ps(_mm256_set_m128d(two(6), two(4))),
                )
            } else {
                (
                    _mm256_castpd_ps(_mm256_i32gather_pd::<4>(p, _mm_add_epi32(lo, o))),
                    _mm256_castpd_ps(_mm256_i32gather_pd::<4>(p, _mm_add_epi32(hi, o))),
                )
            }
        };
        // per 128-bit half: the even (first) / odd (second) floats of lanes 0,1 | 4,5
        // (low half) and 2,3 | 6,7 (high half); the 64-bit permute restores lane order
        let even = _mm256_shuffle_ps::<0b10_00_10_00>(a, c);
        let odd = _mm256_shuffle_ps::<0b11_01_11_01>(a, c);
        let order = |v: __m256| {
            _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(v)))
        };
        out[2 * m] = order(even);
        out[2 * m + 1] = order(odd);
    }
    out
}

/// The 8 lanes of `b` as integers (for per-lane loads).
#[inline]
#[target_feature(enable = "avx2")]
fn lanes_of(b: __m256i) -> [u32; 8] {
    let mut lanes = [0u32; 8];
    // SAFETY: 8 u32 are the 32 bytes stored
    unsafe { _mm256_storeu_si256(lanes.as_mut_ptr() as *mut __m256i, b) };
    lanes
}

/// The first base when the 8 bases are consecutive.
#[inline]
#[target_feature(enable = "avx2")]
fn consecutive(b: __m256i) -> Option<usize> {
    let b0 = _mm256_cvtsi256_si32(b);
    let seq = _mm256_add_epi32(
        _mm256_set1_epi32(b0),
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
    );
    (_mm256_movemask_epi8(_mm256_cmpeq_epi32(b, seq)) == -1).then_some(b0 as usize)
}

/// Corner `o` of 8 stencils with bases `b` (`run`: `consecutive(b)`).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn corner_load<const LOADS: bool>(
    f: &[f32],
    b: __m256i,
    run: Option<usize>,
    o: usize,
) -> __m256 {
    let p = f.as_ptr();
    unsafe {
        match run {
            // SAFETY: lanes 0..8 of this corner are the valid indices b0+o .. b0+o+8
            Some(b0) => _mm256_loadu_ps(p.add(b0 + o)),
            None if LOADS => {
                // SAFETY: each lane's b + o is a corner of its stencil, inside f
                let v = lanes_of(b).map(|l| *p.add(l as usize + o));
                _mm256_setr_ps(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7])
            }
            None => _mm256_i32gather_ps::<4>(p, _mm256_add_epi32(b, _mm256_set1_epi32(o as i32))),
        }
    }
}

#[inline]
#[target_feature(enable = "avx2")]
fn lerp8(v: &[__m256; 8], t: V3) -> __m256 {
    {
        let x00 = lerp(v[0], v[1], t.x);
        let x10 = lerp(v[2], v[3], t.x);
        let x01 = lerp(v[4], v[5], t.x);
        let x11 = lerp(v[6], v[7], t.x);
        let y0 = lerp(x00, x10, t.y);
        let y1 = lerp(x01, x11, t.y);
        lerp(y0, y1, t.z)
    }
}

/// `Velocity::at_lattice` for 8 lattice points (the first RK2 stage's start).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn velocity_lattice<const LOADS: bool>(ctx: Ctx, g: V3) -> V3 {
    let v = ctx.vel;
    components(v, |f, a| unsafe {
        sample_lattice::<LOADS>(f, Layout::face(v.dims, a), g)
    })
}

/// `at(component array, axis)` for the three velocity components.
#[inline(always)]
fn components(v: super::Velocity, at: impl Fn(&[f32], usize) -> __m256) -> V3 {
    V3 {
        x: at(v.u, 0),
        y: at(v.v, 1),
        z: at(v.w, 2),
    }
}

/// `Velocity::at` for 8 points. Along each axis one component has its samples on the
/// faces normal to it (offset 0, n + 1 samples) and two at cell centres (offset ½, n
/// samples): the two share that axis of their stencils (the values `stencil`
/// computes per component; x − 0 is x), six axes instead of nine.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn velocity<const LOADS: bool>(ctx: Ctx, g: V3) -> V3 {
    let v = ctx.vel;
    let d = v.dims;
    let half = _mm256_set1_ps(0.5);
    let face = [
        axis(g.x, d.nx + 1),
        axis(g.y, d.ny + 1),
        axis(g.z, d.nz + 1),
    ];
    let cell = [
        axis(_mm256_sub_ps(g.x, half), d.nx),
        axis(_mm256_sub_ps(g.y, half), d.ny),
        axis(_mm256_sub_ps(g.z, half), d.nz),
    ];
    let at = |f: &[f32], a: usize| {
        let axes = [0, 1, 2].map(|b| if b == a { face[b] } else { cell[b] });
        let cd = d.face(a);
        let (b, t) = combine(cd, axes);
        // SAFETY: b holds the stencil bases of array a, whose corners lie in f
        unsafe {
            lerp8(
                &corners::<LOADS>(f, b, &corner_offsets([1, cd.nx, cd.nx * cd.ny])),
                t,
            )
        }
    };
    components(v, at)
}

/// `sample_sparse` for 8 points: along an axis where all 8 weights are zero the
/// corners are not loaded and the lerps are skipped, as `sample_sparse` does per
/// sample (the same values); where the lanes disagree, the full stencil (which
/// differs from it at most in the sign of a zero, see `sample_sparse`).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn sample_lattice<const LOADS: bool>(f: &[f32], l: Layout, g: V3) -> __m256 {
    unsafe {
        let (b, t) = stencil(l, g);
        let d = l.dims;
        let zero = _mm256_setzero_ps();
        let nonzero = |v: __m256| _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(v, zero)) != 0xff;
        let run = consecutive(b);
        sparse_lerp(
            |o| corner_load::<LOADS>(f, b, run, o),
            t,
            [nonzero(t.x), nonzero(t.y), nonzero(t.z)],
            [1, d.nx, d.nx * d.ny],
        )
    }
}

/// The blend of `sample_lattice` with corner loader `c` (by offset from the base):
/// only the axes marked in `nz` are interpolated.
#[inline]
#[target_feature(enable = "avx2")]
fn sparse_lerp(
    c: impl Fn(usize) -> __m256,
    t: V3,
    nz: [bool; 3],
    [sx, sy, sz]: [usize; 3],
) -> __m256 {
    match nz {
        [false, false, false] => c(0),
        [true, false, false] => lerp(c(0), c(sx), t.x),
        [false, true, false] => lerp(c(0), c(sy), t.y),
        [false, false, true] => lerp(c(0), c(sz), t.z),
        [true, true, false] => lerp(lerp(c(0), c(sx), t.x), lerp(c(sy), c(sx + sy), t.x), t.y),
        [true, false, true] => lerp(lerp(c(0), c(sx), t.x), lerp(c(sz), c(sx + sz), t.x), t.z),
        [false, true, true] => lerp(lerp(c(0), c(sy), t.y), lerp(c(sz), c(sy + sz), t.y), t.z),
        [true, true, true] => lerp8(&corner_offsets([sx, sy, sz]).map(c), t),
    }
}

/// `velocity_lattice` at lattice points i … i+7 of row (j, k) where the x-stencils
/// of all three components are regular there (`LatticeAxes::regular`): the same
/// weights and corners from the tables (the stencil arithmetic done once per layout,
/// every corner a contiguous load). None where a component's block is not regular.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn lattice_velocity(ctx: Ctx, i: usize, j: usize, k: usize) -> Option<V3> {
    let v = ctx.vel;
    if !ctx.lattice.iter().all(|t| t.regular[i]) {
        return None;
    }
    // SAFETY: every component's block is regular (checked above), its tables made
    // for its own layout
    Some(components(v, |f, a| unsafe {
        lattice_component(f, &ctx.lattice[a], v.dims.face(a), i, j, k)
    }))
}

/// One component of `lattice_velocity`: array `f` of dims `d`, stencils `t`.
///
/// # Safety
/// `t.regular[i]`, and `t` made for `f`'s layout.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn lattice_component(
    f: &[f32],
    t: &LatticeAxes,
    d: Dims,
    i: usize,
    j: usize,
    k: usize,
) -> __m256 {
    let ((bx, tx), (by, ty), (bz, tz)) = (t.x[i], t.y[j], t.z[k]);
    let b = bx as usize + d.nx * (by as usize + d.ny * bz as usize);
    let p = f.as_ptr();
    // SAFETY: b + offset + 8 stays inside the component: the stencils of all 8
    // lanes (bases b + lane) are the array's own clamped stencils
    let c = |o: usize| unsafe { _mm256_loadu_ps(p.add(b + o)) };
    let w = V3 {
        x: _mm256_set1_ps(tx),
        y: _mm256_set1_ps(ty),
        z: _mm256_set1_ps(tz),
    };
    sparse_lerp(
        c,
        w,
        [tx != 0.0, ty != 0.0, tz != 0.0],
        [1, d.nx, d.nx * d.ny],
    )
}

/// `backtrace` for 8 lattice points i … i+7 of row (j, k).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn backtrace<const LOADS: bool>(
    ctx: Ctx,
    i: usize,
    j: usize,
    k: usize,
    dt_cells: f32,
) -> V3 {
    unsafe {
        let g = lattice(ctx.l, i, j, k);
        let v0 = match lattice_velocity(ctx, i, j, k) {
            Some(v0) => v0,
            None => velocity_lattice::<LOADS>(ctx, g),
        };
        let h = _mm256_set1_ps(0.5 * dt_cells);
        let mid = V3 {
            x: _mm256_sub_ps(g.x, _mm256_mul_ps(v0.x, h)),
            y: _mm256_sub_ps(g.y, _mm256_mul_ps(v0.y, h)),
            z: _mm256_sub_ps(g.z, _mm256_mul_ps(v0.z, h)),
        };
        let v1 = velocity::<LOADS>(ctx, mid);
        let dt = _mm256_set1_ps(dt_cells);
        V3 {
            x: _mm256_sub_ps(g.x, _mm256_mul_ps(v1.x, dt)),
            y: _mm256_sub_ps(g.y, _mm256_mul_ps(v1.y, dt)),
            z: _mm256_sub_ps(g.z, _mm256_mul_ps(v1.z, dt)),
        }
    }
}

/// Lattice points i .. i+8 of row (j, k) of layout `l`.
#[inline]
#[target_feature(enable = "avx2")]
fn lattice(l: Layout, i: usize, j: usize, k: usize) -> V3 {
    let lanes = _mm256_add_epi32(
        _mm256_set1_epi32(i as i32),
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
    );
    V3 {
        x: _mm256_add_ps(_mm256_cvtepi32_ps(lanes), _mm256_set1_ps(l.offset.x)),
        y: _mm256_set1_ps(j as i32 as f32 + l.offset.y),
        z: _mm256_set1_ps(k as i32 as f32 + l.offset.z),
    }
}

/// Forward samples i0 .. i1 of row (j, k) in blocks of 8 (i0 a multiple of 8); `row`
/// receives the stencil bases. Returns the first i left for the scalar code.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn forward_row<const LOADS: bool>(
    ctx: Ctx,
    outs: &[(&[f32], SharedMut)],
    row: &mut [u32],
    (i0, i1): (usize, usize),
    j: usize,
    k: usize,
) -> usize {
    let l = ctx.l;
    let d = l.dims;
    let offs = corner_offsets([1, d.nx, d.nx * d.ny]);
    let mut i = i0;
    while i + 8 <= i1 {
        unsafe {
            let p = backtrace::<LOADS>(ctx, i, j, k, ctx.dt_cells);
            let (b, t) = stencil(l, p);
            let c = d.idx(i, j, k);
            for (src, out) in outs {
                // SAFETY: samples c .. c+8 lie in this row, written only here
                _mm256_storeu_ps(out.at(c), lerp8(&corners::<LOADS>(src, b, &offs), t));
            }
            _mm256_storeu_si256(row.as_mut_ptr().add(i) as *mut __m256i, b);
        }
        i += 8;
    }
    i
}

/// MacCormack corrections of samples i0 .. i1 of row (j, k) in blocks of 8 (i0 a
/// multiple of 8); returns the first i left.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn backward_row<const LOADS: bool>(
    ctx: Ctx,
    views: &[(&[f32], &[f32], SharedMut)],
    bases: &[u32],
    (i0, i1): (usize, usize),
    j: usize,
    k: usize,
) -> usize {
    let l = ctx.l;
    let d = l.dims;
    let offs = corner_offsets([1, d.nx, d.nx * d.ny]);
    let mut i = i0;
    while i + 8 <= i1 {
        unsafe {
            let c = d.idx(i, j, k);
            let p = backtrace::<LOADS>(ctx, i, j, k, -ctx.dt_cells);
            let (fb, ft) = stencil(l, p);
            let bb = _mm256_loadu_si256(bases.as_ptr().add(c) as *const __m256i);
            for (src, dst, out) in views {
                let back = lerp8(&corners::<LOADS>(dst, fb, &offs), ft);
                let v = corners::<LOADS>(src, bb, &offs);
                let (mut lo, mut hi) = (v[0], v[0]);
                for x in &v[1..] {
                    lo = _mm256_min_ps(lo, *x);
                    hi = _mm256_max_ps(hi, *x);
                }
                let fwd = _mm256_loadu_ps(dst.as_ptr().add(c));
                let sc = _mm256_loadu_ps(src.as_ptr().add(c));
                let corrected = _mm256_add_ps(
                    fwd,
                    _mm256_mul_ps(_mm256_set1_ps(0.5), _mm256_sub_ps(sc, back)),
                );
                let out_of_range = _mm256_or_ps(
                    _mm256_cmp_ps::<_CMP_LT_OQ>(corrected, lo),
                    _mm256_cmp_ps::<_CMP_GT_OQ>(corrected, hi),
                );
                _mm256_storeu_ps(out.at(c), _mm256_blendv_ps(corrected, fwd, out_of_range));
            }
        }
        i += 8;
    }
    i
}

#[cfg(test)]
mod tests {
    use super::super::*;

    /// The AVX2 row kernels give the scalar code's bits, for every layout, both schemes,
    /// rows with and without a scalar tail, velocities that leave the domain (clamped
    /// stencils) and fields with exact zeros.
    #[test]
    fn simd_rows_equal_the_scalar_code_bit_for_bit() {
        if !crate::sim::simd::avx2() {
            eprintln!("skipped: no AVX2 on this CPU");
            return;
        }
        let d = Dims::new(19, 12, 10);
        let mut seed = 11u64;
        let mut rnd = |scale: f32| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let r = (seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5;
            // a tenth of the values exactly zero
            if (seed >> 20).is_multiple_of(10) {
                0.0
            } else {
                r * scale
            }
        };
        // random velocities (gathers) and a slow uniform drift (contiguous loads, as in
        // still air), each with the random fields
        let random: Vec<Vec<f32>> = (0..3)
            .map(|a| (0..d.face(a).len()).map(|_| rnd(6.0)).collect())
            .collect();
        let drift: Vec<Vec<f32>> = [0.3, -0.2, 0.1]
            .iter()
            .enumerate()
            .map(|(a, &x)| vec![x; d.face(a).len()])
            .collect();
        for (vel, l) in [&random, &drift]
            .into_iter()
            .map(|f| Velocity {
                dims: d,
                u: &f[0],
                v: &f[1],
                w: &f[2],
            })
            .flat_map(|vel| {
                [
                    Layout::cells(d),
                    Layout::face(d, 0),
                    Layout::face(d, 1),
                    Layout::face(d, 2),
                ]
                .map(|l| (vel, l))
            })
        {
            let n = l.dims.len();
            let src: Vec<Vec<f32>> = (0..2).map(|_| (0..n).map(|_| rnd(2.0)).collect()).collect();
            for scheme in [Scheme::SemiLagrangian, Scheme::MacCormack] {
                let run = |kernel: Kernel| {
                    let (dst, bases, _) =
                        super::super::tests::advect_two(scheme, &src, l, vel, kernel, false);
                    (dst, bases)
                };
                let (a, ab) = run(Kernel::Portable);
                for kernel in [Kernel::Gathers, Kernel::Loads] {
                    let (b, bb) = run(kernel);
                    assert_eq!(
                        ab, bb,
                        "{kernel:?} {scheme:?} offset {}: stencil bases",
                        l.offset
                    );
                    for f in 0..2 {
                        for c in 0..n {
                            assert_eq!(
                                a[f][c].to_bits(),
                                b[f][c].to_bits(),
                                "{kernel:?} {scheme:?} offset {} field {f} sample {c}: {} vs {}",
                                l.offset,
                                a[f][c],
                                b[f][c]
                            );
                        }
                    }
                }
            }
        }
    }
}
