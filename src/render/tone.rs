//! Tone mapping: exposed linear radiance to 8-bit sRGB.

use super::*;

/// Exposed linear radiance → 8-bit sRGB through the Narkowicz ACES filmic curve, which keeps
/// lit smoke from clipping flat white.
pub fn encode(c: Vec3) -> [u8; 3] {
    let f = |x: f32| {
        let x = x.max(0.0);
        let y = ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0);
        let s = if y <= 0.003_130_8 {
            12.92 * y
        } else {
            1.055 * y.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0 + 0.5) as u8
    };
    [f(c.x), f(c.y), f(c.z)]
}
