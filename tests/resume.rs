//! Checkpoints and resume: a run killed with SIGKILL at any moment and resumed gives the
//! same frames and stats as an uninterrupted run, bit for bit.

mod common;

use common::{assert_success, gasfx, graph, run};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

const FRAMES: &str = "1-16";

fn args(out: &Path) -> Vec<String> {
    [
        "run",
        &graph("jet"),
        "--scale",
        "0.25",
        "--frames",
        FRAMES,
        "--quiet",
        "--threads",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// Stats without the wall-clock fields, which legitimately differ between runs.
fn stats(out: &Path) -> Vec<serde_json::Value> {
    common::stats_lines(out)
        .into_iter()
        .map(|mut v| {
            let o = v.as_object_mut().unwrap();
            for k in ["sph_seconds", "grid_seconds", "render_seconds", "stages"] {
                o.remove(k);
            }
            v
        })
        .collect()
}

fn frames(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(out.join("frames"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn reference(dir: &Path) -> std::path::PathBuf {
    let out = dir.join("reference");
    let o = run(&args(&out));
    assert_success(&o);
    out
}

#[test]
fn sigkill_then_resume_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let reference = reference(dir.path());
    for kill_after in [2usize, 7] {
        let out = dir.path().join(format!("killed{kill_after}"));
        let mut child = gasfx()
            .args(args(&out))
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // kill as soon as `kill_after` frames are on disk: mid-frame, mid-write, anywhere
        let start = Instant::now();
        loop {
            let n = std::fs::read_to_string(out.join("stats.jsonl"))
                .map(|s| s.lines().count())
                .unwrap_or(0);
            if n >= kill_after || start.elapsed() > Duration::from_secs(60) {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        child.kill().unwrap(); // SIGKILL on unix
        child.wait().unwrap();
        let mut a = args(&out);
        a.push("--resume".into());
        let o = run(&a);
        assert_success(&o);
        assert_eq!(
            stats(&out),
            stats(&reference),
            "stats after kill at {kill_after}"
        );
        assert_eq!(
            frames(&out),
            frames(&reference),
            "frames after kill at {kill_after}"
        );
        // a temporary left by the killed write is swept on the next start
        for sub in ["", "cache", "frames"] {
            let left: Vec<_> = std::fs::read_dir(out.join(sub))
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .filter(|n| n.to_string_lossy().ends_with(".tmp"))
                .collect();
            assert!(left.is_empty(), "{sub}: {left:?}");
        }
    }
}

#[test]
fn corrupted_checkpoint_falls_back_and_other_graphs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = reference(dir.path());
    // retention: the newest two and every 10th
    let mut cached: Vec<String> = std::fs::read_dir(out.join("cache"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".gfxc"))
        .collect();
    cached.sort();
    assert_eq!(
        cached,
        ["state.0010.gfxc", "state.0015.gfxc", "state.0016.gfxc"]
    );
    let expected = stats(&out);
    let newest = out.join("cache/state.0016.gfxc");
    let len = std::fs::metadata(&newest).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&newest)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
    let mut a = args(&out);
    a.push("--resume".into());
    let o = run(&a);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("skipped") && err.contains("checksum"), "{err}");
    assert_eq!(stats(&out), expected);

    // a checkpoint of another graph is never used
    let mut a = args(&out);
    a.extend([
        "--resume".into(),
        "--set".into(),
        "grid.vorticity=0.2".into(),
    ]);
    let o = run(&a);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "bad input: {err}");
    assert!(err.contains("different graph"), "{err}");

    // --from-frame re-simulates from frame 10 and lands on the same result
    let mut a = args(&out);
    a.extend(["--from-frame".into(), "10".into()]);
    let o = run(&a);
    assert_success(&o);
    assert_eq!(stats(&out), expected);
    let mut a = args(&out);
    a.extend(["--from-frame".into(), "3".into()]);
    let o = run(&a);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no checkpoint for frame 3"));
}

#[test]
fn render_from_cache_reproduces_the_simulated_frames() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    // the default retention: full states of the newest two frames and every 10th only;
    // the render caches of every frame are what `render` reads
    let o = run(&args(&out));
    assert_success(&o);
    let states = gasfx::checkpoint::frames_on_disk(&out);
    assert_eq!(states, [10, 15, 16], "full states pruned");
    assert_eq!(
        gasfx::render_cache::frames_on_disk(&out),
        (1..=16).collect::<Vec<i64>>()
    );
    let simulated = frames(&out);
    std::fs::remove_dir_all(out.join("frames")).unwrap();
    // `gasfx render` of the run's graph and proxy scale into its folder
    let jet = graph("jet");
    let render = |frames: &str, more: &[&str]| {
        let mut a = vec!["render", &jet, "--scale", "0.25", "--frames", frames];
        a.extend_from_slice(more);
        a.extend(["--out", out.to_str().unwrap()]);
        run(&a)
    };
    let o = render(FRAMES, &["--quiet"]);
    assert_success(&o);
    assert_eq!(frames(&out), simulated);
    // a render cache is much smaller than the full state of its frame
    let size = |p: std::path::PathBuf| std::fs::metadata(p).unwrap().len();
    let (cache, state) = (
        size(gasfx::render_cache::path_for(&out, 16)),
        size(gasfx::checkpoint::path_for(&out, 16)),
    );
    assert!(
        cache * 4 < state,
        "render cache {cache} B, full state {state} B"
    );
    // a corrupted render cache is refused with the reason, not drawn
    let p = gasfx::render_cache::path_for(&out, 5);
    let mut b = std::fs::read(&p).unwrap();
    let at = b.len() / 2;
    b[at] ^= 0x40;
    std::fs::write(&p, b).unwrap();
    let o = render("5", &[]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("checksum"));
    // one written by an earlier gasfx (one lz4 block for all fields) is refused as such
    let p = gasfx::render_cache::path_for(&out, 6);
    let mut b = std::fs::read(&p).unwrap();
    b[..8].copy_from_slice(b"GASFXRC2");
    std::fs::write(&p, b).unwrap();
    let o = render("6", &[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("gasfx version"), "{err}");
    // a frame whose checkpoint is missing is a clear error
    let o = render("17", &[]);
    assert_eq!(o.status.code(), Some(2), "bad input");
    assert!(String::from_utf8_lossy(&o.stderr).contains("no checkpoint for frame 17"));
}

/// SIGTERM stops a run at the next frame boundary, after that frame's outputs and
/// checkpoint, with status 143; `--resume` then finishes it with the bits of a run that
/// was never stopped.
#[test]
fn sigterm_stops_at_a_frame_boundary_and_resume_finishes_with_the_same_bits() {
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &Path| -> Vec<String> {
        [
            "run",
            &graph("jet"),
            "--scale",
            "0.5",
            "--frames",
            "1-40",
            "--quiet",
            "--keep-every",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec()
    };
    let whole = dir.path().join("whole");
    assert_success(&run(&args(&whole)));

    let cut = dir.path().join("cut");
    let mut child = gasfx().args(args(&cut)).spawn().unwrap();
    let stats = cut.join("stats.jsonl");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&stats).map_or(0, |s| s.lines().count()) < 2 {
        assert!(
            t0.elapsed().as_secs() < 60,
            "the run never wrote two frames"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(143), "128 + SIGTERM");
    let done = common::stats_lines(&cut);
    let last = done.last().unwrap()["frame"].as_i64().unwrap();
    assert!(last < 40, "stopped before the end (frame {last})");
    assert!(
        cut.join(format!("cache/state.{last:04}.gfxc")).is_file(),
        "the last frame's checkpoint is there"
    );
    let mut again = args(&cut);
    again.push("--resume".into());
    assert_success(&run(&again));
    let hash = |out: &Path| common::stats_lines(out).last().unwrap()["density_hash"].clone();
    assert_eq!(hash(&cut), hash(&whole));
    assert_eq!(common::stats_lines(&cut).len(), 40);
}

/// A checkpoint written as it is made (`checkpoint::write`, what `gasfx run` does for a
/// state over 64 MB) is the same file, byte for byte, as the one made in memory for the
/// writer thread (`checkpoint::bytes`), far air included; `checkpoint::size` bounds it.
#[test]
fn a_streamed_checkpoint_is_the_one_made_in_memory() {
    let g = gasfx::graph::load_file(&common::graph_path("jet_sparse")).unwrap();
    let mut exec =
        gasfx::runtime::Executor::new(gasfx::compile::compile(&g, "jet_sparse", 0.25).unwrap());
    for _ in 0..3 {
        exec.step().unwrap();
    }
    assert!(exec.sim.far_velocity().is_some(), "a window with far air");
    let dir = tempfile::tempdir().unwrap();
    let path = gasfx::checkpoint::write(dir.path(), &exec.sim).unwrap();
    let streamed = std::fs::read(&path).unwrap();
    let made = gasfx::checkpoint::bytes(&exec.sim).unwrap();
    assert!(
        streamed == made,
        "{} against {} bytes",
        streamed.len(),
        made.len()
    );
    let size = gasfx::checkpoint::size(&exec.sim);
    assert!(
        size >= made.len() && size - made.len() < 1024,
        "{size} for {}",
        made.len()
    );
}
