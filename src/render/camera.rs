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
    /// Thin lens: its radius (0: a pinhole) and the distance of the plane in focus.
    pub(super) aperture: f32,
    pub(super) focus: f32,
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
        let to_target = (p.camera_target - p.camera_position).length();
        let focus = if p.focus_distance > 0.0 && p.focus_distance.is_finite() {
            p.focus_distance
        } else {
            to_target.max(1e-3)
        };
        let aperture = if p.aperture.is_finite() {
            p.aperture.max(0.0)
        } else {
            0.0
        };
        Self {
            pos,
            fwd,
            right,
            up,
            tan,
            size,
            aperture,
            focus,
        }
    }

    /// The ray through image point (fx, fy) from lens point `lens` (in the unit disc):
    /// (origin, unit direction). Every ray through one image point meets the others on
    /// the plane in focus; a pinhole camera's rays all start at the eye.
    pub(super) fn ray_lens(&self, fx: f32, fy: f32, lens: (f32, f32)) -> (Vec3, Vec3) {
        let d = self.ray_at(fx, fy);
        if self.aperture <= 0.0 {
            return (self.pos, d);
        }
        let focal = self.pos + d * (self.focus / d.dot(self.fwd).max(1e-6));
        let o = self.pos + (self.right * lens.0 + self.up * lens.1) * self.aperture;
        (o, (focal - o).normalize_or(d))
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

/// The samples of pixel (x, y); sample `k`'s image point (in pixels) and the march's start offset.
/// The points follow Roberts' R2 sequence (the plastic number's additive recurrence: any
/// run of consecutive samples covers the pixel evenly), shifted per pixel by a hash so
/// that neighbours do not share a pattern; the march offsets follow the golden ratio's.
/// Written here: a dozen lines, no crate needed.
pub(super) struct PixelSamples {
    x: f32,
    y: f32,
    /// The pixel's two hashes (the same for all its samples: found once a pixel).
    h: f32,
    h2: f32,
}

impl PixelSamples {
    pub(super) fn new(x: usize, y: usize) -> Self {
        Self {
            x: x as f32,
            y: y as f32,
            h: pixel_jitter(x, y),
            h2: pixel_jitter(y.wrapping_add(7919), x.wrapping_add(104_729)),
        }
    }

    #[inline(always)]
    pub(super) fn at(&self, k: u32) -> (f32, f32, f32) {
        const A1: f32 = 0.754_877_7; // 1/g, 1/g² for the plastic number g
        const A2: f32 = 0.569_840_3;
        const PHI: f32 = 0.618_034;
        let k = k as f32;
        let fract = |v: f32| v - floor(v);
        (
            self.x + fract(self.h + k * A1),
            self.y + fract(self.h2 + k * A2),
            fract(self.h + k * PHI).clamp(1e-6, 1.0 - 1e-6),
        )
    }
}

/// The lens point (in the unit disc) and shutter time (in [-0.5, 0.5]) of sample `k`
/// of pixel (x, y): additive recurrences of √2, √3 and √5, shifted per pixel by hashes
/// of their own (a dozen lines, no crate needed), so that the samples of a pixel cover
/// the lens and the shutter evenly and neighbours do not share a pattern.
pub(super) fn lens_time_sample(x: usize, y: usize, k: u32) -> ((f32, f32), f32) {
    const LA: f32 = 0.414_213_57; // √2 − 1
    const LB: f32 = 0.732_050_8; // √3 − 1
    const LT: f32 = 0.236_068; // √5 − 2
    let h = |s: usize| pixel_jitter(x.wrapping_add(s), y.wrapping_mul(31).wrapping_add(s));
    let fract = |v: f32| v - floor(v);
    let k = k as f32;
    let (a, b, t) = (
        fract(h(17) + k * LA),
        fract(h(4099) + k * LB),
        fract(h(65_537) + k * LT),
    );
    let (r, phi) = (a.sqrt(), std::f32::consts::TAU * b);
    ((r * phi.cos(), r * phi.sin()), t - 0.5)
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
