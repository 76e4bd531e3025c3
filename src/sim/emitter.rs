//! Particle sources: shapes that emit SPH particles every substep or in one burst, and
//! can move (position, velocity, acceleration over time — the rising rocket).

use super::channels::Channel;
use super::motion::{Motion, Track};
use super::shapes::MeshSdf;
use super::sph::Particles;
use glam::{Mat3, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Where particles are born, relative to the emitter's current position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EmitShape {
    /// On a mesh's surface (evenly by area, leaving along the surface's normal, within
    /// the spread) or in its volume (evenly, along the emitter's direction). The mesh is
    /// where its node placed it; the emitter's path, velocity and parent move it on from
    /// there (its `position` is then the point the mesh's placement is relative to).
    #[serde(skip)]
    Mesh {
        mesh: Arc<MeshSdf>,
        volume: bool,
    },
    Point,
    /// A disc of `radius` facing the emission direction.
    Disc {
        radius: f32,
    },
    Sphere {
        radius: f32,
    },
    Box {
        half: Vec3,
    },
}

/// Emitter parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmitterParams {
    pub shape: EmitShape,
    /// Position at time 0, metres.
    pub position: Vec3,
    /// Emitter velocity and acceleration: position(t) = p + v t + ½ a t².
    pub velocity: Vec3,
    pub acceleration: Vec3,
    /// Emission direction (normalised on use).
    pub direction: Vec3,
    /// Initial particle speed relative to the emitter, m/s.
    pub speed: f32,
    /// Half-angle of the emission cone, degrees.
    pub spread_deg: f32,
    /// Particles per particle substep while active.
    pub rate: u32,
    /// Particles emitted once, at the start of the first substep of `start_frame` (they
    /// appear at its end, having flown it).
    pub burst: u32,
    /// Particle temperature t_i, kelvin above ambient.
    pub temperature: f32,
    /// Active frames [start, end] (inclusive); end < 0 = forever.
    pub start_frame: i64,
    pub end_frame: i64,
    pub seed: u64,
    /// Rest density of the particles' pressure (eq 7) as a fraction of their density at
    /// birth: 1 = the gas leaves at ambient pressure, 0 = compressed gas that expands.
    pub ambient: f32,
    /// Fuel each particle carries, per unit of its mass (0: none).
    pub fuel: f32,
    /// The keyed position (a track over the frames), in place of `position` when set;
    /// `velocity` and `acceleration` still add to it.
    pub path: Option<Track>,
    /// The motion of the obstacle the emitter follows: position, velocity and direction
    /// are then in that obstacle's frame and move, turn and carry with it.
    pub parent: Option<Motion>,
}

/// Emitter state that persists between frames (for resume, it must be saved).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Emitter {
    pub params: EmitterParams,
    pub rng: Pcg64Mcg,
}

impl Emitter {
    pub fn new(params: EmitterParams) -> Self {
        let rng = Pcg64Mcg::seed_from_u64(params.seed);
        Self { params, rng }
    }

    /// Where the emitter is at `t` seconds (`frame_time`: seconds per frame, which maps
    /// time onto the keyed path and the parent's motion).
    pub fn position_at(&self, t: f32, frame_time: f32) -> Vec3 {
        self.place(Vec3::ZERO, t, frame_time)
    }

    /// The emitter's velocity at `t` (m/s): its own, its path's, and its parent's.
    pub fn velocity_at(&self, t: f32, frame_time: f32) -> Vec3 {
        self.velocity_of(self.position_at(t, frame_time), t, frame_time)
    }

    /// The velocity (m/s) at `t` of the emitter's material point that is at `world`
    /// then: its own and its path's velocity, turned, plus its parent's there (ω × r).
    fn velocity_of(&self, world: Vec3, t: f32, frame_time: f32) -> Vec3 {
        let p = &self.params;
        let ft = frame_time.max(1e-9);
        let frame = f64::from(t / ft);
        let mut own = p.velocity + p.acceleration * t;
        if let Some(tr) = &p.path {
            own += tr.rate(frame) / ft;
        }
        match &p.parent {
            Some(m) => m.velocity_at(world, frame) + m.pose(frame).rotation * own,
            None => own,
        }
    }

    /// Where a point `offset` from the emitter's position (in its own frame) is at `t`.
    fn place(&self, offset: Vec3, t: f32, frame_time: f32) -> Vec3 {
        let p = &self.params;
        let frame = f64::from(t / frame_time.max(1e-9));
        let base = p.path.as_ref().map_or(p.position, |tr| tr.at(frame));
        let local = base + offset + p.velocity * t + 0.5 * p.acceleration * t * t;
        match &p.parent {
            Some(m) => m.pose(frame).apply(local),
            None => local,
        }
    }

    /// A uniform point of the mesh's volume (rejection in its box; the surface after 64
    /// misses, a mesh with next to no inside).
    fn volume_point(&mut self, mesh: &MeshSdf) -> Vec3 {
        let (lo, hi) = mesh.bounds();
        for _ in 0..64 {
            let q =
                lo + Vec3::new(self.rng.random(), self.rng.random(), self.rng.random()) * (hi - lo);
            if mesh.sdf(q) < 0.0 {
                return q;
            }
        }
        let (u, a, b) = (self.rng.random(), self.rng.random(), self.rng.random());
        mesh.surface_point(u, a, b).0
    }

    /// A random point of a primitive shape around the emitter (`t1`, `t2`: the plane of
    /// a disc).
    fn offset(&mut self, shape: &EmitShape, t1: Vec3, t2: Vec3) -> Vec3 {
        match shape {
            EmitShape::Point | EmitShape::Mesh { .. } => Vec3::ZERO,
            EmitShape::Disc { radius } => {
                let r = *radius * self.rng.random::<f32>().sqrt();
                let a = std::f32::consts::TAU * self.rng.random::<f32>();
                (t1 * a.cos() + t2 * a.sin()) * r
            }
            EmitShape::Sphere { radius } => loop {
                let q =
                    Vec3::new(self.rng.random(), self.rng.random(), self.rng.random()) * 2.0 - 1.0;
                if q.length_squared() <= 1.0 {
                    break q * *radius;
                }
            },
            EmitShape::Box { half } => {
                (Vec3::new(self.rng.random(), self.rng.random(), self.rng.random()) * 2.0 - 1.0)
                    * *half
            }
        }
    }

    /// The parent's rotation at `t` (identity without a parent).
    fn turn_at(&self, t: f32, frame_time: f32) -> Option<Mat3> {
        let m = self.params.parent.as_ref()?;
        Some(m.pose(f64::from(t / frame_time.max(1e-9))).rotation)
    }

    /// A box that holds every particle this emitter births in [t, t + dt], where it is
    /// at the end of that time: the emitter's shape around its positions at both ends,
    /// carried by its own velocity, and the cone its particles fly along (every way for
    /// a spread of 90° or more, or a mesh surface's normals).
    pub fn bounds(&self, t: f32, dt: f32, frame_time: f32) -> (Vec3, Vec3) {
        let p = &self.params;
        let (size, along_direction) = match &p.shape {
            EmitShape::Point => (0.0, true),
            EmitShape::Disc { radius } | EmitShape::Sphere { radius } => (*radius, true),
            EmitShape::Box { half } => (half.length(), true),
            EmitShape::Mesh { mesh, volume } => {
                // placed relative to where the emitter starts (as `emit` places it)
                let start = match &p.path {
                    Some(tr) => tr.keys.first().map_or(p.position, |k| k.value),
                    None => p.position,
                };
                let (lo, hi) = mesh.bounds();
                let reach = (lo - start).abs().max((hi - start).abs()).length();
                (reach, *volume)
            }
        };
        let (a, b) = (
            self.position_at(t, frame_time),
            self.position_at(t + dt, frame_time),
        );
        let carried = self
            .velocity_at(t, frame_time)
            .length()
            .max(self.velocity_at(t + dt, frame_time).length());
        let grow = size + carried * dt;
        let fly = p.speed.abs() * dt;
        let (lo, hi) = (a.min(b), a.max(b));
        let spread = p.spread_deg.clamp(0.0, 180.0);
        if along_direction && spread < 90.0 {
            let dir = p.direction.normalize_or(Vec3::Y);
            let dir = self.turn_at(t, frame_time).map_or(dir, |r| r * dir);
            let d = dir * fly;
            let side = grow + fly * spread.to_radians().sin();
            (lo.min(lo + d) - side, hi.max(hi + d) + side)
        } else {
            (lo - grow - fly, hi + grow + fly)
        }
    }

    /// Whether it emits in frame `frame`.
    pub fn active(&self, frame: i64) -> bool {
        let p = &self.params;
        frame >= p.start_frame && (p.end_frame < 0 || frame <= p.end_frame)
    }

    /// Emits the particles of the substep [t, t + dt] of frame `frame`, placed where they
    /// are at its end; returns how many. A burst is born at `t`; the `rate` particles of
    /// a continuous emission are born at stratified moments t + τ dt (τ in the k-th of
    /// `rate` equal slices), each from where the emitter was then, and fly ballistically
    /// for the rest of the substep, (1 − τ) dt, which is also their age. `frame_time` is
    /// the seconds per frame (for a keyed path or a parent's motion).
    #[allow(clippy::too_many_arguments)]
    pub fn emit(
        &mut self,
        ps: &mut Particles,
        frame: i64,
        first_substep: bool,
        t: f32,
        dt: f32,
        r0: f32,
        frame_time: f32,
    ) -> usize {
        let burst = if first_substep && frame == self.params.start_frame {
            self.params.burst as usize
        } else {
            0
        };
        let rate = if self.active(frame) {
            self.params.rate as usize
        } else {
            0
        };
        let dir = self.params.direction.normalize_or(Vec3::Y);
        let (t1, t2) = dir.any_orthonormal_pair();
        let cos_max = self.params.spread_deg.to_radians().cos();
        for n in 0..burst + rate {
            let tau = if n < burst {
                0.0
            } else {
                ((n - burst) as f32 + self.rng.random::<f32>()) / rate as f32
            };
            let born = t + tau * dt;
            // where it starts and the axis of its cone
            let (start, carrier, axis, t1, t2) = match &self.params.shape {
                EmitShape::Mesh { mesh, volume } => {
                    let mesh = mesh.clone();
                    let (at, normal) = if *volume {
                        (self.volume_point(&mesh), dir)
                    } else {
                        let (u, a, b) = (self.rng.random(), self.rng.random(), self.rng.random());
                        mesh.surface_point(u, a, b)
                    };
                    // the mesh is placed where its node put it, relative to where the
                    // emitter starts (its path's first key, or its position)
                    let start = match &self.params.path {
                        Some(tr) => tr.keys.first().map_or(self.params.position, |k| k.value),
                        None => self.params.position,
                    };
                    let origin = self.place(at - start, born, frame_time);
                    let turn = self.turn_at(born, frame_time);
                    let axis = turn.map_or(normal, |r| r * normal).normalize_or(Vec3::Y);
                    let (a1, a2) = axis.any_orthonormal_pair();
                    (
                        origin,
                        self.velocity_of(origin, born, frame_time),
                        axis,
                        a1,
                        a2,
                    )
                }
                shape => {
                    let shape = shape.clone();
                    let origin = self.position_at(born, frame_time);
                    let carrier = self.velocity_at(born, frame_time);
                    let turn = self.turn_at(born, frame_time);
                    // the shape in the emitter's own frame, then turned with the parent once
                    let offset = self.offset(&shape, t1, t2);
                    let offset = turn.map_or(offset, |r| r * offset);
                    let (dir, t1, t2) = match turn {
                        Some(r) => {
                            let d = (r * dir).normalize_or(Vec3::Y);
                            let (a, b) = d.any_orthonormal_pair();
                            (d, a, b)
                        }
                        None => (dir, t1, t2),
                    };
                    (origin + offset, carrier, dir, t1, t2)
                }
            };
            // uniform direction in the cone around `axis`
            let cz = 1.0 - self.rng.random::<f32>() * (1.0 - cos_max);
            let sz = (1.0 - cz * cz).max(0.0).sqrt();
            let phi = std::f32::consts::TAU * self.rng.random::<f32>();
            let d = axis * cz + (t1 * phi.cos() + t2 * phi.sin()) * sz;
            let v = carrier + d * self.params.speed;
            let flown = (1.0 - tau) * dt;
            ps.push(start + v * flown, v, r0, self.params.temperature);
            *ps.age.last_mut().expect("just pushed") = flown;
            *ps.ambient.last_mut().expect("just pushed") = self.params.ambient;
            if let Some(f) = ps
                .carried
                .has(Channel::Fuel)
                .then(|| &mut ps.carried[Channel::Fuel])
            {
                *f.last_mut().expect("just pushed") = self.params.fuel;
            }
        }
        burst + rate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> EmitterParams {
        EmitterParams {
            shape: EmitShape::Disc { radius: 0.02 },
            position: Vec3::new(0.5, 0.1, 0.5),
            velocity: Vec3::ZERO,
            acceleration: Vec3::new(0.0, 2.0, 0.0),
            direction: Vec3::NEG_Y,
            speed: 3.0,
            spread_deg: 10.0,
            rate: 40,
            burst: 0,
            temperature: 1.0,
            start_frame: 0,
            end_frame: -1,
            seed: 1,
            fuel: 0.0,
            ambient: 1.0,
            path: None,
            parent: None,
        }
    }

    #[test]
    fn emits_rate_in_the_cone_and_moves() {
        let mut e = Emitter::new(params());
        let mut ps = Particles::default();
        assert_eq!(e.emit(&mut ps, 0, true, 1.0, 0.0, 0.015, 1.0), 40);
        let origin = Vec3::new(0.5, 1.1, 0.5);
        for (x, v) in ps.x.iter().zip(&ps.v) {
            assert!((*x - origin).length() <= 0.02 + 1e-5);
            assert!((x.y - origin.y).abs() < 1e-5, "disc faces the direction");
            // carrier velocity at t=1 is (0,2,0)
            let rel = *v - Vec3::new(0.0, 2.0, 0.0);
            assert!((rel.length() - 3.0).abs() < 1e-4);
            assert!(rel.normalize().dot(Vec3::NEG_Y) >= 10f32.to_radians().cos() - 1e-5);
        }
        let mut b = params();
        b.burst = 800;
        b.rate = 0;
        let mut e = Emitter::new(b);
        let mut ps = Particles::default();
        assert_eq!(e.emit(&mut ps, 0, true, 0.0, 0.0, 0.015, 1.0), 800);
        assert_eq!(e.emit(&mut ps, 0, false, 0.0, 0.0, 0.015, 1.0), 0);
        assert_eq!(e.emit(&mut ps, 1, true, 0.0, 0.0, 0.015, 1.0), 0);
    }

    #[test]
    fn a_substep_emits_a_stream_one_particle_per_time_slice() {
        // straight up at 3 m/s from an emitter rising at 2 m/s: a particle born at
        // t + τ dt starts at the emitter's position then and flies (1 − τ) dt at 5 m/s
        let mut p = params();
        p.direction = Vec3::Y;
        p.spread_deg = 0.0;
        p.acceleration = Vec3::ZERO;
        p.velocity = Vec3::new(0.0, 2.0, 0.0);
        let mut e = Emitter::new(p);
        let mut ps = Particles::default();
        let (t, dt) = (0.5, 0.01);
        assert_eq!(e.emit(&mut ps, 0, false, t, dt, 0.015, 1.0), 40);
        let mut taus: Vec<f32> = ps.age.iter().map(|&a| 1.0 - a / dt).collect();
        for (i, &tau) in taus.iter().enumerate() {
            let born_y = 0.1 + 2.0 * (t + tau * dt);
            let want = born_y + 5.0 * (1.0 - tau) * dt;
            assert!((ps.x[i].y - want).abs() < 1e-5, "{} vs {want}", ps.x[i].y);
        }
        taus.sort_by(f32::total_cmp);
        for (k, tau) in taus.iter().enumerate() {
            let slice = (tau * 40.0).floor() as usize;
            assert_eq!(slice, k, "one birth in each fortieth of the substep");
        }
    }
}
