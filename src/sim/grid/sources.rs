//! The grid step's sources and forces: burning, buoyancy and vorticity confinement (the
//! particles' drag reaction reaches the faces in `coupling::drag`, at once).

use super::*;
use crate::sim::channels::Channel;
use glam::Vec3;
use rayon::prelude::*;

impl GridSolver {
    /// Burns the grid's fuel where it is hot enough (see [`Combustion`]) and turns this
    /// step's burnt fuel, the particles' included, into the divergence the projection
    /// honours. A cell's fuel, smoke, soot and flame are amounts (mass units, as eq 14's
    /// α m_j); its temperature is per mass, so the heat of `b` burnt is spread over the
    /// cell's fluid mass `cell_mass` (m_g of eqs 12 and 15), as a particle's is over its.
    pub(super) fn burn(&self, s: &mut GridState, cell_mass: f32) {
        let Some(cb) = self.params.combustion else {
            return;
        };
        let dt = self.params.dt;
        let inv_mass = 1.0 / cell_mass;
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
                            te[c] = cb.heated(te[c], b * inv_mass);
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

    /// Buoyancy (Fedkiw et al. 2001 eq 8) on v-faces and vorticity confinement (eq 11).
    pub(super) fn body_forces(&mut self, s: &mut GridState) {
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

    /// Vorticity confinement (Fedkiw et al. 2001): ω, then the force ε dx (N × ω) per
    /// cell, then that force on the faces over the step.
    pub(super) fn vorticity_confinement(&mut self, s: &mut GridState) {
        self.vorticity(s);
        self.confinement_force(s);
        self.add_cell_force(s);
    }

    /// ω = ∇ × u per cell into the first three cell temporaries, and |ω| into the fourth.
    fn vorticity(&mut self, s: &GridState) {
        let p = &self.params;
        let d = p.dims;
        let dx = p.dx;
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
    }

    /// f = ε dx (N × ω), N = ∇|ω| / |∇|ω||, written per component over ω (each cell reads
    /// only its own ω).
    fn confinement_force(&mut self, s: &GridState) {
        let p = &self.params;
        let d = p.dims;
        let (dx, eps) = (p.dx, p.vorticity);
        let (ns, nx) = (d.slab(), d.nx);
        let solid = &s.solid;
        let [wx, wy, wz, wm, ..] = &mut self.cell_tmp;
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
    }

    /// The cell-centred force of the first three cell temporaries onto the faces (the
    /// mean of the two cells of a face), over the step.
    fn add_cell_force(&self, s: &mut GridState) {
        let (d, dt) = (self.params.dims, self.params.dt);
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
}

/// ω = ∇ × u of one cell from central (or one-sided) differences of the cell-centred
/// velocity: `x` = (v, v, w, w) at the x neighbours (+, −, +, −) over `den_x`, `y` = (u,
/// u, w, w) at the y neighbours over `den_y`, `z` = (u, u, v, v) at the z neighbours
/// over `den_z`.
#[inline(always)]
pub(super) fn curl_of(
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
