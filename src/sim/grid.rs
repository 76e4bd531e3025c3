//! The low-speed gas: an incompressible, inviscid MAC grid (Fedkiw, Stam and Jensen 2001)
//! with smoke and temperature, the grid half of Gao et al. 2009 §3.2. State, parameters and
//! the solver's scratch memory are separate types.

use super::advect::{self, Layout, Scheme, Velocity};
use super::channels::{self, CHANNELS, Channel, Channels, Merge};
use super::error::{SimError, check_finite};
use super::field::{Dims, det_dot, det_total};
use super::pressure::{PoissonSolver, SolveParams, SolveStats};
use super::shapes::Shape;
use super::stages::Stages;
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Behaviour of one side of the domain box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Boundary {
    /// Free outflow: pressure is zero just outside, gas may leave.
    #[default]
    Open,
    /// A wall: no flow through the side.
    Closed,
}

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
        let mut old = std::mem::take(&mut self.fields);
        let mut fields = Channels::with(0, |s| s.present(fire));
        for (spec, v) in fields.iter_mut() {
            let mut kept = std::mem::take(&mut old[spec.channel]);
            if kept.len() == n {
                kept.par_iter_mut().for_each(|x| *x = 0.0);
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

/// Grid solver parameters. y is up.
#[derive(Debug, Clone, PartialEq)]
pub struct GridParams {
    /// Cells along x, y, z.
    pub dims: Dims,
    /// Cell size in metres (the paper's dx, Table 2).
    pub dx: f32,
    /// World position of the domain's minimum corner, metres.
    pub origin: Vec3,
    /// Grid time step in seconds; the paper uses the frame time, 1/30.
    pub dt: f32,
    /// Downward acceleration per unit of smoke density, m/s² (Fedkiw's α).
    pub buoyancy_smoke: f32,
    /// Upward acceleration per kelvin above ambient, m/s²/K (Fedkiw's β).
    pub buoyancy_temperature: f32,
    /// Vorticity confinement ε (dimensionless; force = ε dx (N × ω)).
    pub vorticity: f32,
    /// Temperature diffusion k_T of eq 10, m²/s.
    pub temperature_diffusion: f32,
    /// Exponential smoke decay rate, 1/s (0: smoke is conserved).
    pub smoke_dissipation: f32,
    /// Exponential cooling of temperature toward ambient, 1/s.
    pub cooling: f32,
    pub advection: Scheme,
    pub pressure: SolveParams,
    /// −x, +x, −y, +y, −z, +z.
    pub boundary: [Boundary; 6],
    /// Burning of fuel (the fuel and flame channels exist only with it).
    pub combustion: Option<Combustion>,
    /// Simulate only a window of the box that follows the gas (`sim::window`); None:
    /// the whole box.
    pub sparse: Option<super::window::Sparse>,
}

/// How fuel burns, on the grid and on the particles: where the temperature is at or above
/// `ignition`, a fraction 1 − e^(−burn_rate·Δt) of the fuel burns each step, and each unit
/// burnt adds `heat` kelvin, `smoke` of smoke density, `soot` of soot, `flame` of flame,
/// and makes the gas
/// expand: the projection is asked for a divergence of `expansion` per unit burnt per
/// second. Flame fades as e^(−t / flame_lifetime).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Combustion {
    /// Kelvin above ambient.
    pub ignition: f32,
    /// 1/s.
    pub burn_rate: f32,
    /// Kelvin per unit of fuel burnt.
    pub heat: f32,
    /// Smoke density per unit of fuel burnt.
    pub smoke: f32,
    /// Soot (the soot channel's density) per unit of fuel burnt.
    pub soot: f32,
    /// Flame per unit of fuel burnt.
    pub flame: f32,
    /// Seconds.
    pub flame_lifetime: f32,
    /// Divergence (1/s) per unit of fuel burnt per second.
    pub expansion: f32,
}

impl Combustion {
    /// The fraction of the fuel at `temperature` that burns in `dt`.
    #[inline]
    pub fn burnt_fraction(&self, temperature: f32, dt: f32) -> f32 {
        if temperature >= self.ignition {
            1.0 - (-self.burn_rate * dt).exp()
        } else {
            0.0
        }
    }
}

impl GridParams {
    /// A grid of `dims` cells of `dx` metres with no forces (no buoyancy, no vorticity
    /// confinement), no decay and no combustion, closed at the ground and open on its
    /// other sides, stepped once per frame at 30 frames a second. The `grid` node's
    /// defaults (its `params!`, `nodes/grid.rs`) are the ones a graph gets; this is the
    /// bare solver the tests and benchmarks set up as they need.
    pub fn new(dims: Dims, dx: f32) -> Self {
        let mut boundary = [Boundary::Open; 6];
        boundary[2] = Boundary::Closed; // the ground
        Self {
            dims,
            dx,
            origin: Vec3::ZERO,
            dt: 1.0 / 30.0,
            buoyancy_smoke: 0.0,
            buoyancy_temperature: 0.0,
            vorticity: 0.0,
            temperature_diffusion: 0.0,
            smoke_dissipation: 0.0,
            cooling: 0.0,
            advection: Scheme::MacCormack,
            pressure: SolveParams::default(),
            boundary,
            combustion: None,
            sparse: None,
        }
    }
    pub fn open_sides(&self) -> [bool; 6] {
        self.boundary.map(|b| b == Boundary::Open)
    }
    /// Grid-space coordinates (in cells) of a world point.
    #[inline]
    pub fn to_grid(&self, p: Vec3) -> Vec3 {
        (p - self.origin) / self.dx
    }
    /// World position of the centre of cell (i, j, k).
    #[inline]
    pub fn cell_center(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.origin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * self.dx
    }
    pub fn extent(&self) -> Vec3 {
        Vec3::new(
            self.dims.nx as f32,
            self.dims.ny as f32,
            self.dims.nz as f32,
        ) * self.dx
    }
}

/// A velocity change on one face, queued by the particle phase (the reaction of eq 8)
/// and applied in order at the start of the grid step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaceImpulse {
    pub axis: u8,
    pub face: u32,
    /// Velocity change in m/s.
    pub dv: f32,
}

/// Everything that evolves on the grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridState {
    pub dims: Dims,
    /// Face velocities, m/s.
    pub u: Vec<f32>,
    pub v: Vec<f32>,
    pub w: Vec<f32>,
    /// Solved (kinematic) pressure of the last step, m²/s²; the next solve starts from it.
    pub pressure: Vec<f32>,
    /// The cell-centred scalars (smoke, temperature…), one list for every pass.
    pub scalars: Channels,
    /// 1 where a cell is solid.
    pub solid: Vec<u8>,
    /// Effective pressure of eq 13 accumulated this frame, m²/s².
    pub effective_pressure: Vec<f32>,
    /// Reaction drag queued by the particle substeps.
    pub impulses: Vec<FaceImpulse>,
    /// Divergence (1/s) imposed on cells this step by divergence sources.
    pub divergence_target: Vec<(u32, f32)>,
    /// Fuel burnt this step per cell, by the particles and the grid (combustion only):
    /// the expansion the projection is asked for.
    pub burnt: Vec<f32>,
    /// The normal velocity of the faces touching a moving solid, per axis (face, m/s):
    /// written wherever the solid faces are otherwise zeroed, so the projection sees the
    /// solid's motion as the boundary flux (empty while nothing moves).
    pub solid_faces: [Vec<(u32, f32)>; 3],
}

/// 1 for the cells whose centre lies inside `shape`.
pub fn solid_mask(params: &GridParams, shape: &Shape) -> Vec<u8> {
    let d = params.dims;
    let mut m = vec![0u8; d.len()];
    m.par_iter_mut().enumerate().for_each(|(c, s)| {
        let (i, j, k) = d.ijk(c);
        *s = u8::from(shape.contains(params.cell_center(i, j, k)));
    });
    m
}

/// What [`GridState::move_solids`] did with the gas the solid swept over.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolidMove {
    /// Cells that became solid and whose gas was pushed out of them.
    pub covered: usize,
    /// Of those, cells with no fluid cell near enough to take the gas (it is lost).
    pub stranded: usize,
}

impl GridState {
    /// A state without combustion channels.
    pub fn new(dims: Dims) -> Self {
        Self::with_fire(dims, false)
    }

    /// A state with the fuel and flame channels if `fire`.
    pub fn with_fire(dims: Dims, fire: bool) -> Self {
        let n = dims.len();
        Self {
            dims,
            u: vec![0.0; dims.face(0).len()],
            v: vec![0.0; dims.face(1).len()],
            w: vec![0.0; dims.face(2).len()],
            pressure: vec![0.0; n],
            scalars: Channels::with_fire(n, fire),
            solid: vec![0; n],
            effective_pressure: vec![0.0; n],
            impulses: Vec::new(),
            divergence_target: Vec::new(),
            burnt: if fire { vec![0.0; n] } else { Vec::new() },
            solid_faces: [Vec::new(), Vec::new(), Vec::new()],
        }
    }

    /// Bytes held by the state's fields (faces, pressure, channels, masks and the
    /// frame's accumulators; not the solver's scratch).
    pub fn bytes(&self) -> usize {
        let f = |v: &Vec<f32>| v.len() * 4;
        f(&self.u)
            + f(&self.v)
            + f(&self.w)
            + f(&self.pressure)
            + self.scalars.iter().map(|(_, v)| v.len() * 4).sum::<usize>()
            + self.solid.len()
            + f(&self.effective_pressure)
            + f(&self.burnt)
    }

    /// Moves the solids: `fixed` (the still obstacles' cells) and `moving` (the moving
    /// ones, posed at the end of the step), with the velocity `velocity(p)` of the moving
    /// solid at p. The cells it now covers hand their gas (every channel) to the nearest
    /// fluid cell out along its surface normal, so a solid sweeping through smoke pushes
    /// it rather than deleting it (amounts add up; the temperature there becomes the
    /// hotter of the two); the faces of its cells (to the air and within it) get its normal
    /// velocity at the face centre (closed sides stay at rest). Σ gas is kept unless a
    /// covered cell has no fluid cell within three cells of it along the normal or next to
    /// it (`SolidMove::stranded`). Without `push` the solids are only placed (a restored
    /// state, whose gas is already where it was).
    pub fn move_solids(
        &mut self,
        params: &GridParams,
        fixed: &[u8],
        moving: &Shape,
        velocity: impl Fn(Vec3) -> Vec3 + Sync,
        push: bool,
    ) -> SolidMove {
        let d = self.dims;
        let mover = solid_mask(params, moving);
        let before = std::mem::take(&mut self.solid);
        self.solid = fixed.iter().zip(&mover).map(|(a, b)| a | b).collect();
        let mut rep = SolidMove::default();
        // gas of the newly covered cells, in cell order: to a fluid cell out along the normal
        let covered: Vec<usize> = (0..d.len())
            .filter(|&c| push && self.solid[c] != 0 && before[c] == 0)
            .collect();
        let dims = [d.nx, d.ny, d.nz];
        for &c in &covered {
            let (i, j, k) = d.ijk(c);
            let p = params.cell_center(i, j, k);
            // out through the face the solid moves forward through: a solid thinner than
            // its step has its nearest face behind, whose normal points back
            let n = moving.normal(p, 0.25 * params.dx);
            // (only a normal clearly against the motion: a side face's is across it)
            let v = velocity(p);
            let n = if n.dot(v) < -0.5 * v.length() { -n } else { n };
            let fluid = |q: [i64; 3]| -> Option<usize> {
                let inside = (0..3).all(|a| q[a] >= 0 && (q[a] as usize) < dims[a]);
                inside
                    .then(|| d.idx(q[0] as usize, q[1] as usize, q[2] as usize))
                    .filter(|&t| self.solid[t] == 0)
            };
            let g = params.to_grid(p);
            let along = (1..=6).find_map(|h| {
                let q = (g + n * (0.5 * h as f32)).floor();
                fluid([q.x as i64, q.y as i64, q.z as i64])
            });
            let (ii, jj, kk) = (i as i64, j as i64, k as i64);
            let beside = || {
                [
                    [1, 0, 0],
                    [-1, 0, 0],
                    [0, 1, 0],
                    [0, -1, 0],
                    [0, 0, 1],
                    [0, 0, -1],
                ]
                .iter()
                .find_map(|o| fluid([ii + o[0], jj + o[1], kk + o[2]]))
            };
            rep.covered += 1;
            match along.or_else(beside) {
                Some(t) => {
                    // amounts (smoke, fuel, flame) add up; a temperature is not an amount:
                    // the air it moves into is as hot as the hotter of the two
                    for (spec, f) in self.scalars.iter_mut() {
                        let v = std::mem::take(&mut f[c]);
                        if spec.density_like {
                            f[t] += v;
                        } else {
                            f[t] = f[t].max(v);
                        }
                    }
                }
                None => rep.stranded += 1,
            }
        }
        for c in covered {
            for (_, f) in self.scalars.iter_mut() {
                f[c] = 0.0;
            }
        }
        // the faces of a moving solid's cells (to the air and within it), with its
        // velocity there
        let closed = params.boundary.map(|b| b == Boundary::Closed);
        let movers: Vec<usize> = (0..d.len()).filter(|&c| mover[c] != 0).collect();
        for axis in 0..3 {
            let fd = d.face(axis);
            let mut faces: Vec<u32> = Vec::new();
            for &c in &movers {
                let (i, j, k) = d.ijk(c);
                let ijk = [i, j, k];
                for upper in [false, true] {
                    let mut nb = ijk;
                    let side = if upper {
                        nb[axis] += 1;
                        nb[axis] == dims[axis]
                    } else if nb[axis] == 0 {
                        true
                    } else {
                        nb[axis] -= 1;
                        false
                    };
                    // faces to the air and inside the moving solid (advection next to
                    // it samples those), not to a still obstacle or a closed side
                    let open = if side {
                        !closed[2 * axis + usize::from(upper)]
                    } else {
                        let nb = d.idx(nb[0], nb[1], nb[2]);
                        self.solid[nb] == 0 || mover[nb] != 0
                    };
                    if open {
                        let mut f = ijk;
                        f[axis] += usize::from(upper);
                        faces.push(fd.idx(f[0], f[1], f[2]) as u32);
                    }
                }
            }
            faces.sort_unstable();
            faces.dedup();
            let list: Vec<(u32, f32)> = faces
                .par_iter()
                .filter_map(|&f| {
                    let (i, j, k) = fd.ijk(f as usize);
                    let mut centre = params.cell_center(i, j, k);
                    centre[axis] -= 0.5 * params.dx;
                    let v = velocity(centre)[axis];
                    (v != 0.0).then_some((f, v))
                })
                .collect();
            self.solid_faces[axis] = list;
        }
        self.zero_solid_faces(params);
        rep
    }

    /// Writes the moving solids' face velocities (after the solid faces were zeroed).
    fn apply_solid_faces(&mut self) {
        for axis in 0..3 {
            let list = std::mem::take(&mut self.solid_faces[axis]);
            let arr = self.face_array_mut(axis);
            for &(f, v) in &list {
                arr[f as usize] = v;
            }
            self.solid_faces[axis] = list;
        }
    }

    /// Marks cells whose centre lies inside `shape` as solid.
    pub fn rasterize_solids(&mut self, params: &GridParams, shape: &Shape) {
        self.solid = solid_mask(params, shape);
        self.zero_solid_faces(params);
        for (_, f) in self.scalars.iter_mut() {
            for (x, &sd) in f.iter_mut().zip(&self.solid) {
                if sd != 0 {
                    *x = 0.0;
                }
            }
        }
    }

    pub fn velocity(&self) -> Velocity<'_> {
        Velocity {
            dims: self.dims,
            u: &self.u,
            v: &self.v,
            w: &self.w,
        }
    }

    /// Velocity at a world point.
    pub fn velocity_at(&self, params: &GridParams, p: Vec3) -> Vec3 {
        self.velocity().at(params.to_grid(p))
    }

    pub fn face_array_mut(&mut self, axis: usize) -> &mut Vec<f32> {
        match axis {
            0 => &mut self.u,
            1 => &mut self.v,
            _ => &mut self.w,
        }
    }
    pub fn face_array(&self, axis: usize) -> &[f32] {
        match axis {
            0 => &self.u,
            1 => &self.v,
            _ => &self.w,
        }
    }

    /// Sets the velocity of faces touching a solid cell or a closed side to zero.
    pub fn zero_solid_faces(&mut self, params: &GridParams) {
        let (d, closed) = (self.dims, params.boundary.map(|b| b == Boundary::Closed));
        for axis in 0..3 {
            let arr = match axis {
                0 => &mut self.u,
                1 => &mut self.v,
                _ => &mut self.w,
            };
            zero_faces(d, axis, arr, &self.solid, closed);
        }
        self.apply_solid_faces();
    }

    /// Σ m_g u over all faces, per axis: the grid's momentum for a cell mass `m_g`.
    pub fn momentum(&self, cell_mass: f64) -> [f64; 3] {
        [0, 1, 2].map(|a| {
            let f = self.face_array(a);
            det_total(f) * cell_mass
        })
    }

    /// ½ Σ m_g u² over all faces.
    pub fn kinetic_energy(&self, cell_mass: f64) -> f64 {
        (0..3)
            .map(|a| {
                let f = self.face_array(a);
                det_dot(f, f)
            })
            .sum::<f64>()
            * 0.5
            * cell_mass
    }

    /// Cell-centred velocity (the average of each cell's faces), for export.
    pub fn cell_velocities(&self) -> Vec<Vec3> {
        let d = self.dims;
        let (fu, fv, fw) = (d.face(0), d.face(1), d.face(2));
        (0..d.len())
            .into_par_iter()
            .map(|c| {
                let (i, j, k) = d.ijk(c);
                Vec3::new(
                    0.5 * (self.u[fu.idx(i, j, k)] + self.u[fu.idx(i + 1, j, k)]),
                    0.5 * (self.v[fv.idx(i, j, k)] + self.v[fv.idx(i, j + 1, k)]),
                    0.5 * (self.w[fw.idx(i, j, k)] + self.w[fw.idx(i, j, k + 1)]),
                )
            })
            .collect()
    }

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

/// Row by row over the face array `arr` of `axis` (dims `d.face(axis)`), in parallel
/// over z-slabs: `inner(faces, lo, hi)` for each run of faces with a cell on both sides
/// (`faces[i]` lies between cells `lo + i` below and `hi + i` above), `side(face, cell,
/// upper)` for each face on the domain's boundary (`cell` its one cell, `upper` whether
/// it is on the high side). The runs are whole rows (along x, the row less its two end
/// faces), so the callers' loops over them are branch-free and vectorise.
fn for_each_face_row<I, S>(d: Dims, axis: usize, arr: &mut [f32], inner: I, side: S)
where
    I: Fn(&mut [f32], usize, usize) + Sync,
    S: Fn(&mut f32, usize, bool) + Sync,
{
    let fd = d.face(axis);
    arr.par_chunks_mut(fd.slab())
        .enumerate()
        .for_each(|(k, slab)| {
            for (j, row) in slab.chunks_mut(fd.nx).enumerate() {
                if axis == 0 {
                    let (c, n) = (d.idx(0, j, k), d.nx);
                    side(&mut row[0], c, false);
                    inner(&mut row[1..n], c, c + 1);
                    side(&mut row[n], c + n - 1, true);
                    continue;
                }
                // a row of a y or z face array lines up with the cell rows on either
                // side of it
                let a = [0, j, k][axis];
                let cell_row = |a: usize| {
                    let mut ijk = [0, j, k];
                    ijk[axis] = a;
                    d.idx(ijk[0], ijk[1], ijk[2])
                };
                if a > 0 && a < d.axis_len(axis) {
                    inner(row, cell_row(a - 1), cell_row(a));
                } else {
                    let upper = a > 0;
                    let c = cell_row(if upper { a - 1 } else { 0 });
                    for (i, o) in row.iter_mut().enumerate() {
                        side(o, c + i, upper);
                    }
                }
            }
        });
}

/// The faces `zero_solid_faces` sets to zero, as runs (first face, count) per axis:
/// found once per solid mask and boundary, so the grid step's three calls write only
/// those faces instead of reading the solid mask around every face.
/// `mask` is scratch (a cell temporary with room for a face array: `fit`); it is left
/// `d.len()` long.
fn blocked_runs(
    d: Dims,
    axis: usize,
    solid: &[u8],
    closed: [bool; 6],
    mask: &mut Vec<f32>,
) -> Vec<(u32, u32)> {
    let fd = d.face(axis);
    fit(mask, fd.len(), face_room(d));
    mask.fill(1.0);
    zero_faces(d, axis, mask, solid, closed);
    let mut runs: Vec<(u32, u32)> = Vec::new();
    for (f, _) in mask.iter().enumerate().filter(|(_, m)| **m == 0.0) {
        match runs.last_mut() {
            Some((a, n)) if (*a + *n) as usize == f => *n += 1,
            _ => runs.push((f as u32, 1)),
        }
    }
    fit(mask, d.len(), face_room(d));
    runs
}

/// `GridState::zero_solid_faces` from the solver's runs (`blocked_runs`: the same faces),
/// the moving solids' faces then set to their velocity.
fn zero_blocked(blocked: &[Vec<(u32, u32)>; 3], s: &mut GridState) {
    for (axis, runs) in blocked.iter().enumerate() {
        let arr = s.face_array_mut(axis);
        for &(a, n) in runs {
            arr[a as usize..(a + n) as usize].fill(0.0);
        }
    }
    s.apply_solid_faces();
}

/// Sets the faces of the `axis` array that touch a solid cell or a closed side to zero.
fn zero_faces(d: Dims, axis: usize, arr: &mut [f32], solid: &[u8], closed: [bool; 6]) {
    for_each_face_row(
        d,
        axis,
        arr,
        |faces, lo, hi| {
            let n = faces.len();
            for ((o, &a), &b) in faces
                .iter_mut()
                .zip(&solid[lo..lo + n])
                .zip(&solid[hi..hi + n])
            {
                *o = if (a | b) != 0 { 0.0 } else { *o };
            }
        },
        |o, c, upper| {
            if closed[2 * axis + usize::from(upper)] || solid[c] != 0 {
                *o = 0.0;
            }
        },
    );
}

/// What one grid step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GridStepReport {
    pub pressure: SolveStats,
    /// max |∇·u| (1/s) after projection over cells untouched by effective pressure or
    /// divergence targets (neither in the cell nor in a face neighbour).
    pub max_divergence: f64,
    /// Seconds per stage, in order.
    pub stages: Stages,
}

/// The length of the largest face array of `d`: the room every cell temporary is given,
/// so that it can hold a velocity component in turn (`GridSolver::advect`).
fn face_room(d: Dims) -> usize {
    (0..3).map(|a| d.face(a).len()).max().unwrap_or(0)
}

/// Makes `v` `len` values long (new values zero) with room for `room`, reserving exactly:
/// a temporary that grows to a face array's length must not double its capacity.
fn fit(v: &mut Vec<f32>, len: usize, room: usize) {
    if v.capacity() < room {
        v.reserve_exact(room - v.len());
    }
    v.resize(len, 0.0);
}

/// How many cell temporaries the solver keeps (at least five; two per channel).
const CELL_TMP: usize = if 2 * channels::COUNT > 5 {
    2 * channels::COUNT
} else {
    5
};

/// The grid solver: owns its parameters, the Poisson hierarchy and scratch arrays only.
#[derive(Debug, Clone)]
pub struct GridSolver {
    pub params: GridParams,
    poisson: PoissonSolver,
    /// Solid mask the hierarchy was built for.
    built_for: Vec<u8>,
    /// The solid cells of `built_for`, where advection's results are cleared.
    solid_cells: Vec<u32>,
    /// Unknowns of the pressure system (fluid cells), as the hierarchy sees them.
    fluid: Vec<u8>,
    /// Stencil base of each backtraced point, one per sample of the largest layout.
    bases: Vec<u32>,
    /// Cell temporaries, each with room for a face array: two per channel for
    /// advection, which then holds the new velocity in them; the curl; the projection's
    /// right-hand side, total pressure and divergence targets.
    cell_tmp: [Vec<f32>; CELL_TMP],
    /// The faces `zero_solid_faces` zeroes, per axis (`blocked_runs`), for the solid mask
    /// `built_for` and the closed sides `blocked_closed` (None: not yet found).
    blocked: [Vec<(u32, u32)>; 3],
    blocked_closed: Option<[bool; 6]>,
}

impl GridSolver {
    pub fn new(params: GridParams, state: &GridState) -> Self {
        let d = params.dims;
        let fluid: Vec<u8> = state.solid.iter().map(|&s| u8::from(s == 0)).collect();
        let poisson = PoissonSolver::new(d, &fluid, params.open_sides());
        Self {
            fluid: poisson.fluid().to_vec(),
            poisson,
            built_for: state.solid.clone(),
            solid_cells: (0..d.len() as u32)
                .filter(|&c| state.solid[c as usize] != 0)
                .collect(),
            bases: vec![0; face_room(d)],
            // two per channel present (absent channels' pairs stay empty), at least five
            cell_tmp: std::array::from_fn(|i| {
                if i < (2 * state.scalars.count()).max(5) {
                    // a zeroed allocation (pages zeroed when first touched) with room
                    let mut t = vec![0.0; face_room(d)];
                    t.truncate(d.len());
                    t
                } else {
                    Vec::new()
                }
            }),
            blocked: Default::default(),
            blocked_closed: None,
            params,
        }
    }

    /// Bytes of the solver's hierarchy and scratch.
    pub fn bytes(&self) -> usize {
        self.poisson.bytes()
            + self.built_for.len()
            + self.solid_cells.len() * 4
            + self.fluid.len()
            + self.bases.len() * 4
            // the room each temporary is given (`face_room`), not its capacity, which a
            // restored state's arrays lack until their first step: the same count
            // whatever the run's history
            + self.cell_tmp.iter().filter(|t| !t.is_empty()).count()
                * face_room(self.params.dims)
                * 4
            + self.blocked.iter().map(|b| b.len() * 8).sum::<usize>()
    }

    /// Rebuilds the solver for a changed solid mask, and the blocked-face runs for
    /// changed closed sides.
    /// Whether it rebuilt.
    fn ensure_built(&mut self, s: &GridState) -> bool {
        let rebuild = s.solid != self.built_for;
        if rebuild {
            // what depends on the mask; the scratch buffers are kept (each pass writes
            // them before reading), so a moving solid does not reallocate them each step
            let d = self.params.dims;
            let fluid: Vec<u8> = s.solid.iter().map(|&c| u8::from(c == 0)).collect();
            self.poisson = PoissonSolver::new(d, &fluid, self.params.open_sides());
            self.fluid = self.poisson.fluid().to_vec();
            self.built_for.clone_from(&s.solid);
            self.solid_cells = (0..d.len() as u32)
                .filter(|&c| s.solid[c as usize] != 0)
                .collect();
            self.blocked_closed = None;
        }
        self.refresh_blocked();
        rebuild
    }

    /// Finds `blocked` where the solid mask or the closed sides changed.
    fn refresh_blocked(&mut self) {
        let closed = self.params.boundary.map(|b| b == Boundary::Closed);
        if self.blocked_closed != Some(closed) {
            let d = self.params.dims;
            let mask = &mut self.cell_tmp[0];
            self.blocked = [0, 1, 2].map(|a| blocked_runs(d, a, &self.built_for, closed, mask));
            self.blocked_closed = Some(closed);
        }
    }

    /// One grid step (§3.4 step 3): reaction drag and body forces, advection, temperature
    /// diffusion, projection with the effective pressure. Clears the frame accumulators.
    pub fn step(&mut self, s: &mut GridState) -> Result<GridStepReport, SimError> {
        let t = Instant::now();
        let rebuilt = self.ensure_built(s);
        let mut rep = GridStepReport::default();
        if rebuilt {
            // a moving solid changes the mask each step: the solver is rebuilt for it
            rep.stages.add("rebuild", t);
        }
        let mut stage = |name: &'static str, t: Instant| {
            rep.stages.add(name, t);
        };

        let t = Instant::now();
        self.apply_impulses(s);
        if self.params.combustion.is_some() {
            self.burn(s);
        }
        // sources, conversion and burning wrote the channels: catch their NaN by name
        for (c, f) in s.scalars.iter() {
            check_finite("forces", c.name, f)?;
        }
        check_finite("forces", "effective_pressure", &s.effective_pressure)?;
        self.body_forces(s);
        zero_blocked(&self.blocked, s);
        for (a, name) in ["u", "v", "w"].iter().enumerate() {
            check_finite("forces", name, s.face_array(a))?;
        }
        stage("forces", t);

        let t = Instant::now();
        self.advect(s);
        zero_blocked(&self.blocked, s);
        for (a, name) in ["u", "v", "w"].iter().enumerate() {
            check_finite("advection", name, s.face_array(a))?;
        }
        for (c, f) in s.scalars.iter() {
            check_finite("advection", c.name, f)?;
        }
        stage("advection", t);

        let t = Instant::now();
        self.diffuse(s);
        self.decay(s);
        for (c, f) in s.scalars.iter() {
            if (c.diffusion)(&self.params) > 0.0 || (c.decay)(&self.params) > 0.0 {
                check_finite("diffusion", c.name, f)?;
            }
        }
        stage("diffusion", t);

        let t = Instant::now();
        let (solve, maxdiv) = self.project_built(s);
        check_finite("projection", "pressure", &s.pressure)?;
        for (a, name) in ["u", "v", "w"].iter().enumerate() {
            check_finite("projection", name, s.face_array(a))?;
        }
        stage("projection", t);
        rep.pressure = solve;
        rep.max_divergence = maxdiv;
        s.effective_pressure.par_iter_mut().for_each(|p| *p = 0.0);
        s.divergence_target.clear();
        Ok(rep)
    }

    /// Burns the grid's fuel where it is hot enough (see [`Combustion`]) and turns this
    /// step's burnt fuel, the particles' included, into the divergence the projection
    /// honours.
    fn burn(&self, s: &mut GridState) {
        let Some(cb) = self.params.combustion else {
            return;
        };
        let dt = self.params.dt;
        let ns = self.params.dims.slab();
        let [smoke, temperature, fuel, flame, soot] = s.scalars.many_mut([
            Channel::Smoke,
            Channel::Temperature,
            Channel::Fuel,
            Channel::Flame,
            Channel::Soot,
        ]);
        smoke
            .par_chunks_mut(ns)
            .zip(temperature.par_chunks_mut(ns))
            .zip(fuel.par_chunks_mut(ns))
            .zip(flame.par_chunks_mut(ns))
            .zip(soot.par_chunks_mut(ns))
            .zip(s.burnt.par_chunks_mut(ns))
            .for_each(|(((((sm, te), fu), fl), so), bu)| {
                for c in 0..sm.len() {
                    if fu[c] > 0.0 {
                        let b = fu[c] * cb.burnt_fraction(te[c], dt);
                        if b > 0.0 {
                            fu[c] -= b;
                            te[c] += cb.heat * b;
                            sm[c] += cb.smoke * b;
                            fl[c] += cb.flame * b;
                            so[c] += cb.soot * b;
                            bu[c] += b;
                        }
                    }
                }
            });
        if cb.expansion != 0.0 {
            for (c, b) in s.burnt.iter().enumerate() {
                if *b > 0.0 && s.solid[c] == 0 {
                    s.divergence_target.push((c as u32, cb.expansion * b / dt));
                }
            }
        }
        s.burnt.iter_mut().for_each(|b| *b = 0.0);
    }

    fn apply_impulses(&self, s: &mut GridState) {
        let imp = std::mem::take(&mut s.impulses);
        for f in &imp {
            s.face_array_mut(f.axis as usize)[f.face as usize] += f.dv;
        }
    }

    /// Buoyancy (Fedkiw et al. 2001 eq 8) on v-faces and vorticity confinement (eq 11).
    fn body_forces(&mut self, s: &mut GridState) {
        let p = &self.params;
        let d = p.dims;
        let dt = p.dt;
        // buoyancy on interior v faces from the two adjacent cells
        if p.buoyancy_smoke != 0.0 || p.buoyancy_temperature != 0.0 {
            let fd = d.face(1);
            let (smoke, temp) = (&s.scalars[Channel::Smoke], &s.scalars[Channel::Temperature]);
            let (a, b) = (p.buoyancy_smoke, p.buoyancy_temperature);
            s.v.par_chunks_mut(fd.slab())
                .enumerate()
                .for_each(|(k, slab)| {
                    let nx = d.nx;
                    for j in 1..d.ny {
                        // the face row j between cell rows j − 1 and j
                        let (lo, hi) = (d.idx(0, j - 1, k), d.idx(0, j, k));
                        let (sl, sh) = (&smoke[lo..lo + nx], &smoke[hi..hi + nx]);
                        let (tl, th) = (&temp[lo..lo + nx], &temp[hi..hi + nx]);
                        let out = &mut slab[j * fd.nx..j * fd.nx + nx];
                        for (i, o) in out.iter_mut().enumerate() {
                            let sm = 0.5 * (sl[i] + sh[i]);
                            let tm = 0.5 * (tl[i] + th[i]);
                            *o += dt * (-a * sm + b * tm);
                        }
                    }
                });
        }
        if p.vorticity > 0.0 {
            self.vorticity_confinement(s);
        }
    }

    fn vorticity_confinement(&mut self, s: &mut GridState) {
        let p = &self.params;
        let d = p.dims;
        let (dx, dt, eps) = (p.dx, p.dt, p.vorticity);
        let [wx, wy, wz, wm, ..] = &mut self.cell_tmp;
        let (u, v, w, solid) = (&s.u, &s.v, &s.w, &s.solid);
        let fu = d.face(0);
        let fv = d.face(1);
        let fw = d.face(2);
        // ω = ∇ × u by central differences (one-sided at the domain edge), one array
        // per component, by z-slabs and rows. Per row, the cell-centred velocity
        // components the differences need (face averages) are first gathered into row
        // buffers, so the difference loop is branch-free and vectorises; the values and
        // their order of operations are those of the per-cell formula
        // (uc(+) − uc(−)) / (span·dx).
        let ns = d.slab();
        let nx = d.nx;
        // component `a` of the cell-centred velocity of row (j, k) into `out`
        let centre_row = |a: usize, j: usize, k: usize, out: &mut [f32]| {
            let (f, fd) = match a {
                0 => (u, fu),
                1 => (v, fv),
                _ => (w, fw),
            };
            let lo = fd.idx(0, j, k);
            let hi = lo + [1, fd.nx, fd.slab()][a];
            let (fl, fh) = (&f[lo..lo + out.len()], &f[hi..hi + out.len()]);
            for ((o, &x), &y) in out.iter_mut().zip(fl).zip(fh) {
                *o = 0.5 * (x + y);
            }
        };
        wx.par_chunks_mut(ns)
            .zip(wy.par_chunks_mut(ns).zip(wz.par_chunks_mut(ns)))
            .enumerate()
            .for_each_init(
                || vec![0.0f32; 10 * nx],
                |buf, (k, (ox, (oy, oz)))| {
                    let (km, kp) = (k.saturating_sub(1), (k + 1).min(d.nz - 1));
                    let den_z = (kp - km).max(1) as f32 * dx;
                    for j in 0..d.ny {
                        let (jm, jp) = (j.saturating_sub(1), (j + 1).min(d.ny - 1));
                        let den_y = (jp - jm).max(1) as f32 * dx;
                        let mut rows = buf.chunks_mut(nx);
                        let mut next = || rows.next().expect("10 row buffers");
                        let (ay, az) = (next(), next()); // row (j, k): y, z
                        let (bxm, bzm, bxp, bzp) = (next(), next(), next(), next()); // j ∓ 1: x, z
                        let (cxm, cym, cxp, cyp) = (next(), next(), next(), next()); // k ∓ 1: x, y
                        centre_row(1, j, k, ay);
                        centre_row(2, j, k, az);
                        centre_row(0, jm, k, bxm);
                        centre_row(2, jm, k, bzm);
                        centre_row(0, jp, k, bxp);
                        centre_row(2, jp, k, bzp);
                        centre_row(0, j, km, cxm);
                        centre_row(1, j, km, cym);
                        centre_row(0, j, kp, cxp);
                        centre_row(1, j, kp, cyp);
                        let sd = &solid[k * ns + j * nx..k * ns + (j + 1) * nx];
                        let o = j * nx..(j + 1) * nx;
                        let (ox, oy, oz) = (&mut ox[o.clone()], &mut oy[o.clone()], &mut oz[o]);
                        // cell i from its neighbours im, ip along x (one-sided at the
                        // row's ends)
                        let at = |i: usize, im: usize, ip: usize| {
                            curl_of(
                                [ay[ip], ay[im], az[ip], az[im]],
                                (ip - im).max(1) as f32 * dx,
                                [bxp[i], bxm[i], bzp[i], bzm[i]],
                                den_y,
                                [cxp[i], cxm[i], cyp[i], cym[i]],
                                den_z,
                            )
                        };
                        let solid_or = |s: u8, c| if s != 0 { (0.0, 0.0, 0.0) } else { c };
                        let ends = [
                            (0, at(0, 0, 1.min(nx - 1))),
                            (nx - 1, at(nx - 1, nx.saturating_sub(2), nx - 1)),
                        ];
                        if nx > 2 {
                            // the interior as slices of one length, so the loop has no
                            // bounds checks and vectorises
                            let n = nx - 2;
                            let den_x = 2.0 * dx;
                            let (aym, ayp, azm, azp) = (&ay[..n], &ay[2..], &az[..n], &az[2..]);
                            let (bxm, bxp, bzm, bzp) =
                                (&bxm[1..=n], &bxp[1..=n], &bzm[1..=n], &bzp[1..=n]);
                            let (cxm, cxp, cym, cyp) =
                                (&cxm[1..=n], &cxp[1..=n], &cym[1..=n], &cyp[1..=n]);
                            let sd = &sd[1..=n];
                            let (ox, oy, oz) = (&mut ox[1..=n], &mut oy[1..=n], &mut oz[1..=n]);
                            for m in 0..n {
                                let c = curl_of(
                                    [ayp[m], aym[m], azp[m], azm[m]],
                                    den_x,
                                    [bxp[m], bxm[m], bzp[m], bzm[m]],
                                    den_y,
                                    [cxp[m], cxm[m], cyp[m], cym[m]],
                                    den_z,
                                );
                                (ox[m], oy[m], oz[m]) = solid_or(sd[m], c);
                            }
                        }
                        for (i, c) in ends {
                            (ox[i], oy[i], oz[i]) = solid_or(sd[i], c);
                        }
                    }
                },
            );
        wm.par_iter_mut()
            .zip(wx.par_iter().zip(wy.par_iter().zip(wz.par_iter())))
            .for_each(|(m, (&x, (&y, &z)))| *m = Vec3::new(x, y, z).length());
        // f = ε dx (N × ω), N = ∇|ω| / |∇|ω||, written per component over ω (each cell
        // reads only its own ω)
        let wm = &*wm;
        wx.par_chunks_mut(ns)
            .zip(wy.par_chunks_mut(ns).zip(wz.par_chunks_mut(ns)))
            .enumerate()
            .for_each(|(k, (ox, (oy, oz)))| {
                let (km, kp) = (k.saturating_sub(1), (k + 1).min(d.nz - 1));
                for j in 0..d.ny {
                    let (jm, jp) = (j.saturating_sub(1), (j + 1).min(d.ny - 1));
                    let row = |j: usize, k: usize| &wm[d.idx(0, j, k)..d.idx(0, j, k) + nx];
                    let (wc, wym, wyp, wzm, wzp) =
                        (row(j, k), row(jm, k), row(jp, k), row(j, km), row(j, kp));
                    let sd = &solid[d.idx(0, j, k)..d.idx(0, j, k) + nx];
                    let o = j * nx..(j + 1) * nx;
                    let (ox, oy, oz) = (&mut ox[o.clone()], &mut oy[o.clone()], &mut oz[o]);
                    // computed for every cell and then selected (no branch in the row
                    // loop, which vectorises): zero in solids and where |∇|ω|| is tiny
                    let mut force = |i: usize, gx: f32| {
                        let nv = Vec3::new(gx, wyp[i] - wym[i], wzp[i] - wzm[i]);
                        let len = nv.length();
                        let f = (nv / len).cross(Vec3::new(ox[i], oy[i], oz[i])) * (eps * dx);
                        let keep = sd[i] == 0 && (len >= 1e-12 || len.is_nan());
                        let f = if keep { f } else { Vec3::ZERO };
                        (ox[i], oy[i], oz[i]) = (f.x, f.y, f.z);
                    };
                    force(0, wc[1.min(nx - 1)] - wc[0]);
                    for i in 1..nx - 1 {
                        force(i, wc[i + 1] - wc[i - 1]);
                    }
                    if nx > 1 {
                        force(nx - 1, wc[nx - 1] - wc[nx - 2]);
                    }
                }
            });
        let comps = [&self.cell_tmp[0], &self.cell_tmp[1], &self.cell_tmp[2]];
        for (axis, fc) in comps.into_iter().enumerate() {
            for_each_face_row(
                d,
                axis,
                s.face_array_mut(axis),
                |faces, lo, hi| {
                    let n = faces.len();
                    for ((o, &a), &b) in faces.iter_mut().zip(&fc[lo..lo + n]).zip(&fc[hi..hi + n])
                    {
                        *o += dt * (0.5 * (a + b));
                    }
                },
                |_, _, _| (),
            );
        }
    }

    fn advect(&mut self, s: &mut GridState) {
        let p = &self.params;
        let d = p.dims;
        let dtc = p.dt / p.dx;
        let scheme = p.advection;
        let (n, room) = (d.len(), face_room(d));
        let bases = &mut self.bases;
        // every channel through the old velocity, sharing one backtrace; each takes two
        // cell temporaries (result, scratch)
        let l = Layout::cells(d);
        let (pairs, _) = self.cell_tmp.split_at_mut(2 * channels::COUNT);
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
            advect::advect(scheme, &mut f, l, vel, dtc, bases);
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
    }

    /// Explicit diffusion of every channel with a coefficient (temperature's k_T, eq 10),
    /// no flux through solids or sides, substepped to stay stable (k Δt / dx² ≤ 1/6 per
    /// substep).
    fn diffuse(&mut self, s: &mut GridState) {
        for ch in channels::CHANNELS.iter() {
            let k = (ch.diffusion)(&self.params);
            if k > 0.0 {
                self.diffuse_channel(s, ch.channel, k);
            }
        }
    }

    fn diffuse_channel(&mut self, s: &mut GridState, ch: Channel, coefficient: f32) {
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
    fn decay(&self, s: &mut GridState) {
        let p = &self.params;
        for (c, field) in s.scalars.iter_mut() {
            let rate = (c.decay)(p);
            if rate > 0.0 {
                let f = (-rate * p.dt).exp();
                field.par_iter_mut().for_each(|x| *x *= f);
            }
        }
    }

    /// Pressure projection with the effective pressure of eq 13: solve `A p = b`, then
    /// subtract `Δt/dx ∇(p + Δp)` from the face velocities. Returns the solve statistics
    /// and the largest remaining divergence over cells without effective pressure.
    pub fn project(&mut self, s: &mut GridState) -> (SolveStats, f64) {
        self.ensure_built(s);
        self.project_built(s)
    }

    /// `project` once the solver is built for `s`'s solids (`ensure_built`).
    fn project_built(&mut self, s: &mut GridState) -> (SolveStats, f64) {
        let p = &self.params;
        let d = p.dims;
        let (dx, dt) = (p.dx, p.dt);
        let fluid = &self.fluid;
        // the right-hand side in the first cell temporary (free until the next step)
        let [rhs, _, _, total, div_target, ..] = &mut self.cell_tmp;
        div_target.par_iter_mut().for_each(|x| *x = 0.0);
        for &(c, dv) in &s.divergence_target {
            div_target[c as usize] += dv;
        }
        {
            let (u, v, w) = (&s.u, &s.v, &s.w);
            let div_target = &*div_target;
            rhs.par_chunks_mut(d.slab())
                .enumerate()
                .for_each(|(k, slab)| {
                    for j in 0..d.ny {
                        let flux_out = flux_row(d, u, v, w, j, k);
                        for i in 0..d.nx {
                            let c = d.idx(i, j, k);
                            let flux = flux_out(i);
                            // A p = −(dx/Δt)(flux − div_target·dx)
                            slab[j * d.nx + i] = if fluid[c] != 0 {
                                -(dx / dt) * (flux - div_target[c] * dx)
                            } else {
                                0.0
                            };
                        }
                    }
                });
        }
        let stats = self.poisson.solve(rhs, &mut s.pressure, p.pressure);
        // total pressure = solved + effective
        total
            .par_iter_mut()
            .zip(s.pressure.par_iter().zip(s.effective_pressure.par_iter()))
            .zip(fluid.par_iter())
            .for_each(|((t, (a, b)), &f)| *t = if f != 0 { a + b } else { 0.0 });
        let total = &*total;
        let scale = dt / dx;
        let open = p.open_sides();
        for axis in 0..3 {
            for_each_face_row(
                d,
                axis,
                s.face_array_mut(axis),
                |faces, lo, hi| {
                    let n = faces.len();
                    let (fl, fh) = (&fluid[lo..lo + n], &fluid[hi..hi + n]);
                    let (tl, th) = (&total[lo..lo + n], &total[hi..hi + n]);
                    for (i, o) in faces.iter_mut().enumerate() {
                        let g = *o - scale * (th[i] - tl[i]);
                        // fluid on both sides: the gradient; fluid on one side: a face
                        // against a solid, no flow through it; none: untouched
                        *o = if (fl[i] & fh[i]) != 0 {
                            g
                        } else if (fl[i] | fh[i]) != 0 {
                            0.0
                        } else {
                            *o
                        };
                    }
                },
                |o, c, upper| {
                    if open[2 * axis + usize::from(upper)] && fluid[c] != 0 {
                        if upper {
                            *o += scale * total[c];
                        } else {
                            *o -= scale * total[c];
                        }
                    }
                },
            );
        }
        zero_blocked(&self.blocked, s);
        let (u, v, w) = (&s.u, &s.v, &s.w);
        let (eff, dtg) = (&s.effective_pressure, &*div_target);
        // Δp in a cell also changes the flux of its six neighbours (u −= Δt/dx ∇Δp), so a
        // cell is excluded when it or a face neighbour carries effective pressure or a
        // divergence target: the touched cells as 0/1 into the advection's base scratch,
        // then per row their union with the neighbours' (row loops that vectorise)
        let touched = &mut self.bases[..d.len()];
        touched
            .par_iter_mut()
            .zip(eff.par_iter().zip(dtg.par_iter()))
            .with_min_len(4096)
            .for_each(|(t, (&e, &g))| *t = u32::from(e != 0.0 || g != 0.0));
        let touched = &*touched;
        let nx = d.nx;
        // by rows (max is order independent, so any split gives the same value; the max
        // of the f32 values is the max of their f64 conversions)
        let maxdiv = (0..d.nz)
            .into_par_iter()
            .map_init(
                || vec![0u32; nx],
                |near, k| {
                    let mut m = 0.0f32;
                    for j in 0..d.ny {
                        let c0 = d.idx(0, j, k);
                        let t = &touched[c0..c0 + nx];
                        near.copy_from_slice(t);
                        for i in 1..nx {
                            near[i] |= t[i - 1];
                        }
                        for i in 0..nx - 1 {
                            near[i] |= t[i + 1];
                        }
                        let others = [
                            (j > 0).then(|| c0 - nx),
                            (j + 1 < d.ny).then(|| c0 + nx),
                            (k > 0).then(|| c0 - d.slab()),
                            (k + 1 < d.nz).then(|| c0 + d.slab()),
                        ];
                        for c in others.into_iter().flatten() {
                            for (n, &o) in near.iter_mut().zip(&touched[c..c + nx]) {
                                *n |= o;
                            }
                        }
                        let flux_out = flux_row(d, u, v, w, j, k);
                        let fl = &fluid[c0..c0 + nx];
                        for i in 0..nx {
                            if fl[i] != 0 && near[i] == 0 {
                                m = m.max((flux_out(i) / dx).abs());
                            }
                        }
                    }
                    m as f64
                },
            )
            .reduce(|| 0.0, f64::max);
        (stats, maxdiv)
    }
}

/// ω = ∇ × u of one cell from central (or one-sided) differences of the cell-centred
/// velocity: `x` = (v, v, w, w) at the x neighbours (+, −, +, −) over `den_x`, `y` = (u,
/// u, w, w) at the y neighbours over `den_y`, `z` = (u, u, v, v) at the z neighbours
/// over `den_z`.
#[inline(always)]
fn curl_of(
    [vxp, vxm, wxp, wxm]: [f32; 4],
    den_x: f32,
    [uyp, uym, wyp, wym]: [f32; 4],
    den_y: f32,
    [uzp, uzm, vzp, vzm]: [f32; 4],
    den_z: f32,
) -> (f32, f32, f32) {
    let (dxy, dxz) = ((vxp - vxm) / den_x, (wxp - wxm) / den_x);
    let (dyx, dyz) = ((uyp - uym) / den_y, (wyp - wym) / den_y);
    let (dzx, dzy) = ((uzp - uzm) / den_z, (vzp - vzm) / den_z);
    (dyz - dzy, dzx - dxz, dxy - dyx)
}

/// Net outward face velocity of cell i of row (j, k), m/s (divergence × dx), as a
/// function of i (the row's face offsets are found once).
#[inline(always)]
fn flux_row<'a>(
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

fn vel_component<'a>(v: &Velocity<'a>, axis: usize) -> &'a [f32] {
    match axis {
        0 => v.u,
        1 => v.v,
        _ => v.w,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The faces to zero, face by face from their cells' (i, j, k) (no row logic).
    fn blocked_reference(d: Dims, axis: usize, solid: &[u8], closed: [bool; 6]) -> Vec<bool> {
        let fd = d.face(axis);
        (0..fd.len())
            .map(|f| {
                let (i, j, k) = fd.ijk(f);
                let a = [i, j, k][axis];
                let cell = |a: usize| {
                    let mut ijk = [i, j, k];
                    ijk[axis] = a;
                    solid[d.idx(ijk[0], ijk[1], ijk[2])] != 0
                };
                if a == 0 {
                    closed[2 * axis] || cell(0)
                } else if a == d.axis_len(axis) {
                    closed[2 * axis + 1] || cell(a - 1)
                } else {
                    cell(a - 1) || cell(a)
                }
            })
            .collect()
    }

    #[test]
    fn blocked_runs_and_zero_solid_faces_zero_exactly_the_faces_touching_solids_or_walls() {
        let d = Dims::new(9, 7, 6);
        let mut params = GridParams::new(d, 0.1);
        params.boundary = [
            Boundary::Open,
            Boundary::Closed,
            Boundary::Closed,
            Boundary::Open,
            Boundary::Closed,
            Boundary::Open,
        ];
        let closed = params.boundary.map(|b| b == Boundary::Closed);
        let mut state = GridState::new(d);
        // a block, a single cell and a cell on the domain's edge
        for c in 0..d.len() {
            let (i, j, k) = d.ijk(c);
            let block = (2..5).contains(&i) && (1..3).contains(&j) && (2..4).contains(&k);
            state.solid[c] = u8::from(block || (i, j, k) == (7, 5, 1) || (i, j, k) == (0, 3, 5));
        }
        let ones = |s: &mut GridState| {
            for a in 0..3 {
                s.face_array_mut(a).iter_mut().for_each(|v| *v = 1.0);
            }
        };
        let mut by_rows = state.clone();
        ones(&mut by_rows);
        by_rows.zero_solid_faces(&params);
        let mut by_runs = state.clone();
        ones(&mut by_runs);
        let solver = {
            let mut s = GridSolver::new(params.clone(), &state);
            s.refresh_blocked();
            s
        };
        zero_blocked(&solver.blocked, &mut by_runs);
        for axis in 0..3 {
            let want = blocked_reference(d, axis, &state.solid, closed);
            assert!(want.iter().any(|&b| b) && want.iter().any(|&b| !b));
            for (name, got) in [("rows", &by_rows), ("runs", &by_runs)] {
                let zeroed: Vec<bool> = got.face_array(axis).iter().map(|&v| v == 0.0).collect();
                assert_eq!(zeroed, want, "{name}, axis {axis}");
            }
        }
    }

    #[test]
    fn project_after_a_solid_change_blocks_the_new_solid_faces() {
        let d = Dims::new(8, 8, 8);
        let params = GridParams::new(d, 0.1);
        let mut state = GridState::new(d);
        let mut solver = GridSolver::new(params.clone(), &state);
        // a solid cell appears after the solver was built (no `step` in between)
        let c = d.idx(4, 4, 4);
        state.solid[c] = 1;
        for a in 0..3 {
            state.face_array_mut(a).iter_mut().for_each(|v| *v = 0.5);
        }
        solver.project(&mut state);
        let (fu, fv, fw) = (d.face(0), d.face(1), d.face(2));
        for (a, f) in [(0, fu.idx(4, 4, 4)), (0, fu.idx(5, 4, 4))]
            .into_iter()
            .chain([(1, fv.idx(4, 4, 4)), (1, fv.idx(4, 5, 4))])
            .chain([(2, fw.idx(4, 4, 4)), (2, fw.idx(4, 4, 5))])
        {
            assert_eq!(state.face_array(a)[f], 0.0, "axis {a} face {f}");
        }
    }
}
