//! The grid step's transport: advection of the channels and the velocity, diffusion
//! and decay.

use super::budget::Budget;
use super::*;
use crate::sim::advect::{self, Layout, Velocity};
use crate::sim::channels::{self, Channel};
use crate::sim::field::Dims;
use rayon::prelude::*;

impl GridSolver {
    /// Advects the channels and the velocity; returns the change the moving solids'
    /// gas budget made (`Budget::apply`; 0 while nothing moves).
    pub(super) fn advect(&mut self, s: &mut GridState) -> f64 {
        let p = &self.params;
        let d = p.dims;
        let dtc = p.dt / p.dx;
        let scheme = p.advection;
        let (n, room) = (d.len(), face_room(d));
        let bases: &mut [u32] = bytemuck::cast_slice_mut(&mut self.bases);
        // every channel through the old velocity, sharing one backtrace; each takes two
        // cell temporaries (result, scratch)
        let l = Layout::cells(d);
        let (pairs, _) = self.cell_tmp.split_at_mut(2 * channels::COUNT);
        let budget = Budget::before(s, dtc);
        {
            let vel = s.velocity();
            let mut f: Vec<advect::Field> = s
                .scalars
                .iter()
                .zip(pairs.chunks_exact_mut(2))
                .map(|((_, src), pair)| {
                    // (cell arrays already: `new` and the end of this pass leave them so)
                    let (dst, scratch) = pair.split_at_mut(1);
                    advect::Field {
                        src,
                        dst: &mut dst[0],
                        scratch: &mut scratch[0],
                    }
                })
                .collect();
            // the channels are +0 outside the gas: blocks far from it are left at +0
            advect::advect_gas(scheme, &mut f, l, vel, dtc, bases);
        }
        for ((_, f), pair) in s.scalars.iter_mut().zip(pairs.chunks_exact_mut(2)) {
            std::mem::swap(f, &mut pair[0]);
        }
        // then each velocity component through the old velocity (still in place): the
        // channels' temporaries are free again and take the new components and the
        // MacCormack scratch, so the solver keeps no face arrays of its own (16 bytes a
        // cell less); they have room for the largest face array (`face_room`)
        let [nu, nv, nw, scratch, ..] = &mut self.cell_tmp;
        {
            let vel = s.velocity();
            for (axis, dst) in [&mut *nu, &mut *nv, &mut *nw].into_iter().enumerate() {
                let l = Layout::face(d, axis);
                fit(dst, l.dims.len(), room);
                fit(scratch, l.dims.len(), room);
                let mut f = [advect::Field {
                    src: vel_component(&vel, axis),
                    dst,
                    scratch,
                }];
                advect::advect(scheme, &mut f, l, vel, dtc, bases);
            }
        }
        std::mem::swap(&mut s.u, nu);
        std::mem::swap(&mut s.v, nv);
        std::mem::swap(&mut s.w, nw);
        // every temporary back to a cell array with room (with fire the pairs beyond
        // these hold the old fuel and flame, which a restored state gave exact lengths)
        for t in self.cell_tmp.iter_mut().filter(|t| !t.is_empty()) {
            fit(t, n, room);
        }
        // a list built once per solid mask: no pass over every cell
        for (_, f) in s.scalars.iter_mut() {
            for &c in &self.solid_cells {
                f[c as usize] = 0.0;
            }
        }
        budget.map_or(0.0, |b| b.apply(s))
    }

    /// Explicit diffusion of every channel with a coefficient (temperature's k_T, eq 10),
    /// no flux through solids or sides, substepped to stay stable (k Δt / dx² ≤ 1/6 per
    /// substep).
    pub(super) fn diffuse(&mut self, s: &mut GridState) {
        for ch in channels::CHANNELS.iter() {
            let k = self.params.rate(ch.diffusion);
            if k > 0.0 {
                self.diffuse_channel(s, ch.channel, k);
            }
        }
    }

    pub(super) fn diffuse_channel(&mut self, s: &mut GridState, ch: Channel, coefficient: f32) {
        let p = &self.params;
        let d = p.dims;
        let lam_total = coefficient * p.dt / (p.dx * p.dx);
        let n = (lam_total / 0.15).ceil().max(1.0) as usize;
        let lam = lam_total / n as f32;
        let solid = &s.solid;
        let tmp = &mut self.cell_tmp[0];
        for _ in 0..n {
            let t = &s.scalars[ch];
            tmp.par_chunks_mut(d.slab())
                .enumerate()
                .for_each(|(k, slab)| {
                    for j in 0..d.ny {
                        for i in 0..d.nx {
                            let c = d.idx(i, j, k);
                            if solid[c] != 0 {
                                slab[j * d.nx + i] = 0.0;
                                continue;
                            }
                            let mut acc = 0.0;
                            let mut add = |ok: bool, nb: usize| {
                                if ok && solid[nb] == 0 {
                                    acc += t[nb] - t[c];
                                }
                            };
                            add(i > 0, c.wrapping_sub(1));
                            add(i + 1 < d.nx, c + 1);
                            add(j > 0, c.wrapping_sub(d.nx));
                            add(j + 1 < d.ny, c + d.nx);
                            add(k > 0, c.wrapping_sub(d.slab()));
                            add(k + 1 < d.nz, c + d.slab());
                            slab[j * d.nx + i] = t[c] + lam * acc;
                        }
                    }
                });
            std::mem::swap(&mut s.scalars[ch], tmp);
        }
    }

    /// Exponential decay of every channel with a rate (smoke dissipation, cooling).
    pub(super) fn decay(&self, s: &mut GridState) {
        let p = &self.params;
        for (c, field) in s.scalars.iter_mut() {
            let rate = p.rate(c.decay);
            if rate > 0.0 {
                let f = (-rate * p.dt).exp();
                field.par_iter_mut().for_each(|x| *x *= f);
            }
        }
    }
}

/// Net outward face velocity of cell i of row (j, k), m/s (divergence × dx), as a
/// function of i (the row's face offsets are found once).
#[inline(always)]
pub(super) fn flux_row<'a>(
    d: Dims,
    u: &'a [f32],
    v: &'a [f32],
    w: &'a [f32],
    j: usize,
    k: usize,
) -> impl Fn(usize) -> f32 + 'a {
    let (bu, bv, bw) = (
        d.face(0).idx(0, j, k),
        d.face(1).idx(0, j, k),
        d.face(2).idx(0, j, k),
    );
    let (sv, sw) = (d.nx, d.slab());
    move |i| {
        (u[bu + i + 1] - u[bu + i]) + (v[bv + i + sv] - v[bv + i]) + (w[bw + i + sw] - w[bw + i])
    }
}

pub(super) fn vel_component<'a>(v: &Velocity<'a>, axis: usize) -> &'a [f32] {
    match axis {
        0 => v.u,
        1 => v.v,
        _ => v.w,
    }
}
