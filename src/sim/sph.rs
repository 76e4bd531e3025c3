//! The high-speed gas: variable-radius SPH (Gao et al. 2009 §3.1, after Adams et al. 2007
//! and Müller et al. 2003). Particle state is a struct of arrays; neighbours come from a
//! uniform background grid whose order is fixed (sorted by cell, then by particle index),
//! so every sum runs in the same order whatever the thread count.
//!
//! Units. The paper "unifies the mass m for all particles" and its Table 2 values (k_p,
//! ν, α, β) only have visible effect if that mass is the unit: gasfx keeps `mass` as a
//! parameter with default 1, and densities are in particle masses per m³.
//! Eq 3 divides the summed forces by ρ_i; since eqs 4–5 already carry the volumes
//! V_i V_j, we read eq 3 as the force density Σ f_ij / V_i divided by ρ_i, which is
//! `a_i = Σ_j f_ij / m` and keeps f_ij = −f_ji, so SPH forces conserve momentum exactly.

use super::channels::Channels;
use super::kernels;
use super::shapes::Shape;
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// SPH parameters (one set for all particles); their defaults, ranges and units are the
/// `sph` node's (`nodes::sph::defaults()`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SphParams {
    /// Initial kernel radius r_0, metres (Table 2).
    pub r0: f32,
    /// Radius scale k_r of eq 6.
    pub kr: f32,
    /// Cap on the radius as a multiple of r_0 (the paper uses 2).
    pub max_radius_factor: f32,
    /// Pressure constant k_p of eq 7.
    pub kp: f32,
    /// Reference density ρ_0 of eq 7 (particle masses / m³), added to each particle's
    /// ambient share of its birth density (see [`pressures`]).
    pub rho0: f32,
    /// Viscosity μ of eq 5 (Table 2's ν, as we read it).
    pub viscosity: f32,
    /// Particle mass m.
    pub mass: f32,
}

/// Particle state, struct of arrays. `v` is the leap-frog half-step velocity.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    pub x: Vec<Vec3>,
    pub v: Vec<Vec3>,
    /// Density ρ_i from the last density pass.
    pub density: Vec<f32>,
    /// Reference density ρ_i0 of eq 6: the density at the particle's first density pass
    /// (for emitted particles, the density of the emission pattern around it). 0 = unset.
    pub ref_density: Vec<f32>,
    /// Kernel radius r_i (eq 6).
    pub radius: Vec<f32>,
    /// Particle temperature t_i (kelvin above ambient), carried to the grid by eq 15.
    pub temperature: Vec<f32>,
    /// Seconds since emission.
    pub age: Vec<f32>,
    /// The particle's rest density in eq 7 as a fraction of its reference density ρ_i0
    /// (its emitter's `ambient`): 1 for gas that left its nozzle at ambient pressure, 0
    /// for compressed gas, which pushes at any density.
    pub ambient: Vec<f32>,
    /// The channels the particles carry per unit of their mass (`Merge::Carried` in
    /// `sim::channels`: with combustion the unburnt fuel, the flame of the fuel they
    /// burnt, which fades with the flame lifetime, and its soot), given to the grid on
    /// conversion and splatted for output. None in a simulation that does not burn.
    pub carried: Channels,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// Particles that carry the channels of a simulation that burns (`fire`) or not.
    pub fn with_fire(fire: bool) -> Self {
        Self {
            carried: Channels::carried(0, fire),
            ..Self::default()
        }
    }
    pub fn push(&mut self, x: Vec3, v: Vec3, radius: f32, temperature: f32) {
        self.x.push(x);
        self.v.push(v);
        self.density.push(0.0);
        self.ref_density.push(0.0);
        self.radius.push(radius);
        self.temperature.push(temperature);
        self.age.push(0.0);
        self.ambient.push(0.0);
        for (_, c) in self.carried.iter_mut() {
            c.push(0.0);
        }
    }

    /// Every per-particle scalar array, in one fixed order (checkpoints use it): density,
    /// ref_density, radius, temperature, age, ambient, then the carried channels present
    /// in `sim::channels::CHANNELS` order.
    pub fn scalars(&self) -> Vec<&Vec<f32>> {
        let mut v = vec![
            &self.density,
            &self.ref_density,
            &self.radius,
            &self.temperature,
            &self.age,
            &self.ambient,
        ];
        v.extend(self.carried.iter().map(|(_, c)| c));
        v
    }

    pub fn scalars_mut(&mut self) -> Vec<&mut Vec<f32>> {
        let mut v = vec![
            &mut self.density,
            &mut self.ref_density,
            &mut self.radius,
            &mut self.temperature,
            &mut self.age,
            &mut self.ambient,
        ];
        v.extend(self.carried.iter_mut().map(|(_, c)| c));
        v
    }

    /// Keeps the particles for which `keep[i]` is true, in order.
    pub fn retain_mask(&mut self, keep: &[bool]) {
        fn r<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut n = 0;
            for i in 0..v.len() {
                if keep[i] {
                    v[n] = v[i];
                    n += 1;
                }
            }
            v.truncate(n);
        }
        r(&mut self.x, keep);
        r(&mut self.v, keep);
        for f in self.scalars_mut() {
            r(f, keep);
        }
    }
    /// Σ m v.
    pub fn momentum(&self, mass: f32) -> [f64; 3] {
        let mut p = [0.0f64; 3];
        for v in &self.v {
            for a in 0..3 {
                p[a] += (mass * v[a]) as f64;
            }
        }
        p
    }
    pub fn kinetic_energy(&self, mass: f32) -> f64 {
        self.v
            .iter()
            .map(|v| 0.5 * mass as f64 * v.length_squared() as f64)
            .sum()
    }
}

/// Uniform background grid over the particles' bounding box. Rebuilt every substep; its
/// order (by cell, then by particle index) makes neighbour sums deterministic.
#[derive(Debug, Clone, Default)]
pub struct NeighbourGrid {
    origin: Vec3,
    cell: f32,
    dims: [usize; 3],
    /// Particle indices sorted by cell.
    sorted: Vec<u32>,
    /// Start of each cell's run in `sorted` (len = cells + 1).
    start: Vec<u32>,
}

impl NeighbourGrid {
    /// `cell` must be at least the largest interaction distance.
    pub fn build(&mut self, x: &[Vec3], cell: f32) {
        self.sorted.clear();
        self.start.clear();
        if x.is_empty() {
            self.dims = [0; 3];
            return;
        }
        let mut lo = x[0];
        let mut hi = x[0];
        for p in x {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        // Keep the table small when particles are spread far apart.
        let extent = hi - lo;
        let cell = cell.max(extent.max_element() / 128.0).max(1e-6);
        self.origin = lo;
        self.cell = cell;
        self.dims = [0, 1, 2].map(|a| ((extent[a] / cell) as usize) + 1);
        let ncell = self.dims[0] * self.dims[1] * self.dims[2];
        let mut count = vec![0u32; ncell + 1];
        let keys: Vec<u32> = x.iter().map(|p| self.key(*p) as u32).collect();
        for &k in &keys {
            count[k as usize + 1] += 1;
        }
        for c in 0..ncell {
            count[c + 1] += count[c];
        }
        self.start = count.clone();
        self.sorted = vec![0; x.len()];
        for (i, &k) in keys.iter().enumerate() {
            let slot = &mut count[k as usize];
            self.sorted[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    fn coords(&self, p: Vec3) -> [usize; 3] {
        let g = (p - self.origin) / self.cell;
        [0, 1, 2].map(|a| (g[a].max(0.0) as usize).min(self.dims[a] - 1))
    }

    fn key(&self, p: Vec3) -> usize {
        let c = self.coords(p);
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    /// Calls `f(j)` for every particle in the 27 cells around `p`, in a fixed order.
    #[inline]
    pub fn for_each_near(&self, p: Vec3, mut f: impl FnMut(usize)) {
        if self.dims[0] == 0 {
            return;
        }
        let c = self.coords(p);
        for k in c[2].saturating_sub(1)..=(c[2] + 1).min(self.dims[2] - 1) {
            for j in c[1].saturating_sub(1)..=(c[1] + 1).min(self.dims[1] - 1) {
                let row = self.dims[0] * (j + self.dims[1] * k);
                let i0 = c[0].saturating_sub(1);
                let i1 = (c[0] + 1).min(self.dims[0] - 1);
                let (s, e) = (self.start[row + i0], self.start[row + i1 + 1]);
                for &n in &self.sorted[s as usize..e as usize] {
                    f(n as usize);
                }
            }
        }
    }
}

/// Largest interaction distance: the radius cap.
pub fn max_radius(p: &SphParams) -> f32 {
    p.kr * p.max_radius_factor * p.r0
}

/// The smallest radius a squeezed particle keeps: a quarter of its rest radius k_r r_0, and
/// never above `max_radius` (with k_r = 1 this is the r_0/4 of the shipped graphs).
pub fn min_radius(p: &SphParams) -> f32 {
    (0.25 * p.kr * p.r0).min(max_radius(p))
}

/// Density with each particle's own radius, then the radius update of eq 6 with the cap.
pub fn density_and_radius(ps: &mut Particles, grid: &NeighbourGrid, p: &SphParams) {
    let (x, radius) = (&ps.x, &ps.radius);
    let m = p.mass;
    let rho: Vec<f32> = (0..ps.len())
        .into_par_iter()
        .with_min_len(64)
        .map(|i| {
            let h = radius[i];
            let mut s = 0.0f32;
            grid.for_each_near(x[i], |j| {
                s += m * kernels::poly6((x[j] - x[i]).length_squared(), h);
            });
            s
        })
        .collect();
    ps.density = rho;
    let rmax = max_radius(p);
    for i in 0..ps.len() {
        if ps.ref_density[i] == 0.0 {
            ps.ref_density[i] = ps.density[i];
        }
        let ratio = ps.density[i] / ps.ref_density[i];
        // eq 6; a floor at a quarter of the rest radius k_r r_0 keeps a squeezed
        // particle from vanishing from its neighbours' sums (the paper states only the
        // upper bound); the floor never exceeds the cap, whatever k_r and the cap factor
        ps.radius[i] = (p.kr * ratio.powf(-1.0 / 3.0) * p.r0).clamp(min_radius(p), rmax);
    }
}

/// Eq 7's pressure of each particle, with the rest density ρ_0 + a_i ρ_i0: the paper's
/// ρ_0 plus the particle's own ambient share of its reference density (a jet's gas leaves
/// its nozzle at the surrounding pressure, so it pushes only where it is compressed
/// beyond its birth density; a burst of compressed gas has a_i = 0). Never below zero:
/// an ideal gas has no tension, and negative SPH pressure pulls particles into clumps
/// (the tensile instability).
pub fn pressures(ps: &Particles, p: &SphParams) -> Vec<f32> {
    ps.density
        .iter()
        .zip(&ps.ref_density)
        .zip(&ps.ambient)
        .map(|((&d, &d0), &a)| p.kp * (d - p.rho0 - a * d0).max(0.0))
        .collect()
}

/// Pressure (eq 4) and viscosity (eq 5) accelerations, `a_i = Σ_j f_ij / m`.
pub fn sph_accelerations(ps: &Particles, grid: &NeighbourGrid, p: &SphParams, out: &mut Vec<Vec3>) {
    let n = ps.len();
    let (x, v, rho, r) = (&ps.x, &ps.v, &ps.density, &ps.radius);
    let m = p.mass;
    let pressure = pressures(ps, p);
    *out = (0..n)
        .into_par_iter()
        .with_min_len(64)
        .map(|i| {
            let vi = m / rho[i];
            let mut f = Vec3::ZERO;
            grid.for_each_near(x[i], |j| {
                if j == i {
                    return;
                }
                // x_i − x_j: the kernel gradient then points from i toward j
                let d = x[i] - x[j];
                let dist = d.length();
                let (hi, hj) = (r[i], r[j]);
                if dist >= hi.max(hj) {
                    return;
                }
                let vj = m / rho[j];
                let grad = kernels::spiky_grad(d, dist, hi) + kernels::spiky_grad(d, dist, hj);
                f -= grad * (vi * vj * 0.5 * (pressure[i] + pressure[j]));
                let lap =
                    kernels::viscosity_laplacian(dist, hi) + kernels::viscosity_laplacian(dist, hj);
                f += (v[j] - v[i]) * (p.viscosity * vi * vj * 0.5 * lap);
            });
            f / m
        })
        .collect();
}

/// The largest step the SPH allows over all particles: Monaghan 1992's force condition
/// 0.25 √(r_i / |a_i|) and the Courant (sound speed) condition 0.4 r_i / c, with the
/// sound speed c = √k_p of eq 7's equation of state (∂p/∂ρ = k_p); infinite without
/// particles, forces or pressure.
pub fn stable_step(ps: &Particles, acc: &[Vec3], p: &SphParams) -> f32 {
    let c = p.kp.max(0.0).sqrt();
    ps.radius
        .iter()
        .zip(acc)
        .map(|(&r, a)| {
            let a = a.length();
            let force = if a > 0.0 {
                0.25 * (r / a).sqrt()
            } else {
                f32::INFINITY
            };
            let courant = if c > 0.0 { 0.4 * r / c } else { f32::INFINITY };
            force.min(courant)
        })
        .fold(f32::INFINITY, f32::min)
}

/// Moves particles out of `shape` along its normal and removes their normal velocity
/// into it relative to the solid's own (`velocity(p)`: zero for a still obstacle) (§4,
/// Arch); only particles `from..` (the newly emitted ones, or all). Returns how many were
/// pushed.
pub fn collide(
    ps: &mut Particles,
    shape: &Shape,
    skin: f32,
    from: usize,
    velocity: impl Fn(Vec3) -> Vec3,
) -> usize {
    let mut n = 0;
    for i in from..ps.len() {
        let d = shape.sdf(ps.x[i]);
        if d < skin {
            let nrm = shape.normal(ps.x[i], 0.25 * skin.max(1e-4));
            ps.x[i] += nrm * (skin - d);
            let vn = (ps.v[i] - velocity(ps.x[i])).dot(nrm);
            if vn < 0.0 {
                ps.v[i] -= nrm * vn;
            }
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n: usize, s: f32) -> Particles {
        let mut ps = Particles::default();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    ps.push(
                        Vec3::new(i as f32, j as f32, k as f32) * s,
                        Vec3::ZERO,
                        0.015,
                        0.0,
                    );
                }
            }
        }
        ps
    }

    #[test]
    fn pressure_rests_at_the_ambient_share_of_the_birth_density_and_never_pulls() {
        let p = SphParams {
            kp: 2.0,
            ..crate::nodes::sph::defaults()
        };
        let mut ps = Particles::default();
        for (rho, rho_birth, ambient) in [
            (3.0, 2.0, 1.0),
            (1.5, 2.0, 1.0),
            (3.0, 2.0, 0.0),
            (3.0, 2.0, 0.5),
        ] {
            ps.push(Vec3::ZERO, Vec3::ZERO, 0.015, 0.0);
            *ps.density.last_mut().unwrap() = rho;
            *ps.ref_density.last_mut().unwrap() = rho_birth;
            *ps.ambient.last_mut().unwrap() = ambient;
        }
        // compressed beyond birth: pushes; expanded below it: no tension; a burst (0)
        // pushes at any density; half ambient rests at half the birth density
        assert_eq!(pressures(&ps, &p), vec![2.0, 0.0, 6.0, 4.0]);
    }

    #[test]
    fn the_stable_step_is_the_force_and_the_courant_condition_over_all_particles() {
        let mut ps = Particles::default();
        ps.push(Vec3::ZERO, Vec3::ZERO, 0.01, 0.0);
        ps.push(Vec3::ONE, Vec3::ZERO, 0.04, 0.0);
        let acc = [Vec3::new(0.0, 100.0, 0.0), Vec3::new(0.0, 0.0, 0.0)];
        let no_pressure = SphParams {
            kp: 0.0,
            ..crate::nodes::sph::defaults()
        };
        let force = 0.25 * (0.01f32 / 100.0).sqrt();
        assert!((stable_step(&ps, &acc, &no_pressure) - force).abs() < 1e-7);
        assert_eq!(
            stable_step(&ps, &[Vec3::ZERO; 2], &no_pressure),
            f32::INFINITY
        );
        // stiff gas: sound crosses the smallest particle faster than the forces ask
        let stiff = SphParams {
            kp: 1e4,
            ..no_pressure
        };
        let courant = 0.4 * 0.01 / 100.0;
        assert!(courant < force);
        assert!((stable_step(&ps, &acc, &stiff) - courant).abs() < 1e-9);
        assert!((stable_step(&ps, &[Vec3::ZERO; 2], &stiff) - courant).abs() < 1e-9);
    }

    #[test]
    fn lattice_density_equals_the_analytic_kernel_sum() {
        let p = crate::nodes::sph::defaults();
        let s = 0.006;
        let mut ps = lattice(9, s);
        let mut g = NeighbourGrid::default();
        g.build(&ps.x, max_radius(&p));
        density_and_radius(&mut ps, &g, &p);
        // the centre particle sees a full neighbourhood: sum the kernel over offsets
        let h = 0.015f32;
        let mut exact = 0.0f32;
        for k in -4i32..=4 {
            for j in -4i32..=4 {
                for i in -4i32..=4 {
                    let d = Vec3::new(i as f32, j as f32, k as f32) * s;
                    exact += kernels::poly6(d.length_squared(), h);
                }
            }
        }
        let c = 4 + 9 * (4 + 9 * 4);
        assert!(
            (ps.density[c] - exact).abs() <= 1e-5 * exact,
            "{} vs {exact}",
            ps.density[c]
        );
        // first pass sets ρ_i0 = ρ_i, so the radius stays r_0
        assert!((ps.radius[c] - p.r0).abs() < 1e-7);
    }

    #[test]
    fn radius_follows_eq6_and_is_capped() {
        let p = crate::nodes::sph::defaults();
        let mut ps = lattice(5, 0.006);
        let mut g = NeighbourGrid::default();
        g.build(&ps.x, max_radius(&p));
        density_and_radius(&mut ps, &g, &p);
        // pretend the reference was 8x denser: eq 6 gives 2 r_0 exactly, at the cap
        let c = 2 + 5 * (2 + 5 * 2);
        for f in [8.0f32, 64.0] {
            ps.ref_density[c] = ps.density[c] * f;
            ps.radius[c] = p.r0;
            let rho_before = ps.density[c];
            density_and_radius(&mut ps, &g, &p);
            assert_eq!(ps.density[c], rho_before);
            assert!((ps.radius[c] - 2.0 * p.r0).abs() < 1e-6, "{}", ps.radius[c]);
        }
        ps.ref_density[c] = ps.density[c] / 2.0;
        ps.radius[c] = p.r0;
        density_and_radius(&mut ps, &g, &p);
        let want = p.r0 * 2.0f32.powf(-1.0 / 3.0);
        assert!((ps.radius[c] - want).abs() < 1e-6);
    }

    /// The accepted ends of k_r and the cap (0.1 and 1): the floor must stay below the
    /// cap (it was r_0/4 against a cap of 0.1 r_0, and `clamp` panicked).
    #[test]
    fn radius_bounds_hold_at_the_ends_of_kr_and_the_cap() {
        for (kr, cap) in [(0.1f32, 1.0f32), (0.1, 10.0), (10.0, 1.0), (1.0, 2.0)] {
            let p = SphParams {
                kr,
                max_radius_factor: cap,
                ..crate::nodes::sph::defaults()
            };
            assert!(min_radius(&p) <= max_radius(&p));
            let mut ps = lattice(4, 0.006);
            let mut g = NeighbourGrid::default();
            g.build(&ps.x, max_radius(&p));
            density_and_radius(&mut ps, &g, &p);
            for f in [1e-3f32, 1.0, 1e3] {
                ps.ref_density
                    .iter_mut()
                    .zip(&ps.density)
                    .for_each(|(r, d)| *r = d * f);
                density_and_radius(&mut ps, &g, &p);
                for &r in &ps.radius {
                    assert!(r.is_finite() && r >= min_radius(&p) && r <= max_radius(&p));
                }
            }
        }
    }

    #[test]
    fn sph_forces_conserve_momentum_and_push_apart() {
        let p = crate::nodes::sph::defaults();
        let mut ps = lattice(6, 0.005);
        // irregular radii and velocities, to exercise the symmetrised kernels
        for i in 0..ps.len() {
            let t = i as f32;
            ps.v[i] = Vec3::new((t * 0.7).sin(), (t * 1.3).cos(), (t * 0.1).sin());
        }
        let mut g = NeighbourGrid::default();
        g.build(&ps.x, max_radius(&p));
        density_and_radius(&mut ps, &g, &p);
        for i in 0..ps.len() {
            ps.radius[i] *= 1.0 + 0.3 * ((i as f32) * 0.37).sin();
        }
        let mut a = Vec::new();
        sph_accelerations(&ps, &g, &p, &mut a);
        let total: Vec3 = a.iter().copied().sum();
        let scale: f32 = a.iter().map(|v| v.length()).sum();
        assert!(total.length() <= 1e-4 * scale, "{total} vs {scale}");
        // corner particle is pushed outward (away from the block's centre)
        let centre = Vec3::splat(2.5 * 0.005);
        assert!(a[0].dot(ps.x[0] - centre) > 0.0);
    }

    #[test]
    fn collision_moves_particles_out_along_the_normal() {
        let mut ps = Particles::default();
        ps.push(
            Vec3::new(0.0, 0.95, 0.0),
            Vec3::new(1.0, -2.0, 0.0),
            0.01,
            0.0,
        );
        let s = Shape::Sphere {
            center: Vec3::ZERO,
            radius: 1.0,
        };
        assert_eq!(collide(&mut ps, &s, 0.0, 0, |_| Vec3::ZERO), 1);
        assert!((ps.x[0].y - 1.0).abs() < 1e-4);
        assert!(ps.v[0].y.abs() < 1e-3 && (ps.v[0].x - 1.0).abs() < 1e-3);
    }
}
