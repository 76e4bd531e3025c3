//! `image_output`: writes the rendered frames as frames/<name>.<frame:04>.png (preview)
//! or .exr (linear half float, premultiplied RGBA, with passes) for compositing.

use super::param::input;
use super::{Cx, Output, RESET, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::schedule::{ImageFormat, ImageOutput};

pub const KIND: &str = "image_output";

choice! {
    pub enum Format { Png = "png", Exr = "exr" }
}

params! {
    pub struct Params {
        name: String = text("beauty", "file name stem"),
        format: Format = choice(Format::Png, RESET, "png: 8-bit sRGB preview, tone-mapped, backdrop baked in; exr: linear half float, premultiplied RGBA, for compositing"),
        backdrop: bool = b(true, RESET, "EXR: include the sky and ground (alpha 1 everywhere); off: the gas and solids alone over transparency"),
        passes: bool = b(true, RESET, "EXR: also write the passes emission.RGB, direct.RGB (key light scattered) and Z (depth, m) in the same file"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "output",
        description: "Writes the image as a sequence frames/<name>.<frame:04>.png (8-bit sRGB preview) or .exr (linear half-float premultiplied RGBA, optional backdrop, passes emission, direct, Z).",
        inputs: vec![input(
            "image",
            PortType::Image,
            true,
            false,
            "the image to write",
        )],
        outputs: vec![],
        params: Params::specs(),
    }
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let img = cx.required_image(n)?;
    Ok(Value::Output(Output::Image(ImageOutput {
        node: n.id.clone(),
        name: p.name,
        format: match p.format {
            Format::Png => ImageFormat::Png,
            Format::Exr => ImageFormat::Exr {
                backdrop: p.backdrop,
                passes: p.passes,
            },
        },
        render: img.render,
        include_particles: img.include_particles,
    })))
}
