//! Flipbooks (issue 28 item 1): the shipped explosion's `flipbook_output` written by a
//! job, its atlas framed so that the effect never leaves a tile, and its motion vectors
//! worth having: blending by them predicts the next tile, and the frame between two
//! tiles, better than a cross-fade.

mod common;

use common::{assert_success, graph_path, run};
use gasfx::flipbook::{self, Snapshot};
use gasfx::runtime::{self, Executor, Job, Resume};
use gasfx::schedule::{FlipbookOutput, Schedule};

fn explosion(scale: f32) -> Schedule {
    let g = gasfx::graph::load_file(&graph_path("explosion")).unwrap();
    gasfx::compile::compile(&g, "explosion", scale).unwrap()
}

/// The shipped explosion's flipbook node, cut to frames `first..=last` every `step` in
/// tiles of `tile`² pixels (one sample a pixel: these are tests, not pictures).
fn small(s: &mut Schedule, (first, last, step): (i64, i64, i64), tile: u32) -> FlipbookOutput {
    let f = &mut s.flipbooks[0];
    (f.first, f.last, f.step) = (first, last, step);
    let (c, r) = gasfx::schedule::layout(f.tiles() as u32);
    (f.columns, f.rows, f.tile, f.samples) = (c, r, (tile, tile), 1);
    f.clone()
}

fn rgba(path: &std::path::Path) -> image::RgbaImage {
    image::open(path).unwrap().to_rgba8()
}

#[test]
fn a_job_writes_the_atlases_and_sidecar_framing_the_effect_in_every_tile() {
    let mut s = explosion(0.5);
    let fb = small(&mut s, (1, 13, 3), 64);
    assert_eq!(
        (fb.columns, fb.rows),
        (3, 2),
        "5 tiles in a near-square layout"
    );
    let dir = tempfile::tempdir().unwrap();
    let mut exec = Executor::new(s);
    let job = Job {
        out_dir: dir.path().to_path_buf(),
        frames: (1, 13),
        render: true,
        checkpoints: None,
        resume: Resume::Fresh,
        break_lock: false,
    };
    let summary =
        runtime::run_job(&mut exec, &job, |_| std::ops::ControlFlow::Continue(())).unwrap();
    assert!(summary.skipped.is_empty(), "{:?}", summary.skipped);
    let fdir = dir.path().join("flipbooks");
    let names: Vec<String> = summary.flipbooks[0]
        .files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "explosion.png",
            "explosion_motion.png",
            "explosion_emissive.png",
            "explosion.json"
        ]
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fdir.join("explosion.json")).unwrap())
            .unwrap();
    assert_eq!(meta["columns"], 3);
    assert_eq!(meta["rows"], 2);
    assert_eq!(meta["tiles"], 5);
    assert_eq!(meta["frames"], serde_json::json!([1, 4, 7, 10, 13]));
    assert_eq!(meta["alpha"], "straight");
    let scale = meta["motion"]["scale"].as_f64().unwrap();
    assert!(
        scale > 1e-4 && scale < 1.0,
        "motion scale {scale} tile/step"
    );

    let img = rgba(&fdir.join("explosion.png"));
    assert_eq!(img.dimensions(), (192, 128));
    let motion = image::open(fdir.join("explosion_motion.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(motion.dimensions(), (192, 128));
    let emissive = image::open(fdir.join("explosion_emissive.png"))
        .unwrap()
        .to_rgb8();
    // the fireball of frames 4 and 7 glows; the unused sixth tile is empty
    let glow = |t: u32| {
        let (x0, y0) = ((t % 3) * 64, (t / 3) * 64);
        (0..64 * 64)
            .map(|i| {
                emissive
                    .get_pixel(x0 + i % 64, y0 + i / 64)
                    .0
                    .iter()
                    .map(|&v| u32::from(v))
                    .sum::<u32>()
            })
            .max()
            .unwrap()
    };
    assert!(glow(1) > 60, "frame 4's fireball emits: {}", glow(1));
    for t in 0..6u32 {
        let (x0, y0) = ((t % 3) * 64, (t / 3) * 64);
        let alpha = |x: u32, y: u32| img.get_pixel(x0 + x, y0 + y).0[3];
        let covered = (0..64 * 64).filter(|i| alpha(i % 64, i / 64) > 2).count();
        if t == 5 {
            assert_eq!(covered, 0, "the sixth tile holds no frame");
            continue;
        }
        assert!(covered > 20, "tile {t} shows the effect ({covered} px)");
        // never leaves its tile: the outermost ring of pixels is clear (the margin is
        // 5 % of 64 px, three pixels)
        let edge = (0..64).flat_map(|i| [(i, 0), (i, 63), (0, i), (63, i)]);
        let worst = edge.map(|(x, y)| alpha(x, y)).max().unwrap();
        assert!(worst <= 3, "tile {t}: alpha {worst} on its border");
    }
    // the effect fills the tiles: over the range, the covered pixels reach within 15 %
    // of the edges on some side (the camera is not left far away)
    let reach = (0..5u32)
        .map(|t| {
            let (x0, y0) = ((t % 3) * 64, (t / 3) * 64);
            let rows: Vec<u32> = (0..64)
                .filter(|&y| (0..64).any(|x| img.get_pixel(x0 + x, y0 + y).0[3] > 2))
                .collect();
            rows.last().unwrap() - rows.first().unwrap() + 1
        })
        .max()
        .unwrap();
    assert!(reach >= 45, "the tallest tile spans {reach} of 64 rows");
    // the motion atlas is 0.5-centred (128) where nothing moves
    assert_eq!(motion.get_pixel(191, 127).0[..2], [128, 128]);

    // a client: docs/flipbook_play.py decodes the files as the JSON says and finds every
    // tile carried by its motion vectors nearer the next than unwarped
    let script = common::repo_path("docs/flipbook_play.py");
    let strip = dir.path().join("strip.png");
    let o = std::process::Command::new("/usr/bin/python3")
        .arg(&script)
        .arg(fdir.join("explosion.json"))
        .args(["--check", "--tile", "1", "--out"])
        .arg(&strip)
        .output();
    match o {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            assert_eq!(text.lines().count(), 4, "{text}");
            assert_eq!(
                image::open(&strip).unwrap().to_rgb8().dimensions(),
                (5 * 64, 64)
            );
        }
        Ok(o) if !String::from_utf8_lossy(&o.stderr).contains("No module named 'numpy'") => {
            panic!(
                "flipbook_play.py: {}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            )
        }
        _ => {
            assert!(
                std::env::var("GASFX_REQUIRE_NUMPY").is_err(),
                "python3-numpy is required but not installed"
            );
            eprintln!(
                "numpy not installed for /usr/bin/python3: skipped (apt-get install python3-numpy)"
            );
        }
    }
}

#[test]
fn motion_vectors_predict_the_next_tile_and_the_frame_between_better_than_a_crossfade() {
    // frames 8, 9 and 10 of the half-resolution explosion (the fireball rising and
    // rolling), with one camera
    let mut s = explosion(0.5);
    let fb = small(&mut s, (8, 10, 2), 96);
    let frame_time = s.setup.grid.dt;
    let mut exec = Executor::new(s);
    let mut snaps = Vec::new();
    while exec.frame() < 10 {
        exec.step().unwrap();
        if exec.frame() >= 8 {
            snaps.push(Snapshot::take(&exec, &fb));
        }
    }
    let (camera, tiles) = flipbook::tiles(&fb, &[snaps[0].clone(), snaps[2].clone()], frame_time);
    let truth = flipbook::render_tile(&snaps[1], None, &camera, 0.0, false)
        .passes
        .rgba;
    let (a, b) = (&tiles[0], &tiles[1]);
    assert!(a.motion.iter().any(|m| m[0].abs() + m[1].abs() > 1e-3));
    let next = &b.passes.rgba;
    let still = flipbook::difference(&a.passes.rgba, next);
    let warped = flipbook::difference(&flipbook::warp(a, 1.0), next);
    assert!(
        warped < 0.9 * still,
        "tile k carried by its motion is nearer tile k+1 ({warped:.5}) than tile k is ({still:.5})"
    );
    let crossfade: Vec<[f32; 4]> = a
        .passes
        .rgba
        .iter()
        .zip(next)
        .map(|(x, y)| std::array::from_fn(|c| 0.5 * (x[c] + y[c])))
        .collect();
    let fade = flipbook::difference(&crossfade, &truth);
    let blend = flipbook::difference(&flipbook::play(a, b, 0.5), &truth);
    eprintln!(
        "next tile: still {still:.5}, warped {warped:.5}; frame between: cross-fade {fade:.5}, motion blend {blend:.5}"
    );
    assert!(
        blend < 0.95 * fade,
        "halfway, the motion blend is nearer the true frame 9 ({blend:.5}) than a cross-fade ({fade:.5})"
    );
}

#[test]
fn flipbooks_are_the_same_bits_on_any_thread_count_and_loop() {
    let mut s = explosion(0.5);
    let mut fb = small(&mut s, (2, 8, 2), 48);
    let frame_time = s.setup.grid.dt;
    let mut exec = Executor::new(s);
    let mut snaps = Vec::new();
    while exec.frame() < 8 {
        exec.step().unwrap();
        if fb.frames().contains(&exec.frame()) {
            snaps.push(Snapshot::take(&exec, &fb));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let write = |threads: usize, fb: &FlipbookOutput, sub: &str| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let out = dir.path().join(sub);
        pool.install(|| flipbook::write(fb, &snaps, frame_time, &out))
            .unwrap();
        [
            "explosion.png",
            "explosion_motion.png",
            "explosion_emissive.png",
        ]
        .map(|f| std::fs::read(out.join("flipbooks").join(f)).unwrap())
    };
    assert!(
        write(1, &fb, "one") == write(2, &fb, "two"),
        "1 and 2 threads differ"
    );
    // a loop of one frame folds frame 8 into frame 2: three tiles, the first a mix
    fb.loop_frames = 1;
    let (_, looped) = flipbook::tiles(&fb, &snaps, frame_time);
    let (_, plain) = flipbook::tiles(
        &FlipbookOutput {
            loop_frames: 0,
            ..fb.clone()
        },
        &snaps,
        frame_time,
    );
    assert_eq!(looped.len(), 3);
    let mid: Vec<[f32; 4]> = plain[0]
        .passes
        .rgba
        .iter()
        .zip(&plain[3].passes.rgba)
        .map(|(x, y)| std::array::from_fn(|c| 0.5 * (x[c] + y[c])))
        .collect();
    assert!(flipbook::difference(&looped[0].passes.rgba, &mid) < 1e-6);
    assert!(flipbook::difference(&looped[1].passes.rgba, &plain[1].passes.rgba) < 1e-9);

    // normals face the viewer and turn out toward the edges of the fireball
    let (_, lit) = flipbook::tiles(
        &FlipbookOutput {
            normals: true,
            ..fb.clone()
        },
        &snaps,
        frame_time,
    );
    let t = &lit[2];
    let (w, h) = (t.passes.width as usize, t.passes.height as usize);
    let covered: Vec<usize> = (0..w * h).filter(|&i| t.passes.rgba[i][3] > 0.2).collect();
    let mean = |f: &dyn Fn(usize) -> bool, a: usize| {
        let v: Vec<f32> = covered
            .iter()
            .filter(|&&i| f(i))
            .map(|&i| t.normal[i][a])
            .collect();
        v.iter().sum::<f32>() / v.len().max(1) as f32
    };
    let cx = covered.iter().map(|i| i % w).sum::<usize>() / covered.len();
    let (left, right) = (mean(&|i| i % w < cx, 0), mean(&|i| i % w > cx, 0));
    assert!(mean(&|_| true, 2) > 0.3, "normals face the camera");
    assert!(
        left < -0.05 && right > 0.05,
        "x of the normals: left {left}, right {right}"
    );

    // EXR: the linear atlas with its layers, the size of the PNG's
    let exr = FlipbookOutput {
        exr: true,
        normals: true,
        loop_frames: 0,
        ..fb.clone()
    };
    let out = dir.path().join("exr");
    let files = flipbook::write(&exr, &snaps, frame_time, &out).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "explosion.exr",
            "explosion_motion.png",
            "explosion_emissive.png",
            "explosion_normal.png",
            "explosion.json"
        ]
    );
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(out.join("flipbooks/explosion.exr"))
        .unwrap();
    let layer = image.layer_data;
    assert_eq!((layer.size.width(), layer.size.height()), (2 * 48, 2 * 48));
    let chans: Vec<String> = layer
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    for c in ["A", "B", "G", "R", "emission.R", "Z"] {
        assert!(chans.iter().any(|n| n == c), "{c} in {chans:?}");
    }
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("flipbooks/explosion.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(meta["alpha"], "premultiplied");
    assert_eq!(meta["color_space"], "linear");
}

#[test]
fn the_cli_adds_a_flipbook_and_refuses_one_that_cannot_fit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("jet");
    let o = run(&[
        "run",
        graph_path("jet").to_str().unwrap(),
        "--scale",
        "0.25",
        "--frames",
        "1-4",
        "--flipbook",
        "--no-checkpoints",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_success(&o);
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("flipbooks/flipbook.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(meta["frames"], serde_json::json!([1, 2, 3, 4]));
    assert_eq!(
        (meta["columns"].as_u64(), meta["rows"].as_u64()),
        (Some(2), Some(2))
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("flipbook.png"));

    let bad = run(&[
        "check",
        graph_path("explosion").to_str().unwrap(),
        "--set",
        "flipbook.columns=2",
        "--set",
        "flipbook.rows=2",
    ]);
    assert_eq!(bad.status.code(), Some(2), "a graph error: {bad:?}");
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("`columns` x `rows` = 2 x 2 tiles cannot hold the 24 tiles")
            && err.contains("flipbook"),
        "{err}"
    );
    // a name is a file stem under flipbooks/, checked as every output's is
    let escape = run(&[
        "check",
        graph_path("explosion").to_str().unwrap(),
        "--set",
        "flipbook.name=\"../x\"",
    ]);
    assert_eq!(escape.status.code(), Some(2), "{escape:?}");
    assert!(String::from_utf8_lossy(&escape.stderr).contains("must be letters, digits, _ or -"));
}

#[test]
fn a_resumed_run_takes_the_frames_before_it_from_the_render_caches() {
    // frames 1-13 every 3 at once, and as 1-7 (too few: warned, nothing written) then
    // 8-13 resumed: the same atlas to the bit
    let dir = tempfile::tempdir().unwrap();
    let go = |out: &str, frames: &str, resume: bool| {
        let out = dir.path().join(out);
        let mut a: Vec<String> = [
            "run",
            graph_path("explosion").to_str().unwrap(),
            "--scale",
            "0.5",
            "--frames",
            frames,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec();
        for set in [
            "flipbook.last=13",
            "flipbook.columns=0",
            "flipbook.rows=0",
            "flipbook.tile_width=40",
            "flipbook.tile_height=40",
            "flipbook.samples=1",
            "render.width=16",
            "render.height=16",
        ] {
            a.extend(["--set".to_string(), set.to_string()]);
        }
        if resume {
            a.push("--resume".into());
        }
        let o = run(&a);
        assert_success(&o);
        (out, String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (whole, _) = go("whole", "1-13", false);
    let (_, early) = go("parts", "1-7", false);
    assert!(
        early.contains(
            "skipped flipbook `explosion` (frames 1-13 every 3): frames 10, 13 were not rendered"
        ),
        "{early}"
    );
    let (parts, _) = go("parts", "1-13", true);
    let read = |d: &std::path::Path| {
        [
            "explosion.png",
            "explosion_motion.png",
            "explosion_emissive.png",
        ]
        .map(|f| std::fs::read(d.join("flipbooks").join(f)).unwrap())
    };
    assert!(
        read(&whole) == read(&parts),
        "the resumed run's flipbook differs"
    );
}

#[test]
fn render_adds_a_flipbook_from_the_caches_of_a_plain_run() {
    // a run without a flipbook, then `gasfx render --flipbook` from its caches: the
    // atlas is written (without motion vectors, which the caches cannot give, and says so)
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("jet");
    let jet = graph_path("jet");
    let common = ["--scale", "0.25", "--quiet", "--out", out.to_str().unwrap()];
    let mut run_args = vec![
        "run",
        jet.to_str().unwrap(),
        "--frames",
        "1-4",
        "--keep-every",
        "1",
    ];
    run_args.extend(common);
    assert_success(&run(&run_args));
    let mut render_args = vec![
        "render",
        jet.to_str().unwrap(),
        "--frames",
        "1-4",
        "--flipbook",
    ];
    render_args.extend(common);
    let o = run(&render_args);
    assert_success(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("writes no motion vectors"));
    let fdir = out.join("flipbooks");
    assert!(fdir.join("flipbook.png").is_file() && fdir.join("flipbook_emissive.png").is_file());
    assert!(!fdir.join("flipbook_motion.png").exists());
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fdir.join("flipbook.json")).unwrap())
            .unwrap();
    assert_eq!(meta["tiles"], 4);
    assert!(meta.get("motion").is_none());
}
