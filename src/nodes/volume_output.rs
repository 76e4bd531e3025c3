//! `volume_output`: writes the merged density (and temperature, velocity) per frame as
//! OpenVDB or Mitsuba volumes.

use super::param::input;
use super::{Cx, Output, RESET, Value};
use crate::compile::{VolumeFormat, VolumeOutput};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::channels::Channel;

pub const KIND: &str = "volume_output";

choice! {
    pub enum Format { Vdb = "vdb", Vol = "vol" }
}

choice! {
    pub enum Precision { Full = "full", Half = "half" }
}

params! {
    pub struct Params {
        name: String = text("gas", "file name stem"),
        format: Format = choice(Format::Vdb, RESET, "OpenVDB (sparse; grids density, temperature, vel) or Mitsuba grid volume (dense; one file per channel)"),
        precision: Precision = choice(Precision::Full, RESET, "32-bit or 16-bit floats (VDB only)"),
        temperature: bool = b(true, RESET, "also write the temperature grid"),
        velocity: bool = b(true, RESET, "also write the cell-centred velocity (VDB: vec3 grid `vel`)"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "output",
        description: "Writes the merged density (and temperature, velocity) per frame as OpenVDB volumes/<name>.<frame:04>.vdb or Mitsuba .vol files.",
        inputs: vec![input(
            "density",
            PortType::Density,
            true,
            false,
            "the volume to write",
        )],
        outputs: vec![],
        params: Params::specs(),
    }
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let include_particles = cx.required_density(n)?.include_particles;
    Ok(Value::Output(Output::Volume(VolumeOutput {
        node: n.id.clone(),
        name: p.name,
        format: match p.format {
            Format::Vdb => VolumeFormat::Vdb,
            Format::Vol => VolumeFormat::Vol,
        },
        half: match p.precision {
            Precision::Full => false,
            Precision::Half => true,
        },
        channels: if p.temperature {
            vec![Channel::Temperature]
        } else {
            Vec::new()
        },
        velocity: p.velocity,
        include_particles,
    })))
}
