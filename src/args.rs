//! The command line's arguments (clap derive): one struct per subcommand; the flags
//! `run` and `render` share are one `JobArgs`, flattened into both. Part of the `gasfx`
//! binary (`main.rs`), not of the library.

use anyhow::Result;
use clap::{Args, Parser, Subcommand, ValueEnum};
use gasfx::schedule::{Schedule, VolumeFormat};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "gasfx",
    version,
    about = "Node-graph FX for gas at low and high speeds (Gao et al. 2009)",
    after_help = "Exit status: 0 done; 2 bad input (graph file, arguments, a checkpoint of \
another graph): fix it, retrying cannot help; 3 the simulation failed (non-finite \
values): change the graph; 4 input/output failed (disk full, unwritable or unreadable \
folder): retrying may help; 1 anything else."
)]
pub struct Cli {
    /// Without a command: the GUI on a machine with a display, this help otherwise.
    #[command(subcommand)]
    pub cmd: Option<Cmd>,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Open the node editor with a live viewport (the artist's GUI).
    #[cfg(feature = "gui")]
    Gui(GuiArgs),
    /// Simulate a graph and write its frames and stats.
    Run(RunArgs),
    /// Render frames of an earlier run from its checkpoints, without simulating.
    Render(RenderArgs),
    /// Performance figures: the paper's scenes, hybrid vs grid, render, memory.
    Bench(BenchArgs),
    /// Job templates for render farms.
    Farm {
        #[command(subcommand)]
        cmd: FarmCmd,
    },
    /// Validate a graph and print its step schedule.
    Check(CheckArgs),
    /// Rewrite graph files in the current format (older versions are migrated), keeping
    /// their leading `//` comment lines.
    Upgrade(UpgradeArgs),
    /// List node kinds (or print the full reference as Markdown).
    Nodes {
        #[arg(long)]
        markdown: bool,
    },
}

#[derive(Subcommand)]
pub enum FarmCmd {
    /// Write an Open Job Description template: one resumable simulation task per wedge,
    /// then render tasks per frame chunk that depend on it.
    Openjd(OpenjdArgs),
}

#[cfg(feature = "gui")]
#[derive(Args)]
pub struct GuiArgs {
    /// Graph file to open (default: a new effect).
    pub graph: Option<PathBuf>,
    /// Start simulating at once.
    #[arg(long)]
    pub play: bool,
    /// Preview resolution: the grid's resolution times this.
    #[arg(long, default_value_t = 0.5)]
    pub scale: f32,
}

/// The flags `run` and `render` share, in the order their help lists them. The help
/// strings are `run`'s; `render` words them for itself (`RenderArgs`).
#[derive(Args)]
pub struct JobArgs {
    pub graph: PathBuf,
    /// Frames to write, e.g. 1-48 or 12 (default: the graph's `frames`).
    #[arg(long)]
    pub frames: Option<String>,
    /// Output folder (default: out/<graph name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a parameter: NODE.PARAM=VALUE (RON syntax, e.g. grid.vorticity=0.1).
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
    pub set: Vec<String>,
    /// Worker threads (default: all cores). Results are identical for any count.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Multiply the grid resolution, keeping the domain (proxy runs).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f32,
}

impl JobArgs {
    /// The graph compiled with the --set overrides followed by `extra` (a wedge's).
    pub fn schedule(&self, extra: &[String]) -> Result<Schedule> {
        let sets: Vec<String> = self.set.iter().chain(extra).cloned().collect();
        crate::load(&self.graph, &sets, self.scale)
    }

    /// --out, or out/<graph name>.
    pub fn out_dir(&self, graph_name: &str) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out").join(graph_name))
    }
}

/// The up axis of `run --volumes` files.
#[derive(Clone, Copy, ValueEnum)]
pub enum UpArg {
    Y,
    Z,
}

/// Volume formats `run --volumes` adds: vdb is OpenVDB, vol Mitsuba's grid volume.
#[derive(Clone, Copy, ValueEnum)]
pub enum Volumes {
    Vdb,
    Vol,
}

impl From<Volumes> for VolumeFormat {
    fn from(v: Volumes) -> Self {
        match v {
            Volumes::Vdb => VolumeFormat::Vdb,
            Volumes::Vol => VolumeFormat::Vol,
        }
    }
}

/// How a job reports its frames on stderr.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// A progress bar on a terminal; otherwise one line per frame.
    Text,
    /// One JSON object per frame (frame, of, sim_seconds, wall_seconds, particles,
    /// pressure_iterations), and {"error": …} on failure.
    Json,
    /// Open Job Description's `openjd_progress: <0-100>`, `openjd_status: <text>` and
    /// `openjd_fail: <text>` lines (on stdout), for farm logs.
    Openjd,
}

#[derive(Args)]
pub struct LogArgs {
    /// No progress bar and no per-frame lines (errors and the resume notice still show).
    #[arg(long)]
    pub quiet: bool,
    #[arg(long, value_enum, default_value_t = LogFormat::Text, value_name = "FORMAT")]
    pub log_format: LogFormat,
}

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub job: JobArgs,
    /// Skip image and volume outputs (stats are still written); with --volumes, the
    /// volumes of that format are still written (a farm's simulation-only pass).
    #[arg(long)]
    pub no_render: bool,
    /// Also write volumes per frame (volumes/volume.####.vdb or .vol), as if the graph
    /// had a volume_output node of that format.
    #[arg(long, value_name = "FORMAT")]
    pub volumes: Option<Volumes>,
    /// Up axis of the --volumes files: y (gasfx, Houdini, EmberGen) or z (Blender, where
    /// the volume then imports standing).
    #[arg(long, value_name = "AXIS", default_value = "y", requires = "volumes")]
    pub volume_up: UpArg,
    /// Also write a flipbook of the frames (flipbooks/flipbook.png with its motion
    /// vectors, emission and JSON sidecar, for game engines), as if the graph had a
    /// flipbook_output node with its defaults, when it has none.
    #[arg(long)]
    pub flipbook: bool,
    #[command(flatten)]
    pub log: LogArgs,
    /// Continue from the newest valid checkpoint in the output folder.
    #[arg(long, conflicts_with = "from_frame")]
    pub resume: bool,
    /// Re-simulate from the checkpoint of frame N.
    #[arg(long, value_name = "N")]
    pub from_frame: Option<i64>,
    /// Keep the checkpoint of every Nth frame besides the newest two (0: none).
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub keep_every: i64,
    /// Write no checkpoints (a crashed run then cannot resume).
    #[arg(long)]
    pub no_checkpoints: bool,
    /// Take over the output folder's lock (DIR/.gasfx.lock) although its owner, a run
    /// on another host, cannot be checked from here.
    #[arg(long)]
    pub break_lock: bool,
    /// Gigabytes the grid may hold: a sparse window that would grow past it stops the run
    /// with a clear error (exit status 3) after the last whole frame; a dense grid over
    /// it is refused up front. Default: what the machine has available.
    #[arg(long, value_name = "GB")]
    pub max_memory: Option<f64>,
    #[command(flatten)]
    pub wedges: WedgeArgs,
}

// render needs --frames (there is no graph default to fall back on: each frame needs its
// checkpoint), and its folder and overrides mean the simulation run's
#[derive(Args)]
#[command(
    mut_arg("frames", |a| a.required(true).help(
        "Frames to render, e.g. 1-48 (each needs its checkpoint: run with --keep-every 1)"
    )),
    mut_arg("out", |a| a.help("The folder of the simulation run (default: out/<graph name>)")),
    mut_arg("set", |a| a.help(
        "Override a parameter (render settings may differ from the simulation run; \
         solver settings may not)"
    )),
    mut_arg("threads", |a| a.help(None::<&str>)),
    mut_arg("scale", |a| a.help(None::<&str>)),
)]
pub struct RenderArgs {
    #[command(flatten)]
    pub job: JobArgs,
    /// Also write a flipbook of the frames (see `gasfx run --flipbook`).
    #[arg(long)]
    pub flipbook: bool,
    #[command(flatten)]
    pub log: LogArgs,
    #[command(flatten)]
    pub wedges: WedgeArgs,
}

#[derive(Args)]
pub struct BenchArgs {
    /// Folder holding the shipped graphs.
    #[arg(long, default_value = "graphs")]
    pub graphs: PathBuf,
    /// Frames per scene (medians over frames 6..N).
    #[arg(long, default_value_t = 20)]
    pub frames: usize,
    #[arg(long, default_value_t = 1.0)]
    pub scale: f32,
    /// Also run the scaling sweep.
    #[arg(long)]
    pub sweep: bool,
    /// Only the solver figures: pressure solve and grid step at 64³ and 128³ (the
    /// Taichi peer's cases), medians of this many runs.
    #[arg(long, value_name = "REPS")]
    pub solver: Option<usize>,
    /// Only the active-cell table (issue 18): per scene the share of the box a tiled
    /// sparse grid would simulate, and its per-frame figures written to this CSV file.
    #[arg(long, value_name = "CSV")]
    pub activity: Option<PathBuf>,
    /// Only the sparse-grid table (issue 18): the dense 128³ Jet against the sparse Jet
    /// in boxes of 128³, 192³ and 256³, per-frame cells and seconds written to this CSV.
    #[arg(long, value_name = "CSV")]
    pub sparse: Option<PathBuf>,
    /// Only the paper-fidelity table (issue 27): the Jet's spread at frames 25 and 40,
    /// the Jet's, Missile's and Rocket's particle counts over the last third of
    /// `--frames` (give 90 for frames 61-90), the exhausts' spread along their axes and
    /// the Arch's conversion, beside the paper's figures. `--scale` below 1 runs a proxy
    /// that keeps the speeds and substeps of full resolution.
    #[arg(long)]
    pub fidelity: bool,
    /// Only what a moving solid costs (issue 29): `rocket_body` rising against it held
    /// still, alternated this many times (give `--frames 40` for frames 21-40).
    #[arg(long, value_name = "RUNS")]
    pub moving: Option<usize>,
    /// Only what a final frame costs to render (issue 26): the Jet's last frame at
    /// 1920×1080 with 4 samples, rendered this many times in-process (wall and CPU
    /// seconds; give `--frames 40` for the README's frame 40)
    #[arg(long, value_name = "RUNS")]
    pub render: Option<usize>,
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(Args)]
pub struct OpenjdArgs {
    pub graph: PathBuf,
    /// Frames to simulate and render, e.g. 1-100.
    #[arg(long)]
    pub frames: String,
    /// Frames per render task.
    #[arg(long, default_value_t = 10)]
    pub chunk: i64,
    /// Output folder on the farm (default: out/<graph name>, made absolute).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
    pub set: Vec<String>,
    #[arg(long = "wedge", value_name = "NODE.PARAM=V1,V2,...")]
    pub wedge: Vec<String>,
    #[arg(long, default_value_t = 1.0)]
    pub scale: f32,
    /// The gasfx command on the workers (default: this executable).
    #[arg(long)]
    pub gasfx: Option<String>,
    /// Where to write the template.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

#[derive(Args)]
pub struct UpgradeArgs {
    /// Graph files to rewrite in place.
    #[arg(required = true)]
    pub graphs: Vec<PathBuf>,
    /// Change nothing: exit 2 (bad input) if any file is not in the current format.
    #[arg(long)]
    pub check: bool,
}

#[derive(Args)]
pub struct CheckArgs {
    pub graph: PathBuf,
    #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
    pub set: Vec<String>,
    #[arg(long, default_value_t = 1.0)]
    pub scale: f32,
}

/// Parameter wedges: one simulation per combination, each in its own subfolder.
#[derive(clap::Args, Clone, Default)]
pub struct WedgeArgs {
    /// NODE.PARAM=v1,v2,... (repeatable; the product of the lists is run). Each
    /// combination goes to OUT/<param-value__...>/, listed in OUT/wedges.json.
    #[arg(long = "wedge", value_name = "NODE.PARAM=V1,V2,...")]
    pub wedge: Vec<String>,
    /// Only the combination with this index (0-based, first wedge varies slowest), for
    /// one farm task per wedge.
    #[arg(long, value_name = "N", requires = "wedge")]
    pub wedge_index: Option<usize>,
}
