//! The `gasfx` command line: run a graph headless, check it, list the nodes.
//!
//! One function per subcommand, each taking that subcommand's argument struct (`args.rs`;
//! the flags `run` and `render` share are one `JobArgs`, flattened into both).

use anyhow::{Context, Result, bail};
use clap::Parser;
use gasfx::compile;
use gasfx::graph::{self, Graph};
use gasfx::runtime::{self, Executor, Job};
use gasfx::schedule::{FlipbookOutput, Schedule, VolumeFormat, VolumeOutput};
use gasfx::wedge;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

mod args;
use args::*;

#[global_allocator]
static ALLOC: gasfx::hugepages::HugePages = gasfx::hugepages::HugePages;

/// Output folders and extra --set overrides for each wedge combination to run.
fn wedge_targets(w: &WedgeArgs, out: &Path) -> Result<Vec<(PathBuf, Vec<String>)>> {
    if w.wedge.is_empty() {
        return Ok(vec![(out.to_path_buf(), Vec::new())]);
    }
    let wedges = w
        .wedge
        .iter()
        .map(|s| wedge::parse(s))
        .collect::<Result<Vec<_>, _>>()?;
    let all = wedge::combinations(&wedges);
    let listing: Vec<serde_json::Value> = all
        .iter()
        .enumerate()
        .map(|(i, c)| serde_json::json!({"index": i, "folder": c.name, "set": c.sets}))
        .collect();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    gasfx::export::atomic_write(
        &out.join("wedges.json"),
        serde_json::to_string_pretty(&listing)?.as_bytes(),
    )?;
    let chosen: Vec<&wedge::Combination> = match w.wedge_index {
        Some(i) => vec![all.get(i).with_context(|| {
            format!(
                "--wedge-index {i}: there are {} combinations (0-{})",
                all.len(),
                all.len() - 1
            )
        })?],
        None => all.iter().collect(),
    };
    Ok(chosen
        .into_iter()
        .map(|c| (out.join(&c.name), c.sets.clone()))
        .collect())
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
        graph::apply_override(g, s).map_err(anyhow::Error::msg)?;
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

fn has_display() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()))
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .context("cannot start worker threads")
}

fn dispatch(cli: Cli) -> Result<()> {
    let Some(cmd) = cli.cmd else {
        return no_command();
    };
    match cmd {
        #[cfg(feature = "gui")]
        Cmd::Gui(a) => gui(a),
        Cmd::Run(a) => run(a),
        Cmd::Render(a) => render(a),
        Cmd::Bench(a) => bench(a),
        Cmd::Farm {
            cmd: FarmCmd::Openjd(a),
        } => openjd(a),
        Cmd::Check(a) => check(a),
        Cmd::Upgrade(a) => upgrade(a),
        Cmd::Nodes { markdown } => {
            nodes(markdown);
            Ok(())
        }
    }
}

/// Bare `gasfx`: the GUI where there is a display, the help (exit status 2) otherwise.
fn no_command() -> Result<()> {
    #[cfg(feature = "gui")]
    if has_display() {
        return gasfx::gui::run(gasfx::gui::Options {
            scale: 0.5,
            ..Default::default()
        })
        .map_err(anyhow::Error::msg);
    }
    use clap::CommandFactory;
    Cli::command().print_help()?;
    if !has_display() {
        eprintln!("\n(no display: `gasfx` alone opens the GUI where there is one)");
    }
    std::process::exit(2);
}

#[cfg(feature = "gui")]
fn gui(a: GuiArgs) -> Result<()> {
    let GuiArgs { graph, play, scale } = a;
    if !(scale > 0.0 && scale <= 4.0) {
        bail!("--scale {scale}: give a preview scale in (0, 4], e.g. 0.5");
    }
    if !has_display() {
        bail!(
            "no display (DISPLAY / WAYLAND_DISPLAY unset): the GUI needs one; use `gasfx run` headless"
        );
    }
    gasfx::gui::run(gasfx::gui::Options {
        graph: graph.clone(),
        play,
        scale,
    })
    .map_err(anyhow::Error::msg)
    .with_context(|| match &graph {
        Some(g) => format!("gasfx gui {}", g.display()),
        None => "gasfx gui".into(),
    })
}

fn nodes(markdown: bool) {
    print!(
        "{}",
        if markdown {
            graph::spec::markdown()
        } else {
            graph::spec::listing()
        }
    );
}

/// `--flipbook`: the graph's flipbooks, or where it has none one of `frames` with the
/// look of its first image output (the render node's defaults without one).
fn add_flipbook(s: &mut Schedule, frames: (i64, i64)) {
    if s.flipbooks.is_empty() {
        let (look, particles) = s.images.first().map_or_else(
            || (gasfx::nodes::render::defaults(), true),
            |i| (i.render.clone(), i.include_particles),
        );
        s.flipbooks
            .push(FlipbookOutput::shortcut(look, particles, frames));
    }
}

fn report_flipbooks(written: &[gasfx::flipbook::Written]) {
    for w in written {
        let names: Vec<String> = w.files.iter().map(|f| f.display().to_string()).collect();
        eprintln!(
            "gasfx: wrote flipbook {} ({} tiles in {:.1} s)",
            names.join(", "),
            w.tiles,
            w.seconds
        );
    }
}

fn render(a: RenderArgs) -> Result<()> {
    let RenderArgs {
        job,
        flipbook,
        log,
        wedges,
    } = a;
    let frames = parse_frames(job.frames.as_deref().expect("clap requires --frames"))?;
    let out = job.out_dir(&job.schedule(&[])?.name);
    let pool = thread_pool(job.threads)?;
    for (dir, extra) in wedge_targets(&wedges, &out)? {
        let mut schedule = job.schedule(&extra)?;
        if flipbook {
            add_flipbook(&mut schedule, frames);
            // a run without a flipbook kept no velocity in its render caches: the
            // flipbook is written without motion vectors rather than refused
            let cached = gasfx::render_cache::fields_on_disk(&dir, frames.0);
            for f in schedule
                .flipbooks
                .iter_mut()
                .filter(|f| f.node == "--flipbook")
            {
                if f.motion && cached.as_ref().is_some_and(|c| !c.iter().any(|n| n == "u")) {
                    f.motion = false;
                    eprintln!(
                        "gasfx: warning: the run's render caches hold no velocity, so --flipbook writes no motion vectors; for them, run with --flipbook (or a flipbook_output node)"
                    );
                }
            }
        }
        let mut exec = Executor::new(schedule);
        let (written, unfinished) = pool.install(|| {
            runtime::render_from_cache(&mut exec, &dir, frames, |f| {
                if log.quiet {
                    return;
                }
                match log.log_format {
                    LogFormat::Text => eprintln!("gasfx: rendered {} frame {f}", dir.display()),
                    LogFormat::Json => eprintln!(
                        "{}",
                        serde_json::json!({"rendered": f, "of": frames.1, "dir": dir})
                    ),
                    LogFormat::Openjd => {
                        println!("openjd_progress: {:.0}", percent_done(f, frames));
                        println!(
                            "openjd_status: rendered frame {f} of {}-{}",
                            frames.0, frames.1
                        );
                    }
                }
            })
        })?;
        for s in unfinished {
            eprintln!("gasfx: warning: skipped {s}");
        }
        if !log.quiet {
            report_flipbooks(&written);
        }
    }
    Ok(())
}

fn openjd(a: OpenjdArgs) -> Result<()> {
    let OpenjdArgs {
        graph,
        frames,
        chunk,
        out,
        set,
        wedge,
        scale,
        gasfx,
        output,
    } = a;
    let frames = parse_frames(&frames)?;
    if chunk < 1 {
        bail!("--chunk {chunk}: give at least 1 frame per render task");
    }
    let schedule = load(&graph, &set, scale)?;
    let wedges = wedge
        .iter()
        .map(|s| wedge::parse(s))
        .collect::<Result<Vec<_>, _>>()?;
    let combos = wedge::combinations(&wedges);
    // every combination must compile here, not fail on the farm
    for c in &combos {
        let sets: Vec<String> = set.iter().cloned().chain(c.sets.iter().cloned()).collect();
        load(&graph, &sets, scale).with_context(|| format!("wedge {}", c.name))?;
    }
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let out = abs(&out.unwrap_or_else(|| PathBuf::from("out").join(&schedule.name)));
    let graph_abs = abs(&graph);
    let exe = match gasfx {
        Some(g) => g,
        None => std::env::current_exe()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|_| "gasfx".into()),
    };
    let template_dir = abs(output
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new(".")));
    let graph_rel = gasfx::farm::relative_to(&graph_abs, &template_dir);
    let out_rel = gasfx::farm::relative_to(&out, &template_dir);
    let job = gasfx::farm::FarmJob {
        graph_name: &schedule.name,
        graph: &graph_rel,
        out: &out_rel,
        gasfx: &exe,
        frames,
        chunk,
        scale,
        sets: &set,
        wedges: &wedge,
        wedge_count: combos.len(),
    };
    let text = serde_json::to_string_pretty(&gasfx::farm::openjd_template(&job))? + "\n";
    gasfx::export::atomic_write(&output, text.as_bytes())
        .with_context(|| format!("cannot write {}", output.display()))?;
    eprintln!(
        "gasfx: wrote {} ({} simulation task(s), {} render task(s))",
        output.display(),
        combos.len(),
        combos.len() * gasfx::farm::chunks(frames, chunk).len()
    );
    Ok(())
}

fn bench(a: BenchArgs) -> Result<()> {
    let BenchArgs {
        graphs,
        frames,
        scale,
        sweep,
        solver,
        activity,
        sparse,
        fidelity,
        moving,
        render,
        threads,
    } = a;
    if solver == Some(0) {
        bail!("--solver needs at least 1 run");
    }
    if frames == 0 || !(scale > 0.0 && scale <= 8.0) {
        bail!("--frames must be at least 1 and --scale in (0, 8]");
    }
    let pool = thread_pool(threads)?;
    if fidelity {
        let o = gasfx::fidelity::FidelityOptions {
            graphs_dir: &graphs,
            scale,
            frames,
        };
        let f = pool.install(|| gasfx::fidelity::measure(&o))?;
        print!("{}", f.table());
        return Ok(());
    }
    let opts = gasfx::bench::BenchOptions {
        graphs_dir: &graphs,
        frames,
        scale,
        sweep,
    };
    if let Some(runs) = moving {
        print!("{}", pool.install(|| gasfx::bench::moving(&opts, runs))?);
        return Ok(());
    }
    if let Some(runs) = render {
        print!(
            "{}",
            pool.install(|| gasfx::bench::render_figures(&opts, runs))?
        );
        return Ok(());
    }
    match (solver, activity, sparse) {
        (Some(reps), _, _) => print!("{}", pool.install(|| gasfx::bench::solver_figures(reps))),
        (None, Some(csv), _) => print!(
            "{}",
            pool.install(|| gasfx::bench::activity(&opts, Some(&csv)))?
        ),
        (None, None, Some(csv)) => print!(
            "{}",
            pool.install(|| gasfx::bench::sparse(&opts, Some(&csv)))?
        ),
        (None, None, None) => print!("{}", pool.install(|| gasfx::bench::run(&opts))?),
    }
    Ok(())
}

fn upgrade(a: UpgradeArgs) -> Result<()> {
    let mut stale = Vec::new();
    for path in &a.graphs {
        let g = graph::load_file(path)?;
        let src = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let header: String = src
            .lines()
            .take_while(|l| l.trim_start().starts_with("//"))
            .map(|l| format!("{l}\n"))
            .collect();
        let text = header + &g.to_ron();
        if text == src {
            continue;
        }
        if a.check {
            stale.push(path.display().to_string());
        } else {
            gasfx::export::atomic_write(path, text.as_bytes())
                .with_context(|| format!("cannot write {}", path.display()))?;
            eprintln!(
                "gasfx: {} rewritten in format {}",
                path.display(),
                graph::FORMAT_VERSION
            );
        }
    }
    if !stale.is_empty() {
        bail!(
            "not in the current format (run `gasfx upgrade` on them): {}",
            stale.join(", ")
        );
    }
    Ok(())
}

fn check(a: CheckArgs) -> Result<()> {
    let s = load(&a.graph, &a.set, a.scale)?;
    print!("{}", s.describe());
    Ok(())
}

fn run(a: RunArgs) -> Result<()> {
    let RunArgs {
        job,
        no_render,
        volumes,
        volume_up,
        flipbook,
        log,
        resume,
        from_frame,
        keep_every,
        no_checkpoints,
        break_lock,
        max_memory,
        wedges,
    } = a;
    let max_memory = match max_memory {
        Some(gb) if !(gb.is_finite() && gb >= 0.001) => {
            bail!("--max-memory {gb}: give a number of gigabytes of at least 0.001, e.g. 16")
        }
        Some(gb) => Some((gb * 1e9) as u64),
        None => None,
    };
    let schedule = job.schedule(&[])?;
    refuse_if_too_big(&schedule, job.scale, max_memory)?;
    let frames = match &job.frames {
        Some(f) => parse_frames(f)?,
        None => schedule.frames,
    };
    let volumes = volumes.map(VolumeFormat::from);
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
    let out = job.out_dir(&schedule.name);
    let pool = thread_pool(job.threads)?;
    let signal = stop_on_signals()?;
    for (dir, extra) in wedge_targets(&wedges, &out)? {
        let mut schedule = job.schedule(&extra)?;
        if let Some(format) = volumes
            && !schedule.volumes.iter().any(|o| o.format == format)
        {
            let mut v = VolumeOutput::shortcut(format);
            v.storage.up = match volume_up {
                UpArg::Y => gasfx::volume::UpAxis::Y,
                UpArg::Z => gasfx::volume::UpAxis::Z,
            };
            schedule.volumes.push(v);
        }
        if flipbook {
            add_flipbook(&mut schedule, frames);
        }
        if no_render {
            schedule.images.clear();
            schedule.flipbooks.clear();
            schedule
                .volumes
                .retain(|o| volumes.is_some_and(|f| o.format == f));
        }
        let job = Job {
            out_dir: dir,
            frames,
            render: !no_render || volumes.is_some(),
            checkpoints,
            resume,
            break_lock,
        };
        if let Some(frame) = run_one(schedule, &job, max_memory, &pool, &log, &signal)? {
            let sig = signal.load(Ordering::SeqCst);
            eprintln!(
                "gasfx: stopped by signal {sig} after writing frame {frame} and its checkpoint; continue with --resume"
            );
            if log.log_format == LogFormat::Openjd {
                println!("openjd_status: stopped after frame {frame} (signal {sig})");
            }
            std::process::exit(128 + sig as i32);
        }
    }
    Ok(())
}

/// Refuses a grid that cannot fit in the memory this machine has available, up front,
/// instead of starting and running the machine out of memory.
fn refuse_if_too_big(s: &Schedule, scale: f32, max_memory: Option<u64>) -> Result<()> {
    let Some(short) = gasfx::sim::memory::dense(&s.setup, max_memory) else {
        return Ok(());
    };
    let d = s.setup.grid.dims;
    let fits = scale as f64 * (0.9 * short.limit as f64 / short.need as f64).cbrt();
    let size = gasfx::sim::error::size;
    bail!(
        "the {}x{}x{} grid needs about {} and {} {}: lower grid.resolution, make the \
         grid sparse (grid.sparse), or preview with --scale {:.2}",
        d.nx,
        d.ny,
        d.nz,
        size(short.need),
        short.limit_from,
        size(short.limit),
        fits
    );
}

/// SIGTERM and SIGINT set the returned number (the signal's) and the job stops after the
/// frame it is on, with that frame and its checkpoint written; a second signal ends the
/// process at once, as the first would have without this.
fn stop_on_signals() -> Result<Arc<AtomicUsize>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let got = Arc::new(AtomicUsize::new(0));
    for sig in [SIGTERM, SIGINT] {
        let armed = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&armed))?;
        signal_hook::flag::register(sig, armed)?;
        signal_hook::flag::register_usize(sig, Arc::clone(&got), sig as usize)?;
    }
    Ok(got)
}

/// One simulation job, reporting as `log` asks: a progress bar on a terminal, else one
/// line per frame (text, JSON or OpenJD's progress lines). Returns the frame after which
/// a signal stopped it, if one did.
fn run_one(
    schedule: Schedule,
    job: &Job,
    max_memory: Option<u64>,
    pool: &rayon::ThreadPool,
    log: &LogArgs,
    signal: &AtomicUsize,
) -> Result<Option<i64>> {
    let bar_shown =
        !log.quiet && log.log_format == LogFormat::Text && std::io::stderr().is_terminal();
    let bar = ProgressBar::new(job.frames.1 as u64);
    if bar_shown {
        bar.set_style(
            ProgressStyle::with_template("{bar:30} frame {pos}/{len} {msg} ETA {eta}")
                .expect("valid template"),
        );
    } else {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    let frame_time = schedule.setup.grid.dt as f64 * schedule.setup.grid_steps_per_frame as f64;
    let mut exec = Executor::new(schedule);
    exec.sim.set_memory_limit(max_memory);
    let started = std::time::Instant::now();
    let (first, last) = job.frames;
    let report_frame = |p: &runtime::Progress| {
        // warnings reach every log format, even a quiet one: a farm log must show them
        for w in p.report.warnings() {
            bar.suspend(|| match log.log_format {
                LogFormat::Json => {
                    eprintln!("{}", serde_json::json!({ "frame": p.frame, "warning": w }))
                }
                _ => eprintln!("gasfx: warning: frame {}: {w}", p.frame),
            });
        }
        let spf = p.report.sph_seconds + p.report.grid_seconds + p.render_seconds;
        let sim = p.frame as f64 * frame_time;
        if bar_shown {
            bar.set_position(p.frame as u64);
            bar.set_message(format!(
                "sim {sim:.2} s, {spf:.2} s/frame, {} particles",
                p.report.particles
            ));
            return;
        }
        if log.quiet {
            return;
        }
        match log.log_format {
            LogFormat::Text => eprintln!(
                "gasfx: frame {}/{last}: simulated {sim:.3} s, {spf:.2} s wall, {} particles, {} pressure iterations",
                p.frame, p.report.particles, p.report.pressure_iterations
            ),
            LogFormat::Json => eprintln!(
                "{}",
                serde_json::json!({
                    "frame": p.frame,
                    "of": last,
                    "sim_seconds": sim,
                    "wall_seconds": spf,
                    "particles": p.report.particles,
                    "pressure_iterations": p.report.pressure_iterations,
                })
            ),
            LogFormat::Openjd => {
                println!("openjd_progress: {:.0}", percent_done(p.frame, job.frames));
                println!(
                    "openjd_status: frame {} of {first}-{last}, {} particles",
                    p.frame, p.report.particles
                );
            }
        }
    };
    let summary = pool.install(|| {
        runtime::run_job(&mut exec, job, |p| {
            report_frame(&p);
            if signal.load(Ordering::SeqCst) != 0 {
                std::ops::ControlFlow::Break(())
            } else {
                std::ops::ControlFlow::Continue(())
            }
        })
    })?;
    bar.finish_and_clear();
    for s in &summary.skipped {
        eprintln!("gasfx: warning: skipped {s}");
    }
    if !log.quiet {
        report_flipbooks(&summary.flipbooks);
    }
    // a resumed run always says so: a farm log must show where the frames came from
    if let Some(f) = summary.resumed_from {
        eprintln!("gasfx: resumed after frame {f}");
    }
    if summary.stopped_after.is_none() && !log.quiet {
        eprintln!(
            "gasfx: wrote frames {first}-{last} to {} in {:.1} s",
            job.out_dir.display(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(summary.stopped_after)
}

/// How far through `frames` (inclusive) a job is once `frame` is done, in percent.
fn percent_done(frame: i64, (first, last): (i64, i64)) -> f64 {
    let done = (frame - first + 1).max(0) as f64;
    100.0 * done / (last - first + 1).max(1) as f64
}

/// Exit status 2: bad input (retrying cannot help).
const EXIT_BAD_INPUT: i32 = 2;
/// Exit status 3: the simulation failed.
const EXIT_SIMULATION: i32 = 3;
/// Exit status 4: reading or writing files failed (retrying may help).
const EXIT_IO: i32 = 4;

/// The exit status of an error, from the first cause that says what kind it is.
fn exit_code(e: &anyhow::Error) -> i32 {
    use gasfx::checkpoint::CheckpointError;
    use runtime::JobError;
    for cause in e.chain() {
        if let Some(g) = cause.downcast_ref::<graph::GraphError>() {
            // an unreadable graph file may be a share that is back on the next try
            return if g.kind == graph::ErrorKind::Io {
                EXIT_IO
            } else {
                EXIT_BAD_INPUT
            };
        }
        if let Some(j) = cause.downcast_ref::<JobError>() {
            return match j {
                JobError::Sim { .. } => EXIT_SIMULATION,
                JobError::Output { .. } => EXIT_IO,
                JobError::NoCheckpoint { .. } | JobError::NotAFolder(_) => EXIT_BAD_INPUT,
                // the other run ends: a retry then succeeds
                JobError::Locked { .. } => EXIT_IO,
                JobError::Checkpoint(c) => match c {
                    CheckpointError::Io(..) => EXIT_IO,
                    CheckpointError::Invalid { .. } | CheckpointError::Mismatch { .. } => {
                        EXIT_BAD_INPUT
                    }
                },
            };
        }
        if let Some(c) = cause.downcast_ref::<CheckpointError>() {
            return match c {
                CheckpointError::Io(..) => EXIT_IO,
                _ => EXIT_BAD_INPUT,
            };
        }
        if cause.is::<gasfx::sim::SimError>() {
            return EXIT_SIMULATION;
        }
        if cause.is::<std::io::Error>() {
            return EXIT_IO;
        }
    }
    // what is left are the argument checks of this file (`bail!`)
    EXIT_BAD_INPUT
}

fn main() {
    gasfx::hugepages::map_large_blocks();
    let cli = Cli::parse();
    let openjd = matches!(
        &cli.cmd,
        Some(Cmd::Run(RunArgs {
            log: LogArgs {
                log_format: LogFormat::Openjd,
                ..
            },
            ..
        })) | Some(Cmd::Render(RenderArgs {
            log: LogArgs {
                log_format: LogFormat::Openjd,
                ..
            },
            ..
        }))
    );
    if let Err(e) = dispatch(cli) {
        eprintln!("gasfx: error: {e:#}");
        if openjd {
            println!("openjd_fail: {}", format!("{e:#}").replace('\n', " "));
        }
        std::process::exit(exit_code(&e));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_of_failure_has_its_exit_status() {
        let sim = runtime::JobError::Sim {
            frame: 3,
            error: gasfx::sim::SimError::NonFinite {
                stage: "advection",
                field: "smoke",
                index: 7,
            },
        };
        assert_eq!(exit_code(&anyhow::Error::new(sim)), EXIT_SIMULATION);
        let io = runtime::JobError::Output {
            path: "/full/disk".into(),
            message: "No space left on device".into(),
        };
        assert_eq!(
            exit_code(&anyhow::Error::new(io).context("frame 4")),
            EXIT_IO
        );
        let graph = graph::GraphError::new(graph::ErrorKind::BadValue, "g.ron", "out of range");
        assert_eq!(exit_code(&anyhow::Error::new(graph)), EXIT_BAD_INPUT);
        let unreadable = graph::GraphError::new(graph::ErrorKind::Io, "g.ron", "cannot read");
        assert_eq!(exit_code(&anyhow::Error::new(unreadable)), EXIT_IO);
        assert_eq!(
            exit_code(&anyhow::anyhow!("--keep-every -1")),
            EXIT_BAD_INPUT
        );
    }
}
