//! Pressure Poisson solve: matrix-free conjugate gradients preconditioned by one
//! geometric multigrid V-cycle (McAdams, Sifakis and Teran 2010 style), on the cell grid
//! with solid cells (Neumann) and open (p = 0) or closed domain sides.
//!
//! The operator is the unscaled 7-point `-Δ`: `(A p)_c = d_c p_c − Σ_fluid-nb p_nb`, where
//! `d_c` counts the neighbours that are fluid or an open domain side. Values in non-fluid
//! cells are kept at zero so the stencil needs no branches on cell type.

use super::field::{Dims, det_sum};
use rayon::prelude::*;

/// Side flags: `open[2*axis + (0 for −, 1 for +)]`.
pub type Sides = [bool; 6];

/// One multigrid level: its cells, which are fluid, and the stencil diagonal.
#[derive(Debug, Clone)]
struct Level {
    dims: Dims,
    /// 1 = fluid (an unknown), 0 = solid / not part of the system.
    fluid: Vec<u8>,
    /// Diagonal of the operator (a count of open faces, 0..=6, so a byte holds it
    /// exactly: a quarter of the memory and bandwidth of f32); 0 outside the fluid.
    diag: Vec<u8>,
    x: Vec<f32>,
    b: Vec<f32>,
    r: Vec<f32>,
}

impl Level {
    fn new(dims: Dims, fluid: Vec<u8>, open: &Sides) -> Self {
        let diag = build_diag(dims, &fluid, open);
        // A fluid cell whose every neighbour is solid or a closed side has no equation:
        // drop it from the system so the operator stays non-singular on that cell.
        let fluid: Vec<u8> = fluid
            .iter()
            .zip(&diag)
            .map(|(&f, &d)| u8::from(f == 1 && d > 0))
            .collect();
        let n = dims.len();
        Self {
            dims,
            fluid,
            diag,
            x: vec![0.0; n],
            b: vec![0.0; n],
            r: vec![0.0; n],
        }
    }
}

fn build_diag(d: Dims, fluid: &[u8], open: &Sides) -> Vec<u8> {
    let mut diag = vec![0u8; d.len()];
    diag.par_chunks_mut(d.slab())
        .enumerate()
        .for_each(|(k, slab)| {
            for j in 0..d.ny {
                for i in 0..d.nx {
                    let c = d.idx(i, j, k);
                    if fluid[c] == 0 {
                        continue;
                    }
                    let mut n = 0u8;
                    let mut side = |inside: bool, nb: usize, open_side: bool| {
                        if inside {
                            n += fluid[nb];
                        } else if open_side {
                            n += 1;
                        }
                    };
                    side(i > 0, c.wrapping_sub(1), open[0]);
                    side(i + 1 < d.nx, c + 1, open[1]);
                    side(j > 0, c.wrapping_sub(d.nx), open[2]);
                    side(j + 1 < d.ny, c + d.nx, open[3]);
                    side(k > 0, c.wrapping_sub(d.slab()), open[4]);
                    side(k + 1 < d.nz, c + d.slab(), open[5]);
                    slab[j * d.nx + i] = n;
                }
            }
        });
    diag
}

/// Whether row (j, k) is away from the y and z faces (callers hoist this out of their
/// i loops, so that only i is tested per cell).
#[inline(always)]
fn inner_row(d: Dims, j: usize, k: usize) -> bool {
    j > 0 && j + 1 < d.ny && k > 0 && k + 1 < d.nz
}

/// Sum of the in-domain neighbour values of cell (i, j, k) (non-fluid cells hold zero),
/// reading values through `p`; `inner` is `inner_row(d, j, k)`.
#[inline(always)]
fn nb_sum_by(
    d: Dims,
    p: impl Fn(usize) -> f32,
    (i, j, k): (usize, usize, usize),
    c: usize,
    inner: bool,
) -> f32 {
    if inner && i > 0 && i + 1 < d.nx {
        // interior: no edge tests (the common case)
        return p(c - 1) + p(c + 1) + p(c - d.nx) + p(c + d.nx) + p(c - d.slab()) + p(c + d.slab());
    }
    let mut s = 0.0;
    if i > 0 {
        s += p(c - 1);
    }
    if i + 1 < d.nx {
        s += p(c + 1);
    }
    if j > 0 {
        s += p(c - d.nx);
    }
    if j + 1 < d.ny {
        s += p(c + d.nx);
    }
    if k > 0 {
        s += p(c - d.slab());
    }
    if k + 1 < d.nz {
        s += p(c + d.slab());
    }
    s
}

#[inline(always)]
fn nb_sum(d: Dims, p: &[f32], ijk: (usize, usize, usize), c: usize, inner: bool) -> f32 {
    nb_sum_by(d, |n| p[n], ijk, c, inner)
}

/// out = b − A x (or A x when `b` is None), zero outside the fluid.
fn residual(d: Dims, diag: &[u8], fluid: &[u8], x: &[f32], b: Option<&[f32]>, out: &mut [f32]) {
    out.par_chunks_mut(d.slab())
        .enumerate()
        .for_each(|(k, slab)| {
            for j in 0..d.ny {
                let inner = inner_row(d, j, k);
                for i in 0..d.nx {
                    let c = d.idx(i, j, k);
                    let o = &mut slab[j * d.nx + i];
                    if fluid[c] == 0 {
                        *o = 0.0;
                        continue;
                    }
                    let ax = f32::from(diag[c]) * x[c] - nb_sum(d, x, (i, j, k), c, inner);
                    *o = match b {
                        Some(b) => b[c] - ax,
                        None => ax,
                    };
                }
            }
        });
}

/// One Gauss–Seidel pass over the cells of `colour` ((i+j+k) mod 2), in place and in
/// parallel over z-slabs. A pass writes cells of one colour and reads only cells of the
/// other, so the result does not depend on the schedule; the values are accessed as
/// relaxed atomics (plain loads and stores on x86) so that sharing them is sound.
fn rb_pass(lv: &mut Level, colour: usize) {
    use std::sync::atomic::{AtomicU32, Ordering::Relaxed};
    let d = lv.dims;
    // SAFETY: AtomicU32 has the size and alignment of u32 and so of f32; `lv.x` is
    // borrowed exclusively for this function, so no other reference observes the cast.
    let x: &[AtomicU32] =
        unsafe { std::slice::from_raw_parts(lv.x.as_mut_ptr() as *const AtomicU32, lv.x.len()) };
    let (diag, fluid, b) = (&lv.diag, &lv.fluid, &lv.b);
    let get = |c: usize| f32::from_bits(x[c].load(Relaxed));
    (0..d.nz).into_par_iter().for_each(|k| {
        for j in 0..d.ny {
            let inner = inner_row(d, j, k);
            let mut i = (colour + j + k) % 2;
            while i < d.nx {
                let c = d.idx(i, j, k);
                if fluid[c] != 0 {
                    let nb = nb_sum_by(d, get, (i, j, k), c, inner);
                    let v = (b[c] + nb) / f32::from(diag[c]);
                    x[c].store(v.to_bits(), Relaxed);
                }
                i += 2;
            }
        }
    });
}

/// 1-D prolongation weights: for each fine index, its two coarse parents (clamped).
fn parents(i: usize, nc: usize) -> [(usize, f32); 2] {
    let c = i / 2;
    let other = if i.is_multiple_of(2) {
        c.saturating_sub(1)
    } else {
        (c + 1).min(nc - 1)
    };
    [(c.min(nc - 1), 0.75), (other, 0.25)]
}

/// Per coarse index, the fine indices that prolong from it with their weights (the
/// transpose of `parents`, so restriction is exactly ½ Pᵀ).
fn children(nf: usize, nc: usize) -> Vec<Vec<(usize, f32)>> {
    let mut out = vec![Vec::new(); nc];
    for i in 0..nf {
        for (c, w) in parents(i, nc) {
            match out[c].iter_mut().find(|(f, _)| *f == i) {
                Some(e) => e.1 += w,
                None => out[c].push((i, w)),
            }
        }
    }
    out
}

/// Restriction and prolongation tables between two levels.
#[derive(Debug, Clone)]
struct Transfer {
    par: [Vec<[(usize, f32); 2]>; 3],
    chi: [Vec<Vec<(usize, f32)>>; 3],
}

impl Transfer {
    fn new(f: Dims, c: Dims) -> Self {
        let p = |nf: usize, nc: usize| (0..nf).map(|i| parents(i, nc)).collect::<Vec<_>>();
        Self {
            par: [p(f.nx, c.nx), p(f.ny, c.ny), p(f.nz, c.nz)],
            chi: [
                children(f.nx, c.nx),
                children(f.ny, c.ny),
                children(f.nz, c.nz),
            ],
        }
    }
}

/// Settings of the solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveParams {
    /// Stop when ‖b − A p‖₂ / ‖b‖₂ falls below this (dot products in f64). Default 1e-5.
    pub tolerance: f64,
    /// Give up after this many CG iterations. Default 200.
    pub max_iterations: usize,
}

impl Default for SolveParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-5,
            max_iterations: 200,
        }
    }
}

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveStats {
    pub iterations: usize,
    /// Final true relative residual ‖b − A p‖ / ‖b‖ (0 for b = 0).
    pub relative_residual: f64,
}

/// The solver with its hierarchy and scratch vectors; rebuilt when the solid mask changes.
#[derive(Debug, Clone)]
pub struct PoissonSolver {
    levels: Vec<Level>,
    transfers: Vec<Transfer>,
    open: Sides,
    /// CG vectors on the finest level.
    r: Vec<f32>,
    z: Vec<f32>,
    s: Vec<f32>,
    q: Vec<f32>,
    /// Pre/post smoothing sweeps per level.
    sweeps: usize,
    coarse_sweeps: usize,
}

impl PoissonSolver {
    /// `fluid[c] = 1` for cells that are unknowns (not solid).
    pub fn new(dims: Dims, fluid: &[u8], open: Sides) -> Self {
        let mut levels = vec![Level::new(dims, fluid.to_vec(), &open)];
        let mut transfers = Vec::new();
        loop {
            let f = levels.last().unwrap();
            let fd = f.dims;
            if fd.nx.min(fd.ny).min(fd.nz) <= 4 || fd.len() <= 512 {
                break;
            }
            let cd = Dims::new(fd.nx.div_ceil(2), fd.ny.div_ceil(2), fd.nz.div_ceil(2));
            // A coarse cell is fluid when any of its children is.
            let mut cf = vec![0u8; cd.len()];
            for c in 0..fd.len() {
                if f.fluid[c] != 0 {
                    let (i, j, k) = fd.ijk(c);
                    cf[cd.idx(i / 2, j / 2, k / 2)] = 1;
                }
            }
            transfers.push(Transfer::new(fd, cd));
            levels.push(Level::new(cd, cf, &open));
        }
        let n = dims.len();
        Self {
            levels,
            transfers,
            open,
            r: vec![0.0; n],
            z: vec![0.0; n],
            s: vec![0.0; n],
            q: vec![0.0; n],
            sweeps: 2,
            coarse_sweeps: 24,
        }
    }

    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    /// Cells that are unknowns of the system (fluid and not isolated).
    pub fn fluid(&self) -> &[u8] {
        &self.levels[0].fluid
    }

    /// True when no side is open: the system is singular (pressure up to a constant) and
    /// the right-hand side is projected onto the range.
    fn all_closed(&self) -> bool {
        !self.open.iter().any(|&o| o)
    }

    /// Applies `x = M⁻¹ r` (one symmetric V-cycle) using the finest level's `b` as input.
    fn vcycle(&mut self, l: usize) {
        let last = self.levels.len() - 1;
        let lv = &mut self.levels[l];
        lv.x.iter_mut().for_each(|v| *v = 0.0);
        if l == last {
            for _ in 0..self.coarse_sweeps {
                rb_pass(lv, 0);
                rb_pass(lv, 1);
            }
            for _ in 0..self.coarse_sweeps {
                rb_pass(lv, 1);
                rb_pass(lv, 0);
            }
            return;
        }
        for _ in 0..self.sweeps {
            rb_pass(lv, 0);
            rb_pass(lv, 1);
        }
        residual(lv.dims, &lv.diag, &lv.fluid, &lv.x, Some(&lv.b), &mut lv.r);
        // restrict r (fine) into b (coarse)
        {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&fine[l], &mut coarse[0]);
            let t = &self.transfers[l];
            let (fd, cd) = (f.dims, c.dims);
            let fr = &f.r;
            let cfluid = &c.fluid;
            c.b.par_chunks_mut(cd.slab())
                .enumerate()
                .for_each(|(kc, slab)| {
                    for jc in 0..cd.ny {
                        for ic in 0..cd.nx {
                            let cc = cd.idx(ic, jc, kc);
                            if cfluid[cc] == 0 {
                                slab[jc * cd.nx + ic] = 0.0;
                                continue;
                            }
                            let mut s = 0.0f32;
                            for &(kf, wz) in &t.chi[2][kc] {
                                for &(jf, wy) in &t.chi[1][jc] {
                                    let wyz = wy * wz;
                                    let base = fd.idx(0, jf, kf);
                                    for &(iff, wx) in &t.chi[0][ic] {
                                        s += wx * wyz * fr[base + iff];
                                    }
                                }
                            }
                            slab[jc * cd.nx + ic] = 0.5 * s;
                        }
                    }
                });
        }
        self.vcycle(l + 1);
        // prolong coarse x and add into fine x
        {
            let (fine, coarse) = self.levels.split_at_mut(l + 1);
            let (f, c) = (&mut fine[l], &coarse[0]);
            let t = &self.transfers[l];
            let (fd, cd) = (f.dims, c.dims);
            let cx = &c.x;
            let ffluid = &f.fluid;
            f.x.par_chunks_mut(fd.slab())
                .enumerate()
                .for_each(|(k, slab)| {
                    for j in 0..fd.ny {
                        for i in 0..fd.nx {
                            let fc = fd.idx(i, j, k);
                            if ffluid[fc] == 0 {
                                continue;
                            }
                            let mut s = 0.0f32;
                            for &(kc, wz) in &t.par[2][k] {
                                for &(jc, wy) in &t.par[1][j] {
                                    for &(ic, wx) in &t.par[0][i] {
                                        s += wx * wy * wz * cx[cd.idx(ic, jc, kc)];
                                    }
                                }
                            }
                            slab[j * fd.nx + i] += s;
                        }
                    }
                });
        }
        let lv = &mut self.levels[l];
        for _ in 0..self.sweeps {
            rb_pass(lv, 1);
            rb_pass(lv, 0);
        }
    }

    /// Solves `A p = b` starting from the given `p`. Entries of `b` outside the fluid are
    /// ignored; `p` is zero there on return.
    /// `b` is used as scratch: it is masked to the fluid (and, for a closed box, made
    /// mean-free) in place, which saves a copy of the right-hand side per solve.
    pub fn solve(&mut self, b: &mut [f32], p: &mut [f32], params: SolveParams) -> SolveStats {
        let d = self.levels[0].dims;
        let n = d.len();
        let fluid = &self.levels[0].fluid;
        b.par_iter_mut()
            .zip(p.par_iter_mut())
            .zip(fluid.par_iter())
            .with_min_len(4096)
            .for_each(|((bv, pv), &f)| {
                if f == 0 {
                    *bv = 0.0;
                    *pv = 0.0;
                }
            });
        if self.all_closed() {
            remove_mean(b, fluid);
        }
        let b = &*b;
        let bnorm = det_sum(n, |i| (b[i] as f64) * (b[i] as f64)).sqrt();
        if bnorm == 0.0 {
            p.iter_mut().for_each(|v| *v = 0.0);
            return SolveStats::default();
        }
        // CG's recurrence residual drifts from the true one in f32, so the recurrence aims
        // at half the tolerance and the true residual b − A p decides; if it is still
        // above, CG restarts from it (rarely more than once).
        let mut it = 0;
        loop {
            let lv0 = &self.levels[0];
            residual(d, &lv0.diag, &lv0.fluid, p, Some(b), &mut self.r);
            let true_r = det_sum(n, |i| (self.r[i] as f64).powi(2)).sqrt() / bnorm;
            if true_r <= params.tolerance || it >= params.max_iterations {
                return SolveStats {
                    iterations: it,
                    relative_residual: true_r,
                };
            }
            let used = self.cg(p, bnorm, 0.5 * params.tolerance, params.max_iterations - it);
            if used == 0 {
                // breakdown (no descent direction): report what we have
                return SolveStats {
                    iterations: it,
                    relative_residual: true_r,
                };
            }
            it += used;
        }
    }

    /// Preconditioned CG from the residual in `self.r`; returns the iterations used.
    fn cg(&mut self, p: &mut [f32], bnorm: f64, tolerance: f64, max_iterations: usize) -> usize {
        let d = self.levels[0].dims;
        let n = d.len();
        let mut it = 0;
        self.precondition();
        self.s.copy_from_slice(&self.z);
        let mut rz = det_sum(n, |i| self.r[i] as f64 * self.z[i] as f64);
        while it < max_iterations {
            it += 1;
            let lv0 = &self.levels[0];
            residual(d, &lv0.diag, &lv0.fluid, &self.s, None, &mut self.q);
            let sq = det_sum(n, |i| self.s[i] as f64 * self.q[i] as f64);
            if sq <= 0.0 {
                break;
            }
            let alpha = (rz / sq) as f32;
            let (s, q) = (&self.s, &self.q);
            p.par_iter_mut()
                .zip(self.r.par_iter_mut())
                .enumerate()
                .with_min_len(4096)
                .for_each(|(i, (pv, rv))| {
                    *pv += alpha * s[i];
                    *rv -= alpha * q[i];
                });
            let rnorm = det_sum(n, |i| (self.r[i] as f64).powi(2)).sqrt();
            if rnorm / bnorm <= tolerance {
                break;
            }
            self.precondition();
            let rz_new = det_sum(n, |i| self.r[i] as f64 * self.z[i] as f64);
            let beta = (rz_new / rz) as f32;
            rz = rz_new;
            let z = &self.z;
            self.s
                .par_iter_mut()
                .enumerate()
                .with_min_len(4096)
                .for_each(|(i, sv)| *sv = z[i] + beta * *sv);
        }
        it
    }

    fn precondition(&mut self) {
        self.levels[0].b.copy_from_slice(&self.r);
        self.vcycle(0);
        self.z.copy_from_slice(&self.levels[0].x);
        if self.all_closed() {
            let fluid = std::mem::take(&mut self.levels[0].fluid);
            remove_mean(&mut self.z, &fluid);
            self.levels[0].fluid = fluid;
        }
    }

    /// `out = A x` on the finest level (for tests and diagnostics).
    pub fn apply(&self, x: &[f32], out: &mut [f32]) {
        let lv = &self.levels[0];
        residual(lv.dims, &lv.diag, &lv.fluid, x, None, out);
    }
}

fn remove_mean(v: &mut [f32], fluid: &[u8]) {
    let n = v.len();
    let count = det_sum(n, |i| fluid[i] as f64);
    if count == 0.0 {
        return;
    }
    let mean = (det_sum(n, |i| if fluid[i] != 0 { v[i] as f64 } else { 0.0 }) / count) as f32;
    for (x, &f) in v.iter_mut().zip(fluid) {
        if f != 0 {
            *x -= mean;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_rhs(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 33) as f32 / (1u64 << 31) as f32) - 0.5
            })
            .collect()
    }

    fn iterations_for(n: usize) -> usize {
        let d = Dims::new(n, n, n);
        let mut fluid = vec![1u8; d.len()];
        // a solid block in the middle, so the hierarchy has to cope with obstacles
        for k in n / 3..n / 2 {
            for j in n / 3..2 * n / 3 {
                for i in n / 4..n / 2 {
                    fluid[d.idx(i, j, k)] = 0;
                }
            }
        }
        let mut open = [false; 6];
        open[3] = true; // open top, like a smoke scene
        let mut solver = PoissonSolver::new(d, &fluid, open);
        let b = random_rhs(d.len(), 7);
        let mut p = vec![0.0; d.len()];
        let st = solver.solve(&mut b.clone(), &mut p, SolveParams::default());
        assert!(st.relative_residual <= 1e-5, "{st:?}");
        // Check the reported residual independently.
        let mut ap = vec![0.0; d.len()];
        solver.apply(&p, &mut ap);
        let (mut rr, mut bb) = (0.0f64, 0.0f64);
        for c in 0..d.len() {
            if solver.fluid()[c] != 0 {
                rr += ((b[c] - ap[c]) as f64).powi(2);
                bb += (b[c] as f64).powi(2);
            }
        }
        assert!((rr / bb).sqrt() <= 1.01e-5);
        st.iterations
    }

    #[test]
    fn mgpcg_converges_with_flat_iteration_count() {
        let small = iterations_for(32);
        let large = iterations_for(64);
        eprintln!("MGPCG iterations: 32³ {small}, 64³ {large}");
        assert!(small <= 20, "32³ took {small} iterations");
        assert!(large <= small + 3, "32³: {small}, 64³: {large}");
    }

    #[test]
    fn closed_box_is_solved_up_to_a_constant() {
        let d = Dims::new(16, 16, 16);
        let fluid = vec![1u8; d.len()];
        let mut solver = PoissonSolver::new(d, &fluid, [false; 6]);
        let mut b = random_rhs(d.len(), 3);
        remove_mean(&mut b, &fluid);
        let mut p = vec![0.0; d.len()];
        let st = solver.solve(&mut b, &mut p, SolveParams::default());
        assert!(st.relative_residual <= 1e-5, "{st:?}");
    }

    #[test]
    fn transfer_weights_are_transposes() {
        for (nf, nc) in [(8, 4), (9, 5), (5, 3)] {
            let ch = children(nf, nc);
            for i in 0..nf {
                for (c, _) in parents(i, nc) {
                    assert!(ch[c].iter().any(|&(f, _)| f == i));
                }
                let total: f32 = parents(i, nc).iter().map(|p| p.1).sum();
                assert_eq!(total, 1.0);
            }
            let sum: f32 = ch.iter().flatten().map(|p| p.1).sum();
            assert_eq!(sum, nf as f32);
        }
    }
}
