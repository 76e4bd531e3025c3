//! The cell-centred scalar channels (smoke, temperature; with combustion fuel, flame and
//! soot) as one list, [`CHANNELS`], that every generic pass iterates: the grid's storage
//! and advection, solid clearing, decay, diffusion, finite checks, what the particles
//! carry and give the grid on conversion, the render splat and the frame's merged output
//! fields ([`super::grid::Merged`]), render caches, checkpoints, the volume outputs'
//! grids, and the fields handed to the renderers. A channel only combustion uses is
//! present (stored, advected, carried) only in a simulation that burns, so smoke-only
//! scenes pay nothing for it.
//!
//! A new channel is one entry here plus its physics (who makes it), the parameter of the
//! node that sets that physics, and its shading (jet's named advectable scalars:
//! `GridSystemData3::addAdvectableScalarData`). ARCHITECTURE.md has the recipe.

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
    /// Soot: the dark smoke that burning makes (density units, rendered with its own
    /// colour).
    Soot,
}

/// How many channels there are.
pub const COUNT: usize = CHANNELS.len();

/// Which simulations store a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    Always,
    /// Only a simulation with combustion.
    Fire,
}

/// How a channel's field in the frame's output (`Merged`) is made from the grid's values
/// and the fast particles' splat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Merge {
    /// The grid's smoke plus the particles' splat of α·m (the converter's smoke per
    /// mass): the output `density`.
    Smoke,
    /// The smoke-weighted mean of the grid's value and the particles' (temperature).
    SmokeWeighted,
    /// Carried by the particles, per unit of their mass: given to the grid on conversion
    /// as smoke is (eq 14 with the particle's own value), and the output is the grid's
    /// plus the particles' splat of value·m.
    Carried,
}

/// Which switch of a volume output writes a channel as a grid of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Export {
    /// Not as its own grid (smoke: outputs write the merged density as `density`).
    No,
    /// The output's `temperature` switch.
    Temperature,
    /// The output's `fire` switch (the combustion channels).
    Fire,
}

/// A rate of a channel's decay or diffusion: which of the grid's parameters gives it
/// (`GridParams::rate` reads them; the channel list names them, so it need not know the
/// grid's parameter struct).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rate {
    Zero,
    /// `smoke_dissipation`, 1/s.
    SmokeDissipation,
    /// `cooling`, 1/s.
    Cooling,
    /// `temperature_diffusion`, m²/s.
    TemperatureDiffusion,
    /// 1 / the combustion's `flame_lifetime` (0 without combustion).
    FlameFade,
}

/// What the generic passes need to know of a channel.
#[derive(Debug)]
pub struct ChannelSpec {
    pub channel: Channel,
    /// Its name in finite checks, checkpoints, render caches and volume files.
    pub name: &'static str,
    /// The name of its merged output field (smoke's is `density`).
    pub merged_name: &'static str,
    pub unit: &'static str,
    pub presence: Presence,
    pub merge: Merge,
    /// Exponential decay rate toward 0, 1/s: which of the grid's parameters
    /// (`GridParams::rate`).
    pub decay: Rate,
    /// Diffusion coefficient, m²/s: which of the grid's parameters (eq 10 for
    /// temperature).
    pub diffusion: Rate,
    pub export: Export,
    /// Density-like (a non-negative amount, mostly near 0): clipped and stored in half
    /// precision by volume outputs; temperature is not.
    pub density_like: bool,
    /// Where it is, a volume output's temperature and velocity are active (smoke and
    /// flame: the visible gas).
    pub support: bool,
    /// Handed to the renderers (the CPU renderer and the GUI's viewport) when present.
    pub shaded: bool,
}

impl ChannelSpec {
    /// Whether the particles carry it.
    pub fn carried(&self) -> bool {
        self.merge == Merge::Carried
    }
    /// Whether a simulation that burns (`fire`) or not stores it.
    pub fn present(&self, fire: bool) -> bool {
        match self.presence {
            Presence::Always => true,
            Presence::Fire => fire,
        }
    }
}

/// Every channel, in storage order (the order of checkpoints, render caches and of one
/// advection pass).
pub const CHANNELS: [ChannelSpec; 5] = [
    ChannelSpec {
        channel: Channel::Smoke,
        name: "smoke",
        merged_name: "density",
        unit: "density",
        presence: Presence::Always,
        merge: Merge::Smoke,
        decay: Rate::SmokeDissipation,
        diffusion: Rate::Zero,
        export: Export::No,
        density_like: true,
        support: true,
        shaded: true,
    },
    ChannelSpec {
        channel: Channel::Temperature,
        name: "temperature",
        merged_name: "temperature",
        unit: "K",
        presence: Presence::Always,
        merge: Merge::SmokeWeighted,
        decay: Rate::Cooling,
        diffusion: Rate::TemperatureDiffusion,
        export: Export::Temperature,
        density_like: false,
        support: false,
        shaded: true,
    },
    ChannelSpec {
        channel: Channel::Fuel,
        name: "fuel",
        merged_name: "fuel",
        unit: "density",
        presence: Presence::Fire,
        merge: Merge::Carried,
        decay: Rate::Zero,
        diffusion: Rate::Zero,
        export: Export::Fire,
        density_like: true,
        support: false,
        shaded: false,
    },
    ChannelSpec {
        channel: Channel::Flame,
        name: "flame",
        merged_name: "flame",
        unit: "density",
        presence: Presence::Fire,
        merge: Merge::Carried,
        decay: Rate::FlameFade,
        diffusion: Rate::Zero,
        export: Export::Fire,
        density_like: true,
        support: true,
        shaded: true,
    },
    ChannelSpec {
        channel: Channel::Soot,
        name: "soot",
        merged_name: "soot",
        unit: "density",
        presence: Presence::Fire,
        merge: Merge::Carried,
        decay: Rate::SmokeDissipation,
        diffusion: Rate::Zero,
        export: Export::Fire,
        density_like: true,
        support: true,
        shaded: true,
    },
];

impl Channel {
    /// Its place in [`CHANNELS`] and in [`Channels`].
    pub const fn index(self) -> usize {
        self as usize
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
    /// The channel whose merged output field is called `name` (`density` is smoke's).
    pub fn merged_named(name: &str) -> Option<Channel> {
        CHANNELS
            .iter()
            .find(|c| c.merged_name == name)
            .map(|c| c.channel)
    }
}

/// One value per cell (or per particle) for every channel present, indexed by
/// [`Channel`] (an absent channel indexes as an empty list). The default has none.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Channels {
    values: [Vec<f32>; COUNT],
    present: [bool; COUNT],
}

impl Channels {
    /// Every channel without combustion, zero on `cells` cells.
    pub fn new(cells: usize) -> Self {
        Self::with_fire(cells, false)
    }
    /// Every channel of a simulation that burns (`fire`) or not, zero on `cells` cells.
    pub fn with_fire(cells: usize, fire: bool) -> Self {
        Self::with(cells, |s| s.present(fire))
    }
    /// What particles carry in such a simulation, for `n` particles.
    pub fn carried(n: usize, fire: bool) -> Self {
        Self::with(n, |s| s.carried() && s.present(fire))
    }
    /// The channels `keep` picks, zero on `n` values.
    pub fn with(n: usize, keep: impl Fn(&ChannelSpec) -> bool) -> Self {
        let present = std::array::from_fn(|i| keep(&CHANNELS[i]));
        Self {
            values: std::array::from_fn(|i| if present[i] { vec![0.0; n] } else { Vec::new() }),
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
    /// The channel's values, or None if absent.
    pub fn get(&self, c: Channel) -> Option<&[f32]> {
        self.has(c).then(|| self.values[c.index()].as_slice())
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
    /// Several distinct channels at once, mutably.
    ///
    /// # Panics
    /// If a channel is named twice.
    pub fn many_mut<const N: usize>(&mut self, cs: [Channel; N]) -> [&mut Vec<f32>; N] {
        self.values
            .get_disjoint_mut(cs.map(Channel::index))
            .expect("distinct channels")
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
