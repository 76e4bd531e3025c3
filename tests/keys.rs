//! Keyframed parameters: curves read strictly from the file and from --set, evaluated at
//! each frame, saved back as written; a keyed parameter changes the output exactly at
//! its keys; runs stay bit-identical on any thread count and after a resume.

mod common;

use common::{assert_success, graph, run};
use gasfx::graph::keys::{Curve, Interp};
use gasfx::graph::{self, ParamValue};
use gasfx::runtime::Executor;

fn rate_spec() -> &'static gasfx::graph::ParamSpec {
    graph::find_spec("emitter").unwrap().param("rate").unwrap()
}

fn curve(text: &str) -> Result<Curve, String> {
    let spec = graph::find_spec("grid")
        .unwrap()
        .param("vorticity")
        .unwrap();
    let v: ron::Value = ron::from_str(text).unwrap();
    Curve::parse(spec, &v, |v| match v {
        ron::Value::Number(n) => Ok(ParamValue::Float(n.into_f64())),
        _ => Err("expected a number".into()),
    })
}

#[test]
fn curves_hold_interpolate_and_pass_through_their_keys() {
    let spec = graph::find_spec("grid")
        .unwrap()
        .param("vorticity")
        .unwrap();
    let c = curve(r#"{"keys": [(1, 0.1), (5, 0.5, "constant"), (9, 0.9, "smooth"), (13, 0.1)]}"#)
        .unwrap();
    assert_eq!(c.keys[1].interp, Interp::Constant);
    let at = |f: f64| match c.at(spec, f) {
        ParamValue::Float(x) => x,
        other => panic!("{other:?}"),
    };
    assert_eq!(at(-3.0), 0.1, "before the first key: its value");
    assert!((at(3.0) - 0.3).abs() < 1e-12, "linear halfway");
    assert_eq!(at(7.0), 0.5, "constant holds to the next key");
    assert_eq!(at(9.0), 0.9);
    assert_eq!(at(13.0), 0.1);
    assert_eq!(at(40.0), 0.1, "after the last key: its value");
    // smooth: through the keys, and continuous in slope at the key it leaves
    let d = 1e-4;
    let slope_out = (at(9.0 + d) - at(9.0)) / d;
    let (k_lo, k_hi) = ((0.5, 5.0), (0.1, 13.0));
    let catmull = (k_hi.0 - k_lo.0) / (k_hi.1 - k_lo.1);
    assert!(
        (slope_out - catmull).abs() < 1e-3,
        "{slope_out} vs {catmull}"
    );
    // a smooth segment that would dip below the range is clamped to it (vorticity ≥ 0)
    let dip = curve(r#"{"keys": [(1, 0.0, "smooth"), (2, 0.0, "smooth"), (3, 1.0)]}"#).unwrap();
    // (unclamped, the Hermite there is (t³ − t²)·h·0.5 = −0.0625 at t = ½)
    assert_eq!(dip.at(spec, 1.5), ParamValue::Float(0.0));
    // an integer curve rounds
    let rate: ron::Value = ron::from_str(r#"{"keys": [(1, 10), (4, 20)]}"#).unwrap();
    let c = Curve::parse(rate_spec(), &rate, |v| match v {
        ron::Value::Number(n) => Ok(ParamValue::Int(n.into_f64() as i64)),
        _ => Err("expected an integer".into()),
    })
    .unwrap();
    assert_eq!(c.at(rate_spec(), 2.0), ParamValue::Int(13));
}

#[test]
fn bad_keys_are_refused_with_the_place_and_the_reason() {
    let src = std::fs::read_to_string(common::graph_path("jet")).unwrap();
    let keyed =
        |value: &str| src.replace("\"vorticity\": 0.05,", &format!("\"vorticity\": {value},"));
    assert!(
        src.contains("\"vorticity\": 0.05,"),
        "the jet's vorticity line"
    );
    for (value, want) in [
        (r#"{"keys": [(5, 0.1), (2, 0.2)]}"#, "frame order"),
        (r#"{"keys": [(5, 0.1), (5, 0.2)]}"#, "keyed twice"),
        (r#"{"keys": [(1, 0.1), (9, 500.0)]}"#, "key 2"),
        (
            r#"{"keys": [(1, 0.1), (9, 0.2, "bouncy")]}"#,
            "interpolation",
        ),
        (r#"{"keys": []}"#, "at least one key"),
        (r#"{"keys": [(1, 0.1)], "speed": 2}"#, "unknown entry"),
        (r#"{"keys": [(1, "a")]}"#, "key 1"),
    ] {
        let e = graph::load_str(&keyed(value), "jet.ron").unwrap_err();
        let text = e.to_string();
        assert!(text.contains(want), "{value}: {text}");
        assert!(
            text.contains("jet.ron:") && e.param.as_deref() == Some("vorticity"),
            "{text}"
        );
    }
    // a parameter that resets the simulation cannot be keyed
    let reset = src.replace(
        "\"speed\": 3.51,",
        r#""speed": {"keys": [(1, 3.5), (9, 2.0)]},"#,
    );
    assert_ne!(reset, src);
    let e = graph::load_str(&reset, "jet.ron").unwrap_err().to_string();
    assert!(e.contains("cannot be keyed") && e.contains("live"), "{e}");
}

#[test]
fn a_keyed_rate_changes_the_emission_exactly_at_its_key_and_saves_as_written() {
    let mut g = graph::load_file(&common::graph_path("jet")).unwrap();
    graph::apply_override(
        &mut g,
        r#"emitter.rate={"keys": [(1, 20, "constant"), (3, 60)]}"#,
    )
    .unwrap();
    assert!(g.animated());
    // saved and loaded back unchanged
    let text = g.to_ron();
    assert!(text.contains(r#""keys""#), "{text}");
    assert_eq!(graph::load_str(&text, "jet.ron").unwrap(), g);
    let s = gasfx::compile::compile(&g, "jet", 0.25).unwrap();
    let k = s.setup.substeps as usize;
    let mut e = Executor::new(s);
    let emitted: Vec<usize> = (0..5).map(|_| e.step().unwrap().emitted).collect();
    // the key at frame 3 holds from frame 3's moment (the end of its step) on, so frame
    // 4's step is the first to emit 60 per substep
    assert_eq!(emitted, [20 * k, 20 * k, 20 * k, 60 * k, 60 * k], "K = {k}");
    // `gasfx check` lists the keys
    let text = gasfx::compile::compile(&g, "jet", 0.25).unwrap().describe();
    assert!(
        text.contains("keyed emitter.rate: 1: 20 constant, 3: 60 linear"),
        "{text}"
    );
    // a constant --set replaces the keys
    graph::apply_override(&mut g, "emitter.rate=30").unwrap();
    assert!(!g.animated());
}

/// Between keys a live value moves at every particle substep, not once a frame: a rate
/// keyed linearly from 0 at frame 1 to 30 at frame 2 gives substep s of frame 2 (which
/// starts at frame 1 + s/K) round(30 s / K) particles.
#[test]
fn a_keyed_rate_moves_within_a_frame_at_every_substep() {
    let mut g = graph::load_file(&common::graph_path("jet")).unwrap();
    graph::apply_override(&mut g, r#"emitter.rate={"keys": [(1, 0), (2, 30)]}"#).unwrap();
    let s = gasfx::compile::compile(&g, "jet", 0.25).unwrap();
    let k = s.setup.substeps;
    assert!(k >= 2, "K = {k}");
    let mut e = Executor::new(s);
    let want: usize = (0..k)
        .map(|s| (30.0 * s as f64 / k as f64).round() as usize)
        .sum();
    assert!(want > 0);
    assert_eq!(
        e.step().unwrap().emitted,
        0,
        "frame 1's step is before the first key's 0"
    );
    assert_eq!(e.step().unwrap().emitted, want, "K = {k}");
    assert_eq!(
        e.step().unwrap().emitted,
        30 * k,
        "from frame 2's moment on: 30"
    );
}

#[test]
fn animated_runs_are_the_same_bits_on_any_thread_count_and_after_a_resume() {
    let dir = tempfile::tempdir().unwrap();
    let args = |out: &std::path::Path, frames: &str, threads: &str| -> Vec<String> {
        [
            "run",
            &graph("jet"),
            "--scale",
            "0.25",
            "--frames",
            frames,
            "--threads",
            threads,
            "--quiet",
            "--no-render",
            "--set",
            r#"grid.vorticity={"keys": [(1, 0.0), (6, 0.4, "smooth"), (8, 0.1)]}"#,
            "--set",
            r#"emitter.rate={"keys": [(1, 10), (5, 70)]}"#,
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let hashes = |out: &std::path::Path| -> Vec<String> {
        common::stats_lines(out)
            .iter()
            .map(|v| v["density_hash"].as_str().unwrap().to_string())
            .collect()
    };
    let (a, b, c) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("c"),
    );
    assert_success(&run(&args(&a, "1-8", "1")));
    assert_success(&run(&args(&b, "1-8", "2")));
    assert_eq!(hashes(&a), hashes(&b), "1 and 2 threads");
    assert_success(&run(&args(&c, "1-4", "2")));
    let mut again = args(&c, "1-8", "2");
    again.push("--resume".into());
    assert_success(&run(&again));
    assert_eq!(hashes(&c), hashes(&a), "resumed after frame 4");
    // and the keys did something: not the run without them
    let plain = dir.path().join("plain");
    assert_success(&run(&[
        "run",
        &graph("jet"),
        "--scale",
        "0.25",
        "--frames",
        "1-8",
        "--quiet",
        "--no-render",
        "--out",
        plain.to_str().unwrap(),
    ]));
    assert_ne!(hashes(&plain), hashes(&a));
}

/// The editor's keying: a key at a frame makes a parameter keyed, another key at another
/// frame is inserted in order, one at the same frame replaces it; removing keys takes the
/// parameter back to a constant; a parameter that resets the simulation is refused.
#[test]
fn keys_set_from_the_editor_insert_replace_and_remove() {
    use gasfx::edit::{remove_key, set_key};
    let mut g = graph::load_file(&common::graph_path("jet")).unwrap();
    set_key(&mut g, "grid", "vorticity", 10.0, ParamValue::Float(0.2)).unwrap();
    set_key(&mut g, "grid", "vorticity", 1.0, ParamValue::Float(0.0)).unwrap();
    set_key(&mut g, "grid", "vorticity", 10.0, ParamValue::Float(0.3)).unwrap();
    let c = g.node("grid").unwrap().curve("vorticity").unwrap().clone();
    let frames: Vec<f64> = c.keys.iter().map(|k| k.frame).collect();
    assert_eq!(frames, [1.0, 10.0]);
    assert_eq!(c.keys[1].value, ParamValue::Float(0.3), "replaced");
    // it loads back as saved
    assert_eq!(graph::load_str(&g.to_ron(), "jet.ron").unwrap(), g);
    assert!(
        set_key(&mut g, "grid", "vorticity", 5.0, ParamValue::Float(500.0)).is_err(),
        "range"
    );
    assert!(
        set_key(&mut g, "emitter", "speed", 5.0, ParamValue::Float(2.0)).is_err(),
        "reset-only"
    );
    remove_key(&mut g, "grid", "vorticity", 1.0).unwrap();
    remove_key(&mut g, "grid", "vorticity", 10.0).unwrap();
    assert!(!g.animated());
    assert_eq!(
        g.node("grid").unwrap().get("vorticity"),
        Some(&ParamValue::Float(0.3))
    );
    assert!(remove_key(&mut g, "grid", "vorticity", 10.0).is_err());
}

/// The simulation's keyed parameters are compiled once into tracks the solver evaluates
/// at every step. For every live parameter of every node kind that has some (each kind
/// is in a shipped graph), keyed, the setup its tracks give at a frame is the one a
/// compile of the graph at that frame gives (the recompilation the tracks replace), at
/// the keys and between them; and every such parameter is covered.
#[test]
fn tracks_give_the_setup_a_compile_at_the_frame_gives_for_every_live_parameter() {
    use gasfx::graph::ParamKind;
    use gasfx::graph::keys::keyable;
    let mut covered = std::collections::BTreeSet::new();
    // parameters whose key changed the setup (a disc emitter's box size does not)
    let mut moved = 0;
    let mut files: Vec<_> = std::fs::read_dir(common::graph_path("jet").parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    files.sort();
    // a value other than `v` inside [min, max]
    let other = |v: f64, min: f64, max: f64| {
        if v < max {
            v + (0.5 * v.abs() + 0.1).min(0.5 * (max - v))
        } else {
            0.5 * (v + min)
        }
    };
    for path in files {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let base = graph::load_file(&path).unwrap();
        for n in &base.nodes {
            let retunes = gasfx::nodes::find_kind(&n.kind).is_some_and(|k| k.retune.is_some());
            if !retunes || n.bypass {
                continue;
            }
            for p in &n.spec().params {
                if !p.live || !keyable(p) || covered.contains(&(n.kind.clone(), p.name)) {
                    continue;
                }
                let text = |v: &ParamValue| match v {
                    ParamValue::Float(x) => format!("{x:?}"),
                    ParamValue::Int(i) => i.to_string(),
                    ParamValue::Vec3(a) => format!("({:?}, {:?}, {:?})", a[0], a[1], a[2]),
                    other => panic!("{other:?} is not keyable"),
                };
                let v0 = n.get(p.name).unwrap().clone();
                let v1 = match (&v0, &p.kind) {
                    (ParamValue::Float(x), ParamKind::Float { min, max }) => {
                        ParamValue::Float(other(*x, *min, *max))
                    }
                    (ParamValue::Int(i), ParamKind::Int { max, .. }) => {
                        ParamValue::Int(if i < max { i + 1 } else { i - 1 })
                    }
                    (ParamValue::Vec3(a), ParamKind::Vec3 { min, max }) => {
                        ParamValue::Vec3(a.map(|x| other(x, *min, *max)))
                    }
                    other => panic!("{other:?}"),
                };
                let mut g = base.clone();
                let keys = format!(
                    r#"{}.{}={{"keys": [(1, {}), (4, {}, "smooth"), (6, {})]}}"#,
                    n.id,
                    p.name,
                    text(&v0),
                    text(&v1),
                    text(&v0)
                );
                graph::apply_override(&mut g, &keys).unwrap();
                let s = gasfx::compile::compile(&g, &name, 0.25).unwrap();
                let tracks = s
                    .tracks
                    .as_ref()
                    .expect("a keyed live parameter has a track");
                assert!(tracks.nodes().any(|id| id == n.id), "{keys}");
                for f in [1.0, 2.5, 4.0, 5.3, 7.0] {
                    let want = gasfx::compile::compile(&g.at_frame(f), &name, 0.25)
                        .unwrap()
                        .setup;
                    let mut got = s.setup.clone();
                    tracks.apply(f, &mut got);
                    assert!(got == want, "{name}: {keys} at frame {f}");
                    if f == 4.0 && got != s.setup {
                        moved += 1;
                    }
                }
                covered.insert((n.kind.clone(), p.name));
            }
        }
    }
    for k in gasfx::nodes::KINDS.iter().filter(|k| k.retune.is_some()) {
        for p in (k.spec)().params.iter().filter(|p| p.live && keyable(p)) {
            assert!(
                covered.contains(&(k.kind.to_string(), p.name)),
                "{}.{} is in no shipped graph: key it in a test graph",
                k.kind,
                p.name
            );
        }
    }
    eprintln!("{} parameters, {moved} moved the setup", covered.len());
    assert!(
        covered.len() > 40 && moved + 3 > covered.len(),
        "{} parameters, {moved} moved the setup",
        covered.len()
    );
}
