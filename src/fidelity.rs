//! The paper-fidelity table (README "Paper fidelity", issue 27 item 4): the shipped
//! scenes of Gao et al. 2009 run as they ship and measured as the paper describes them.
//!
//! - the Jet's shape (Fig 3 d): the mass-median radius of each horizontal slice of the
//!   merged density about the nozzle's axis, a straight line fitted to it against height
//!   over 0.1–0.4 m: a round turbulent jet widens ≈ 0.1 per unit height, a fan ≥ 1;
//! - particle counts at balance (Table 1's scenes): the median over the last third of the
//!   run (frames 61–90 of 90), and whether the count still climbs;
//! - the Missile's and the Rocket's exhausts: the same radius along the exhaust's axis
//!   from its nozzle;
//! - the Arch (Fig 4): the frame by which its 800 particles are all on the grid.
//!
//! `gasfx bench --fidelity` prints it at full resolution; `tests/fidelity.rs` runs it on
//! a half-resolution proxy. A proxy at `scale` s keeps the full resolution's speeds and
//! substep count: the converter's threshold and the SPH's cells per substep, both in
//! cells, are multiplied by s (its cells are 1/s as large).

use crate::compile;
use crate::edit::set_param;
use crate::graph::{self, ParamValue};
use crate::runtime::Executor;
use crate::sim::{Dims, FrameReport};
use anyhow::Context;
use glam::Vec3;
use std::fmt::Write as _;
use std::path::Path;

/// Mass-median radius of each horizontal slice of `density` about the vertical axis
/// through (ax, az), with the slice's height, for slices between y0 and y1 (metres).
pub fn median_radii(
    density: &[f32],
    d: Dims,
    dx: f32,
    (ax, az): (f32, f32),
    (y0, y1): (f32, f32),
) -> Vec<(f64, f64)> {
    let total: f64 = density.iter().map(|&v| v as f64).sum();
    let mut out = Vec::new();
    for j in 0..d.ny {
        let y = (j as f32 + 0.5) * dx;
        if y < y0 || y > y1 {
            continue;
        }
        let mut cells: Vec<(f32, f32)> = Vec::new();
        for k in 0..d.nz {
            for i in 0..d.nx {
                let v = density[d.idx(i, j, k)];
                if v > 0.0 {
                    let (x, z) = ((i as f32 + 0.5) * dx - ax, (k as f32 + 0.5) * dx - az);
                    cells.push(((x * x + z * z).sqrt(), v));
                }
            }
        }
        if let Some(r) = mass_median(&mut cells, total) {
            out.push((y as f64, r));
        }
    }
    out
}

/// Mass-median radius about the line from `origin` along `dir` of each slab
/// [s, s + ds) for s from s0 to s1, counting cells within `rmax` of the line.
#[allow(clippy::too_many_arguments)]
pub fn radii_along(
    density: &[f32],
    d: Dims,
    dx: f32,
    origin: Vec3,
    dir: Vec3,
    (s0, s1, ds): (f32, f32, f32),
    rmax: f32,
) -> Vec<(f64, f64)> {
    let dir = dir.normalize_or(Vec3::Y);
    let total: f64 = density.iter().map(|&v| v as f64).sum();
    let slabs = ((s1 - s0) / ds).ceil().max(0.0) as usize;
    let mut cells: Vec<Vec<(f32, f32)>> = vec![Vec::new(); slabs];
    for k in 0..d.nz {
        for j in 0..d.ny {
            for i in 0..d.nx {
                let v = density[d.idx(i, j, k)];
                if v <= 0.0 {
                    continue;
                }
                let p = (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * dx - origin;
                let s = p.dot(dir);
                let r = (p - s * dir).length();
                let slab = ((s - s0) / ds).floor();
                if s >= s0 && slab < slabs as f32 && r < rmax {
                    cells[slab as usize].push((r, v));
                }
            }
        }
    }
    cells
        .iter_mut()
        .enumerate()
        .filter_map(|(n, c)| {
            mass_median(c, total).map(|r| ((s0 + (n as f32 + 0.5) * ds) as f64, r))
        })
        .collect()
}

/// The radius within which half of the cells' mass lies; none for a slice holding less
/// than 1e-9 of `total`.
fn mass_median(cells: &mut [(f32, f32)], total: f64) -> Option<f64> {
    let mass: f64 = cells.iter().map(|c| c.1 as f64).sum();
    if mass <= 1e-9 * total || mass == 0.0 {
        return None;
    }
    cells.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut acc = 0.0;
    cells
        .iter()
        .find(|c| {
            acc += c.1 as f64;
            acc >= 0.5 * mass
        })
        .map(|c| c.0 as f64)
}

/// Least-squares slope of r against the position; NaN for fewer than two points.
pub fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (sy, sr) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (my, mr) = (sy / n, sr / n);
    let num: f64 = points.iter().map(|p| (p.0 - my) * (p.1 - mr)).sum();
    let den: f64 = points.iter().map(|p| (p.0 - my).powi(2)).sum();
    num / den
}

/// What to run.
pub struct FidelityOptions<'a> {
    pub graphs_dir: &'a Path,
    /// Grid resolution as a fraction of the shipped one (1: the table's figures).
    pub scale: f32,
    /// Frames of the Jet, Missile and Rocket runs (at least 40); counts are taken over
    /// the last third.
    pub frames: usize,
}

/// A particle count over the balance window.
#[derive(Debug, Clone, PartialEq)]
pub struct Balance {
    pub scene: &'static str,
    /// The paper's count at balance.
    pub paper: f64,
    /// Median, least and most over the window.
    pub median: f64,
    pub min: usize,
    pub max: usize,
    /// Mean of the window's second half over its first: ≈ 1 when balanced.
    pub trend: f64,
    /// The window, first and last frame.
    pub window: (usize, usize),
}

impl Balance {
    pub fn ratio(&self) -> f64 {
        self.median / self.paper
    }
    /// Within 1.25× of the paper's count either way, and not still climbing.
    pub fn balanced(&self) -> bool {
        (0.8..=1.25).contains(&self.ratio()) && self.trend < 1.1
    }
}

/// The table's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Fidelity {
    pub scale: f32,
    /// The Jet's spread at frames 25 and 40, and how high its smoke reached by then (m).
    pub jet_spread: Vec<(usize, f64, f64)>,
    pub counts: Vec<Balance>,
    /// Spread along the exhaust axis: (scene, frame, slope).
    pub axis: Vec<(&'static str, usize, f64)>,
    /// The frame by which the Arch's particles were all converted (None: not within 8).
    pub arch_converted: Option<usize>,
    pub arch_particles: usize,
}

/// Loads a shipped graph at `scale`, the proxy's cells kept to full-resolution speeds.
fn executor(o: &FidelityOptions, name: &str) -> anyhow::Result<Executor> {
    let path = o.graphs_dir.join(format!("{name}.ron"));
    let mut g = graph::load_file(&path)?;
    if o.scale != 1.0 {
        for (kind, param) in [("converter", "threshold"), ("sph", "substep_cells")] {
            let node = g
                .nodes
                .iter()
                .find(|n| n.kind == kind)
                .map(|n| (n.id.clone(), n.get(param).cloned()));
            if let Some((id, Some(ParamValue::Float(v)))) = node {
                set_param(&mut g, &id, param, ParamValue::Float(v * o.scale as f64))
                    .map_err(|e| anyhow::anyhow!("{name}: {id}.{param}: {e:?}"))?;
            }
        }
    }
    let s = compile::compile(&g, &path.display().to_string(), o.scale)?;
    Ok(Executor::new(s))
}

/// Runs `name` for `frames` frames, calling `each(frame, report, executor)` after each;
/// returns the particle count of every frame.
fn run(
    o: &FidelityOptions,
    name: &str,
    frames: usize,
    mut each: impl FnMut(usize, &FrameReport, &Executor),
) -> anyhow::Result<Vec<usize>> {
    let mut exec = executor(o, name)?;
    let mut counts = Vec::with_capacity(frames);
    for f in 1..=frames {
        let r = exec.step().with_context(|| format!("{name}, frame {f}"))?;
        counts.push(r.particles);
        each(f, &r, &exec);
    }
    Ok(counts)
}

fn balance(scene: &'static str, paper: f64, counts: &[usize]) -> Balance {
    let n = counts.len();
    let first = n - n / 3;
    let w = &counts[first..];
    let mut sorted = w.to_vec();
    sorted.sort_unstable();
    let median = if sorted.len().is_multiple_of(2) {
        0.5 * (sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2]) as f64
    } else {
        sorted[sorted.len() / 2] as f64
    };
    let half = w.len() / 2;
    let mean = |s: &[usize]| s.iter().sum::<usize>() as f64 / s.len().max(1) as f64;
    Balance {
        scene,
        paper,
        median,
        min: sorted[0],
        max: sorted[sorted.len() - 1],
        trend: mean(&w[half..]) / mean(&w[..half]).max(1e-9),
        window: (first + 1, n),
    }
}

/// How high the smoke reaches (m): the top slice holding 1 % of the fullest slice's.
fn smoke_top(rho: &[f32], d: Dims, dx: f32) -> f64 {
    let slices: Vec<f64> = (0..d.ny)
        .map(|j| {
            (0..d.nz)
                .flat_map(|k| (0..d.nx).map(move |i| (i, k)))
                .map(|(i, k)| rho[d.idx(i, j, k)] as f64)
                .sum()
        })
        .collect();
    let most = slices.iter().cloned().fold(0.0, f64::max);
    slices
        .iter()
        .rposition(|&s| most > 0.0 && s > 0.01 * most)
        .map_or(0.0, |j| (j as f64 + 0.5) * dx as f64)
}

/// The spread of an exhaust along its axis at the executor's current frame.
fn axis_spread(exec: &Executor, origin: Vec3, dir: Vec3, (s0, s1): (f32, f32)) -> f64 {
    let g = &exec.sim.setup.grid;
    let pts = radii_along(
        exec.sim.merged_density(),
        g.dims,
        g.dx,
        origin - g.origin,
        dir,
        (s0, s1, 0.01),
        0.12,
    );
    slope(&pts)
}

/// Runs the four scenes and measures the table.
pub fn measure(o: &FidelityOptions) -> anyhow::Result<Fidelity> {
    anyhow::ensure!(
        o.frames >= 40,
        "the fidelity runs need --frames 40 or more (90 gives the table's frames 61-90)"
    );
    let mut jet_spread = Vec::new();
    let jet = run(o, "jet", o.frames, |f, _, exec| {
        if f == 25 || f == 40 {
            let g = &exec.sim.setup.grid;
            let rho = exec.sim.merged_density();
            let radii = median_radii(rho, g.dims, g.dx, (0.5, 0.5), (0.1, 0.4));
            jet_spread.push((f, slope(&radii), smoke_top(rho, g.dims, g.dx)));
        }
    })?;
    let mut axis = Vec::new();
    // the missile's nozzle and exhaust axis (graphs/missile.ron: 37° from the vertical)
    let missile = run(o, "missile", o.frames, |f, _, exec| {
        if f == 40 {
            let s = axis_spread(
                exec,
                Vec3::new(0.3, 0.18, 0.3328),
                Vec3::new(-0.6, -0.8, 0.0),
                (0.02, 0.10),
            );
            axis.push(("missile", f, s));
        }
    })?;
    // the rocket's exhaust points down from its rising nozzle onto the pad (top at 0.2 m)
    let rocket = run(o, "rocket", o.frames, |f, _, exec| {
        if f == 40 {
            let sim = &exec.sim;
            let t = sim.time() as f32;
            let nozzle = sim.emitters[0].position_at(t, sim.frame_time());
            let s = axis_spread(exec, nozzle, -Vec3::Y, (0.02, nozzle.y - 0.2));
            axis.push(("rocket", f, s));
        }
    })?;
    let arch = run(o, "arch", 8, |_, _, _| {})?;
    let arch_converted = arch.iter().position(|&n| n == 0).map(|i| i + 1);
    Ok(Fidelity {
        scale: o.scale,
        jet_spread,
        counts: vec![
            balance("Jet", 600.0, &jet),
            balance("Missile", 350.0, &missile),
            balance("Rocket", 520.0, &rocket),
        ],
        axis,
        arch_converted,
        arch_particles: arch.first().copied().unwrap_or(0),
    })
}

impl Fidelity {
    /// The table in Markdown, each figure beside the paper's and the target.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "Paper fidelity at scale {} (issue 27; targets: counts within 1.25x of the paper's and flat, jet spread 0.05-0.25)\n",
            self.scale
        );
        let _ = writeln!(out, "| measure | paper | gasfx | target | met |");
        let _ = writeln!(out, "|---|---|---|---|---|");
        let yes = |b: bool| if b { "yes" } else { "**no**" };
        for (f, s, top) in &self.jet_spread {
            let _ = writeln!(
                out,
                "| Jet spread, frame {f} (smoke up to {top:.2} m) | a laminar column (Fig 3 d) | {s:.3} | 0.05-0.25 | {} |",
                yes((0.05..=0.25).contains(s))
            );
        }
        for b in &self.counts {
            let _ = writeln!(
                out,
                "| {} particles, frames {}-{} | ~{} | median {} ({}-{}), {:.2}x, trend {:.2} | 0.8-1.25x, trend < 1.1 | {} |",
                b.scene,
                b.window.0,
                b.window.1,
                b.paper,
                b.median,
                b.min,
                b.max,
                b.ratio(),
                b.trend,
                yes(b.balanced())
            );
        }
        for (scene, f, s) in &self.axis {
            let _ = writeln!(
                out,
                "| {scene} exhaust spread along its axis, frame {f} | — | {s:.3} | (a round jet: ~0.1) | — |"
            );
        }
        let arch = match self.arch_converted {
            Some(f) => format!("all {} converted by frame {f}", self.arch_particles),
            None => format!(
                "{} particles, not all converted by frame 8",
                self.arch_particles
            ),
        };
        let _ = writeln!(
            out,
            "| Arch | 800 converted within 8 frames | {arch} | within 8 | {} |",
            yes(self.arch_converted.is_some())
        );
        out
    }
}
