//! `combustion`: fuel burns into heat, smoke, soot, flame and expansion, on the grid and on the
//! particles (the fire of EmberGen's combustion mode, Houdini Pyro's burn).

use super::param::output;
use super::{Cx, LIVE, Source, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::grid::Combustion;

pub const KIND: &str = "combustion";

params! {
    pub struct Params {
        ignition_temperature: f32 = f(150.0, 0.0, 1e5, "K", LIVE, "fuel burns where the gas is at least this hot (kelvin above ambient)"),
        burn_rate: f32 = f(10.0, 0.0, 1e4, "1/s", LIVE, "fraction of the fuel that burns per second where ignited (1 − e^(−rate·Δt) a step)"),
        heat: f32 = f(1500.0, 0.0, 1e6, "K per fuel", LIVE, "temperature each unit of fuel burnt adds (per unit of mass: on the grid, a cell's fuel over the coupling's cell_mass)"),
        max_temperature: f32 = f(1900.0, 0.0, 1e5, "K", LIVE, "burning heats the gas to at most this (kelvin above ambient): the adiabatic flame temperature, ~2,200 K for hydrocarbons in air, less the 300 K ambient"),
        smoke: f32 = f(0.5, 0.0, 1e4, "per fuel", LIVE, "smoke density (the light smoke channel) each unit of fuel burnt adds"),
        soot: f32 = f(0.0, 0.0, 1e4, "per fuel", LIVE, "soot (the dark soot channel, rendered with the render node's soot_color) each unit of fuel burnt adds: hydrocarbon fireballs and solid motors leave dark smoke"),
        flame: f32 = f(1.0, 0.0, 1e4, "per fuel", LIVE, "flame each unit of fuel burnt adds"),
        flame_lifetime: f32 = f(0.15, 1e-4, 1e3, "s", LIVE, "how fast flame fades (e^(−t/lifetime))"),
        expansion: f32 = f(2.0, 0.0, 1e4, "1/s per fuel/s", LIVE, "divergence per unit of fuel burnt per second: the burning gas expands and pushes the air around it"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "grid",
        description: "Combustion: fuel (from emitters' fuel and grid sources' fuel_rate) burns where the gas is hot enough, adding heat, smoke, soot, flame and an expansion the projection honours; on the grid and on the particles. Adds the fuel, flame and soot channels. At most one per grid.",
        inputs: vec![],
        outputs: vec![output(
            "sources",
            PortType::Sources,
            "the burning, for the grid's sources",
        )],
        params: Params::specs(),
    }
}

impl Params {
    fn combustion(&self) -> Combustion {
        Combustion {
            ignition: self.ignition_temperature,
            burn_rate: self.burn_rate,
            heat: self.heat,
            max_temperature: self.max_temperature,
            smoke: self.smoke,
            soot: self.soot,
            flame: self.flame,
            flame_lifetime: self.flame_lifetime,
            expansion: self.expansion,
        }
    }
}

/// [`super::NodeKind::retune`]: the grid's combustion.
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, _: usize) {
    s.grid.combustion = Some(Params::read(n).combustion());
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    Ok(Value::Source(Source::Combustion(
        Params::read(n).combustion(),
    )))
}
