//! The exchange between particles and grid, the only module that sees both: drag (eq 8)
//! with its reaction on the grid, conversion of slow particles into grid quantities
//! (§3.3, eqs 11–15), and the fast particles' smoke splat for rendering (§3.4 step 2).

use super::channels::{CHANNELS, COUNT, Channel};
use super::grid::{GridParams, GridState, Merged};
use super::kernels::transfer_gaussian;
use super::sph::Particles;
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Drag coupling (eq 8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DragParams {
    /// k_d of eq 8, 1/m. Default 3.2 (the Jet's value).
    ///
    /// We read eq 8 as the force on a particle of unit mass, i.e. the acceleration
    /// `a = k_d (ū − v) |ū − v|`; the particle gains `m a Δt` and the grid cell holding it
    /// loses the same momentum (integrated semi-implicitly, see [`drag`]).
    pub kd: f32,
}

/// Which speed the conversion threshold is held against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SpeedCriterion {
    /// The particle's speed through the grid gas around it, `|v − ū|` (ū the grid's
    /// velocity interpolated at the particle, as in eq 8): a particle that moves with
    /// the gas it has dragged along is no longer the fast part of the flow, whatever its
    /// speed over the ground. With it every scene balances near the paper's counts at
    /// the paper's threshold of 5 (BENCHMARKS.md, session 15).
    Relative,
    /// The particle's own speed `|v|`, the literal reading of §3.3 and what graph files
    /// before version 5 meant: a free jet keeps its particles until it has slowed as a
    /// round jet does, ~0.7 m from a 0.04 m nozzle, so a rising rocket's count grows
    /// with its height.
    Absolute,
}

/// Conversion of slow particles (§3.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConvertParams {
    /// Particles slower than `threshold · dx / Δt_grid` are converted. Default 5.
    pub threshold: f32,
    /// Which speed the threshold is held against.
    pub criterion: SpeedCriterion,
    /// Transfer radius r_t, metres (Table 2). The cell holding the particle always takes
    /// part, so an r_t below dx still transfers.
    pub rt: f32,
    /// Smoke per unit mass, α of eq 14.
    pub alpha: f32,
    /// Effective pressure per unit mass, β of eq 13 (m²/s² per mass unit).
    pub beta: f32,
    /// Particles younger than this (seconds) are not converted: the Arch's particles are
    /// born at rest and must first feel their own pressure. Default: one grid step.
    pub min_age: f32,
}

/// Coupling constants shared by drag and conversion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CouplingParams {
    pub drag: Option<DragParams>,
    pub convert: Option<ConvertParams>,
    /// Constant cell fluid mass m_g of eqs 12 and 15, in particle-mass units; also the
    /// mass by which reaction impulses become grid velocity. Default 1.
    pub cell_mass: f32,
}

/// The two masses of the exchange, in particle-mass units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Masses {
    /// Particle mass m.
    pub particle: f32,
    /// Constant cell fluid mass m_g.
    pub cell: f32,
}

/// A velocity change on one face: the reaction of eq 8 or the increment of eq 12.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FaceImpulse {
    axis: u8,
    face: u32,
    /// Velocity change in m/s.
    dv: f32,
}

/// Adds the impulses to the grid's faces, in order.
fn apply(grid: &mut GridState, impulses: &[FaceImpulse]) {
    for f in impulses {
        grid.face_array_mut(f.axis as usize)[f.face as usize] += f.dv;
    }
}

/// Distributes momentum `j` (per axis) to the cell's faces: half to each of the two faces
/// along an axis, or all to the open one when the other is blocked, so that
/// Σ_faces m_g Δu = j exactly.
fn push_cell_impulse(
    grid: &GridState,
    gp: &GridParams,
    cell: (usize, usize, usize),
    j: Vec3,
    m_g: f32,
    out: &mut Vec<FaceImpulse>,
) {
    let d = grid.dims;
    let (i, jj, k) = cell;
    for axis in 0..3 {
        if j[axis] == 0.0 {
            continue;
        }
        let fd = d.face(axis);
        let lo = [i, jj, k];
        let mut hi = lo;
        hi[axis] += 1;
        let faces = [fd.idx(lo[0], lo[1], lo[2]), fd.idx(hi[0], hi[1], hi[2])];
        let open = [face_open(grid, gp, axis, lo), face_open(grid, gp, axis, hi)];
        let n = open.iter().filter(|&&o| o).count();
        if n == 0 {
            continue;
        }
        let dv = j[axis] / (m_g * n as f32);
        for f in 0..2 {
            if open[f] {
                out.push(FaceImpulse {
                    axis: axis as u8,
                    face: faces[f] as u32,
                    dv,
                });
            }
        }
    }
}

/// Whether a face can carry velocity (not against a solid or a closed side).
fn face_open(grid: &GridState, gp: &GridParams, axis: usize, f: [usize; 3]) -> bool {
    let d = grid.dims;
    let n = d.axis_len(axis);
    let a = f[axis];
    let cell = |c: [usize; 3]| grid.solid[d.idx(c[0], c[1], c[2])] == 0;
    let mut below = f;
    if a == 0 {
        return gp.boundary[2 * axis] == super::grid::Boundary::Open && cell(f);
    }
    below[axis] -= 1;
    if a == n {
        return gp.boundary[2 * axis + 1] == super::grid::Boundary::Open && cell(below);
    }
    cell(f) && cell(below)
}

/// Cell holding world point `x`, clamped into the grid.
pub fn cell_containing(gp: &GridParams, x: Vec3) -> (usize, usize, usize) {
    let g = gp.to_grid(x);
    let d = gp.dims;
    (
        (g.x.max(0.0) as usize).min(d.nx - 1),
        (g.y.max(0.0) as usize).min(d.ny - 1),
        (g.z.max(0.0) as usize).min(d.nz - 1),
    )
}

/// Drag accelerations of eq 8 for all particles, and the equal and opposite impulses on
/// the grid's faces (for an SPH iteration of `dt` seconds).
///
/// Integrated semi-implicitly per cell: with β_i = k_d |ū − v_i| and
/// S_c = Σ_{j in cell c} β_j Δt m / m_g (how hard the particles in the cell pull on it), each
/// particle's velocity change is `β_i Δt / (1 + β_i Δt + S_c) · (ū − v_i)`. For one particle
/// this is backward Euler of the coupled particle–cell pair, so no amount of k_d or of
/// particles crowding one cell can overshoot the common velocity; explicit eq 8 is the limit
/// of small β Δt. The same impulse, with the opposite sign, goes to the cell: momentum is
/// conserved exactly. The grid takes the reaction at once, so the next SPH iteration pulls
/// toward the velocity the cell now has: over many iterations the particles and the cell
/// meet at their common velocity and never pass it (a queue applied at the grid step
/// would leave the cell's velocity fixed for up to K × 16 iterations). Sequential, in
/// particle order, so the faces get the same sums whatever the thread count.
pub fn drag(
    ps: &Particles,
    grid: &mut GridState,
    gp: &GridParams,
    drag: &DragParams,
    m: Masses,
    dt: f32,
    acc: &mut [Vec3],
) {
    let (mass, cell_mass) = (m.particle, m.cell);
    let d = grid.dims;
    let n = ps.len();
    let mut rel = Vec::with_capacity(n);
    let mut beta_dt = Vec::with_capacity(n);
    let mut cells = Vec::with_capacity(n);
    let mut pull: std::collections::HashMap<usize, f32> = std::collections::HashMap::new();
    for i in 0..n {
        let r = grid.velocity_at(gp, ps.x[i]) - ps.v[i];
        let b = drag.kd * r.length() * dt;
        let c = cell_containing(gp, ps.x[i]);
        *pull.entry(d.idx(c.0, c.1, c.2)).or_insert(0.0) += b * mass / cell_mass;
        rel.push(r);
        beta_dt.push(b);
        cells.push(c);
    }
    let mut impulses = Vec::with_capacity(n);
    for i in 0..n {
        let c = cells[i];
        let s = pull[&d.idx(c.0, c.1, c.2)];
        let dv = rel[i] * (beta_dt[i] / (1.0 + beta_dt[i] + s));
        acc[i] += dv / dt;
        push_cell_impulse(grid, gp, c, -dv * mass, cell_mass, &mut impulses);
    }
    apply(grid, &impulses);
}

/// One cell's share of a converted particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transfer {
    /// The cell's index (u32: a render splat's lists hold millions of these, and half
    /// the bytes is half the memory traffic between forming and adding them).
    pub cell: u32,
    /// m_j of eq 11.
    pub mass: f32,
}

/// The cells within r_t of a particle, row by row, with the separable Gaussian's
/// tables: what [`transfer_weights`] and a render splat's [`SplatRuns`] both walk.
struct Ball {
    d: crate::sim::Dims,
    reach: i64,
    home: (usize, usize, usize),
    home_idx: usize,
    c: (i64, i64, i64),
    rc2: f64,
    slack: f64,
    g: (f64, f64, f64),
    rt2: f32,
    // per axis, indexed from c − reach: the Gaussian's factor and the squared offset
    ex: Vec<f32>,
    sx: Vec<f32>,
    ey: Vec<f32>,
    sy: Vec<f32>,
    ez: Vec<f32>,
    sz: Vec<f32>,
}

/// One row of a [`Ball`]: the cells `row + lo ..= row + hi` (lo ≤ hi) that can lie
/// within r_t, the row's factor e_y e_z and its squared offsets along y and z.
struct BallRow {
    row: usize,
    lo: i64,
    hi: i64,
    eyz: f32,
    sy: f32,
    sz: f32,
}

impl Ball {
    fn new(d: crate::sim::Dims, gp: &GridParams, x: Vec3, rt: f32) -> Self {
        let g = gp.to_grid(x);
        let reach = (rt / gp.dx).ceil() as i64 + 1;
        let home = cell_containing(gp, x);
        let c = (g.x.floor() as i64, g.y.floor() as i64, g.z.floor() as i64);
        let rc2 = (rt / gp.dx) as f64 * (rt / gp.dx) as f64;
        // The Gaussian is separable: exp(−4.5 d²/r²) = Πₐ exp(−4.5 dₐ²/r²), three short
        // tables of factors per particle instead of an exp per cell; beside them each
        // axis's squared offsets dₐ², so a cell's d² is two adds (the same f32 sum as
        // `(cell_center − x).length_squared()`: (dx² + dy²) + dz²).
        // (entries outside the grid are never read)
        let tables = |c0: i64, a: usize| -> (Vec<f32>, Vec<f32>) {
            (c0 - reach..=c0 + reach)
                .map(|i| {
                    let da = gp.origin[a] + (i as f32 + 0.5) * gp.dx - x[a];
                    // zero past r_t along the axis, where no cell of the ball lies
                    (transfer_gaussian(da * da, rt), da * da)
                })
                .unzip()
        };
        let ((ex, sx), (ey, sy), (ez, sz)) = (tables(c.0, 0), tables(c.1, 1), tables(c.2, 2));
        Self {
            d,
            reach,
            home,
            home_idx: d.idx(home.0, home.1, home.2),
            c,
            rc2,
            slack: 1e-3 * (rc2 + 1.0),
            g: (g.x as f64, g.y as f64, g.z as f64),
            rt2: rt * rt,
            ex,
            sx,
            ey,
            sy,
            ez,
            sz,
        }
    }

    /// Calls `f` for each row of the ball in (k, j) order. Only the cells of each row
    /// that can lie within r_t are given: the row's chord of the ball (in cells, f64)
    /// widened by a relative slack far above the f32 rounding of the exact test
    /// (`Ball::weight`), plus one cell, so that every cell the test accepts is visited,
    /// in the same order as over the whole cube (same list, same bits). The home cell's
    /// row always reaches it (the 1e-30 case).
    fn rows(&self, mut f: impl FnMut(BallRow)) {
        let (d, reach, (ci, cj, ck)) = (self.d, self.reach, self.c);
        let (gx, gy, gz) = self.g;
        for k in (ck - reach).max(0)..=(ck + reach).min(d.nz as i64 - 1) {
            let dz = k as f64 + 0.5 - gz;
            let tk = (k - ck + reach) as usize;
            for j in (cj - reach).max(0)..=(cj + reach).min(d.ny as i64 - 1) {
                let dy = j as f64 + 0.5 - gy;
                let tj = (j - cj + reach) as usize;
                let rem = self.rc2 - dy * dy - dz * dz + self.slack;
                let (mut lo, mut hi) = if rem >= 0.0 {
                    let h = rem.sqrt() + 1.0;
                    ((gx - 0.5 - h).floor() as i64, (gx - 0.5 + h).ceil() as i64)
                } else {
                    (i64::MAX, i64::MIN)
                };
                if (j as usize, k as usize) == (self.home.1, self.home.2) {
                    lo = lo.min(self.home.0 as i64);
                    hi = hi.max(self.home.0 as i64);
                }
                let (lo, hi) = (
                    lo.max(ci - reach).max(0),
                    hi.min(ci + reach).min(d.nx as i64 - 1),
                );
                if lo <= hi {
                    f(BallRow {
                        row: d.idx(0, j as usize, k as usize),
                        lo,
                        hi,
                        eyz: self.ez[tk] * self.ey[tj],
                        sy: self.sy[tj],
                        sz: self.sz[tk],
                    });
                }
            }
        }
    }

    /// The Gaussian's weight of cell `i` of row `r` (0 past r_t).
    #[inline(always)]
    fn weight(&self, r: &BallRow, i: i64) -> f32 {
        let ti = self.x_index(i);
        let d2 = (self.sx[ti] + r.sy) + r.sz;
        if d2 > self.rt2 {
            0.0
        } else {
            r.eyz * self.ex[ti]
        }
    }

    fn x_index(&self, i: i64) -> usize {
        (i - self.c.0 + self.reach) as usize
    }
}

/// Eq 11: the particle's mass spread over the non-solid cells whose centres lie within
/// r_t, with normalised Gaussian weights (the holding cell always included). Σ m_j = m.
pub fn transfer_weights(
    grid: &GridState,
    gp: &GridParams,
    x: Vec3,
    rt: f32,
    mass: f32,
    out: &mut Vec<Transfer>,
) {
    out.clear();
    let ball = Ball::new(grid.dims, gp, x, rt);
    let home_idx = ball.home_idx;
    let mut total = 0.0f64;
    ball.rows(|r| {
        for i in r.lo..=r.hi {
            let c = r.row + i as usize;
            if grid.solid[c] != 0 {
                continue;
            }
            let mut w = ball.weight(&r, i);
            if c == home_idx && w == 0.0 {
                w = 1e-30; // r_t smaller than the distance to the nearest centre
            }
            if w > 0.0 {
                out.push(Transfer {
                    cell: c as u32,
                    mass: w,
                });
                total += w as f64;
            }
        }
    });
    if out.is_empty() {
        // the holding cell is solid: give it all anyway rather than losing the mass
        out.push(Transfer {
            cell: home_idx as u32,
            mass: 1.0,
        });
        total = 1.0;
    }
    for t in out.iter_mut() {
        t.mass = ((t.mass as f64 / total) * mass as f64) as f32;
    }
}

/// One particle's render splat ([`splat_render_density`]) without a list of its cells:
/// the separable Gaussian gives each cell of a run of a row the weight e_y e_z · e_x[i],
/// so a run is its first cell, its length and the row's factor over the particle's
/// table e_x, and the adding recomputes each cell's weight with the same arithmetic as
/// [`transfer_weights`] (the same bits). At 512³ a particle reaches ~10⁴ cells, and the
/// list's 8 bytes a cell, written and read back, were most of the splat's time. A
/// particle whose weights are not all such products (its holding cell's 1e-30, or all
/// of it on the holding cell where every cell is solid) or whose run in a row would
/// have a gap keeps its list instead.
#[derive(Debug, Clone, Default)]
pub struct SplatRuns {
    ex: Vec<f32>,
    runs: Vec<Run>,
    total: f64,
    /// The transfers listed, where `listed`.
    list: Vec<Transfer>,
    listed: bool,
}

/// Cells `start .. start + len` of a row, taking `eyz · ex[t0 + t]`.
#[derive(Debug, Clone, Copy)]
struct Run {
    start: usize,
    len: usize,
    t0: usize,
    eyz: f32,
}

impl SplatRuns {
    /// The splat of `mass` at `x` over r_t, as [`transfer_weights`] spreads it.
    fn build(&mut self, grid: &GridState, gp: &GridParams, x: Vec3, rt: f32, mass: f32) {
        self.runs.clear();
        self.list.clear();
        self.listed = false;
        let ball = Ball::new(grid.dims, gp, x, rt);
        let (mut total, mut ok) = (0.0f64, x.is_finite() && rt.is_finite());
        ball.rows(|r| {
            // (first, last) accepted cell, and whether a cell after the run failed
            let (mut run, mut ended) = (None::<(i64, i64)>, false);
            for i in r.lo..=r.hi {
                let c = r.row + i as usize;
                if !ok || grid.solid[c] != 0 {
                    continue;
                }
                let w = ball.weight(&r, i);
                if w > 0.0 {
                    if ended {
                        ok = false; // a gap: not one run
                    }
                    run = Some(run.map_or((i, i), |(a, _)| (a, i)));
                    total += w as f64;
                } else if c == ball.home_idx || w.is_nan() {
                    ok = false; // the holding cell's 1e-30, or a NaN: the list has them
                } else {
                    ended = run.is_some();
                }
            }
            if let (true, Some((a, b))) = (ok, run) {
                self.runs.push(Run {
                    start: r.row + a as usize,
                    len: (b - a + 1) as usize,
                    t0: ball.x_index(a),
                    eyz: r.eyz,
                });
            }
        });
        if !ok || self.runs.is_empty() {
            self.listed = true;
            transfer_weights(grid, gp, x, rt, mass, &mut self.list);
            return;
        }
        self.total = total;
        self.ex = ball.ex;
    }

    /// Calls `f(cell, m_j)` for the splat's cells in [lo, hi), in ascending order, `m_j`
    /// as [`transfer_weights`] gives it for a particle of `mass`.
    #[inline]
    fn each_in(
        &self,
        grid: &GridState,
        lo: usize,
        hi: usize,
        mass: f32,
        mut f: impl FnMut(usize, f32),
    ) {
        if self.listed {
            let a = self.list.partition_point(|t| (t.cell as usize) < lo);
            let b = self.list.partition_point(|t| (t.cell as usize) < hi);
            for t in &self.list[a..b] {
                f(t.cell as usize, t.mass);
            }
            return;
        }
        let a = self.runs.partition_point(|r| r.start < lo);
        let b = self.runs.partition_point(|r| r.start < hi);
        for r in &self.runs[a..b] {
            let ex = &self.ex[r.t0..r.t0 + r.len];
            let solid = &grid.solid[r.start..r.start + r.len];
            for (t, (&e, &s)) in ex.iter().zip(solid).enumerate() {
                if s != 0 {
                    continue;
                }
                let w = r.eyz * e;
                f(r.start + t, ((w as f64 / self.total) * mass as f64) as f32);
            }
        }
    }

    /// The z-slabs of `ns` cells the splat reaches (first, last), None if none.
    fn slabs(&self, ns: usize) -> Option<(usize, usize)> {
        if self.listed {
            Some((
                self.list.first()?.cell as usize / ns,
                self.list.last()?.cell as usize / ns,
            ))
        } else {
            let (a, b) = (self.runs.first()?, self.runs.last()?);
            Some((a.start / ns, (b.start + b.len - 1) / ns))
        }
    }
}

/// Cell-centred velocity of cell `c` (the average of its faces).
pub fn cell_velocity(grid: &GridState, c: usize) -> Vec3 {
    let d = grid.dims;
    let (i, j, k) = d.ijk(c);
    let f = |a: usize, hi: [usize; 3]| grid.face_array(a)[d.face(a).idx(hi[0], hi[1], hi[2])];
    Vec3::new(
        0.5 * (f(0, [i, j, k]) + f(0, [i + 1, j, k])),
        0.5 * (f(1, [i, j, k]) + f(1, [i, j + 1, k])),
        0.5 * (f(2, [i, j, k]) + f(2, [i, j, k + 1])),
    )
}

/// Converts particle `i` into the grid (eqs 11–15). The velocity increment of eq 12 is
/// applied to the cell's faces with the same momentum bookkeeping as drag (half to each
/// face along an axis), so a cell's momentum m_g Δu_j lands exactly on the grid.
pub fn convert_particle(
    ps: &Particles,
    i: usize,
    grid: &mut GridState,
    gp: &GridParams,
    cp: &ConvertParams,
    m: Masses,
    scratch: &mut Vec<Transfer>,
) {
    let (mass, cell_mass) = (m.particle, m.cell);
    transfer_weights(grid, gp, ps.x[i], cp.rt, mass, scratch);
    let mut impulses = Vec::with_capacity(scratch.len() * 3);
    let (vi, ti) = (ps.v[i], ps.temperature[i]);
    for t in scratch.iter() {
        let c = t.cell as usize;
        let mj = t.mass;
        // what the particle leaves per unit volume (eqs 14 and the carried channels)
        let left = mj * gp.deposit;
        let uj = cell_velocity(grid, c);
        let du = (vi - uj) * (mj / (cell_mass + mj)); // eq 12
        grid.effective_pressure.push((c as u32, cp.beta * mj)); // eq 13
        grid.scalars[Channel::Smoke][c] += cp.alpha * left; // eq 14
        let t = &mut grid.scalars[Channel::Temperature][c];
        *t += mj * (ti - *t) / (cell_mass + mj); // eq 15
        // the carried channels go as smoke does (eq 14 with the particle's own values)
        for (spec, values) in ps.carried.iter() {
            grid.scalars[spec.channel][c] += values[i] * left;
        }
        let (ci, cj, ck) = grid.dims.ijk(c);
        push_cell_impulse(
            grid,
            gp,
            (ci, cj, ck),
            du * cell_mass,
            cell_mass,
            &mut impulses,
        );
    }
    // eq 12 acts now, not at the end of the frame: the next particle converted into
    // these cells meets the velocity this one left
    apply(grid, &impulses);
}

/// Splats the smoke of the particles still alive (α m each, per unit volume as
/// [`GridParams::deposit`] says) into `out.density` (zeroed by
/// `Merged::reset`; `GridState::merge_splat` then adds the grid's smoke to it),
/// with normalised Gaussian weights over 1.5 times each particle's own radius (the paper
/// gives no kernel; at the bare radius isolated fast particles render as specks), and
/// with the same weights their temperature into the temperature field (smoke-weighted:
/// α m t_i, so the output temperature is the smoke's mean) and every channel they carry
/// (Σ m v_i) into its own.
///
/// In parallel with the bits of the serial loop: the weights of a batch of particles are
/// formed in parallel (each particle's list is independent and comes out in ascending
/// cell order), then each z-slab of the grid adds its part of every list of the batch
/// in particle order, which is the order the serial loop adds them to each cell.
/// `lists` is the batch's scratch, kept between calls.
pub fn splat_render_density(
    ps: &Particles,
    grid: &GridState,
    out: &mut Merged,
    gp: &GridParams,
    alpha: f32,
    mass: f32,
    lists: &mut Vec<SplatRuns>,
) {
    const BATCH: usize = 64;
    // grown, never shrunk: a frame with fewer particles keeps the lists' buffers
    let want = BATCH.min(ps.len());
    if lists.len() < want {
        lists.resize_with(want, SplatRuns::default);
    }
    let ns = grid.dims.slab();
    // the carried channels the output has a field for, in `CHANNELS` order
    let carried: Vec<Channel> = ps
        .carried
        .iter()
        .map(|(s, _)| s.channel)
        .filter(|&c| out.fields.has(c))
        .collect();
    for start in (0..ps.len()).step_by(BATCH) {
        let batch = &mut lists[..BATCH.min(ps.len() - start)];
        batch.par_iter_mut().enumerate().for_each(|(o, list)| {
            let i = start + o;
            list.build(grid, gp, ps.x[i], 1.5 * ps.radius[i], mass);
        });
        let batch = &*batch;
        // Only the z-slabs the batch's splats reach (each ascends in cell order): a
        // batch of particles spans a few dozen slabs of a window hundreds deep, and each
        // slab visited searches every list of the batch.
        let Some((k0, k1)) = batch
            .iter()
            .filter_map(|l| l.slabs(ns))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
        else {
            continue;
        };
        let reach = k0 * ns..(k1 + 1) * ns;
        // per z-slab reached, the slab of every carried channel's output field
        let mut slabs: Vec<Vec<&mut [f32]>> = (k0..=k1).map(|_| Vec::new()).collect();
        // (smoke and temperature come first in `CHANNELS`)
        let [density, heat, rest @ ..] = out
            .fields
            .many_mut(std::array::from_fn::<_, COUNT, _>(|k| CHANNELS[k].channel));
        let rest = CHANNELS[2..].iter().zip(rest);
        for (_, v) in rest.filter(|(s, _)| carried.contains(&s.channel)) {
            for (slab, part) in slabs.iter_mut().zip(v[reach.clone()].chunks_mut(ns)) {
                slab.push(part);
            }
        }
        density[reach.clone()]
            .par_chunks_mut(ns)
            .zip(heat[reach].par_chunks_mut(ns))
            .zip(slabs)
            .enumerate()
            .for_each(|(dk, ((slab, heat), mut own))| {
                let k = k0 + dk;
                let (lo, hi) = (k * ns, (k + 1) * ns);
                for (o, list) in batch.iter().enumerate() {
                    let i = start + o;
                    let t_i = ps.temperature[i];
                    list.each_in(grid, lo, hi, mass, |cell, m| {
                        let c = cell - lo;
                        let left = m * gp.deposit;
                        slab[c] += alpha * left;
                        heat[c] += alpha * left * t_i;
                        for (f, &ch) in own.iter_mut().zip(&carried) {
                            f[c] += ps.carried[ch][i] * left;
                        }
                    });
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::field::{Dims, on_threads};

    fn setup() -> (GridState, GridParams) {
        let d = Dims::new(16, 16, 16);
        let gp = GridParams::new(d, 0.01);
        let mut g = GridState::new(d);
        for (n, u) in g.u.iter_mut().enumerate() {
            *u = ((n as f32) * 0.1).sin() * 0.5;
        }
        for (n, v) in g.v.iter_mut().enumerate() {
            *v = ((n as f32) * 0.07).cos() * 0.3;
        }
        (g, gp)
    }

    fn particles() -> Particles {
        let mut ps = Particles::default();
        for n in 0..50 {
            let t = n as f32;
            ps.push(
                Vec3::new(
                    0.03 + 0.002 * t,
                    0.08 + 0.0005 * t,
                    0.05 + 0.001 * (t * 0.3).sin(),
                ),
                Vec3::new(3.0 * (t * 0.2).cos(), 2.0, -1.0 + 0.05 * t),
                0.015,
                0.0,
            );
        }
        ps
    }

    #[test]
    fn transfer_weights_match_the_gaussian_over_the_whole_cube() {
        // the chord-limited, separable weights against exp(−4.5 d²/r²) cell by cell
        let (mut g, gp) = setup();
        g.solid[g.dims.idx(4, 8, 5)] = 1;
        let mut list = Vec::new();
        for (n, rt) in [0.004f32, 0.011, 0.023, 0.06].into_iter().enumerate() {
            let x = Vec3::new(0.041 + 0.013 * n as f32, 0.077, 0.052 - 0.007 * n as f32);
            transfer_weights(&g, &gp, x, rt, 2.0, &mut list);
            let d = g.dims;
            let mut want = Vec::new();
            for c in 0..d.len() {
                let (i, j, k) = d.ijk(c);
                let d2 = (gp.cell_center(i, j, k) - x).length_squared();
                let w = transfer_gaussian(d2, rt) as f64;
                if g.solid[c] == 0 && w > 0.0 {
                    want.push((c, w));
                }
            }
            if want.is_empty() {
                let (i, j, k) = cell_containing(&gp, x);
                want.push((d.idx(i, j, k), 1.0));
            }
            let total: f64 = want.iter().map(|w| w.1).sum();
            assert_eq!(list.len(), want.len(), "r_t {rt}: cells");
            for (t, &(c, w)) in list.iter().zip(&want) {
                assert_eq!(t.cell as usize, c);
                let m = 2.0 * w / total;
                assert!(
                    (t.mass as f64 - m).abs() <= 1e-5 * m,
                    "r_t {rt}: {} vs {m}",
                    t.mass
                );
            }
        }
    }

    #[test]
    fn parallel_splat_equals_the_serial_loop_bit_for_bit() {
        let (mut g, gp) = setup();
        // a solid wall through some of the particles' balls (its cells take nothing)
        for j in 6..12 {
            for k in 3..8 {
                g.solid[g.dims.idx(5, j, k)] = 1;
            }
        }
        let mut ps = particles();
        for (n, r) in ps.radius.iter_mut().enumerate() {
            *r = 0.005 + 0.0007 * (n % 13) as f32;
        }
        // both of a splat's forms are taken: row runs, and the list where the holding
        // cell takes the 1e-30 (a transfer radius short of the nearest cell centre)
        let listed: Vec<bool> = (0..ps.len())
            .map(|i| {
                let mut s = SplatRuns::default();
                s.build(&g, &gp, ps.x[i], 1.5 * ps.radius[i], 0.3);
                s.listed
            })
            .collect();
        let runs = listed.iter().filter(|&&l| !l).count();
        assert!(
            runs > 10 && runs < ps.len(),
            "{runs} of {} as runs",
            ps.len()
        );
        let mut want = vec![0.0f32; g.dims.len()];
        let mut list = Vec::new();
        for i in 0..ps.len() {
            transfer_weights(&g, &gp, ps.x[i], 1.5 * ps.radius[i], 0.3, &mut list);
            for t in &list {
                want[t.cell as usize] += 0.7 * t.mass;
            }
        }
        for threads in [1, 3] {
            let mut out = Merged::default();
            out.reset(g.dims.len(), false);
            let mut lists = Vec::new();
            on_threads(threads, || {
                splat_render_density(&ps, &g, &mut out, &gp, 0.7, 0.3, &mut lists)
            });
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(out.density()), bits(&want), "{threads} threads");
        }
    }

    #[test]
    fn drag_exchange_conserves_total_momentum() {
        let (mut g, gp) = setup();
        let ps0 = particles();
        let (mass, m_g, dt) = (1.0f32, 0.7f32, 1.0 / 300.0);
        let before_p = ps0.momentum(mass);
        let before_g = g.momentum(m_g as f64);
        let mut ps = ps0.clone();
        let mut acc = vec![Vec3::ZERO; ps.len()];
        drag(
            &ps,
            &mut g,
            &gp,
            &DragParams { kd: 3.2 },
            Masses {
                particle: mass,
                cell: m_g,
            },
            dt,
            &mut acc,
        );
        for (v, a) in ps.v.iter_mut().zip(&acc) {
            *v += *a * dt;
        }
        // the reaction is on the grid's faces as soon as drag returns
        let after_p = ps.momentum(mass);
        let after_g = g.momentum(m_g as f64);
        for a in 0..3 {
            let before = before_p[a] + before_g[a];
            let after = after_p[a] + after_g[a];
            let exchanged = (after_p[a] - before_p[a]).abs();
            assert!(exchanged > 1e-3, "drag must do something");
            assert!(
                (after - before).abs() <= 1e-6 * before.abs().max(exchanged),
                "axis {a}: {before} -> {after}"
            );
        }
    }

    #[test]
    fn conversion_puts_exactly_m_into_the_cells_and_follows_eq12() {
        let (mut g, gp) = setup();
        let ps = particles();
        let cp = ConvertParams {
            threshold: 5.0,
            criterion: SpeedCriterion::Absolute,
            rt: 0.025,
            alpha: 0.6,
            beta: 0.2,
            min_age: 0.0,
        };
        let (mass, m_g) = (1.0f32, 0.8f32);
        let mut w = Vec::new();
        transfer_weights(&g, &gp, ps.x[7], cp.rt, mass, &mut w);
        assert!(w.len() > 20);
        let total: f64 = w.iter().map(|t| t.mass as f64).sum();
        assert!((total - mass as f64).abs() < 1e-6);
        let smoke0: f64 = g.scalars[Channel::Smoke].iter().map(|&s| s as f64).sum();
        let mut scratch = Vec::new();
        // eq 12 per cell: record the increments the converter computes and applies
        let u_before: Vec<Vec3> = w
            .iter()
            .map(|t| cell_velocity(&g, t.cell as usize))
            .collect();
        let mom0 = g.momentum(m_g as f64);
        convert_particle(
            &ps,
            7,
            &mut g,
            &gp,
            &cp,
            Masses {
                particle: mass,
                cell: m_g,
            },
            &mut scratch,
        );
        let mom1 = g.momentum(m_g as f64);
        let expected: Vec3 = w
            .iter()
            .zip(&u_before)
            .map(|(t, u)| (ps.v[7] - *u) * (t.mass / (m_g + t.mass)) * m_g)
            .sum();
        for a in 0..3 {
            assert!(
                ((mom1[a] - mom0[a]) - expected[a] as f64).abs() < 1e-5,
                "axis {a}"
            );
        }
        let smoke1: f64 = g.scalars[Channel::Smoke].iter().map(|&s| s as f64).sum();
        assert!((smoke1 - smoke0 - (cp.alpha * mass) as f64).abs() < 1e-6);
        let eff: f64 = g.effective_pressure.iter().map(|&(_, s)| s as f64).sum();
        assert!((eff - (cp.beta * mass) as f64).abs() < 1e-6);
    }

    /// Eq 12 per cell, seen on the MAC faces: every face changes by the mean of the
    /// Δu_j = m_j (v_i − u_j) / (m_g + m_j) of its two cells (zero for cells outside r_t),
    /// with u_j the cell velocity before the conversion; and only by that, also after an
    /// SPH iteration's drag (its reaction was once queued, and the first conversion of
    /// the substep applied all of it along with its own increments).
    #[test]
    fn conversion_applies_eq12_cell_by_cell_and_only_its_own_increments() {
        for with_drag in [false, true] {
            conversion_follows_eq12(with_drag);
        }
    }

    fn conversion_follows_eq12(with_drag: bool) {
        let (mut g, gp) = setup();
        let ps = particles();
        let cp = ConvertParams {
            threshold: 5.0,
            criterion: SpeedCriterion::Absolute,
            rt: 0.03,
            alpha: 0.6,
            beta: 0.2,
            min_age: 0.0,
        };
        let m = Masses {
            particle: 1.0,
            cell: 0.5,
        };
        if with_drag {
            let mut acc = vec![Vec3::ZERO; ps.len()];
            drag(
                &ps,
                &mut g,
                &gp,
                &DragParams { kd: 3.2 },
                m,
                1.0 / 300.0,
                &mut acc,
            );
        }
        let mut w = Vec::new();
        transfer_weights(&g, &gp, ps.x[7], cp.rt, m.particle, &mut w);
        let d = g.dims;
        let mut du = vec![Vec3::ZERO; d.len()];
        for t in &w {
            let uj = cell_velocity(&g, t.cell as usize);
            du[t.cell as usize] = (ps.v[7] - uj) * (t.mass / (m.cell + t.mass));
        }
        let before = g.clone();
        let mut scratch = Vec::new();
        convert_particle(&ps, 7, &mut g, &gp, &cp, m, &mut scratch);
        let mut checked = 0;
        for axis in 0..3 {
            let fd = d.face(axis);
            for f in 0..fd.len() {
                let (i, j, k) = fd.ijk(f);
                let ijk = [i, j, k];
                if ijk[axis] == 0 || ijk[axis] == d.axis_len(axis) {
                    continue;
                }
                let mut lo = ijk;
                lo[axis] -= 1;
                let want = 0.5 * (du[d.idx(lo[0], lo[1], lo[2])][axis] + du[d.idx(i, j, k)][axis]);
                let got = g.face_array(axis)[f] - before.face_array(axis)[f];
                assert!(
                    (got - want).abs() <= 1e-6,
                    "drag first: {with_drag}, axis {axis} face {f}: {got} vs {want}"
                );
                if want != 0.0 {
                    checked += 1;
                }
            }
        }
        assert!(checked > 50, "{checked}");
    }

    /// Many particles in one cell, dragged over many SPH iterations: the cell takes each
    /// iteration's reaction at once, so particles and cell meet at their common velocity
    /// (the mass-weighted mean, which momentum conservation fixes: the particles and the
    /// cell's two x faces), nothing leaves the range of velocities it all started in and
    /// the largest particle–cell gap only closes;
    /// the total momentum holds at every iteration. (The particles lie on the cell's
    /// centre row, where they all read the velocity of its two faces.)
    #[test]
    fn drag_over_many_iterations_never_passes_the_common_velocity() {
        let d = Dims::new(8, 8, 8);
        let gp = GridParams::new(d, 0.01);
        let mut g = GridState::new(d);
        let m = Masses {
            particle: 1.0,
            cell: 2.0,
        };
        // 40 particles at 2..6 m/s along x inside cell (4, 4, 4), the grid at rest
        let mut ps = Particles::default();
        for n in 0..40 {
            let t = n as f32 / 40.0;
            ps.push(
                Vec3::new(0.041 + 0.008 * t, 0.045, 0.045),
                Vec3::new(2.0 + 4.0 * ((n * 17) % 40) as f32 / 40.0, 0.0, 0.0),
                0.015,
                0.0,
            );
        }
        let total0 = ps.momentum(m.particle)[0] + g.momentum(m.cell as f64)[0];
        let common = (total0 / (40.0 * m.particle as f64 + 2.0 * m.cell as f64)) as f32;
        let dt = 1.0 / 600.0;
        let mut acc = vec![Vec3::ZERO; ps.len()];
        let spread = |ps: &Particles| {
            let xs = ps.v.iter().map(|v| v.x);
            (
                xs.clone().fold(f32::INFINITY, f32::min),
                xs.fold(f32::NEG_INFINITY, f32::max),
            )
        };
        let (_, hi0) = spread(&ps);
        let mut gap = f32::INFINITY;
        for it in 0..200 {
            acc.iter_mut().for_each(|a| *a = Vec3::ZERO);
            drag(&ps, &mut g, &gp, &DragParams { kd: 50.0 }, m, dt, &mut acc);
            for (v, a) in ps.v.iter_mut().zip(&acc) {
                *v += *a * dt;
            }
            let total = ps.momentum(m.particle)[0] + g.momentum(m.cell as f64)[0];
            assert!(
                (total - total0).abs() <= 1e-5 * total0,
                "iteration {it}: momentum {total0} -> {total}"
            );
            // nothing is kicked out of the range it all started in (the cell at rest,
            // the particles at 2..6 m/s), and the largest gap between a particle and
            // the cell only closes
            let u = g.velocity_at(&gp, ps.x[0]).x;
            let (l, h) = spread(&ps);
            assert!(
                l >= -1e-5 && (0.0..=hi0 + 1e-5).contains(&u) && h <= hi0 + 1e-5,
                "iteration {it}: the cell at {u}, particles {l}..{h}"
            );
            let now = (h - u).abs().max((u - l).abs());
            assert!(
                now <= gap + 1e-5,
                "iteration {it}: the gap grew {gap} -> {now}"
            );
            gap = now;
        }
        // quadratic drag closes a gap g as g/(1 + k_d g t): from 4 m/s wide to under 0.2
        let u = g.velocity_at(&gp, ps.x[0]).x;
        let (lo, hi) = spread(&ps);
        assert!(
            (u - common).abs() < 0.01 * common && hi - lo < 0.05 * common,
            "they meet at {common}: the cell {u}, particles {lo}..{hi}"
        );
    }

    #[test]
    fn transfer_radius_below_dx_still_uses_the_holding_cell() {
        let (g, gp) = setup();
        let mut w = Vec::new();
        transfer_weights(&g, &gp, Vec3::new(0.0512, 0.0577, 0.05), 0.001, 2.0, &mut w);
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].cell as usize, g.dims.idx(5, 5, 5));
        assert!((w[0].mass - 2.0).abs() < 1e-6);
    }
}
