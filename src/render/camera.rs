//! The pinhole camera and the per-pixel jitter of the march's start.

use super::*;

pub(super) struct Camera {
    pub(super) pos: Vec3,
    pub(super) fwd: Vec3,
    pub(super) right: Vec3,
    pub(super) up: Vec3,
    /// Half-extents of the image plane at distance 1, and the image size.
    pub(super) tan: (f32, f32),
    pub(super) size: (f32, f32),
}

impl Camera {
    pub(super) fn new(p: &RenderParams) -> Self {
        let fwd = (p.camera_target - p.camera_position).try_normalize();
        let fwd = fwd.unwrap_or(Vec3::NEG_Z);
        // Looking straight up or down leaves "right" undefined; any horizontal axis will do.
        let right = fwd.cross(Vec3::Y).try_normalize().unwrap_or(Vec3::X);
        let ty = (p.fov_deg.clamp(1.0, 179.0).to_radians() * 0.5).tan();
        let size = (p.width.max(1) as f32, p.height.max(1) as f32);
        let (pos, up, tan) = (
            p.camera_position,
            right.cross(fwd),
            (ty * size.0 / size.1, ty),
        );
        Self {
            pos,
            fwd,
            right,
            up,
            tan,
            size,
        }
    }

    pub(super) fn ray(&self, x: usize, y: usize) -> Vec3 {
        let sx = ((x as f32 + 0.5) / self.size.0 * 2.0 - 1.0) * self.tan.0;
        let sy = (1.0 - (y as f32 + 0.5) / self.size.1 * 2.0) * self.tan.1;
        (self.fwd + self.right * sx + self.up * sy).normalize()
    }
}

/// Per-pixel sample offset in (0, 1): decorrelates the march between pixels, turning
/// slicing artefacts into fine noise, and depends only on the pixel, so it is deterministic.
pub(super) fn pixel_jitter(x: usize, y: usize) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x9E37_79B1) ^ (y as u32).wrapping_mul(0x85EB_CA77);
    h = (h ^ (h >> 15)).wrapping_mul(0x2C1B_3C6D);
    h = (h ^ (h >> 12)).wrapping_mul(0x297A_2D39);
    h ^= h >> 15;
    ((h >> 8) as f32 + 0.5) / (1u32 << 24) as f32
}
