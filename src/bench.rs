//! `gasfx bench`: the performance figures of issue 5 in one table — the paper's four
//! scenes (simulation only), the hybrid-vs-grid comparison of Fig 3, a scaling sweep, a
//! 960×540 render and the peak memory. Medians over a frame window; the machine load is
//! printed with them because these machines are shared.

use crate::compile;
use crate::graph;
use crate::runtime::Executor;
use crate::schedule::{VolumeFormat, VolumeOutput};
use crate::sim::channels::Channel;
use crate::sim::grid::{Boundary, GridParams, GridSolver, GridState};
use crate::sim::pressure::{PoissonSolver, SolveParams, SolveStats};
use crate::sim::{Dims, FrameReport};
use crate::volume::Clip;
use glam::Vec3;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

pub struct BenchOptions<'a> {
    pub graphs_dir: &'a Path,
    /// Frames simulated per scene; the median is taken over frames 6..=frames.
    pub frames: usize,
    pub scale: f32,
    /// Also run the scaling sweep (`jet_grid_450` at several scales).
    pub sweep: bool,
}

/// A deterministic value in [0, 1) from a 64-bit LCG state.
pub fn rand01(s: &mut u64) -> f32 {
    *s = s
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*s >> 40) as f32 / (1u64 << 24) as f32
}

/// A smoke state with a warm blob and random velocities, so every stage of a grid step
/// has work to do (the solver benchmarks' input).
pub fn smoke_state(d: Dims, dx: f32) -> (GridParams, GridState) {
    // the grid node's forces (buoyancy, vorticity confinement) on `d` cells of `dx`
    let node = crate::graph::Node::new(crate::nodes::grid::KIND, "grid").expect("a kind");
    let mut p = crate::nodes::grid::Params::read(&node).grid_params(1.0);
    (p.dims, p.dx) = (d, dx);
    let mut s = GridState::new(d);
    let mut seed = 1;
    for c in 0..d.len() {
        let (i, j, k) = d.ijk(c);
        let q = Vec3::new(
            i as f32 / d.nx as f32 - 0.5,
            j as f32 / d.ny as f32 - 0.3,
            k as f32 / d.nz as f32 - 0.5,
        );
        let b = (-q.length_squared() * 40.0).exp();
        s.scalars[Channel::Smoke][c] = b;
        s.scalars[Channel::Temperature][c] = 20.0 * b;
    }
    for u in s.u.iter_mut().chain(s.v.iter_mut()).chain(s.w.iter_mut()) {
        *u = rand01(&mut seed) - 0.5;
    }
    (p, s)
}

/// Memory bandwidth in GB/s of the triad a = b + 3c over three arrays of 64 Mi floats on
/// the current thread pool, counting 12 bytes per element (two reads, one write); best
/// of 5. The floor for a frame is the bytes it must move divided by this.
pub fn triad_bandwidth() -> f64 {
    use rayon::prelude::*;
    const N: usize = 64 << 20;
    const CHUNK: usize = 1 << 16;
    let (b, c) = (vec![1.0f32; N], vec![2.0f32; N]);
    let mut a = vec![0.0f32; N];
    let mut best = f64::MAX;
    for _ in 0..5 {
        let t = Instant::now();
        a.par_chunks_mut(CHUNK)
            .zip(b.par_chunks(CHUNK).zip(c.par_chunks(CHUNK)))
            .for_each(|(a, (b, c))| {
                for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                    *a = b + 3.0 * c;
                }
            });
        best = best.min(t.elapsed().as_secs_f64());
        std::hint::black_box(&a);
    }
    12.0 * N as f64 / best / 1e9
}

/// The CPU and the advection kernel chosen for it (`advect::choice`).
fn kernel_line() -> String {
    use crate::sim::advect::{Kernel, choice};
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let c = choice();
    let kernel = match c.kernel {
        Kernel::Portable => "portable",
        Kernel::Gathers => "AVX2, corners by gathers",
        Kernel::Loads => "AVX2, corners by per-lane loads",
    };
    let why = match c.timed {
        Some((g, l)) => format!(
            "calibrated: gathers {:.3} ms, loads {:.3} ms",
            g * 1e3,
            l * 1e3
        ),
        None if !crate::sim::simd::avx2() => "no AVX2, or GASFX_NO_SIMD".into(),
        None => "set by GASFX_ADVECT".into(),
    };
    format!("CPU: {cpu}; advection kernel: {kernel} ({why})")
}

/// The cases of the Taichi peer (`../shared/peers`): a pressure solve of an n³ box with
/// closed walls and an open top, random right-hand side, to a true relative residual of
/// 1e-5; and a whole grid step of `smoke_state`. Medians of `reps` runs (after one
/// warm-up), with the per-stage split of the grid step.
pub fn solver_figures(reps: usize) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "memory bandwidth (STREAM-like triad a = b + s·c, three 256 MiB arrays, best of 5): {:.1} GB/s",
        triad_bandwidth()
    );
    let _ = writeln!(out, "{}", kernel_line());
    let _ = writeln!(
        out,
        "\n| case | cells | median s | min | max | MGPCG iterations | true rel. residual |\n|---|---|---|---|---|---|---|"
    );
    for n in [64usize, 128] {
        let d = Dims::new(n, n, n);
        let mut open = [false; 6];
        open[3] = true;
        let mut solver = PoissonSolver::new(d, &vec![1u8; d.len()], open);
        let mut seed = 3;
        let b: Vec<f32> = (0..d.len()).map(|_| rand01(&mut seed) - 0.5).collect();
        let mut p = vec![0.0; d.len()];
        let mut t = Vec::new();
        let mut st = SolveStats::default();
        for r in 0..=reps {
            p.iter_mut().for_each(|x| *x = 0.0);
            let mut rhs = b.clone();
            let t0 = Instant::now();
            st = solver.solve(&mut rhs, &mut p, SolveParams::default());
            if r > 0 {
                t.push(t0.elapsed().as_secs_f64());
            }
        }
        let t = stats(t);
        let _ = writeln!(
            out,
            "| pressure solve {n}³ | {} | {:.4} | {:.4} | {:.4} | {} | {:.2e} |",
            d.len(),
            t.median,
            t.min,
            t.max,
            st.iterations,
            st.relative_residual
        );
    }
    for n in [64usize, 128] {
        let d = Dims::new(n, n, n);
        let (params, s0) = smoke_state(d, 1.0 / n as f32);
        let mut solver = GridSolver::new(params, &s0);
        let mut t = Vec::new();
        let mut stages: Vec<Vec<(&str, f64)>> = Vec::new();
        let mut it = 0;
        for r in 0..=reps {
            let mut s = s0.clone();
            let t0 = Instant::now();
            let rep = solver.step(&mut s, 1.0).expect("benchmark state is finite");
            if r > 0 {
                t.push(t0.elapsed().as_secs_f64());
                stages.push(rep.stages.as_slice().to_vec());
                it = rep.pressure.iterations;
            }
        }
        let t = stats(t);
        let _ = writeln!(
            out,
            "| grid step {n}³ ({}) | {} | {:.4} | {:.4} | {:.4} | {it} | |",
            stage_split(&stages),
            d.len(),
            t.median,
            t.min,
            t.max
        );
    }
    for n in [64usize, 128] {
        let (t, split, it) = peer_scene(n);
        let _ = writeln!(
            out,
            "| the peer's smoke scene {n}³, steps 4-13 ({split}) | {} | {:.4} | {:.4} | {:.4} | {it} | |",
            n * n * n,
            t.median,
            t.min,
            t.max
        );
    }
    out
}

/// The Taichi peer's own scene (`taichi_smoke.py smoke`): a 1 m box of n³ cells, closed
/// but for an open top, still air, smoke and temperature held at 1 in a box at the
/// bottom centre (|x − ½|, |z − ½| < 0.1 m, y < 0.08 m) before every step, buoyancy
/// 1 m/s² per unit of temperature less 0.1 per unit of smoke, vorticity confinement 0.5,
/// Δt = 1/30 s, the solve to 1e-5. As the peer times it: 3 warm-up steps, then the
/// medians of the next 10 (each step its own, as the plume rises). gasfx advects by
/// MacCormack (its default), the peer semi-Lagrangian.
fn peer_scene(n: usize) -> (Times, String, usize) {
    let d = Dims::new(n, n, n);
    let mut p = GridParams::new(d, 1.0 / n as f32);
    p.boundary = [Boundary::Closed; 6];
    p.boundary[3] = Boundary::Open;
    (p.buoyancy_temperature, p.buoyancy_smoke, p.vorticity) = (1.0, 0.1, 0.5);
    let mut s = GridState::new(d);
    let mut solver = GridSolver::new(p, &s);
    let source: Vec<usize> = (0..d.len())
        .filter(|&c| {
            let (i, j, k) = d.ijk(c);
            let at = |i: usize| (i as f32 + 0.5) / n as f32;
            (at(i) - 0.5).abs() < 0.1 && (at(k) - 0.5).abs() < 0.1 && at(j) < 0.08
        })
        .collect();
    let (mut t, mut stages, mut it) = (Vec::new(), Vec::new(), 0);
    for step in 0..13 {
        for &c in &source {
            s.scalars[Channel::Smoke][c] = 1.0;
            s.scalars[Channel::Temperature][c] = 1.0;
        }
        let t0 = Instant::now();
        let rep = solver
            .step(&mut s, 1.0)
            .expect("the peer's scene stays finite");
        if step >= 3 {
            t.push(t0.elapsed().as_secs_f64());
            stages.push(rep.stages.as_slice().to_vec());
            it = it.max(rep.pressure.iterations);
        }
    }
    (stats(t), stage_split(&stages), it)
}

/// "name median, …" of the stages of several grid steps (by the first step's stages; a
/// stage a step lacks counts 0 s there).
fn stage_split(stages: &[Vec<(&str, f64)>]) -> String {
    let split: Vec<String> = stages[0]
        .iter()
        .enumerate()
        .map(|(i, (name, _))| {
            let v: Vec<f64> = stages
                .iter()
                .map(|s| s.get(i).map_or(0.0, |x| x.1))
                .collect();
            format!("{name} {:.3}", stats(v).median)
        })
        .collect();
    split.join(", ")
}

struct Times {
    median: f64,
    min: f64,
    max: f64,
}

fn stats(mut v: Vec<f64>) -> Times {
    v.sort_by(f64::total_cmp);
    Times {
        median: v[v.len() / 2],
        min: v[0],
        max: v[v.len() - 1],
    }
}

/// Simulates `name` for `frames` frames; returns the per-frame sim seconds of frames 6..
/// and the executor (for rendering its last frame).
fn scene(o: &BenchOptions, name: &str, scale: f32) -> anyhow::Result<(Times, Executor)> {
    scene_frames(o, name, scale, &[], |_, _, _| {})
}

/// Per frame: the active cells counting moving air, those of gas, particles and sources
/// only, and the seconds.
type FrameActivity = (usize, usize, f64);

/// [`scene`] with `sets` applied (`--set` text), calling `each(frame, report, executor)`
/// after every frame (the per-frame figures of the activity, sparse and moving tables).
fn scene_frames(
    o: &BenchOptions,
    name: &str,
    scale: f32,
    sets: &[&str],
    each: impl FnMut(usize, &FrameReport, &Executor),
) -> anyhow::Result<(Times, Executor)> {
    scene_frames_holding(o, name, scale, sets, false, each)
}

/// `scene_frames`, with a sparse window's tiles without gas held at the far field
/// where `hold` (`Simulation::set_hold_tiles`).
fn scene_frames_holding(
    o: &BenchOptions,
    name: &str,
    scale: f32,
    sets: &[&str],
    hold: bool,
    mut each: impl FnMut(usize, &FrameReport, &Executor),
) -> anyhow::Result<(Times, Executor)> {
    let path = o.graphs_dir.join(format!("{name}.ron"));
    let mut g = graph::load_file(&path)?;
    for s in sets {
        graph::apply_override(&mut g, s).map_err(anyhow::Error::msg)?;
    }
    let s = compile::compile(&g, &path.display().to_string(), scale)?;
    let mut exec = Executor::new(s);
    if hold {
        exec.sim.set_hold_tiles(true);
    }
    let mut t = Vec::new();
    for f in 1..=o.frames {
        let r = exec.step()?;
        if f >= 6.min(o.frames) {
            t.push(r.sph_seconds + r.grid_seconds);
        }
        each(f, &r, &exec);
    }
    Ok((stats(t), exec))
}

/// What a moving solid costs (issue 29: at most +15 % a frame): `rocket_body` with its
/// body rising against the same graph with the body held still
/// (`lift.acceleration=(0,0,0)`), alternated `runs` times; per run the medians of the
/// second half of the frames (sph + grid seconds, and the moving run's `rebuild` and
/// `solids` stages) and their ratio, then the median ratio.
pub fn moving(o: &BenchOptions, runs: usize) -> anyhow::Result<String> {
    let from = o.frames / 2 + 1;
    let one = |still: bool| -> anyhow::Result<(f64, f64, f64)> {
        let sets: &[&str] = if still {
            &["lift.acceleration=(0,0,0)"]
        } else {
            &[]
        };
        let (mut step, mut rebuild, mut solids) = (Vec::new(), Vec::new(), Vec::new());
        scene_frames(o, "rocket_body", o.scale, sets, |f, r, _| {
            if f >= from {
                let stage = |name: &str| {
                    r.stages
                        .iter()
                        .find(|(n, _)| n == name)
                        .map_or(0.0, |s| s.1)
                };
                step.push(r.sph_seconds + r.grid_seconds);
                rebuild.push(stage("rebuild"));
                solids.push(stage("solids"));
            }
        })?;
        Ok((
            stats(step).median,
            stats(rebuild).median,
            stats(solids).median,
        ))
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "rocket_body, scale {}, medians of frames {from}-{} (s/frame)\n| run | moving | still | moving / still | rebuild | solids |\n|---|---|---|---|---|---|",
        o.scale, o.frames
    );
    let mut ratios = Vec::new();
    for run in 1..=runs.max(1) {
        let (m, rebuild, solids) = one(false)?;
        let (s, ..) = one(true)?;
        ratios.push(m / s);
        let _ = writeln!(
            out,
            "| {run} | {m:.4} | {s:.4} | {:.3} | {rebuild:.4} | {solids:.4} |",
            m / s
        );
    }
    let _ = writeln!(
        out,
        "median moving / still: {:.3} (target ≤ 1.15)",
        stats(ratios).median
    );
    Ok(out)
}

/// This process's CPU seconds (user + system, all threads; `getrusage`, to the
/// microsecond); None off Unix (the table then leaves the column out).
fn cpu_seconds() -> Option<f64> {
    #[cfg(unix)]
    {
        // SAFETY: getrusage writes only the struct it is handed
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
            return None;
        }
        let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        Some(secs(ru.ru_utime) + secs(ru.ru_stime))
    }
    #[cfg(not(unix))]
    None
}

/// What a final frame costs to render (issue 26: a 1920×1080 frame of the Jet with 4
/// samples a pixel in at most 1 s on two cores): the Jet simulated to `--frames`, then
/// its last frame rendered `runs` times in this process at that size (the render alone:
/// no process start, no cache read, no PNG), each run's wall and CPU seconds, and their
/// medians. `--frames 40` is the frame the README quotes.
pub fn render_figures(o: &BenchOptions, runs: usize) -> anyhow::Result<String> {
    let (_, exec) = scene(o, "jet", o.scale)?;
    let mut r = jet_image(&exec)?;
    (r.render.width, r.render.height, r.render.samples) = (1920, 1080, 4);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "the jet's frame {} (scale {}) at 1920x1080, 4 samples a pixel, {} threads\n| run | wall s | CPU s |\n|---|---|---|",
        o.frames,
        o.scale,
        rayon::current_num_threads()
    );
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for run in 1..=runs.max(1) {
        let c0 = cpu_seconds();
        let t = Instant::now();
        let img = exec.render(&r);
        let w = t.elapsed().as_secs_f64();
        let c = c0.zip(cpu_seconds()).map(|(a, b)| b - a);
        std::hint::black_box(img);
        wall.push(w);
        let c_text = c.map_or("-".to_string(), |c| format!("{c:.3}"));
        if let Some(c) = c {
            cpu.push(c);
        }
        let _ = writeln!(out, "| {run} | {w:.3} | {c_text} |");
    }
    let cpu_median = (!cpu.is_empty()).then(|| stats(cpu).median);
    let _ = writeln!(
        out,
        "median: {:.3} s wall (target ≤ 1 s), {} CPU",
        stats(wall).median,
        cpu_median.map_or("-".to_string(), |c| format!("{c:.3} s"))
    );
    Ok(out)
}

/// The active-cell table of issue 18: per scene, the share of the box a tiled grid would
/// simulate, the dense state's bytes per box cell and per active cell, and per frame the
/// active cells against the seconds (written to `csv` where given).
pub fn activity(o: &BenchOptions, csv: Option<&std::path::Path>) -> anyhow::Result<String> {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "active cells: 8³ tiles with gas above {} of a channel's max, air faster than {} of the fastest, a particle or a source, grown by a tile (medians over frames 1-{})\n",
        crate::sim::tiles::GAS_TOLERANCE,
        crate::sim::tiles::SPEED_TOLERANCE,
        o.frames
    );
    let _ = writeln!(
        out,
        "| scene | box cells | active with moving air (median) | share | gas, particles, sources only (median) | share | last frame | state B/box cell | state B/active cell (gas) | s/frame |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    let mut rows =
        String::from("scene,frame,active_cells_with_air,active_cells_gas,box_cells,seconds\n");
    for name in [
        "jet",
        "missile",
        "arch",
        "rocket",
        "smokestack",
        "explosion",
    ] {
        let mut act: Vec<FrameActivity> = Vec::new();
        let (t, exec) = scene_frames(o, name, o.scale, &[], |_, r, exec| {
            let with_air = exec.sim.activity(true).active_cells();
            let gas = exec.sim.activity(false).active_cells();
            act.push((with_air, gas, r.sph_seconds + r.grid_seconds));
        })?;
        let cells = exec.schedule.setup.grid.dims.len();
        let median = |pick: fn(&FrameActivity) -> usize| {
            let mut a: Vec<usize> = act.iter().map(pick).collect();
            a.sort_unstable();
            a.get(a.len() / 2).copied().unwrap_or(0)
        };
        let (air, gas) = (median(|x| x.0), median(|x| x.1));
        let last = act.last().map_or(0, |x| x.1);
        let bytes = exec.sim.grid.bytes() as f64;
        let share = |n: usize| 100.0 * n as f64 / cells as f64;
        let _ = writeln!(
            out,
            "| {name} | {cells} | {air} | {:.1} % | {gas} | {:.1} % | {:.1} % | {:.0} | {:.0} | {:.3} |",
            share(air),
            share(gas),
            share(last),
            bytes / cells as f64,
            bytes / gas.max(1) as f64,
            t.median
        );
        for (f, (a, g, s)) in act.iter().enumerate() {
            let _ = writeln!(rows, "{name},{},{a},{g},{cells},{s:.4}", f + 1);
        }
    }
    if let Some(p) = csv {
        crate::export::atomic_write(p, rows.as_bytes())?;
        let _ = writeln!(out, "\nper-frame figures: {}", p.display());
    }
    Ok(out)
}

/// Bytes a Jet grid step streams per cell (BENCHMARKS.md, "Memory-bandwidth floor,
/// recounted for the fused passes": forces, advection, right-hand side, gradient and
/// seven MGPCG iterations).
const STEP_BYTES_PER_CELL: f64 = 920.0;

/// The sparse grid's figures (issue 18): the dense 128³ Jet, then `jet_sparse` (the Jet
/// on a sparse grid) with boxes of 128³, 192³ and 256³ cells (scales 0.5, 0.75, 1). Per
/// run: the median seconds per frame (frames 6..), the ratio to the dense Jet, the
/// simulated cells (the window; median and last), the grid's bytes per simulated cell
/// (`Simulation::grid_bytes`),
/// and the bandwidth floor of those cells. Per frame, cells and seconds go to `csv`.
pub fn sparse(o: &BenchOptions, csv: Option<&std::path::Path>) -> anyhow::Result<String> {
    let mut out = String::new();
    let bw = triad_bandwidth();
    let _ = writeln!(
        out,
        "sparse grid: {} frames per run (medians of frames 6-{}), triad {bw:.1} GB/s, floor = {STEP_BYTES_PER_CELL} B per simulated cell / triad\n",
        o.frames, o.frames
    );
    let _ = writeln!(
        out,
        "| graph | box cells | simulated cells (median) | share | last frame | gas tiles' cells (median) | simulated / gas tiles | grid B/cell (state + scratch + Poisson + far field + output) | peak RSS of the run | median s/frame | vs dense 128³ jet | floor s/frame |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let mut rows = String::from("graph,scale,box_cells,frame,cells,seconds,gas_tile_cells\n");
    let mut dense = None;
    // two_plumes: two Jets 0.7 m apart, whose window is the box around both (issue 29:
    // what a pool of tiles would leave out is the air between them)
    // the last two with the window's tiles without gas held at the far field
    // (`Simulation::set_hold_tiles`, experimental): their simulated cells are the
    // window's less the held ones
    for (name, scale, hold) in [
        ("jet", 1.0f32, false),
        ("jet_sparse", 0.5, false),
        ("jet_sparse", 0.75, false),
        ("jet_sparse", 1.0, false),
        ("two_plumes", 1.0, false),
        ("jet_sparse", 1.0, true),
        ("two_plumes", 1.0, true),
    ] {
        let mut cells = Vec::new();
        // the cells of the 8³ tiles that hold gas, particles or sources (grown by a
        // tile: `sim::tiles`), what a pool of tiles would simulate
        let mut tiles = Vec::new();
        // the process's peak from here on: the run's own (the last run's state is freed)
        let reset = reset_peak_rss();
        let label = if hold { "+held" } else { "" };
        let (t, exec) = scene_frames_holding(o, name, scale * o.scale, &[], hold, |f, r, exec| {
            let box_cells = exec.schedule.setup.grid.dims.len();
            let gas = exec.sim.activity(false).active_cells();
            let simulated = r.cells - r.held_cells;
            if f >= 6.min(o.frames) {
                cells.push(simulated as f64);
                tiles.push(gas as f64);
            }
            let secs = r.sph_seconds + r.grid_seconds;
            let _ = writeln!(
                rows,
                "{name}{label},{scale},{box_cells},{f},{simulated},{secs:.4},{gas}",
            );
        })?;
        let box_cells = exec.schedule.setup.grid.dims.len();
        let c = stats(cells);
        let g = stats(tiles);
        let last = exec.sim.grid.dims.len();
        let rss = match (reset, peak_rss_mb()) {
            (true, Some(mb)) => format!("{mb:.0} MB"),
            _ => "n/a".into(),
        };
        let ratio = match dense {
            None => {
                dense = Some(t.median);
                1.0
            }
            Some(d) => t.median / d,
        };
        let _ = writeln!(
            out,
            "| {name} ×{scale}{} | {box_cells} | {:.0} | {:.1} % | {last} | {:.0} | {:.2} | {:.1} ({}) | {rss} | {:.3} | {ratio:.2}× | {:.3} |",
            if hold { ", tiles held" } else { "" },
            c.median,
            100.0 * c.median / box_cells as f64,
            g.median,
            c.median / g.median.max(1.0),
            exec.sim.grid_bytes() as f64 / last as f64,
            exec.sim
                .grid_bytes_by_part()
                .map(|(_, b)| format!("{:.1}", b as f64 / last as f64))
                .join(" + "),
            t.median,
            STEP_BYTES_PER_CELL * c.median / (bw * 1e9),
        );
    }
    if let Some(p) = csv {
        crate::export::atomic_write(p, rows.as_bytes())?;
        let _ = writeln!(out, "\nper-frame figures: {}", p.display());
    }
    Ok(out)
}

/// Resets the process's peak resident set size (Linux `clear_refs` 5) to what it holds
/// now, so that `peak_rss_mb` then gives the peak of what follows; false where it cannot.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = s
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

pub fn run(o: &BenchOptions) -> anyhow::Result<String> {
    let mut out = String::new();
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let _ = writeln!(
        out,
        "gasfx bench: {} threads, load {}, {} frames per scene (medians of frames 6-{}), scale {}",
        rayon::current_num_threads(),
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" "),
        o.frames,
        o.frames,
        o.scale
    );
    let _ = writeln!(
        out,
        "\n| scene | cells | median s/frame | min | max | paper | target |\n|---|---|---|---|---|---|---|"
    );
    let scenes = [
        ("jet", 20.2, 0.35),
        ("missile", 31.1, 0.55),
        ("arch", 3.2, 0.05),
        ("rocket", 32.4, 0.4),
    ];
    let mut jet = None;
    for (name, paper, target) in scenes {
        let (t, exec) = scene(o, name, o.scale)?;
        let _ = writeln!(
            out,
            "| {name} | {} | {:.3} | {:.3} | {:.3} | {paper} | {target} |",
            exec.schedule.setup.grid.dims.len(),
            t.median,
            t.min,
            t.max
        );
        if name == "jet" {
            jet = Some((t.median, exec));
        }
    }
    let (jet_s, jet_exec) = jet.expect("jet ran");
    let (grid90, _) = scene(o, "jet_grid_450_dt90", o.scale)?;
    let _ = writeln!(
        out,
        "\nhybrid jet (dt 1/30) vs grid alone (dt 1/90): {:.3} vs {:.3} s per frame, {:.2}x less (target >= 2.5x)",
        jet_s,
        grid90.median,
        grid90.median / jet_s
    );
    jet_outputs(&mut out, &jet_exec)?;
    if o.sweep {
        let _ = writeln!(
            out,
            "\n| jet_grid_450 scale | cells | median s/frame |\n|---|---|---|"
        );
        for s in [0.25f32, 0.5, 1.0] {
            let (t, exec) = scene(o, "jet_grid_450", s * o.scale)?;
            let _ = writeln!(
                out,
                "| {} | {} | {:.3} |",
                s * o.scale,
                exec.schedule.setup.grid.dims.len(),
                t.median
            );
        }
    }
    if let Some(mb) = peak_rss_mb() {
        let _ = writeln!(
            out,
            "\npeak RSS of this process: {mb:.0} MB (every scene in one process, two alive at once; `/usr/bin/time -v gasfx run` measures one run)"
        );
    }
    Ok(out)
}

/// The Jet's (first) image output.
fn jet_image(exec: &Executor) -> anyhow::Result<crate::schedule::ImageOutput> {
    exec.schedule
        .images
        .first()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("jet.ron has no image output"))
}

/// What writing the jet's last frame costs: a 960x540 render, its VDB (raw and as
/// written by default), its checkpoint and render cache.
fn jet_outputs(out: &mut String, jet_exec: &Executor) -> anyhow::Result<()> {
    // a 960x540 render of the jet's last frame
    let mut r = jet_image(jet_exec)?;
    r.render.width = 960;
    r.render.height = 540;
    let t = Instant::now();
    let _img = jet_exec.render(&r);
    let _ = writeln!(
        out,
        "render 960x540 of the jet ({} cells): {:.3} s (target <= 0.5 s)",
        jet_exec.schedule.setup.grid.dims.len(),
        t.elapsed().as_secs_f64()
    );
    // the VDB export of that frame: as written before issue 15 (every non-zero voxel,
    // 32-bit, raw) and as written now (clipped, half density, active-mask + zip)
    for (label, mut v) in [
        ("raw (full, every non-zero voxel, uncompressed)", {
            let mut v = VolumeOutput::shortcut(VolumeFormat::Vdb);
            v.half = false;
            v.clip = Clip::Absolute(0.0);
            v.storage.compress = false;
            v
        }),
        (
            "default (half, clip 1e-4 of max, zip)",
            VolumeOutput::shortcut(VolumeFormat::Vdb),
        ),
    ] {
        v.include_particles = true;
        let gp = jet_exec.sim.grid_params();
        let place = crate::volume::Placement {
            dims: gp.dims,
            dx: gp.dx,
            origin: gp.origin,
        };
        let density = jet_exec.density_for(true);
        let mut times = Vec::new();
        let mut bytes = 0;
        for _ in 0..3 {
            let t = Instant::now();
            bytes = jet_exec.vdb_frame(&v, density, &place).len();
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let _ = writeln!(
            out,
            "VDB of the jet's frame {}, {label}: {:.2} MB in {:.3} s (median of 3)",
            jet_exec.frame(),
            bytes as f64 / 1e6,
            times[1]
        );
    }
    // what a frame leaves in cache/: its full state (resume), that state lz4-compressed
    // (not written: measured to see whether it would pay), and its render cache
    let med3 = |f: &mut dyn FnMut() -> usize| {
        let mut t = Vec::new();
        let mut n = 0;
        for _ in 0..3 {
            let s = Instant::now();
            n = f();
            t.push(s.elapsed().as_secs_f64());
        }
        t.sort_by(f64::total_cmp);
        (n, t[1])
    };
    let full = crate::checkpoint::bytes(&jet_exec.sim)?;
    let (n_full, t_full) =
        med3(&mut || crate::checkpoint::bytes(&jet_exec.sim).map_or(0, |b| b.len()));
    let (n_lz4, t_lz4) = med3(&mut || lz4_flex::compress_prepend_size(&full).len());
    let (n_cache, t_cache) =
        med3(&mut || crate::render_cache::bytes(&jet_exec.schedule, &jet_exec.sim).len());
    let _ = writeln!(
        out,
        "cache of the jet's frame {}: full state {:.1} MB in {:.3} s (lz4 would make it {:.1} MB in {:.3} s more); render cache (lz4) {:.2} MB in {:.3} s (medians of 3)",
        jet_exec.frame(),
        n_full as f64 / 1e6,
        t_full,
        n_lz4 as f64 / 1e6,
        t_lz4,
        n_cache as f64 / 1e6,
        t_cache
    );
    Ok(())
}
