//! Graph documents: the broken-file corpus, save/load identity, the generated reference.

mod common;

use common::{graph_path, repo_path};
use gasfx::compile::{self, ChangeCost, change_cost};
use gasfx::graph::{self, spec::ParamValue};
use std::path::PathBuf;

fn files(dir: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo_path(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    v.sort();
    v
}

/// Every file in tests/broken starts with `// expect: Kind | text`: loading (then
/// compiling) it must fail with that kind, the text, and a file:line:column position.
#[test]
fn broken_graphs_give_the_expected_errors() {
    let all = files("tests/broken");
    assert!(all.len() >= 15);
    for path in all {
        let src = std::fs::read_to_string(&path).unwrap();
        let expect = src
            .lines()
            .next()
            .unwrap()
            .strip_prefix("// expect: ")
            .expect("expect line");
        let (kind, text) = expect.split_once(" | ").unwrap();
        let file = path.display().to_string();
        let err = match graph::load_str(&src, &file) {
            Err(e) => e,
            Ok(g) => {
                compile::compile(&g, &file, 1.0).expect_err(&format!("{file} must not compile"))
            }
        };
        let msg = err.to_string();
        assert_eq!(format!("{:?}", err.kind), kind, "{file}: {msg}");
        assert!(msg.contains(text), "{file}: `{msg}` lacks `{text}`");
        assert!(!err.hint.is_empty(), "{file}: no hint in `{msg}`");
        if err.kind != graph::ErrorKind::Structure {
            let (line, col) = err
                .pos
                .unwrap_or_else(|| panic!("{file}: no position in `{msg}`"));
            assert!(line > 1 && col >= 1, "{file}: position {line}:{col}");
            assert!(msg.starts_with(&format!("{file}:{line}:{col}: ")), "{msg}");
        }
    }
}

#[test]
fn parameter_errors_point_at_the_parameter_line() {
    let path = repo_path("tests/broken/out_of_range.ron");
    let src = std::fs::read_to_string(&path).unwrap();
    let err = graph::load_str(&src, "f").unwrap_err();
    let (line, _) = err.pos.unwrap();
    assert!(
        src.lines()
            .nth(line - 1)
            .unwrap()
            .contains("\"vorticity\": -1.0")
    );
}

#[test]
fn shipped_graphs_load_compile_and_round_trip() {
    let all = files("graphs");
    assert!(all.len() >= 8);
    for path in all {
        let g = graph::load_file(&path).unwrap_or_else(|e| panic!("{e}"));
        let file = path.display().to_string();
        compile::compile(&g, &file, 1.0).unwrap_or_else(|e| panic!("{e}"));
        let text = g.to_ron();
        let again = graph::load_str(&text, "saved").unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(g, again, "{file}");
        assert_eq!(text, again.to_ron(), "saving is stable");
        assert_eq!(
            path.file_stem().unwrap().to_str().unwrap(),
            g.name,
            "file name matches graph name"
        );
    }
}

#[test]
fn node_reference_is_in_sync() {
    let committed = std::fs::read_to_string(repo_path("docs/nodes.md")).unwrap();
    assert_eq!(
        committed,
        graph::spec::markdown(),
        "run `cargo run -- nodes --markdown > docs/nodes.md`"
    );
}

#[test]
fn every_default_is_valid_and_in_range() {
    for n in graph::catalogue() {
        let node = graph::Node::new(n.kind, "x").unwrap();
        for p in &n.params {
            graph::check_value(p, p.default.clone())
                .unwrap_or_else(|e| panic!("{}.{}: {e}", n.kind, p.name));
            assert!(!p.description.is_empty());
        }
        assert_eq!(node.params.len(), n.params.len());
    }
}

#[test]
fn live_edits_are_classified() {
    let path = graph_path("jet");
    let g = graph::load_file(&path).unwrap();
    let mut live = g.clone();
    live.node_mut("grid")
        .unwrap()
        .set("vorticity", ParamValue::Float(0.2))
        .unwrap();
    assert_eq!(change_cost(&g, &live), ChangeCost::Live);
    let mut reset = g.clone();
    reset
        .node_mut("grid")
        .unwrap()
        .set("resolution", ParamValue::Int3([64, 64, 64]))
        .unwrap();
    assert_eq!(change_cost(&g, &reset), ChangeCost::Reset);
    let mut rewired = g.clone();
    rewired.links.pop();
    assert_eq!(change_cost(&g, &rewired), ChangeCost::Reset);
    assert_eq!(change_cost(&g, &g.clone()), ChangeCost::Nothing);
    assert!(
        live.node_mut("grid")
            .unwrap()
            .set("vorticity", ParamValue::Float(-3.0))
            .is_err()
    );
}

#[test]
fn substeps_follow_the_emitter_speed() {
    let path = graph_path("jet");
    let mut g = graph::load_file(&path).unwrap();
    // 450 cells/s at 5 cells per substep over 1/30 s: exactly 3 substeps
    assert_eq!(compile::compile(&g, "jet", 1.0).unwrap().setup.substeps, 3);
    g.node_mut("emitter")
        .unwrap()
        .set("speed", ParamValue::Float(3.51 * 3.0))
        .unwrap();
    assert_eq!(compile::compile(&g, "jet", 1.0).unwrap().setup.substeps, 9);
    g.node_mut("emitter")
        .unwrap()
        .set("speed", ParamValue::Float(100.0))
        .unwrap();
    assert_eq!(
        compile::compile(&g, "jet", 1.0).unwrap().setup.substeps,
        10,
        "capped at max_substeps"
    );
}

/// Format version 1 (before the emitter's `ambient`) still loads: a continuous emitter
/// is migrated to ambient 1 (the gas leaves its nozzle at the surrounding pressure), a
/// burst-only one to 0 (compressed gas, the pressure version 1 always had); saving
/// writes the current version, which loads back the same.
#[test]
fn version_1_files_load_migrated_and_save_as_the_current_version() {
    for (file, ambient) in [("tests/v1/jet.ron", 1.0), ("tests/v1/arch.ron", 0.0)] {
        let g = graph::load_file(&repo_path(file)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(g.version, graph::FORMAT_VERSION);
        let e = g.nodes.iter().find(|n| n.kind == "emitter").unwrap();
        assert_eq!(e.f32("ambient"), ambient, "{file}");
        let text = g.to_ron();
        assert!(text.contains(&format!("version: {}", graph::FORMAT_VERSION)));
        let again = graph::load_str(&text, file).unwrap();
        assert_eq!(again, g);
        compile::compile(&g, file, 0.25).unwrap();
    }
}

/// Every shipped graph is saved in the current format (`gasfx upgrade` leaves it as it
/// is), and `upgrade --check` says so by its exit status.
#[test]
fn shipped_graphs_are_in_the_current_format() {
    let mut args = vec!["upgrade".to_string(), "--check".into()];
    for e in std::fs::read_dir(common::repo_path("graphs")).unwrap() {
        args.push(e.unwrap().path().to_str().unwrap().into());
    }
    let o = common::run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // a version-2 file is not current: --check fails and names it, upgrade rewrites it
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("arch.ron");
    let src = std::fs::read_to_string(common::repo_path("graphs/arch.ron")).unwrap();
    std::fs::write(
        &old,
        src.replace(&format!("version: {}", graph::FORMAT_VERSION), "version: 2")
            .replace("                \"fuel\": 0.0,\n", "")
            .replace("                \"soot_color\": (0.2, 0.19, 0.18),\n", ""),
    )
    .unwrap();
    let o = common::run(&["upgrade", "--check", old.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("arch.ron"));
    assert!(
        common::run(&["upgrade", old.to_str().unwrap()])
            .status
            .success()
    );
    assert_eq!(
        std::fs::read_to_string(&old).unwrap(),
        src,
        "migrated and saved as the shipped file"
    );
}

/// A version-4 fire file (before soot and the flame-temperature cap) keeps its meaning:
/// no soot, and burning heats without a cap (max_temperature at the top of its range),
/// where the shipped version-5 file caps it at the adiabatic flame temperature.
#[test]
fn version_4_fire_files_keep_their_uncapped_heat() {
    let src = std::fs::read_to_string(common::repo_path("graphs/explosion.ron")).unwrap();
    // version 4 had neither the cap nor soot: drop their lines
    let old = src
        .replace(&format!("version: {}", graph::FORMAT_VERSION), "version: 4")
        .lines()
        .filter(|l| {
            let l = l.trim_start();
            !["\"max_temperature\":", "\"soot\":", "\"soot_color\":"]
                .iter()
                .any(|k| l.starts_with(k))
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert_ne!(old, src);
    let fire = |g: &graph::Graph| {
        let n = g.nodes.iter().find(|n| n.kind == "combustion").unwrap();
        (n.f32("max_temperature"), n.f32("soot"))
    };
    let g = graph::load_str(&old, "explosion_v4.ron").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(fire(&g), (1e5, 0.0));
    let shipped = graph::load_str(&src, "explosion.ron").unwrap();
    assert_eq!(fire(&shipped).0, 1900.0);
}

/// A version-4 file's converter holds its threshold against the speed over the ground,
/// as version 4 did; the shipped version-5 files, against the speed through the gas.
#[test]
fn version_4_converters_keep_the_speed_over_the_ground() {
    let src = std::fs::read_to_string(common::repo_path("graphs/rocket.ron")).unwrap();
    let old = src
        .replace(&format!("version: {}", graph::FORMAT_VERSION), "version: 4")
        .replace("                \"speed\": \"relative\",\n", "")
        .replace("                \"soot_color\": (0.2, 0.19, 0.18),\n", "")
        .replace("                \"samples\": 1,\n", "");
    assert_ne!(old, src);
    let speed = |g: &graph::Graph| {
        let n = g.nodes.iter().find(|n| n.kind == "converter").unwrap();
        n.text("speed").to_string()
    };
    let g = graph::load_str(&old, "rocket_v4.ron").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(speed(&g), "absolute");
    assert_eq!(
        speed(&graph::load_str(&src, "rocket.ron").unwrap()),
        "relative"
    );
}

/// The fly-by's camera node replaces its render node's camera, with its shutter, and
/// its keyed position moves the camera from frame to frame.
#[test]
fn a_camera_node_sets_the_render_and_its_keys_move_it() {
    let g = graph::load_file(&common::repo_path("graphs/flyby.ron")).unwrap();
    let s = gasfx::compile::compile(&g, "flyby", 0.25).unwrap();
    let r = &s.images[0].render;
    assert_eq!((r.shutter, r.aperture, r.fov_deg), (0.5, 0.0, 36.0));
    assert_eq!(r.camera_target, glam::Vec3::new(0.5, 0.55, 0.45));
    let mut exec = gasfx::runtime::Executor::new(s);
    let at = |exec: &mut gasfx::runtime::Executor, f: i64| {
        exec.animate_outputs(f).unwrap();
        exec.schedule.images[0].render.camera_position
    };
    let (first, mid, last) = (at(&mut exec, 1), at(&mut exec, 45), at(&mut exec, 90));
    assert!(
        (first - glam::Vec3::new(0.38, 0.52, 1.75)).length() < 1e-5,
        "{first}"
    );
    assert!(
        (last - glam::Vec3::new(0.62, 0.56, 1.62)).length() < 1e-5,
        "{last}"
    );
    assert!(mid.x > first.x && mid.x < last.x, "{mid}");
    // a render node's camera input takes only a camera
    let src = std::fs::read_to_string(common::repo_path("graphs/flyby.ron")).unwrap();
    let wrong = src.replace("from: \"camera.camera\"", "from: \"render.image\"");
    assert!(
        graph::load_str(&wrong, "wrong.ron").is_err(),
        "an image wired into render.camera"
    );
}

/// A version-6 sparse file (before the window's far field) keeps its window open onto
/// still air; the shipped version-7 file has the far field on, and a version-6 dense
/// file takes the default (it has no window for it to change).
#[test]
fn version_6_sparse_files_keep_their_still_air() {
    let src = std::fs::read_to_string(common::repo_path("graphs/jet_sparse.ron")).unwrap();
    let old = src
        .replace(&format!("version: {}", graph::FORMAT_VERSION), "version: 6")
        .replace("                \"sparse_far_field\": true,\n", "");
    assert_ne!(old, src);
    let far = |g: &graph::Graph| {
        let n = g.nodes.iter().find(|n| n.kind == "grid").unwrap();
        n.bool("sparse_far_field")
    };
    let g = graph::load_str(&old, "jet_sparse_v6.ron").unwrap_or_else(|e| panic!("{e}"));
    assert!(!far(&g));
    assert!(far(&graph::load_str(&src, "jet_sparse.ron").unwrap()));
    let dense = std::fs::read_to_string(common::repo_path("graphs/jet.ron"))
        .unwrap()
        .replace(&format!("version: {}", graph::FORMAT_VERSION), "version: 6")
        .replace("                \"sparse_far_field\": true,\n", "");
    assert!(far(&graph::load_str(&dense, "jet_v6.ron").unwrap()));
}
