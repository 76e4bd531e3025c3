//! The low-speed gas: an incompressible, inviscid MAC grid (Fedkiw, Stam and Jensen 2001)
//! with smoke and temperature, the grid half of Gao et al. 2009 §3.2. State, parameters and
//! the solver's scratch memory are separate types.

use super::advect::{self, Layout, Scheme, Velocity};
use super::error::{SimError, check_finite};
use super::field::{Dims, det_sum};
use super::pressure::{PoissonSolver, SolveParams, SolveStats};
use super::shapes::Shape;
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
    /// Downward acceleration per unit of smoke density, m/s² (Fedkiw's α). Default 0.
    pub buoyancy_smoke: f32,
    /// Upward acceleration per kelvin above ambient, m/s²/K (Fedkiw's β). Default 0.02.
    pub buoyancy_temperature: f32,
    /// Vorticity confinement ε (dimensionless; force = ε dx (N × ω)). Default 0.05.
    pub vorticity: f32,
    /// Temperature diffusion k_T of eq 10, m²/s. Default 0.
    pub temperature_diffusion: f32,
    /// Exponential smoke decay rate, 1/s. Default 0 (smoke is conserved).
    pub smoke_dissipation: f32,
    /// Exponential cooling of temperature toward ambient, 1/s. Default 0.
    pub cooling: f32,
    pub advection: Scheme,
    pub pressure: SolveParams,
    /// −x, +x, −y, +y, −z, +z.
    pub boundary: [Boundary; 6],
}

impl GridParams {
    pub fn new(dims: Dims, dx: f32) -> Self {
        let mut boundary = [Boundary::Open; 6];
        boundary[2] = Boundary::Closed; // the ground
        Self {
            dims,
            dx,
            origin: Vec3::ZERO,
            dt: 1.0 / 30.0,
            buoyancy_smoke: 0.0,
            buoyancy_temperature: 0.02,
            vorticity: 0.05,
            temperature_diffusion: 0.0,
            smoke_dissipation: 0.0,
            cooling: 0.0,
            advection: Scheme::MacCormack,
            pressure: SolveParams::default(),
            boundary,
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
    /// Smoke density (render units).
    pub smoke: Vec<f32>,
    /// Temperature above ambient, kelvin.
    pub temperature: Vec<f32>,
    /// 1 where a cell is solid.
    pub solid: Vec<u8>,
    /// Effective pressure of eq 13 accumulated this frame, m²/s².
    pub effective_pressure: Vec<f32>,
    /// Smoke of fast particles splatted for rendering this frame (§3.4 step 2).
    pub render_density: Vec<f32>,
    /// Reaction drag queued by the particle substeps.
    pub impulses: Vec<FaceImpulse>,
    /// Divergence (1/s) imposed on cells this step by divergence sources.
    pub divergence_target: Vec<(u32, f32)>,
}

impl GridState {
    pub fn new(dims: Dims) -> Self {
        let n = dims.len();
        Self {
            dims,
            u: vec![0.0; dims.face(0).len()],
            v: vec![0.0; dims.face(1).len()],
            w: vec![0.0; dims.face(2).len()],
            pressure: vec![0.0; n],
            smoke: vec![0.0; n],
            temperature: vec![0.0; n],
            solid: vec![0; n],
            effective_pressure: vec![0.0; n],
            render_density: vec![0.0; n],
            impulses: Vec::new(),
            divergence_target: Vec::new(),
        }
    }

    /// Marks cells whose centre lies inside `shape` as solid.
    pub fn rasterize_solids(&mut self, params: &GridParams, shape: &Shape) {
        let d = self.dims;
        self.solid.par_iter_mut().enumerate().for_each(|(c, s)| {
            let (i, j, k) = d.ijk(c);
            *s = u8::from(shape.contains(params.cell_center(i, j, k)));
        });
        self.zero_solid_faces(params);
        for c in 0..d.len() {
            if self.solid[c] != 0 {
                self.smoke[c] = 0.0;
                self.temperature[c] = 0.0;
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
        let d = self.dims;
        let solid = &self.solid;
        let closed = params.boundary.map(|b| b == Boundary::Closed);
        for axis in 0..3 {
            let arr = match axis {
                0 => &mut self.u,
                1 => &mut self.v,
                _ => &mut self.w,
            };
            for_each_face(d, axis, arr, |o, lo, up| {
                let blocked = match (lo, up) {
                    (None, Some(c)) => closed[2 * axis] || solid[c] != 0,
                    (Some(c), None) => closed[2 * axis + 1] || solid[c] != 0,
                    (Some(l), Some(u)) => solid[u] != 0 || solid[l] != 0,
                    (None, None) => false,
                };
                if blocked {
                    *o = 0.0;
                }
            });
        }
    }

    /// Σ m_g u over all faces, per axis: the grid's momentum for a cell mass `m_g`.
    pub fn momentum(&self, cell_mass: f64) -> [f64; 3] {
        [0, 1, 2].map(|a| {
            let f = self.face_array(a);
            det_sum(f.len(), |i| f[i] as f64) * cell_mass
        })
    }

    /// ½ Σ m_g u² over all faces.
    pub fn kinetic_energy(&self, cell_mass: f64) -> f64 {
        (0..3)
            .map(|a| {
                let f = self.face_array(a);
                det_sum(f.len(), |i| (f[i] as f64).powi(2))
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

    /// The output density of §3.4 step 4: grid smoke plus the fast particles' splat.
    pub fn merged_density(&self, out: &mut Vec<f32>) {
        out.resize(self.dims.len(), 0.0);
        out.par_iter_mut()
            .zip(self.smoke.par_iter().zip(self.render_density.par_iter()))
            .for_each(|(o, (s, r))| *o = s + r);
    }
}

/// Calls `f(face, lower, upper)` for every face of the `axis` array `arr` (dims
/// `d.face(axis)`), with the indices of the cells below and above the face (None outside
/// the domain), in parallel over z-slabs. Row by row, so the cell indices come from a
/// running offset instead of a division per face.
fn for_each_face<F>(d: Dims, axis: usize, arr: &mut [f32], f: F)
where
    F: Fn(&mut f32, Option<usize>, Option<usize>) + Sync,
{
    let fd = d.face(axis);
    arr.par_chunks_mut(fd.slab())
        .enumerate()
        .for_each(|(k, slab)| {
            for (j, row) in slab.chunks_mut(fd.nx).enumerate() {
                let a = [0, j, k][axis];
                if axis == 0 {
                    let c = d.idx(0, j, k);
                    let last = d.nx;
                    f(&mut row[0], None, Some(c));
                    for (i, o) in row[1..last].iter_mut().enumerate() {
                        f(o, Some(c + i), Some(c + i + 1));
                    }
                    f(&mut row[last], Some(c + last - 1), None);
                } else {
                    // a row of a y or z face array lines up with the cell rows on either
                    // side of it
                    let cell_row = |a: usize| {
                        let mut ijk = [0, j, k];
                        ijk[axis] = a;
                        d.idx(ijk[0], ijk[1], ijk[2])
                    };
                    let up = (a < d.axis_len(axis)).then(|| cell_row(a));
                    let lo = (a > 0).then(|| cell_row(a - 1));
                    for (i, o) in row.iter_mut().enumerate() {
                        f(o, lo.map(|c| c + i), up.map(|c| c + i));
                    }
                }
            }
        });
}

/// What one grid step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GridStepReport {
    pub pressure: SolveStats,
    /// max |∇·u| (1/s) after projection over cells untouched by effective pressure or
    /// divergence targets (neither in the cell nor in a face neighbour).
    pub max_divergence: f64,
    /// Seconds per stage, in order.
    pub stages: Vec<(&'static str, f64)>,
}

/// The grid solver: owns its parameters, the Poisson hierarchy and scratch arrays only.
#[derive(Debug, Clone)]
pub struct GridSolver {
    pub params: GridParams,
    poisson: PoissonSolver,
    /// Solid mask the hierarchy was built for.
    built_for: Vec<u8>,
    /// Unknowns of the pressure system (fluid cells), as the hierarchy sees them.
    fluid: Vec<u8>,
    face_tmp: [Vec<f32>; 3],
    /// MacCormack's backward pass for a face component (sized for the largest).
    face_scratch: Vec<f32>,
    /// Stencil base of each backtraced point, one per sample of the largest layout.
    bases: Vec<u32>,
    cell_tmp: [Vec<f32>; 5],
    rhs: Vec<f32>,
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
            face_tmp: [0, 1, 2].map(|a| vec![0.0; d.face(a).len()]),
            face_scratch: vec![0.0; (0..3).map(|a| d.face(a).len()).max().unwrap_or(0)],
            bases: vec![0; (0..3).map(|a| d.face(a).len()).max().unwrap_or(0)],
            cell_tmp: std::array::from_fn(|_| vec![0.0; d.len()]),
            rhs: vec![0.0; d.len()],
            params,
        }
    }

    /// One grid step (§3.4 step 3): reaction drag and body forces, advection, temperature
    /// diffusion, projection with the effective pressure. Clears the frame accumulators.
    pub fn step(&mut self, s: &mut GridState) -> Result<GridStepReport, SimError> {
        if s.solid != self.built_for {
            *self = GridSolver::new(self.params.clone(), s);
        }
        let mut rep = GridStepReport::default();
        let mut stage =
            |name: &'static str, t: Instant| rep.stages.push((name, t.elapsed().as_secs_f64()));

        let t = Instant::now();
        self.apply_impulses(s);
        // sources and conversion wrote smoke and temperature: catch their NaN by name
        check_finite("forces", "smoke", &s.smoke)?;
        check_finite("forces", "temperature", &s.temperature)?;
        check_finite("forces", "effective_pressure", &s.effective_pressure)?;
        self.body_forces(s);
        s.zero_solid_faces(&self.params);
        for (a, name) in ["u", "v", "w"].iter().enumerate() {
            check_finite("forces", name, s.face_array(a))?;
        }
        stage("forces", t);

        let t = Instant::now();
        self.advect(s);
        s.zero_solid_faces(&self.params);
        for (a, name) in ["u", "v", "w"].iter().enumerate() {
            check_finite("advection", name, s.face_array(a))?;
        }
        check_finite("advection", "smoke", &s.smoke)?;
        check_finite("advection", "temperature", &s.temperature)?;
        stage("advection", t);

        let t = Instant::now();
        self.diffuse_temperature(s);
        self.decay(s);
        check_finite("diffusion", "temperature", &s.temperature)?;
        stage("diffusion", t);

        let t = Instant::now();
        let (solve, maxdiv) = self.project(s);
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
            let (smoke, temp) = (&s.smoke, &s.temperature);
            let (a, b) = (p.buoyancy_smoke, p.buoyancy_temperature);
            s.v.par_chunks_mut(fd.slab())
                .enumerate()
                .for_each(|(k, slab)| {
                    for j in 1..d.ny {
                        for i in 0..d.nx {
                            let lo = d.idx(i, j - 1, k);
                            let hi = d.idx(i, j, k);
                            let sm = 0.5 * (smoke[lo] + smoke[hi]);
                            let tm = 0.5 * (temp[lo] + temp[hi]);
                            slab[j * fd.nx + i] += dt * (-a * sm + b * tm);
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
        let [wx, wy, wz, wm, _] = &mut self.cell_tmp;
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
            for (i, o) in out.iter_mut().enumerate() {
                *o = 0.5 * (f[lo + i] + f[hi + i]);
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
                        let curl = |i: usize, im: usize, ip: usize| {
                            let den_x = (ip - im).max(1) as f32 * dx;
                            let (dxy, dxz) = ((ay[ip] - ay[im]) / den_x, (az[ip] - az[im]) / den_x);
                            let (dyx, dyz) = ((bxp[i] - bxm[i]) / den_y, (bzp[i] - bzm[i]) / den_y);
                            let (dzx, dzy) = ((cxp[i] - cxm[i]) / den_z, (cyp[i] - cym[i]) / den_z);
                            (dyz - dzy, dzx - dxz, dxy - dyx)
                        };
                        let mut put = |i: usize, c: (f32, f32, f32)| {
                            (ox[i], oy[i], oz[i]) = if sd[i] != 0 { (0.0, 0.0, 0.0) } else { c };
                        };
                        put(0, curl(0, 0, 1.min(nx - 1)));
                        for i in 1..nx - 1 {
                            put(i, curl(i, i - 1, i + 1));
                        }
                        put(nx - 1, curl(nx - 1, nx.saturating_sub(2), nx - 1));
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
                    for i in 0..nx {
                        let n = j * nx + i;
                        let f = if sd[i] != 0 {
                            Vec3::ZERO
                        } else {
                            let gx = wc[(i + 1).min(nx - 1)] - wc[i.saturating_sub(1)];
                            let nv = Vec3::new(gx, wyp[i] - wym[i], wzp[i] - wzm[i]);
                            let len = nv.length();
                            if len < 1e-12 {
                                Vec3::ZERO
                            } else {
                                (nv / len).cross(Vec3::new(ox[n], oy[n], oz[n])) * (eps * dx)
                            }
                        };
                        (ox[n], oy[n], oz[n]) = (f.x, f.y, f.z);
                    }
                }
            });
        let comps = [&self.cell_tmp[0], &self.cell_tmp[1], &self.cell_tmp[2]];
        for (axis, fc) in comps.into_iter().enumerate() {
            for_each_face(d, axis, s.face_array_mut(axis), |o, lo, up| {
                if let (Some(l), Some(u)) = (lo, up) {
                    let f = 0.5 * (fc[l] + fc[u]);
                    *o += dt * f;
                }
            });
        }
    }

    fn advect(&mut self, s: &mut GridState) {
        let p = &self.params;
        let d = p.dims;
        let dtc = p.dt / p.dx;
        let scheme = p.advection;
        // velocity: advect each component through the old velocity field
        let [nu, nv, nw] = &mut self.face_tmp;
        let bases = &mut self.bases;
        {
            let vel = s.velocity();
            for (axis, dst) in [&mut *nu, &mut *nv, &mut *nw].into_iter().enumerate() {
                let l = Layout::face(d, axis);
                let scratch = &mut self.face_scratch[..l.dims.len()];
                let mut f = [advect::Field {
                    src: vel_component(&vel, axis),
                    dst,
                    scratch,
                }];
                advect::advect(scheme, &mut f, l, vel, dtc, bases);
            }
        }
        // scalars through the old velocity too (before swapping in the new one), sharing
        // one backtrace
        let l = Layout::cells(d);
        let [c0, c1, c2, c3, _] = &mut self.cell_tmp;
        {
            let vel = s.velocity();
            let mut f = [
                advect::Field {
                    src: &s.smoke,
                    dst: c0,
                    scratch: c1,
                },
                advect::Field {
                    src: &s.temperature,
                    dst: c2,
                    scratch: c3,
                },
            ];
            advect::advect(scheme, &mut f, l, vel, dtc, bases);
        }
        std::mem::swap(&mut s.smoke, c0);
        std::mem::swap(&mut s.temperature, c2);
        std::mem::swap(&mut s.u, nu);
        std::mem::swap(&mut s.v, nv);
        std::mem::swap(&mut s.w, nw);
        let solid = &s.solid;
        s.smoke
            .par_iter_mut()
            .zip(s.temperature.par_iter_mut())
            .zip(solid.par_iter())
            .for_each(|((sm, t), &sd)| {
                if sd != 0 {
                    *sm = 0.0;
                    *t = 0.0;
                }
            });
    }

    /// Explicit diffusion of temperature only (eq 10), no flux through solids or sides,
    /// substepped to stay stable (k_T Δt / dx² ≤ 1/6 per substep).
    fn diffuse_temperature(&mut self, s: &mut GridState) {
        let p = &self.params;
        if p.temperature_diffusion <= 0.0 {
            return;
        }
        let d = p.dims;
        let lam_total = p.temperature_diffusion * p.dt / (p.dx * p.dx);
        let n = (lam_total / 0.15).ceil().max(1.0) as usize;
        let lam = lam_total / n as f32;
        let solid = &s.solid;
        let tmp = &mut self.cell_tmp[0];
        for _ in 0..n {
            let t = &s.temperature;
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
            std::mem::swap(&mut s.temperature, tmp);
        }
    }

    fn decay(&self, s: &mut GridState) {
        let p = &self.params;
        if p.smoke_dissipation > 0.0 {
            let f = (-p.smoke_dissipation * p.dt).exp();
            s.smoke.par_iter_mut().for_each(|x| *x *= f);
        }
        if p.cooling > 0.0 {
            let f = (-p.cooling * p.dt).exp();
            s.temperature.par_iter_mut().for_each(|x| *x *= f);
        }
    }

    /// Pressure projection with the effective pressure of eq 13: solve `A p = b`, then
    /// subtract `Δt/dx ∇(p + Δp)` from the face velocities. Returns the solve statistics
    /// and the largest remaining divergence over cells without effective pressure.
    pub fn project(&mut self, s: &mut GridState) -> (SolveStats, f64) {
        let p = &self.params;
        let d = p.dims;
        let (dx, dt) = (p.dx, p.dt);
        let fluid = &self.fluid;
        let [_, _, _, total, div_target] = &mut self.cell_tmp;
        div_target.par_iter_mut().for_each(|x| *x = 0.0);
        for &(c, dv) in &s.divergence_target {
            div_target[c as usize] += dv;
        }
        {
            let (u, v, w) = (&s.u, &s.v, &s.w);
            let div_target = &*div_target;
            self.rhs
                .par_chunks_mut(d.slab())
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
        let stats = self
            .poisson
            .solve(&mut self.rhs, &mut s.pressure, p.pressure);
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
            for_each_face(d, axis, s.face_array_mut(axis), |o, lo, hi| {
                match (lo, hi) {
                    (None, Some(c)) => {
                        if open[2 * axis] && fluid[c] != 0 {
                            *o -= scale * total[c];
                        }
                    }
                    (Some(c), None) => {
                        if open[2 * axis + 1] && fluid[c] != 0 {
                            *o += scale * total[c];
                        }
                    }
                    (Some(lo), Some(hi)) => {
                        if fluid[lo] != 0 && fluid[hi] != 0 {
                            *o -= scale * (total[hi] - total[lo]);
                        } else if fluid[lo] != 0 || fluid[hi] != 0 {
                            // a face between fluid and solid: no flow through it
                            *o = 0.0;
                        }
                    }
                    (None, None) => {}
                }
            });
        }
        s.zero_solid_faces(p);
        let (u, v, w) = (&s.u, &s.v, &s.w);
        let (eff, dtg) = (&s.effective_pressure, &*div_target);
        // Δp in a cell also changes the flux of its six neighbours (u −= Δt/dx ∇Δp), so a
        // cell is excluded when it or a face neighbour carries effective pressure or a
        // divergence target.
        let touched = |c: usize| eff[c] != 0.0 || dtg[c] != 0.0;
        // by rows (max is order independent, so any split gives the same value)
        let maxdiv = (0..d.nz)
            .into_par_iter()
            .map(|k| {
                let mut m = 0.0f64;
                for j in 0..d.ny {
                    let flux_out = flux_row(d, u, v, w, j, k);
                    for i in 0..d.nx {
                        let c = d.idx(i, j, k);
                        if fluid[c] == 0 {
                            continue;
                        }
                        let near = touched(c)
                            || (i > 0 && touched(c - 1))
                            || (i + 1 < d.nx && touched(c + 1))
                            || (j > 0 && touched(c - d.nx))
                            || (j + 1 < d.ny && touched(c + d.nx))
                            || (k > 0 && touched(c - d.slab()))
                            || (k + 1 < d.nz && touched(c + d.slab()));
                        if !near {
                            m = m.max((flux_out(i) / dx).abs() as f64);
                        }
                    }
                }
                m
            })
            .reduce(|| 0.0, f64::max);
        (stats, maxdiv)
    }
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
