//! Force fields the grid applies each step besides buoyancy and vorticity confinement
//! (which belong to the grid's own parameters). A new field is a struct with an `apply`
//! here and a variant of [`Force`]; its node module compiles it into one.

use super::grid::{GridParams, GridState};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A force field wired into the grid's `sources`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Force {
    Wind(Wind),
}

impl Force {
    /// Changes the face velocities over one grid step that starts at time `t` (s).
    /// Faces in solids or on closed sides are zeroed by the grid step afterwards.
    pub fn apply(&self, grid: &mut GridState, gp: &GridParams, t: f32) {
        match self {
            Force::Wind(w) => w.apply(grid, gp, t),
        }
    }
}

/// Ambient wind: the air relaxes toward the wind velocity at `strength` per second, the
/// way a Pyro or EmberGen wind drags the gas (a relaxation, not a constant push, so the
/// air never outruns the wind). Gusts modulate the wind's speed sinusoidally.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wind {
    /// Wind velocity, m/s.
    pub velocity: Vec3,
    /// Relaxation rate toward the wind, 1/s (1 − e^(−strength·Δt) of the difference per step).
    pub strength: f32,
    /// Gust amplitude as a fraction of the wind speed (0: steady).
    pub gust: f32,
    /// Gust period, s.
    pub gust_period: f32,
    /// Blows while start ≤ t < end (seconds); end < 0 = forever.
    pub start: f32,
    pub end: f32,
}

impl Wind {
    /// The wind velocity at time `t` (s).
    pub fn velocity_at(&self, t: f32) -> Vec3 {
        let gust = if self.gust_period > 0.0 {
            self.gust * (std::f32::consts::TAU * t / self.gust_period).sin()
        } else {
            0.0
        };
        self.velocity * (1.0 + gust)
    }

    fn apply(&self, grid: &mut GridState, gp: &GridParams, t: f32) {
        if t < self.start || (self.end >= 0.0 && t >= self.end) || self.strength <= 0.0 {
            return;
        }
        let target = self.velocity_at(t);
        let k = 1.0 - (-self.strength * gp.dt).exp();
        for axis in 0..3 {
            let goal = target[axis];
            grid.face_array_mut(axis)
                .par_iter_mut()
                .for_each(|u| *u += (goal - *u) * k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Dims;

    fn wind(strength: f32) -> Wind {
        Wind {
            velocity: Vec3::new(2.0, 0.0, -1.0),
            strength,
            gust: 0.0,
            gust_period: 1.0,
            start: 0.0,
            end: -1.0,
        }
    }

    #[test]
    fn still_air_relaxes_toward_the_wind_by_the_exponential_factor() {
        let d = Dims::new(4, 4, 4);
        let gp = GridParams::new(d, 0.1);
        let mut g = GridState::new(d);
        Force::Wind(wind(3.0)).apply(&mut g, &gp, 0.0);
        let k = 1.0 - (-3.0 * gp.dt).exp();
        assert!(g.u.iter().all(|&u| (u - 2.0 * k).abs() < 1e-6));
        assert!(g.v.iter().all(|&v| v == 0.0));
        assert!(g.w.iter().all(|&w| (w + k).abs() < 1e-6));
        // many steps converge on the wind and never pass it
        for _ in 0..500 {
            Force::Wind(wind(3.0)).apply(&mut g, &gp, 0.0);
        }
        assert!(g.u.iter().all(|&u| u <= 2.0 && u > 1.999));
    }

    #[test]
    fn wind_blows_only_while_active_and_gusts_around_its_speed() {
        let d = Dims::new(4, 4, 4);
        let gp = GridParams::new(d, 0.1);
        let mut g = GridState::new(d);
        let mut w = wind(3.0);
        w.start = 1.0;
        w.end = 2.0;
        Force::Wind(w.clone()).apply(&mut g, &gp, 0.5);
        Force::Wind(w.clone()).apply(&mut g, &gp, 2.0);
        assert!(g.u.iter().all(|&u| u == 0.0));
        w.gust = 0.5;
        w.gust_period = 4.0;
        assert!((w.velocity_at(1.0).x - 3.0).abs() < 1e-5); // a quarter period: +50 %
        assert!((w.velocity_at(3.0).x - 1.0).abs() < 1e-5);
    }
}
