//! Tone mapping: exposed linear radiance to 8-bit sRGB.

use super::*;

/// Exposed linear radiance → 8-bit sRGB through the Narkowicz ACES filmic curve, which keeps
/// lit smoke from clipping flat white.
pub fn encode(c: Vec3) -> [u8; 3] {
    let t = thresholds();
    // the level is the count of thresholds at or below the curve's value: the same
    // level as `level_of` gives, found in eight comparisons instead of a powf
    let f = |x: f32| {
        let y = aces(x);
        t.partition_point(|&th| th <= y) as u8
    };
    [f(c.x), f(c.y), f(c.z)]
}

/// The ACES curve (Narkowicz's fit) of exposed radiance x, in [0, 1]; a NaN gives 0.
#[inline]
fn aces(x: f32) -> f32 {
    let x = x.max(0.0);
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

/// The 8-bit sRGB level of linear y in [0, 1] (the sRGB transfer function, rounded).
fn level_of(y: f32) -> u8 {
    let s = if y <= 0.003_130_8 {
        12.92 * y
    } else {
        1.055 * y.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// For each level k = 1..=255, the least linear y in [0, 1] that `level_of` takes to k or
/// above, found once by bisection over the f32 bit patterns (which order non-negative
/// floats as their values): `encode` then needs no powf a channel (6·10⁶ of them in a
/// 1080p frame). Written here: a handful of lines, no crate.
fn thresholds() -> &'static [f32; 255] {
    static T: std::sync::OnceLock<[f32; 255]> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        std::array::from_fn(|i| {
            let k = i as u8 + 1;
            // level_of(0) = 0 < k ≤ 255 = level_of(1): the least bits with level ≥ k
            let (mut lo, mut hi) = (0u32, 1.0f32.to_bits());
            while hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                if level_of(f32::from_bits(mid)) >= k {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            f32::from_bits(hi)
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table gives the level the transfer function gives, at every f32 of a dense
    /// sweep of [0, 1] and at each threshold and the floats either side of it (the
    /// function is monotone there, so the count of thresholds below is the level).
    #[test]
    fn the_threshold_table_gives_the_transfer_functions_level() {
        let t = thresholds();
        let by_table = |y: f32| t.partition_point(|&th| th <= y) as u8;
        let one = 1.0f32.to_bits();
        for bits in (0..=one).step_by(997) {
            let y = f32::from_bits(bits);
            assert_eq!(by_table(y), level_of(y), "y = {y:e}");
        }
        for &th in t.iter() {
            for d in -8i32..=8 {
                let y = f32::from_bits((th.to_bits() as i32 + d).clamp(0, one as i32) as u32);
                assert_eq!(by_table(y), level_of(y), "y = {y:e} near {th:e}");
            }
        }
        assert_eq!(encode(Vec3::new(f32::NAN, 0.0, 1e9)), [0, 0, 255]);
    }
}
