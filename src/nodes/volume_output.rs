//! `volume_output`: writes the merged density (and temperature, velocity) per frame as
//! OpenVDB or Mitsuba volumes.

use super::param::input;
use super::{Cx, Output, RESET, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::schedule::{VolumeFormat, VolumeOutput};
use crate::sim::channels::{CHANNELS, Export};
use crate::volume::{Clip, Storage, UpAxis};

pub const KIND: &str = "volume_output";

choice! {
    pub enum Format { Vdb = "vdb", Vol = "vol" }
}

choice! {
    pub enum Precision { Half = "half", Full = "full" }
}

choice! {
    pub enum ClipMode { Relative = "relative", Absolute = "absolute" }
}

choice! {
    pub enum Up { Y = "y", Z = "z" }
}

choice! {
    pub enum Compression { Zip = "zip", None = "none" }
}

params! {
    pub struct Params {
        name: String = text("gas", "file name stem"),
        format: Format = choice(Format::Vdb, RESET, "OpenVDB (sparse; grids density, temperature, fuel, flame, soot, vel) or Mitsuba grid volume (dense; one file per channel)"),
        precision: Precision = choice(Precision::Half, RESET, "16-bit floats for the density-like grids (density, fuel, flame, soot), or 32-bit for all (VDB only; temperature and vel are always 32-bit)"),
        clip: f32 = f(1e-4, 0.0, 1e6, "", RESET, "density-like voxels at or below this are left out (inactive, read back as 0): a fraction of the grid's largest value, or a value (clip_mode); 0 keeps every non-zero voxel (VDB only)"),
        clip_mode: ClipMode = choice(ClipMode::Relative, RESET, "clip as a fraction of each grid's largest value, or as an absolute value"),
        up_axis: Up = choice(Up::Y, RESET, "the file's up axis: y (gasfx, Houdini, EmberGen) or z (Blender: the volume imports standing)"),
        compression: Compression = choice(Compression::Zip, RESET, "zip: OpenVDB's active-mask + zlib compression; none: every voxel of a leaf, raw (VDB only)"),
        temperature: bool = b(true, RESET, "also write the temperature grid (active where the gas is: density, flame or soot)"),
        fire: bool = b(true, RESET, "also write the fuel, flame and soot grids (when the graph burns)"),
        velocity: bool = b(true, RESET, "also write the cell-centred velocity (VDB: vec3 grid `vel`, active where the gas is: density, flame or soot)"),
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
        clip: match p.clip_mode {
            ClipMode::Relative => Clip::Relative(p.clip),
            ClipMode::Absolute => Clip::Absolute(p.clip),
        },
        storage: Storage {
            compress: matches!(p.compression, Compression::Zip),
            up: match p.up_axis {
                Up::Y => UpAxis::Y,
                Up::Z => UpAxis::Z,
            },
        },
        channels: CHANNELS
            .iter()
            .filter(|s| match s.export {
                Export::No => false,
                Export::Temperature => p.temperature,
                Export::Fire => p.fire,
            })
            .map(|s| s.channel)
            .collect(),
        velocity: p.velocity,
        include_particles,
    })))
}
