//! Graph → fixed step schedule: which solvers run, with which parameters, how many
//! particle substeps per grid step (§3.4), and which outputs are written. The headless
//! runner and the GUI both execute the result with the same kernels.

use crate::graph::{ErrorKind, Graph, GraphError, Node, PortType};
use crate::nodes::{self, Cx, Output, Value};
use crate::render::RenderParams;
use crate::sim::SimulationSetup;
use crate::sim::channels::{CHANNELS, Channel, Export, Presence};
use crate::volume::{Clip, Storage};
use std::fmt::Write as _;

/// An image sequence to write each frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageOutput {
    /// Id of the image_output node.
    pub node: String,
    /// File stem: frames/<name>.<frame:04>.png (or .exr).
    pub name: String,
    pub format: ImageFormat,
    pub render: RenderParams,
    /// Add the fast particles' splat to the grid smoke (the merge node).
    pub include_particles: bool,
}

/// The file format of an image sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// 8-bit sRGB, tone-mapped, the backdrop in it.
    Png,
    /// Linear half float, premultiplied RGBA; the backdrop optional; passes optional.
    Exr { backdrop: bool, passes: bool },
}

impl ImageFormat {
    pub fn extension(self) -> &'static str {
        match self {
            ImageFormat::Png => "png",
            ImageFormat::Exr { .. } => "exr",
        }
    }
}

/// A volume sequence to write each frame.
#[derive(Debug, Clone, PartialEq)]
pub struct VolumeOutput {
    pub node: String,
    /// File stem: volumes/<name>.<frame:04>.vdb (or <name>_<channel>.<frame:04>.vol).
    pub name: String,
    pub format: VolumeFormat,
    /// Density-like grids in half precision (VDB).
    pub half: bool,
    /// Density-like voxels at or below this are inactive (VDB).
    pub clip: Clip,
    /// Compression and up axis (VDB).
    pub storage: Storage,
    /// Grid channels written beside the density (each as its own grid or file).
    pub channels: Vec<Channel>,
    pub velocity: bool,
    pub include_particles: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VolumeFormat {
    Vdb,
    Vol,
}

impl VolumeOutput {
    /// The output `--volumes FORMAT` adds when the graph has none of that format.
    pub fn shortcut(format: VolumeFormat) -> Self {
        Self {
            node: "--volumes".into(),
            name: "volume".into(),
            format,
            half: true,
            clip: Clip::Relative(1e-4),
            storage: Storage::default(),
            channels: CHANNELS
                .iter()
                .filter(|c| c.export != Export::No)
                .map(|c| c.channel)
                .collect(),
            velocity: true,
            include_particles: true,
        }
    }
}

/// A graph with keyed parameters, recompiled at each frame (`Executor::step`).
#[derive(Debug, Clone, PartialEq)]
pub struct Animation {
    pub graph: Graph,
    pub file: String,
    pub scale: f32,
}

/// The compiled graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Set where parameters are keyed: the graph to evaluate at each frame.
    pub animation: Option<std::sync::Arc<Animation>>,
    /// Ids of the bypassed nodes.
    pub bypassed: Vec<String>,
    /// Every keyed parameter with its keys, as `gasfx check` lists them.
    pub keyed: Vec<String>,
    pub name: String,
    pub setup: SimulationSetup,
    pub images: Vec<ImageOutput>,
    pub volumes: Vec<VolumeOutput>,
    pub stats_file: String,
    pub frames: (i64, i64),
    /// Node ids feeding each solver stage, for the printed schedule.
    pub emitters: Vec<String>,
    pub chain: Vec<String>,
}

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
    let (images, volumes, stats_file) = outputs(g, &mut cx, file)?;
    Ok(Schedule {
        animation: g.animated().then(|| {
            std::sync::Arc::new(Animation {
                graph: g.clone(),
                file: file.to_string(),
                scale,
            })
        }),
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
        stats_file,
        frames: g.frames,
        emitters: part.emitters,
        chain: part.chain,
    })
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

/// The graph's image, volume and stats outputs, their names checked.
fn outputs(
    g: &Graph,
    cx: &mut Cx,
    file: &str,
) -> Result<(Vec<ImageOutput>, Vec<VolumeOutput>, String), GraphError> {
    let mut images = Vec::new();
    let mut volumes = Vec::new();
    let mut stats_file = None;
    for n in g.nodes.iter().filter(|n| n.spec().outputs.is_empty()) {
        match cx.value(&n.id)? {
            Value::Output(Output::Image(i)) => images.push(i),
            Value::Output(Output::Volume(v)) => volumes.push(v),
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
    let mut names: Vec<&str> = images.iter().map(|i| i.name.as_str()).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        return Err(GraphError::new(
            ErrorKind::Structure,
            file,
            format!("two image outputs are both named `{}`", w[0]),
        )
        .hint("give each image_output its own name"));
    }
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
    Ok((images, volumes, stats_file))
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

impl Schedule {
    /// The schedule as `gasfx check` prints it.
    pub fn describe(&self) -> String {
        let s = &self.setup;
        let gp = &s.grid;
        let d = gp.dims;
        let mut o = String::new();
        let _ = writeln!(
            o,
            "schedule for `{}`: frames {}-{}",
            self.name, self.frames.0, self.frames.1
        );
        if !self.bypassed.is_empty() {
            let _ = writeln!(o, "bypassed: {}", self.bypassed.join(", "));
        }
        for k in &self.keyed {
            let _ = writeln!(o, "keyed {k}");
        }
        let _ = writeln!(
            o,
            "grid {}x{}x{} cells ({} total), dx {} m, domain {:?} m from {:?}, dt {:.5} s",
            d.nx,
            d.ny,
            d.nz,
            d.len(),
            gp.dx,
            gp.extent().to_array(),
            gp.origin.to_array(),
            gp.dt
        );
        let _ = writeln!(
            o,
            "per frame ({} grid step{} of {:.5} s):",
            s.grid_steps_per_frame,
            if s.grid_steps_per_frame == 1 { "" } else { "s" },
            gp.dt
        );
        let forces: Vec<&str> = s.forces.iter().map(|f| f.name()).collect();
        let _ = writeln!(
            o,
            "  1. grid sources: {} injection, {} divergence{}",
            s.sources.len(),
            s.divergence_sources.len(),
            if forces.is_empty() {
                String::new()
            } else {
                format!("; force fields: {}", forces.join(", "))
            }
        );
        self.describe_combustion(&mut o);
        self.describe_particles(&mut o);
        self.describe_grid_and_outputs(&mut o);
        o
    }

    fn describe_combustion(&self, o: &mut String) {
        if let Some(c) = &self.setup.grid.combustion {
            let _ = writeln!(
                o,
                "     combustion on the grid and the particles: fuel burns at >= {} K (rate {}/s) into heat {} K, smoke {}, soot {}, flame {} (lifetime {} s), expansion {} per fuel; channels {}",
                c.ignition,
                c.burn_rate,
                c.heat,
                c.smoke,
                c.soot,
                c.flame,
                c.flame_lifetime,
                c.expansion,
                CHANNELS
                    .iter()
                    .filter(|c| c.presence == Presence::Fire)
                    .map(|c| c.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }

    fn describe_particles(&self, o: &mut String) {
        let s = &self.setup;
        let gp = &s.grid;
        match &s.sph {
            Some(sp) => {
                let _ = writeln!(
                    o,
                    "  2. particle phase, K = {} substeps of {:.5} s (emitters: {}):",
                    s.substeps,
                    gp.dt / s.substeps as f32,
                    self.emitters.join(", ")
                );
                let _ = writeln!(
                    o,
                    "       [density & radius (r0 {} m) -> SPH forces (kp {}, viscosity {}){} -> leap-frog -> collide{}] x stable iterations -> emit (continuous in time){}",
                    sp.r0,
                    sp.kp,
                    sp.viscosity,
                    s.coupling
                        .drag
                        .map_or(String::new(), |d| format!(" + drag (kd {})", d.kd)),
                    if s.particle_obstacles.is_some() {
                        " (obstacles)"
                    } else {
                        " (domain only)"
                    },
                    s.coupling
                        .convert
                        .map_or(" (no conversion)".to_string(), |c| format!(
                            " -> convert below {} dx/dt (rt {} m, alpha {}, beta {})",
                            c.threshold, c.rt, c.alpha, c.beta
                        ))
                );
                let _ = writeln!(o, "  3. splat fast particles into the render density");
            }
            None => {
                let _ = writeln!(o, "  2. no particle phase (grid only)");
            }
        }
    }

    fn describe_grid_and_outputs(&self, o: &mut String) {
        let s = &self.setup;
        let gp = &s.grid;
        let _ = writeln!(
            o,
            "  4. grid step: reaction drag, buoyancy, vorticity -> advection ({:?}) -> temperature diffusion -> projection (MGPCG to {:e}) with effective pressure{}",
            gp.advection,
            gp.pressure.tolerance,
            if s.obstacles.is_some() {
                ", solids"
            } else {
                ""
            }
        );
        for v in &self.volumes {
            let _ = writeln!(
                o,
                "  5. merge -> volumes/{}.####.{} ({}density{}{})",
                v.name,
                if v.format == VolumeFormat::Vdb {
                    "vdb"
                } else {
                    "vol"
                },
                if v.half { "half, " } else { "" },
                v.channels
                    .iter()
                    .map(|c| format!(", {}", c.name()))
                    .collect::<String>(),
                if v.velocity { ", vel" } else { "" }
            );
        }
        for i in &self.images {
            let _ = writeln!(
                o,
                "  5. merge{} -> render {}x{} -> frames/{}.####.png",
                if i.include_particles {
                    " (grid + particles)"
                } else {
                    " (grid only)"
                },
                i.render.width,
                i.render.height,
                i.name
            );
        }
        let _ = writeln!(o, "  6. stats -> {}", self.stats_file);
    }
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
