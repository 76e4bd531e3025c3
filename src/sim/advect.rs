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

/// Trilinear sample at grid-space point `g` (units of cells, origin at the domain
/// corner), clamped to the array; also returns the min and max of the 8 corners.
#[inline]
pub fn sample_minmax(f: &[f32], l: Layout, g: Vec3) -> (f32, f32, f32) {
    let d = l.dims;
    let p = g - l.offset;
    let fx = p.x.clamp(0.0, (d.nx - 1) as f32);
    let fy = p.y.clamp(0.0, (d.ny - 1) as f32);
    let fz = p.z.clamp(0.0, (d.nz - 1) as f32);
    let i0 = (fx as usize).min(d.nx.saturating_sub(2));
    let j0 = (fy as usize).min(d.ny.saturating_sub(2));
    let k0 = (fz as usize).min(d.nz.saturating_sub(2));
    let i1 = (i0 + 1).min(d.nx - 1);
    let j1 = (j0 + 1).min(d.ny - 1);
    let k1 = (k0 + 1).min(d.nz - 1);
    let (tx, ty, tz) = (fx - i0 as f32, fy - j0 as f32, fz - k0 as f32);
    let v = [
        f[d.idx(i0, j0, k0)],
        f[d.idx(i1, j0, k0)],
        f[d.idx(i0, j1, k0)],
        f[d.idx(i1, j1, k0)],
        f[d.idx(i0, j0, k1)],
        f[d.idx(i1, j0, k1)],
        f[d.idx(i0, j1, k1)],
        f[d.idx(i1, j1, k1)],
    ];
    let x00 = v[0] + (v[1] - v[0]) * tx;
    let x10 = v[2] + (v[3] - v[2]) * tx;
    let x01 = v[4] + (v[5] - v[4]) * tx;
    let x11 = v[6] + (v[7] - v[6]) * tx;
    let y0 = x00 + (x10 - x00) * ty;
    let y1 = x01 + (x11 - x01) * ty;
    let val = y0 + (y1 - y0) * tz;
    let mut lo = v[0];
    let mut hi = v[0];
    for &x in &v[1..] {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    (val, lo, hi)
}

#[inline]
pub fn sample(f: &[f32], l: Layout, g: Vec3) -> f32 {
    sample_minmax(f, l, g).0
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
    #[inline]
    pub fn at(&self, g: Vec3) -> Vec3 {
        Vec3::new(
            sample(self.u, Layout::face(self.dims, 0), g),
            sample(self.v, Layout::face(self.dims, 1), g),
            sample(self.w, Layout::face(self.dims, 2), g),
        )
    }
}

/// Advects `src` (laid out as `l`) through `vel` into `dst`; `dt_cells` is the time step
/// divided by dx, so velocity × dt_cells is a displacement in cells. MacCormack needs a
/// scratch array of the same size.
pub fn advect(
    scheme: Scheme,
    src: &[f32],
    dst: &mut [f32],
    scratch: &mut [f32],
    l: Layout,
    vel: Velocity,
    dt_cells: f32,
) {
    match scheme {
        Scheme::SemiLagrangian => semi_lagrangian(src, dst, l, vel, dt_cells),
        Scheme::MacCormack => {
            // forward φ̂ = SL(φ, dt), backward φ̃ = SL(φ̂, −dt), then φ̂ + (φ − φ̃)/2
            semi_lagrangian(src, dst, l, vel, dt_cells);
            semi_lagrangian(dst, scratch, l, vel, -dt_cells);
            let d = l.dims;
            dst.par_chunks_mut(d.slab())
                .enumerate()
                .for_each(|(k, slab)| {
                    for j in 0..d.ny {
                        for i in 0..d.nx {
                            let c = d.idx(i, j, k);
                            let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
                            let back = backtrace(vel, g, dt_cells);
                            let (_, lo, hi) = sample_minmax(src, l, back);
                            let fwd = slab[j * d.nx + i];
                            let corrected = fwd + 0.5 * (src[c] - scratch[c]);
                            // Selle et al.: fall back to the first-order value when the
                            // correction leaves the range of the values it came from.
                            slab[j * d.nx + i] = if corrected < lo || corrected > hi {
                                fwd
                            } else {
                                corrected
                            };
                        }
                    }
                });
        }
    }
}

/// RK2 (midpoint) backtrace of a grid-space point over `dt_cells` (seconds × 1/dx).
#[inline]
fn backtrace(vel: Velocity, g: Vec3, dt_cells: f32) -> Vec3 {
    let v0 = vel.at(g);
    let mid = g - v0 * (0.5 * dt_cells);
    g - vel.at(mid) * dt_cells
}

fn semi_lagrangian(src: &[f32], dst: &mut [f32], l: Layout, vel: Velocity, dt_cells: f32) {
    let d = l.dims;
    dst.par_chunks_mut(d.slab())
        .enumerate()
        .for_each(|(k, slab)| {
            for j in 0..d.ny {
                for i in 0..d.nx {
                    let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
                    slab[j * d.nx + i] = sample(src, l, backtrace(vel, g, dt_cells));
                }
            }
        });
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
            for _ in 0..10 {
                // 0.7 cells per step along x
                advect(scheme, &f, &mut dst, &mut scratch, l, vel, 0.7);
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
