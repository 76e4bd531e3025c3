//! Fire: blackbody colours and the flame's emitted radiance.

use super::*;

/// Blackbody-like emission at `x` = temperature / emission_temperature: intensity rises as
/// x⁴ (Stefan–Boltzmann), the colour goes dark red → orange → yellow-white.
pub(super) fn blackbody(x: f32) -> Vec3 {
    let x = x.clamp(0.0, 1.5);
    let s = |a: f32, b: f32| {
        let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    Vec3::new(1.0, 0.05 + 0.8 * s(0.2, 1.0), 0.75 * s(0.6, 1.3)) * (x * x * x * x)
}

/// Ambient temperature the grid's "kelvin above ambient" are added to.
pub const AMBIENT_K: f32 = 300.0;
/// Entries of the blackbody colour table, 500 K apart from 0 K… (see `blackbody_rgb`).
pub(super) const BB_STEPS: usize = 64;
pub(super) const BB_MAX_K: f32 = 12_000.0;

/// The colour of a blackbody at `kelvin`, in linear sRGB with its largest component 1:
/// Planck's law integrated against the CIE 1931 observer (the multi-lobe Gaussian fit of
/// Wyman, Sloan and Shirley 2013), XYZ to linear sRGB (D65), negatives clipped. Written
/// here: no maintained crate gives it, and it is a dozen lines.
pub fn blackbody_rgb(kelvin: f32) -> Vec3 {
    let t = kelvin.max(100.0) as f64;
    let g = |l: f64, mu: f64, s1: f64, s2: f64| {
        let s = if l < mu { s1 } else { s2 };
        (-0.5 * ((l - mu) / s).powi(2)).exp()
    };
    let (mut x, mut y, mut z) = (0.0f64, 0.0f64, 0.0f64);
    for n in 0..95 {
        let l = 360.0 + 5.0 * n as f64; // nm
        let lm = l * 1e-9;
        // Planck (constant factors drop out in the normalisation)
        let b = 1.0 / (lm.powi(5) * ((1.438_776_9e-2 / (lm * t)).exp() - 1.0));
        x += b
            * (1.056 * g(l, 599.8, 37.9, 31.0) + 0.362 * g(l, 442.0, 16.0, 26.7)
                - 0.065 * g(l, 501.1, 20.4, 26.2));
        y += b * (0.821 * g(l, 568.8, 46.9, 40.5) + 0.286 * g(l, 530.9, 16.3, 31.1));
        z += b * (1.217 * g(l, 437.0, 11.8, 36.0) + 0.681 * g(l, 459.0, 26.0, 13.8));
    }
    let rgb = Vec3::new(
        (3.2406 * x - 1.5372 * y - 0.4986 * z) as f32,
        (-0.9689 * x + 1.8758 * y + 0.0415 * z) as f32,
        (0.0557 * x - 0.2040 * y + 1.0570 * z) as f32,
    )
    .max(Vec3::ZERO);
    let m = rgb.max_element();
    if m > 0.0 && m.is_finite() {
        rgb / m
    } else {
        Vec3::X
    }
}

/// Blackbody colours for the flame, a table over 0..BB_MAX_K kelvin.
pub(super) struct FlameColour {
    pub(super) table: Vec<Vec3>,
    pub(super) scale: f32,
}

impl FlameColour {
    pub(super) fn new(p: &RenderParams) -> Self {
        let table = (0..=BB_STEPS)
            .map(|n| blackbody_rgb((n as f32 * BB_MAX_K / BB_STEPS as f32).max(500.0)))
            .collect();
        Self {
            table,
            scale: p.flame_intensity.max(0.0) * 2f32.powf(p.flame_exposure),
        }
    }
    /// Emitted radiance per metre of `flame` at `temperature` above ambient.
    #[inline]
    pub(super) fn at(&self, flame: f32, temperature: f32) -> Vec3 {
        if flame <= 0.0 {
            return Vec3::ZERO;
        }
        let k = (AMBIENT_K + temperature).clamp(0.0, BB_MAX_K);
        let x = k / BB_MAX_K * BB_STEPS as f32;
        let i = (x as usize).min(BB_STEPS - 1);
        let c = self.table[i].lerp(self.table[i + 1], x - i as f32);
        c * (flame * self.scale)
    }
}
