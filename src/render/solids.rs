//! Solids and the ground: the first solid along a ray (the obstacles' surfaces traced
//! from their signed distance, or else the grid's solid cells) and how it and the ground
//! plane are shaded.

use super::*;

/// Most sphere-tracing steps along one ray; a ray that grazes a surface for longer is
/// taken to miss it.
const TRACE_STEPS: usize = 160;

/// The obstacles' surfaces, ray-traced by sphere tracing of their signed distance (the
/// distance of a union, difference or sampled mesh is a lower bound, which is all
/// sphere tracing needs). Written here because the distances are the simulation's own
/// `Shape`s; no ray-tracing crate knows them.
pub(super) struct Surface<'a> {
    shape: &'a Shape,
    /// The part of the shape's bounds inside the box (rays are traced only there).
    lo: Vec3,
    hi: Vec3,
    /// Hit distance, metres: a small fraction of a cell.
    eps: f32,
    dx: f32,
}

impl<'a> Surface<'a> {
    pub(super) fn new(shape: &'a Shape, box_lo: Vec3, box_hi: Vec3, dx: f32) -> Option<Self> {
        let (lo, hi) = shape.bounds_at(0.0);
        let pad = Vec3::splat(dx);
        let (lo, hi) = ((lo - pad).max(box_lo), (hi + pad).min(box_hi));
        (lo.cmplt(hi).all() && lo.is_finite() && hi.is_finite()).then_some(Self {
            shape,
            lo,
            hi,
            eps: 0.005 * dx,
            dx,
        })
    }

    /// The first point of the surface along the ray within [t0, t1]: (distance, outward
    /// normal). An eye inside the solid sees its surface right at t0, facing the eye.
    pub(super) fn hit(&self, ro: Vec3, rd: Vec3, t0: f32, t1: f32) -> Option<(f32, Vec3)> {
        let (a, b, _) = ray_box(ro, rd, self.lo, self.hi)?;
        let (mut t, tb) = (t0.max(a), t1.min(b));
        if t > tb {
            return None;
        }
        if self.shape.sdf(ro + rd * t) < 0.0 {
            return Some((t, -rd));
        }
        for _ in 0..TRACE_STEPS {
            let d = self.shape.sdf(ro + rd * t);
            if d < self.eps {
                return Some((t, self.normal(ro + rd * t)));
            }
            t += d;
            if t > tb {
                return None;
            }
        }
        None
    }

    pub(super) fn normal(&self, p: Vec3) -> Vec3 {
        self.shape.normal(p, 0.1 * self.dx)
    }

    /// Whether the light (direction `l`) reaches `p`, a point outside the solid or on its
    /// surface, past every solid.
    pub(super) fn lit(&self, p: Vec3, l: Vec3) -> bool {
        self.hit(p + l * (4.0 * self.eps), l, 0.0, f32::INFINITY)
            .is_none()
    }

    /// The coarse shadow volume with the solids' shadows in it: each coarse cell next to
    /// gas is dark where a solid stands between it and the light. A cell centre inside a
    /// solid takes the light of the surface point nearest to it, so the gas along a lit
    /// face is not darkened by the solid's own interior.
    pub(super) fn shade_coarse(&self, c: &Coarse, smoke: &[f32], l: Vec3) -> Vec<f32> {
        let d = c.dims;
        let near_gas = |i: usize, j: usize, k: usize| {
            let r = |v: usize, n: usize| v.saturating_sub(1)..(v + 2).min(n);
            r(k, d.nz)
                .any(|kk| r(j, d.ny).any(|jj| r(i, d.nx).any(|ii| c.data[d.idx(ii, jj, kk)] > 0.0)))
        };
        (0..d.len())
            .into_par_iter()
            .map(|n| {
                let (i, j, k) = d.ijk(n);
                if smoke[n] <= 0.0 || !near_gas(i, j, k) {
                    return smoke[n];
                }
                let mut p = c.origin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * c.cdx;
                let s = self.shape.sdf(p);
                if s < 0.0 {
                    p -= self.normal(p) * (s - self.eps);
                }
                if self.lit(p, l) { smoke[n] } else { 0.0 }
            })
            .collect()
    }
}

impl<'a> Prepared<'a> {
    /// The first solid along the ray within [t0, t1]: (distance, outward normal). The
    /// traced surface where there is one, else the first solid cell by a 3D DDA over the
    /// fine grid (the normal of the face the ray came in through).
    pub(super) fn first_solid(
        &self,
        ro: Vec3,
        rd: Vec3,
        t0: f32,
        t1: f32,
        axis: usize,
    ) -> Option<(f32, Vec3)> {
        if let Some(s) = &self.surface {
            return s.hit(ro, rd, t0, t1);
        }
        let (solid, (lo, hi)) = (self.solid?, self.solid_bounds?);
        let (a, b, s_axis) = ray_box(ro, rd, lo, hi)?;
        let (ta, tb) = (t0.max(a), t1.min(b));
        if ta > tb {
            return None;
        }
        let face = |ax: usize| {
            let mut n = Vec3::ZERO;
            n[ax] = -rd[ax].signum();
            n
        };
        // An eye inside a solid has no entry face; let the surface face the eye.
        let mut normal = if ta <= 0.0 {
            -rd
        } else {
            face(if a >= t0 { s_axis } else { axis })
        };
        let d = self.dims;
        let n = [d.nx as i64, d.ny as i64, d.nz as i64];
        let g = (ro + rd * ta - self.origin) / self.dx;
        let (mut cell, mut step) = ([0i64; 3], [0i64; 3]);
        let (mut t_next, mut t_delta) = ([f32::INFINITY; 3], [f32::INFINITY; 3]);
        for ax in 0..3 {
            cell[ax] = (floor(g[ax]) as i64).clamp(0, n[ax] - 1);
            if rd[ax].abs() > 1e-12 {
                step[ax] = if rd[ax] > 0.0 { 1 } else { -1 };
                let edge = (cell[ax] + i64::from(rd[ax] > 0.0)) as f32;
                t_next[ax] = (self.origin[ax] + edge * self.dx - ro[ax]) / rd[ax];
                t_delta[ax] = self.dx / rd[ax].abs();
            }
        }
        let mut t = ta;
        for _ in 0..n[0] + n[1] + n[2] + 3 {
            if solid[d.idx(cell[0] as usize, cell[1] as usize, cell[2] as usize)] != 0 {
                return Some((t, normal));
            }
            let ax = (0..3)
                .min_by(|&i, &j| t_next[i].total_cmp(&t_next[j]))
                .unwrap_or(0);
            cell[ax] += step[ax];
            if t_next[ax] > tb || cell[ax] < 0 || cell[ax] >= n[ax] {
                return None;
            }
            t = t_next[ax].max(t);
            t_next[ax] += t_delta[ax];
            normal = face(ax);
        }
        None
    }
}

impl<'a> Scene<'a> {
    pub(super) fn solid(&self, v: &Prepared, pt: Vec3, n: Vec3) -> Vec3 {
        // The shadow is read half a cell outside the face, in the gas the face borders;
        // a traced surface takes the solids' own shadows from an exact ray.
        let lt = match &v.surface {
            Some(s) if n.dot(self.light) > 0.0 => {
                let lit = s.lit(pt + n * (2.0 * s.eps), self.light);
                v.smoke_shadow_at(pt + n * (0.5 * v.dx)) * f32::from(u8::from(lit))
            }
            Some(_) => 0.0,
            None => v.shadow_at(pt + n * (0.5 * v.dx)),
        };
        let outside = pt + n * (0.5 * v.dx);
        SOLID_ALBEDO
            * (self.light_rad * (n.dot(self.light).max(0.0) * lt * self.lambert_k)
                + self.amb_rad * v.sky_at(outside)
                + self.extra_lights(v, outside, n) * self.lambert_k)
    }
    pub(super) fn ground(&self, pt: Vec3, dist: f32, rd: Vec3) -> Vec3 {
        let tile = 0.25 * self.size;
        // the tiles' parity (far points, past 2³¹ tiles, all count as one colour)
        let odd = (floor(pt.x / tile) as i64 + floor(pt.z / tile) as i64) & 1 == 1;
        // Far away the checker would alias; let it melt into the plain ground colour.
        let dim = if odd {
            0.18 * (-dist / (8.0 * self.size)).exp()
        } else {
            0.0
        };
        let gs = self.vol.as_ref().and_then(|v| v.ground_shadow.as_ref());
        let mut shadow = gs.map_or(1.0, |g| g.at(pt));
        let surface = self.vol.as_ref().and_then(|v| v.surface.as_ref());
        if shadow > 0.0 && surface.is_some_and(|s| !s.lit(pt, self.light)) {
            shadow = 0.0;
        }
        let extra = self
            .vol
            .as_ref()
            .map_or(Vec3::ZERO, |v| self.extra_lights(v, pt, Vec3::Y));
        let irradiance = (self.light_rad * (self.light.y.max(0.0) * shadow) + extra)
            * self.lambert_k
            + self.amb_rad;
        let lit = self.p.ground_color * (1.0 - dim) * irradiance;
        let fog = dist / (30.0 * self.size);
        lit.lerp(self.background(rd), 1.0 - (-fog * fog).exp())
    }

    /// The fill and the point lights on a surface at `pt` facing `n`, through the smoke
    /// (the solids' shadows are the key light's only).
    pub(super) fn extra_lights(&self, v: &Prepared, pt: Vec3, n: Vec3) -> Vec3 {
        let mut e = Vec3::ZERO;
        if let Some((l, rad)) = self.fill {
            e += rad * (n.dot(l).max(0.0) * v.fill_shadow_at(pt));
        }
        for pl in &v.points {
            let d2 = pl.at.distance_squared(pt).max(pl.min_d2);
            let cos = n.dot((pl.at - pt) / d2.sqrt()).max(0.0);
            e += pl.rad * (cos * pl.shadow_at(&v.coarse, pt) / d2);
        }
        e
    }
}
