//! The gas budget next to a moving solid (`Budget`). Advection is semi-Lagrangian
//! (MacCormack on top) and so not conservative; in smooth flow its gains and losses are
//! small and cancel, but next to a moving solid the flow bends around the solid's faces,
//! the backtraces read the solid's cleared cells and the sweep loses or gains gas: the
//! sweep test's Σ smoke moved by −0.7 % at one grid step a frame and −10 %…+17 % at 2–8.
//! Reading the cleared cells as anything else double-counts (ARCHITECTURE.md, Moving
//! obstacles), so the budget is kept instead: before the step it takes the cells within
//! reach of the moving solid (the zone), the total of each amount channel there and
//! what crosses the zone's boundary during the step (the volume each boundary face
//! sweeps, upwind along its axis); after advection it scales the zone's gas, fully near
//! the solid and tapering to nothing at the zone's edge, so the zone holds what it held
//! less what left. A local mass fixer written by hand for our MAC layout (no crate does
//! this); a temperature is not an amount and is left alone.

use super::*;
use crate::sim::advect::Velocity;
use crate::sim::field::{self, Dims};

/// Cells of the zone beyond what the air near the solid crosses in a step: the flow a moving solid
/// bends reaches about the solid's size around it, and the zone's edge must lie where
/// the flow is nearly straight (so its swept fluxes are what advection moved across).
/// In the sweep test (a 5-cell cube) 8 kept Σ smoke to 10⁻⁷ at 1–8 grid steps a frame;
/// 3 left −7 % at 8 steps, 6 left −0.3 %.
const MARGIN: usize = 8;
/// The farthest a zone reaches from the moving solid, cells: air near the solid that
/// crosses more than `MAX_REACH - MARGIN` cells a step has no budget.
const MAX_REACH: usize = 16;
/// Bounds of the relative change a step's budget may make (a cell at the solid keeps at
/// least half of its gas and gains at most as much again).
const MIN_GAIN: f64 = -0.5;
const MAX_GAIN: f64 = 1.0;

/// One step's budget for the zone around the moving solids.
pub(super) struct Budget {
    /// The zone's bounding box in cells: its low corner and its dims.
    lo: [usize; 3],
    bd: Dims,
    /// Per cell of the box, its Chebyshev distance to the nearest cell by a moving face
    /// (0..=reach), or `OUT` outside the zone.
    dist: Vec<u8>,
    reach: usize,
    /// Per channel (in storage order), the total the zone should hold after advection;
    /// None for channels that are not amounts.
    targets: Vec<Option<f64>>,
}

const OUT: u8 = u8::MAX;
/// The most the zone's gas may grow or shrink by the air's expansion in a step for the
/// budget to be kept (the flow there is then divergence-free but for the solver's
/// tolerance).
const EXPANSION: f64 = 0.01;

impl Budget {
    /// The budget of this step's advection through `s`'s velocity (displacement
    /// velocity × `dt_cells`, cells), before it runs; None when no solid moves.
    pub(super) fn before(s: &GridState, dt_cells: f32) -> Option<Self> {
        let d = s.dims;
        let vel = s.velocity();
        let dims = [d.nx, d.ny, d.nz];
        // the cells on each side of the moving faces seed the zone
        let mut lo = dims;
        let mut hi = [0usize; 3];
        let mut seeds: Vec<[usize; 3]> = Vec::new();
        let mut solid_speed = 0.0f32;
        for (axis, list) in s.solid_faces.iter().enumerate() {
            let fd = d.face(axis);
            for &(f, v) in list {
                solid_speed = solid_speed.max(v.abs());
                let (i, j, k) = fd.ijk(f as usize);
                let f = [i, j, k];
                for side in [f[axis].checked_sub(1), Some(f[axis])] {
                    let Some(at) = side.filter(|&a| a < dims[axis]) else {
                        continue;
                    };
                    let mut c = f;
                    c[axis] = at;
                    for a in 0..3 {
                        lo[a] = lo[a].min(c[a]);
                        hi[a] = hi[a].max(c[a]);
                    }
                    seeds.push(c);
                }
            }
        }
        if seeds.is_empty() {
            return None;
        }
        // the zone reaches what the air near the solid crosses in the step, and the
        // margin of the flow the solid bends; where that is beyond MAX_REACH (a fast
        // exhaust past a slow solid) the swept fluxes would not be what advection
        // moves and no budget is kept
        let (seed_lo, seed_hi) = (lo, hi);
        let near = |a: usize, m: usize| {
            (
                seed_lo[a].saturating_sub(m),
                (seed_hi[a] + m + 1).min(dims[a]),
            )
        };
        let air = (0..3)
            .map(|a| {
                max_speed(
                    d,
                    [vel.u, vel.v, vel.w][a],
                    a,
                    [0, 1, 2].map(|b| near(b, MARGIN)),
                )
            })
            .fold(0.0f32, f32::max);
        // (in f32: a huge speed must not overflow the count of cells)
        let crossed = (air * dt_cells).ceil();
        if crossed.is_nan() || crossed > (MAX_REACH - MARGIN) as f32 {
            return None;
        }
        let reach = crossed as usize + MARGIN;
        let mut ext = [0usize; 3];
        for a in 0..3 {
            let (from, to) = near(a, reach);
            (lo[a], ext[a]) = (from, to - from);
        }
        let bd = Dims::new(ext[0], ext[1], ext[2]);
        let mut on = vec![false; bd.len()];
        for c in &seeds {
            on[bd.idx(c[0] - lo[0], c[1] - lo[1], c[2] - lo[2])] = true;
        }
        // (saturated one beyond the reach: those cells are outside)
        let dist = field::chebyshev_distance(&on, bd, reach as u8 + 1)
            .into_iter()
            .map(|x| if x as usize > reach { OUT } else { x })
            .collect();
        let mut b = Budget {
            lo,
            bd,
            dist,
            reach,
            targets: Vec::new(),
        };
        // advection carries a concentration (∂q/∂t + u·∇q = 0), which conserves the
        // gas only where the air does not expand: the velocity it runs through is not
        // yet projected, and the particles' drag and effective pressure, burning and
        // divergence sources make it expand by design. A channel whose gas in the zone
        // would change by over EXPANSION in the step (Σ q ∇·u Δt) has no budget.
        let swept = (solid_speed * dt_cells).ceil() as usize + 1;
        let budget = |q: &[f32]| {
            let (mut held, mut grown) = (0.0f64, 0.0f64);
            b.each(d, |c, dist| {
                held += q[c] as f64;
                // (not the cells the solid crossed or covered in its last step and those
                // beside them: its new face velocities meet the air's projected for its
                // old place there, the sweep the budget is for)
                if dist as usize > swept {
                    let (i, j, k) = d.ijk(c);
                    let div = flux_row(d, vel.u, vel.v, vel.w, j, k)(i);
                    grown += q[c] as f64 * (div * dt_cells) as f64;
                }
            });
            (grown.abs() <= EXPANSION * held).then(|| held - b.outflow(d, q, vel, dt_cells))
        };
        let targets = s
            .scalars
            .iter()
            .map(|(spec, q)| if spec.density_like { budget(q) } else { None })
            .collect();
        b.targets = targets;
        Some(b)
    }

    /// After advection (the solid cells cleared): each amount channel's zone scaled
    /// toward its target. Returns the budget's change, Σ|added| over Σ held, of all
    /// channels together.
    pub(super) fn apply(&self, s: &mut GridState) -> f64 {
        let d = s.dims;
        let (mut moved, mut held) = (0.0f64, 0.0f64);
        for ((_, q), target) in s.scalars.iter_mut().zip(&self.targets) {
            let Some(target) = *target else { continue };
            let now = self.total(d, q);
            let mut weighted = 0.0f64;
            self.each(d, |c, dist| weighted += self.taper(dist) * q[c] as f64);
            if weighted <= 0.0 {
                continue;
            }
            let gain = ((target.max(0.0) - now) / weighted).clamp(MIN_GAIN, MAX_GAIN);
            let mut added = 0.0f64;
            self.each(d, |c, dist| {
                let before = q[c];
                q[c] = (before as f64 * (1.0 + gain * self.taper(dist))) as f32;
                added += (q[c] - before) as f64;
            });
            moved += added.abs();
            held += now;
        }
        if held > 0.0 { moved / held } else { 0.0 }
    }

    /// The weight of a cell `dist` from the solid: 1 up to half the reach, then falling
    /// to 0 just beyond the zone's edge.
    fn taper(&self, dist: u8) -> f64 {
        let r = self.reach as f64 + 1.0;
        (2.0 * (r - dist as f64) / r).min(1.0)
    }

    /// Calls `f(cell, distance to the moving faces)` for every cell of the zone, in cell
    /// order.
    fn each(&self, d: Dims, mut f: impl FnMut(usize, u8)) {
        let bd = self.bd;
        for k in 0..bd.nz {
            for j in 0..bd.ny {
                for i in 0..bd.nx {
                    let t = self.dist[bd.idx(i, j, k)];
                    if t != OUT {
                        f(d.idx(self.lo[0] + i, self.lo[1] + j, self.lo[2] + k), t);
                    }
                }
            }
        }
    }

    fn inside(&self, c: [i64; 3]) -> bool {
        let ext = [self.bd.nx, self.bd.ny, self.bd.nz];
        (0..3).all(|a| c[a] >= self.lo[a] as i64 && c[a] < (self.lo[a] + ext[a]) as i64) && {
            let l = |a: usize| c[a] as usize - self.lo[a];
            self.dist[self.bd.idx(l(0), l(1), l(2))] != OUT
        }
    }

    fn total(&self, d: Dims, q: &[f32]) -> f64 {
        let mut sum = 0.0f64;
        self.each(d, |c, _| sum += q[c] as f64);
        sum
    }

    /// What leaves the zone during the step, less what enters: through every face
    /// between a zone cell and one outside it (or the domain's side), the gas in the
    /// volume the face sweeps, `|u| × dt_cells` cells upwind along its axis.
    fn outflow(&self, d: Dims, q: &[f32], vel: Velocity, dt_cells: f32) -> f64 {
        let dims = [d.nx as i64, d.ny as i64, d.nz as i64];
        let comps = [vel.u, vel.v, vel.w];
        let in_domain = |c: [i64; 3]| (0..3).all(|a| c[a] >= 0 && c[a] < dims[a]);
        // gas in `len` cells from `from` stepping by `step` along `axis`
        let swept = |from: [i64; 3], axis: usize, step: i64, len: f32| -> f64 {
            let mut c = from;
            let (mut left, mut sum) = (len, 0.0f64);
            while left > 0.0 && in_domain(c) {
                let take = left.min(1.0);
                sum += take as f64 * q[d.idx(c[0] as usize, c[1] as usize, c[2] as usize)] as f64;
                left -= take;
                c[axis] += step;
            }
            sum
        };
        let mut out = 0.0f64;
        self.each(d, |cell, _| {
            let (i, j, k) = d.ijk(cell);
            let c = [i as i64, j as i64, k as i64];
            for (axis, comp) in comps.iter().enumerate() {
                let fd = d.face(axis);
                for step in [-1i64, 1] {
                    let mut nb = c;
                    nb[axis] += step;
                    if self.inside(nb) {
                        continue;
                    }
                    // the face between c and nb, and its velocity outward
                    let mut f = c;
                    f[axis] += i64::from(step > 0);
                    let uf = comp[fd.idx(f[0] as usize, f[1] as usize, f[2] as usize)];
                    let s = step as f32 * uf * dt_cells;
                    if s > 0.0 {
                        out += swept(c, axis, -step, s);
                    } else if s < 0.0 {
                        out -= swept(nb, axis, step, -s);
                    }
                }
            }
        });
        out
    }
}

/// The largest |velocity| of component `axis` (`comp`, a face array) on the faces of
/// the cells in `range` (per axis, from..to).
fn max_speed(d: Dims, comp: &[f32], axis: usize, range: [(usize, usize); 3]) -> f32 {
    let fd = d.face(axis);
    let mut top = range;
    top[axis].1 += 1;
    let mut m = 0.0f32;
    for k in top[2].0..top[2].1 {
        for j in top[1].0..top[1].1 {
            for i in top[0].0..top[0].1 {
                m = m.max(comp[fd.idx(i, j, k)].abs());
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::advect::{self, Field, Layout, Scheme};
    use crate::sim::channels::Channel;

    /// In a uniform flow along x semi-Lagrangian advection moves the gas across a face
    /// exactly as the face's swept volume says, whole cells and a fraction of the next:
    /// the zone's budget then holds to rounding and changes nothing.
    #[test]
    fn swept_fluxes_are_what_semi_lagrangian_advection_moves_in_a_uniform_flow() {
        let d = Dims::new(40, 12, 12);
        let mut s = GridState::new(d);
        // 2.35 cells a step along x
        let (dtc, speed) = (0.5f32, 4.7f32);
        s.u.fill(speed);
        // a solid face at cell 20 seeds the zone (its velocity only sizes the reach)
        s.solid_faces[0] = vec![(d.face(0).idx(20, 6, 6) as u32, speed)];
        let smoke = &mut s.scalars[Channel::Smoke];
        for (c, q) in smoke.iter_mut().enumerate() {
            let (i, j, k) = d.ijk(c);
            // lumpy gas everywhere, so every face of the zone carries some, thinning
            // along x, so more enters the zone than leaves
            *q = 5.0 - 0.1 * i as f32 + ((i * 7 + j * 3 + k * 5) % 11) as f32 / 11.0;
        }
        let b = Budget::before(&s, dtc).expect("a moving face");
        // the zone ends inside the box along x: gas crosses its faces
        assert!(
            b.lo[0] > 0 && b.lo[0] + b.bd.nx < d.nx,
            "{:?} {:?}",
            b.lo,
            b.bd
        );
        let src = s.scalars[Channel::Smoke].clone();
        let (mut dst, mut scratch) = (vec![0.0; d.len()], vec![0.0; d.len()]);
        let mut bases = vec![0u32; d.len()];
        advect::advect(
            Scheme::SemiLagrangian,
            &mut [Field {
                src: &src,
                dst: &mut dst,
                scratch: &mut scratch,
            }],
            Layout::cells(d),
            s.velocity(),
            dtc,
            &mut bases,
        );
        let target = b.targets[0].expect("smoke is an amount");
        let now = b.total(d, &dst);
        let held = b.total(d, &src);
        assert!((now - held).abs() > 1.0, "gas crossed: {held} → {now}");
        assert!((now - target).abs() < 1e-5 * held, "{now} vs {target}");
        s.scalars[Channel::Smoke] = dst;
        assert!(b.apply(&mut s) < 1e-6);
    }
}
