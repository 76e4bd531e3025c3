//! Advection of staggered and cell-centred fields: semi-Lagrangian with an RK2 backtrace
//! (Stam 1999) and MacCormack with the extrema clamp (Selle et al. 2008).

use super::field::{Dims, SharedMut};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Which advection scheme the grid uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Scheme {
    SemiLagrangian,
    #[default]
    MacCormack,
}

/// A sampled field: its array dims and where sample (0,0,0) sits, in cells.
#[derive(Clone, Copy)]
pub struct Layout {
    pub dims: Dims,
    /// Grid-space position of sample (0,0,0): 0.5 along an axis for cell centres, 0 for
    /// the faces normal to that axis.
    pub offset: Vec3,
}

impl Layout {
    pub fn cells(dims: Dims) -> Self {
        Self {
            dims,
            offset: Vec3::splat(0.5),
        }
    }
    pub fn face(dims: Dims, axis: usize) -> Self {
        let mut offset = Vec3::splat(0.5);
        offset[axis] = 0.0;
        Self {
            dims: dims.face(axis),
            offset,
        }
    }
}

/// Lower corner index and weights of the trilinear stencil at grid-space point `g`,
/// clamped to the array (arrays have at least 2 samples per axis).
#[inline(always)]
fn stencil(l: Layout, g: Vec3) -> (usize, [usize; 3], Vec3) {
    let d = l.dims;
    let p = g - l.offset;
    // max/min rather than clamp: a NaN coordinate becomes 0 instead of NaN, so the
    // unchecked conversion below always gets a finite value in [0, n-1] (a NaN velocity
    // is still caught in the fields by the step's NaN check).
    let ((i0, tx), (j0, ty), (k0, tz)) = (axis(p.x, d.nx), axis(p.y, d.ny), axis(p.z, d.nz));
    (
        d.idx(i0, j0, k0),
        [1, d.nx, d.nx * d.ny],
        Vec3::new(tx, ty, tz),
    )
}

/// One axis of `stencil`: coordinate `p` in samples of an axis of `n` → (lower index,
/// weight).
#[inline(always)]
fn axis(p: f32, n: usize) -> (usize, f32) {
    let f = p.max(0.0).min((n - 1) as f32);
    // SAFETY: f is finite and in [0, n-1] (see `stencil`), so it fits in u32; this
    // skips the saturating-cast checks of `as`, a tenth of the advection time.
    let i = (unsafe { f.to_int_unchecked::<u32>() } as usize).min(n - 2);
    (i, f - i as f32)
}

/// The 1-D stencils (`axis`) of the three velocity components at the lattice points of
/// a layout, per axis: the first RK2 stage starts on lattice points, whose stencils are
/// these products. `regular[i]`: the x-stencils of i … i+7 are one weight and
/// consecutive indices, so 8 lanes share weights and load contiguous corners.
struct LatticeAxes {
    x: Vec<(u32, f32)>,
    y: Vec<(u32, f32)>,
    z: Vec<(u32, f32)>,
    regular: Vec<bool>,
}

impl LatticeAxes {
    /// For component `a` of a velocity of cell dims `vd`, at the lattice of `l`.
    fn new(l: Layout, vd: Dims, a: usize) -> Self {
        let c = Layout::face(vd, a);
        let table = |n: usize, lo: f32, co: f32, cn: usize| -> Vec<(u32, f32)> {
            (0..n)
                .map(|i| {
                    let (b, t) = axis((i as f32 + lo) - co, cn);
                    (b as u32, t)
                })
                .collect()
        };
        let d = l.dims;
        let x = table(d.nx, l.offset.x, c.offset.x, c.dims.nx);
        let regular = (0..d.nx)
            .map(|i| {
                i + 8 <= d.nx
                    && (1..8).all(|m| {
                        x[i + m].0 == x[i].0 + m as u32 && x[i + m].1.to_bits() == x[i].1.to_bits()
                    })
            })
            .collect();
        Self {
            y: table(d.ny, l.offset.y, c.offset.y, c.dims.ny),
            z: table(d.nz, l.offset.z, c.offset.z, c.dims.nz),
            x,
            regular,
        }
    }
}

/// The min and max of the 8 corners of a stencil.
#[inline(always)]
fn min_max(v: &[f32; 8]) -> (f32, f32) {
    let mut lo = v[0];
    let mut hi = v[0];
    for &x in &v[1..] {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    (lo, hi)
}

/// The 8 corner values of the stencil at base index `b` with strides `s`.
#[inline(always)]
fn corners(f: &[f32], b: usize, [sx, sy, sz]: [usize; 3]) -> [f32; 8] {
    [
        f[b],
        f[b + sx],
        f[b + sy],
        f[b + sx + sy],
        f[b + sz],
        f[b + sx + sz],
        f[b + sy + sz],
        f[b + sx + sy + sz],
    ]
}

#[inline(always)]
fn lerp8(v: &[f32; 8], t: Vec3) -> f32 {
    let x00 = v[0] + (v[1] - v[0]) * t.x;
    let x10 = v[2] + (v[3] - v[2]) * t.x;
    let x01 = v[4] + (v[5] - v[4]) * t.x;
    let x11 = v[6] + (v[7] - v[6]) * t.x;
    let y0 = x00 + (x10 - x00) * t.y;
    let y1 = x01 + (x11 - x01) * t.y;
    y0 + (y1 - y0) * t.z
}

/// Trilinear sample at grid-space point `g`, clamped to the array.
#[inline(always)]
pub fn sample(f: &[f32], l: Layout, g: Vec3) -> f32 {
    let (b, s, t) = stencil(l, g);
    lerp8(&corners(f, b, s), t)
}

/// Trilinear sample at a point whose weights are mostly 0 (a lattice point of another
/// layout: the first RK2 stage of a backtrace starts on one). It loads only the corners
/// with non-zero weight and gives the value `sample` gives, up to the sign of a zero
/// (lerp8 with a zero weight adds ±0, which only a zero result can show, and a zero
/// velocity moves a point by ±0 either way).
#[inline(always)]
fn sample_sparse(f: &[f32], l: Layout, g: Vec3) -> f32 {
    let (b, [sx, sy, sz], t) = stencil(l, g);
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    match (t.x != 0.0, t.y != 0.0, t.z != 0.0) {
        (false, false, false) => f[b],
        (true, false, false) => lerp(f[b], f[b + sx], t.x),
        (false, true, false) => lerp(f[b], f[b + sy], t.y),
        (false, false, true) => lerp(f[b], f[b + sz], t.z),
        (true, true, false) => lerp(
            lerp(f[b], f[b + sx], t.x),
            lerp(f[b + sy], f[b + sx + sy], t.x),
            t.y,
        ),
        (true, false, true) => lerp(
            lerp(f[b], f[b + sx], t.x),
            lerp(f[b + sz], f[b + sx + sz], t.x),
            t.z,
        ),
        (false, true, true) => lerp(
            lerp(f[b], f[b + sy], t.y),
            lerp(f[b + sz], f[b + sy + sz], t.y),
            t.z,
        ),
        (true, true, true) => lerp8(&corners(f, b, [sx, sy, sz]), t),
    }
}

/// The velocity field (three staggered components), in metres per second.
#[derive(Clone, Copy)]
pub struct Velocity<'a> {
    pub dims: Dims,
    pub u: &'a [f32],
    pub v: &'a [f32],
    pub w: &'a [f32],
}

impl Velocity<'_> {
    /// Velocity at grid-space point `g`.
    #[inline(always)]
    pub fn at(&self, g: Vec3) -> Vec3 {
        Vec3::new(
            sample(self.u, Layout::face(self.dims, 0), g),
            sample(self.v, Layout::face(self.dims, 1), g),
            sample(self.w, Layout::face(self.dims, 2), g),
        )
    }

    /// Velocity at a lattice point of some layout (see `sample_sparse`).
    #[inline(always)]
    fn at_lattice(&self, g: Vec3) -> Vec3 {
        Vec3::new(
            sample_sparse(self.u, Layout::face(self.dims, 0), g),
            sample_sparse(self.v, Layout::face(self.dims, 1), g),
            sample_sparse(self.w, Layout::face(self.dims, 2), g),
        )
    }
}

/// One field to advect: source, destination and a scratch array of the same layout
/// (MacCormack's forward values; the backward pass reads them at arbitrary points while
/// it writes `dst`, so they need their own array).
pub struct Field<'a> {
    pub src: &'a [f32],
    pub dst: &'a mut [f32],
    pub scratch: &'a mut [f32],
}

/// What every sample of a pass shares: the layout, the velocity and the step in cells.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    l: Layout,
    vel: Velocity<'a>,
    dt_cells: f32,
    /// The velocity components' stencils at this layout's lattice points.
    lattice: &'a [LatticeAxes; 3],
}

/// Advects every field of layout `l` through `vel` into its `dst`; `dt_cells` is the
/// time step divided by dx (velocity × dt_cells is a displacement in cells). `bases` is
/// scratch for one stencil base index per sample: the backtrace is computed once per
/// sample and shared by all fields of the layout, and MacCormack's clamp reuses its
/// stencil.
pub fn advect(
    scheme: Scheme,
    fields: &mut [Field],
    l: Layout,
    vel: Velocity,
    dt_cells: f32,
    bases: &mut [u32],
) {
    advect_with(
        scheme,
        fields,
        l,
        vel,
        dt_cells,
        bases,
        crate::sim::field::avx2(),
    );
}

fn advect_with(
    scheme: Scheme,
    fields: &mut [Field],
    l: Layout,
    vel: Velocity,
    dt_cells: f32,
    bases: &mut [u32],
    simd: bool,
) {
    let d = l.dims;
    let n = d.len();
    // the raw writes below rely on these lengths; base indices and the SIMD gathers'
    // offsets are 32-bit
    assert!(
        fields
            .iter()
            .all(|f| f.src.len() == n && f.dst.len() == n && f.scratch.len() == n),
        "advect: every field must have {n} samples"
    );
    assert!(
        d.nx >= 2 && d.ny >= 2 && d.nz >= 2,
        "advect: at least 2 samples per axis"
    );
    let vd = vel.dims;
    assert!(
        (0..3).all(|a| vd.face(a).len() < i32::MAX as usize) && n < i32::MAX as usize,
        "advect: arrays must have fewer than 2^31 samples"
    );
    // the velocity's stencils (and the kernels' unchecked loads) assume its own layout
    assert!(
        vd.nx >= 2
            && vd.ny >= 2
            && vd.nz >= 2
            && vel.u.len() == vd.face(0).len()
            && vel.v.len() == vd.face(1).len()
            && vel.w.len() == vd.face(2).len(),
        "advect: the velocity must have at least 2 cells per axis and one sample per face"
    );
    let bases = &mut bases[..n];
    let lattice = [0, 1, 2].map(|a| LatticeAxes::new(l, vel.dims, a));
    let ctx = Ctx {
        l,
        vel,
        dt_cells,
        lattice: &lattice,
    };
    // forward: φ̂ = φ at the backtraced point, every field from one stencil, in the same
    // pass as the backtrace; into dst when that is the result, else into scratch
    let mac = scheme == Scheme::MacCormack;
    {
        let outs: Vec<(&[f32], SharedMut)> = fields
            .iter_mut()
            .map(|f| {
                let out = if mac { &mut *f.scratch } else { &mut *f.dst };
                (f.src, SharedMut(out.as_mut_ptr()))
            })
            .collect();
        bases
            .par_chunks_mut(d.slab())
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..d.ny {
                    let row = &mut slab[j * d.nx..(j + 1) * d.nx];
                    let mut i = 0;
                    #[cfg(target_arch = "x86_64")]
                    if simd {
                        // SAFETY: AVX2 is present (checked by the caller); the kernel
                        // writes only samples of this row.
                        i = unsafe { avx2::forward_row(ctx, &outs, row, j, k) };
                    }
                    for (i, b) in row.iter_mut().enumerate().skip(i) {
                        *b = forward_sample(ctx, &outs, i, j, k);
                    }
                }
            });
    }
    let bases = &*bases;
    if !mac {
        return;
    }
    // backward φ̃ = φ̂ traced forward, then φ̂ + (φ − φ̃)/2, clamped to the values the
    // forward sample came from (Selle et al. 2008), into dst (φ̂ stays in scratch, which
    // this pass reads at arbitrary points)
    {
        let views: Vec<(&[f32], &[f32], SharedMut)> = fields
            .iter_mut()
            .map(|f| (f.src, &*f.scratch, SharedMut(f.dst.as_mut_ptr())))
            .collect();
        (0..d.nz).into_par_iter().for_each(|k| {
            for j in 0..d.ny {
                let mut i = 0;
                #[cfg(target_arch = "x86_64")]
                if simd {
                    // SAFETY: as for the forward row
                    i = unsafe { avx2::backward_row(ctx, &views, bases, j, k) };
                }
                for i in i..d.nx {
                    backward_sample(ctx, &views, bases, i, j, k);
                }
            }
        });
    }
}

/// Offsets of the 8 corners of a stencil from its base index.
#[inline(always)]
fn corner_offsets([sx, sy, sz]: [usize; 3]) -> [usize; 8] {
    [0, sx, sy, sx + sy, sz, sx + sz, sy + sz, sx + sy + sz]
}

/// The forward sample (i, j, k): backtrace, write every field's value at the traced
/// point into its output, return the stencil base for the MacCormack clamp.
#[inline(always)]
fn forward_sample(ctx: Ctx, outs: &[(&[f32], SharedMut)], i: usize, j: usize, k: usize) -> u32 {
    let l = ctx.l;
    let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
    let p = backtrace(ctx.vel, g, ctx.dt_cells);
    let (b, s, t) = stencil(l, p);
    let c = l.dims.idx(i, j, k);
    for (src, out) in outs {
        // SAFETY: sample c is written once, by the task of its row; the output is not
        // read in this pass.
        unsafe { *out.at(c) = lerp8(&corners(src, b, s), t) };
    }
    b as u32
}

/// The MacCormack correction of sample (i, j, k) of every field (views: source, forward
/// values, output).
#[inline(always)]
fn backward_sample(
    ctx: Ctx,
    views: &[(&[f32], &[f32], SharedMut)],
    bases: &[u32],
    i: usize,
    j: usize,
    k: usize,
) {
    let l = ctx.l;
    let d = l.dims;
    let c = d.idx(i, j, k);
    let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
    let fwd_pt = backtrace(ctx.vel, g, -ctx.dt_cells);
    let (fb, fs, ft) = stencil(l, fwd_pt);
    let bb = bases[c] as usize;
    for (src, dst, out) in views {
        let back = lerp8(&corners(dst, fb, fs), ft);
        let (lo, hi) = min_max(&corners(src, bb, fs));
        let fwd = dst[c];
        let corrected = fwd + 0.5 * (src[c] - back);
        let v = if corrected < lo || corrected > hi {
            fwd
        } else {
            corrected
        };
        // SAFETY: each sample c is written by exactly one iteration and `out` is not
        // read in this pass.
        unsafe { *out.at(c) = v };
    }
}

/// RK2 (midpoint) backtrace of a grid-space lattice point over `dt_cells` (seconds ×
/// 1/dx).
#[inline(always)]
fn backtrace(vel: Velocity, g: Vec3, dt_cells: f32) -> Vec3 {
    let v0 = vel.at_lattice(g);
    let mid = g - v0 * (0.5 * dt_cells);
    g - vel.at(mid) * dt_cells
}

/// The row kernels with AVX2, 8 samples at a time: the same operations in the same order
/// as `forward_sample` / `backward_sample` (no fused multiply-adds), so the same bits.
/// The first RK2 stage uses the full 8-corner stencil where the scalar code skips the
/// zero-weight corners; the two differ at most in the sign of a zero, which moves no
/// point (see `sample_sparse`). Written by hand: no crate vectorises gathers like these.
#[cfg(target_arch = "x86_64")]
mod avx2 {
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
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn corners(f: &[f32], b: __m256i, offs: &[usize; 8]) -> [__m256; 8] {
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
        let mut out = [_mm256_setzero_ps(); 8];
        for m in 0..4 {
            let o = _mm_set1_epi32(offs[2 * m] as i32);
            // SAFETY: for every lane, b + o and b + o + 1 are corners of its stencil,
            // inside f (scale 4: the indices count f32s)
            let (a, c) = unsafe {
                (
                    _mm256_castpd_ps(_mm256_i32gather_pd::<4>(p, _mm_add_epi32(lo, o))),
                    _mm256_castpd_ps(_mm256_i32gather_pd::<4>(p, _mm_add_epi32(hi, o))),
                )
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
    unsafe fn corner_load(f: &[f32], b: __m256i, run: Option<usize>, o: usize) -> __m256 {
        let p = f.as_ptr();
        unsafe {
            match run {
                // SAFETY: lanes 0..8 of this corner are the valid indices b0+o .. b0+o+8
                Some(b0) => _mm256_loadu_ps(p.add(b0 + o)),
                None => {
                    _mm256_i32gather_ps::<4>(p, _mm256_add_epi32(b, _mm256_set1_epi32(o as i32)))
                }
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
    unsafe fn velocity_lattice(ctx: Ctx, g: V3) -> V3 {
        let v = ctx.vel;
        components(v, |f, a| unsafe {
            sample_lattice(f, Layout::face(v.dims, a), g)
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
    unsafe fn velocity(ctx: Ctx, g: V3) -> V3 {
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
                    &corners(f, b, &corner_offsets([1, cd.nx, cd.nx * cd.ny])),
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
    unsafe fn sample_lattice(f: &[f32], l: Layout, g: V3) -> __m256 {
        unsafe {
            let (b, t) = stencil(l, g);
            let d = l.dims;
            let zero = _mm256_setzero_ps();
            let nonzero =
                |v: __m256| _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(v, zero)) != 0xff;
            let run = consecutive(b);
            sparse_lerp(
                |o| corner_load(f, b, run, o),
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
    unsafe fn backtrace(ctx: Ctx, i: usize, j: usize, k: usize, dt_cells: f32) -> V3 {
        unsafe {
            let g = lattice(ctx.l, i, j, k);
            let v0 = match lattice_velocity(ctx, i, j, k) {
                Some(v0) => v0,
                None => velocity_lattice(ctx, g),
            };
            let h = _mm256_set1_ps(0.5 * dt_cells);
            let mid = V3 {
                x: _mm256_sub_ps(g.x, _mm256_mul_ps(v0.x, h)),
                y: _mm256_sub_ps(g.y, _mm256_mul_ps(v0.y, h)),
                z: _mm256_sub_ps(g.z, _mm256_mul_ps(v0.z, h)),
            };
            let v1 = velocity(ctx, mid);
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

    /// Forward samples of row (j, k) in blocks of 8; `row` receives the stencil bases.
    /// Returns the first i left for the scalar code.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn forward_row(
        ctx: Ctx,
        outs: &[(&[f32], SharedMut)],
        row: &mut [u32],
        j: usize,
        k: usize,
    ) -> usize {
        let l = ctx.l;
        let d = l.dims;
        let offs = corner_offsets([1, d.nx, d.nx * d.ny]);
        let mut i = 0;
        while i + 8 <= d.nx {
            unsafe {
                let p = backtrace(ctx, i, j, k, ctx.dt_cells);
                let (b, t) = stencil(l, p);
                let c = d.idx(i, j, k);
                for (src, out) in outs {
                    // SAFETY: samples c .. c+8 lie in this row, written only here
                    _mm256_storeu_ps(out.at(c), lerp8(&corners(src, b, &offs), t));
                }
                _mm256_storeu_si256(row.as_mut_ptr().add(i) as *mut __m256i, b);
            }
            i += 8;
        }
        i
    }

    /// MacCormack corrections of row (j, k) in blocks of 8; returns the first i left.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn backward_row(
        ctx: Ctx,
        views: &[(&[f32], &[f32], SharedMut)],
        bases: &[u32],
        j: usize,
        k: usize,
    ) -> usize {
        let l = ctx.l;
        let d = l.dims;
        let offs = corner_offsets([1, d.nx, d.nx * d.ny]);
        let mut i = 0;
        while i + 8 <= d.nx {
            unsafe {
                let c = d.idx(i, j, k);
                let p = backtrace(ctx, i, j, k, -ctx.dt_cells);
                let (fb, ft) = stencil(l, p);
                let bb = _mm256_loadu_si256(bases.as_ptr().add(c) as *const __m256i);
                for (src, dst, out) in views {
                    let back = lerp8(&corners(dst, fb, &offs), ft);
                    let v = corners(src, bb, &offs);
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uniform_velocity(d: Dims, v: Vec3) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        (
            vec![v.x; d.face(0).len()],
            vec![v.y; d.face(1).len()],
            vec![v.z; d.face(2).len()],
        )
    }

    fn blob(d: Dims, c: Vec3, r: f32) -> Vec<f32> {
        (0..d.len())
            .map(|n| {
                let (i, j, k) = d.ijk(n);
                let p = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5);
                (-(p - c).length_squared() / (r * r)).exp()
            })
            .collect()
    }

    fn centroid(d: Dims, f: &[f32]) -> Vec3 {
        let mut s = Vec3::ZERO;
        let mut m = 0.0;
        for (n, &v) in f.iter().enumerate() {
            let (i, j, k) = d.ijk(n);
            s += Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * v;
            m += v;
        }
        s / m
    }

    #[test]
    fn sparse_sampling_at_lattice_points_equals_the_full_stencil() {
        let d = Dims::new(7, 6, 5);
        let f: Vec<f32> = (0..d.face(1).len())
            .map(|n| ((n * 7919) % 113) as f32 * 0.37 - 20.0)
            .collect();
        let target = Layout::face(d, 1);
        for from in [
            Layout::cells(d),
            Layout::face(d, 0),
            Layout::face(d, 1),
            Layout::face(d, 2),
        ] {
            for k in 0..from.dims.nz {
                for j in 0..from.dims.ny {
                    for i in 0..from.dims.nx {
                        let g = Vec3::new(i as f32, j as f32, k as f32) + from.offset;
                        let (a, b) = (sample(&f, target, g), sample_sparse(&f, target, g));
                        assert!(a == b, "{g}: {a} vs {b}");
                    }
                }
            }
        }
    }

    /// The lattice tables give, at every lattice point of every layout, the stencil the
    /// scalar code computes, and regular blocks are what `regular` says.
    #[test]
    fn lattice_tables_are_the_stencils_of_the_lattice_points() {
        let d = Dims::new(21, 9, 7);
        let mut regular_blocks = 0;
        for l in [
            Layout::cells(d),
            Layout::face(d, 0),
            Layout::face(d, 1),
            Layout::face(d, 2),
        ] {
            for a in 0..3 {
                let t = LatticeAxes::new(l, d, a);
                let c = Layout::face(d, a);
                let ld = l.dims;
                for cell in 0..ld.len() {
                    let (i, j, k) = ld.ijk(cell);
                    let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
                    let (b, _, w) = stencil(c, g);
                    let (bx, tx) = t.x[i];
                    let (by, ty) = t.y[j];
                    let (bz, tz) = t.z[k];
                    let cd = c.dims;
                    assert_eq!(b, cd.idx(bx as usize, by as usize, bz as usize));
                    assert_eq!(
                        [w.x, w.y, w.z].map(f32::to_bits),
                        [tx, ty, tz].map(f32::to_bits)
                    );
                    if t.regular[i] {
                        regular_blocks += 1;
                        for m in 0..8 {
                            let gm = g + Vec3::new(m as f32, 0.0, 0.0);
                            let (bm, _, wm) = stencil(c, gm);
                            assert_eq!((bm, wm.x.to_bits()), (b + m, w.x.to_bits()));
                        }
                    }
                }
            }
        }
        assert!(regular_blocks > 0);
    }

    /// The AVX2 row kernels give the scalar code's bits, for every layout, both schemes,
    /// rows with and without a scalar tail, velocities that leave the domain (clamped
    /// stencils) and fields with exact zeros.
    #[test]
    fn simd_rows_equal_the_scalar_code_bit_for_bit() {
        if !crate::sim::field::avx2() {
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
                let run = |simd: bool| {
                    let mut dst = vec![vec![0.0; n]; 2];
                    let mut scratch = vec![vec![0.0; n]; 2];
                    let mut bases = vec![0u32; n];
                    {
                        let (d0, d1) = dst.split_at_mut(1);
                        let (s0, s1) = scratch.split_at_mut(1);
                        let mut fields = [
                            Field {
                                src: &src[0],
                                dst: &mut d0[0],
                                scratch: &mut s0[0],
                            },
                            Field {
                                src: &src[1],
                                dst: &mut d1[0],
                                scratch: &mut s1[0],
                            },
                        ];
                        advect_with(scheme, &mut fields, l, vel, 0.9, &mut bases, simd);
                    }
                    (dst, bases)
                };
                let (a, ab) = run(false);
                let (b, bb) = run(true);
                assert_eq!(ab, bb, "{scheme:?} offset {}: stencil bases", l.offset);
                for f in 0..2 {
                    for c in 0..n {
                        assert_eq!(
                            a[f][c].to_bits(),
                            b[f][c].to_bits(),
                            "{scheme:?} offset {} field {f} sample {c}: {} vs {}",
                            l.offset,
                            a[f][c],
                            b[f][c]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn uniform_flow_translates_a_blob_and_maccormack_keeps_its_peak() {
        let d = Dims::new(32, 32, 32);
        let (u, v, w) = uniform_velocity(d, Vec3::new(1.0, 0.5, 0.0));
        let vel = Velocity {
            dims: d,
            u: &u,
            v: &v,
            w: &w,
        };
        let l = Layout::cells(d);
        let mut peaks = Vec::new();
        for scheme in [Scheme::SemiLagrangian, Scheme::MacCormack] {
            let mut f = blob(d, Vec3::new(10.0, 10.0, 16.0), 3.0);
            let mut dst = vec![0.0; d.len()];
            let mut scratch = vec![0.0; d.len()];
            let mut points = vec![0u32; d.len()];
            for _ in 0..10 {
                // 0.7 cells per step along x
                let mut fields = [Field {
                    src: &f,
                    dst: &mut dst,
                    scratch: &mut scratch,
                }];
                advect(scheme, &mut fields, l, vel, 0.7, &mut points);
                std::mem::swap(&mut f, &mut dst);
            }
            let c = centroid(d, &f);
            assert!(
                (c - Vec3::new(17.0, 13.5, 16.0)).length() < 0.1,
                "{scheme:?}: {c}"
            );
            let peak = f.iter().cloned().fold(0.0, f32::max);
            assert!(
                peak <= 1.0 + 1e-6,
                "clamp keeps values within the source range"
            );
            peaks.push(peak);
        }
        assert!(
            peaks[1] > peaks[0] + 0.05,
            "MacCormack is less diffusive: {peaks:?}"
        );
    }
}
