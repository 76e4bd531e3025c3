//! Tone mapping: exposed linear radiance to 8-bit sRGB.

use super::*;

/// Exposed linear radiance → 8-bit sRGB through the Narkowicz ACES filmic curve, which keeps
/// lit smoke from clipping flat white.
pub fn encode(c: Vec3) -> [u8; 3] {
    let f = |x: f32| level(aces(x));
    [f(c.x), f(c.y), f(c.z)]
}

/// Bins of √y in [0, 1] that `level` starts its count from.
const BINS: usize = 1024;

/// The 8-bit sRGB level of linear y in [0, 1]: the count of thresholds at or below y,
/// the same level as `level_of` gives without its powf. It starts from a lower bound of
/// the count at the start of y's bin of √y (where the levels lie about evenly, half a
/// level a bin at most) and steps up past the thresholds at or below y (one or two).
#[inline]
fn level(y: f32) -> u8 {
    let (t, start) = tables();
    let b = ((y.sqrt() * BINS as f32) as usize).min(BINS - 1);
    let mut k = start[b] as usize;
    while k < t.len() && t[k] <= y {
        k += 1;
    }
    k as u8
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
///
/// With them, per bin b of √y, a lower bound of the count of thresholds at or below any y
/// the bin takes: the count at (b / BINS)², less one for the rounding of √y.
#[allow(clippy::type_complexity)]
fn tables() -> &'static ([f32; 255], [u8; BINS]) {
    static T: std::sync::OnceLock<([f32; 255], [u8; BINS])> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let t: [f32; 255] = std::array::from_fn(|i| {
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
        });
        let start = std::array::from_fn(|b| {
            let lo = (b as f32 / BINS as f32).powi(2);
            t.partition_point(|&th| th <= lo).saturating_sub(1) as u8
        });
        (t, start)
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
        let t = &tables().0;
        let by_table = |y: f32| t.partition_point(|&th| th <= y) as u8;
        let one = 1.0f32.to_bits();
        for bits in (0..=one).step_by(997) {
            let y = f32::from_bits(bits);
            assert_eq!(by_table(y), level_of(y), "y = {y:e}");
            assert_eq!(level(y), level_of(y), "y = {y:e}");
        }
        for &th in t.iter() {
            for d in -8i32..=8 {
                let y = f32::from_bits((th.to_bits() as i32 + d).clamp(0, one as i32) as u32);
                assert_eq!(by_table(y), level_of(y), "y = {y:e} near {th:e}");
                assert_eq!(level(y), level_of(y), "y = {y:e} near {th:e}");
            }
        }
        // and at the bins' edges, where √y rounds
        for b in 0..=BINS {
            let lo = (b as f32 / BINS as f32).powi(2);
            for d in -4i32..=4 {
                let y = f32::from_bits((lo.to_bits() as i32 + d).clamp(0, one as i32) as u32);
                assert_eq!(level(y), level_of(y), "y = {y:e} at bin {b}");
            }
        }
        assert_eq!(encode(Vec3::new(f32::NAN, 0.0, 1e9)), [0, 0, 255]);
    }
}
