//! Open Job Description (the job-template format of AWS Deadline Cloud and others): a
//! template with one resumable simulation task per wedge and render tasks per frame chunk
//! that depend on it, so an existing job system runs gasfx at scale.
//!
//! The template is written as JSON, which is also valid YAML, so `job.yaml` is read by
//! every OpenJD implementation without a YAML emitter here.

use serde_json::{Value, json};
use std::path::Path;

/// What the template runs.
pub struct FarmJob<'a> {
    pub graph_name: &'a str,
    /// Defaults of the PATH job parameters, relative to the template's folder.
    pub graph: &'a Path,
    pub out: &'a Path,
    /// The gasfx command on the workers.
    pub gasfx: &'a str,
    pub frames: (i64, i64),
    /// Frames per render task.
    pub chunk: i64,
    pub scale: f32,
    /// `NODE.PARAM=VALUE` overrides for every task.
    pub sets: &'a [String],
    /// `--wedge` specs; their product is the Wedge task parameter.
    pub wedges: &'a [String],
    pub wedge_count: usize,
}

/// `path` relative to the folder `base` (both absolute): OpenJD requires PATH parameter
/// defaults to be relative to the template's folder.
pub fn relative_to(path: &Path, base: &Path) -> std::path::PathBuf {
    let p: Vec<_> = path.components().collect();
    let b: Vec<_> = base.components().collect();
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = std::path::PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c);
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    out
}

/// Frame ranges of `chunk` frames covering `frames`.
pub fn chunks(frames: (i64, i64), chunk: i64) -> Vec<String> {
    let chunk = chunk.max(1);
    let mut v = Vec::new();
    let mut a = frames.0;
    while a <= frames.1 {
        let b = (a + chunk - 1).min(frames.1);
        v.push(if a == b {
            format!("{a}")
        } else {
            format!("{a}-{b}")
        });
        a = b + 1;
    }
    v
}

/// The arguments shared by the simulation and render tasks.
fn common_args(j: &FarmJob) -> Vec<Value> {
    let mut a: Vec<Value> = vec![
        json!("{{Param.GraphFile}}"),
        json!("--out"),
        json!("{{Param.OutputDir}}"),
        json!("--scale"),
        json!(j.scale.to_string()),
        json!("--log-format"),
        json!("openjd"),
    ];
    for s in j.sets {
        a.push(json!("--set"));
        a.push(json!(s));
    }
    for w in j.wedges {
        a.push(json!("--wedge"));
        a.push(json!(w));
    }
    if !j.wedges.is_empty() {
        a.push(json!("--wedge-index"));
        a.push(json!("{{Task.Param.Wedge}}"));
    }
    a
}

/// A PATH job parameter; OpenJD only allows defaults inside the template's folder, so a
/// path outside it becomes a required parameter (`-p NAME=...` when submitting).
fn path_param(name: &str, object: &str, flow: &str, rel: &Path, description: &str) -> Value {
    let mut p = json!({"name": name, "type": "PATH", "objectType": object, "dataFlow": flow, "description": description});
    if !rel.starts_with("..") {
        p["default"] = json!(rel.display().to_string());
    }
    p
}

pub fn openjd_template(j: &FarmJob) -> Value {
    let wedge_param =
        json!({"name": "Wedge", "type": "INT", "range": format!("0-{}", j.wedge_count.max(1) - 1)});
    let mut sim_args = vec![json!("run")];
    sim_args.extend(common_args(j));
    sim_args.extend([
        json!("--frames"),
        json!(format!("{}-{}", j.frames.0, j.frames.1)),
        json!("--no-render"),
        json!("--resume"),
    ]);
    let mut render_args = vec![json!("render")];
    render_args.extend(common_args(j));
    render_args.extend([json!("--frames"), json!("{{Task.Param.Frames}}")]);
    let mut simulate = json!({
        "name": "Simulate",
        "description": "Simulates every frame once, writing each frame's render cache and keeping the newest full states (and every 10th); a retried task resumes from the newest valid one.",
        "script": {"actions": {"onRun": {"command": "{{Param.Gasfx}}", "args": sim_args}}},
    });
    let mut render_space = json!({"taskParameterDefinitions": [{"name": "Frames", "type": "STRING", "range": chunks(j.frames, j.chunk)}]});
    if !j.wedges.is_empty() {
        simulate["parameterSpace"] = json!({"taskParameterDefinitions": [wedge_param.clone()]});
        render_space["taskParameterDefinitions"]
            .as_array_mut()
            .expect("array")
            .push(wedge_param);
        render_space["combination"] = json!("Wedge * Frames");
    }
    json!({
        "specificationVersion": "jobtemplate-2023-09",
        "name": format!("gasfx {}", j.graph_name),
        "description": format!("Simulate and render {} with gasfx, frames {}-{}.", j.graph_name, j.frames.0, j.frames.1),
        "parameterDefinitions": [
            path_param("GraphFile", "FILE", "IN", j.graph, "the gasfx graph (.ron)"),
            path_param("OutputDir", "DIRECTORY", "OUT", j.out, "frames, stats, checkpoints (and wedge folders) go here"),
            {"name": "Gasfx", "type": "STRING", "default": j.gasfx, "description": "the gasfx command on the workers"},
        ],
        "steps": [
            simulate,
            {
                "name": "Render",
                "description": "Renders a chunk of frames from the simulation's checkpoints.",
                "dependencies": [{"dependsOn": "Simulate"}],
                "parameterSpace": render_space,
                "script": {"actions": {"onRun": {"command": "{{Param.Gasfx}}", "args": render_args}}},
            },
        ],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_the_range_exactly() {
        assert_eq!(chunks((1, 10), 4), ["1-4", "5-8", "9-10"]);
        assert_eq!(chunks((3, 3), 10), ["3"]);
        assert_eq!(chunks((1, 2), 0), ["1", "2"]);
        assert_eq!(
            relative_to(Path::new("/a/b/g.ron"), Path::new("/a/c")),
            Path::new("../b/g.ron")
        );
        assert_eq!(
            relative_to(Path::new("/a/out"), Path::new("/a")),
            Path::new("out")
        );
        assert_eq!(
            relative_to(Path::new("/a"), Path::new("/a")),
            Path::new(".")
        );
    }
}
