//! Golden runs: every shipped graph, at a reduced `--scale`, for a few frames; the
//! per-frame stats are compared with reviewed snapshots under tests/snapshots.
//!
//! Tolerances are stated by rounding before the comparison: counts exact; smoke total,
//! kinetic energy and momentum to 4 significant digits; max divergence to 2 significant
//! digits. Update after an intended change with `INSTA_UPDATE=always cargo test --test
//! golden` (or `cargo insta review`) and review the diff of the .snap files.

use gasfx::compile;
use gasfx::graph;
use gasfx::runtime::Executor;
use serde_json::json;
use std::path::Path;

fn sig(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32 + 1 - digits;
    let f = 10f64.powi(e);
    let r = (x / f).round() * f;
    // print cleanly: go through a decimal string of the rounded value
    format!("{r:.*e}", (digits - 1) as usize).parse().unwrap()
}

fn golden(name: &str, scale: f32, frames: usize) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("graphs")
        .join(format!("{name}.ron"));
    let g = graph::load_file(&path).unwrap();
    let s = compile::compile(&g, name, scale).unwrap();
    let tolerance = s.setup.grid.pressure.tolerance;
    assert!(tolerance <= 2e-5, "{name}: tolerance {tolerance}");
    let mut exec = Executor::new(s);
    let mut out = Vec::new();
    for _ in 0..frames {
        let r = exec.step().unwrap();
        // the true residual reaches what the graph asks (1e-5 but for the explosion)
        assert!(
            r.pressure_residual <= tolerance,
            "{name}: residual {} above {tolerance}",
            r.pressure_residual
        );
        out.push(json!({
            "frame": r.frame,
            "particles": r.particles,
            "emitted": r.emitted,
            "converted": r.converted,
            "lost": r.lost,
            "smoke_total": sig(r.smoke_total, 4),
            "kinetic_energy": sig(r.kinetic_energy, 4),
            "momentum": r.momentum.map(|m| sig(m, 4)),
            "max_divergence": sig(r.max_divergence, 2),
        }));
    }
    json!(out)
}

macro_rules! golden_test {
    ($name:ident, $scale:expr, $frames:expr) => {
        #[test]
        fn $name() {
            insta::assert_json_snapshot!(golden(stringify!($name), $scale, $frames));
        }
    };
}

golden_test!(jet, 0.25, 5);
golden_test!(jet_grid_150, 0.25, 4);
golden_test!(jet_grid_450, 0.25, 4);
golden_test!(jet_grid_450_dt90, 0.25, 4);
golden_test!(missile, 0.25, 5);
golden_test!(arch, 0.5, 8);
golden_test!(arch_divergence, 0.5, 4);
golden_test!(rocket, 0.25, 5);
golden_test!(smokestack, 0.5, 6);
golden_test!(explosion, 0.5, 6);
golden_test!(missile_fire, 0.25, 5);
golden_test!(rocket_fire, 0.25, 5);
golden_test!(rocket_body, 0.25, 5);
golden_test!(flyby, 0.25, 8);
golden_test!(missile_tube, 0.5, 5);
golden_test!(jet_sparse, 0.25, 8);
golden_test!(two_plumes, 0.25, 8);

#[test]
fn every_shipped_graph_has_a_golden_test() {
    let src = std::fs::read_to_string(file!()).unwrap();
    for e in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs")).unwrap() {
        let p = e.unwrap().path();
        let stem = p.file_stem().unwrap().to_str().unwrap().to_string();
        assert!(
            src.contains(&format!("golden_test!({stem},")),
            "graphs/{stem}.ron has no golden test"
        );
    }
}
