//! Motion over time: keyed tracks (the interpolation that keyed parameters use too) and
//! rigid motions (translation and rotation about a pivot) of obstacles and emitters,
//! evaluated at any moment, not only at frames: per grid step for the grid's solids, per
//! particle substep for collisions and emission.
//!
//! Time is in animation frames here (a float): the frame `f` is shown at the end of frame
//! `f`'s step, so a solid keyed at (10, p) is at p in the picture of frame 10. Callers turn
//! seconds into frames with the frame's duration.

use glam::{DMat3, DVec3, Mat3, Vec3};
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
    match segment(len, &key, frame) {
        Ok(i) => on_segment(len, &key, i, frame, false),
        Err(v) => v,
    }
}

/// The rate of change per frame of [`interpolate`] at `frame`: exact, zero on a constant
/// segment and outside the keys; at a key, the rate of the segment that starts there.
pub fn interpolate_rate<const N: usize>(
    len: usize,
    key: impl Fn(usize) -> (f64, [f64; N], Interp),
    frame: f64,
) -> [f64; N] {
    match segment(len, &key, frame) {
        Ok(i) => on_segment(len, &key, i, frame, true),
        Err(_) => [0.0; N],
    }
}

/// The segment [i, i + 1] holding `frame` (binary search over the frames), or the value
/// held before the first or after the last key.
fn segment<const N: usize>(
    len: usize,
    key: &impl Fn(usize) -> (f64, [f64; N], Interp),
    frame: f64,
) -> Result<usize, [f64; N]> {
    let (f0, v0, _) = key(0);
    if frame < f0 || len == 1 {
        return Err(v0);
    }
    let (fl, vl, _) = key(len - 1);
    if frame >= fl {
        return Err(vl);
    }
    let (mut lo, mut hi) = (0, len - 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if key(mid).0 <= frame {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(lo)
}

/// Segment i's value (or, with `rate`, its derivative per frame) at `frame`.
fn on_segment<const N: usize>(
    len: usize,
    key: &impl Fn(usize) -> (f64, [f64; N], Interp),
    i: usize,
    frame: f64,
    rate: bool,
) -> [f64; N] {
    let ((fa, va, interp), (fb, vb, _)) = (key(i), key(i + 1));
    let h = fb - fa;
    let t = (frame - fa) / h;
    match (interp, rate) {
        (Interp::Constant, false) => va,
        (Interp::Constant, true) => [0.0; N],
        (Interp::Linear, false) => std::array::from_fn(|c| va[c] + (vb[c] - va[c]) * t),
        (Interp::Linear, true) => std::array::from_fn(|c| (vb[c] - va[c]) / h),
        (Interp::Smooth, _) => {
            let slope = |j: usize, c: usize| -> f64 {
                let (l, hh) = (j.saturating_sub(1), (j + 1).min(len - 1));
                let ((fl, vl, _), (fh, vh, _)) = (key(l), key(hh));
                (vh[c] - vl[c]) / (fh - fl)
            };
            let (t2, t3) = (t * t, t * t * t);
            std::array::from_fn(|c| {
                let (ma, mb) = (h * slope(i, c), h * slope(i + 1, c));
                if rate {
                    ((6.0 * t2 - 6.0 * t) * va[c]
                        + (3.0 * t2 - 4.0 * t + 1.0) * ma
                        + (-6.0 * t2 + 6.0 * t) * vb[c]
                        + (3.0 * t2 - 2.0 * t) * mb)
                        / h
                } else {
                    (2.0 * t3 - 3.0 * t2 + 1.0) * va[c]
                        + (t3 - 2.0 * t2 + t) * ma
                        + (-2.0 * t3 + 3.0 * t2) * vb[c]
                        + (t3 - t2) * mb
                }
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

    fn key(&self, i: usize) -> (f64, [f64; 3], Interp) {
        let k = &self.keys[i];
        let v = k.value.as_dvec3();
        (k.frame, [v.x, v.y, v.z], k.interp)
    }

    pub fn at(&self, frame: f64) -> Vec3 {
        self.at64(frame).as_vec3()
    }

    /// The value in f64 (what velocities are computed from).
    pub fn at64(&self, frame: f64) -> DVec3 {
        DVec3::from(interpolate(self.keys.len(), |i| self.key(i), frame))
    }

    /// The exact rate of change per frame (zero on a constant segment and outside the
    /// keys; at a key, that of the segment starting there).
    pub fn rate(&self, frame: f64) -> Vec3 {
        self.rate64(frame).as_vec3()
    }

    /// A bound of |rate| per frame over the whole track (a smooth segment's Hermite
    /// overshoots its chord's slope by at most half as much again).
    pub fn max_rate(&self) -> f32 {
        self.keys
            .windows(2)
            .map(|w| {
                let slope = (w[1].value - w[0].value).length() / (w[1].frame - w[0].frame) as f32;
                match w[0].interp {
                    Interp::Constant => 0.0,
                    Interp::Linear => slope,
                    Interp::Smooth => 1.5 * slope,
                }
            })
            .fold(0.0, f32::max)
    }

    pub fn rate64(&self, frame: f64) -> DVec3 {
        DVec3::from(interpolate_rate(self.keys.len(), |i| self.key(i), frame))
    }
}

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

/// [`euler_deg`] in f64.
fn euler_deg64(deg: DVec3) -> DMat3 {
    let r = deg * (std::f64::consts::PI / 180.0);
    DMat3::from_rotation_z(r.z) * DMat3::from_rotation_y(r.y) * DMat3::from_rotation_x(r.x)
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

    /// A bound of the pivot's speed (m/s) from the keyed translation and the velocity
    /// (the acceleration's share grows with time and is left to the substep cap).
    pub fn max_speed(&self) -> f32 {
        self.translation.max_rate() / self.frame_time.max(1e-9) + self.velocity.length()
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

    /// The velocity (m/s) of the material point that is at `world` at `frame`:
    /// dR/dt (p − pivot) + d(pivot's place)/dt, in f64 from the tracks' exact rates (the
    /// rotation's derivative through the Euler angles' rates, by the chain rule).
    pub fn velocity_at(&self, world: Vec3, frame: f64) -> Vec3 {
        let ft = f64::from(self.frame_time.max(1e-9));
        let t = frame * ft;
        let deg = self.rotation.at64(frame);
        let rate = self.rotation.rate64(frame) / ft; // degrees per second
        let rot = euler_deg64(deg);
        let lever = rot.transpose() * (world.as_dvec3() - self.pose64(frame)); // local − pivot
        let k = std::f64::consts::PI / 180.0;
        let r = deg * k;
        let (rx, ry, rz) = (
            DMat3::from_rotation_x(r.x),
            DMat3::from_rotation_y(r.y),
            DMat3::from_rotation_z(r.z),
        );
        // d/dθ of a rotation about a unit axis a is [a]× R
        let cross =
            |a: DVec3| DMat3::from_cols(a.cross(DVec3::X), a.cross(DVec3::Y), a.cross(DVec3::Z));
        let d_rot = rz * ry * (cross(DVec3::X) * rx) * (rate.x * k)
            + rz * (cross(DVec3::Y) * ry) * rx * (rate.y * k)
            + (cross(DVec3::Z) * rz) * ry * rx * (rate.z * k);
        let carried = self.translation.rate64(frame) / ft
            + self.velocity.as_dvec3()
            + self.acceleration.as_dvec3() * t;
        (d_rot * lever + carried).as_vec3()
    }

    /// Where the pivot is at `frame`, in f64.
    fn pose64(&self, frame: f64) -> DVec3 {
        let t = frame * f64::from(self.frame_time);
        self.pivot.as_dvec3()
            + self.translation.at64(frame)
            + self.velocity.as_dvec3() * t
            + 0.5 * self.acceleration.as_dvec3() * t * t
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
        assert_eq!(t.rate(5.0).x, 0.1, "exact on a linear segment");
        assert_eq!(
            t.rate(10.0).x,
            0.0,
            "at a constant key: that segment's rate"
        );
        assert_eq!(t.rate(9.9995).x, 0.1, "no spike next to a jump");
        assert_eq!(t.rate(40.0).x, 0.0);
        // smooth: the rate is the slope of the values
        let d = (t.at64(25.0 + 1e-6) - t.at64(25.0 - 1e-6)).x / 2e-6;
        assert!(
            (t.rate64(25.0).x - d).abs() < 1e-6,
            "{} vs {d}",
            t.rate64(25.0).x
        );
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
        assert!((v - want).length() < 1e-4 * want.length(), "{v} vs {want}");
        let pose = m.pose(2.5);
        assert!((pose.inverse(pose.apply(p)) - p).length() < 1e-5);
    }
}
