//! Solid shapes as signed distance functions: obstacles for the grid (solid cells) and
//! for particles (push-out along the normal), and the regions of grid sources.

use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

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
}

fn rotation(deg: Vec3) -> Mat3 {
    let r = deg * (std::f32::consts::PI / 180.0);
    Mat3::from_rotation_z(r.z) * Mat3::from_rotation_y(r.y) * Mat3::from_rotation_x(r.x)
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
                let local = rotation(*rotation_deg).transpose() * (p - *center);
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
