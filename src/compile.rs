//! Graph → fixed step schedule: which solvers run, with which parameters, how many
//! particle substeps per grid step (§3.4), and which outputs are written. The headless
//! runner and the GUI both execute the result with the same kernels.

use crate::graph::{ErrorKind, Graph, GraphError, Node, PortType};
use crate::nodes::{self, Cx, Output, Value};
pub use crate::schedule::Schedule;
use crate::schedule::{Animation, FlipbookOutput, ImageOutput, VolumeOutput};
use crate::tracks::{Keyed, Retune, Tracks};

/// The look of a `render` node (the GUI's viewport uses it too).
pub use crate::nodes::render::render_params;

/// Compiles a validated graph. `scale` multiplies the grid resolution (1 = as written).
///
/// The grid is the root: evaluating it evaluates, through the node modules, the particle
/// chain, the solids and the sources wired into it. The sinks (image, volume and stats
/// outputs) are evaluated in file order.
pub fn compile(g: &Graph, file: &str, scale: f32) -> Result<Schedule, GraphError> {
    // the editor hands over drafts (inputs still unwired): check what the compiler
    // relies on instead of assuming a graph loaded by `load_str`
    g.validate(file, "")?;
    let grid = the_grid(g, file)?;
    let mut cx = Cx::new(g, file, scale);
    let part = match cx.value(&grid.id)? {
        Value::Grid(p) => *p,
        other => unreachable!("the grid node gave {}", other.what()),
    };
    check_particle_nodes_feed(g, &cx, grid, file)?;
    let (images, volumes, flipbooks, stats_file) = outputs(g, &mut cx, file)?;
    Ok(Schedule {
        animation: g.nodes.iter().any(keys_outputs).then(|| {
            std::sync::Arc::new(Animation {
                graph: g.clone(),
                file: file.to_string(),
                scale,
            })
        }),
        tracks: Tracks::new(keyed_nodes(g, &part.slots)).map(std::sync::Arc::new),
        bypassed: g
            .nodes
            .iter()
            .filter(|n| n.bypass)
            .map(|n| n.id.clone())
            .collect(),
        keyed: keyed_lines(g),
        name: g.name.clone(),
        setup: part.setup,
        images,
        volumes,
        flipbooks,
        stats_file,
        frames: g.frames,
        emitters: part.emitters,
        chain: part.chain,
    })
}

/// The kind's retune, where it has live simulation parameters.
fn retune(n: &Node) -> Option<Retune> {
    nodes::find_kind(&n.kind).and_then(|k| k.retune)
}

/// Whether `n` has keyed live parameters that only the outputs read (a camera, a render,
/// a merge's particles switch): evaluated once a frame, not by the solver.
fn keys_outputs(n: &Node) -> bool {
    n.keys_live() && retune(n).is_none()
}

/// The nodes in `slots` (a compiled setup's) whose live simulation parameters are keyed.
fn keyed_nodes(g: &Graph, slots: &[(String, usize)]) -> Vec<Keyed> {
    slots
        .iter()
        .filter_map(|(id, index)| {
            let n = g.node(id).filter(|n| n.keys_live())?;
            Some(Keyed {
                node: n.clone(),
                index: *index,
                retune: retune(n)?,
            })
        })
        .collect()
}

/// The graph's one grid node, not bypassed.
fn the_grid<'g>(g: &'g Graph, file: &str) -> Result<&'g Node, GraphError> {
    let grids: Vec<&Node> = g
        .nodes
        .iter()
        .filter(|n| n.kind == nodes::grid::KIND)
        .collect();
    let grid = match grids.as_slice() {
        [one] => *one,
        [] => {
            return Err(GraphError::new(
                ErrorKind::Structure,
                file,
                "the graph has no `grid` node",
            )
            .hint("add a grid node: every gasfx effect ends on the grid"));
        }
        [_, second, ..] => {
            return Err(GraphError::new(
                ErrorKind::Structure,
                file,
                "only one `grid` node is supported",
            )
            .node(&second.id)
            .hint("merge the effects into one grid"));
        }
    };
    if grid.bypass {
        return Err(GraphError::new(
            ErrorKind::Structure,
            file,
            "the grid node is bypassed, so nothing would be simulated",
        )
        .node(&grid.id)
        .hint("turn its bypass off"));
    }
    Ok(grid)
}

/// A particle node that feeds nothing would silently do nothing: refused.
fn check_particle_nodes_feed(
    g: &Graph,
    cx: &Cx,
    grid: &Node,
    file: &str,
) -> Result<(), GraphError> {
    for n in &g.nodes {
        let particle_node = n.spec().outputs.iter().any(|o| o.ty == PortType::Particles);
        if particle_node && !cx.evaluated(&n.id) {
            return Err(GraphError::new(
                ErrorKind::Structure,
                file,
                "this particle node does not feed the grid, so it would do nothing",
            )
            .node(&n.id)
            .hint(format!(
                "link it into the chain that ends at `{}.particles`",
                grid.id
            )));
        }
    }
    Ok(())
}

/// A graph's outputs: images, volumes, flipbooks and the stats file.
type Outputs = (
    Vec<ImageOutput>,
    Vec<VolumeOutput>,
    Vec<FlipbookOutput>,
    String,
);

/// The graph's image, volume, flipbook and stats outputs, their names checked.
fn outputs(g: &Graph, cx: &mut Cx, file: &str) -> Result<Outputs, GraphError> {
    let mut images = Vec::new();
    let mut flipbooks: Vec<FlipbookOutput> = Vec::new();
    let mut volumes = Vec::new();
    let mut stats_file = None;
    for n in g.nodes.iter().filter(|n| n.spec().outputs.is_empty()) {
        match cx.value(&n.id)? {
            Value::Output(Output::Image(i)) => images.push(i),
            Value::Output(Output::Volume(v)) => volumes.push(v),
            Value::Output(Output::Flipbook(f)) => flipbooks.push(f),
            Value::Output(Output::Stats(f)) => {
                // the first stats node names the file
                stats_file.get_or_insert(f);
            }
            // a bypassed output writes nothing
            Value::Bypassed => {}
            other => {
                return Err(GraphError::new(
                    ErrorKind::Structure,
                    file,
                    format!(
                        "`{}` has no outputs but gives {}, not an output",
                        n.id,
                        other.what()
                    ),
                )
                .node(&n.id)
                .hint(
                    "a node kind without outputs must compile to an image, volume or stats output",
                ));
            }
        }
    }
    let stats_file = stats_file.unwrap_or_else(|| "stats.jsonl".to_string());
    unique_names(images.iter().map(|i| i.name.as_str()), "image", file)?;
    if stats_file.contains('/')
        || stats_file.contains('\\')
        || stats_file.is_empty()
        || stats_file == "frames"
    {
        return Err(GraphError::new(
            ErrorKind::BadValue,
            file,
            format!("stats file `{stats_file}` must be a plain file name"),
        )
        .param("file")
        .hint("e.g. \"stats.jsonl\""));
    }
    for (node, name) in images
        .iter()
        .map(|i| (&i.node, &i.name))
        .chain(volumes.iter().map(|v| (&v.node, &v.name)))
        .chain(flipbooks.iter().map(|f| (&f.node, &f.name)))
    {
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-".contains(c))
        {
            return Err(GraphError::new(
                ErrorKind::BadValue,
                file,
                format!("output name `{name}` must be letters, digits, _ or -"),
            )
            .node(node)
            .hint("e.g. \"beauty\"")
            .param("name"));
        }
    }
    unique_names(flipbooks.iter().map(|f| f.name.as_str()), "flipbook", file)?;
    Ok((images, volumes, flipbooks, stats_file))
}

/// Refuses two `what` outputs (the `<what>_output` kind) with one name: they would write
/// the same files.
fn unique_names<'n>(
    names: impl Iterator<Item = &'n str>,
    what: &str,
    file: &str,
) -> Result<(), GraphError> {
    let mut names: Vec<&str> = names.collect();
    names.sort();
    match names.windows(2).find(|w| w[0] == w[1]) {
        Some(w) => Err(GraphError::new(
            ErrorKind::Structure,
            file,
            format!("two {what} outputs are both named `{}`", w[0]),
        )
        .hint(format!("give each {what}_output its own name"))),
        None => Ok(()),
    }
}

/// One line per keyed parameter: `node.param: frame: value interp, …`.
fn keyed_lines(g: &Graph) -> Vec<String> {
    g.nodes
        .iter()
        .flat_map(|n| {
            n.keys.iter().map(|(name, c)| {
                let keys: Vec<String> = c
                    .keys
                    .iter()
                    .map(|k| format!("{}: {} {}", k.frame, k.value.display(), k.interp.name()))
                    .collect();
                format!("{}.{name}: {}", n.id, keys.join(", "))
            })
        })
        .collect()
}

/// What applying `new` over a running `old` graph costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChangeCost {
    Nothing,
    /// Only live parameters changed: the running simulation continues.
    Live,
    /// Structure or a non-live parameter changed: the simulation restarts.
    Reset,
}

pub fn change_cost(old: &Graph, new: &Graph) -> ChangeCost {
    if old.nodes.len() != new.nodes.len() || old.links != new.links {
        return ChangeCost::Reset;
    }
    let mut cost = ChangeCost::Nothing;
    for (a, b) in old.nodes.iter().zip(&new.nodes) {
        if a.id != b.id || a.kind != b.kind || a.bypass != b.bypass {
            return ChangeCost::Reset;
        }
        if a.keys != b.keys {
            // a motion track's keys are part of the setup: they reset; a live curve is live
            let names = a.keys.iter().chain(&b.keys).map(|(n, _)| n);
            let live = names.map(|n| a.spec().param(n).is_some_and(|p| p.live));
            if live.clone().all(|l| l) {
                cost = ChangeCost::Live;
            } else {
                return ChangeCost::Reset;
            }
        }
        for ((name, va), (_, vb)) in a.params.iter().zip(&b.params) {
            if va != vb {
                if a.spec().param(name).is_some_and(|p| p.live) {
                    cost = ChangeCost::Live;
                } else {
                    return ChangeCost::Reset;
                }
            }
        }
    }
    cost
}
