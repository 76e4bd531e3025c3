//! Where a simulation has something to simulate: the 8³-cell tiles that hold gas (a
//! channel above a tolerance of its maximum), moving air (a face speed above a tolerance
//! of the fastest), a particle or a grid source, grown by one tile on every side (gas
//! moves at most a tile a step at the CFL numbers of the shipped scenes). This is what a
//! tiled sparse grid would store and step (issue 18); measured here on the dense grid,
//! for `gasfx bench`.

use super::active;
use super::field::Dims;
pub use super::field::TILE;
use super::grid::{GridParams, GridState};
use super::setup::GridSource;
use glam::Vec3;

/// Which tiles of a grid are active.
#[derive(Debug, Clone, PartialEq)]
pub struct Activity {
    pub dims: Dims,
    /// Tiles along each axis (the last may be partial).
    pub tiles: [usize; 3],
    pub active: Vec<bool>,
}

/// Relative tolerances: a channel's value and a face's speed against their maxima.
pub const GAS_TOLERANCE: f32 = 1e-4;
pub const SPEED_TOLERANCE: f32 = 1e-3;

impl Activity {
    /// The active tiles of a grid state `g` laid out on `gp`, with the particles at
    /// `particles` and the grid sources active at time `t` (`air`: moving air counts
    /// too, not only gas, particles and sources). `Simulation::activity` asks it of a
    /// simulation's last frame.
    pub fn of(
        g: &GridState,
        gp: &GridParams,
        particles: &[Vec3],
        sources: &[GridSource],
        t: f32,
        air: bool,
    ) -> Activity {
        let d = g.dims;
        let tiles = [d.nx, d.ny, d.nz].map(|n| n.div_ceil(TILE));
        let mut seed = vec![false; tiles[0] * tiles[1] * tiles[2]];
        let tile_of = |i: usize, j: usize, k: usize| {
            (i / TILE) + tiles[0] * ((j / TILE) + tiles[1] * (k / TILE))
        };
        for (_, f) in g.scalars.iter() {
            let max = f.iter().fold(0.0f32, |m, &x| m.max(x.abs()));
            if max > 0.0 {
                for (c, &x) in f.iter().enumerate() {
                    if x.abs() > GAS_TOLERANCE * max {
                        let (i, j, k) = d.ijk(c);
                        seed[tile_of(i, j, k)] = true;
                    }
                }
            }
        }
        for axis in (0..3).filter(|_| air) {
            let f = g.face_array(axis);
            let fd = d.face(axis);
            let max = f.iter().fold(0.0f32, |m, &x| m.max(x.abs()));
            if max > 0.0 {
                for (c, &x) in f.iter().enumerate() {
                    if x.abs() > SPEED_TOLERANCE * max {
                        let (i, j, k) = fd.ijk(c);
                        seed[tile_of(i.min(d.nx - 1), j.min(d.ny - 1), k.min(d.nz - 1))] = true;
                    }
                }
            }
        }
        for x in particles {
            let q = gp.to_grid(*x).floor();
            let at = |v: f32, n: usize| (v.max(0.0) as usize).min(n - 1);
            seed[tile_of(at(q.x, d.nx), at(q.y, d.ny), at(q.z, d.nz))] = true;
        }
        for s in sources.iter().filter(|s| active(t, s.start, s.end)) {
            for c in 0..d.len() {
                let (i, j, k) = d.ijk(c);
                if s.shape.contains(gp.cell_center(i, j, k)) {
                    seed[tile_of(i, j, k)] = true;
                }
            }
        }
        // grown by one tile
        let mut active = seed.clone();
        for tk in 0..tiles[2] {
            for tj in 0..tiles[1] {
                for ti in 0..tiles[0] {
                    if !seed[ti + tiles[0] * (tj + tiles[1] * tk)] {
                        continue;
                    }
                    for ok in tk.saturating_sub(1)..=(tk + 1).min(tiles[2] - 1) {
                        for oj in tj.saturating_sub(1)..=(tj + 1).min(tiles[1] - 1) {
                            for oi in ti.saturating_sub(1)..=(ti + 1).min(tiles[0] - 1) {
                                active[oi + tiles[0] * (oj + tiles[1] * ok)] = true;
                            }
                        }
                    }
                }
            }
        }
        Activity {
            dims: d,
            tiles,
            active,
        }
    }

    /// Cells in the active tiles (partial tiles at the far sides counted as they are).
    pub fn active_cells(&self) -> usize {
        let [tx, ty, _] = self.tiles;
        let d = self.dims;
        let span = |t: usize, n: usize| (n - t * TILE).min(TILE);
        self.active
            .iter()
            .enumerate()
            .filter(|(_, a)| **a)
            .map(|(t, _)| {
                let (i, j, k) = (t % tx, (t / tx) % ty, t / (tx * ty));
                span(i, d.nx) * span(j, d.ny) * span(k, d.nz)
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::channels::Channel;
    use crate::sim::grid::GridParams;
    use crate::sim::world::{Simulation, SimulationSetup};

    #[test]
    fn a_blob_activates_its_tile_and_its_neighbours_and_nothing_else() {
        let d = Dims::new(40, 32, 24);
        let setup = SimulationSetup::grid_only(GridParams::new(d, 0.01));
        let mut sim = Simulation::new(setup);
        assert_eq!(
            sim.activity(true).active_cells(),
            0,
            "an empty box has nothing"
        );
        // one smoky cell in tile (2, 1, 1); a far faint one below the tolerance
        sim.grid.scalars[Channel::Smoke][d.idx(20, 12, 10)] = 1.0;
        sim.grid.scalars[Channel::Smoke][d.idx(1, 1, 1)] = 1e-5;
        let a = sim.activity(true);
        assert_eq!(a.tiles, [5, 4, 3]);
        assert_eq!(a.active.iter().filter(|x| **x).count(), 27, "3×3×3 tiles");
        assert_eq!(a.active_cells(), 27 * 512);
        // a corner cell: its tile (4, 3, 2) and the 7 others of the 2×2×2 block the box
        // leaves, 2 of which the first blob already has
        sim.grid.scalars[Channel::Smoke][d.idx(39, 31, 23)] = 1.0;
        let b = sim.activity(true);
        assert_eq!(b.active.iter().filter(|x| **x).count(), 27 + 8 - 2);
        // a box that is not a multiple of the tile: 20 cells are 8 + 8 + 4
        let odd = Activity {
            dims: Dims::new(20, 8, 8),
            tiles: [3, 1, 1],
            active: vec![false, false, true],
        };
        assert_eq!(odd.active_cells(), 4 * 8 * 8);
    }
}
