//! Everything that evolves on the grid (`GridState`): face velocities, pressure, the
//! channels, the solid mask and the frame's accumulators.

use super::*;
use crate::sim::advect::Velocity;
use crate::sim::channels::Channels;
use crate::sim::field::{Dims, det_dot, det_total};
use crate::sim::shapes::Shape;
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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
    /// Effective pressure of eq 13 (m²/s²) that this step's conversions leave, as
    /// (cell, amount) in the order they were made: the few cells converted particles
    /// reach, not an array the grid's size (the projection sums them per cell in this
    /// order, as an array starting from zero would).
    pub effective_pressure: Vec<(u32, f32)>,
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

/// 1 for the cells whose centre lies inside `shape` (evaluated only in the slabs and
/// rows its bounding box crosses: a moving solid is masked every step).
pub fn solid_mask(params: &GridParams, shape: &Shape) -> Vec<u8> {
    let d = params.dims;
    let mut m = vec![0u8; d.len()];
    let (lo, hi) = shape.solid_bounds();
    // the cells whose centres can lie in [lo, hi], one more each way for rounding
    let range = |a: usize| {
        let n = d.axis_len(a);
        if !(lo[a].is_finite() && hi[a].is_finite()) {
            return 0..n;
        }
        let g = |x: f32| (x - params.origin[a]) / params.dx - 0.5;
        let from = (g(lo[a]).floor() - 1.0).clamp(0.0, n as f32) as usize;
        let to = (g(hi[a]).ceil() + 2.0).clamp(0.0, n as f32) as usize;
        from..to.max(from)
    };
    let (ri, rj, rk) = (range(0), range(1), range(2));
    m.par_chunks_mut(d.slab())
        .enumerate()
        .filter(|(k, _)| rk.contains(k))
        .for_each(|(k, slab)| {
            for j in rj.clone() {
                for i in ri.clone() {
                    slab[j * d.nx + i] = u8::from(shape.contains(params.cell_center(i, j, k)));
                }
            }
        });
    m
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
            effective_pressure: Vec::new(),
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
            + self.effective_pressure.len() * 8
            + self.divergence_target.len() * 8
            + f(&self.burnt)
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

    /// The cell-centred velocity as three component fields (x, y, z), each laid out as
    /// the cells are: what the renderer's motion blur, flipbooks and the Python
    /// module's `velocity` read.
    pub fn cell_velocity_components(&self) -> [Vec<f32>; 3] {
        let v = self.cell_velocities();
        std::array::from_fn(|a| v.iter().map(|c| c[a]).collect())
    }
}
