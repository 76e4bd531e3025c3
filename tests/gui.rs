//! The GUI driven through its real widgets with egui_kittest (AccessKit labels, pointer
//! and key events; no window): the node finder, wiring by dragging between pins, a
//! refused wire, undo/redo, a parameter drag, saving — and the saved file loaded headless.
//! The snapshot test renders the editor with the Jet scene through wgpu (lavapipe in CI);
//! update it with `UPDATE_SNAPSHOTS=1 cargo test --test gui`.
#![cfg(feature = "gui")]

use eframe::egui;
use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use gasfx::edit::{self, Document};
use gasfx::graph::{self, Graph, PortRef};
use gasfx::gui::{App, Options, pin_position, title_position};
use std::path::Path;
use std::time::{Duration, Instant};

fn options() -> Options {
    Options {
        graph: None,
        play: false,
        scale: 0.2,
    }
}

fn harness(doc: Document) -> Harness<'static, App> {
    let mut h = harness_compiling(doc);
    settle(&mut h);
    h
}

/// The app on `doc`, its first compile still running.
fn harness_compiling(doc: Document) -> Harness<'static, App> {
    let opts = options();
    Harness::builder()
        .with_size(egui::Vec2::new(1400.0, 900.0))
        .build_eframe(move |cc| App::new(cc, doc, &opts))
}

/// Runs the app until the graph's compile is in (it runs on its own thread).
fn settle(h: &mut Harness<'static, App>) {
    let t = Instant::now();
    h.run();
    while h.state().compiling() {
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "the compile never ended"
        );
        std::thread::sleep(Duration::from_millis(10));
        h.run();
    }
}

fn port(s: &str) -> PortRef {
    PortRef::parse(s).unwrap()
}

/// Presses on the pin `from`, moves to the pin `to` and releases, frame by frame.
fn drag_wire(h: &mut Harness<'static, App>, from: (&str, &str), to: (&str, &str)) {
    let ctx = h.ctx.clone();
    let pins = |ctx: &egui::Context| {
        (
            pin_position(ctx, from.0, from.1, false).expect("output pin drawn"),
            pin_position(ctx, to.0, to.1, true).expect("input pin drawn"),
        )
    };
    // the worker's first reports (errors shown on nodes) can still resize nodes: wait
    // until the pins stay where they are
    let mut last = pins(&ctx);
    let mut still = 0;
    for _ in 0..200 {
        std::thread::sleep(Duration::from_millis(10));
        h.run();
        let now = pins(&ctx);
        still = if now == last { still + 1 } else { 0 };
        last = now;
        if still >= 5 {
            break;
        }
    }
    let (a, b) = last;
    h.hover_at(a);
    h.run();
    h.drag_at(a);
    h.run();
    for k in 1..=6 {
        h.hover_at(a + (b - a) * (k as f32 / 6.0));
        h.run();
    }
    h.drop_at(b);
    h.run();
}

/// Drags from `c` 40 points to the right in five moves (a number widget's drag).
fn drag_right(h: &mut Harness<'static, App>, c: egui::Pos2) {
    h.hover_at(c);
    h.run();
    h.drag_at(c);
    h.run();
    for k in 1..=5 {
        h.hover_at(c + egui::vec2(8.0 * k as f32, 0.0));
        h.run();
    }
    h.drop_at(c + egui::vec2(40.0, 0.0));
    h.run();
}

#[test]
fn finder_adds_a_node_and_undo_redo_take_it_back() {
    let mut h = harness(Document::untitled());
    let before = h.state().doc.graph.clone();
    h.key_press(egui::Key::Tab);
    h.run();
    h.get_by_label("Add node"); // the finder window is open
    h.get_by_role_and_label(Role::TextInput, "Find")
        .type_text("sphere");
    h.run();
    h.key_press(egui::Key::Enter);
    h.run();
    let g = &h.state().doc.graph;
    assert_eq!(g.nodes.len(), before.nodes.len() + 1);
    assert!(g.node("sphere").is_some_and(|n| n.kind == "sphere"));
    assert!(h.query_by_label("Add node").is_none(), "the finder closes");

    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(h.state().doc.graph, before, "Ctrl+Z removes the node");
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::Z,
    );
    h.run();
    assert!(
        h.state().doc.graph.node("sphere").is_some(),
        "Ctrl+Shift+Z brings it back"
    );
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Y);
    h.run();
    assert!(
        h.state().doc.graph.node("sphere").is_some(),
        "Ctrl+Y redoes too"
    );
}

/// The starter graph with a sphere and a grid source whose shape input is unwired.
fn with_source() -> Document {
    let mut g = edit::starter_graph();
    g.layout.clear();
    let ids = [
        "emitter",
        "sph",
        "drag",
        "converter",
        "grid",
        "merge",
        "render",
        "image_output",
    ];
    for (i, id) in ids.iter().enumerate() {
        g.layout.insert(
            id.to_string(),
            ((i % 4) as f32 * 420.0, (i / 4) as f32 * 340.0),
        );
    }
    edit::add_node(&mut g, "sphere", (0.0, 700.0)).unwrap();
    edit::add_node(&mut g, "grid_source", (420.0, 700.0)).unwrap();
    Document::new(g, None)
}

#[test]
fn dragging_between_pins_wires_them_and_a_mismatch_is_refused_with_the_reason() {
    let mut h = harness(with_source());
    // the graph opens legible, its top left in view; Home frames all of it
    h.key_press(egui::Key::Home);
    h.run();
    assert!(
        h.state().errors.contains_key("grid_source"),
        "the unwired required input is shown on the node"
    );
    drag_wire(&mut h, ("sphere", "shape"), ("grid_source", "shape"));
    let g = &h.state().doc.graph;
    assert!(
        g.links
            .iter()
            .any(|l| l.from == port("sphere.shape") && l.to == port("grid_source.shape")),
        "links: {:?}",
        g.links
    );
    assert!(!h.state().errors.contains_key("grid_source"));

    let before = h.state().doc.graph.clone();
    drag_wire(&mut h, ("emitter", "particles"), ("render", "density"));
    assert_eq!(
        h.state().doc.graph,
        before,
        "a mismatched wire changes nothing"
    );
    let status = h.state().status.clone().unwrap_or_default();
    assert!(
        status.contains("Particles") && status.contains("Density"),
        "status: {status}"
    );
    h.get_by_label_contains("the port types differ");
}

#[test]
fn a_parameter_drag_is_one_undo_step_and_save_writes_what_run_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("effect.ron");
    let mut d = Document::untitled();
    d.save_as(&path).unwrap();
    let mut h = harness(Document::open(&path).unwrap());
    h.state_mut().inspected = Some("grid".into());
    h.run();
    let v0 = h.state().doc.graph.node("grid").unwrap().f32("vorticity");
    let r = h
        .get_by_role_and_label(Role::SpinButton, "vorticity")
        .rect();
    let c = r.center();
    drag_right(&mut h, c);
    let v1 = h.state().doc.graph.node("grid").unwrap().f32("vorticity");
    assert!(v1 > v0, "dragging right raised vorticity: {v0} -> {v1}");
    assert!(
        h.state().doc.title().starts_with('●'),
        "unsaved changes show in the title"
    );

    // the drag is one step
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(
        h.state().doc.graph.node("grid").unwrap().f32("vorticity"),
        v0
    );
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Y);
    h.run();
    assert_eq!(
        h.state().doc.graph.node("grid").unwrap().f32("vorticity"),
        v1
    );

    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::S);
    h.run();
    assert!(!h.state().doc.is_dirty());
    let saved = graph::load_file(&path).expect("the saved file loads as a complete graph");
    // the expected graph: the new document with the dragged value, nothing else changed
    let mut expected: Graph = edit::starter_graph();
    let dragged = h
        .state()
        .doc
        .graph
        .node("grid")
        .unwrap()
        .get("vorticity")
        .cloned();
    edit::set_param(&mut expected, "grid", "vorticity", dragged.unwrap()).unwrap();
    assert_eq!(saved, expected);
    assert_eq!(saved.node("grid").unwrap().f32("vorticity"), v1);
    gasfx::compile::compile(&saved, "effect.ron", 0.25).expect("and `gasfx run` can compile it");
}

fn wait_for_frame(h: &mut Harness<'static, App>, frame: i64) {
    let t = Instant::now();
    while h.state().timeline.latest().is_none_or(|f| f.frame < frame) {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "no frame {frame} in 120 s"
        );
        std::thread::sleep(Duration::from_millis(20));
        h.step();
    }
}

/// The app on `doc` at `scale`, drawn through wgpu in a 1280×800 window, run once.
fn wgpu_app(doc: Document, scale: f32) -> Harness<'static, App> {
    let opts = Options { scale, ..options() };
    let mut h = Harness::builder()
        .with_size(egui::Vec2::new(1280.0, 800.0))
        .wgpu()
        .build_eframe(move |cc| App::new(cc, doc, &opts));
    settle(&mut h);
    h
}

/// Steps the simulation frame by frame up to `frames`, waiting for each.
fn step_to(h: &mut Harness<'static, App>, frames: i64) {
    for f in 1..=frames {
        h.state_mut().step_frame();
        wait_for_frame(h, f);
    }
}

/// Whether wgpu finds an adapter here (lavapipe counts). CI sets GASFX_REQUIRE_GPU_TESTS
/// so that a missing driver fails there instead of skipping.
fn gpu_available() -> bool {
    let instance = eframe::wgpu::Instance::default();
    let found = pollster::block_on(instance.request_adapter(&Default::default())).is_ok();
    if !found {
        assert!(
            std::env::var_os("GASFX_REQUIRE_GPU_TESTS").is_none(),
            "no wgpu adapter: install mesa-vulkan-drivers (see README, Tests)"
        );
        eprintln!("skipped: no wgpu adapter (install mesa-vulkan-drivers to run it)");
    }
    found
}

#[test]
fn editor_with_the_jet_scene_renders_through_wgpu() {
    if !gpu_available() {
        return;
    }
    let doc = Document::open(Path::new("graphs/jet.ron")).unwrap();
    let mut h = wgpu_app(doc, 0.25);
    assert!(
        h.state().viewport.gpu.is_some(),
        "the viewport draws with wgpu"
    );
    step_to(&mut h, 3);
    h.state_mut().inspected = Some("emitter".into());
    h.run();
    // timings vary from run to run: mask them
    let r = h.get_by_label_contains("s/step").rect();
    // (the label is the last on its row, and may wrap: mask to the window's corner)
    h.mask(egui::Rect::from_min_max(r.min, egui::pos2(1280.0, 800.0)));
    h.snapshot("editor_jet");
}

#[test]
fn clicking_a_title_inspects_dragging_it_moves_the_node_and_keys_duplicate_and_delete() {
    let mut h = harness(Document::untitled());
    // (AccessKit rectangles of the zoomed canvas are unscaled: use the drawn position)
    let title = title_position(&h.ctx, "sph").expect("title drawn");
    h.hover_at(title);
    h.run();
    h.drag_at(title);
    h.run();
    h.drop_at(title);
    h.run();
    assert_eq!(h.state().inspected.as_deref(), Some("sph"));

    let p0 = h.state().doc.graph.layout["sph"];
    let c = title;
    h.hover_at(c);
    h.run();
    h.drag_at(c);
    h.run();
    for k in 1..=5 {
        h.hover_at(c + egui::vec2(0.0, 12.0 * k as f32));
        // the canvas repaints for as long as a node is dragged
        h.run_steps(2);
    }
    h.drop_at(c + egui::vec2(0.0, 60.0));
    h.run();
    let p1 = h.state().doc.graph.layout["sph"];
    assert!(p1.1 > p0.1, "dragged down: {p0:?} -> {p1:?}");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(
        h.state().doc.graph.layout["sph"],
        p0,
        "the move is one undo step"
    );

    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::D);
    h.run();
    assert!(
        h.state().doc.graph.node("sph_2").is_some(),
        "Ctrl+D duplicates"
    );
    h.key_press(egui::Key::Delete);
    h.run();
    assert!(
        h.state().doc.graph.node("sph").is_none(),
        "Delete removes the inspected node"
    );
    assert!(h.state().doc.graph.node("sph_2").is_some());
}

/// The GPU viewport lights the explosion's fireball in flame colours: with the render
/// node's flame_intensity at 0 the same frame is grey smoke under a blue sky.
#[test]
fn the_gpu_viewport_shows_the_flame() {
    if !gpu_available() {
        return;
    }
    // warmth of the 3D view: how much redder than blue it is (smoke is grey, the sky
    // blue)
    let warmth = |intensity: f64| {
        explosion_view(
            &[("flame_intensity", graph::ParamValue::Float(intensity))],
            3,
        )
        .pixels()
        .map(|p| (p.0[0] as i64 - p.0[2] as i64).max(0))
        .sum::<i64>()
    };
    // the graph's own flame_intensity (luminance per metre at 2,000 K)
    let (lit, dark) = (warmth(600.0), warmth(0.0));
    assert!(
        lit > 2 * dark,
        "warmth {lit} with the flame, {dark} without"
    );
}

/// The GPU viewport's 3D view (the top left of the 1280×800 window) of the explosion at
/// half scale, frame `frame`, with the render node's `set` parameters.
fn explosion_view(set: &[(&str, graph::ParamValue)], frame: i64) -> image::RgbaImage {
    let mut doc = Document::open(Path::new("graphs/explosion.ron")).unwrap();
    let r = doc.graph.node_mut("render").unwrap();
    for (name, value) in set {
        r.set(name, value.clone()).unwrap();
    }
    let mut h = wgpu_app(doc, 0.5);
    assert!(h.state().viewport.gpu.is_some());
    step_to(&mut h, frame);
    h.run();
    let img = h.render().expect("wgpu renders the window");
    image::imageops::crop_imm(&img, 10, 30, 920, 360).to_image()
}

/// How many pixels of `a` are darker and how many brighter than `b`'s, by more than 3
/// levels of their summed RGB (the pictures are the same size).
fn darker_and_brighter(a: &image::RgbaImage, b: &image::RgbaImage) -> (usize, usize) {
    let sum = |p: &image::Rgba<u8>| p.0[..3].iter().map(|&c| c as i32).sum::<i32>();
    a.pixels().zip(b.pixels()).fold((0, 0), |(d, br), (p, q)| {
        let (x, y) = (sum(p), sum(q));
        (d + usize::from(x < y - 3), br + usize::from(x > y + 3))
    })
}

/// The GPU viewport draws the explosion's soot with its own albedo, mixed per voxel with
/// the smoke (as the CPU renderer): the same frame is darker with the graph's dark
/// soot_color than with a white one, and the cloud is there either way (soot absorbs as
/// smoke does, so the sky behind it is hidden alike).
#[test]
fn the_gpu_viewport_draws_soot_with_its_own_colour() {
    if !gpu_available() {
        return;
    }
    let picture = |soot: f64| {
        explosion_view(
            &[
                ("soot_color", graph::ParamValue::Vec3([soot; 3])),
                ("flame_intensity", graph::ParamValue::Float(0.0)),
            ],
            8,
        )
    };
    let (dark, white) = (picture(0.05), picture(0.9));
    // pixel by pixel: the cloud is darker with dark soot, and nothing is brighter
    let (darker, brighter) = darker_and_brighter(&dark, &white);
    assert!(
        brighter == 0 && darker > 500,
        "with dark soot {darker} pixels darker, {brighter} brighter than with white"
    );
}

/// The viewport lights dense smoke through octaves of multiple scattering as the CPU
/// renderer does: with four octaves no pixel of the explosion's cloud is darker than with
/// one, and its shadowed parts are brighter.
#[test]
fn the_gpu_viewport_scatters_light_by_octaves() {
    if !gpu_available() {
        return;
    }
    let picture = |octaves: i64| {
        explosion_view(
            &[
                ("octaves", graph::ParamValue::Int(octaves)),
                ("soot_color", graph::ParamValue::Vec3([0.9; 3])),
                ("flame_intensity", graph::ParamValue::Float(0.0)),
            ],
            8,
        )
    };
    let (one, four) = (picture(1), picture(4));
    let (darker, brighter) = darker_and_brighter(&four, &one);
    assert!(
        darker == 0 && brighter > 200,
        "{darker} pixels darker, {brighter} brighter"
    );
}

/// The GPU viewport lights in the render node's light units as the CPU renderer does
/// (`render::LightTerms`): in Cycles' units the key light's phase is 1/4π of gasfx's and
/// the sky a world of the backdrop's colour, so the same cloud is darker and no pixel
/// brighter (the sky behind it is the same).
#[test]
fn the_gpu_viewport_lights_in_the_render_nodes_units() {
    if !gpu_available() {
        return;
    }
    let picture = |units: &str| {
        explosion_view(
            &[
                ("light_units", graph::ParamValue::Text(units.into())),
                ("flame_intensity", graph::ParamValue::Float(0.0)),
            ],
            8,
        )
    };
    let (gasfx, cycles) = (picture("gasfx"), picture("cycles"));
    let (darker, brighter) = darker_and_brighter(&cycles, &gasfx);
    assert!(
        brighter == 0 && darker > 500,
        "in Cycles' units {darker} pixels darker, {brighter} brighter"
    );
}

/// The GPU viewport lets the flame light the smoke around it as the CPU renderer does
/// (`render::flame_point_light`): the fireball's frame with the render node's
/// flame_light on has smoke brighter than with it off, and nothing darker.
#[test]
fn the_gpu_viewport_lets_the_flame_light_its_smoke() {
    if !gpu_available() {
        return;
    }
    let picture = |light: f64| {
        explosion_view(
            &[
                ("flame_light", graph::ParamValue::Float(light)),
                ("soot_color", graph::ParamValue::Vec3([0.6; 3])),
            ],
            3,
        )
    };
    let (lit, unlit) = (picture(1.0), picture(0.0));
    let (darker, brighter) = darker_and_brighter(&lit, &unlit);
    assert!(
        darker == 0 && brighter > 200,
        "with the flame's light {brighter} pixels brighter, {darker} darker"
    );
}

/// The GPU viewport lights the smoke with the render node's fill and point lights as
/// the CPU renderer does (`Scene::lights_at`): each on makes the smoke brighter than
/// with the key alone, and nothing darker.
#[test]
fn the_gpu_viewport_lights_smoke_with_the_fill_and_the_point_light() {
    if !gpu_available() {
        return;
    }
    let base = [
        ("flame_intensity", graph::ParamValue::Float(0.0)),
        ("soot_color", graph::ParamValue::Vec3([0.7; 3])),
    ];
    let picture = |extra: &[(&str, graph::ParamValue)]| {
        let mut p = base.to_vec();
        p.extend_from_slice(extra);
        explosion_view(&p, 8)
    };
    let key = picture(&[]);
    let fill = picture(&[
        ("fill_intensity", graph::ParamValue::Float(0.6)),
        ("fill_direction", graph::ParamValue::Vec3([-1.0, 0.3, -0.5])),
    ]);
    let (darker, brighter) = darker_and_brighter(&fill, &key);
    assert!(
        darker == 0 && brighter > 200,
        "with the fill {brighter} pixels brighter, {darker} darker"
    );
    let point = picture(&[
        ("point_intensity", graph::ParamValue::Float(2.0)),
        ("point_position", graph::ParamValue::Vec3([0.5, 0.3, 0.9])),
    ]);
    let (darker, brighter) = darker_and_brighter(&point, &key);
    assert!(
        darker == 0 && brighter > 200,
        "with the point light {brighter} pixels brighter, {darker} darker"
    );
}

/// Where the system's file dialog cannot open (no xdg-desktop-portal), the app asks for
/// the path itself: the prompt takes a typed path and Enter saves the graph there, and
/// Cancel closes it without doing anything.
#[test]
fn the_path_prompt_saves_where_the_system_dialog_cannot_open() {
    let mut h = harness(with_source());
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("typed.ron");
    h.state_mut().ask_path(gasfx::gui::PathPurpose::SaveAs);
    h.run();
    // the prompt offers a name; replace it with the typed path
    h.state_mut().path_prompt.as_mut().unwrap().text.clear();
    h.run();
    h.get_by_role_and_label(Role::TextInput, "Path")
        .type_text(target.to_str().unwrap());
    h.run();
    h.get_by_label("OK").click();
    h.run();
    assert!(h.state().path_prompt.is_none(), "the prompt closes");
    let saved = graph::load_draft_file(&target).expect("saved where typed");
    assert_eq!(saved.nodes.len(), h.state().doc.graph.nodes.len());
    h.state_mut().ask_path(gasfx::gui::PathPurpose::Open);
    h.run();
    h.get_by_label("Cancel").click();
    h.run();
    assert!(h.state().path_prompt.is_none());
}

/// A layout with NaN, infinite or absurd positions (the file loader refuses them, but an
/// edit or a paste could make one) never reaches egui-snarl, which would panic drawing
/// its wires: the nodes are drawn at their default places.
#[test]
fn non_finite_positions_never_reach_the_node_editor() {
    let mut doc = with_source();
    let ids: Vec<String> = doc.graph.nodes.iter().map(|n| n.id.clone()).collect();
    for (id, p) in ids
        .iter()
        .zip([(f32::NAN, 0.0), (f32::INFINITY, 1.0), (0.0, -3e9)])
    {
        doc.graph.layout.insert(id.clone(), p);
    }
    let mut h = harness(doc);
    for _ in 0..3 {
        h.run();
    }
    for id in ids.iter().take(3) {
        let p = title_position(&h.ctx, id).expect("the node is drawn");
        assert!(p.x.is_finite() && p.y.is_finite(), "{id}: {p:?}");
    }
}

/// The inspector's Bypass box bypasses the node (one undo step) and its title says so.
#[test]
fn the_bypass_box_bypasses_the_inspected_node_and_undo_restores_it() {
    let doc = Document::open(Path::new("graphs/jet.ron")).unwrap();
    let mut h = harness(doc);
    h.state_mut().inspected = Some("drag".into());
    h.run();
    h.get_by_label("Bypass").click();
    h.run();
    assert!(h.state().doc.graph.node("drag").unwrap().bypass);
    assert!(
        h.query_by_label_contains("bypassed").is_some(),
        "the node's title says so"
    );
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert!(
        !h.state().doc.graph.node("drag").unwrap().bypass,
        "Ctrl+Z turns it off"
    );
}

/// A keyed parameter shows in the inspector as keyed (its value comes from the curve at
/// each frame), not as a constant widget that would not change it.
#[test]
fn the_inspector_shows_a_keyed_parameter_as_keyed() {
    let mut doc = Document::open(Path::new("graphs/jet.ron")).unwrap();
    graph::apply_override(
        &mut doc.graph,
        r#"grid.vorticity={"keys": [(1, 0.0), (20, 0.2, "smooth"), (40, 0.1)]}"#,
    )
    .unwrap();
    let mut h = harness(doc);
    h.state_mut().inspected = Some("grid".into());
    h.run();
    assert!(
        h.query_by_label_contains("vorticity: keyed, 3 keys over frames 1–40")
            .is_some(),
        "the keyed label"
    );
}

/// The inspector's key button keys a parameter at the shown frame, and unkey takes the
/// key back out (each one undo step).
#[test]
fn the_key_button_keys_a_parameter_and_unkey_removes_it() {
    let doc = Document::open(Path::new("graphs/jet.ron")).unwrap();
    let mut h = harness(doc);
    h.state_mut().inspected = Some("grid".into());
    h.run();
    // the grid's live numbers in order: buoyancy_smoke, buoyancy_temperature, vorticity
    h.get_all_by_label("key")
        .nth(2)
        .expect("a key button per live number")
        .click();
    h.run();
    let c = h
        .state()
        .doc
        .graph
        .node("grid")
        .unwrap()
        .curve("vorticity")
        .cloned();
    let c = c.expect("vorticity is keyed");
    assert_eq!(c.keys.len(), 1);
    assert_eq!(
        c.keys[0].frame, 1.0,
        "at the shown frame (nothing simulated: 1)"
    );
    h.get_by_label("unkey").click();
    h.run();
    assert!(!h.state().doc.graph.animated(), "unkey leaves a constant");
}

/// A keyed parameter's previous/next key buttons go to the key's frame where it has been
/// simulated, and say how to get there where not.
#[test]
fn previous_and_next_key_go_to_the_keys_frames() {
    let mut doc = Document::open(Path::new("graphs/jet.ron")).unwrap();
    graph::apply_override(
        &mut doc.graph,
        r#"grid.vorticity={"keys": [(1, 0.0), (3, 0.2, "smooth"), (6, 0.1)]}"#,
    )
    .unwrap();
    let mut h = harness(doc);
    h.state_mut().inspected = Some("grid".into());
    for f in 1..=4 {
        h.state_mut().step_frame();
        wait_for_frame(&mut h, f);
    }
    h.run();
    assert_eq!(h.state().shown, None, "the newest frame (4) is shown");
    h.get_by_label("◀ key").click();
    h.run();
    assert_eq!(h.state().shown, Some(3), "the previous key is at frame 3");
    h.get_by_label("key ▶").click();
    h.run();
    let status = h.state().status.clone().unwrap_or_default();
    assert!(status.contains("frame 6 is not simulated yet"), "{status}");
    assert_eq!(h.state().shown, Some(3), "it stays where it was");
}

/// Dragging a keyed parameter's widget sets its key at the shown frame as one undo step.
#[test]
fn a_keyed_widget_drag_is_one_undo_step() {
    let mut doc = Document::open(Path::new("graphs/jet.ron")).unwrap();
    graph::apply_override(
        &mut doc.graph,
        r#"grid.vorticity={"keys": [(1, 0.05), (20, 0.1)]}"#,
    )
    .unwrap();
    let mut h = harness(doc);
    h.state_mut().inspected = Some("grid".into());
    h.run();
    let before = h.state().doc.graph.clone();
    let c = h
        .get_by_role_and_label(Role::SpinButton, "vorticity")
        .rect()
        .center();
    drag_right(&mut h, c);
    let curve = |h: &Harness<'static, App>| {
        h.state()
            .doc
            .graph
            .node("grid")
            .unwrap()
            .curve("vorticity")
            .cloned()
            .unwrap()
    };
    let k = curve(&h);
    assert_eq!(k.keys.len(), 2, "the key at the shown frame (1) moved");
    assert!(
        matches!(k.keys[0].value, graph::ParamValue::Float(v) if v > 0.05),
        "{:?}",
        k.keys[0]
    );
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(
        h.state().doc.graph,
        before,
        "one undo takes the whole drag back"
    );
}

/// The GPU viewport draws a sparse simulation's window where it lies in the box: the
/// Jet with `sparse` on looks as it does dense (frame 8, the 3D view): the two differ far
/// less than frame 8 differs from frame 1 (which is what the smoke drawn in between is).
#[test]
fn the_gpu_viewport_places_a_sparse_window_in_its_box() {
    if !gpu_available() {
        return;
    }
    let view = |sparse: bool, frames: i64| {
        let mut doc = Document::open(Path::new("graphs/jet.ron")).unwrap();
        doc.graph
            .node_mut("grid")
            .unwrap()
            .set("sparse", graph::ParamValue::Bool(sparse))
            .unwrap();
        let mut h = wgpu_app(doc, 1.0);
        // the smoke alone: no particles, and no outlines (a sparse view outlines its window)
        h.state_mut().viewport.overlays.particles = false;
        h.state_mut().viewport.overlays.domain = false;
        h.run();
        step_to(&mut h, frames);
        let latest = h.state().timeline.latest().unwrap();
        assert_eq!(latest.report.window.is_some(), sparse);
        if let Some(w) = latest.report.window {
            assert!(
                w[0] > 0 && w[2] > 0,
                "the window lies inside the box: {w:?}"
            );
        }
        h.run();
        let img = h.render().expect("wgpu renders the window");
        image::imageops::crop_imm(&img, 10, 30, 920, 360).to_image()
    };
    let diff = |a: &image::RgbaImage, b: &image::RgbaImage| {
        a.pixels()
            .zip(b.pixels())
            .map(|(p, q)| {
                (0..3)
                    .map(|c| (p.0[c] as i64 - q.0[c] as i64).abs())
                    .sum::<i64>()
            })
            .sum::<i64>()
    };
    let (early, dense, sparse) = (view(false, 1), view(false, 8), view(true, 8));
    let (smoke, apart) = (diff(&dense, &early), diff(&dense, &sparse));
    assert!(smoke > 0, "the dense jet shows smoke");
    assert!(
        apart * 10 < smoke,
        "sparse and dense differ by {apart}, frames 8 and 1 by {smoke}"
    );
}

/// The GPU viewport draws a moving obstacle as a surface where it is at every frame:
/// the rocket body of `rocket_body.ron` (a capped cylinder that lifts off) is what
/// differs between the 3D view with the solids shown and hidden, it is a solid column
/// (its rows are as wide as each other within a few pixels over its middle, as a
/// cylinder's silhouette is), and by frame 36 it has risen.
#[test]
fn the_gpu_viewport_draws_a_moving_obstacle_where_it_is() {
    if !gpu_available() {
        return;
    }
    let doc = Document::open(Path::new("graphs/rocket_body.ron")).unwrap();
    let mut h = wgpu_app(doc, 0.5);
    h.state_mut().viewport.overlays.particles = false;
    h.state_mut().viewport.overlays.domain = false;
    h.run();
    // the rows and columns where the view with the solids differs from the one without
    let body = |h: &mut Harness<'static, App>, frame: i64| {
        // from the frame shown on, one step at a time (no step left in flight while
        // the two views are drawn)
        while let Some(next) = h
            .state()
            .timeline
            .latest()
            .map_or(Some(1), |f| (f.frame < frame).then_some(f.frame + 1))
        {
            h.state_mut().step_frame();
            wait_for_frame(h, next);
        }
        let mut view = |solids: bool| {
            h.state_mut().viewport.overlays.solids = solids;
            h.run();
            h.run();
            let img = h.render().expect("wgpu renders the window");
            image::imageops::crop_imm(&img, 10, 30, 920, 360).to_image()
        };
        let (with, without) = (view(true), view(false));
        let mut rows: std::collections::BTreeMap<u32, (u32, u32)> = Default::default();
        for (x, y, p) in with.enumerate_pixels() {
            let q = without.get_pixel(x, y);
            if (0..3).any(|c| (p.0[c] as i32 - q.0[c] as i32).abs() > 12) {
                let r = rows.entry(y).or_insert((x, x));
                *r = (r.0.min(x), r.1.max(x));
            }
        }
        // the launch pad, standing still, spans the width of the box: the rows of the
        // body are those narrower than a fifth of the view
        rows.retain(|_, &mut (a, b)| b - a < 180);
        rows
    };
    let early = body(&mut h, 2);
    let late = body(&mut h, 36);
    for rows in [&early, &late] {
        assert!(rows.len() > 20, "the body shows: {} rows", rows.len());
        // the middle half of its height: one column of steady width
        let mid: Vec<u32> = rows
            .values()
            .skip(rows.len() / 4)
            .take(rows.len() / 2)
            .map(|(a, b)| b - a + 1)
            .collect();
        let (lo, hi) = (mid.iter().min().unwrap(), mid.iter().max().unwrap());
        assert!(
            *lo >= 4 && hi - lo <= 4,
            "widths {lo}..{hi} over the middle"
        );
    }
    let top = |rows: &std::collections::BTreeMap<u32, (u32, u32)>| *rows.keys().next().unwrap();
    assert!(
        top(&late) + 2 < top(&early),
        "the body rose: its top at row {} by frame 2, {} by frame 36",
        top(&early),
        top(&late)
    );
}

/// A closed UV sphere of `2 × segments × (rings − 1)` triangles, radius `r` around `c`, as OBJ.
fn sphere_obj(rings: usize, segments: usize, r: f64, c: [f64; 3]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    // the poles, then each inner ring
    writeln!(s, "v {} {} {}", c[0], c[1] + r, c[2]).unwrap();
    for i in 1..rings {
        let t = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let p = std::f64::consts::TAU * j as f64 / segments as f64;
            let (x, y, z) = (t.sin() * p.cos(), t.cos(), t.sin() * p.sin());
            writeln!(s, "v {} {} {}", c[0] + r * x, c[1] + r * y, c[2] + r * z).unwrap();
        }
    }
    writeln!(s, "v {} {} {}", c[0], c[1] - r, c[2]).unwrap();
    let ring = |i: usize, j: usize| 2 + (i - 1) * segments + j % segments; // 1-based
    let bottom = 2 + (rings - 1) * segments;
    for j in 0..segments {
        writeln!(s, "f 1 {} {}", ring(1, j + 1), ring(1, j)).unwrap();
        writeln!(
            s,
            "f {bottom} {} {}",
            ring(rings - 1, j),
            ring(rings - 1, j + 1)
        )
        .unwrap();
        for i in 1..rings - 1 {
            let (a, b) = (ring(i, j), ring(i, j + 1));
            let (c2, d) = (ring(i + 1, j), ring(i + 1, j + 1));
            writeln!(s, "f {a} {b} {d}").unwrap();
            writeln!(s, "f {a} {d} {c2}").unwrap();
        }
    }
    s
}

/// The editor compiles off the UI thread: while a mesh node reads and samples a large
/// file (a sphere of 180,000 triangles; `GASFX_MESH_RINGS=708` makes it 1,000,000), the
/// UI keeps drawing frames, under 50 ms (95 % of them; measured 16 ms median, 30 ms worst
/// in a debug build, 1 ms / 6 ms in release, AMD EPYC); the compile's result then starts
/// the simulation.
#[test]
fn the_editor_draws_on_while_a_large_mesh_compiles() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("ball.obj");
    let rings = std::env::var("GASFX_MESH_RINGS").map_or(300, |r| r.parse().unwrap());
    std::fs::write(&obj, sphere_obj(rings, rings, 0.08, [0.3, 0.3, 0.3])).unwrap();
    let mut doc = Document::open(Path::new("graphs/missile_tube.ron")).unwrap();
    let file = format!("tube.file={:?}", obj.display().to_string());
    graph::apply_override(&mut doc.graph, &file).unwrap();
    graph::apply_override(&mut doc.graph, "tube.voxel=0.008").unwrap();
    let mut h = harness_compiling(doc);
    let started = Instant::now();
    let mut times = Vec::new();
    while h.state().compiling() {
        assert!(
            started.elapsed() < Duration::from_secs(600),
            "the compile never ended"
        );
        h.run();
        times.push(h.state().ui_ms());
        std::thread::sleep(Duration::from_millis(5));
    }
    let compile = started.elapsed();
    times.sort_by(f32::total_cmp);
    let worst = times.last().copied().unwrap_or(0.0);
    eprintln!(
        "{} triangles: {} UI frames during a compile of {compile:?}: median {:.1} ms, worst {worst:.1} ms",
        2 * rings * (rings - 1),
        times.len(),
        times.get(times.len() / 2).copied().unwrap_or(0.0)
    );
    assert!(
        times.len() >= 10,
        "the UI drew {} frames while it compiled",
        times.len()
    );
    // (a compile on the UI thread would make one frame as long as the compile, seconds;
    // the 95th percentile leaves the odd frame a busy CI machine stalls)
    let p95 = times[times.len() * 95 / 100];
    assert!(
        p95 < 50.0,
        "UI frames took {p95} ms (95th percentile) while the mesh compiled"
    );
    assert!(
        worst < 250.0,
        "a UI frame took {worst} ms while the mesh compiled"
    );
    // the result is taken: no error, and the simulation's first frame arrives
    h.run();
    assert!(h.state().errors.is_empty() && h.state().graph_error.is_none());
    h.state_mut().step_frame();
    for _ in 0..600 {
        h.run();
        if h.state().timeline.range().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("the compiled graph never ran a frame");
}

/// The README's GUI pictures, drawn by this harness through wgpu (lavapipe here) at
/// 1280×800: `GASFX_GUI_PICTURES=assets cargo test --release --test gui gui_pictures --
/// --ignored` (docs/pictures.sh runs it).
#[test]
#[ignore = "writes the README's GUI pictures (docs/pictures.sh)"]
fn gui_pictures() {
    assert!(gpu_available(), "the pictures need a wgpu adapter");
    let dir = std::path::PathBuf::from(
        std::env::var("GASFX_GUI_PICTURES").unwrap_or_else(|_| "assets".into()),
    );
    let shot = |graph: &str, scale: f32, frame: i64, inspect: &str, name: &str| {
        let doc = Document::open(Path::new(&format!("graphs/{graph}.ron"))).unwrap();
        let mut h = wgpu_app(doc, scale);
        step_to(&mut h, frame);
        h.state_mut().inspected = Some(inspect.into());
        h.run();
        let path = dir.join(name);
        h.render()
            .expect("wgpu renders the window")
            .save(&path)
            .unwrap();
        eprintln!(
            "{}: {graph} at scale {scale}, frame {frame}",
            path.display()
        );
    };
    shot("jet", 0.5, 40, "emitter", "gui_jet.png");
    shot("explosion", 1.0, 13, "fire", "gui_explosion.png");
    shot("flyby", 0.2, 38, "emitter", "gui_keys.png");
    shot("jet_sparse", 0.5, 30, "grid", "gui_sparse.png");
    shot("rocket_body", 0.5, 40, "lift", "gui_rocket_body.png");
}
