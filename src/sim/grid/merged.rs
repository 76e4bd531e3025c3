//! The frame's output fields (`Merged`): the grid's channels and the fast particles'
//! splat, merged as each channel's spec says.

use super::*;
use crate::sim::channels::{CHANNELS, Channel, Channels, Merge};
use rayon::prelude::*;

/// The frame's output fields (grid + particles' splat), one per channel present, each
/// made as its spec's `Merge` says; smoke's is the output density.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Merged {
    pub fields: Channels,
}

impl Merged {
    /// Zeroes the fields for a frame's splat on `n` cells (the fire channels only if
    /// `fire`): the particles' splat goes straight into them (`coupling::
    /// splat_render_density`), then `GridState::merge_splat` adds the grid, so the state
    /// keeps no splat arrays of its own.
    pub fn reset(&mut self, n: usize, fire: bool) {
        self.reset_with(n, fire, &mut []);
    }

    /// [`Merged::reset`] on the arrays of `pool` first (each one taken leaves an empty
    /// slot), then its own: the grid solver lends its cell temporaries, free from the
    /// end of a step to the start of the next (`GridSolver::lend_output`).
    pub fn reset_with(&mut self, n: usize, fire: bool, pool: &mut [Vec<f32>]) {
        let mut old = std::mem::take(&mut self.fields);
        let mut fields = Channels::with(0, |s| s.present(fire));
        let mut pool = pool.iter_mut().filter(|t| !t.is_empty());
        for (spec, v) in fields.iter_mut() {
            let mut kept = match pool.next() {
                Some(t) => std::mem::take(t),
                None => std::mem::take(&mut old[spec.channel]),
            };
            if kept.len() == n {
                kept.par_iter_mut().for_each(|x| *x = 0.0);
                *v = kept;
            } else if kept.capacity() >= n {
                kept.clear();
                kept.resize(n, 0.0);
                *v = kept;
            } else {
                // a zeroed allocation, not a pass of writes, for a new size; the old
                // one freed first, so the two are never held together
                drop(kept);
                *v = vec![0.0; n];
            }
        }
        self.fields = fields;
    }

    /// The merged values of channel `c` (smoke: the density), or None if absent.
    pub fn channel(&self, c: Channel) -> Option<&[f32]> {
        self.fields.get(c).filter(|v| !v.is_empty())
    }

    /// The output density (grid smoke + the particles' splat).
    pub fn density(&self) -> &[f32] {
        &self.fields[Channel::Smoke]
    }
}

impl GridState {
    /// The output fields of §3.4 step 4, grid plus the fast particles' splat, made in
    /// place from `out`, which holds the splat of this frame (`Merged::reset`, then
    /// `coupling::splat_render_density`: smoke Σ α m, heat Σ α m t_i, and Σ m v_i of
    /// every carried channel), as each channel's `Merge` says: density (smoke + splat),
    /// temperature (the smoke-weighted mean of the grid's and the particles'; the grid's
    /// where there is no splat), and each carried channel grid + splat.
    pub fn merge_splat(&self, out: &mut Merged) {
        let n = self.dims.len();
        assert!(
            CHANNELS.iter().all(|s| {
                let want = if self.scalars.has(s.channel) { n } else { 0 };
                out.fields.has(s.channel) == self.scalars.has(s.channel)
                    && out.fields[s.channel].len() == want
            }),
            "merge_splat: the splat is not on this grid (Merged::reset first)"
        );
        let smoke = &self.scalars[Channel::Smoke];
        let temperature = &self.scalars[Channel::Temperature];
        let [density, heat] = out.fields.many_mut([Channel::Smoke, Channel::Temperature]);
        density
            .par_iter_mut()
            .zip(heat.par_iter_mut())
            .enumerate()
            .for_each(|(c, (d, t))| {
                let (s, r, heat) = (smoke[c], *d, *t);
                *t = if r > 0.0 && s + r > 0.0 {
                    (s * temperature[c] + heat) / (s + r)
                } else {
                    temperature[c]
                };
                *d = s + r;
            });
        for (spec, o) in out.fields.iter_mut() {
            if spec.merge == Merge::Carried {
                o.par_iter_mut()
                    .zip(self.scalars[spec.channel].par_iter())
                    .for_each(|(o, g)| *o += g);
            }
        }
    }
}
