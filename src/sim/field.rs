//! Grid dimensions, index arithmetic and small deterministic reductions over fields.

pub use super::simd::chunk_sum;
use super::simd::{chunk_dot, chunk_total};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Cells along a tile's edge: the unit the sparse window (`sim::window`) and the
/// activity count (`sim::tiles`) measure in.
pub const TILE: usize = 8;

/// Number of cells along x, y, z. Arrays are stored x-fastest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dims {
    pub nx: usize,
    pub ny: usize,
    pub nz: usize,
}

impl Dims {
    pub const fn new(nx: usize, ny: usize, nz: usize) -> Self {
        Self { nx, ny, nz }
    }
    pub const fn len(&self) -> usize {
        self.nx * self.ny * self.nz
    }
    pub const fn is_empty(&self) -> bool {
        self.len() == 0
    }
    #[inline(always)]
    pub const fn idx(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.nx * (j + self.ny * k)
    }
    /// (i, j, k) of a linear index.
    #[inline(always)]
    pub const fn ijk(&self, c: usize) -> (usize, usize, usize) {
        let i = c % self.nx;
        let j = (c / self.nx) % self.ny;
        let k = c / (self.nx * self.ny);
        (i, j, k)
    }
    /// Dimensions of the staggered array for velocity component `axis` (one more sample
    /// along that axis).
    pub const fn face(&self, axis: usize) -> Dims {
        match axis {
            0 => Dims::new(self.nx + 1, self.ny, self.nz),
            1 => Dims::new(self.nx, self.ny + 1, self.nz),
            _ => Dims::new(self.nx, self.ny, self.nz + 1),
        }
    }
    pub const fn axis_len(&self, axis: usize) -> usize {
        match axis {
            0 => self.nx,
            1 => self.ny,
            _ => self.nz,
        }
    }
    /// Length of one x-row times y: the size of a z-slab, the unit of parallel work.
    pub const fn slab(&self) -> usize {
        self.nx * self.ny
    }

    /// The face neighbours of cell c (None beyond the grid), in the order −x, +x, −y,
    /// +y, −z, +z (the pressure stencil's, `nb_sum_by`).
    #[inline]
    pub fn neighbours(&self, c: usize) -> [Option<usize>; 6] {
        let (i, j, k) = self.ijk(c);
        [
            (i > 0).then(|| c - 1),
            (i + 1 < self.nx).then(|| c + 1),
            (j > 0).then(|| c - self.nx),
            (j + 1 < self.ny).then(|| c + self.nx),
            (k > 0).then(|| c - self.slab()),
            (k + 1 < self.nz).then(|| c + self.slab()),
        ]
    }
}

/// A raw pointer to an array (of f32 unless said) shared by the tasks of a parallel pass that each write
/// disjoint elements (the callers state, at each use, why no two tasks touch the same
/// element and nothing reads what another task writes).
pub(crate) struct SharedMut<T = f32>(pub(crate) *mut T);
impl<T> SharedMut<T> {
    /// Pointer to element `n` (a method, so closures capture the whole Sync wrapper).
    ///
    /// # Safety
    /// `n` must lie inside the array.
    #[inline(always)]
    pub(crate) unsafe fn at(self, n: usize) -> *mut T {
        unsafe { self.0.add(n) }
    }
}
// by hand: derive would ask T: Clone / Copy, and the wrapper copies only the pointer
impl<T> Clone for SharedMut<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SharedMut<T> {}
unsafe impl<T: Send> Send for SharedMut<T> {}
unsafe impl<T: Send + Sync> Sync for SharedMut<T> {}

/// `f` on a pool of `threads` threads (the tests' check that results do not depend on
/// the thread count).
#[cfg(test)]
pub(crate) fn on_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Sum of `f(index)` over `0..n` in f64, independent of the thread count: fixed-size
/// chunks are summed in parallel and the chunk sums are added in order.
pub fn det_sum<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync,
{
    let chunks = n.div_ceil(SUM_CHUNK);
    let partial: Vec<f64> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let lo = c * SUM_CHUNK;
            chunk_sum(lo, (lo + SUM_CHUNK).min(n), &f)
        })
        .collect();
    partial.iter().sum()
}

/// The chunk length of `det_sum`: a pass that computes its own chunk partials with
/// `chunk_sum` (or `chunk_dot`) over these chunks, and adds them in order, gets `det_sum`'s bits.
pub const SUM_CHUNK: usize = 4096;

/// Per cell of `on`'s lattice: 0 where on, else the Chebyshev distance (max over the axes
/// of |Δ|) to the nearest cell that is on, saturated at `far` (`far` everywhere when none
/// is; each line's pass looks `far` cells each way). Separable: the distance along x,
/// then the least over y of max(|Δy|, that), then over z (a max with a constant commutes
/// with the min). The renderer's empty-space skips and the grid's gas budget around
/// moving solids use it. Written here: no crate does this small transform on our lattice.
pub fn chebyshev_distance(on: &[bool], d: Dims, far: u8) -> Vec<u8> {
    let mut dist: Vec<u8> = on.iter().map(|&o| if o { 0 } else { far }).collect();
    let dims = [d.nx, d.ny, d.nz];
    let stride = [1, d.nx, d.slab()];
    let reach = far as usize;
    for axis in 0..3 {
        let n = dims[axis];
        let s = stride[axis];
        let mut line = vec![far; n];
        // every line along `axis`: its first cell's index over the other two axes
        let starts: Vec<usize> = (0..d.len())
            .filter(|&c| [c % d.nx, (c / d.nx) % d.ny, c / d.slab()][axis] == 0)
            .collect();
        for c0 in starts {
            for (i, l) in line.iter_mut().enumerate() {
                *l = dist[c0 + i * s];
            }
            for i in 0..n {
                // (a cell further than `far` along the line cannot be nearer than `far`)
                let near = i.saturating_sub(reach)..(i + reach + 1).min(n);
                let best = near
                    .map(|j| (i.abs_diff(j).min(reach) as u8).max(line[j]))
                    .min()
                    .unwrap_or(far);
                dist[c0 + i * s] = best.min(far);
            }
        }
    }
    dist
}

/// `det_sum(n, |i| a[i] as f64 * b[i] as f64)` with `chunk_dot` per chunk (same bits).
pub fn det_dot(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len(), "det_dot: slices of different lengths");
    let partial: Vec<f64> = a
        .par_chunks(SUM_CHUNK)
        .zip(b.par_chunks(SUM_CHUNK))
        .map(|(x, y)| chunk_dot(x, y))
        .collect();
    partial.iter().sum()
}

/// `det_sum(n, |i| a[i] as f64)` with `chunk_total` per chunk (same bits).
pub fn det_total(a: &[f32]) -> f64 {
    let partial: Vec<f64> = a.par_chunks(SUM_CHUNK).map(chunk_total).collect();
    partial.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn idx_and_ijk_are_inverse() {
        let d = Dims::new(5, 3, 4);
        for c in 0..d.len() {
            let (i, j, k) = d.ijk(c);
            assert_eq!(d.idx(i, j, k), c);
        }
    }

    #[test]
    fn det_sum_is_the_same_for_every_thread_count_and_accurate() {
        let f = |i: usize| ((i as f64) * 0.37).sin() * 1e-3 + 2e-3;
        let n = 100_003; // chunks and lanes with remainders
        let exact: f64 = {
            // Kahan-compensated serial sum as the reference
            let (mut s, mut comp) = (0.0f64, 0.0f64);
            for i in 0..n {
                let y = f(i) - comp;
                let t = s + y;
                comp = (t - s) - y;
                s = t;
            }
            s
        };
        let sums: Vec<f64> = [1, 2, 3]
            .iter()
            .map(|&threads| on_threads(threads, || det_sum(n, f)))
            .collect();
        assert!(
            sums.iter().all(|s| s.to_bits() == sums[0].to_bits()),
            "{sums:?}"
        );
        assert!(
            ((sums[0] - exact) / exact).abs() < 1e-13,
            "{} vs {exact}",
            sums[0]
        );
    }

    #[test]
    fn det_dot_and_det_total_equal_det_sum_bit_for_bit() {
        // values of mixed sign and magnitude, a length with a partial chunk and a
        // partial block of 8, so every path (blocks, tail, chunk order) is exercised
        let n = 3 * SUM_CHUNK + 1005;
        let a: Vec<f32> = (0..n).map(|i| ((i as f32) * 0.731).sin() * 3.0).collect();
        let b: Vec<f32> = (0..n)
            .map(|i| ((i as f32) * 0.137).cos() * 1e-3 + 1e-7)
            .collect();
        let want = det_sum(n, |i| a[i] as f64 * b[i] as f64);
        for threads in [1, 3] {
            let got = on_threads(threads, || det_dot(&a, &b));
            assert_eq!(got.to_bits(), want.to_bits(), "{got} vs {want}");
        }
        let sq = det_sum(n, |i| (a[i] as f64).powi(2));
        assert_eq!(det_dot(&a, &a).to_bits(), sq.to_bits());
        let total = det_sum(n, |i| a[i] as f64);
        assert_eq!(det_total(&a).to_bits(), total.to_bits());
    }

    #[test]
    fn chebyshev_distances_equal_brute_force_up_to_their_cap() {
        let d = Dims::new(13, 9, 11);
        let seeds = [[2usize, 3, 4], [10, 1, 9], [6, 8, 0]];
        let mut on = vec![false; d.len()];
        for s in &seeds {
            on[d.idx(s[0], s[1], s[2])] = true;
        }
        let dist = chebyshev_distance(&on, d, 4);
        for (c, &got) in dist.iter().enumerate() {
            let (i, j, k) = d.ijk(c);
            let brute = seeds
                .iter()
                .map(|s| {
                    (i as i64 - s[0] as i64)
                        .abs()
                        .max((j as i64 - s[1] as i64).abs())
                        .max((k as i64 - s[2] as i64).abs())
                })
                .min()
                .unwrap();
            assert_eq!(got as i64, brute.min(4), "cell {:?}", (i, j, k));
        }
    }
}
