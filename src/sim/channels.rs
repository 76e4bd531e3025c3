//! The grid's cell-centred scalar channels (smoke, temperature): one named list that
//! advection, solid clearing, decay, diffusion, finite checks, checkpoints and the
//! `--volumes` outputs iterate; the renderer and the `volume_output` node look up the
//! channels they use by name. A new channel is one entry here plus its physics (jet's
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
}

/// Every channel, in storage order (the order of checkpoints and of one advection pass).
pub const CHANNELS: [ChannelSpec; 2] = [
    ChannelSpec {
        channel: Channel::Smoke,
        name: "smoke",
        unit: "density",
        decay: |p| p.smoke_dissipation,
        diffusion: |_| 0.0,
        exported: false,
        density_like: true,
    },
    ChannelSpec {
        channel: Channel::Temperature,
        name: "temperature",
        unit: "K",
        decay: |p| p.cooling,
        diffusion: |p| p.temperature_diffusion,
        exported: true,
        density_like: false,
    },
];

impl Channel {
    /// Its place in [`CHANNELS`] and in [`Channels`].
    pub const fn index(self) -> usize {
        match self {
            Channel::Smoke => 0,
            Channel::Temperature => 1,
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

/// One value per cell for every channel, indexed by [`Channel`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Channels([Vec<f32>; COUNT]);

impl Channels {
    /// Every channel zero on `cells` cells.
    pub fn new(cells: usize) -> Self {
        Self(std::array::from_fn(|_| vec![0.0; cells]))
    }
    /// (spec, values) of every channel, in order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static ChannelSpec, &Vec<f32>)> {
        CHANNELS.iter().zip(self.0.iter())
    }
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (&'static ChannelSpec, &mut Vec<f32>)> {
        CHANNELS.iter().zip(self.0.iter_mut())
    }
}

impl Channels {
    /// The flame channel, where the grid has one.
    pub fn flame(&self) -> Option<&[f32]> {
        Channel::named("flame").map(|c| self[c].as_slice())
    }
}

impl Index<Channel> for Channels {
    type Output = Vec<f32>;
    fn index(&self, c: Channel) -> &Vec<f32> {
        &self.0[c.index()]
    }
}

impl IndexMut<Channel> for Channels {
    fn index_mut(&mut self, c: Channel) -> &mut Vec<f32> {
        &mut self.0[c.index()]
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
