//! Grid dimensions, index arithmetic and small deterministic reductions over fields.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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
}

/// Sum of `f(index)` over `0..n` in f64, independent of the thread count: fixed-size
/// chunks are summed in parallel and the chunk sums are added in order.
pub fn det_sum<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync,
{
    const CHUNK: usize = 4096;
    let chunks = n.div_ceil(CHUNK);
    let partial: Vec<f64> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let lo = c * CHUNK;
            let hi = (lo + CHUNK).min(n);
            let mut s = 0.0f64;
            for i in lo..hi {
                s += f(i);
            }
            s
        })
        .collect();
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
    fn det_sum_matches_serial_sum_for_every_thread_count() {
        let f = |i: usize| ((i as f64) * 0.37).sin() * 1e-3;
        let serial: f64 = (0..100_000)
            .map(f)
            .collect::<Vec<_>>()
            .chunks(4096)
            .map(|c| c.iter().sum::<f64>())
            .sum();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let s = pool.install(|| det_sum(100_000, f));
            assert_eq!(s.to_bits(), serial.to_bits());
        }
    }
}
