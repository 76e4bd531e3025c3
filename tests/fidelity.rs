//! The paper's pictures as measured properties (src/fidelity.rs): the hybrid jet of Fig 3
//! (d) is a column (its smoke widens with height like a round jet, 0.1 per unit height,
//! not a fan), the particle counts balance, on a half-resolution proxy that keeps the
//! full resolution's speeds and substep count.

mod common;

use gasfx::compile;
use gasfx::edit::set_param;
use gasfx::fidelity::{FidelityOptions, measure};
use gasfx::graph::{self, ParamValue};
use gasfx::runtime::Executor;

/// `gasfx bench --fidelity` on a half-resolution proxy (speeds and substeps kept): the
/// Jet is a column that has risen (the fan of the code before the jet fix widened 1.37
/// per unit height), every particle count levels off (the Rocket's, held against the
/// speed over the ground, climbed with the rocket's height: 995 at full resolution, 1.9×
/// the paper's) and the Arch is on the grid within 8 frames. Proxy counts sit below full
/// resolution's (a proxy cell of mass m_g holds 8× the volume, so the gas catches up
/// with its particles sooner): measured 218 / 196 / 325 against 570 / 381 / 500.
#[test]
fn the_paper_scenes_keep_their_shape_and_balance_on_a_proxy() {
    let graphs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs");
    let f = measure(&FidelityOptions {
        graphs_dir: &graphs,
        scale: 0.5,
        frames: 45,
    })
    .unwrap();
    let table = f.table();
    assert_eq!(f.jet_spread.len(), 2, "{table}");
    for &(frame, spread, top) in &f.jet_spread {
        // measured 0.038 and 0.047
        assert!((0.02..0.25).contains(&spread), "frame {frame}: {table}");
        assert!(
            top > 0.6,
            "frame {frame}: the smoke reaches {top} m\n{table}"
        );
    }
    for b in &f.counts {
        assert!(b.trend < 1.1, "{} still climbs: {table}", b.scene);
        assert!((0.25..1.25).contains(&b.ratio()), "{}: {table}", b.scene);
    }
    assert!(f.arch_converted.is_some_and(|n| n <= 8), "{table}");
    assert_eq!(f.arch_particles, 800, "{table}");
}

/// The SPH step obeys the force and the Courant condition within MAX_SPH_ITERATIONS a
/// substep; where a stiff pressure constant asks for more, the frame counts the longer
/// iterations and warns, instead of silently stepping past the stable step. The shipped
/// Jet stays within the cap.
#[test]
fn an_sph_step_past_its_stable_step_is_counted_and_warned() {
    let frames = |kp: f64, n: usize| {
        let mut g = graph::load_file(&common::graph_path("jet")).unwrap();
        set_param(&mut g, "sph", "kp", ParamValue::Float(kp)).unwrap();
        let mut exec = Executor::new(compile::compile(&g, "jet", 0.25).unwrap());
        (0..n).map(|_| exec.step().unwrap()).collect::<Vec<_>>()
    };
    for r in frames(1.0, 3) {
        assert_eq!(r.sph_capped, 0, "{r:?}");
        assert!(r.warnings().is_empty(), "{:?}", r.warnings());
    }
    // a sound speed of 100: the Courant step is far below the substep / 16
    let stiff = frames(1e4, 1);
    let last = stiff.last().unwrap();
    assert!(last.sph_capped > 0, "{last:?}");
    assert!(
        last.warnings().iter().any(|w| w.contains("stable step")),
        "{:?}",
        last.warnings()
    );
}
