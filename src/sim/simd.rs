//! SIMD detection and dispatch: whether the AVX2 kernels run (one cached check), the
//! macro that compiles a portable row loop for AVX2 behind that check, and the AVX2
//! chunk reductions (dot product, sum) that every solver shares. Solver-specific
//! kernels live with their solver (`advect::avx2`, the pressure's row kernels).

/// Whether the AVX2 kernels run: on x86-64 CPUs that have it (every one since 2013–15),
/// unless `GASFX_NO_SIMD` is set (to compare). Checked once. They give the same bits as
/// the portable code, which the tests compare.
pub fn avx2() -> bool {
    static AVX2: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AVX2.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            std::is_x86_feature_detected!("avx2") && std::env::var_os("GASFX_NO_SIMD").is_none()
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// Declares `fn $name(args)` that runs `$body(args)` compiled for AVX2 (8 lanes instead
/// of SSE's 4) where the CPU has it (`avx2`), else the portable build of the same code.
/// The bodies must use IEEE adds, multiplies and divides only (no FMA), so that both
/// builds give the same bits.
macro_rules! avx2_dispatch {
    ($($vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $body:ident;)*) => {$(
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                unsafe fn fast($($arg: $ty),*) {
                    $body($($arg),*)
                }
                if $crate::sim::simd::avx2() {
                    // SAFETY: the CPU has AVX2 (checked by `avx2`).
                    return unsafe { fast($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    )*};
}
pub(crate) use avx2_dispatch;

/// The partial sum of `f(i)` over `lo..hi` as `det_sum` forms it for one chunk: eight
/// running sums (i − lo mod 8) instead of one, so the adds no longer wait on each other;
/// still a fixed order. With a closure this stays scalar code (an AVX2 build of it did
/// not vectorise either); `simd::chunk_dot` and `simd::chunk_total` are its vector forms.
#[inline(always)]
pub fn chunk_sum(lo: usize, hi: usize, f: impl Fn(usize) -> f64) -> f64 {
    let mut acc = [0.0f64; 8];
    let mut i = lo;
    while i + 8 <= hi {
        for (l, a) in acc.iter_mut().enumerate() {
            *a += f(i + l);
        }
        i += 8;
    }
    let mut s = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    for i in i..hi {
        s += f(i);
    }
    s
}

/// Σ aᵢ·bᵢ over one chunk in f64, exactly as `chunk_sum(0, n, |i| a[i] as f64 * b[i] as f64)`
/// forms it (the same eight running sums, the same final adds, so the same bits).
/// `chunk_sum` with a closure stays scalar (the compiler does not turn its eight sums
/// into two vectors of four); this is its dot product written with AVX2 by hand.
pub fn chunk_dot(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len(), "chunk_dot: slices of different lengths");
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        // SAFETY: the CPU has AVX2 (checked by `avx2`); the lengths are equal.
        return unsafe { chunk_avx2::<true>(a, b) };
    }
    chunk_sum(0, a.len(), |i| a[i] as f64 * b[i] as f64)
}

/// Σ aᵢ over one chunk in f64, as `chunk_sum(0, n, |i| a[i] as f64)` forms it (same bits).
pub fn chunk_total(a: &[f32]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        // SAFETY: the CPU has AVX2 (checked by `avx2`); b is a (unread).
        return unsafe { chunk_avx2::<false>(a, a) };
    }
    chunk_sum(0, a.len(), |i| a[i] as f64)
}

/// The eight running sums of `chunk_sum` in two f64 vectors: of aᵢ·bᵢ (`PRODUCT`) or of
/// aᵢ. `b` is as long as `a`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn chunk_avx2<const PRODUCT: bool>(a: &[f32], b: &[f32]) -> f64 {
    use std::arch::x86_64::*;
    let n = a.len();
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let wide = |v: __m256| {
        (
            _mm256_cvtps_pd(_mm256_castps256_ps128(v)),
            _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v)),
        )
    };
    // lanes 0..4 and 4..8 of the eight running sums
    let (mut lo, mut hi) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let mut i = 0;
    while i + 8 <= n {
        // SAFETY: i + 8 <= n for both slices
        let (xl, xh) = wide(unsafe { _mm256_loadu_ps(pa.add(i)) });
        if PRODUCT {
            let (yl, yh) = wide(unsafe { _mm256_loadu_ps(pb.add(i)) });
            lo = _mm256_add_pd(lo, _mm256_mul_pd(xl, yl));
            hi = _mm256_add_pd(hi, _mm256_mul_pd(xh, yh));
        } else {
            lo = _mm256_add_pd(lo, xl);
            hi = _mm256_add_pd(hi, xh);
        }
        i += 8;
    }
    let mut acc = [0.0f64; 8];
    // SAFETY: acc holds 8 f64
    unsafe {
        _mm256_storeu_pd(acc.as_mut_ptr(), lo);
        _mm256_storeu_pd(acc.as_mut_ptr().add(4), hi);
    }
    let mut s = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    for i in i..n {
        s += if PRODUCT {
            a[i] as f64 * b[i] as f64
        } else {
            a[i] as f64
        };
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::field::SUM_CHUNK;

    #[test]
    fn chunk_dot_and_chunk_total_equal_the_portable_chunk_sum_bit_for_bit() {
        // mixed signs and magnitudes; whole chunks and a last one with a partial block
        // of 8, so the vector blocks and the scalar tail are both exercised
        let n = 3 * SUM_CHUNK + 1005;
        let a: Vec<f32> = (0..n).map(|i| ((i as f32) * 0.731).sin() * 3.0).collect();
        let b: Vec<f32> = (0..n)
            .map(|i| ((i as f32) * 0.137).cos() * 1e-3 + 1e-7)
            .collect();
        for (x, y) in a.chunks(SUM_CHUNK).zip(b.chunks(SUM_CHUNK)) {
            let portable = chunk_sum(0, x.len(), |i| x[i] as f64 * y[i] as f64);
            assert_eq!(chunk_dot(x, y).to_bits(), portable.to_bits());
            let total = chunk_sum(0, x.len(), |i| x[i] as f64);
            assert_eq!(chunk_total(x).to_bits(), total.to_bits());
        }
    }
}
