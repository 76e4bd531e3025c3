//! Advection of staggered and cell-centred fields: semi-Lagrangian with an RK2 backtrace
//! (Stam 1999) and MacCormack with the extrema clamp (Selle et al. 2008).

use super::field::Dims;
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
    let fx = p.x.max(0.0).min((d.nx - 1) as f32);
    let fy = p.y.max(0.0).min((d.ny - 1) as f32);
    let fz = p.z.max(0.0).min((d.nz - 1) as f32);
    // SAFETY: fx, fy, fz are finite and in [0, n-1] (see above), so they fit in u32;
    // this skips the saturating-cast checks of `as`, a tenth of the advection time.
    let (i0, j0, k0) = unsafe {
        (
            (fx.to_int_unchecked::<u32>() as usize).min(d.nx - 2),
            (fy.to_int_unchecked::<u32>() as usize).min(d.ny - 2),
            (fz.to_int_unchecked::<u32>() as usize).min(d.nz - 2),
        )
    };
    let t = Vec3::new(fx - i0 as f32, fy - j0 as f32, fz - k0 as f32);
    (d.idx(i0, j0, k0), [1, d.nx, d.nx * d.ny], t)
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

/// One field to advect: source, destination and a scratch array of the same layout.
pub struct Field<'a> {
    pub src: &'a [f32],
    pub dst: &'a mut [f32],
    pub scratch: &'a mut [f32],
}

/// Advects every field of layout `l` through `vel` into its `dst`; `dt_cells` is the
/// time step divided by dx (velocity × dt_cells is a displacement in cells). `points` is
/// scratch for one backtraced point per sample: the backtrace is computed once per sample
/// and shared by all fields of the layout, and MacCormack's clamp reuses it.
pub fn advect(
    scheme: Scheme,
    fields: &mut [Field],
    l: Layout,
    vel: Velocity,
    dt_cells: f32,
    points: &mut [Vec3],
) {
    let d = l.dims;
    let n = d.len();
    // the raw writes below rely on these lengths
    assert!(
        fields
            .iter()
            .all(|f| f.src.len() == n && f.dst.len() == n && f.scratch.len() == n),
        "advect: every field must have {n} samples"
    );
    let points = &mut points[..n];
    // forward: φ̂ = φ at the backtraced point, every field from one stencil, in the same
    // pass as the backtrace
    {
        let outs: Vec<(&[f32], SharedOut)> = fields
            .iter_mut()
            .map(|f| (f.src, SharedOut(f.dst.as_mut_ptr())))
            .collect();
        points
            .par_chunks_mut(d.slab())
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..d.ny {
                    for i in 0..d.nx {
                        let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
                        let p = backtrace(vel, g, dt_cells);
                        slab[j * d.nx + i] = p;
                        let (b, s, t) = stencil(l, p);
                        let c = d.idx(i, j, k);
                        for (src, out) in &outs {
                            // SAFETY: cell c is written once, by the task of its z-slab
                            // k; `dst` is not read in this pass.
                            unsafe { *out.0.add(c) = lerp8(&corners(src, b, s), t) };
                        }
                    }
                }
            });
    }
    let points = &*points;
    if scheme == Scheme::SemiLagrangian {
        return;
    }
    // backward φ̃ = φ̂ traced forward, then φ̂ + (φ − φ̃)/2, clamped to the values the
    // forward sample came from (Selle et al. 2008); written to scratch, then copied back
    // because dst is still being read at arbitrary points.
    {
        let views: Vec<(&[f32], &[f32], SharedOut)> = fields
            .iter_mut()
            .map(|f| (f.src, &*f.dst, SharedOut(f.scratch.as_mut_ptr())))
            .collect();
        (0..d.nz).into_par_iter().for_each(|k| {
            for j in 0..d.ny {
                for i in 0..d.nx {
                    let c = d.idx(i, j, k);
                    let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
                    let fwd_pt = backtrace(vel, g, -dt_cells);
                    let (fb, fs, ft) = stencil(l, fwd_pt);
                    let (bb, bs, _) = stencil(l, points[c]);
                    for (src, dst, out) in &views {
                        let back = lerp8(&corners(dst, fb, fs), ft);
                        let (lo, hi) = min_max(&corners(src, bb, bs));
                        let fwd = dst[c];
                        let corrected = fwd + 0.5 * (src[c] - back);
                        let v = if corrected < lo || corrected > hi {
                            fwd
                        } else {
                            corrected
                        };
                        // SAFETY: each cell c is written by exactly one iteration
                        // (z-slab k owns its cells) and `out` is not read in this pass.
                        unsafe { *out.0.add(c) = v };
                    }
                }
            }
        });
    }
    for f in fields.iter_mut() {
        f.dst.copy_from_slice(f.scratch);
    }
}

/// Output pointer shared by the slab-parallel MacCormack pass (see the SAFETY note).
#[derive(Clone, Copy)]
struct SharedOut(*mut f32);
unsafe impl Send for SharedOut {}
unsafe impl Sync for SharedOut {}

/// RK2 (midpoint) backtrace of a grid-space lattice point over `dt_cells` (seconds ×
/// 1/dx).
#[inline(always)]
fn backtrace(vel: Velocity, g: Vec3, dt_cells: f32) -> Vec3 {
    let v0 = vel.at_lattice(g);
    let mid = g - v0 * (0.5 * dt_cells);
    g - vel.at(mid) * dt_cells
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
            let mut points = vec![Vec3::ZERO; d.len()];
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
