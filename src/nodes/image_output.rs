//! `image_output`: writes the rendered frames as frames/<name>.<frame:04>.png.

use super::param::input;
use super::{Cx, Output, Value};
use crate::compile::ImageOutput;
use crate::graph::{GraphError, Node, NodeSpec, PortType};

pub const KIND: &str = "image_output";

params! {
    pub struct Params {
        name: String = text("beauty", "file name stem"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "output",
        description: "Writes the image as a PNG sequence frames/<name>.<frame:04>.png.",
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
        render: img.render,
        include_particles: img.include_particles,
    })))
}
