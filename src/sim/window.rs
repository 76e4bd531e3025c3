//! Sparse simulation, first form (issue 18): an adaptive window. With `GridParams::sparse`
//! the graph's box is a virtual domain (up to 1024³ cells) of which the simulation stores
//! and steps only a window of whole 8³ tiles: the tiles holding gas above a tolerance of
//! each channel's maximum, every particle with the distance it flies in a grid step and
//! its reach, and the active sources and emitters, grown by a margin. The window grows
//! ahead of moving gas and shrinks behind it, with a slack on each side so that it is
//! rebuilt every few steps, not every step (Houdini's *Gas Resize Fluid Dynamic* follows
//! the same idea). Outside it the air is still and at ambient pressure: the window's sides
//! inside the box are open (p = 0, and particles pass them), as the box's open sides are;
//! its sides on the box keep the box's boundary. Every solver pass runs unchanged on the
//! window, so it costs what the window holds, not the box; what a single box leaves
//! (plumes far apart, a diagonal plume's empty corners) is for the tile pool of
//! docs/sparse.md.

use super::field::Dims;
pub use super::grid::Sparse;
use super::grid::{Boundary, GridParams, GridState};
use super::tiles::TILE;
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Cells kept beyond what must be simulated, on every side, at the least: the activation
/// margin of docs/sparse.md. A side the air moves toward faster keeps the cells its
/// fastest face that way crosses in a step, plus one (`Simulation` passes the margins
/// to [`Window::fit`]).
pub const MARGIN: usize = TILE;
/// The default [`Sparse::padding`]: a tile. The hysteresis keeps the window from
/// resizing every step.
pub const PADDING: usize = TILE;

/// The simulated part of the box: `dims` cells from cell `offset` of the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Window {
    pub offset: [usize; 3],
    pub dims: Dims,
}

impl Window {
    /// The whole box (a dense simulation).
    pub fn full(d: Dims) -> Self {
        Self {
            offset: [0; 3],
            dims: d,
        }
    }

    /// Whether the window lies inside a box of `d` cells and holds at least a cell.
    pub fn fits(&self, d: Dims) -> bool {
        (0..3).all(|a| {
            let n = self.dims.axis_len(a);
            // checked: a forged file's offset must be refused, not wrap
            n > 0
                && self.offset[a]
                    .checked_add(n)
                    .is_some_and(|end| end <= d.axis_len(a))
        })
    }

    /// Parameters of the window's grid from those of the box: its cells, its corner, and
    /// open sides where it ends inside the box.
    pub fn params(&self, box_: &GridParams) -> GridParams {
        let mut p = box_.clone();
        p.dims = self.dims;
        p.origin = box_.origin
            + Vec3::new(
                self.offset[0] as f32,
                self.offset[1] as f32,
                self.offset[2] as f32,
            ) * box_.dx;
        for a in 0..3 {
            if self.offset[a] > 0 {
                p.boundary[2 * a] = Boundary::Open;
            }
            if self.offset[a] + self.dims.axis_len(a) < box_.dims.axis_len(a) {
                p.boundary[2 * a + 1] = Boundary::Open;
            }
        }
        p
    }

    /// The window for `need` in a box of `d` cells, moving from this one: a side grows
    /// when what must be simulated (plus `margin` cells: −x, +x, −y, +y, −z, +z) passes
    /// it, to a slack beyond, and shrinks when it lies more than twice the slack beyond,
    /// to the slack; sides fall on tile edges (or the box's sides). The slack is
    /// `padding` cells, or a sixteenth of what is wanted along the axis where that is
    /// more: a window that grows with its gas then resizes a number of times that
    /// grows with the log of its size, not with its size (at 512³ a fixed slack resized
    /// the Jet's window in 16 of 18 frames). An empty need keeps the window.
    pub fn fit(&self, need: &Need, d: Dims, margin: [usize; 6], padding: usize) -> Window {
        if need.is_empty() {
            return *self;
        }
        let mut offset = [0; 3];
        let mut n = [0; 3];
        for a in 0..3 {
            let len = d.axis_len(a) as i64;
            let (m_lo, m_hi, s) = (
                margin[2 * a] as i64,
                margin[2 * a + 1] as i64,
                padding as i64,
            );
            let (lo, hi) = (
                self.offset[a] as i64,
                (self.offset[a] + self.dims.axis_len(a)) as i64,
            );
            let want_lo = (need.lo[a] - m_lo).clamp(0, len);
            let want_hi = (need.hi[a] + m_hi).clamp(0, len);
            let s = s.max((want_hi - want_lo) / GROWTH);
            let t = TILE as i64;
            let new_lo = if want_lo < lo || want_lo - lo > 2 * s {
                ((want_lo - s).max(0) / t) * t
            } else {
                lo
            };
            let new_hi = if want_hi > hi || hi - want_hi > 2 * s {
                (((want_hi + s) + t - 1) / t * t).min(len)
            } else {
                hi
            };
            // at least one tile (or the whole axis of a smaller box)
            let new_hi = new_hi.max((new_lo + t).min(len));
            let new_lo = new_lo.min(new_hi - 1);
            offset[a] = new_lo as usize;
            n[a] = (new_hi - new_lo) as usize;
        }
        Window {
            offset,
            dims: Dims::new(n[0], n[1], n[2]),
        }
    }
}

/// The slack of a side is at least this fraction (1/GROWTH) of the wanted extent along
/// its axis (`Window::fit`).
const GROWTH: i64 = 16;

/// A box of the box's cells, [lo, hi) per axis, that must be simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Need {
    pub lo: [i64; 3],
    pub hi: [i64; 3],
}

impl Default for Need {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Need {
    pub const EMPTY: Need = Need {
        lo: [i64::MAX; 3],
        hi: [i64::MIN; 3],
    };

    pub fn is_empty(&self) -> bool {
        (0..3).any(|a| self.lo[a] >= self.hi[a])
    }
}

/// What must be simulated, gathered by `Simulation::sparse_need`: as one box of cells
/// ([`Need`], the window's) or tile by tile ([`Tiles`], the window's tiles with gas).
pub trait NeedSink {
    /// Adds the cells [lo, hi) (box coordinates).
    fn add_cells(&mut self, lo: [i64; 3], hi: [i64; 3]);
    /// Adds the cells of `window` where some channel of `state` exceeds `tolerance` of
    /// its maximum.
    fn add_gas(&mut self, state: &GridState, window: &Window, tolerance: f32);
    /// Adds what particles at `x` moving at `v` cover over `dt` in the box `gp`, each
    /// grown by `reach` metres (their kernel and transfer radius).
    fn add_particles(&mut self, gp: &GridParams, x: &[Vec3], v: &[Vec3], dt: f32, reach: f32);

    /// Adds the cells that the world box [lo, hi] touches in the box `gp` (non-finite
    /// corners are ignored).
    fn add_world(&mut self, gp: &GridParams, lo: Vec3, hi: Vec3) {
        if !lo.is_finite() || !hi.is_finite() {
            return;
        }
        let (a, b) = (gp.to_grid(lo).floor(), gp.to_grid(hi).floor());
        let cap = |x: f32| x.clamp(-1e9, 1e9) as i64;
        self.add_cells(
            [cap(a.x), cap(a.y), cap(a.z)],
            [cap(b.x) + 1, cap(b.y) + 1, cap(b.z) + 1],
        );
    }
}

/// The thresholds of `add_gas`: per channel of `state`, `tolerance` of its maximum
/// magnitude (exact reductions: the same whatever the thread count); None for a channel
/// that is empty or not finite.
fn gas_thresholds(state: &GridState, tolerance: f32) -> Vec<Option<f32>> {
    state
        .scalars
        .iter()
        .map(|(_, f)| {
            let max = f
                .par_chunks(1 << 16)
                .map(|c| c.iter().fold(0.0f32, |m, x| m.max(x.abs())))
                .reduce(|| 0.0, f32::max);
            (!max.is_nan() && max > 0.0).then_some(tolerance * max)
        })
        .collect()
}

/// Whether the window's tiles without gas are held at the far field (`Tiles`): an
/// experimental switch, `GASFX_SPARSE_TILES=1`, while its fidelity and cost are measured
/// (docs/sparse.md); it becomes a grid parameter once it holds the dense runs' figures.
pub fn tiles_requested() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var("GASFX_SPARSE_TILES").is_ok_and(|v| v == "1"))
}

/// The tiles of a window that must be simulated (`tiles_requested`): 8³ tiles of the
/// window's cells (the last along an axis may be partial) holding gas, a particle's
/// reach, a source or an emitter, grown by a margin (`grow`). The others are held at the
/// far field's pressure and velocity (`GridSolver::set_tiles`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tiles {
    /// The window's first cell in the box, and its cells.
    pub offset: [usize; 3],
    pub dims: Dims,
    /// Tiles along each axis.
    pub n: [usize; 3],
    /// 1 where the tile is simulated, x fastest.
    pub on: Vec<u8>,
}

impl Tiles {
    /// No tile of `window` on yet.
    pub fn new(window: &Window) -> Self {
        let d = window.dims;
        let n = [
            d.nx.div_ceil(TILE),
            d.ny.div_ceil(TILE),
            d.nz.div_ceil(TILE),
        ];
        Self {
            offset: window.offset,
            dims: d,
            n,
            on: vec![0; n[0] * n[1] * n[2]],
        }
    }

    fn idx(&self, t: [usize; 3]) -> usize {
        t[0] + self.n[0] * (t[1] + self.n[1] * t[2])
    }

    /// Whether tile (ti, tj, tk) is held: inside the tile grid and not simulated.
    #[inline]
    pub fn tile_held(&self, ti: usize, tj: usize, tk: usize) -> bool {
        ti < self.n[0] && tj < self.n[1] && tk < self.n[2] && self.on[self.idx([ti, tj, tk])] == 0
    }

    /// Per tile, whether it or a tile beside it (across a face) is held: the tiles whose
    /// cells can have a held neighbour.
    pub fn near_held(&self) -> Vec<bool> {
        let n = self.n;
        (0..self.on.len())
            .map(|t| {
                let (i, j, k) = (t % n[0], (t / n[0]) % n[1], t / (n[0] * n[1]));
                let h = |i: Option<usize>, j: Option<usize>, k: Option<usize>| match (i, j, k) {
                    (Some(i), Some(j), Some(k)) => self.tile_held(i, j, k),
                    _ => false,
                };
                let (s, m) = (Some, |x: usize| x.checked_sub(1));
                h(s(i), s(j), s(k))
                    || h(m(i), s(j), s(k))
                    || h(s(i + 1), s(j), s(k))
                    || h(s(i), m(j), s(k))
                    || h(s(i), s(j + 1), s(k))
                    || h(s(i), s(j), m(k))
                    || h(s(i), s(j), s(k + 1))
            })
            .collect()
    }

    /// Whether the tile holding window cell (i, j, k) is simulated.
    #[inline]
    pub fn cell_on(&self, i: usize, j: usize, k: usize) -> bool {
        self.on[self.idx([i / TILE, j / TILE, k / TILE])] != 0
    }

    /// The tiles [lo, hi) of the window's tile grid that the window cells [lo, hi)
    /// (clamped to it) touch; None where they miss it.
    fn tile_range(&self, lo: [i64; 3], hi: [i64; 3]) -> Option<([usize; 3], [usize; 3])> {
        let mut a = [0; 3];
        let mut b = [0; 3];
        for x in 0..3 {
            let len = self.dims.axis_len(x) as i64;
            let (l, h) = (lo[x].clamp(0, len), hi[x].clamp(0, len));
            if l >= h {
                return None;
            }
            a[x] = l as usize / TILE;
            b[x] = (h as usize).div_ceil(TILE);
        }
        Some((a, b))
    }

    fn set_range(&mut self, (a, b): ([usize; 3], [usize; 3])) {
        for tk in a[2]..b[2] {
            for tj in a[1]..b[1] {
                let r = self.idx([0, tj, tk]);
                self.on[r + a[0]..r + b[0]].fill(1);
            }
        }
    }

    /// The tiles grown by `margin` cells on each side (−x, +x, −y, +y, −z, +z), in whole
    /// tiles (a tile at the least).
    pub fn grow(&mut self, margin: [usize; 6]) {
        let by: [usize; 6] = margin.map(|m| m.div_ceil(TILE).max(1));
        for a in 0..3 {
            let src = self.on.clone();
            let n = self.n;
            let step = [1, n[0], n[0] * n[1]][a];
            for (t, o) in self.on.iter_mut().enumerate() {
                if *o != 0 {
                    continue;
                }
                let x = [t % n[0], (t / n[0]) % n[1], t / (n[0] * n[1])][a];
                // a tile is on if one within `by` below it (which grows +) or above it
                // (which grows −) along a was
                let lo = x.saturating_sub(by[2 * a + 1]);
                let hi = (x + by[2 * a]).min(n[a] - 1);
                *o = u8::from((lo..=hi).any(|y| src[t - x * step + y * step] != 0));
            }
        }
    }

    /// The Poisson solver's input mask on the window: 0 solid, 1 fluid in a tile that is
    /// simulated, `HELD` in one that is not.
    pub fn input(&self, solid: &[u8]) -> Vec<u8> {
        let d = self.dims;
        let mut out = vec![0u8; d.len()];
        out.par_chunks_mut(d.slab())
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..d.ny {
                    for i in 0..d.nx {
                        let c = j * d.nx + i;
                        slab[c] = if solid[k * d.slab() + c] != 0 {
                            0
                        } else if self.cell_on(i, j, k) {
                            1
                        } else {
                            crate::sim::pressure::HELD
                        };
                    }
                }
            });
        out
    }
}

impl NeedSink for Tiles {
    fn add_cells(&mut self, lo: [i64; 3], hi: [i64; 3]) {
        let o = self.offset.map(|x| x as i64);
        if let Some(r) = self.tile_range(
            [lo[0] - o[0], lo[1] - o[1], lo[2] - o[2]],
            [hi[0] - o[0], hi[1] - o[1], hi[2] - o[2]],
        ) {
            self.set_range(r);
        }
    }

    fn add_gas(&mut self, state: &GridState, _window: &Window, tolerance: f32) {
        let d = state.dims;
        let th = gas_thresholds(state, tolerance);
        let n = self.n;
        // per tile, whether a channel exceeds its threshold in it (each tile its own)
        let on: Vec<u8> = (0..self.on.len())
            .into_par_iter()
            .map(|t| {
                let (ti, tj, tk) = (t % n[0], (t / n[0]) % n[1], t / (n[0] * n[1]));
                let (i0, i1) = (ti * TILE, ((ti + 1) * TILE).min(d.nx));
                let hit = state.scalars.iter().zip(&th).any(|((_, f), th)| {
                    let Some(th) = *th else { return false };
                    (tk * TILE..((tk + 1) * TILE).min(d.nz)).any(|k| {
                        (tj * TILE..((tj + 1) * TILE).min(d.ny)).any(|j| {
                            let c = d.idx(0, j, k);
                            f[c + i0..c + i1].iter().any(|x| x.abs() > th)
                        })
                    })
                });
                u8::from(hit)
            })
            .collect();
        for (o, g) in self.on.iter_mut().zip(on) {
            *o |= g;
        }
    }

    fn add_particles(&mut self, gp: &GridParams, x: &[Vec3], v: &[Vec3], dt: f32, reach: f32) {
        for (x, v) in x.iter().zip(v) {
            let y = *x + *v * dt;
            self.add_world(gp, x.min(y) - reach, x.max(y) + reach);
        }
    }
}

impl NeedSink for Need {
    /// Adds the cells [lo, hi).
    fn add_cells(&mut self, lo: [i64; 3], hi: [i64; 3]) {
        for a in 0..3 {
            if lo[a] < hi[a] {
                self.lo[a] = self.lo[a].min(lo[a]);
                self.hi[a] = self.hi[a].max(hi[a]);
            }
        }
    }

    /// Adds the cells of `window` (coordinates of its grid) where some channel of
    /// `state` exceeds `tolerance` of its maximum. Independent of the thread count: the
    /// maxima and the per-slab extents are exact reductions.
    fn add_gas(&mut self, state: &GridState, window: &Window, tolerance: f32) {
        let d = state.dims;
        let th = gas_thresholds(state, tolerance);
        for ((_, f), th) in state.scalars.iter().zip(th) {
            let Some(th) = th else { continue };
            let slabs: Vec<Option<[usize; 4]>> = f
                .par_chunks(d.slab())
                .map(|slab| {
                    let mut e: Option<[usize; 4]> = None;
                    for (j, row) in slab.chunks(d.nx).enumerate() {
                        let Some(i0) = row.iter().position(|x| x.abs() > th) else {
                            continue;
                        };
                        let i1 = row.iter().rposition(|x| x.abs() > th).unwrap_or(i0);
                        e = Some(match e {
                            None => [i0, i1, j, j],
                            Some([a, b, c, _]) => [a.min(i0), b.max(i1), c, j],
                        });
                    }
                    e
                })
                .collect();
            let o = window.offset.map(|x| x as i64);
            for (k, e) in slabs.iter().enumerate() {
                if let Some([i0, i1, j0, j1]) = *e {
                    let k = k as i64;
                    self.add_cells(
                        [o[0] + i0 as i64, o[1] + j0 as i64, o[2] + k],
                        [o[0] + i1 as i64 + 1, o[1] + j1 as i64 + 1, o[2] + k + 1],
                    );
                }
            }
        }
    }

    /// Adds what particles at `x` moving at `v` cover over `dt` in the box `gp`, each
    /// grown by `reach` metres (their kernel and transfer radius).
    fn add_particles(&mut self, gp: &GridParams, x: &[Vec3], v: &[Vec3], dt: f32, reach: f32) {
        if x.is_empty() {
            return;
        }
        let (lo, hi) = x
            .par_iter()
            .zip(v.par_iter())
            .map(|(x, v)| {
                let y = *x + *v * dt;
                (x.min(y), x.max(y))
            })
            .reduce(
                || (Vec3::INFINITY, Vec3::NEG_INFINITY),
                |(a, b), (c, e)| (a.min(c), b.max(e)),
            );
        self.add_world(gp, lo - reach, hi + reach);
    }
}

/// Copies the cells [lo, hi) (box coordinates) of an array laid out as `sd` from box cell
/// `so` into one laid out as `dd` from `doff`.
#[allow(clippy::too_many_arguments)]
fn copy_region(
    src: &[f32],
    sd: Dims,
    so: [usize; 3],
    dst: &mut [f32],
    dd: Dims,
    doff: [usize; 3],
    lo: [usize; 3],
    hi: [usize; 3],
) {
    if (0..3).any(|a| lo[a] >= hi[a]) {
        return;
    }
    let run = hi[0] - lo[0];
    dst.par_chunks_mut(dd.slab())
        .enumerate()
        .for_each(|(kd, slab)| {
            let k = kd + doff[2];
            if k < lo[2] || k >= hi[2] {
                return;
            }
            for j in lo[1]..hi[1] {
                let s = sd.idx(lo[0] - so[0], j - so[1], k - so[2]);
                let t = (j - doff[1]) * dd.nx + (lo[0] - doff[0]);
                slab[t..t + run].copy_from_slice(&src[s..s + run]);
            }
        });
}

/// The state `s` (on window `from`) moved onto window `to`: the velocities, pressure,
/// channels and the frame's effective pressure where the two overlap; zero (still air,
/// no gas) where `to` is new. Solids and the queues are left empty for
/// the caller to build for the new window. Each old field is freed once copied (the new
/// ones are zeroed allocations, physical only where written), so a resize holds one
/// field twice at a time, not the whole state.
pub fn resize(mut s: GridState, from: &Window, to: &Window) -> GridState {
    let fire = !s.burnt.is_empty();
    (s.solid, s.burnt) = Default::default();
    let mut n = GridState::with_fire(to.dims, fire);
    let end = |w: &Window, a: usize| w.offset[a] + w.dims.axis_len(a);
    let lo: [usize; 3] = std::array::from_fn(|a| from.offset[a].max(to.offset[a]));
    let hi: [usize; 3] = std::array::from_fn(|a| end(from, a).min(end(to, a)));
    let cells = |src: &mut Vec<f32>, dst: &mut [f32]| {
        copy_region(src, from.dims, from.offset, dst, to.dims, to.offset, lo, hi);
        *src = Vec::new();
    };
    cells(&mut s.pressure, &mut n.pressure);
    // (the step's lists of cells, effective pressure and divergence targets, are empty
    // between steps, where a window changes)
    debug_assert!(s.effective_pressure.is_empty() && s.divergence_target.is_empty());
    for ((_, a), (_, b)) in s.scalars.iter_mut().zip(n.scalars.iter_mut()) {
        cells(a, b);
    }
    for axis in 0..3 {
        let mut fhi = hi;
        if hi[axis] > lo[axis] {
            fhi[axis] += 1; // the upper face of the last cell
        }
        copy_region(
            s.face_array(axis),
            from.dims.face(axis),
            from.offset,
            n.face_array_mut(axis),
            to.dims.face(axis),
            to.offset,
            lo,
            fhi,
        );
        *s.face_array_mut(axis) = Vec::new();
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::channels::Channel;

    #[test]
    fn a_window_grows_past_its_need_by_the_slack_and_shrinks_only_past_twice_it() {
        let d = Dims::new(256, 256, 256);
        let w = Window {
            offset: [64, 0, 64],
            dims: Dims::new(64, 64, 64),
        };
        // need inside the window, margin included: unchanged
        let mut need = Need::EMPTY;
        need.add_cells([72, 8, 72], [112, 40, 112]);
        assert_eq!(w.fit(&need, d, [MARGIN; 6], PADDING), w);
        // the need passes +y: that side grows to need + margin + slack, on a tile edge
        need.add_cells([72, 8, 72], [112, 60, 112]);
        let g = w.fit(&need, d, [MARGIN; 6], PADDING);
        assert_eq!(
            (g.offset, g.dims.ny),
            ([64, 0, 64], (60 + MARGIN + PADDING).div_ceil(TILE) * TILE)
        );
        // far from +x and -x: both shrink, to the slack
        let mut small = Need::EMPTY;
        small.add_cells([100, 8, 80], [106, 40, 100]);
        let wide = Window {
            offset: [32, 0, 64],
            dims: Dims::new(96, 64, 64),
        };
        let s = wide.fit(&small, d, [MARGIN; 6], PADDING);
        assert_eq!(s.offset[0], (100 - MARGIN - PADDING) / TILE * TILE);
        assert_eq!(
            s.offset[0] + s.dims.nx,
            128,
            "the +x side stays within 2 slacks"
        );
        // clamped to the box, and never empty
        let mut edge = Need::EMPTY;
        edge.add_cells([-50, 250, 0], [3, 300, 1]);
        let e = w.fit(&edge, d, [MARGIN; 6], PADDING);
        assert!(e.fits(d));
        let forged = Window {
            offset: [usize::MAX - 7, 0, 0],
            dims: Dims::new(16, 8, 8),
        };
        assert!(!forged.fits(d), "an offset that wraps is refused");
        assert_eq!((e.offset[0], e.offset[1] + e.dims.ny), (0, 256));
        assert_eq!(w.fit(&Need::EMPTY, d, [MARGIN; 6], PADDING), w);
    }

    /// A window that grows with a long column of gas takes a sixteenth of the column as
    /// its slack, so growing it tile by tile resizes it O(log) times, not O(n).
    #[test]
    fn a_growing_window_takes_slack_in_proportion_and_resizes_rarely() {
        let d = Dims::new(64, 1024, 64);
        let mut w = Window {
            offset: [0, 0, 0],
            dims: Dims::new(64, 8, 64),
        };
        let mut resizes = 0;
        for top in (8..=960).step_by(8) {
            let mut need = Need::EMPTY;
            need.add_cells([8, 0, 8], [56, top, 56]);
            let g = w.fit(&need, d, [0; 6], PADDING);
            assert!(g.dims.ny as i64 >= top, "the window holds the need");
            if g != w {
                resizes += 1;
                let slack = g.dims.ny as i64 - top;
                assert!(
                    slack >= (top / 16).max(PADDING as i64),
                    "slack {slack} at {top}"
                );
            }
            w = g;
        }
        // a fixed 8-cell slack would resize at every other step: 60 times
        assert!(resizes <= 40, "{resizes} resizes");
        assert!(resizes >= 10, "{resizes} resizes");
        eprintln!("{resizes} resizes");
    }

    #[test]
    fn resizing_keeps_the_overlap_bit_for_bit_and_starts_new_cells_still_and_empty() {
        let from = Window {
            offset: [8, 0, 16],
            dims: Dims::new(16, 8, 8),
        };
        let to = Window {
            offset: [16, 0, 8],
            dims: Dims::new(16, 16, 16),
        };
        let mut s = GridState::new(from.dims);
        let val = |i: usize, j: usize, k: usize| (i * 10_000 + j * 100 + k) as f32;
        let fd = from.dims;
        for c in 0..fd.len() {
            let (i, j, k) = fd.ijk(c);
            s.scalars[Channel::Smoke][c] = val(i + 8, j, k + 16);
        }
        for axis in 0..3 {
            let d = fd.face(axis);
            for c in 0..d.len() {
                let (i, j, k) = d.ijk(c);
                s.face_array_mut(axis)[c] = val(i + 8, j, k + 16) + axis as f32 * 0.25;
            }
        }
        let n = resize(s, &from, &to);
        let td = to.dims;
        for c in 0..td.len() {
            let (i, j, k) = td.ijk(c);
            let (bi, bj, bk) = (i + 16, j, k + 8);
            let inside = bi < 24 && bj < 8 && (16..24).contains(&bk);
            let want = if inside { val(bi, bj, bk) } else { 0.0 };
            assert_eq!(n.scalars[Channel::Smoke][c], want, "cell {i} {j} {k}");
        }
        // a u face on the old window's +x side (box face 24) is kept; one past it is new
        let u = |i: usize, j: usize, k: usize| n.u[td.face(0).idx(i, j, k)];
        assert_eq!(u(8, 3, 9), val(24, 3, 17));
        assert_eq!(u(9, 3, 9), 0.0);
        // a w face on the old window's -z side (box face 16)
        assert_eq!(n.w[td.face(2).idx(2, 1, 8)], val(18, 1, 16) + 0.5);
        assert_eq!(n.w[td.face(2).idx(2, 1, 7)], 0.0);
    }

    #[test]
    fn window_sides_inside_the_box_are_open_and_the_box_sides_keep_theirs() {
        let mut gp = GridParams::new(Dims::new(64, 64, 64), 0.1);
        gp.boundary = [Boundary::Closed; 6];
        let w = Window {
            offset: [0, 8, 32],
            dims: Dims::new(64, 16, 32),
        };
        let p = w.params(&gp);
        use Boundary::{Closed, Open};
        assert_eq!(p.boundary, [Closed, Closed, Open, Open, Open, Closed]);
        assert_eq!(p.origin, Vec3::new(0.0, 0.8, 3.2));
        assert_eq!(p.dims, w.dims);
    }
}
