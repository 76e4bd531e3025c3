//! The preconditioned conjugate gradients: the iteration on the finest level, with the
//! multigrid V-cycle of `mg` as its preconditioner and every dot product in f64 over
//! fixed chunks (the same bits for any thread count).

use super::system::residual_dot;
use super::{PoissonSolver, remove_mean};
use crate::sim::field::{SUM_CHUNK, det_dot};
use crate::sim::simd::chunk_dot;
use rayon::prelude::*;

impl PoissonSolver {
    /// Preconditioned CG from the residual in `self.r`; returns the iterations used.
    pub(super) fn cg(
        &mut self,
        p: &mut [f32],
        bnorm: f64,
        tolerance: f64,
        max_iterations: usize,
    ) -> usize {
        let d = self.levels[0].dims;
        let mut it = 0;
        let mut rz = self.precondition();
        self.s.copy_from_slice(&self.z);
        while it < max_iterations {
            it += 1;
            let lv0 = &self.levels[0];
            let sq = residual_dot(
                d,
                &lv0.diag,
                &lv0.fluid,
                &lv0.spans,
                &self.s,
                None,
                &mut self.q,
                Some(&self.s),
                &mut self.dots,
            );
            if sq <= 0.0 {
                break;
            }
            let alpha = (rz / sq) as f32;
            let (s, q) = (&self.s, &self.q);
            // p += αs, r −= αq and ‖r‖² in one pass, over det_sum's chunks (same bits)
            let partial: Vec<f64> = p
                .par_chunks_mut(SUM_CHUNK)
                .zip(self.r.par_chunks_mut(SUM_CHUNK))
                .enumerate()
                .map(|(c, (pc, rc))| {
                    let lo = c * SUM_CHUNK;
                    let (sc, qc) = (&s[lo..lo + pc.len()], &q[lo..lo + pc.len()]);
                    for (((pv, rv), &sv), &qv) in pc.iter_mut().zip(rc.iter_mut()).zip(sc).zip(qc) {
                        *pv += alpha * sv;
                        *rv -= alpha * qv;
                    }
                    chunk_dot(rc, rc)
                })
                .collect();
            let rnorm = partial.iter().sum::<f64>().sqrt();
            if rnorm / bnorm <= tolerance {
                break;
            }
            let rz_new = self.precondition();
            let beta = (rz_new / rz) as f32;
            rz = rz_new;
            let z = &self.z;
            self.s
                .par_iter_mut()
                .zip(z.par_iter())
                .with_min_len(4096)
                .for_each(|(sv, &zv)| *sv = zv + beta * *sv);
        }
        it
    }

    /// z = M⁻¹ r; returns r·z (`det_dot(r, z)`'s bits).
    fn precondition(&mut self) -> f64 {
        // the V-cycle reads the finest level's b and leaves its result in x: lend it r
        // as b and z as x (the V-cycle clears x first), so the finest level owns no b
        // or x of its own (8 bytes a cell less)
        std::mem::swap(&mut self.levels[0].b, &mut self.r);
        std::mem::swap(&mut self.levels[0].x, &mut self.z);
        // and q (A s, dead until the next iteration forms it again) as its residual
        std::mem::swap(&mut self.levels[0].r, &mut self.q);
        // r·z summed by the V-cycle's last pass as it leaves each slab, where it can
        // (z is final there: a closed box still removes z's mean afterwards)
        let mut dots = std::mem::take(&mut self.dots);
        let fused = !dots.is_empty() && !self.all_closed();
        self.vcycle(0, fused.then_some(&mut dots[..]));
        std::mem::swap(&mut self.levels[0].b, &mut self.r);
        std::mem::swap(&mut self.levels[0].x, &mut self.z);
        std::mem::swap(&mut self.levels[0].r, &mut self.q);
        if self.all_closed() {
            let fluid = std::mem::take(&mut self.levels[0].fluid);
            remove_mean(&mut self.z, &fluid);
            self.levels[0].fluid = fluid;
        }
        let rz = if fused {
            dots.iter().sum()
        } else {
            det_dot(&self.r, &self.z)
        };
        self.dots = dots;
        rz
    }
}
