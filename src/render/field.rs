//! A cell-centred scalar field with clamped trilinear lookups, and ray–box clipping.

use super::*;
use glam::Vec3A;

/// A cell-centred scalar field with clamped trilinear lookups.
#[derive(Clone, Copy)]
pub(super) struct Field<'a> {
    pub(super) dims: Dims,
    /// Largest cell-centre coordinate on each axis.
    pub(super) top: Vec3,
    pub(super) data: &'a [f32],
}

impl<'a> Field<'a> {
    pub(super) fn new(dims: Dims, data: &'a [f32]) -> Self {
        assert!(
            data.len() >= dims.len() && !dims.is_empty(),
            "render: a field of {} samples for {dims:?}",
            data.len()
        );
        let top = Vec3::new(dims.nx as f32, dims.ny as f32, dims.nz as f32) - 1.0;
        Self { dims, top, data }
    }

    /// `g` is in cell-centre units (cell i's centre is at i). Clamping stretches the edge
    /// cells to the domain faces; callers never sample outside the domain.
    #[inline(always)]
    pub(super) fn sample(&self, g: Vec3) -> f32 {
        let (c, f) = self.corners(g);
        trilinear(c, f)
    }

    /// The eight samples around `g` (x fastest, then y, then z) and `g`'s fraction
    /// between them, as [`Field::sample`] interpolates them.
    #[inline(always)]
    pub(super) fn corners(&self, g: Vec3) -> ([f32; 8], Vec3) {
        let s = self.stencil(g);
        // SAFETY: the stencil is this field's own (`Field::stencil`).
        (unsafe { self.load(&s) }, s.f)
    }

    /// Where [`Field::sample`] reads for `g`: its clamps and indices, which any field of
    /// the same dims interpolates by ([`Field::at`]); the fields of a volume sampled at one
    /// point share them.
    #[inline(always)]
    pub(super) fn stencil(&self, g: Vec3) -> Stencil {
        let d = self.dims;
        // max() before min() also sends a NaN coordinate to 0, keeping indices in range.
        let g = g.max(Vec3::ZERO).min(self.top);
        // the integer clamp too: `top` is rounded to f32, which past 2²⁴ samples an axis
        // can exceed n − 1 (a no-op below that, so the same values)
        let (i, j, k) = (
            (g.x as usize).min(d.nx - 1),
            (g.y as usize).min(d.ny - 1),
            (g.z as usize).min(d.nz - 1),
        );
        Stencil {
            f: g - Vec3::new(i as f32, j as f32, k as f32),
            si: usize::from(i + 1 < d.nx),
            sj: if j + 1 < d.ny { d.nx } else { 0 },
            sk: if k + 1 < d.nz { d.slab() } else { 0 },
            b: d.idx(i, j, k),
        }
    }

    /// This field at the point of stencil `s` (made by a field of the same dims: else
    /// it panics where `s` reaches past this field's samples), as [`Field::sample`] has
    /// it there: the same value.
    #[inline(always)]
    pub(super) fn at(&self, s: &Stencil) -> f32 {
        assert!(s.b + s.sk + s.sj + s.si < self.data.len());
        // SAFETY: the largest index `load` reads is the one just checked.
        trilinear(unsafe { self.load(s) }, s.f)
    }

    /// The eight samples of stencil `s`.
    ///
    /// # Safety
    /// `s.b + s.sk + s.sj + s.si < self.data.len()`: true of a stencil of this field's own
    /// (i ≤ nx − 1, j ≤ ny − 1, k ≤ nz − 1 after its clamps, a NaN going to 0, and a step
    /// taken along an axis only where a next sample exists, so every index is at most
    /// d.idx(nx − 1, ny − 1, nz − 1) < data.len(), asserted by `new`).
    #[inline(always)]
    unsafe fn load(&self, s: &Stencil) -> [f32; 8] {
        let (si, sj, sk) = (s.si, s.sj, s.sk);
        let a = &self.data[s.b..];
        // Unchecked: this is the ray march's innermost load, eight bounds checks a
        // sample (the caller's contract above).
        let at = |o: usize| unsafe { *a.get_unchecked(o) };
        [
            at(0),
            at(si),
            at(sj),
            at(sj + si),
            at(sk),
            at(sk + si),
            at(sk + sj),
            at(sk + sj + si),
        ]
    }
}

/// A lookup's place in a field ([`Field::stencil`]): the lower corner's index, the steps
/// to the next sample along each axis (0 past the last) and the fraction between them.
#[derive(Clone, Copy)]
pub(super) struct Stencil {
    b: usize,
    si: usize,
    sj: usize,
    sk: usize,
    f: Vec3,
}

/// [`Field::sample`]'s interpolation of eight corners at fraction `f`.
#[inline(always)]
fn trilinear(c: [f32; 8], f: Vec3) -> f32 {
    let lx = |a: f32, b: f32| a + (b - a) * f.x;
    let y0 = lx(c[0], c[1]) + (lx(c[2], c[3]) - lx(c[0], c[1])) * f.y;
    let y1 = lx(c[4], c[5]) + (lx(c[6], c[7]) - lx(c[4], c[5])) * f.y;
    y0 + (y1 - y0) * f.z
}

/// ⌊x⌋ for |x| < 2³¹ (the renderer's coordinates, pixels and cells), without a call:
/// the baseline x86-64 target has no rounding instruction, and `f32::floor` is a libm
/// call there (4 % of a 1080p render). A NaN gives 0. Written here: one line, no crate.
#[inline(always)]
pub(super) fn floor(x: f32) -> f32 {
    let t = x as i32 as f32;
    if t > x { t - 1.0 } else { t }
}

/// ⌊x⌋ of each component ([`floor`]).
#[inline(always)]
pub(super) fn floor3(v: Vec3) -> Vec3 {
    Vec3::new(floor(v.x), floor(v.y), floor(v.z))
}

/// Ray against an axis-aligned box: (t_enter, t_exit, axis of the entered face), or None
/// when the ray misses it or it lies behind the origin.
pub(super) fn ray_box(ro: Vec3, rd: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32, usize)> {
    // The three slabs at once (a call per camera ray, twice: 8 % of a 1080p frame as a
    // loop of branches); the same values as the per-axis loop `ray_box_axes` for rays
    // of finite numbers (tested), but for the sign of a zero entry or exit where the
    // eye lies on a face plane.
    let (ro, rd, lo, hi) = (
        Vec3A::from(ro),
        Vec3A::from(rd),
        Vec3A::from(lo),
        Vec3A::from(hi),
    );
    // An axis-parallel ray would give 0·∞ = NaN on a face plane; test the slab directly.
    let parallel = rd.abs().cmplt(Vec3A::splat(1e-12));
    if (parallel & (ro.cmplt(lo) | ro.cmpgt(hi))).any() {
        return None;
    }
    let (ta, tb) = ((lo - ro) / rd, (hi - ro) / rd);
    let near = Vec3A::select(parallel, Vec3A::NEG_INFINITY, ta.min(tb));
    let far = Vec3A::select(parallel, Vec3A::INFINITY, ta.max(tb));
    let t0 = near.max_element();
    // the first axis whose entry is the latest (the loop's strict `>`)
    let axis = if near.x == t0 {
        0
    } else if near.y == t0 {
        1
    } else {
        2
    };
    let t1 = far.min_element();
    (t1 >= t0.max(0.0)).then_some((t0, t1, axis))
}

/// [`ray_box`] axis by axis, as it was written first: the tests hold the two equal.
#[cfg(test)]
pub(super) fn ray_box_axes(ro: Vec3, rd: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32, usize)> {
    let (mut t0, mut t1, mut axis) = (f32::NEG_INFINITY, f32::INFINITY, 0);
    for a in 0..3 {
        if rd[a].abs() < 1e-12 {
            if ro[a] < lo[a] || ro[a] > hi[a] {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((lo[a] - ro[a]) / rd[a], (hi[a] - ro[a]) / rd[a]);
        if ta.min(tb) > t0 {
            (t0, axis) = (ta.min(tb), a);
        }
        t1 = t1.min(ta.max(tb));
    }
    (t1 >= t0.max(0.0)).then_some((t0, t1, axis))
}
