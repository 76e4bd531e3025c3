//! Force fields the grid applies each step besides buoyancy and vorticity confinement
//! (which belong to the grid's own parameters). A new field is a struct with an `apply`
//! here and a variant of [`Force`]; its node module compiles it into one.

use super::active;
use super::field::Dims;
use super::grid::{FarField, GridParams, GridState};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A force field wired into the grid's `sources`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Force {
    Wind(Wind),
    Turbulence(Turbulence),
}

impl Force {
    /// The field's name in printed schedules.
    pub fn name(&self) -> &'static str {
        match self {
            Force::Wind(_) => "wind",
            Force::Turbulence(_) => "turbulence",
        }
    }

    /// Changes the face velocities over one grid step that starts at time `t` (s).
    /// The caller zeroes the faces in solids and on closed sides afterwards.
    pub fn apply(&self, grid: &mut GridState, gp: &GridParams, t: f32) {
        match self {
            Force::Wind(w) => w.apply(grid, gp, t),
            Force::Turbulence(n) => n.apply(grid, gp, t),
        }
    }

    /// The same step's push on a sparse window's far air (the box's air outside the
    /// window): every force field acts on the whole box.
    pub fn apply_far(&self, far: &mut FarField, dt: f32, t: f32) {
        match self {
            Force::Wind(w) => far.wind(w, dt, t),
            Force::Turbulence(n) => far.turbulence(n, dt, t),
        }
    }
}

/// Ambient wind: along each axis the wind blows along, the air relaxes toward the wind's
/// component at `strength` per second, the way a Pyro or EmberGen wind drags the gas (a
/// relaxation, not a constant push, so the air never outruns the wind). Axes the wind
/// has no component along are left alone: a horizontal wind does not brake a plume's
/// rise or the turbulence's swirls. Gusts modulate the wind's speed sinusoidally.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wind {
    /// Wind velocity, m/s.
    pub velocity: Vec3,
    /// Relaxation rate toward the wind, 1/s (1 − e^(−strength·Δt) of the difference per step).
    pub strength: f32,
    /// Gust amplitude as a fraction of the wind speed (0: steady).
    pub gust: f32,
    /// Gust period, s.
    pub gust_period: f32,
    /// Blows while start ≤ t < end (seconds); end < 0 = forever.
    pub start: f32,
    pub end: f32,
}

impl Wind {
    /// The wind velocity at time `t` (s).
    pub fn velocity_at(&self, t: f32) -> Vec3 {
        let gust = if self.gust_period > 0.0 {
            self.gust * (std::f32::consts::TAU * t / self.gust_period).sin()
        } else {
            0.0
        };
        self.velocity * (1.0 + gust)
    }

    fn apply(&self, grid: &mut GridState, gp: &GridParams, t: f32) {
        self.relax([&mut grid.u, &mut grid.v, &mut grid.w], gp.dt, t);
    }

    /// The relaxation toward the wind over a step `dt` at time `t`, on face arrays u, v,
    /// w (the grid's, or a sparse window's far air's); false where the wind does not blow
    /// then.
    pub fn relax(&self, faces: [&mut Vec<f32>; 3], dt: f32, t: f32) -> bool {
        if !active(t, self.start, self.end) || self.strength <= 0.0 {
            return false;
        }
        let target = self.velocity_at(t);
        let k = 1.0 - (-self.strength * dt).exp();
        for (axis, f) in faces.into_iter().enumerate() {
            if self.velocity[axis] == 0.0 {
                continue;
            }
            let goal = target[axis];
            f.par_iter_mut().for_each(|u| *u += (goal - *u) * k);
        }
        true
    }
}

/// Turbulence: a smooth, divergence-free random acceleration, the sum of random Fourier
/// modes (Kraichnan 1970, "Diffusion by a random velocity field"). Each mode is a cosine
/// wave whose amplitude is perpendicular to its wave vector, so every mode, and the sum,
/// has zero divergence: the projection keeps the swirl instead of removing it. Each mode
/// drifts at its own frequency, so the pattern changes over `period`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Turbulence {
    /// Root-mean-square acceleration, m/s².
    pub amplitude: f32,
    /// Wavelength of the swirls, m (modes spread over 0.67–1.33× of it).
    pub scale: f32,
    /// Time over which the pattern changes, s.
    pub period: f32,
    /// Number of Fourier modes (more: less regular).
    pub modes: u32,
    pub seed: u64,
    /// Acts while start ≤ t < end (seconds); end < 0 = forever.
    pub start: f32,
    pub end: f32,
}

/// One Fourier mode: acceleration `amp · cos(k·x + ω t + φ)`, with amp ⟂ k.
#[derive(Debug, Clone, Copy)]
struct Mode {
    k: Vec3,
    amp: Vec3,
    omega: f32,
    phase: f32,
}

impl Turbulence {
    fn modes(&self) -> Vec<Mode> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(self.seed);
        let n = self.modes.max(1);
        // N independent unit cosines have a mean square of N/2
        let each = self.amplitude * (2.0 / n as f32).sqrt();
        let tau = std::f32::consts::TAU;
        (0..n)
            .map(|_| {
                let mut unit = || loop {
                    let v = Vec3::new(
                        rng.random::<f32>() * 2.0 - 1.0,
                        rng.random::<f32>() * 2.0 - 1.0,
                        rng.random::<f32>() * 2.0 - 1.0,
                    );
                    let l = v.length();
                    if l > 0.1 && l <= 1.0 {
                        return v / l;
                    }
                };
                let dir = unit();
                let other = unit();
                let k = dir * (tau / self.scale) * (0.75 + 0.75 * rng.random::<f32>());
                // the amplitude direction: `other` with its component along k removed
                let a = (other - dir * other.dot(dir)).normalize_or(dir.any_orthonormal_vector());
                let speed = 0.5 + rng.random::<f32>();
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                Mode {
                    k,
                    amp: a * each,
                    omega: sign * speed * tau / self.period.max(1e-6),
                    phase: tau * rng.random::<f32>(),
                }
            })
            .collect()
    }

    fn apply(&self, grid: &mut GridState, gp: &GridParams, t: f32) {
        let faces = [&mut grid.u[..], &mut grid.v[..], &mut grid.w[..]];
        self.accelerate(faces, (gp.dims, gp.dx, gp.origin), 1, gp.dt, t);
    }

    /// The acceleration over a step `dt` at time `t` on the face arrays u, v, w of a MAC
    /// grid of `dims` cells of side `dx` from `origin` (the grid's, or a sparse window's
    /// far air's: the same field in world space, so the two agree where they meet). With
    /// `sub` > 1 each face takes the mean over the box's faces of side dx / `sub` it
    /// stands for: across it the `sub`² it covers, along its normal a tent of weights
    /// (sub − |q|) / sub² over the planes q fine cells away (full weighting: the tent
    /// reaches a coarse cell either side); 1: the grid's own faces. False where it does
    /// not act then.
    pub fn accelerate(
        &self,
        faces: [&mut [f32]; 3],
        (dims, dx, o): (Dims, f32, Vec3),
        sub: usize,
        dt: f32,
        t: f32,
    ) -> bool {
        if !active(t, self.start, self.end) || self.amplitude == 0.0 {
            return false;
        }
        let modes = self.modes();
        for (axis, face) in faces.into_iter().enumerate() {
            let fd = dims.face(axis);
            let n = [fd.nx, fd.ny, fd.nz];
            // per mode and axis, cos and sin of k_b · p_b at every position along b (faces
            // of `axis` sit on cell boundaries along it, at cell centres across it); the
            // time and phase ride on the x table
            let tables: Vec<[(Vec<f32>, Vec<f32>); 3]> = modes
                .iter()
                .map(|m| {
                    std::array::from_fn(|b| {
                        let shift = if b == axis { 0.0 } else { 0.5 };
                        let extra = if b == 0 { m.omega * t + m.phase } else { 0.0 };
                        (0..n[b])
                            .map(|i| {
                                if sub == 1 {
                                    let x = o[b] + (i as f32 + shift) * dx;
                                    return (m.k[b] * x + extra).sin_cos();
                                }
                                // the mean over the fine faces a coarse face stands
                                // for (the mean of a product of waves along the axes
                                // is the product of their means): across it the `sub`
                                // fine cells it covers, along it a tent reaching a
                                // coarse cell either side of its plane (full weighting)
                                let f = dx / sub as f32;
                                let (mut ss, mut cs) = (0.0f32, 0.0f32);
                                let mut tap = |at: f32, w: f32| {
                                    let (s, c) = (m.k[b] * (o[b] + at * f) + extra).sin_cos();
                                    (ss, cs) = (ss + w * s, cs + w * c);
                                };
                                let r = sub as i64 - 1;
                                if b == axis {
                                    for q in -r..=r {
                                        let w = (sub as i64 - q.abs()) as f32 / (sub * sub) as f32;
                                        tap((i * sub) as f32 + q as f32, w);
                                    }
                                } else {
                                    for q in 0..sub {
                                        tap((i * sub + q) as f32 + 0.5, 1.0 / sub as f32);
                                    }
                                }
                                (ss, cs)
                            })
                            .map(|(s, c)| (c, s))
                            .unzip()
                    })
                })
                .collect();
            let amps: Vec<f32> = modes.iter().map(|m| m.amp[axis] * dt).collect();
            face.par_chunks_mut(fd.nx * fd.ny)
                .enumerate()
                .for_each(|(k, slab)| {
                    for (j, row) in slab.chunks_exact_mut(fd.nx).enumerate() {
                        for (tab, &a) in tables.iter().zip(&amps) {
                            let [(cx, sx), (cy, sy), (cz, sz)] = tab;
                            // cos(α + β + γ) with the y and z parts combined once a row
                            let c_yz = cy[j] * cz[k] - sy[j] * sz[k];
                            let s_yz = sy[j] * cz[k] + cy[j] * sz[k];
                            for ((u, &c), &s) in row.iter_mut().zip(cx).zip(sx) {
                                *u += a * (c * c_yz - s * s_yz);
                            }
                        }
                    }
                });
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Dims;

    fn wind(strength: f32) -> Wind {
        Wind {
            velocity: Vec3::new(2.0, 0.0, -1.0),
            strength,
            gust: 0.0,
            gust_period: 1.0,
            start: 0.0,
            end: -1.0,
        }
    }

    #[test]
    fn still_air_relaxes_toward_the_wind_by_the_exponential_factor() {
        let d = Dims::new(4, 4, 4);
        let gp = GridParams::new(d, 0.1);
        let mut g = GridState::new(d);
        Force::Wind(wind(3.0)).apply(&mut g, &gp, 0.0);
        let k = 1.0 - (-3.0 * gp.dt).exp();
        assert!(g.u.iter().all(|&u| (u - 2.0 * k).abs() < 1e-6));
        assert!(g.v.iter().all(|&v| v == 0.0));
        assert!(g.w.iter().all(|&w| (w + k).abs() < 1e-6));
        // a vertical velocity is not the wind's business
        g.v.iter_mut().for_each(|v| *v = 0.7);
        Force::Wind(wind(3.0)).apply(&mut g, &gp, 0.0);
        assert!(g.v.iter().all(|&v| v == 0.7));
        // many steps converge on the wind and never pass it
        for _ in 0..500 {
            Force::Wind(wind(3.0)).apply(&mut g, &gp, 0.0);
        }
        assert!(g.u.iter().all(|&u| u <= 2.0 && u > 1.999));
    }

    fn turbulence(seed: u64) -> Turbulence {
        Turbulence {
            amplitude: 2.0,
            scale: 0.5,
            period: 1.0,
            modes: 16,
            seed,
            start: 0.0,
            end: -1.0,
        }
    }

    /// Largest |∇·u| · dx and the RMS face speed of a grid.
    fn divergence_and_rms(g: &GridState, d: Dims) -> (f32, f32) {
        let (fu, fv, fw) = (d.face(0), d.face(1), d.face(2));
        let mut max_div = 0.0f32;
        for k in 0..d.nz {
            for j in 0..d.ny {
                for i in 0..d.nx {
                    let div = g.u[fu.idx(i + 1, j, k)] - g.u[fu.idx(i, j, k)]
                        + g.v[fv.idx(i, j + 1, k)]
                        - g.v[fv.idx(i, j, k)]
                        + g.w[fw.idx(i, j, k + 1)]
                        - g.w[fw.idx(i, j, k)];
                    max_div = max_div.max(div.abs());
                }
            }
        }
        let all: Vec<f32> = g.u.iter().chain(&g.v).chain(&g.w).copied().collect();
        let rms = (all.iter().map(|x| x * x).sum::<f32>() / all.len() as f32).sqrt();
        (max_div, rms)
    }

    #[test]
    fn turbulence_is_divergence_free_to_second_order_with_the_asked_strength() {
        // swirls 16 cells across: the MAC divergence of a cosine is off by (k dx)²/24
        let d = Dims::new(32, 32, 32);
        let gp = GridParams::new(d, 1.0 / 32.0);
        let mut g = GridState::new(d);
        Force::Turbulence(turbulence(7)).apply(&mut g, &gp, 0.3);
        let (div, rms) = divergence_and_rms(&g, d);
        // one step adds amplitude·dt in RMS (random modes: within 40 %)
        let want = 2.0 * gp.dt / 3f32.sqrt();
        assert!(
            (rms - want).abs() < 0.4 * want,
            "rms {rms} vs {want} per axis"
        );
        // |∇·u| dx against |u|: a field of independent random faces would give ~2.4
        assert!(div < 0.05 * rms, "divergence {div} vs rms {rms}");
    }

    #[test]
    fn turbulence_depends_on_its_seed_and_time() {
        let d = Dims::new(8, 8, 8);
        let gp = GridParams::new(d, 0.125);
        let run = |seed, t| {
            let mut g = GridState::new(d);
            Force::Turbulence(turbulence(seed)).apply(&mut g, &gp, t);
            g.u
        };
        assert_eq!(run(1, 0.5), run(1, 0.5));
        assert_ne!(run(1, 0.5), run(2, 0.5));
        assert_ne!(run(1, 0.5), run(1, 0.6));
    }

    #[test]
    fn wind_blows_only_while_active_and_gusts_around_its_speed() {
        let d = Dims::new(4, 4, 4);
        let gp = GridParams::new(d, 0.1);
        let mut g = GridState::new(d);
        let mut w = wind(3.0);
        w.start = 1.0;
        w.end = 2.0;
        Force::Wind(w.clone()).apply(&mut g, &gp, 0.5);
        Force::Wind(w.clone()).apply(&mut g, &gp, 2.0);
        assert!(g.u.iter().all(|&u| u == 0.0));
        w.gust = 0.5;
        w.gust_period = 4.0;
        assert!((w.velocity_at(1.0).x - 3.0).abs() < 1e-5); // a quarter period: +50 %
        assert!((w.velocity_at(3.0).x - 1.0).abs() < 1e-5);
    }

    /// A coarse grid's faces (a sparse window's far air) take the mean of the
    /// turbulence over the box's faces each stands for: across it the fine cells it
    /// covers, along it a tent reaching a coarse cell either side (full weighting), found
    /// here from the box's faces themselves, for coarse cells of 2 and 3 box cells. Point
    /// samples (the coarse grid's own faces) miss it by far more at swirls three coarse
    /// cells across.
    #[test]
    fn a_coarse_face_takes_the_turbulence_of_the_fine_faces_it_stands_for() {
        let n = Turbulence {
            scale: 0.12,
            ..turbulence(5)
        };
        let o = Vec3::new(-0.3, 0.1, 0.05);
        for (f, dx) in [(2usize, 0.02f32), (3, 0.04 / 3.0)] {
            let coarse = Dims::new(24, 16, 12);
            let fine = Dims::new(24 * f, 16 * f, 12 * f);
            let faces = |d: Dims| [0, 1, 2].map(|a| vec![0.0f32; d.face(a).len()]);
            let (mut fv, mut cv, mut pv) = (faces(fine), faces(coarse), faces(coarse));
            let push = |v: &mut [Vec<f32>; 3], d: Dims, dx: f32, sub: usize| {
                let [a, b, c] = v;
                assert!(n.accelerate([a, b, c], (d, dx, o), sub, 1.0, 0.3));
            };
            push(&mut fv, fine, dx, 1);
            push(&mut cv, coarse, f as f32 * dx, f);
            push(&mut pv, coarse, f as f32 * dx, 1);
            let (mut worst, mut point, mut largest) = (0.0f32, 0.0f32, 0.0f32);
            let r = f as i64 - 1;
            for a in 0..3 {
                let (fd, cd) = (fine.face(a), coarse.face(a));
                for c in 0..cd.len() {
                    let (i, j, k) = cd.ijk(c);
                    let at = [i * f, j * f, k * f];
                    // interior faces only: the tent reaches f − 1 fine faces either side
                    if (at[a] as i64) < r || at[a] as i64 + r >= [fd.nx, fd.ny, fd.nz][a] as i64 {
                        continue;
                    }
                    let mut mean = 0.0f32;
                    for q in -r..=r {
                        let w = (f as i64 - q.abs()) as f32 / (f * f) as f32;
                        for m in 0..f {
                            for l in 0..f {
                                let mut x = at;
                                x[a] = (at[a] as i64 + q) as usize;
                                x[(a + 1) % 3] += m;
                                x[(a + 2) % 3] += l;
                                mean += w / (f * f) as f32 * fv[a][fd.idx(x[0], x[1], x[2])];
                            }
                        }
                    }
                    worst = worst.max((cv[a][c] - mean).abs());
                    point = point.max((pv[a][c] - mean).abs());
                    largest = largest.max(mean.abs());
                }
            }
            assert!(largest > 0.1, "coarse cells of {f}: not vacuous: {largest}");
            assert!(
                worst < 1e-4 * largest,
                "coarse cells of {f}: {worst} of {largest}"
            );
            assert!(
                point > 0.05 * largest,
                "coarse cells of {f}: point samples {point}"
            );
        }
    }
}
