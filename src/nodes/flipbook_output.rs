//! `flipbook_output`: renders a frame range into one sprite-sheet atlas for game engines
//! (with motion vectors, emission and normals beside it), framed so that the effect
//! never leaves its tile; written by `crate::flipbook`.

use super::param::input;
use super::{Cx, Output, RESET, Value};
use crate::graph::{ErrorKind, GraphError, Node, NodeSpec, PortType};
use crate::schedule::FlipbookOutput;

pub const KIND: &str = "flipbook_output";

choice! {
    pub enum Format { Png = "png", Exr = "exr" }
}

choice! {
    pub enum Alpha { Straight = "straight", Premultiplied = "premultiplied" }
}

params! {
    pub struct Params {
        name: String = text("flipbook", "file name stem: flipbooks/<name>.png (or .exr), <name>_motion.png, <name>_emissive.png, <name>_normal.png, <name>.json"),
        first: i64 = i(0, -1_000_000, 1_000_000, "frame", RESET, "first frame of the flipbook (0: the graph's first)"),
        last: i64 = i(-1, -1, 1_000_000, "frame", RESET, "last frame (-1: the graph's last)"),
        step: i64 = i(1, 1, 10_000, "frames", RESET, "every this many frames becomes a tile"),
        columns: i64 = i(0, 0, 256, "tiles", RESET, "tiles across the atlas (0: a near-square layout for the frames)"),
        rows: i64 = i(0, 0, 256, "tiles", RESET, "tiles down the atlas (0: as many as the frames need)"),
        tile_width: i64 = i(256, 8, 4096, "px", RESET, "width of one tile"),
        tile_height: i64 = i(256, 8, 4096, "px", RESET, "height of one tile"),
        format: Format = choice(Format::Png, RESET, "png: 8-bit sRGB with alpha (game engines); exr: linear half float, premultiplied (the emission layer in it)"),
        alpha: Alpha = choice(Alpha::Straight, RESET, "PNG alpha: straight (colour not multiplied by coverage) or premultiplied (in sRGB)"),
        samples: i64 = i(4, 1, 64, "rays", RESET, "camera rays a pixel (anti-aliasing)"),
        motion: bool = b(true, RESET, "write <name>_motion.png: each tile's screen-space motion to the next tile in RG around 0.5 (scale in the JSON)"),
        emissive: bool = b(true, RESET, "write <name>_emissive.png (or .exr): the light the fire emits, for an engine's emissive slot"),
        normals: bool = b(false, RESET, "write <name>_normal.png: the smoke's surface normal in camera space (from the density gradient), for lit sprites"),
        loop_frames: i64 = i(0, 0, 1024, "frames", RESET, "cross-fade the last this many frames into the first for a seamless loop (the atlas holds that many tiles fewer)"),
        margin: f32 = f(0.05, 0.0, 0.45, "", RESET, "share of the tile left free around the effect on each side"),
        solids: bool = b(false, RESET, "draw the obstacles (a launch tube, a rocket) into the tiles; off: the gas alone"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "output",
        description: "Renders frames first..last (every step-th) into one flipbook atlas of columns x rows tiles for game engines, the camera framing the effect over the whole range: flipbooks/<name>.png (or .exr), a motion-vector atlas, an emissive atlas, optional normals, and a JSON sidecar.",
        inputs: vec![input(
            "image",
            PortType::Image,
            true,
            false,
            "the look to render with (lights, smoke, fire, exposure; the camera's direction and field of view)",
        )],
        outputs: vec![],
        params: Params::specs(),
    }
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let p = Params::read(n);
    let img = cx.required_image(n)?;
    let frames = cx.graph.frames;
    let first = if p.first == 0 { frames.0 } else { p.first };
    let last = if p.last == -1 { frames.1 } else { p.last };
    let bad = |param: &str, what: String, hint: &str| {
        GraphError::new(ErrorKind::BadValue, cx.file, what)
            .node(&n.id)
            .param(param)
            .hint(hint.to_string())
    };
    if last < first {
        return Err(bad(
            "last",
            format!("the flipbook's frames `first`..`last` = {first}..{last} are empty"),
            "set `last` at or after `first` (-1: the graph's last frame)",
        ));
    }
    let mut out = FlipbookOutput {
        node: n.id.clone(),
        name: p.name,
        render: img.render,
        include_particles: img.include_particles,
        first,
        last,
        step: p.step,
        columns: p.columns as u32,
        rows: p.rows as u32,
        tile: (p.tile_width as u32, p.tile_height as u32),
        exr: p.format == Format::Exr,
        premultiplied: p.alpha == Alpha::Premultiplied,
        samples: p.samples as u32,
        motion: p.motion,
        emissive: p.emissive,
        normals: p.normals,
        loop_frames: p.loop_frames as u32,
        margin: p.margin,
        solids: p.solids,
    };
    let frames_n = out.frames().len();
    if out.loop_frames as usize * 2 > frames_n {
        return Err(bad(
            "loop_frames",
            format!(
                "`loop_frames` = {} folds more than half of the flipbook's {frames_n} frames into the first",
                out.loop_frames
            ),
            "lower loop_frames, or widen first..last",
        ));
    }
    let tiles = out.tiles() as u32;
    match (out.columns, out.rows) {
        (0, 0) => (out.columns, out.rows) = crate::schedule::layout(tiles),
        (0, r) => out.columns = tiles.div_ceil(r),
        (c, 0) => out.rows = tiles.div_ceil(c),
        _ => {}
    }
    if out.columns * out.rows < tiles {
        return Err(bad(
            "columns",
            format!(
                "`columns` x `rows` = {} x {} tiles cannot hold the {tiles} tiles of frames `first`..`last` = {first}..{last} every `step` = {}",
                out.columns, out.rows, out.step
            ),
            "raise columns or rows (0: as many as needed), or raise step",
        ));
    }
    let px = |a: u32, b: u32| u64::from(a) * u64::from(b);
    if px(out.columns * out.tile.0, out.rows * out.tile.1) > 16384 * 16384 {
        return Err(bad(
            "tile_width",
            format!(
                "a {} x {} px atlas (`columns` x `tile_width`, `rows` x `tile_height`) is larger than 16384 x 16384, which no engine loads",
                out.columns * out.tile.0,
                out.rows * out.tile.1
            ),
            "lower tile_width and tile_height, or raise step",
        ));
    }
    Ok(Value::Output(Output::Flipbook(out)))
}
