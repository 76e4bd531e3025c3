//! Moving solids on the grid: what a moving obstacle does to the cells and faces it
//! sweeps over (`GridState::move_solids`).

use super::*;
use crate::sim::shapes::Shape;
use glam::Vec3;
use rayon::prelude::*;

/// What [`GridState::move_solids`] did with the gas the solid swept over.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolidMove {
    /// Cells that became solid and whose gas was pushed out of them.
    pub covered: usize,
    /// Of those, cells with no fluid cell near enough to take the gas (it is lost).
    pub stranded: usize,
}

impl GridState {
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
        let mover = solid_mask(params, moving);
        let before = std::mem::take(&mut self.solid);
        self.solid = fixed.iter().zip(&mover).map(|(a, b)| a | b).collect();
        let rep = if push {
            self.push_gas_out(params, &before, moving, &velocity)
        } else {
            SolidMove::default()
        };
        self.solid_face_velocities(params, &mover, &velocity);
        self.zero_solid_faces(params);
        rep
    }

    /// The gas of the cells that became solid (solid now, not in `before`), in cell
    /// order, to a fluid cell out along the moving solid's normal (or beside it).
    fn push_gas_out(
        &mut self,
        params: &GridParams,
        before: &[u8],
        moving: &Shape,
        velocity: &(impl Fn(Vec3) -> Vec3 + Sync),
    ) -> SolidMove {
        let d = self.dims;
        let mut rep = SolidMove::default();
        let covered: Vec<usize> = (0..d.len())
            .filter(|&c| self.solid[c] != 0 && before[c] == 0)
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
        rep
    }

    /// The faces of the moving solid's cells `mover` (to the air and within it), with the
    /// solid's normal velocity there, into `solid_faces`.
    fn solid_face_velocities(
        &mut self,
        params: &GridParams,
        mover: &[u8],
        velocity: &(impl Fn(Vec3) -> Vec3 + Sync),
    ) {
        let d = self.dims;
        let dims = [d.nx, d.ny, d.nz];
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
    }

    /// Writes the moving solids' face velocities (after the solid faces were zeroed).
    pub(super) fn apply_solid_faces(&mut self) {
        for axis in 0..3 {
            let list = std::mem::take(&mut self.solid_faces[axis]);
            let arr = self.face_array_mut(axis);
            for &(f, v) in &list {
                arr[f as usize] = v;
            }
            self.solid_faces[axis] = list;
        }
    }
}
