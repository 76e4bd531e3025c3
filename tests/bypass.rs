//! Node bypass: a bypassed stage passes its input through, a bypassed source, force
//! field or output is left out; the flag is saved in the file and a toggle resets the
//! simulation.

mod common;

use gasfx::compile::{self, ChangeCost, change_cost};
use gasfx::graph::{self, Graph};
use gasfx::runtime::Executor;

fn load(name: &str) -> Graph {
    graph::load_file(&common::graph_path(name)).unwrap()
}

fn bypassed(mut g: Graph, id: &str) -> Graph {
    g.node_mut(id).unwrap().bypass = true;
    g
}

#[test]
fn a_bypassed_stage_passes_its_input_through() {
    let g = load("jet");
    let s = compile::compile(&g, "jet", 0.25).unwrap();
    assert!(s.setup.coupling.drag.is_some());
    let s = compile::compile(&bypassed(g.clone(), "drag"), "jet", 0.25).unwrap();
    assert!(s.setup.coupling.drag.is_none(), "no drag");
    assert!(
        s.describe().contains("bypassed: drag"),
        "gasfx check says so"
    );
    assert!(
        s.setup.coupling.convert.is_some(),
        "the converter still converts"
    );
    // with the converter bypassed nothing converts, frame after frame
    let s = compile::compile(&bypassed(g, "converter"), "jet", 0.25).unwrap();
    assert!(s.setup.coupling.convert.is_none());
    let mut e = Executor::new(s);
    for _ in 0..3 {
        let r = e.step().unwrap();
        assert_eq!(r.converted, 0);
        assert!(r.particles > 0);
    }
}

#[test]
fn a_bypassed_source_force_or_output_is_left_out() {
    let g = load("smokestack");
    let all = compile::compile(&g, "smokestack", 0.25).unwrap();
    let wind = g
        .nodes
        .iter()
        .find(|n| n.kind == "wind")
        .unwrap()
        .id
        .clone();
    let s = compile::compile(&bypassed(g.clone(), &wind), "smokestack", 0.25).unwrap();
    assert_eq!(
        s.setup.forces.len() + 1,
        all.setup.forces.len(),
        "the wind is out"
    );
    let out = g
        .nodes
        .iter()
        .find(|n| n.kind == "image_output")
        .unwrap()
        .id
        .clone();
    let s = compile::compile(&bypassed(g.clone(), &out), "smokestack", 0.25).unwrap();
    assert!(
        s.images.is_empty() && !all.images.is_empty(),
        "no frames are written"
    );
    let e = compile::compile(&bypassed(g, "grid"), "smokestack", 0.25).unwrap_err();
    assert!(e.to_string().contains("bypassed"), "{e}");
}

#[test]
fn bypass_is_saved_and_a_toggle_resets() {
    let g = load("jet");
    let b = bypassed(g.clone(), "drag");
    let text = b.to_ron();
    assert_eq!(text.matches("bypass: true").count(), 1, "{text}");
    assert!(
        !g.to_ron().contains("bypass"),
        "an unbypassed graph does not mention it"
    );
    assert_eq!(graph::load_str(&text, "b.ron").unwrap(), b);
    assert_eq!(change_cost(&g, &b), ChangeCost::Reset);
}
