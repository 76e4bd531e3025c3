//! EXR frames for compositing: read back by the `exr` crate and by OpenEXR's own
//! `exrheader` (Debian's openexr), checked against the PNG preview of the same frame.

// pixel loops read the same index of several channels
#![allow(clippy::needless_range_loop)]

mod common;

use common::{assert_success, graph, run};
use exr::prelude::*;
use std::collections::HashMap;
use std::path::Path;

/// Runs the explosion at half scale to frame 4, its image output set to `format` (at a
/// quarter its fireball is a few cells wide and shows no flame).
fn frame(out: &Path, set: &[&str]) {
    let mut a = vec![
        "run".to_string(),
        graph("explosion"),
        "--scale".into(),
        "0.5".into(),
        "--frames".into(),
        "1-4".into(),
        "--quiet".into(),
        "--no-checkpoints".into(),
        "--out".into(),
        out.to_str().unwrap().into(),
    ];
    for s in set {
        a.push("--set".into());
        a.push(s.to_string());
    }
    assert_success(&run(&a));
}

/// Channels by name (as f32), the size, and each channel's stored type.
type Channels = (
    HashMap<String, Vec<f32>>,
    (usize, usize),
    HashMap<String, SampleType>,
);

/// Every channel of the EXR as f32, by name, and the size.
fn channels(path: &Path) -> Channels {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .unwrap();
    let layer = image.layer_data;
    let size = (layer.size.width(), layer.size.height());
    let mut out = HashMap::new();
    let mut types = HashMap::new();
    for c in &layer.channel_data.list {
        out.insert(c.name.to_string(), c.sample_data.values_as_f32().collect());
        let ty = match c.sample_data {
            FlatSamples::F16(_) => SampleType::F16,
            FlatSamples::F32(_) => SampleType::F32,
            FlatSamples::U32(_) => SampleType::U32,
        };
        types.insert(c.name.to_string(), ty);
    }
    (out, size, types)
}

#[test]
fn exr_frames_are_linear_premultiplied_and_match_the_png() {
    let dir = tempfile::tempdir().unwrap();
    let (png_dir, exr_dir, cut_dir) = (
        dir.path().join("png"),
        dir.path().join("exr"),
        dir.path().join("cut"),
    );
    frame(&png_dir, &[]);
    frame(&exr_dir, &["output.format=\"exr\""]);
    frame(
        &cut_dir,
        &["output.format=\"exr\"", "output.backdrop=false"],
    );
    let png = image::open(png_dir.join("frames/beauty.0004.png"))
        .unwrap()
        .to_rgb8();
    let (c, (w, h), types) = channels(&exr_dir.join("frames/beauty.0004.exr"));
    assert_eq!((w as u32, h as u32), png.dimensions());
    let mut names: Vec<&str> = c.keys().map(String::as_str).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "A",
            "B",
            "G",
            "R",
            "Z",
            "direct.B",
            "direct.G",
            "direct.R",
            "emission.B",
            "emission.G",
            "emission.R"
        ]
    );
    assert_eq!(types["R"], SampleType::F16);
    assert_eq!(types["Z"], SampleType::F32);
    // with the backdrop: opaque everywhere, and the tone-mapped beauty is the PNG
    let mut worst = 0;
    for i in 0..w * h {
        assert_eq!(c["A"][i], 1.0);
        let rgb = glam::Vec3::new(c["R"][i], c["G"][i], c["B"][i]);
        let want = png.as_raw()[3 * i..3 * i + 3].to_vec();
        let got = gasfx::render::encode(rgb);
        for a in 0..3 {
            worst = worst.max((got[a] as i32 - want[a] as i32).abs());
        }
    }
    assert!(
        worst <= 2,
        "EXR beauty tone-mapped differs from the PNG by {worst}/255"
    );
    // the fireball emits: the emission pass is lit, and never brighter than the beauty
    let lit = (0..w * h).filter(|&i| c["emission.R"][i] > 0.05).count();
    assert!(lit > 50, "{lit} pixels emit");
    for i in 0..w * h {
        assert!(c["emission.R"][i] <= c["R"][i] * 1.01 + 1e-3, "pixel {i}");
        assert!(c["direct.G"][i] <= c["G"][i] * 1.01 + 1e-3, "pixel {i}");
    }
    // without the backdrop: the sky is transparent black, the gas premultiplied (over
    // nothing, a pixel is only the light the gas scatters and emits)
    let (k, _, _) = channels(&cut_dir.join("frames/beauty.0004.exr"));
    assert_eq!(
        (k["A"][0], k["R"][0], k["G"][0], k["B"][0]),
        (0.0, 0.0, 0.0, 0.0),
        "top-left corner is sky"
    );
    assert_eq!(k["Z"][0], gasfx::render::FAR_DEPTH);
    let mut gas = 0;
    for i in 0..w * h {
        let a = k["A"][i];
        assert!((0.0..=1.0).contains(&a), "alpha {a}");
        if a > 0.01 && a < 0.999 {
            gas += 1;
            // the gas sits 1.5-3 m from the camera
            assert!((1.0..3.5).contains(&k["Z"][i]), "depth {}", k["Z"][i]);
        }
        if a == 0.0 {
            // nothing covers it: what is there is light emitted by the gas (additive)
            for ch in ["R", "G", "B"] {
                let e = k[&format!("emission.{ch}")][i];
                assert!((k[ch][i] - e).abs() <= 1e-3 * e.max(1e-3), "pixel {i} {ch}");
            }
        }
    }
    assert!(gas > 100, "{gas} partly covered pixels");
}

/// OpenEXR's own reader. CI installs Debian's openexr and sets GASFX_REQUIRE_EXRHEADER=1.
#[test]
fn openexr_reads_our_frames() {
    if std::process::Command::new("exrheader").output().is_err() {
        assert!(
            std::env::var("GASFX_REQUIRE_EXRHEADER").is_err(),
            "exrheader is required but not installed"
        );
        eprintln!("exrheader not installed: skipped (apt-get install openexr)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    frame(dir.path(), &["output.format=\"exr\""]);
    let o = std::process::Command::new("exrheader")
        .arg(dir.path().join("frames/beauty.0004.exr"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for want in [
        "R, 16-bit floating-point",
        "A, 16-bit floating-point",
        "Z, 32-bit floating-point",
        "emission.R",
        "direct.B",
        "zip",
    ] {
        assert!(text.contains(want), "`{want}` not in\n{text}");
    }
}
