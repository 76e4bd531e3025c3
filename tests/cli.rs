//! The command line as a farm uses it: exit codes, outputs, atomic files, determinism.

mod common;

use common::{assert_success, gasfx, graph, repo_path, run};
use std::path::Path;

/// The `density_hash` of every line of DIR/stats.jsonl.
fn hashes(dir: &Path) -> Vec<String> {
    common::stats_lines(dir)
        .iter()
        .map(|v| v["density_hash"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn thread_count_does_not_change_a_single_bit_with_force_fields_either() {
    // the smokestack's wind and turbulence on 1 and 2 threads
    let dir = tempfile::tempdir().unwrap();
    let hashes_of = |threads: &str| {
        let out = dir.path().join(format!("stack{threads}"));
        assert_success(&run(&[
            "run",
            &graph("smokestack"),
            "--scale",
            "0.25",
            "--frames",
            "1-4",
            "--threads",
            threads,
            "--no-render",
            "--no-checkpoints",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]));
        hashes(&out)
    };
    assert_eq!(hashes_of("1"), hashes_of("2"));
}

#[test]
fn thread_count_does_not_change_a_single_bit() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for (out, threads) in [(&a, "1"), (&b, "2")] {
        let o = run(&[
            "run",
            &graph("arch"),
            "--scale",
            "0.25",
            "--frames",
            "1-3",
            "--threads",
            threads,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_success(&o);
    }
    for f in 1..=3 {
        let name = format!("frames/beauty.{f:04}.png");
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            "{name}"
        );
    }
    assert_eq!(hashes(&a), hashes(&b));
    assert_eq!(hashes(&a).len(), 3);
}

#[test]
fn stats_have_the_documented_fields_and_frames_their_names() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = run(&[
        "run",
        &graph("jet"),
        "--scale",
        "0.125",
        "--frames",
        "2-3",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_success(&o);
    let lines = common::stats_lines(&out);
    assert_eq!(lines.len(), 2);
    for field in [
        "frame",
        "time",
        "particles",
        "emitted",
        "converted",
        "smoke_total",
        "kinetic_energy",
        "momentum",
        "max_divergence",
        "pressure_iterations",
        "pressure_residual",
        "sph_seconds",
        "grid_seconds",
        "render_seconds",
        "density_hash",
    ] {
        assert!(lines[0].get(field).is_some(), "missing {field}");
    }
    assert_eq!(lines[0]["frame"], 2);
    assert_eq!(lines[0]["density_hash"].as_str().unwrap().len(), 16);
    let mut names: Vec<String> = std::fs::read_dir(out.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["beauty.0002.png", "beauty.0003.png"]);
    // a second run into the same folder replaces frames and leaves no temporaries
    let o = run(&[
        "run",
        &graph("jet"),
        "--scale",
        "0.125",
        "--frames",
        "2-3",
        "--quiet",
        "--no-render",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let all: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert!(all.iter().all(|n| !n.ends_with(".tmp")), "{all:?}");
}

#[test]
fn an_existing_file_as_output_is_refused_and_left_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("precious");
    std::fs::write(&f, b"keep me").unwrap();
    let o = run(&[
        "run",
        &graph("arch"),
        "--scale",
        "0.25",
        "--frames",
        "1",
        "--quiet",
        "--out",
        f.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "a bad --out is bad input");
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a folder"));
    assert_eq!(std::fs::read(&f).unwrap(), b"keep me");
}

#[test]
fn bad_input_exits_non_zero_with_a_fix_and_no_panic() {
    let broken = repo_path("tests/broken/out_of_range.ron");
    for (args, code) in [
        (vec!["check", broken.to_str().unwrap()], 2),
        (vec!["run", broken.to_str().unwrap()], 2),
        // unreadable: an I/O failure, which a retry may cure
        (vec!["run", "/nonexistent/graph.ron"], 4),
    ] {
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains("fix:") || err.contains("cannot read"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let jet = graph("jet");
    for args in [
        vec!["run", &jet, "--set", "grid.vorticity=lots"],
        vec!["run", &jet, "--set", "nosuch.x=1"],
        vec!["run", &jet, "--frames", "0-3"],
        vec!["run", &jet, "--scale=-1"],
    ] {
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: bad input: {err}");
        assert!(err.starts_with("gasfx: error:"), "{err}");
    }
}

#[test]
fn set_overrides_a_parameter_and_check_prints_the_schedule() {
    let o = run(&["check", &graph("jet"), "--set", "emitter.speed=10.53"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("K = 9 substeps"), "{text}");
    let o = run(&["check", &graph("jet_grid_450_dt90")]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("3 grid steps") && text.contains("no particle phase"),
        "{text}"
    );
    let o = run(&["nodes", "--markdown"]);
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("# gasfx node reference"));
}

#[test]
fn wedges_run_the_product_into_named_folders_and_an_index_selects_one() {
    let dir = tempfile::tempdir().unwrap();
    let all = dir.path().join("all");
    let one = dir.path().join("one");
    let base = [
        "run",
        &graph("arch"),
        "--scale",
        "0.25",
        "--frames",
        "1-3",
        "--quiet",
        "--no-render",
    ]
    .map(String::from)
    .to_vec();
    let wedge = [
        "--wedge",
        "grid.vorticity=0.02,0.2",
        "--wedge",
        "converter.beta=0.1,0.5",
    ]
    .map(String::from)
    .to_vec();
    let mut a = base.clone();
    a.extend(wedge.clone());
    a.extend(["--out".into(), all.display().to_string()]);
    assert!(
        run(&a.iter().map(String::as_str).collect::<Vec<_>>())
            .status
            .success()
    );
    let mut b = base.clone();
    b.extend(wedge);
    b.extend([
        "--wedge-index".into(),
        "2".into(),
        "--out".into(),
        one.display().to_string(),
    ]);
    assert!(
        run(&b.iter().map(String::as_str).collect::<Vec<_>>())
            .status
            .success()
    );
    let listing: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(all.join("wedges.json")).unwrap()).unwrap();
    assert_eq!(listing.as_array().unwrap().len(), 4);
    assert_eq!(listing[2]["folder"], "vorticity-0.2__beta-0.1");
    let h: Vec<Vec<String>> = (0..4)
        .map(|i| hashes(&all.join(listing[i]["folder"].as_str().unwrap())))
        .collect();
    for i in 0..4 {
        for j in i + 1..4 {
            assert_ne!(h[i], h[j], "wedges {i} and {j} must differ");
        }
    }
    assert_eq!(
        hashes(&one.join("vorticity-0.2__beta-0.1")),
        h[2],
        "an index runs exactly that combination"
    );
    assert!(!one.join("vorticity-0.02__beta-0.1").exists());
}

#[test]
fn bench_prints_the_scene_table() {
    let graphs = repo_path("graphs");
    let o = run(&[
        "bench",
        "--graphs",
        graphs.to_str().unwrap(),
        "--frames",
        "2",
        "--scale",
        "0.125",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_success(&o);
    for row in [
        "| jet |",
        "| missile |",
        "| arch |",
        "| rocket |",
        "hybrid jet",
        "render 960x540",
    ] {
        assert!(text.contains(row), "{row} missing in\n{text}");
    }
}

/// `bench --render` renders the Jet's last frame at 1920×1080 the asked number of times
/// and prints each run's seconds and their median.
#[test]
fn bench_render_times_the_final_frame() {
    let o = run(&[
        "bench",
        "--graphs",
        repo_path("graphs").to_str().unwrap(),
        "--frames",
        "2",
        "--scale",
        "0.125",
        "--render",
        "2",
    ]);
    assert_success(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("at 1920x1080, 4 samples"), "{text}");
    let runs: Vec<f64> = text
        .lines()
        .filter_map(|l| l.strip_prefix("| ").and_then(|r| r.split(" | ").nth(1)))
        .filter_map(|w| w.parse().ok())
        .collect();
    assert_eq!(runs.len(), 2, "two runs timed:\n{text}");
    assert!(runs.iter().all(|&w| w > 0.0 && w < 60.0), "{runs:?}");
    assert!(text.contains("median: "), "{text}");
}

/// `bench --activity` prints the active-cell table and writes its per-frame CSV, whose
/// counts are whole tiles within the box.
#[test]
fn bench_activity_counts_active_cells_within_the_box() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("activity.csv");
    let o = run(&[
        "bench",
        "--graphs",
        repo_path("graphs").to_str().unwrap(),
        "--frames",
        "3",
        "--scale",
        "0.25",
        "--activity",
        csv.to_str().unwrap(),
    ]);
    assert_success(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("| explosion |"), "{text}");
    let body = std::fs::read_to_string(&csv).unwrap();
    let mut lines = body.lines();
    assert_eq!(
        lines.next(),
        Some("scene,frame,active_cells_with_air,active_cells_gas,box_cells,seconds")
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 6 * 3, "six scenes, three frames");
    for r in &rows {
        let (air, gas, cells): (usize, usize, usize) = (
            r[2].parse().unwrap(),
            r[3].parse().unwrap(),
            r[4].parse().unwrap(),
        );
        assert!(gas <= air && air <= cells && gas > 0, "{r:?}");
    }
}

#[test]
fn without_a_display_bare_gasfx_prints_help_and_gui_explains() {
    let headless = |args: &[&str]| {
        gasfx()
            .args(args)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap()
    };
    let out = headless(&[]);
    assert_eq!(out.status.code(), Some(2));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Usage") && text.contains("run"), "{text}");
    if cfg!(feature = "gui") {
        let out = headless(&["gui", "graphs/jet.ron"]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("no display") && err.contains("gasfx run"),
            "{err}"
        );
    }
}

#[test]
fn a_farm_log_has_a_line_per_frame_and_the_exit_status_says_what_failed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let args = |fmt: &str| {
        vec![
            "run".to_string(),
            graph("arch"),
            "--scale".into(),
            "0.25".into(),
            "--frames".into(),
            "1-3".into(),
            "--no-checkpoints".into(),
            "--log-format".into(),
            fmt.into(),
            "--out".into(),
            out.to_str().unwrap().into(),
        ]
    };
    // stderr is a pipe here, not a terminal: one line per frame instead of a bar
    let o = run(&args("text"));
    assert_success(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    for f in 1..=3 {
        assert!(
            err.contains(&format!("gasfx: frame {f}/3: simulated")),
            "{err}"
        );
    }
    let o = run(&args("json"));
    assert_success(&o);
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stderr)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(lines[2]["frame"], 3);
    assert!(lines[2]["particles"].is_u64());
    let o = run(&args("openjd"));
    assert_success(&o);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("openjd_progress: 33") && text.contains("openjd_progress: 100"),
        "{text}"
    );
    assert!(text.contains("openjd_status: frame 3 of 1-3"), "{text}");
    // a failure says openjd_fail and exits with the bad-input status
    let mut bad = args("openjd");
    bad[1] = repo_path("tests/broken/out_of_range.ron")
        .display()
        .to_string();
    let o = run(&bad);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stdout).contains("openjd_fail: "));
    // an output folder that cannot be written is an I/O failure (retryable)
    let ro = dir.path().join("ro");
    std::fs::create_dir(&ro).unwrap();
    let blocked = ro.join("frames");
    std::fs::write(&blocked, b"a file where the frames folder goes").unwrap();
    let mut io = args("text");
    let last = io.len() - 1;
    io[last] = ro.to_str().unwrap().into();
    let o = run(&io);
    assert_eq!(
        o.status.code(),
        Some(4),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_grid_larger_than_the_memory_is_refused_up_front_with_what_it_needs() {
    // 1024³ cells need about 75 GB; where a machine has that much free, it may run
    let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
    let available_kb: f64 = meminfo
        .lines()
        .find(|l| l.starts_with("MemAvailable:"))
        .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        .unwrap_or(f64::INFINITY);
    if available_kb * 1024.0 > 76e9 {
        return;
    }
    let o = run(&[
        "run",
        &graph("arch"),
        "--set",
        "grid.resolution=(1024, 1024, 1024)",
        "--frames",
        "1",
        "--no-checkpoints",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("1024x1024x1024 grid needs about 75.16 GB"),
        "{err}"
    );
    assert!(err.contains("--scale"), "{err}");
    // and against --max-memory, on any machine (the arch's 64³ grid needs 18 MB)
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "run",
        &graph("arch"),
        "--frames",
        "1",
        "--no-checkpoints",
        "--max-memory",
        "0.01",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("needs about 18 MB and --max-memory allows 10 MB"),
        "{err}"
    );
    assert!(
        !dir.path().join("stats.jsonl").exists(),
        "refused before it began"
    );
}

#[test]
fn a_sparse_window_past_max_memory_stops_after_whole_frames_with_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    // the Jet's window at half scale: 40³-odd cells for two frames, then 64³ (22 MB)
    let o = run(&[
        "run",
        &graph("jet_sparse"),
        "--scale",
        "0.5",
        "--frames",
        "1-10",
        "--no-checkpoints",
        "--max-memory",
        "0.02",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    for part in [
        "sparse window would grow to",
        "MB (the job's --max-memory)",
        "raise grid.sparse_tolerance",
    ] {
        assert!(err.contains(part), "{part}: {err}");
    }
    // the message once, not again as its own cause
    assert_eq!(err.matches("would grow").count(), 1, "{err}");
    // every frame before the failing one is whole: its stats line and its picture
    let stats = std::fs::read_to_string(out.join("stats.jsonl")).unwrap();
    let frames = stats.lines().count();
    assert!((1..10).contains(&frames), "{frames} frames written");
    for l in stats.lines() {
        serde_json::from_str::<serde_json::Value>(l).unwrap();
    }
    let pictures = std::fs::read_dir(out.join("frames")).unwrap().count();
    assert_eq!(pictures, frames, "one picture per frame in stats.jsonl");
    assert!(err.contains(&format!("frame {}:", frames + 1)), "{err}");
}

#[test]
fn an_output_folder_is_one_runs_at_a_time_and_a_dead_owners_lock_is_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let args = |frames: &str, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = [
            "run",
            &graph("jet"),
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
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    // long enough to be running still when the second run has been refused
    let mut first = gasfx().args(args("1-1000", &[])).spawn().unwrap();
    let t0 = std::time::Instant::now();
    while common::stats_lines_if_any(&out) < 1 {
        assert!(
            t0.elapsed().as_secs() < 60,
            "the first run never wrote a frame"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let second = run(&args("1-2", &[]));
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(4), "{err}");
    assert!(err.contains("is in use by process"), "{err}");
    // killed outright, the first run leaves its lock; on this host it is seen to be dead
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(out.join(".gasfx.lock").is_file());
    let again = run(&args("1-2", &["--resume"]));
    assert_success(&again);
    assert!(String::from_utf8_lossy(&again.stderr).contains("not running (taken over)"));
    assert!(
        !out.join(".gasfx.lock").exists(),
        "a finished run lets go of its folder"
    );
    // a lock from another host cannot be checked: refused unless --break-lock
    std::fs::write(out.join(".gasfx.lock"), "4242 some-other-host\n").unwrap();
    let o = run(&args("1-2", &[]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("some-other-host") && err.contains("--break-lock"),
        "{err}"
    );
    assert_success(&run(&args("1-2", &["--break-lock"])));
}

/// A full disk, injected (`GASFX_TEST_FAIL_WRITES`: the write of a file whose name holds
/// the text fails halfway with ENOSPC), at frame 3's image and at frame 3's checkpoint:
/// the run exits 4 (retryable) with a message naming the file, leaves nothing under the
/// file's final name and no temporary file, keeps frames 1-2; `--resume` afterwards
/// finishes with the bits of a run never interrupted.
#[test]
fn a_full_disk_fails_clearly_leaves_nothing_half_written_and_resume_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &Path| -> Vec<String> {
        [
            "run",
            &graph("arch"),
            "--scale",
            "0.25",
            "--frames",
            "1-4",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let reference = dir.path().join("reference");
    assert_success(&run(&args(&reference)));
    for (name, failing) in [("image", "beauty.0003"), ("checkpoint", "state.0003")] {
        let out = dir.path().join(name);
        let o = gasfx()
            .args(args(&out))
            .env("GASFX_TEST_FAIL_WRITES", failing)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{name}: {err}");
        assert!(
            err.contains(failing) && err.contains("No space left"),
            "{name}: {err}"
        );
        assert!(err.contains("--resume"), "{name}: says how to go on: {err}");
        assert!(
            !out.join("frames/beauty.0004.png").exists(),
            "{name}: stopped at frame 3"
        );
        assert!(!out.join("cache/state.0003.gfxc").exists() || name == "image");
        if name == "image" {
            assert!(!out.join("frames/beauty.0003.png").exists());
        }
        for sub in ["frames", "cache"] {
            for e in std::fs::read_dir(out.join(sub)).unwrap() {
                let n = e.unwrap().file_name().to_string_lossy().to_string();
                assert!(
                    !n.starts_with(".gasfx-"),
                    "{name}: temporary {n} left in {sub}"
                );
            }
        }
        assert_eq!(
            std::fs::read(out.join("frames/beauty.0002.png")).unwrap(),
            std::fs::read(reference.join("frames/beauty.0002.png")).unwrap()
        );
        let mut again = args(&out);
        again.push("--resume".into());
        assert_success(&run(&again));
        for f in 1..=4 {
            let png = format!("frames/beauty.{f:04}.png");
            assert_eq!(
                std::fs::read(out.join(&png)).unwrap(),
                std::fs::read(reference.join(&png)).unwrap(),
                "{name}: {png}"
            );
        }
        assert_eq!(hashes(&out), hashes(&reference), "{name}");
    }
}
