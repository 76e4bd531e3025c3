//! Solids and the ground: the first solid cell along a ray and how it and the ground
//! plane are shaded.

use super::*;

impl<'a> Prepared<'a> {
    /// First solid cell along the ray within [t0, t1], by a 3D DDA over the fine grid:
    /// (distance, outward normal of the face the ray came in through).
    pub(super) fn first_solid(
        &self,
        ro: Vec3,
        rd: Vec3,
        t0: f32,
        t1: f32,
        axis: usize,
    ) -> Option<(f32, Vec3)> {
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
            cell[ax] = (g[ax].floor() as i64).clamp(0, n[ax] - 1);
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
        // The shadow is read half a cell outside the face, in the gas the face borders.
        let lt = v.shadow_at(pt + n * (0.5 * v.dx));
        SOLID_ALBEDO * (self.light_rad * (n.dot(self.light).max(0.0) * lt) + self.amb_rad)
    }
    pub(super) fn ground(&self, pt: Vec3, dist: f32, rd: Vec3) -> Vec3 {
        let tile = 0.25 * self.size;
        let odd = ((pt.x / tile).floor() + (pt.z / tile).floor()).rem_euclid(2.0) >= 1.0;
        // Far away the checker would alias; let it melt into the plain ground colour.
        let dim = if odd {
            0.18 * (-dist / (8.0 * self.size)).exp()
        } else {
            0.0
        };
        let gs = self.vol.as_ref().and_then(|v| v.ground_shadow.as_ref());
        let shadow = gs.map_or(1.0, |g| g.at(pt));
        let irradiance = self.light_rad * (self.light.y.max(0.0) * shadow) + self.amb_rad;
        let lit = self.p.ground_color * (1.0 - dim) * irradiance;
        let fog = dist / (30.0 * self.size);
        lit.lerp(self.background(rd), 1.0 - (-fog * fog).exp())
    }
}
