//! Motion over time: keyed tracks (the interpolation that keyed parameters use too) and
//! rigid motions (translation and rotation about a pivot) of obstacles and emitters,
//! evaluated at any moment, not only at frames: per grid step for the grid's solids, per
//! particle substep for collisions and emission.
//!
//! Time is in animation frames here (a float): the frame `f` is shown at the end of frame
//! `f`'s step, so a solid keyed at (10, p) is at p in the picture of frame 10. Callers turn
//! seconds into frames with the frame's duration.

use glam::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// How a segment between two keys is filled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Interp {
    Constant,
    Linear,
    /// Cubic Hermite with Catmull-Rom tangents (one-sided at the ends).
    Smooth,
}

impl Interp {
    pub fn name(self) -> &'static str {
        match self {
            Interp::Constant => "constant",
            Interp::Linear => "linear",
            Interp::Smooth => "smooth",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        [Interp::Constant, Interp::Linear, Interp::Smooth]
            .into_iter()
            .find(|i| i.name() == s)
    }
}

/// Evaluates a keyed curve of `n` components at `frame`: `key(i)` gives key i's frame,
/// value and interpolation (frames strictly increasing, at least one key). Before the
/// first key the first value holds, after the last the last. The one implementation of
/// interpolation in gasfx: keyed parameters and tracks both call it.
pub fn interpolate<const N: usize>(
    len: usize,
    key: impl Fn(usize) -> (f64, [f64; N], Interp),
    frame: f64,
) -> [f64; N] {
    let (f0, v0, _) = key(0);
    if frame <= f0 || len == 1 {
        return v0;
    }
    let (fl, vl, _) = key(len - 1);
    if frame >= fl {
        return vl;
    }
    // the segment [i, i + 1] holding `frame` (binary search over the frames)
    let (mut lo, mut hi) = (0, len - 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if key(mid).0 <= frame {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let i = lo;
    let ((fa, va, interp), (fb, vb, _)) = (key(i), key(i + 1));
    let t = (frame - fa) / (fb - fa);
    match interp {
        Interp::Constant => va,
        Interp::Linear => std::array::from_fn(|c| va[c] + (vb[c] - va[c]) * t),
        Interp::Smooth => {
            let slope = |j: usize, c: usize| -> f64 {
                let (l, h) = (j.saturating_sub(1), (j + 1).min(len - 1));
                let ((fl, vl, _), (fh, vh, _)) = (key(l), key(h));
                (vh[c] - vl[c]) / (fh - fl)
            };
            let h = fb - fa;
            let (t2, t3) = (t * t, t * t * t);
            std::array::from_fn(|c| {
                (2.0 * t3 - 3.0 * t2 + 1.0) * va[c]
                    + (t3 - 2.0 * t2 + t) * h * slope(i, c)
                    + (-2.0 * t3 + 3.0 * t2) * vb[c]
                    + (t3 - t2) * h * slope(i + 1, c)
            })
        }
    }
}

/// One key of a vector track.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackKey {
    pub frame: f64,
    pub value: Vec3,
    pub interp: Interp,
}

/// A keyed vector over time (a keyed position, translation or rotation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// At least one key, frames strictly increasing.
    pub keys: Vec<TrackKey>,
}

impl Track {
    pub fn constant(v: Vec3) -> Self {
        Self {
            keys: vec![TrackKey {
                frame: 0.0,
                value: v,
                interp: Interp::Linear,
            }],
        }
    }

    /// Whether the value changes over time.
    pub fn varies(&self) -> bool {
        self.keys.windows(2).any(|w| w[0].value != w[1].value)
    }

    pub fn at(&self, frame: f64) -> Vec3 {
        let k = &self.keys;
        let v = interpolate(
            k.len(),
            |i| {
                let v = k[i].value;
                (
                    k[i].frame,
                    [v.x as f64, v.y as f64, v.z as f64],
                    k[i].interp,
                )
            },
            frame,
        );
        Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)
    }

    /// The rate of change per frame (a central difference; exact inside a linear segment).
    pub fn rate(&self, frame: f64) -> Vec3 {
        let h = RATE_STEP;
        (self.at(frame + h) - self.at(frame - h)) / (2.0 * h) as f32
    }
}

/// Half-width of the central differences, in frames.
const RATE_STEP: f64 = 1e-3;

/// A rigid motion: p ↦ R(rotation(f)) (p − pivot) + pivot + translation(f) + v t + ½ a t²,
/// with t = f × the frame's duration (seconds). Rotation is Euler angles in degrees,
/// applied X then Y then Z (as the shapes' own rotation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    pub translation: Track,
    pub rotation: Track,
    pub pivot: Vec3,
    /// Velocity and acceleration added to the keyed translation (m/s, m/s²).
    pub velocity: Vec3,
    pub acceleration: Vec3,
    /// Seconds per frame (turns `velocity` and `acceleration` into per-frame motion).
    pub frame_time: f32,
}

/// A motion evaluated at one moment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub rotation: Mat3,
    /// Where the pivot goes.
    pub pivot_to: Vec3,
    pub pivot: Vec3,
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        rotation: Mat3::IDENTITY,
        pivot_to: Vec3::ZERO,
        pivot: Vec3::ZERO,
    };
    /// Local to world.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        self.rotation * (p - self.pivot) + self.pivot_to
    }
    /// World to local.
    pub fn inverse(&self, p: Vec3) -> Vec3 {
        self.rotation.transpose() * (p - self.pivot_to) + self.pivot
    }
}

/// The rotation of Euler angles in degrees, X then Y then Z.
pub fn euler_deg(deg: Vec3) -> Mat3 {
    let r = deg * (std::f32::consts::PI / 180.0);
    Mat3::from_rotation_z(r.z) * Mat3::from_rotation_y(r.y) * Mat3::from_rotation_x(r.x)
}

impl Motion {
    /// Whether anything moves.
    pub fn moves(&self) -> bool {
        self.translation.varies()
            || self.rotation.varies()
            || self.velocity != Vec3::ZERO
            || self.acceleration != Vec3::ZERO
    }

    pub fn pose(&self, frame: f64) -> Pose {
        let t = frame as f32 * self.frame_time;
        Pose {
            rotation: euler_deg(self.rotation.at(frame)),
            pivot_to: self.pivot
                + self.translation.at(frame)
                + self.velocity * t
                + 0.5 * self.acceleration * t * t,
            pivot: self.pivot,
        }
    }

    /// The velocity (m/s) of the material point that is at `world` at `frame`.
    pub fn velocity_at(&self, world: Vec3, frame: f64) -> Vec3 {
        let local = self.pose(frame).inverse(world);
        let h = RATE_STEP;
        let ahead = self.pose(frame + h).apply(local);
        let behind = self.pose(frame - h).apply(local);
        (ahead - behind) / (2.0 * h as f32 * self.frame_time.max(1e-9))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(keys: &[(f64, f32, Interp)]) -> Track {
        Track {
            keys: keys
                .iter()
                .map(|&(frame, v, interp)| TrackKey {
                    frame,
                    value: Vec3::splat(v),
                    interp,
                })
                .collect(),
        }
    }

    #[test]
    fn tracks_hold_interpolate_and_step() {
        let t = track(&[
            (0.0, 0.0, Interp::Linear),
            (10.0, 1.0, Interp::Constant),
            (20.0, 3.0, Interp::Smooth),
            (30.0, 3.0, Interp::Linear),
        ]);
        assert_eq!(t.at(-5.0), Vec3::ZERO);
        assert!((t.at(2.5).x - 0.25).abs() < 1e-6);
        assert_eq!(t.at(15.0).x, 1.0, "constant segment holds");
        assert_eq!(t.at(20.0).x, 3.0);
        assert_eq!(t.at(99.0).x, 3.0);
        assert!((t.rate(5.0).x - 0.1).abs() < 1e-4, "{}", t.rate(5.0).x);
        assert!(!track(&[(0.0, 2.0, Interp::Linear)]).varies());
    }

    #[test]
    fn a_spinning_motion_moves_points_at_omega_cross_r() {
        // 36 degrees per frame about z through (1, 0, 0), 0.1 s per frame: ω = 2π rad/s
        let m = Motion {
            translation: Track::constant(Vec3::ZERO),
            rotation: Track {
                keys: vec![
                    TrackKey {
                        frame: 0.0,
                        value: Vec3::ZERO,
                        interp: Interp::Linear,
                    },
                    TrackKey {
                        frame: 10.0,
                        value: Vec3::new(0.0, 0.0, 360.0),
                        interp: Interp::Linear,
                    },
                ],
            },
            pivot: Vec3::X,
            velocity: Vec3::new(0.0, 0.5, 0.0),
            acceleration: Vec3::ZERO,
            frame_time: 0.1,
        };
        assert!(m.moves());
        let p = Vec3::new(2.0, 0.05, 0.0);
        let f = 0.5;
        let v = m.velocity_at(p, f);
        let omega = Vec3::new(0.0, 0.0, std::f32::consts::TAU);
        // the pivot itself has moved up by 0.5 m/s × 0.05 s
        let r = p - (Vec3::X + Vec3::new(0.0, 0.025, 0.0));
        let want = omega.cross(r) + Vec3::new(0.0, 0.5, 0.0);
        assert!((v - want).length() < 1e-2 * want.length(), "{v} vs {want}");
        let pose = m.pose(2.5);
        assert!((pose.inverse(pose.apply(p)) - p).length() < 1e-5);
    }
}
