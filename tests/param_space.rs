//! Every accepted parameter value either runs or is refused with a message that names
//! the parameter, never a panic and never a non-finite state passed on (issue 27 item 3).
//!
//! For every node kind in the shipped graphs and every numeric parameter of it (float,
//! integer, vector), on a small proxy (`--scale 0.125`) of the first shipped graph that
//! holds that kind: the two ends of its accepted range and `PARAM_CASES` random values
//! inside it (log-uniform where the range spans decades), each set alone, compiled and
//! stepped `STEPS` frames. A step may stop with a `SimError` (the solver's own check for
//! non-finite fields, which names the stage and the field); a step that returns must
//! leave finite figures. For the render node's and the image output's parameters the
//! last frame is rendered too (at 64×36 but when the size is what is tried), and its
//! linear passes must be finite.
//!
//! The ends of the parameters whose cost grows with their value (cells, particles,
//! iterations, substeps, pixels: `HEAVY`) are run only with `PARAM_HEAVY=1`: a 1024³ grid
//! or a burst of 10⁷ particles is accepted and runs, but for minutes. The long run:
//!
//!     PARAM_CASES=1000 PARAM_HEAVY=1 cargo test --release --test param_space -- --nocapture
//!
//! or in parts, each with its own `PARAM_SEED=1, 2, …` (other random values; the ends
//! are tried by every part).

mod common;

use gasfx::compile;
use gasfx::edit::set_param;
use gasfx::graph::{self, Graph, ParamKind, ParamValue};
use gasfx::runtime::Executor;
use rand::{Rng, SeedableRng};
use std::panic::{AssertUnwindSafe, catch_unwind};

const SCALE: f32 = 0.125;
const STEPS: usize = 2;

/// (node kind, parameter) whose value sets the cost: their upper ends run with
/// PARAM_HEAVY=1 only.
const HEAVY: &[(&str, &str)] = &[
    ("emitter", "burst"),
    ("emitter", "rate"),
    ("grid", "resolution"),
    ("grid", "steps_per_frame"),
    ("grid", "pressure_max_iterations"),
    ("sph", "min_substeps"),
    ("sph", "max_substeps"),
    ("turbulence", "modes"),
    ("render", "width"),
    ("render", "height"),
    ("mesh", "voxel"),
];

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The shipped graphs, by name, in file order.
fn shipped() -> Vec<(String, Graph)> {
    let mut files: Vec<_> = std::fs::read_dir(common::repo_path("graphs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let g = graph::load_file(&p).unwrap_or_else(|e| panic!("{e}"));
            (p.file_stem().unwrap().to_string_lossy().into_owned(), g)
        })
        .collect()
}

/// A value in [lo, hi]: log-uniform where both ends are positive and far apart.
fn draw(rng: &mut rand_pcg::Pcg64, lo: f64, hi: f64) -> f64 {
    if lo > 0.0 && hi / lo > 100.0 {
        (lo.ln() + rng.random::<f64>() * (hi.ln() - lo.ln())).exp()
    } else {
        lo + rng.random::<f64>() * (hi - lo)
    }
}

/// The values tried for one parameter: its ends, then `random` draws.
fn values(
    kind: &ParamKind,
    heavy: bool,
    random: usize,
    rng: &mut rand_pcg::Pcg64,
) -> Vec<ParamValue> {
    let mut out = Vec::new();
    match *kind {
        ParamKind::Float { min, max } => {
            out.push(ParamValue::Float(min));
            if !heavy {
                out.push(ParamValue::Float(max));
            }
            let top = if heavy {
                min + (max - min).min(1.0)
            } else {
                max
            };
            out.extend((0..random).map(|_| ParamValue::Float(draw(rng, min, top))));
        }
        ParamKind::Int { min, max } => {
            out.push(ParamValue::Int(min));
            let top = if heavy { max.min(min + 64) } else { max };
            if !heavy {
                out.push(ParamValue::Int(max));
            }
            out.extend(
                (0..random)
                    .map(|_| ParamValue::Int(draw(rng, min as f64, top as f64).round() as i64)),
            );
        }
        ParamKind::Vec3 { min, max } => {
            out.push(ParamValue::Vec3([min; 3]));
            out.push(ParamValue::Vec3([max; 3]));
            out.extend(
                (0..random).map(|_| ParamValue::Vec3([0; 3].map(|_: i32| draw(rng, min, max)))),
            );
        }
        ParamKind::Int3 { min, max } => {
            out.push(ParamValue::Int3([min; 3]));
            let top = if heavy { max.min(64) } else { max };
            if !heavy {
                out.push(ParamValue::Int3([max; 3]));
            }
            out.extend((0..random).map(|_| {
                ParamValue::Int3(
                    [0; 3].map(|_: i32| draw(rng, min as f64, top as f64).round() as i64),
                )
            }));
        }
        _ => {}
    }
    out
}

/// What one case did.
enum Outcome {
    Ran,
    Refused,
    Stopped,
}

/// Sets `node.param = value` on a copy of `g`, compiles it at the proxy scale and steps
/// it. Err: what broke the contract (a refusal that does not name the parameter, a
/// non-finite figure passed on); a panic is caught by the caller.
fn case(
    g: &Graph,
    file: &str,
    node: &str,
    param: &str,
    value: &ParamValue,
) -> Result<Outcome, String> {
    let mut g = g.clone();
    if let Err(e) = set_param(&mut g, node, param, value.clone()) {
        return if e.0.contains(param) {
            Ok(Outcome::Refused)
        } else {
            Err(format!("refused without naming the parameter: {e}"))
        };
    }
    let s = match compile::compile(&g, file, SCALE) {
        Ok(s) => s,
        Err(e) => {
            let text = e.to_string();
            return if e.param.as_deref() == Some(param) || text.contains(param) {
                Ok(Outcome::Refused)
            } else {
                Err(format!(
                    "compile refused without naming the parameter: {text}"
                ))
            };
        }
    };
    let mut exec = Executor::new(s);
    for _ in 0..STEPS {
        match exec.step() {
            Ok(r) => {
                let figures = [
                    r.smoke_total,
                    r.kinetic_energy,
                    r.max_divergence,
                    r.pressure_residual,
                ];
                if figures.iter().any(|x| !x.is_finite())
                    || r.momentum.iter().any(|x| !x.is_finite())
                {
                    return Err(format!(
                        "frame {} passed on non-finite figures: {r:?}",
                        r.frame
                    ));
                }
            }
            Err(_) => return Ok(Outcome::Stopped),
        }
    }
    // the render node's and the image output's parameters are tried by rendering the
    // last frame (64×36 unless the size is what is tried): finite linear passes
    let kind = g.node(node).map(|n| n.kind.clone()).unwrap_or_default();
    if kind == "render" || kind == "image_output" {
        for out in &exec.schedule.images {
            let mut out = out.clone();
            if param != "width" && param != "height" {
                (out.render.width, out.render.height) = (64, 36);
            }
            let passes = exec.render_passes(&out, true);
            let finite = passes.rgba.iter().flatten().all(|x| x.is_finite())
                && passes.depth.iter().all(|x| !x.is_nan());
            if !finite {
                return Err("the render passed on non-finite pixels".into());
            }
        }
    }
    Ok(Outcome::Ran)
}

#[test]
fn every_accepted_parameter_value_runs_or_is_refused_by_name() {
    let random = env_usize("PARAM_CASES", 1);
    let heavy_on = std::env::var_os("PARAM_HEAVY").is_some();
    // PARAM_SEED draws other random values (the ends are the same): runs with several
    // seeds add up to the long run in parts
    let seed = 27 + env_usize("PARAM_SEED", 0) as u64;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let graphs = shipped();
    let mut seen = std::collections::BTreeSet::new();
    let (mut ran, mut refused, mut stopped, mut failures) = (0, 0, 0, Vec::new());
    let mut slowest = (0.0f64, String::new());
    let start = std::time::Instant::now();
    for (file, g) in &graphs {
        for n in &g.nodes {
            if !seen.insert(n.kind.clone()) {
                continue; // the first graph with a kind stands for it
            }
            let spec = graph::find_spec(&n.kind).unwrap();
            for p in &spec.params {
                let heavy = !heavy_on && HEAVY.contains(&(n.kind.as_str(), p.name));
                for v in values(&p.kind, heavy, random, &mut rng) {
                    let what = format!("{file}: {}.{} = {v:?}", n.id, p.name);
                    let t = std::time::Instant::now();
                    let r = catch_unwind(AssertUnwindSafe(|| case(g, file, &n.id, p.name, &v)));
                    match r {
                        Ok(Ok(Outcome::Ran)) => ran += 1,
                        Ok(Ok(Outcome::Refused)) => refused += 1,
                        Ok(Ok(Outcome::Stopped)) => stopped += 1,
                        Ok(Err(e)) => failures.push(format!("{what}: {e}")),
                        Err(_) => failures.push(format!("{what}: panicked")),
                    }
                    let secs = t.elapsed().as_secs_f64();
                    if secs > slowest.0 {
                        slowest = (secs, what);
                    }
                }
            }
        }
    }
    eprintln!(
        "seed {seed}, {random} random values a parameter: {} node kinds; cases: {ran} ran, {refused} refused by name, {stopped} stopped by the solver's check, {} broke the contract; {:.0} s, slowest {:.2} s ({})",
        seen.len(),
        failures.len(),
        start.elapsed().as_secs_f64(),
        slowest.0,
        slowest.1
    );
    assert!(seen.len() >= 20, "node kinds covered: {seen:?}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
