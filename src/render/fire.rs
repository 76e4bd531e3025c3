//! Fire: blackbody colours and the flame's emitted radiance, by Planck's law.

use super::*;

/// Blackbody-like emission at `x` = temperature / emission_temperature: intensity rises as
/// x⁴ (Stefan–Boltzmann), the colour goes dark red → orange → yellow-white. The render
/// node's artistic `emission` of hot smoke; the flame's physical light is [`FlameTable`].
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
/// The temperature at which a unit of flame emits `flame_intensity` (luminance per metre):
/// the render node's unit. Hotter gas is brighter and colder dimmer by Planck's law: 1,500
/// K gives 1/60 of it, 1,200 K 1/3,300, 1,000 K 6·10⁻⁶, 2,500 K 12 times it.
pub const FLAME_REFERENCE_K: f32 = 2000.0;
/// Below this the table holds this temperature's values: a blackbody at 500 K is 10⁻¹⁵
/// of the reference, black to any exposure (the Draper point, where a glow starts, is
/// ~800 K).
pub const FLAME_MIN_K: f32 = 500.0;
/// Entries of the CPU renderer's table, `BB_MAX_K / BB_STEPS` kelvin apart from 0 K.
pub(super) const BB_STEPS: usize = 64;
pub(super) const BB_MAX_K: f32 = 12_000.0;

/// The GPU viewport's table (`assets/viewport.wgsl` declares the same length): 0..12,000
/// K, 250 K apart, which keeps Planck's luminance within 3 % from 800 K up (the
/// renderer's 187.5 K: 1.7 %).
pub const GPU_TABLE_ENTRIES: usize = 49;
pub const GPU_TABLE_STEP_K: f32 = 250.0;

/// Rec. 709 / sRGB luminance of a linear colour.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// CIE 1931 XYZ of a blackbody at `kelvin`: Planck's spectral radiance (W·sr⁻¹·m⁻³)
/// integrated against the CIE 1931 2° observer (the multi-lobe Gaussian fit of Wyman,
/// Sloan and Shirley 2013) over 360–830 nm every 5 nm; Y is the luminance without the
/// 683 lm/W. Written here: no maintained crate gives it, and it is a dozen lines.
pub fn blackbody_xyz(kelvin: f64) -> [f64; 3] {
    const H: f64 = 6.626_070_15e-34;
    const C: f64 = 2.997_924_58e8;
    const K: f64 = 1.380_649e-23;
    let t = kelvin.max(100.0);
    let g = |l: f64, mu: f64, s1: f64, s2: f64| {
        let s = if l < mu { s1 } else { s2 };
        (-0.5 * ((l - mu) / s).powi(2)).exp()
    };
    let (mut x, mut y, mut z) = (0.0f64, 0.0f64, 0.0f64);
    for n in 0..95 {
        let l = 360.0 + 5.0 * n as f64; // nm
        let lm = l * 1e-9;
        let b = 2.0 * H * C * C / (lm.powi(5) * ((H * C / (lm * K * t)).exp_m1())) * 5e-9;
        x += b
            * (1.056 * g(l, 599.8, 37.9, 31.0) + 0.362 * g(l, 442.0, 16.0, 26.7)
                - 0.065 * g(l, 501.1, 20.4, 26.2));
        y += b * (0.821 * g(l, 568.8, 46.9, 40.5) + 0.286 * g(l, 530.9, 16.3, 31.1));
        z += b * (1.217 * g(l, 437.0, 11.8, 36.0) + 0.681 * g(l, 459.0, 26.0, 13.8));
    }
    [x, y, z]
}

/// The colour of a blackbody at `kelvin` in linear sRGB (XYZ to linear sRGB, D65,
/// negatives clipped), scaled to a luminance of 1: its chromaticity alone.
pub fn blackbody_rgb(kelvin: f32) -> Vec3 {
    let [x, y, z] = blackbody_xyz(kelvin as f64);
    let rgb = Vec3::new(
        (3.2406 * x - 1.5372 * y - 0.4986 * z) as f32,
        (-0.9689 * x + 1.8758 * y + 0.0415 * z) as f32,
        (0.0557 * x - 0.2040 * y + 1.0570 * z) as f32,
    )
    .max(Vec3::ZERO);
    let l = luminance(rgb);
    if l > 0.0 && l.is_finite() {
        rgb / l
    } else {
        Vec3::X / luminance(Vec3::X)
    }
}

/// A blackbody's luminance relative to one at [`FLAME_REFERENCE_K`] (Planck's law).
pub fn blackbody_relative_luminance(kelvin: f32) -> f64 {
    blackbody_xyz(kelvin as f64)[1] / blackbody_xyz(FLAME_REFERENCE_K as f64)[1]
}

/// The flame's light per unit of flame and of `flame_intensity` over temperature: a table
/// of blackbody chromaticities (luminance 1) and of the natural log of the luminance
/// relative to [`FLAME_REFERENCE_K`], `step_k` apart from 0 K (entries below
/// [`FLAME_MIN_K`] hold its values). Looked up with the chromaticity linear in T and the
/// log luminance linear in 1/T, where Wien's law makes it a straight line, so a coarse
/// table keeps Planck's ratios. The GPU viewport is given the same table (`.w` the log
/// luminance) and `assets/viewport.wgsl`'s `flame_light` does the same arithmetic as
/// [`FlameTable::at`].
#[derive(Debug, Clone)]
pub struct FlameTable {
    pub chroma: Vec<Vec3>,
    pub ln_luminance: Vec<f32>,
    pub step_k: f32,
    /// Per entry, 1 / its temperature; per interval, 1 / (1/t₁ − 1/t₀) (0 where the two
    /// are one temperature, below FLAME_MIN_K): `at`'s weight with one division, not four.
    inv_k: Vec<f32>,
    inv_span: Vec<f32>,
    inv_step: f32,
}

impl FlameTable {
    pub fn new(entries: usize, step_k: f32) -> Self {
        let entries = entries.max(2);
        let ln_ref = blackbody_xyz(FLAME_REFERENCE_K as f64)[1].ln();
        let kelvin = |n: usize| (n as f32 * step_k).max(FLAME_MIN_K);
        let inv_k: Vec<f32> = (0..entries).map(|n| 1.0 / kelvin(n)).collect();
        let inv_span = inv_k
            .windows(2)
            .zip(0..)
            .map(|(w, n)| {
                if kelvin(n + 1) > kelvin(n) {
                    1.0 / (w[1] - w[0])
                } else {
                    0.0
                }
            })
            .collect();
        Self {
            chroma: (0..entries).map(|n| blackbody_rgb(kelvin(n))).collect(),
            ln_luminance: (0..entries)
                .map(|n| (blackbody_xyz(kelvin(n) as f64)[1].ln() - ln_ref) as f32)
                .collect(),
            step_k,
            inv_k,
            inv_span,
            inv_step: 1.0 / step_k,
        }
    }

    /// Relative radiance (linear RGB) of gas at `kelvin` (absolute): chromaticity times
    /// the luminance relative to the reference temperature; clamped to the table.
    #[inline]
    pub fn at(&self, kelvin: f32) -> Vec3 {
        let last = self.chroma.len() - 1;
        let k = kelvin.clamp(FLAME_MIN_K, last as f32 * self.step_k);
        let x = k * self.inv_step;
        let i = (x as usize).min(last - 1);
        let c = self.chroma[i].lerp(self.chroma[i + 1], x - i as f32);
        // linear in 1/T between the entries (where Wien's law makes ln Y linear)
        let w = (1.0 / k - self.inv_k[i]) * self.inv_span[i];
        let ln_y = self.ln_luminance[i] + (self.ln_luminance[i + 1] - self.ln_luminance[i]) * w;
        c * ln_y.exp()
    }
}

/// The flame's emission for the CPU renderer: the table times the render node's scale.
pub(super) struct FlameColour {
    pub(super) table: FlameTable,
    pub(super) scale: f32,
}

impl FlameColour {
    pub(super) fn new(p: &RenderParams) -> Self {
        Self {
            table: FlameTable::new(BB_STEPS + 1, BB_MAX_K / BB_STEPS as f32),
            scale: p.flame_scale(),
        }
    }
    /// Emitted radiance per metre of `flame` at `temperature` above ambient: Planck's
    /// law, `flame × flame_intensity × 2^flame_exposure` in luminance at 2,000 K.
    #[inline]
    pub(super) fn at(&self, flame: f32, temperature: f32) -> Vec3 {
        if flame <= 0.0 {
            return Vec3::ZERO;
        }
        self.table.at(AMBIENT_K + temperature) * (flame * self.scale)
    }
}
