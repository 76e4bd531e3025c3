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

    /// The ray through the centre of pixel (x, y).
    pub(super) fn ray(&self, x: usize, y: usize) -> Vec3 {
        self.ray_at(x as f32 + 0.5, y as f32 + 0.5)
    }

    /// The ray through image point (fx, fy) in pixels (0, 0 the top left corner).
    pub(super) fn ray_at(&self, fx: f32, fy: f32) -> Vec3 {
        let sx = (fx / self.size.0 * 2.0 - 1.0) * self.tan.0;
        let sy = (1.0 - fy / self.size.1 * 2.0) * self.tan.1;
        (self.fwd + self.right * sx + self.up * sy).normalize()
    }
}

/// Sample `k` of pixel (x, y): the image point (in pixels) and the march's start offset.
/// The points follow Roberts' R2 sequence (the plastic number's additive recurrence: any
/// run of consecutive samples covers the pixel evenly), shifted per pixel by a hash so
/// that neighbours do not share a pattern; the march offsets follow the golden ratio's.
/// Written here: a dozen lines, no crate needed.
pub(super) fn pixel_sample(x: usize, y: usize, k: u32) -> (f32, f32, f32) {
    const A1: f32 = 0.754_877_7; // 1/g, 1/g² for the plastic number g
    const A2: f32 = 0.569_840_3;
    const PHI: f32 = 0.618_034;
    let h = pixel_jitter(x, y);
    let h2 = pixel_jitter(y.wrapping_add(7919), x.wrapping_add(104_729));
    let k = k as f32;
    let fract = |v: f32| v - v.floor();
    (
        x as f32 + fract(h + k * A1),
        y as f32 + fract(h2 + k * A2),
        fract(h + k * PHI).clamp(1e-6, 1.0 - 1e-6),
    )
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
