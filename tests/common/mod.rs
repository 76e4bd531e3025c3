//! Fixtures the integration tests share: files of this checkout (the shipped graphs by
//! name), the `gasfx` binary built for the tests, and the stats.jsonl a run writes.

// every test file compiles its own copy of this module and uses only part of it
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A path inside this checkout, e.g. `tests/broken/out_of_range.ron`.
pub fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The shipped graph `graphs/NAME.ron`.
pub fn graph_path(name: &str) -> PathBuf {
    repo_path("graphs").join(format!("{name}.ron"))
}

/// The shipped graph `graphs/NAME.ron`, as a command-line argument.
pub fn graph(name: &str) -> String {
    graph_path(name).display().to_string()
}

/// The `gasfx` binary, to be given arguments (and stdio) by the caller.
pub fn gasfx() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gasfx"))
}

/// Runs `gasfx ARGS` to the end.
pub fn run<S: AsRef<OsStr>>(args: &[S]) -> Output {
    gasfx().args(args).output().unwrap()
}

/// Asserts that a run exited with status 0, showing its stderr where it did not.
#[track_caller]
pub fn assert_success(o: &Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Every line of DIR/stats.jsonl, parsed.
pub fn stats_lines(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("stats.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// How many frames a run into OUT has recorded so far (0 while there is no stats file).
pub fn stats_lines_if_any(out: &Path) -> usize {
    std::fs::read_to_string(out.join("stats.jsonl")).map_or(0, |s| s.lines().count())
}

/// Runs the shipped graph NAME at `--scale SCALE` for FRAMES on THREADS threads into
/// OUT (resuming where `resume`), quietly, and returns its stats.jsonl lines.
pub fn run_scaled(
    name: &str,
    scale: &str,
    frames: &str,
    threads: &str,
    out: &Path,
    resume: bool,
) -> Vec<serde_json::Value> {
    let mut a = vec![
        "run".to_string(),
        graph(name),
        "--scale".into(),
        scale.into(),
        "--frames".into(),
        frames.into(),
        "--threads".into(),
        threads.into(),
        "--quiet".into(),
        "--out".into(),
        out.to_str().unwrap().into(),
    ];
    if resume {
        a.push("--resume".into());
    }
    assert_success(&run(&a));
    stats_lines(out)
}

/// What OpenVDB's own Python module (Debian python3-openvdb, for /usr/bin/python3) reads
/// of a file: tests/clients/openvdb_grids.py's JSON. None where the module is missing,
/// unless GASFX_REQUIRE_OPENVDB_PY is set (CI), where that fails.
pub fn openvdb_grids(path: &std::path::Path, probes: &[&str]) -> Option<serde_json::Value> {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/clients/openvdb_grids.py"
    );
    let o = std::process::Command::new("/usr/bin/python3")
        .arg(script)
        .arg(path)
        .args(probes)
        .output();
    match o {
        Ok(o) if o.status.success() => Some(serde_json::from_slice(&o.stdout).unwrap()),
        Ok(o) if !String::from_utf8_lossy(&o.stderr).contains("No module named 'pyopenvdb'") => {
            panic!(
                "OpenVDB could not read {}: {}",
                path.display(),
                String::from_utf8_lossy(&o.stderr)
            )
        }
        _ => {
            assert!(
                std::env::var("GASFX_REQUIRE_OPENVDB_PY").is_err(),
                "python3-openvdb is required but not installed"
            );
            eprintln!("python3-openvdb not installed: skipped (apt-get install python3-openvdb)");
            None
        }
    }
}
