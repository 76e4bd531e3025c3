//! Solid shapes as signed distance functions: obstacles for the grid (solid cells) and
//! for particles (push-out along the normal), and the regions of grid sources.

use super::motion::{Motion, Pose, euler_deg};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A signed-distance shape: negative inside, positive outside, in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// Oriented box: centre, half extents, rotation as Euler angles in degrees (X, then Y,
    /// then Z).
    Box {
        center: Vec3,
        half: Vec3,
        rotation_deg: Vec3,
    },
    Sphere {
        center: Vec3,
        radius: f32,
    },
    /// Capped cylinder around `axis` (normalised on use).
    Cylinder {
        center: Vec3,
        axis: Vec3,
        radius: f32,
        half_height: f32,
    },
    Union(Vec<Shape>),
    /// `base` with `cut` carved out of it.
    Subtract {
        base: Box<Shape>,
        cut: Box<Shape>,
    },
    /// A shape carried by a rigid motion over time (the `transform` node). Its distance
    /// is that of its pose at frame 0; [`Shape::at`] poses it at any moment.
    Transform {
        shape: Box<Shape>,
        motion: Motion,
    },
    /// A shape at one pose: what a `Transform` is at one moment.
    Placed {
        shape: Box<Shape>,
        pose: Pose,
    },
    /// A triangle mesh's signed distance, sampled on a grid (the `mesh` node).
    #[serde(skip)]
    Mesh(Arc<MeshSdf>),
}

/// A mesh's signed distance sampled at the corners of a regular grid: `values[i + nx ·
/// (j + ny · k)]` at `origin + dx · (i, j, k)`, with the triangles it came from (emitters
/// sample their surface). Outside the sampled box (padded by four samples) the distance
/// is the distance to the box plus the nearest sample's: positive, and an upper bound of
/// the true distance (the triangle inequality), exact far along the box's axes.
pub struct MeshSdf {
    /// The file and its content hash: what identifies it (checkpoints, change checks).
    pub name: String,
    pub hash: u64,
    pub origin: Vec3,
    pub dx: f32,
    pub dims: [usize; 3],
    pub values: Vec<f32>,
    /// Triangles in the shape's space, and whether the surface was closed.
    pub triangles: Vec<[Vec3; 3]>,
    pub closed: bool,
    /// Running sum of the triangles' areas (m²), for sampling the surface evenly.
    pub area_cdf: Vec<f32>,
    /// The triangles' bounding box.
    pub extent: [Vec3; 2],
}

impl std::fmt::Debug for MeshSdf {
    // the name, hash and sampling only: a setup's Debug text identifies checkpoints and
    // must not carry millions of samples
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "MeshSdf({} {:016x} {:?} dx {} from {:?}, {} triangles, closed {})",
            self.name,
            self.hash,
            self.dims,
            self.dx,
            self.origin,
            self.triangles.len(),
            self.closed
        )
    }
}

impl PartialEq for MeshSdf {
    fn eq(&self, o: &Self) -> bool {
        self.hash == o.hash
            && self.name == o.name
            && self.dims == o.dims
            && self.dx == o.dx
            && self.origin == o.origin
    }
}

impl MeshSdf {
    /// Samples the signed distance of `triangles` every `voxel` metres over their bounds
    /// padded by four samples. A closed surface is solid inside (the sign from ray
    /// crossings, `mesh_to_sdf`'s BVH query); an open one cannot say what is inside, so it
    /// becomes a shell of `thickness` around the surface (distance − thickness / 2).
    /// Per-point exact queries, so the samples do not depend on the thread count.
    pub fn build(
        name: String,
        hash: u64,
        triangles: Vec<[Vec3; 3]>,
        voxel: f32,
        thickness: f32,
    ) -> MeshSdf {
        let (lo, hi, origin, dims) = Self::sampling(&triangles, voxel, thickness);
        let vertices: Vec<[f32; 3]> = triangles
            .iter()
            .flat_map(|t| t.iter().map(|v| v.to_array()))
            .collect();
        let queries: Vec<[f32; 3]> = (0..dims[2])
            .flat_map(|k| {
                (0..dims[1]).flat_map(move |j| {
                    (0..dims[0]).map(move |i| {
                        (origin + Vec3::new(i as f32, j as f32, k as f32) * voxel).to_array()
                    })
                })
            })
            .collect();
        let closed = is_closed(&triangles);
        let method = if closed {
            mesh_to_sdf::AccelerationMethod::Bvh(mesh_to_sdf::SignMethod::Raycast)
        } else {
            mesh_to_sdf::AccelerationMethod::Bvh(mesh_to_sdf::SignMethod::Normal)
        };
        let mut values = mesh_to_sdf::generate_sdf(
            &vertices,
            mesh_to_sdf::Topology::TriangleList(None::<&[u32]>),
            &queries,
            method,
        );
        if !closed {
            for v in &mut values {
                *v = v.abs() - 0.5 * thickness;
            }
        }
        let mut sum = 0.0f32;
        let area_cdf = triangles
            .iter()
            .map(|t| {
                sum += 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
                sum
            })
            .collect();
        MeshSdf {
            name,
            hash,
            origin,
            dx: voxel,
            dims,
            values,
            triangles,
            closed,
            area_cdf,
            extent: [lo, hi],
        }
    }

    /// The point of the surface at uniform numbers `u` (which triangle, by area) and `a`,
    /// `b` (where in it), with the triangle's unit normal (by its winding).
    pub fn surface_point(&self, u: f32, a: f32, b: f32) -> (Vec3, Vec3) {
        let total = self.area_cdf.last().copied().unwrap_or(0.0);
        let i = self
            .area_cdf
            .partition_point(|&c| c < u * total)
            .min(self.triangles.len().saturating_sub(1));
        let t = self.triangles[i];
        let r = a.sqrt();
        let p = t[0] * (1.0 - r) + t[1] * (r * (1.0 - b)) + t[2] * (r * b);
        (p, (t[1] - t[0]).cross(t[2] - t[0]).normalize_or(Vec3::Y))
    }

    /// The corners of the triangles' bounding box.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.extent[0], self.extent[1])
    }

    /// The box of its distance samples: outside it the distance is positive (an open
    /// mesh's shell reaches beyond the triangles' bounds by half its thickness).
    pub fn sampled_bounds(&self) -> (Vec3, Vec3) {
        let n = Vec3::new(
            self.dims[0] as f32,
            self.dims[1] as f32,
            self.dims[2] as f32,
        );
        (self.origin, self.origin + (n - 1.0) * self.dx)
    }

    /// The triangles' bounds, and the origin and sample counts `build` uses: the bounds
    /// padded by four samples and the thickness.
    fn sampling(
        triangles: &[[Vec3; 3]],
        voxel: f32,
        thickness: f32,
    ) -> (Vec3, Vec3, Vec3, [usize; 3]) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for t in triangles {
            for v in t {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
        let pad = 4.0 * voxel + thickness;
        let origin = lo - pad;
        let cells = ((hi + pad - origin) / voxel).ceil();
        let count = |c: f32| {
            if c.is_finite() && c >= 0.0 {
                c as usize + 1
            } else {
                usize::MAX
            }
        };
        (
            lo,
            hi,
            origin,
            [count(cells.x), count(cells.y), count(cells.z)],
        )
    }

    /// How many distance samples `build` would take (check it before building).
    pub fn sample_count(triangles: &[[Vec3; 3]], voxel: f32, thickness: f32) -> f64 {
        let (.., dims) = Self::sampling(triangles, voxel, thickness);
        dims.iter().map(|&d| d as f64).product()
    }

    pub fn sdf(&self, p: Vec3) -> f32 {
        let [nx, ny, nz] = self.dims;
        let top = Vec3::new((nx - 1) as f32, (ny - 1) as f32, (nz - 1) as f32);
        let g = (p - self.origin) / self.dx;
        let inside = g.clamp(Vec3::ZERO, top);
        let outside = (g - inside).length() * self.dx;
        let base = inside.floor().min((top - 1.0).max(Vec3::ZERO));
        let f = inside - base;
        let (i, j, k) = (base.x as usize, base.y as usize, base.z as usize);
        let at = |a: usize, b: usize, c: usize| {
            self.values[(i + a).min(nx - 1) + nx * ((j + b).min(ny - 1) + ny * (k + c).min(nz - 1))]
        };
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let x00 = lerp(at(0, 0, 0), at(1, 0, 0), f.x);
        let x10 = lerp(at(0, 1, 0), at(1, 1, 0), f.x);
        let x01 = lerp(at(0, 0, 1), at(1, 0, 1), f.x);
        let x11 = lerp(at(0, 1, 1), at(1, 1, 1), f.x);
        let d = lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z);
        if outside > 0.0 {
            d.max(0.0) + outside
        } else {
            d
        }
    }
}

/// Whether every edge of the triangles (vertices matched by position) is shared by
/// exactly two of them: a watertight surface.
pub fn is_closed(triangles: &[[Vec3; 3]]) -> bool {
    let key = |v: Vec3| v.to_array().map(f32::to_bits);
    let mut edges: std::collections::HashMap<([u32; 3], [u32; 3]), u32> =
        std::collections::HashMap::new();
    for t in triangles {
        for e in 0..3 {
            let (a, b) = (key(t[e]), key(t[(e + 1) % 3]));
            if a == b {
                continue;
            }
            *edges
                .entry(if a < b { (a, b) } else { (b, a) })
                .or_default() += 1;
        }
    }
    !edges.is_empty() && edges.values().all(|&n| n == 2)
}

impl Shape {
    pub fn sdf(&self, p: Vec3) -> f32 {
        match self {
            Shape::Box {
                center,
                half,
                rotation_deg,
            } => {
                // Into the box frame: inverse rotation is the transpose.
                let local = euler_deg(*rotation_deg).transpose() * (p - *center);
                let q = local.abs() - *half;
                q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
            }
            Shape::Sphere { center, radius } => (p - *center).length() - radius,
            Shape::Cylinder {
                center,
                axis,
                radius,
                half_height,
            } => {
                let a = axis.normalize_or(Vec3::Y);
                let d = p - *center;
                let h = d.dot(a);
                let r = (d - a * h).length();
                let q = glam::Vec2::new(r - radius, h.abs() - half_height);
                q.max(glam::Vec2::ZERO).length() + q.max_element().min(0.0)
            }
            Shape::Union(parts) => parts.iter().map(|s| s.sdf(p)).fold(f32::INFINITY, f32::min),
            Shape::Subtract { base, cut } => base.sdf(p).max(-cut.sdf(p)),
            Shape::Transform { shape, motion } => shape.sdf(motion.pose(0.0).inverse(p)),
            Shape::Placed { shape, pose } => shape.sdf(pose.inverse(p)),
            Shape::Mesh(m) => m.sdf(p),
        }
    }

    /// The distance at `frame`, evaluating the motions on the way (for a few points; a
    /// whole grid poses the shape once with [`Shape::at`]).
    pub fn sdf_at(&self, p: Vec3, frame: f64) -> f32 {
        match self {
            Shape::Union(parts) => parts
                .iter()
                .map(|s| s.sdf_at(p, frame))
                .fold(f32::INFINITY, f32::min),
            Shape::Subtract { base, cut } => base.sdf_at(p, frame).max(-cut.sdf_at(p, frame)),
            Shape::Transform { shape, motion } => {
                shape.sdf_at(motion.pose(frame).inverse(p), frame)
            }
            Shape::Placed { shape, pose } => shape.sdf_at(pose.inverse(p), frame),
            other => other.sdf(p),
        }
    }

    /// An axis-aligned box (min, max corners) that holds the shape at `frame`: exact for
    /// spheres and unturned boxes, conservative for the rest (a turned box's corners, a
    /// cylinder's bounding sphere, a difference's base). What a sparse grid's window must
    /// cover for a source of this shape.
    pub fn bounds_at(&self, frame: f64) -> (Vec3, Vec3) {
        self.bounds_by(frame, MeshSdf::bounds)
    }

    /// A box outside which no point is inside the shape (`contains`) at frame 0: as
    /// [`Shape::bounds_at`], with a mesh's sampled box for its triangles'.
    pub fn solid_bounds(&self) -> (Vec3, Vec3) {
        self.bounds_by(0.0, MeshSdf::sampled_bounds)
    }

    fn bounds_by(&self, frame: f64, mesh: fn(&MeshSdf) -> (Vec3, Vec3)) -> (Vec3, Vec3) {
        let of_corners = |lo: Vec3, hi: Vec3, map: &dyn Fn(Vec3) -> Vec3| {
            (0..8).fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(a, b), c| {
                let q = map(Vec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                ));
                (a.min(q), b.max(q))
            })
        };
        match self {
            Shape::Box {
                center,
                half,
                rotation_deg,
            } => {
                let r = euler_deg(*rotation_deg);
                of_corners(-*half, *half, &|q| r * q + *center)
            }
            Shape::Sphere { center, radius } => (*center - *radius, *center + *radius),
            Shape::Cylinder {
                center,
                radius,
                half_height,
                ..
            } => {
                let r = radius.hypot(*half_height);
                (*center - r, *center + r)
            }
            Shape::Union(parts) => parts
                .iter()
                .map(|s| s.bounds_by(frame, mesh))
                .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(a, b), (lo, hi)| {
                    (a.min(lo), b.max(hi))
                }),
            Shape::Subtract { base, .. } => base.bounds_by(frame, mesh),
            Shape::Transform { shape, motion } => {
                let (lo, hi) = shape.bounds_by(frame, mesh);
                let pose = motion.pose(frame);
                of_corners(lo, hi, &|q| pose.apply(q))
            }
            Shape::Placed { shape, pose } => {
                let (lo, hi) = shape.bounds_by(frame, mesh);
                of_corners(lo, hi, &|q| pose.apply(q))
            }
            Shape::Mesh(m) => mesh(m),
        }
    }

    /// This shape at `frame`: every motion replaced by its pose then.
    pub fn at(&self, frame: f64) -> Shape {
        match self {
            Shape::Union(parts) => Shape::Union(parts.iter().map(|s| s.at(frame)).collect()),
            Shape::Subtract { base, cut } => Shape::Subtract {
                base: Box::new(base.at(frame)),
                cut: Box::new(cut.at(frame)),
            },
            Shape::Transform { shape, motion } => Shape::Placed {
                shape: Box::new(shape.at(frame)),
                pose: motion.pose(frame),
            },
            Shape::Placed { shape, pose } => Shape::Placed {
                shape: Box::new(shape.at(frame)),
                pose: *pose,
            },
            other => other.clone(),
        }
    }

    /// The still and the moving parts of the shape (the parts of a union taken apart; a
    /// subtraction or a transform with any motion moves as a whole).
    pub fn split_moving(&self) -> (Option<Shape>, Option<Shape>) {
        let join = |v: Vec<Shape>| match v.len() {
            0 => None,
            1 => v.into_iter().next(),
            _ => Some(Shape::Union(v)),
        };
        match self {
            Shape::Union(parts) => {
                let (mut still, mut moving) = (Vec::new(), Vec::new());
                for p in parts {
                    let (s, m) = p.split_moving();
                    still.extend(s);
                    moving.extend(m);
                }
                (join(still), join(moving))
            }
            s if s.moves() => (None, Some(s.clone())),
            s => (Some(s.clone()), None),
        }
    }

    /// Whether any part of the shape moves.
    pub fn moves(&self) -> bool {
        match self {
            Shape::Union(parts) => parts.iter().any(Shape::moves),
            Shape::Subtract { base, cut } => base.moves() || cut.moves(),
            Shape::Transform { shape, motion } => motion.moves() || shape.moves(),
            Shape::Placed { shape, .. } => shape.moves(),
            _ => false,
        }
    }

    /// The velocity (m/s) at `frame` of the solid material at `p` (world): that of the
    /// part nearest `p` of a union, of the base of a subtraction, rigid motions composed.
    pub fn velocity(&self, p: Vec3, frame: f64) -> Vec3 {
        match self {
            Shape::Union(parts) => {
                let nearest = parts
                    .iter()
                    .min_by(|a, b| a.sdf_at(p, frame).total_cmp(&b.sdf_at(p, frame)));
                nearest.map_or(Vec3::ZERO, |s| s.velocity(p, frame))
            }
            // the surface there is the cut's where the cut is the nearer boundary
            Shape::Subtract { base, cut } => {
                if -cut.sdf_at(p, frame) > base.sdf_at(p, frame) {
                    cut.velocity(p, frame)
                } else {
                    base.velocity(p, frame)
                }
            }
            Shape::Transform { shape, motion } => {
                let pose = motion.pose(frame);
                motion.velocity_at(p, frame)
                    + pose.rotation * shape.velocity(pose.inverse(p), frame)
            }
            Shape::Placed { shape, pose } => pose.rotation * shape.velocity(pose.inverse(p), frame),
            _ => Vec3::ZERO,
        }
    }

    /// The motion that carries the whole shape (its outermost transform), for emitters
    /// that follow it.
    pub fn motion(&self) -> Option<&Motion> {
        match self {
            Shape::Transform { motion, .. } => Some(motion),
            _ => None,
        }
    }

    /// The mesh inside the shape (through transforms), with the transform on the way as
    /// the outermost motion, for emitters that emit from a mesh.
    pub fn mesh(&self) -> Option<&Arc<MeshSdf>> {
        match self {
            Shape::Mesh(m) => Some(m),
            Shape::Transform { shape, .. } | Shape::Placed { shape, .. } => shape.mesh(),
            _ => None,
        }
    }

    /// Outward unit normal by central differences of the distance (`h` in metres).
    pub fn normal(&self, p: Vec3, h: f32) -> Vec3 {
        let dx = Vec3::X * h;
        let dy = Vec3::Y * h;
        let dz = Vec3::Z * h;
        Vec3::new(
            self.sdf(p + dx) - self.sdf(p - dx),
            self.sdf(p + dy) - self.sdf(p - dy),
            self.sdf(p + dz) - self.sdf(p - dz),
        )
        .normalize_or(Vec3::Y)
    }

    pub fn contains(&self, p: Vec3) -> bool {
        self.sdf(p) < 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_distance_and_rotation() {
        let b = Shape::Box {
            center: Vec3::ZERO,
            half: Vec3::new(1.0, 0.5, 0.5),
            rotation_deg: Vec3::ZERO,
        };
        assert!((b.sdf(Vec3::new(2.0, 0.0, 0.0)) - 1.0).abs() < 1e-6);
        assert!((b.sdf(Vec3::ZERO) + 0.5).abs() < 1e-6);
        let r = Shape::Box {
            center: Vec3::ZERO,
            half: Vec3::new(1.0, 0.5, 0.5),
            rotation_deg: Vec3::new(0.0, 0.0, 90.0),
        };
        // Rotated 90 degrees about z the long axis points along y.
        assert!(r.contains(Vec3::new(0.0, 0.9, 0.0)));
        assert!(!r.contains(Vec3::new(0.9, 0.0, 0.0)));
    }

    #[test]
    fn subtract_and_union() {
        let s = Shape::Subtract {
            base: Box::new(Shape::Sphere {
                center: Vec3::ZERO,
                radius: 1.0,
            }),
            cut: Box::new(Shape::Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            }),
        };
        assert!(!s.contains(Vec3::ZERO));
        assert!(s.contains(Vec3::new(0.75, 0.0, 0.0)));
        let u = Shape::Union(vec![
            Shape::Sphere {
                center: Vec3::X * -2.0,
                radius: 0.5,
            },
            Shape::Cylinder {
                center: Vec3::X * 2.0,
                axis: Vec3::Y,
                radius: 0.5,
                half_height: 1.0,
            },
        ]);
        assert!(u.contains(Vec3::new(-2.0, 0.0, 0.0)));
        assert!(u.contains(Vec3::new(2.0, 0.9, 0.0)));
        assert!(!u.contains(Vec3::new(2.0, 1.1, 0.0)));
        let n = u.normal(Vec3::new(2.6, 0.0, 0.0), 1e-3);
        assert!((n - Vec3::X).length() < 1e-3);
    }
}
