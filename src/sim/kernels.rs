//! SPH smoothing kernels of Müller, Charypar and Gross 2003 ("Particle-based fluid
//! simulation for interactive applications"), and the Gaussian transfer weight of Gao et
//! al. 2009 eq 11. All take the support radius `h` explicitly because gasfx particles
//! carry their own radius (eq 6).

use glam::Vec3;
use std::f32::consts::PI;

/// poly6, used for density: `315/(64 π h⁹) (h² − r²)³`, computed as
/// `315/(64 π h³) (1 − r²/h²)³`: the same value, but no power of h above the third, so it
/// stays finite over every radius the SPH node accepts (h⁹ underflows f32 below
/// h ≈ 6·10⁻⁵ m). Likewise below: every kernel divides by at most h⁵.
#[inline]
pub fn poly6(r2: f32, h: f32) -> f32 {
    let h2 = h * h;
    if r2 >= h2 {
        return 0.0;
    }
    let q = 1.0 - r2 / h2;
    315.0 / (64.0 * PI * h2 * h) * q * q * q
}

/// spiky kernel value `15/(π h⁶) (h − r)³` (only its gradient is used by the solver).
#[inline]
pub fn spiky(r: f32, h: f32) -> f32 {
    if r >= h {
        return 0.0;
    }
    let q = 1.0 - r / h;
    15.0 / (PI * h * h * h) * q * q * q
}

/// Gradient of spiky with respect to `x` where `r = |x|`: `−45/(π h⁶) (h − r)² x/r`.
/// With `x = x_i − x_j` it points from particle i toward j.
#[inline]
pub fn spiky_grad(x: Vec3, r: f32, h: f32) -> Vec3 {
    if r >= h || r <= 1e-12 {
        return Vec3::ZERO;
    }
    let q = 1.0 - r / h;
    x * (-45.0 / (PI * h * h * h * h) * q * q / r)
}

/// Viscosity kernel value `15/(2π h³) (−r³/(2h³) + r²/h² + h/(2r) − 1)`.
#[inline]
pub fn viscosity(r: f32, h: f32) -> f32 {
    if r >= h || r <= 0.0 {
        return 0.0;
    }
    15.0 / (2.0 * PI * h * h * h)
        * (-r * r * r / (2.0 * h * h * h) + r * r / (h * h) + h / (2.0 * r) - 1.0)
}

/// Laplacian of the viscosity kernel: `45/(π h⁶) (h − r)`.
#[inline]
pub fn viscosity_laplacian(r: f32, h: f32) -> f32 {
    if r >= h {
        return 0.0;
    }
    45.0 / (PI * h * h * h * h * h) * (1.0 - r / h)
}

/// Gaussian transfer weight of eq 11, unnormalised: `exp(−d²/(2σ²))` with σ = r_t/3 (the
/// paper does not give σ; at d = r_t the weight has fallen to 1 %) and zero beyond r_t.
#[inline]
pub fn transfer_gaussian(d2: f32, rt: f32) -> f32 {
    if d2 > rt * rt {
        return 0.0;
    }
    (-4.5 * d2 / (rt * rt)).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ W dV over a ball of radius h by a midpoint rule on a fine lattice.
    fn integrate(h: f32, w: impl Fn(f32) -> f32) -> f64 {
        let n = 120;
        let step = 2.0 * h / n as f32;
        let mut s = 0.0f64;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let p = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * step
                        - Vec3::splat(h);
                    s += w(p.length()) as f64;
                }
            }
        }
        s * (step as f64).powi(3)
    }

    #[test]
    fn kernels_are_normalised() {
        // 2.5e-7 m: the smallest radius the SPH node allows (r_0 = 1e-5, k_r = 0.1, the
        // r_0/4 floor), where h⁹ and h⁶ underflow f32
        for h in [2.5e-7f32, 0.015, 1.0] {
            let p = integrate(h, |r| poly6(r * r, h));
            let s = integrate(h, |r| spiky(r, h));
            let v = integrate(h, |r| viscosity(r, h));
            assert!((p - 1.0).abs() < 2e-3, "poly6 integral {p}");
            assert!((s - 1.0).abs() < 2e-3, "spiky integral {s}");
            // the viscosity kernel has an integrable 1/r singularity: a coarser tolerance
            assert!((v - 1.0).abs() < 2e-2, "viscosity integral {v}");
        }
    }

    #[test]
    fn kernels_have_compact_support() {
        let h = 0.02;
        for r in [h, 1.0001 * h, 2.0 * h] {
            assert_eq!(poly6(r * r, h), 0.0);
            assert_eq!(spiky(r, h), 0.0);
            assert_eq!(spiky_grad(Vec3::X * r, r, h), Vec3::ZERO);
            assert_eq!(viscosity(r, h), 0.0);
            assert_eq!(viscosity_laplacian(r, h), 0.0);
        }
        assert!(poly6(0.99 * h * 0.99 * h, h) > 0.0);
    }

    #[test]
    fn spiky_gradient_matches_finite_differences() {
        let h = 1.0f32;
        let x = Vec3::new(0.3, -0.2, 0.25);
        let e = 1e-3f32;
        let fd = Vec3::new(
            spiky((x + Vec3::X * e).length(), h) - spiky((x - Vec3::X * e).length(), h),
            spiky((x + Vec3::Y * e).length(), h) - spiky((x - Vec3::Y * e).length(), h),
            spiky((x + Vec3::Z * e).length(), h) - spiky((x - Vec3::Z * e).length(), h),
        ) / (2.0 * e);
        let g = spiky_grad(x, x.length(), h);
        assert!((g - fd).length() < 1e-3 * g.length(), "{g} vs {fd}");
    }

    #[test]
    fn viscosity_laplacian_matches_finite_differences() {
        let h = 1.0f64;
        let w = |p: [f64; 3]| {
            viscosity(
                ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()) as f32,
                h as f32,
            ) as f64
        };
        for r in [0.3f64, 0.5, 0.8] {
            let p = [r * 0.6, r * 0.8, 0.0];
            let e = 1e-2;
            let mut lap = 0.0;
            for a in 0..3 {
                let mut lo = p;
                let mut hi = p;
                lo[a] -= e;
                hi[a] += e;
                lap += (w(hi) - 2.0 * w(p) + w(lo)) / (e * e);
            }
            let exact = viscosity_laplacian(r as f32, h as f32) as f64;
            assert!(
                (lap - exact).abs() < 2e-2 * exact,
                "r={r}: {lap} vs {exact}"
            );
        }
    }

    #[test]
    fn gaussian_weight_is_one_at_centre_and_cut_at_rt() {
        assert_eq!(transfer_gaussian(0.0, 0.01), 1.0);
        assert_eq!(transfer_gaussian(0.0101 * 0.0101, 0.01), 0.0);
        assert!(transfer_gaussian(0.005 * 0.005, 0.01) < 1.0);
    }
}
