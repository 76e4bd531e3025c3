//! The Open Job Description template passes the OpenJD model's validation (the
//! `openjd-model` crate, which passes the upstream conformance suite), has the steps and
//! task counts it should, and a broken one is rejected. CI also runs it end to end with
//! the reference `openjd` CLI.

mod common;

use common::{assert_success, graph, run};
use openjd_model::template::parse;
use openjd_model::{CallerLimits, DocumentType};

fn template(args: &[&str]) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job.yaml");
    let graph = graph("jet");
    let mut a = vec!["farm", "openjd", &graph, "-o", out.to_str().unwrap()];
    a.extend_from_slice(args);
    let o = run(&a);
    assert_success(&o);
    let text = std::fs::read_to_string(&out).unwrap();
    let limits = CallerLimits::default();
    let value =
        parse::document_string_to_object(&text, DocumentType::Yaml, &limits).expect("valid YAML");
    parse::decode_job_template(value.clone(), None, &limits)
        .unwrap_or_else(|e| panic!("OpenJD rejects the template: {e:?}\n{text}"));
    value
}

#[test]
fn openjd_template_is_valid_with_one_sim_task_per_wedge_and_render_chunks() {
    let t = template(&[
        "--frames",
        "1-25",
        "--chunk",
        "10",
        "--wedge",
        "grid.vorticity=0.02,0.05,0.1",
        "--wedge",
        "drag.kd=2,4",
    ]);
    let steps = t["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 2);
    assert_eq!(steps[0]["name"], "Simulate");
    assert_eq!(
        steps[0]["parameterSpace"]["taskParameterDefinitions"][0]["range"], "0-5",
        "3 x 2 wedges"
    );
    let sim_args: Vec<&str> = steps[0]["script"]["actions"]["onRun"]["args"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(
        sim_args.contains(&"--resume")
            && sim_args.contains(&"--no-render")
            && sim_args.contains(&"{{Task.Param.Wedge}}"),
        "{sim_args:?}"
    );
    assert_eq!(steps[1]["dependencies"][0]["dependsOn"], "Simulate");
    let frames = &steps[1]["parameterSpace"]["taskParameterDefinitions"][0]["range"];
    assert_eq!(frames, &serde_json::json!(["1-10", "11-20", "21-25"]));
    assert_eq!(steps[1]["parameterSpace"]["combination"], "Wedge * Frames");
}

#[test]
fn without_wedges_the_simulation_is_a_single_task() {
    let t = template(&["--frames", "1-4", "--chunk", "4"]);
    assert!(t["steps"][0].get("parameterSpace").is_none());
    assert_eq!(
        t["steps"][1]["parameterSpace"]["taskParameterDefinitions"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
}

#[test]
fn the_validator_used_above_rejects_a_broken_template() {
    let limits = CallerLimits::default();
    let mut t = template(&["--frames", "1-4"]);
    t["steps"][1]["dependencies"][0]["dependsOn"] = serde_json::json!("NoSuchStep");
    assert!(parse::decode_job_template(t, None, &limits).is_err());
}

#[test]
fn a_wedge_that_does_not_compile_is_refused_before_writing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("job.yaml");
    let o = run(&[
        "farm",
        "openjd",
        &graph("jet"),
        "--frames",
        "1-4",
        "--wedge",
        "grid.vorticity=0.1,-5",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "bad input");
    assert!(String::from_utf8_lossy(&o.stderr).contains("out of range"));
    assert!(!out.exists());
}
