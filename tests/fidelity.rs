//! The paper's pictures as measured properties: the hybrid jet of Fig 3 (d) is a column
//! (its smoke widens with height like a round jet, 0.1 per unit height, not a fan), on a
//! half-resolution proxy that keeps the full resolution's speeds and substep count.

mod common;

use gasfx::compile;
use gasfx::edit::set_param;
use gasfx::graph::{self, ParamValue};
use gasfx::runtime::Executor;

/// Mass-median radius of each horizontal slice of `density` about the vertical axis
/// through (ax, az), with the slice's height, for slices between y0 and y1 (metres).
fn median_radii(
    density: &[f32],
    d: gasfx::sim::Dims,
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
        let mass: f64 = cells.iter().map(|c| c.1 as f64).sum();
        if mass <= 1e-9 * total {
            continue;
        }
        cells.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut acc = 0.0;
        let r = cells
            .iter()
            .find(|c| {
                acc += c.1 as f64;
                acc >= 0.5 * mass
            })
            .map_or(0.0, |c| c.0);
        out.push((y as f64, r as f64));
    }
    out
}

/// Least-squares slope of r against y.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (sy, sr) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (my, mr) = (sy / n, sr / n);
    let num: f64 = points.iter().map(|p| (p.0 - my) * (p.1 - mr)).sum();
    let den: f64 = points.iter().map(|p| (p.0 - my).powi(2)).sum();
    num / den
}

#[test]
fn the_hybrid_jet_is_a_column_that_widens_like_a_round_jet_not_a_fan() {
    let mut g = graph::load_file(&common::graph_path("jet")).unwrap();
    // half resolution: dx doubles, so thresholds in cells halve to keep the speeds in m/s
    // and the substep count K of the full-resolution run
    set_param(&mut g, "converter", "threshold", ParamValue::Float(3.5)).unwrap();
    set_param(&mut g, "sph", "substep_cells", ParamValue::Float(2.5)).unwrap();
    let s = compile::compile(&g, "jet", 0.5).unwrap();
    assert_eq!(s.setup.substeps, 3, "the proxy keeps K");
    let (d, dx) = (s.setup.grid.dims, s.setup.grid.dx);
    let mut exec = Executor::new(s);
    for _ in 0..20 {
        exec.step().unwrap();
    }
    let rho = exec.sim.merged_density();
    let radii = median_radii(rho, d, dx, (0.5, 0.5), (0.1, 0.4));
    assert!(
        radii.len() >= 15,
        "smoke in the slices 0.1-0.4 m: {radii:?}"
    );
    let spread = slope(&radii);
    // measured 0.084 with this code; the fan of the code before gave 1.37
    assert!(
        (0.02..0.25).contains(&spread),
        "the jet's radius grows {spread:.3} per unit height: {radii:?}"
    );
    // and it has risen: smoke above 0.6 m by frame 20
    let top = (0..d.ny)
        .rev()
        .find(|&j| (0..d.nz).any(|k| (0..d.nx).any(|i| rho[d.idx(i, j, k)] > 1e-4)))
        .map_or(0.0, |j| (j as f32 + 0.5) * dx);
    assert!(top > 0.6, "the jet's smoke reaches {top} m");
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
