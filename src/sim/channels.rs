//! The grid's cell-centred scalar channels (smoke, temperature, and with combustion fuel
//! and flame): one named list that advection, solid clearing, decay, diffusion, finite
//! checks, checkpoints and the `--volumes` outputs iterate; the renderer and the
//! `volume_output` node look up the channels they use by name. A channel only combustion
//! uses is present (stored, advected) only in a simulation that burns, so smoke-only
//! scenes pay nothing for it. A new channel is one entry here plus its physics (jet's
//! named advectable scalars: `GridSystemData3::addAdvectableScalarData`).

use super::grid::GridParams;
use serde::{Deserialize, Serialize};
use std::ops::{Index, IndexMut};

/// A cell-centred scalar channel of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Smoke density (render units).
    Smoke,
    /// Temperature above ambient, kelvin.
    Temperature,
    /// Unburnt fuel (density units, like smoke).
    Fuel,
    /// Flame: the glowing product of burning, fading over the flame lifetime.
    Flame,
}

/// How many channels there are.
pub const COUNT: usize = CHANNELS.len();

/// What the generic passes need to know of a channel.
#[derive(Debug)]
pub struct ChannelSpec {
    pub channel: Channel,
    /// Its name in finite checks, checkpoints and volume files.
    pub name: &'static str,
    pub unit: &'static str,
    /// Exponential decay rate toward 0, 1/s, from the grid's parameters.
    pub decay: fn(&GridParams) -> f32,
    /// Diffusion coefficient, m²/s, from the grid's parameters (eq 10 for temperature).
    pub diffusion: fn(&GridParams) -> f32,
    /// Written by `--volumes` outputs as its own grid (smoke is not: outputs write the
    /// merged density of grid smoke and particles as `density`).
    pub exported: bool,
    /// Density-like (a non-negative amount, mostly near 0): clipped and stored in half
    /// precision by volume outputs; temperature is not.
    pub density_like: bool,
    /// Present only in a simulation with combustion.
    pub fire: bool,
}

/// Every channel, in storage order (the order of checkpoints and of one advection pass).
pub const CHANNELS: [ChannelSpec; 4] = [
    ChannelSpec {
        channel: Channel::Smoke,
        name: "smoke",
        unit: "density",
        decay: |p| p.smoke_dissipation,
        diffusion: |_| 0.0,
        exported: false,
        density_like: true,
        fire: false,
    },
    ChannelSpec {
        channel: Channel::Temperature,
        name: "temperature",
        unit: "K",
        decay: |p| p.cooling,
        diffusion: |p| p.temperature_diffusion,
        exported: true,
        density_like: false,
        fire: false,
    },
    ChannelSpec {
        channel: Channel::Fuel,
        name: "fuel",
        unit: "density",
        decay: |_| 0.0,
        diffusion: |_| 0.0,
        exported: true,
        density_like: true,
        fire: true,
    },
    ChannelSpec {
        channel: Channel::Flame,
        name: "flame",
        unit: "density",
        decay: |p| {
            p.combustion
                .map_or(0.0, |c| 1.0 / c.flame_lifetime.max(1e-6))
        },
        diffusion: |_| 0.0,
        exported: true,
        density_like: true,
        fire: true,
    },
];

impl Channel {
    /// Its place in [`CHANNELS`] and in [`Channels`].
    pub const fn index(self) -> usize {
        match self {
            Channel::Smoke => 0,
            Channel::Temperature => 1,
            Channel::Fuel => 2,
            Channel::Flame => 3,
        }
    }
    pub fn spec(self) -> &'static ChannelSpec {
        &CHANNELS[self.index()]
    }
    pub fn name(self) -> &'static str {
        self.spec().name
    }
    /// The channel called `name`.
    pub fn named(name: &str) -> Option<Channel> {
        CHANNELS.iter().find(|c| c.name == name).map(|c| c.channel)
    }
}

/// One value per cell for every channel present, indexed by [`Channel`] (an absent
/// channel indexes as an empty list).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Channels {
    values: [Vec<f32>; COUNT],
    present: [bool; COUNT],
}

impl Channels {
    /// Every channel without combustion, zero on `cells` cells.
    pub fn new(cells: usize) -> Self {
        Self::with_fire(cells, false)
    }
    /// Every channel, the fire ones too if `fire`, zero on `cells` cells.
    pub fn with_fire(cells: usize, fire: bool) -> Self {
        let present = std::array::from_fn(|i| fire || !CHANNELS[i].fire);
        Self {
            values: std::array::from_fn(|i| {
                if present[i] {
                    vec![0.0; cells]
                } else {
                    Vec::new()
                }
            }),
            present,
        }
    }
    /// Whether channel `c` is stored.
    pub fn has(&self, c: Channel) -> bool {
        self.present[c.index()]
    }
    /// How many channels are stored.
    pub fn count(&self) -> usize {
        self.present.iter().filter(|&&p| p).count()
    }
    /// (spec, values) of every channel present, in order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static ChannelSpec, &Vec<f32>)> {
        CHANNELS
            .iter()
            .zip(self.values.iter())
            .zip(self.present)
            .filter_map(|(cv, p)| p.then_some(cv))
    }
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (&'static ChannelSpec, &mut Vec<f32>)> {
        CHANNELS
            .iter()
            .zip(self.values.iter_mut())
            .zip(self.present)
            .filter_map(|(cv, p)| p.then_some(cv))
    }
}

impl Index<Channel> for Channels {
    type Output = Vec<f32>;
    fn index(&self, c: Channel) -> &Vec<f32> {
        &self.values[c.index()]
    }
}

impl IndexMut<Channel> for Channels {
    fn index_mut(&mut self, c: Channel) -> &mut Vec<f32> {
        &mut self.values[c.index()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_sits_at_its_own_index_and_name() {
        for (i, c) in CHANNELS.iter().enumerate() {
            assert_eq!(c.channel.index(), i);
            assert_eq!(Channel::named(c.name), Some(c.channel));
        }
    }

    #[test]
    fn indexing_reaches_the_channel_iteration_yields() {
        let mut ch = Channels::new(3);
        ch[Channel::Temperature][1] = 5.0;
        let (spec, t) = ch.iter().nth(1).unwrap();
        assert_eq!(spec.channel, Channel::Temperature);
        assert_eq!(t[1], 5.0);
        assert_eq!(ch[Channel::Smoke], vec![0.0; 3]);
    }
}
