//! The far field of a sparse window (issue 29 item 2): the air outside the window moves
//! on a coarse MAC grid over the whole box, cells of `factor`³ of the box's (at most
//! `MAX_COARSE` along an axis), and takes part in every projection. Each grid step the
//! coarse air is advected through itself (semi-Lagrangian) and dragged by the wind like
//! the window's air; at the projection the coarse faces the window covers take the mean
//! of its faces (`blend`), the box's Poisson problem is solved on the coarse grid with the
//! box's own sides (closed walls carry no flow, open sides p = 0) and the coarse air is
//! made divergence-free with it; the window's sides inside the box then take that
//! pressure as their ghost values (Dirichlet p = P beyond the face instead of 0); after
//! the window's projection its faces are blended in again. Air the window pushes out so
//! has to make room in the box, and keeps moving, as in a dense run, instead of
//! vanishing into a reservoir of still air at ambient pressure; cells a growing window
//! takes in start from the far air's velocity there (`fill_new`), and the far air's
//! momentum counts in the frame's stats; it flows around the box's still obstacles (a
//! coarse cell whose centre lies in one is solid); the turbulence pushes it as it does
//! the window's air. Left out: moving solids outside the window, and detail finer than
//! a coarse cell (the window's padding keeps its sides a tile or more from the gas). Every loop is serial or split into fixed chunks summed in
//! order: the same bits for any thread count; the coarse pressure is solved from zero
//! each step and the coarse velocity is part of a checkpoint, so a resumed run is the
//! same run.

use super::*;
use crate::sim::advect::{Layout, axis_stencils, sample, sample_axes};
use crate::sim::field::Dims;
use crate::sim::pressure::{HELD, PoissonSolver, SolveParams};
use crate::sim::shapes::Shape;
use crate::sim::tiles::TILE;
use crate::sim::window::Tiles;
use rayon::prelude::*;

/// The coarse grid's longest axis is at most this many cells.
const MAX_COARSE: usize = 48;

#[derive(Debug, Clone)]
pub struct FarField {
    /// Box cells per coarse cell, along every axis.
    factor: usize,
    coarse: Dims,
    /// The box's min corner and the coarse cells' side, metres (where the force
    /// fields, which are the box's, act on the far air).
    origin: glam::Vec3,
    cdx: f32,
    /// The window: its first cell in the box and its cells.
    offset: [usize; 3],
    window: Dims,
    /// Which of the window's sides (−x, +x, −y, +y, −z, +z) lie inside the box: theirs
    /// are the ghosts the coarse solve gives.
    inner: [bool; 6],
    solver: PoissonSolver,
    rhs: Vec<f32>,
    p: Vec<f32>,
    /// Per side, the ghost pressure beyond each of its cells, row-major over the side's
    /// two other axes (the lower one fastest); empty for sides on the box.
    ghosts: [Vec<f32>; 6],
    /// The coarse air's velocity over the whole box (face arrays), kept from step to
    /// step: outside the window it is the far air's own (its inertia), inside it the
    /// window's, restricted.
    vel: [Vec<f32>; 3],
    /// Advection's results, scratch and stencil bases.
    tmp: [Vec<f32>; 4],
    bases: Vec<u32>,
    /// Which of the box's sides are open (p = 0) and which closed (no flow).
    box_open: [bool; 6],
    /// Per axis, the coarse faces that carry no flow, on the box's closed sides and
    /// against its still obstacles, as runs (first face, count: `faces::blocked_runs`).
    blocked: [Vec<(u32, u32)>; 3],
    /// Momentum of the air outside the window per unit cell mass, after the last step.
    pub outside: [f64; 3],
    /// Seconds the last projection spent on it (its share of the `projection` stage).
    pub seconds: f64,
}

impl FarField {
    /// For a window of `window` cells from cell `offset` of the box of `box_`; None when
    /// the window is the whole box (no side of it lies inside the box).
    /// `still`: the box's obstacles that do not move, which the far air flows around (a
    /// coarse cell whose centre lies in one is solid).
    pub fn new(
        box_: &GridParams,
        offset: [usize; 3],
        window: Dims,
        still: Option<&Shape>,
    ) -> Option<Self> {
        let inner = inner_sides(box_.dims, offset, window)?;
        let (factor, coarse) = coarse_grid(box_.dims);
        let solid = match still {
            Some(shape) => {
                let mut cp = GridParams::new(coarse, box_.dx * factor as f32);
                cp.origin = box_.origin;
                solid_mask(&cp, shape)
            }
            None => vec![0; coarse.len()],
        };
        let fluid: Vec<u8> = solid.iter().map(|&s| u8::from(s == 0)).collect();
        // its CG vectors are lent by the advection's temporaries at each solve (`apply`)
        let solver = PoissonSolver::lent(coarse, &fluid, box_.open_sides());
        let closed = box_.open_sides().map(|o| !o);
        let mut scratch = Vec::new();
        let blocked = [0, 1, 2].map(|a| blocked_runs(coarse, a, &solid, closed, &mut scratch));
        let ghosts = ghost_arrays(window, inner);
        Some(Self {
            factor,
            coarse,
            origin: box_.origin,
            cdx: box_.dx * factor as f32,
            offset,
            window,
            inner,
            solver,
            rhs: vec![0.0; coarse.len()],
            p: vec![0.0; coarse.len()],
            ghosts,
            vel: [0, 1, 2].map(|a| vec![0.0; coarse.face(a).len()]),
            tmp: std::array::from_fn(|_| Vec::new()),
            bases: vec![0; (0..3).map(|a| coarse.face(a).len()).max().unwrap_or(0)],
            box_open: box_.open_sides(),
            blocked,
            outside: [0.0; 3],
            seconds: 0.0,
        })
    }

    /// The same far air around another window of the box (None: the window is the
    /// whole box; a window that leaves some of it out again starts from still air).
    pub fn retarget(mut self, box_: &GridParams, offset: [usize; 3], window: Dims) -> Option<Self> {
        self.inner = inner_sides(box_.dims, offset, window)?;
        self.offset = offset;
        self.window = window;
        self.ghosts = ghost_arrays(window, self.inner);
        Some(self)
    }

    /// The lengths of the coarse velocity's arrays for a window of the box of `box_`,
    /// where it has a far field (`new` would give one).
    pub fn lengths(box_: &GridParams, offset: [usize; 3], window: Dims) -> Option<[usize; 3]> {
        inner_sides(box_.dims, offset, window)?;
        let c = coarse_grid(box_.dims).1;
        Some([0, 1, 2].map(|a| c.face(a).len()))
    }

    /// The coarse velocity's face arrays (u, v, w).
    pub fn velocity(&self) -> [&[f32]; 3] {
        [&self.vel[0], &self.vel[1], &self.vel[2]]
    }

    /// Sets the coarse velocity (a checkpoint's: the lengths `lengths` gives).
    pub fn set_velocity(&mut self, v: [Vec<f32>; 3]) {
        assert!(
            (0..3).all(|a| v[a].len() == self.vel[a].len()),
            "far field: a velocity of other lengths"
        );
        self.vel = v;
    }

    /// Bytes it holds, its advection's temporaries counted at the size they take (they
    /// are made at the first step): the same count whatever the run's history.
    pub fn bytes(&self) -> usize {
        let floats = |v: &[Vec<f32>]| 4 * v.iter().map(Vec::len).sum::<usize>();
        let faces = |a: usize| self.coarse.face(a).len();
        // the three new components, the scratch (the largest face array) and the bases
        let room = faces(0).max(faces(1)).max(faces(2));
        let tmp = 4 * (faces(0) + faces(1) + faces(2) + room + self.bases.len());
        self.solver.bytes()
            + 4 * (self.rhs.len() + self.p.len())
            + floats(&self.ghosts)
            + floats(&self.vel)
            + tmp
    }

    /// The far air's step up to the window's projection: advected, the window's velocity
    /// before the projection blended in, projected on the coarse grid (the window's
    /// divergence targets, `s.divergence_target`, included); then the window's sides'
    /// ghosts from the coarse pressure, added to the window's right-hand side `rhs` of
    /// `A p = rhs` (`GridSolver::projection_rhs`): a Dirichlet value g beyond a cell's
    /// face makes it `A p = rhs + g` there.
    /// With `held` (the Poisson solver's input mask, `HELD` at the window's cells held
    /// at the far field, `GridSolver::set_tiles`), each fluid cell beside held ones
    /// takes their pressure as its ghosts too.
    pub(super) fn apply(
        &mut self,
        rhs: &mut [f32],
        s: &GridState,
        fluid: &[u8],
        held: Option<(&[u8], &Tiles)>,
        (dx, dt): (f32, f32),
        solve: SolveParams,
    ) {
        let scale = dt / dx;
        self.advect(scale);
        self.blend(s);
        self.coarse_rhs(&s.divergence_target, dx, dt);
        // cold: the same ghosts whatever the run's history (a resumed run's too)
        self.p.iter_mut().for_each(|v| *v = 0.0);
        // the advection's temporaries hold the old velocity, free until the next step:
        // the solve's CG vectors
        let n = self.coarse.len();
        let [t0, t1, t2, t3] = &mut self.tmp;
        for t in [&mut *t0, &mut *t1, &mut *t2, &mut *t3] {
            t.resize(n, 0.0);
        }
        self.solver
            .solve_lent(&mut self.rhs, &mut self.p, solve, [t0, t1, t2, t3]);
        self.subtract_gradient(scale);
        self.fill_ghosts();
        let d = self.window;
        for side in 0..6 {
            if !self.inner[side] {
                continue;
            }
            let g = &self.ghosts[side];
            for_side_cells(d, side, |n, c| {
                if fluid[c] != 0 {
                    rhs[c] += g[n];
                }
            });
        }
        if let Some((held, tiles)) = held {
            let me = &*self;
            let near = tiles.near_held();
            let tn = tiles.n;
            rhs.par_chunks_mut(d.slab())
                .enumerate()
                .for_each(|(k, slab)| {
                    for j in 0..d.ny {
                        for i in 0..d.nx {
                            // only the tiles beside a held one have held neighbours
                            let t = i / TILE + tn[0] * (j / TILE + tn[1] * (k / TILE));
                            if !near[t] {
                                continue;
                            }
                            let c = d.idx(i, j, k);
                            if fluid[c] == 0 {
                                continue;
                            }
                            for n in d.neighbours(c).into_iter().flatten() {
                                if held[n] == HELD {
                                    slab[c - k * d.slab()] += me.cell_pressure(n);
                                }
                            }
                        }
                    }
                });
        }
    }

    /// The coarse pressure of the last projection at the centre of window cell `c`.
    #[inline]
    pub(super) fn cell_pressure(&self, c: usize) -> f32 {
        let (i, j, k) = self.window.ijk(c);
        let off = self.offset;
        let at = glam::Vec3::new(
            (off[0] + i) as f32 + 0.5,
            (off[1] + j) as f32 + 0.5,
            (off[2] + k) as f32 + 0.5,
        ) / self.factor as f32;
        sample(&self.p, Layout::cells(self.coarse), at)
    }

    /// The faces of the window that no fluid cell has and a held cell does (`held`: the
    /// Poisson solver's input mask) take the far air's velocity there, as the faces of
    /// a grown window's new cells do (`fill_new`).
    pub(super) fn fill_held(&self, s: &mut GridState, held: &[u8], tiles: &Tiles) {
        let w = self.window;
        let near = tiles.near_held();
        let tn = tiles.n;
        // whether the row of window cells (j, k) along x crosses a tile beside a held one
        let near_row = |j: usize, k: usize| {
            let r = tn[0] * (j / TILE + tn[1] * (k / TILE));
            near[r..r + tn[0]].iter().any(|&n| n)
        };
        self.fill_faces(s, self.offset, w, |a, j, k, want| {
            // the rows of cells below and above the face row along a (None outside); a
            // face is wanted where neither is fluid and one is held
            let (lo, hi) = if a == 0 {
                (Some((j, k)), Some((j, k)))
            } else {
                let x = [0, j, k][a];
                let at = |x: usize| if a == 1 { (x, k) } else { (j, x) };
                (x.checked_sub(1).map(at), (x < w.axis_len(a)).then(|| at(x)))
            };
            if !lo.is_some_and(|(j, k)| near_row(j, k)) && !hi.is_some_and(|(j, k)| near_row(j, k))
            {
                return false;
            }
            let cells = |r: Option<(usize, usize)>| r.map(|(j, k)| &held[w.idx(0, j, k)..][..w.nx]);
            let (lo, hi) = (cells(lo), cells(hi));
            let put = |l: Option<u8>, h: Option<u8>| {
                let (l, h) = (l.unwrap_or(0), h.unwrap_or(0));
                (l == HELD || h == HELD) && l != 1 && h != 1
            };
            if a == 0 {
                // face i lies between cells i − 1 and i
                let row = hi.unwrap_or(&[]);
                for (i, o) in want.iter_mut().enumerate() {
                    let l = i.checked_sub(1).map(|x| row[x]);
                    *o = put(l, row.get(i).copied());
                }
            } else {
                for (i, o) in want.iter_mut().enumerate() {
                    *o = put(lo.map(|r| r[i]), hi.map(|r| r[i]));
                }
            }
            true
        });
    }

    /// The faces of a window at `offset` that `want(a, j, k, mask)` marks in `mask` (one
    /// flag per face of row (j, k) of `window.face(a)`; it returns false for a row
    /// without any) take the far air's velocity there (the coarse faces' trilinear
    /// sample; per row the stencils along x are shared, the same values as a sample each).
    fn fill_faces(
        &self,
        s: &mut GridState,
        offset: [usize; 3],
        window: Dims,
        want: impl Fn(usize, usize, usize, &mut [bool]) -> bool + Sync,
    ) {
        let f = self.factor as f32;
        for a in 0..3 {
            let l = Layout::face(self.coarse, a);
            let fd = window.face(a);
            let u = &self.vel[a];
            // a face's box position: its cell's centre, less half a cell along a, in
            // coarse grid-space units (what `sample` divides by the factor)
            let coords = |x: usize, n: usize| {
                axis_stencils(
                    l,
                    x,
                    (0..n).map(move |i| {
                        let c = (offset[x] + i) as f32 + if x == a { 0.0 } else { 0.5 };
                        c / f
                    }),
                )
            };
            let (sx, sy, sz) = (coords(0, fd.nx), coords(1, fd.ny), coords(2, fd.nz));
            s.face_array_mut(a)
                .par_chunks_mut(fd.slab())
                .enumerate()
                .for_each_init(
                    || vec![false; fd.nx],
                    |mask, (k, slab)| {
                        for j in 0..fd.ny {
                            if !want(a, j, k, mask) {
                                continue;
                            }
                            let row = &mut slab[j * fd.nx..(j + 1) * fd.nx];
                            for (i, (o, &m)) in row.iter_mut().zip(mask.iter()).enumerate() {
                                if m {
                                    *o = sample_axes(u, l, sx[i], sy[j], sz[k]);
                                }
                            }
                        }
                    },
                );
        }
    }

    /// The ghost pressure beyond cell `c` of the window across side `side`, 0 for a side
    /// on the box (its own p = 0 where open).
    #[inline]
    pub(super) fn ghost(&self, side: usize, c: usize) -> f32 {
        if !self.inner[side] {
            return 0.0;
        }
        let (i, j, k) = self.window.ijk(c);
        let n = match side / 2 {
            0 => j + k * self.window.ny,
            1 => i + k * self.window.nx,
            _ => i + j * self.window.nx,
        };
        self.ghosts[side][n]
    }

    /// Each inner side's ghosts: the coarse pressure at the centre of the cell beyond.
    fn fill_ghosts(&mut self) {
        let (f, w, off) = (self.factor as f32, self.window, self.offset);
        let l = Layout::cells(self.coarse);
        let p = &self.p;
        for (side, g) in self.ghosts.iter_mut().enumerate() {
            if !self.inner[side] {
                continue;
            }
            let (a, upper) = (side / 2, side % 2 == 1);
            for_side_cells(w, side, |n, c| {
                let (i, j, k) = w.ijk(c);
                let mut b = [
                    (off[0] + i) as f32,
                    (off[1] + j) as f32,
                    (off[2] + k) as f32,
                ];
                b[a] += if upper { 1.0 } else { -1.0 };
                // box cell centre (b + ½) in coarse grid-space units
                let at = glam::Vec3::new(b[0] + 0.5, b[1] + 0.5, b[2] + 0.5) / f;
                g[n] = sample(p, l, at);
            });
        }
    }
}

/// Which of a window's sides (−x, +x, −y, +y, −z, +z) lie inside the box of `bd` cells;
/// None where none does (the window is the whole box).
fn inner_sides(bd: Dims, offset: [usize; 3], window: Dims) -> Option<[bool; 6]> {
    let inner: [bool; 6] = std::array::from_fn(|s| {
        let a = s / 2;
        if s % 2 == 0 {
            offset[a] > 0
        } else {
            offset[a] + window.axis_len(a) < bd.axis_len(a)
        }
    });
    inner.iter().any(|&i| i).then_some(inner)
}

/// The coarse grid over a box of `bd` cells: box cells per coarse cell (at least 2) and
/// its cells (the last along an axis may reach past the box's side).
fn coarse_grid(bd: Dims) -> (usize, Dims) {
    let longest = (0..3).map(|a| bd.axis_len(a)).max().unwrap_or(1);
    let factor = longest.div_ceil(MAX_COARSE).max(2);
    let c = |a: usize| bd.axis_len(a).div_ceil(factor).max(2);
    (factor, Dims::new(c(0), c(1), c(2)))
}

/// A ghost value per cell of each inner side of a window of `window` cells.
fn ghost_arrays(window: Dims, inner: [bool; 6]) -> [Vec<f32>; 6] {
    std::array::from_fn(|s| {
        if inner[s] {
            vec![0.0; side_len(window, s / 2)]
        } else {
            Vec::new()
        }
    })
}

/// Cells of a side of a `d`-cell grid (its two other axes' extent).
fn side_len(d: Dims, axis: usize) -> usize {
    match axis {
        0 => d.ny * d.nz,
        1 => d.nx * d.nz,
        _ => d.nx * d.ny,
    }
}

/// Calls `f(n, c)` for each cell `c` next to side `side` of a `d`-cell grid, `n` its
/// index along the side (row-major over the two other axes, the lower one fastest).
fn for_side_cells(d: Dims, side: usize, mut f: impl FnMut(usize, usize)) {
    let (a, upper) = (side / 2, side % 2 == 1);
    let at = if upper { d.axis_len(a) - 1 } else { 0 };
    let mut n = 0;
    match a {
        0 => {
            for k in 0..d.nz {
                for j in 0..d.ny {
                    f(n, d.idx(at, j, k));
                    n += 1;
                }
            }
        }
        1 => {
            for k in 0..d.nz {
                for i in 0..d.nx {
                    f(n, d.idx(i, at, k));
                    n += 1;
                }
            }
        }
        _ => {
            for j in 0..d.ny {
                for i in 0..d.nx {
                    f(n, d.idx(i, j, at));
                    n += 1;
                }
            }
        }
    }
}

impl FarField {
    /// The coarse air through itself over the step (semi-Lagrangian, RK2 backtrace);
    /// `scale` is the fine Δt/dx.
    fn advect(&mut self, scale: f32) {
        use crate::sim::advect::{self, Scheme, Velocity};
        let cd = self.coarse;
        let dtc = scale / self.factor as f32;
        let [n0, n1, n2, scratch] = &mut self.tmp;
        {
            let vel = Velocity {
                dims: cd,
                u: &self.vel[0],
                v: &self.vel[1],
                w: &self.vel[2],
            };
            for (a, dst) in [&mut *n0, &mut *n1, &mut *n2].into_iter().enumerate() {
                let l = Layout::face(cd, a);
                dst.resize(l.dims.len(), 0.0);
                scratch.resize(l.dims.len(), 0.0);
                let mut f = [advect::Field {
                    src: &self.vel[a],
                    dst,
                    scratch,
                }];
                advect::advect(Scheme::SemiLagrangian, &mut f, l, vel, dtc, &mut self.bases);
            }
        }
        std::mem::swap(&mut self.vel[0], n0);
        std::mem::swap(&mut self.vel[1], n1);
        std::mem::swap(&mut self.vel[2], n2);
        self.close_walls();
    }

    /// No flow through the box's closed sides and its still obstacles.
    fn close_walls(&mut self) {
        for (v, runs) in self.vel.iter_mut().zip(&self.blocked) {
            for &(a, n) in runs {
                v[a as usize..(a + n) as usize].fill(0.0);
            }
        }
    }

    /// The window's velocity onto the coarse faces it covers: each coarse face the mean
    /// of its fine faces, the window's where they lie in it, its own elsewhere.
    fn blend(&mut self, s: &GridState) {
        let (f, cd, w, off) = (self.factor, self.coarse, self.window, self.offset);
        let ff = (f * f) as f32;
        let mut outside = [0.0f64; 3];
        for a in 0..3 {
            let (cfd, wfd) = (cd.face(a), w.face(a));
            let fine = s.face_array(a);
            let (b1, b2) = ((a + 1) % 3, (a + 2) % 3);
            let mut out = 0.0f64;
            for c in 0..cfd.len() {
                let (i, j, k) = cfd.ijk(c);
                let cc = [i, j, k];
                let plane = cc[a] * f;
                let mut sum = 0.0f32;
                let mut cnt = 0usize;
                if plane >= off[a] && plane <= off[a] + w.axis_len(a) {
                    let range = |b: usize| {
                        let lo = (cc[b] * f).max(off[b]);
                        let hi = (cc[b] * f + f).min(off[b] + w.axis_len(b));
                        lo..hi.max(lo)
                    };
                    for x1 in range(b1) {
                        for x2 in range(b2) {
                            let mut wi = [0usize; 3];
                            wi[a] = plane - off[a];
                            wi[b1] = x1 - off[b1];
                            wi[b2] = x2 - off[b2];
                            sum += fine[wfd.idx(wi[0], wi[1], wi[2])];
                            cnt += 1;
                        }
                    }
                }
                let v = &mut self.vel[a][c];
                let rest = ff - cnt as f32;
                out += (*v * rest) as f64;
                *v = (sum + rest * *v) / ff;
            }
            outside[a] = out * f as f64;
        }
        self.outside = outside;
        self.close_walls();
    }

    /// The coarse right-hand side: −(Dx/Δt)(outflow − T·Dx) per coarse cell, T the mean
    /// of the window's divergence targets over the cell (`targets`: window cell, 1/s),
    /// summed in the coarse pressure's array (the solve after it starts from zero anyway:
    /// no array of its own per step).
    fn coarse_rhs(&mut self, targets: &[(u32, f32)], dx: f32, dt: f32) {
        let (f, cd, w, off) = (self.factor, self.coarse, self.window, self.offset);
        let target = &mut self.p;
        target.iter_mut().for_each(|v| *v = 0.0);
        for &(c, t) in targets {
            let (i, j, k) = w.ijk(c as usize);
            target[cd.idx((off[0] + i) / f, (off[1] + j) / f, (off[2] + k) / f)] += t;
        }
        let f3 = (f * f * f) as f32;
        // Dx/Δt and a target's outflow over a coarse cell, T·Dx (T the mean of the fine
        // cells' targets, 1/s)
        let (big, k) = (f as f32 * dx, f as f32 * dx / dt);
        let (u, v, ww) = (&self.vel[0], &self.vel[1], &self.vel[2]);
        let (fu, fv, fw) = (cd.face(0), cd.face(1), cd.face(2));
        for (c, (r, t)) in self.rhs.iter_mut().zip(&self.p).enumerate() {
            let (i, j, kk) = cd.ijk(c);
            let flux = (u[fu.idx(i + 1, j, kk)] - u[fu.idx(i, j, kk)])
                + (v[fv.idx(i, j + 1, kk)] - v[fv.idx(i, j, kk)])
                + (ww[fw.idx(i, j, kk + 1)] - ww[fw.idx(i, j, kk)]);
            *r = -k * (flux - t / f3 * big);
        }
    }

    /// U −= (Δt/Dx) ∇P; closed box sides keep no flow, open ones see P = 0 beyond.
    fn subtract_gradient(&mut self, scale: f32) {
        let cd = self.coarse;
        let sc = scale / self.factor as f32;
        let p = &self.p;
        for a in 0..3 {
            let fd = cd.face(a);
            let n = cd.axis_len(a);
            for c in 0..fd.len() {
                let (i, j, k) = fd.ijk(c);
                let at = [i, j, k][a];
                let cell = |m: usize| {
                    let mut q = [i, j, k];
                    q[a] = m;
                    p[cd.idx(q[0], q[1], q[2])]
                };
                let lo = if at > 0 { Some(cell(at - 1)) } else { None };
                let hi = if at < n { Some(cell(at)) } else { None };
                let v = &mut self.vel[a][c];
                match (lo, hi) {
                    (Some(l), Some(h)) => *v -= sc * (h - l),
                    (None, Some(h)) if self.box_open[2 * a] => *v -= sc * h,
                    (Some(l), None) if self.box_open[2 * a + 1] => *v += sc * l,
                    _ => *v = 0.0,
                }
            }
        }
        self.close_walls();
    }

    /// After the window's projection: its velocity onto the coarse faces again.
    pub(super) fn after(&mut self, s: &GridState) {
        self.blend(s);
    }
}

impl FarField {
    /// The wind's drag on the far air (`forces::Wind`: each axis it blows along relaxes
    /// toward it).
    pub fn wind(&mut self, w: &crate::sim::forces::Wind, dt: f32, t: f32) {
        let [u, v, ww] = &mut self.vel;
        if w.relax([u, v, ww], dt, t) {
            self.close_walls();
        }
    }

    /// The turbulence's acceleration of the far air (`forces::Turbulence`, the same
    /// field in world space as the window's air feels).
    pub fn turbulence(&mut self, n: &crate::sim::forces::Turbulence, dt: f32, t: f32) {
        let [u, v, w] = &mut self.vel;
        let grid = (self.coarse, self.cdx, self.origin);
        if n.accelerate([u, v, w], grid, self.factor, dt, t) {
            self.close_walls();
        }
    }

    /// The faces of a new window (`to`: offset, cells) that the old one (`from`) did not
    /// hold take the far air's velocity there (`window::resize` leaves them 0).
    pub fn fill_new(&self, s: &mut GridState, from: ([usize; 3], Dims), to: ([usize; 3], Dims)) {
        self.fill_faces(s, to.0, to.1, |a, j, k, want| {
            // the old window's faces, in box indices: [lo, hi) per axis
            let inside = |x: usize, i: usize| {
                let b = to.0[x] + i;
                b >= from.0[x] && b < from.0[x] + from.1.axis_len(x) + usize::from(x == a)
            };
            let row_old = inside(1, j) && inside(2, k);
            for (i, o) in want.iter_mut().enumerate() {
                *o = !(row_old && inside(0, i));
            }
            true
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn closed_box(n: usize) -> GridParams {
        let mut p = GridParams::new(Dims::new(n, n, n), 0.01);
        p.boundary = [Boundary::Closed; 6];
        p
    }

    /// A coarse face the window covers takes the mean of the window's faces on it, one
    /// it covers in part the area-weighted mix with its own, one it misses keeps its own.
    #[test]
    fn blending_a_window_in_takes_the_mean_of_its_faces() {
        let p = closed_box(48);
        let (off, wd) = ([8, 9, 8], Dims::new(16, 16, 16));
        let mut far = FarField::new(&p, off, wd, None).unwrap();
        assert_eq!((far.factor, far.coarse), (2, Dims::new(24, 24, 24)));
        far.vel[0].iter_mut().for_each(|v| *v = 0.5);
        let mut s = GridState::new(wd);
        s.u.iter_mut().for_each(|v| *v = 1.0);
        far.blend(&s);
        let fd = far.coarse.face(0);
        // x planes 8..=24 are the window's; y cells 9..25 (coarse 5..12 whole, 4 and 12
        // half); z cells 8..24 (coarse 4..12 whole)
        assert_eq!(far.vel[0][fd.idx(4, 6, 6)], 1.0);
        assert_eq!(far.vel[0][fd.idx(12, 11, 4)], 1.0);
        assert_eq!(far.vel[0][fd.idx(8, 4, 6)], 0.75);
        assert_eq!(far.vel[0][fd.idx(8, 12, 6)], 0.75);
        assert_eq!(far.vel[0][fd.idx(3, 6, 6)], 0.5);
        assert_eq!(far.vel[0][fd.idx(8, 6, 12)], 0.5);
        // what lies outside the window: each coarse face's old 0.5 over the fine faces
        // the window does not hold, a plane standing for `factor` fine layers: 25·24²
        // coarse faces of 4 fine ones, less the window's 9 planes of 16² faces, × 0.5 × 2
        assert_eq!(
            far.outside[0],
            (25.0 * 576.0 * 4.0 - 9.0 * 256.0) * 0.5 * 2.0
        );
    }

    /// A window that grows takes the far air's velocity in the faces it did not hold
    /// and keeps its own in those it did.
    #[test]
    fn a_grown_window_starts_from_the_far_airs_velocity() {
        let p = closed_box(48);
        let mut far = FarField::new(&p, [8, 8, 8], Dims::new(16, 16, 16), None).unwrap();
        far.vel[1].iter_mut().for_each(|v| *v = 0.25);
        let (from, to) = (
            ([16, 8, 8], Dims::new(8, 16, 16)),
            ([8, 8, 8], Dims::new(16, 16, 16)),
        );
        let mut s = GridState::new(to.1);
        s.v.iter_mut().for_each(|v| *v = -1.0);
        far.fill_new(&mut s, from, to);
        let fd = to.1.face(1);
        for c in 0..fd.len() {
            let (i, j, k) = fd.ijk(c);
            // the old window held box x 16..24, here 8.. : i ≥ 8
            let want = if i >= 8 { -1.0 } else { 0.25 };
            assert_eq!(s.v[c], want, "face ({i}, {j}, {k})");
        }
    }

    /// After the far air's projection, a random coarse flow in a closed box with a still
    /// obstacle in it has no divergence left (to the solve's tolerance) and no flow
    /// through the walls or into the obstacle.
    #[test]
    fn the_far_air_is_projected_and_kept_off_the_walls() {
        let p = closed_box(64);
        // a cube of 16 box cells (8 coarse ones a side) beside the window
        let cube = Shape::Box {
            center: glam::Vec3::splat(0.16),
            half: glam::Vec3::splat(0.08),
            rotation_deg: glam::Vec3::ZERO,
        };
        let mut far = FarField::new(&p, [32, 0, 32], Dims::new(16, 64, 16), Some(&cube)).unwrap();
        let count = |far: &FarField| -> u32 { far.blocked.iter().flatten().map(|r| r.1).sum() };
        let plain = FarField::new(&p, [32, 0, 32], Dims::new(16, 64, 16), None).unwrap();
        let into_cube = (count(&far) - count(&plain)) as usize;
        // 8³ coarse cells: 3 axes × 8² rows × 9 faces
        assert_eq!(into_cube, 3 * 64 * 9);
        let mut h = 0x9E37_79B9u32;
        for a in 0..3 {
            for v in far.vel[a].iter_mut() {
                h ^= h << 13;
                h ^= h >> 17;
                h ^= h << 5;
                *v = (h % 2001) as f32 / 1000.0 - 1.0;
            }
        }
        far.close_walls();
        let div = |far: &FarField| {
            let cd = far.coarse;
            let (u, v, w) = (&far.vel[0], &far.vel[1], &far.vel[2]);
            let (fu, fv, fw) = (cd.face(0), cd.face(1), cd.face(2));
            (0..cd.len())
                .map(|c| {
                    let (i, j, k) = cd.ijk(c);
                    ((u[fu.idx(i + 1, j, k)] - u[fu.idx(i, j, k)])
                        + (v[fv.idx(i, j + 1, k)] - v[fv.idx(i, j, k)])
                        + (w[fw.idx(i, j, k + 1)] - w[fw.idx(i, j, k)]))
                    .abs()
                })
                .fold(0.0f32, f32::max)
        };
        let before = div(&far);
        far.coarse_rhs(&[], p.dx, 0.01);
        far.p.iter_mut().for_each(|v| *v = 0.0);
        far.solver
            .solve(&mut far.rhs, &mut far.p, SolveParams::default());
        far.subtract_gradient(0.01 / p.dx);
        let after = div(&far);
        assert!(before > 0.5 && after < 1e-3 * before, "{before} → {after}");
        for (v, runs) in far.vel.iter().zip(&far.blocked) {
            for &(a, n) in runs {
                assert!(v[a as usize..(a + n) as usize].iter().all(|&x| x == 0.0));
            }
        }
        let cd = far.coarse;
        for a in 0..3 {
            let fd = cd.face(a);
            for c in 0..fd.len() {
                let (i, j, k) = fd.ijk(c);
                let at = [i, j, k][a];
                if at == 0 || at == cd.axis_len(a) {
                    assert_eq!(far.vel[a][c], 0.0, "a wall face of axis {a}");
                }
            }
        }
    }
}
