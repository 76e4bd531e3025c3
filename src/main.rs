//! The `gasfx` command line: run a graph headless, check it, list the nodes.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use gasfx::compile::{self, Schedule, VolumeFormat};
use gasfx::graph::{self, Graph, document};
use gasfx::runtime::{self, Executor, Job};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "gasfx",
    version,
    about = "Node-graph FX for gas at low and high speeds (Gao et al. 2009)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Simulate a graph and write its frames and stats.
    Run {
        graph: PathBuf,
        /// Frames to write, e.g. 1-48 or 12 (default: the graph's `frames`).
        #[arg(long)]
        frames: Option<String>,
        /// Output folder (default: out/<graph name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a parameter: NODE.PARAM=VALUE (RON syntax, e.g. grid.vorticity=0.1).
        #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
        set: Vec<String>,
        /// Worker threads (default: all cores). Results are identical for any count.
        #[arg(long)]
        threads: Option<usize>,
        /// Multiply the grid resolution, keeping the domain (proxy runs).
        #[arg(long, default_value_t = 1.0)]
        scale: f32,
        /// Skip image and volume outputs (stats are still written).
        #[arg(long)]
        no_render: bool,
        /// Also write volumes per frame (volumes/volume.####.vdb or .vol), as if the graph
        /// had a volume_output node of that format.
        #[arg(long, value_name = "vdb|vol")]
        volumes: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Continue from the newest valid checkpoint in the output folder.
        #[arg(long, conflicts_with = "from_frame")]
        resume: bool,
        /// Re-simulate from the checkpoint of frame N.
        #[arg(long, value_name = "N")]
        from_frame: Option<i64>,
        /// Keep the checkpoint of every Nth frame besides the newest two (0: none).
        #[arg(long, default_value_t = 10, value_name = "N")]
        keep_every: i64,
        /// Write no checkpoints (a crashed run then cannot resume).
        #[arg(long)]
        no_checkpoints: bool,
    },
    /// Render frames of an earlier run from its checkpoints, without simulating.
    Render {
        graph: PathBuf,
        /// Frames to render, e.g. 1-48 (each needs its checkpoint: run with --keep-every 1).
        #[arg(long)]
        frames: String,
        /// The folder of the simulation run (default: out/<graph name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a parameter (render settings may differ from the simulation run;
        /// solver settings may not).
        #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long, default_value_t = 1.0)]
        scale: f32,
        #[arg(long)]
        quiet: bool,
    },
    /// Validate a graph and print its step schedule.
    Check {
        graph: PathBuf,
        #[arg(long = "set", value_name = "NODE.PARAM=VALUE")]
        set: Vec<String>,
        #[arg(long, default_value_t = 1.0)]
        scale: f32,
    },
    /// List node kinds (or print the full reference as Markdown).
    Nodes {
        #[arg(long)]
        markdown: bool,
    },
}

fn parse_frames(s: &str) -> Result<(i64, i64)> {
    let bad =
        || format!("--frames `{s}`: write a frame number or a range like 1-48 (frames start at 1)");
    let (a, b) = match s.split_once('-') {
        Some((a, b)) => (a.trim().parse::<i64>().ok(), b.trim().parse::<i64>().ok()),
        None => {
            let v = s.trim().parse::<i64>().ok();
            (v, v)
        }
    };
    match (a, b) {
        (Some(a), Some(b)) if a >= 1 && b >= a => Ok((a, b)),
        _ => bail!(bad()),
    }
}

fn apply_sets(g: &mut Graph, sets: &[String]) -> Result<()> {
    for s in sets {
        let (lhs, value) = s
            .split_once('=')
            .with_context(|| format!("--set `{s}`: write NODE.PARAM=VALUE"))?;
        let (node, param) = lhs
            .split_once('.')
            .with_context(|| format!("--set `{s}`: write NODE.PARAM=VALUE"))?;
        let ids: Vec<String> = g.nodes.iter().map(|n| n.id.clone()).collect();
        let n = g.node_mut(node).with_context(|| {
            format!("--set `{s}`: no node `{node}` (nodes: {})", ids.join(", "))
        })?;
        let spec = n.spec().param(param).with_context(|| {
            let names: Vec<&str> = n.spec().params.iter().map(|p| p.name).collect();
            format!(
                "--set `{s}`: node `{node}` ({}) has no parameter `{param}` (parameters: {})",
                n.kind,
                names.join(", ")
            )
        })?;
        let v =
            document::parse_value(spec, value).map_err(|e| anyhow::anyhow!("--set `{s}`: {e}"))?;
        n.set(param, v)
            .map_err(|e| anyhow::anyhow!("--set `{s}`: {e}"))?;
    }
    Ok(())
}

fn load(path: &Path, sets: &[String], scale: f32) -> Result<Schedule> {
    if !(scale.is_finite() && scale > 0.0 && scale <= 8.0) {
        bail!("--scale {scale}: give a factor in (0, 8], e.g. 0.25 for a quarter-resolution proxy");
    }
    let mut g = graph::load_file(path)?;
    apply_sets(&mut g, sets)?;
    let file = path.display().to_string();
    Ok(compile::compile(&g, &file, scale)?)
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Nodes { markdown } => {
            print!(
                "{}",
                if markdown {
                    graph::spec::markdown()
                } else {
                    graph::spec::listing()
                }
            );
        }
        Cmd::Render {
            graph,
            frames,
            out,
            set,
            threads,
            scale,
            quiet,
        } => {
            let schedule = load(&graph, &set, scale)?;
            let frames = parse_frames(&frames)?;
            let out = out.unwrap_or_else(|| PathBuf::from("out").join(&schedule.name));
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.unwrap_or(0))
                .build()
                .context("cannot start worker threads")?;
            let mut exec = Executor::new(schedule);
            pool.install(|| {
                runtime::render_from_cache(&mut exec, &out, frames, |f| {
                    if !quiet {
                        eprintln!("gasfx: rendered frame {f}");
                    }
                })
            })?;
        }
        Cmd::Check { graph, set, scale } => {
            let s = load(&graph, &set, scale)?;
            print!("{}", s.describe());
        }
        Cmd::Run {
            graph,
            frames,
            out,
            set,
            threads,
            scale,
            no_render,
            volumes,
            quiet,
            resume,
            from_frame,
            keep_every,
            no_checkpoints,
        } => {
            let mut schedule = load(&graph, &set, scale)?;
            let frames = match frames {
                Some(f) => parse_frames(&f)?,
                None => schedule.frames,
            };
            if let Some(v) = volumes {
                let format = match v.as_str() {
                    "vdb" => VolumeFormat::Vdb,
                    "vol" => VolumeFormat::Vol,
                    other => {
                        bail!("--volumes {other}: give vdb (OpenVDB) or vol (Mitsuba grid volume)")
                    }
                };
                if !schedule.volumes.iter().any(|o| o.format == format) {
                    schedule
                        .volumes
                        .push(compile::VolumeOutput::shortcut(format));
                }
            }
            if keep_every < 0 {
                bail!(
                    "--keep-every {keep_every}: give 0 (keep only the newest two) or a positive frame interval"
                );
            }
            let resume = match (resume, from_frame) {
                (_, Some(n)) => runtime::Resume::FromFrame(n),
                (true, None) => runtime::Resume::Latest,
                (false, None) => runtime::Resume::Fresh,
            };
            let checkpoints = (!no_checkpoints).then_some(gasfx::checkpoint::Retention {
                keep_last: 2,
                keep_every,
            });
            let out = out.unwrap_or_else(|| PathBuf::from("out").join(&schedule.name));
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.unwrap_or(0))
                .build()
                .context("cannot start worker threads")?;
            let bar = ProgressBar::new(frames.1 as u64);
            if quiet || !std::io::stderr().is_terminal() {
                bar.set_draw_target(ProgressDrawTarget::hidden());
            } else {
                bar.set_style(
                    ProgressStyle::with_template("{bar:30} frame {pos}/{len} {msg} ETA {eta}")
                        .expect("valid template"),
                );
            }
            let frame_time =
                schedule.setup.grid.dt as f64 * schedule.setup.grid_steps_per_frame as f64;
            let job = Job {
                out_dir: out.clone(),
                frames,
                render: !no_render,
                checkpoints,
                resume,
            };
            let mut exec = Executor::new(schedule);
            let started = std::time::Instant::now();
            let summary = pool.install(|| {
                runtime::run_job(&mut exec, &job, |p| {
                    bar.set_position(p.frame as u64);
                    let spf = p.report.sph_seconds + p.report.grid_seconds + p.render_seconds;
                    bar.set_message(format!(
                        "sim {:.2} s, {:.2} s/frame, {} particles",
                        p.frame as f64 * frame_time,
                        spf,
                        p.report.particles
                    ));
                })
            })?;
            bar.finish_and_clear();
            for s in &summary.skipped {
                eprintln!("gasfx: warning: skipped {s}");
            }
            if !quiet {
                if let Some(f) = summary.resumed_from {
                    eprintln!("gasfx: resumed after frame {f}");
                }
                eprintln!(
                    "gasfx: wrote frames {}-{} to {} in {:.1} s",
                    frames.0,
                    frames.1,
                    out.display(),
                    started.elapsed().as_secs_f64()
                );
            }
        }
    }
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("gasfx: error: {e:#}");
        std::process::exit(1);
    }
}
