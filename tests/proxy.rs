//! Proxies look like finals (issue 26 item 6): a `--scale 0.5` frame holds as much smoke
//! per cubic metre as the full-resolution one (`GridParams::deposit`), so it renders as
//! opaque and as bright.

use gasfx::compile;
use gasfx::graph;
use gasfx::render::{self, RenderParams};
use gasfx::runtime::Executor;

/// Mean alpha and mean luminance (premultiplied, no backdrop) of the frame `frames` of
/// `name` at `scale`, rendered at 160×90; `deposit` overrides the grid's (1: what the
/// code before did at every scale, which the figures in the test's comment compare).
fn look(name: &str, scale: f32, frames: usize, deposit: Option<f32>) -> (f64, f64) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("graphs")
        .join(format!("{name}.ron"));
    let g = graph::load_file(&path).unwrap();
    let mut s = compile::compile(&g, name, scale).unwrap();
    if let Some(d) = deposit {
        s.setup.grid.deposit = d;
    }
    let mut exec = Executor::new(s);
    for _ in 0..frames {
        exec.step().unwrap();
    }
    let mut out = exec.schedule.images[0].clone();
    out.render = RenderParams {
        width: 160,
        height: 90,
        ..out.render
    };
    let p = exec.render_passes(&out, false);
    let n = p.rgba.len() as f64;
    let alpha = p.rgba.iter().map(|c| f64::from(c[3])).sum::<f64>() / n;
    let lum = p
        .rgba
        .iter()
        .map(|c| f64::from(render::luminance(glam::Vec3::new(c[0], c[1], c[2]))))
        .sum::<f64>()
        / n;
    (alpha, lum)
}

/// Measured (session 15, 160×90, no backdrop): the Jet at frame 20, mean alpha and
/// luminance, full 0.0150 / 0.0148, proxy 0.0137 / 0.0141 (0.91× / 0.95×), and with the
/// old deposit of 1 at every scale 0.0296 / 0.0263 (1.97× / 1.77×); the explosion at frame
/// 12, full 0.054 / 0.0089, proxy 0.088 / 0.0055 (1.6× / 0.62×: its burning and expansion
/// differ at the coarser cells), old 0.285 / 0.248 (5.3× / 28×). Bounds: the Jet within
/// 15 %, the explosion within 2×; the old deposit fails both.
#[test]
fn a_half_scale_proxy_is_as_opaque_and_as_bright_as_the_final() {
    let within = |a: f64, b: f64, f: f64| a / b < f && b / a < f;
    let full = look("jet", 1.0, 20, None);
    let proxy = look("jet", 0.5, 20, None);
    assert!(
        full.0 > 1e-3 && full.1 > 1e-3,
        "the jet is in the picture: {full:?}"
    );
    assert!(
        within(full.0, proxy.0, 1.15) && within(full.1, proxy.1, 1.15),
        "jet full {full:?}, proxy {proxy:?}"
    );
    // the deposit of 1 at every scale (the code before) would fail the bound
    let old = look("jet", 0.5, 20, Some(1.0));
    assert!(!within(full.0, old.0, 1.15), "old {old:?}");
    let full = look("explosion", 1.0, 12, None);
    let proxy = look("explosion", 0.5, 12, None);
    assert!(
        within(full.0, proxy.0, 2.0) && within(full.1, proxy.1, 2.0),
        "explosion full {full:?}, proxy {proxy:?}"
    );
}

/// The factor itself: (dx_graph / dx)³, 1 as written, 1/8 at half scale.
#[test]
fn the_deposit_is_the_cell_volume_ratio() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/jet.ron");
    let g = graph::load_file(&path).unwrap();
    for (scale, want) in [(1.0, 1.0), (0.5, 0.125), (2.0, 8.0)] {
        let s = compile::compile(&g, "jet", scale).unwrap();
        assert!((s.setup.grid.deposit - want).abs() < 1e-6 * want, "{scale}");
    }
}
