//! The artist's application: node editor, inspector, viewport and transport around one
//! document. It drives the same compiler and executor as `gasfx run` (through
//! `crate::live`), edits through `crate::edit`, and saves exactly the RON `gasfx run`
//! reads. Only this module and its children import egui.

mod graph_view;
mod params;
pub mod viewport;

pub use graph_view::{Action, pin_position, title_position};

use crate::compile::{self, ChangeCost};
use crate::edit::{self, Clip, Document};
use crate::graph::{self, Graph, PortRef};
use crate::live::{self, Command, Event, RenderEvent, Session, Timeline};
use crate::render::RenderParams;
use eframe::egui::{self, Key, KeyboardShortcut, Modifiers};
use graph_view::GraphView;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::Receiver;
use std::time::Instant;
use viewport::Viewport;

/// The scenes shipped with gasfx, built in so the menu works from any folder.
pub const SCENES: &[(&str, &str)] = &[
    ("Jet (Fig 3d, hybrid)", include_str!("../../graphs/jet.ron")),
    ("Missile (Fig 2)", include_str!("../../graphs/missile.ron")),
    ("Rocket (Fig 5)", include_str!("../../graphs/rocket.ron")),
    ("Arch (Fig 4)", include_str!("../../graphs/arch.ron")),
    (
        "Arch, divergence source",
        include_str!("../../graphs/arch_divergence.ron"),
    ),
    (
        "Jet, grid only 150³",
        include_str!("../../graphs/jet_grid_150.ron"),
    ),
    (
        "Jet, grid only 450³",
        include_str!("../../graphs/jet_grid_450.ron"),
    ),
    (
        "Jet, grid only Δt 1/90",
        include_str!("../../graphs/jet_grid_450_dt90.ron"),
    ),
];

/// How the app starts.
#[derive(Debug, Clone, Default)]
pub struct Options {
    pub graph: Option<PathBuf>,
    /// Start simulating at once.
    pub play: bool,
    /// Preview resolution (the grid node's resolution times this).
    pub scale: f32,
}

/// Opens the window; returns when it closes.
pub fn run(opts: Options) -> Result<(), String> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1440.0, 900.0])
            .with_title("gasfx"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let doc = match &opts.graph {
        Some(p) => Document::open(p).map_err(|e| e.to_string())?,
        None => Document::untitled(),
    };
    eframe::run_native(
        "gasfx",
        native,
        Box::new(move |cc| Ok(Box::new(App::new(cc, doc, &opts)))),
    )
    .map_err(|e| format!("cannot open the window: {e}"))
}

/// Something that would drop unsaved changes, waiting for the artist's answer.
#[derive(Debug, Clone)]
enum Discard {
    New,
    Open(PathBuf),
    Scene(usize),
    Quit,
}

struct RenderJob {
    events: Receiver<RenderEvent>,
    frame: i64,
    last: i64,
    out_dir: PathBuf,
}

/// The application state.
pub struct App {
    pub doc: Document,
    view: GraphView,
    pub inspected: Option<String>,
    /// Problems by node id, shown on the nodes.
    pub errors: BTreeMap<String, String>,
    /// A problem of the whole graph (no node to show it on).
    pub graph_error: Option<String>,
    session: Option<Session>,
    /// The graph the running simulation was built from.
    running: Option<Graph>,
    pub timeline: Timeline,
    /// The frame shown (None: the newest).
    pub shown: Option<i64>,
    pub playing: bool,
    generation: u64,
    pub viewport: Viewport,
    pub status: Option<String>,
    finder_at: Option<egui::Pos2>,
    clipboard: Option<Clip>,
    pub scale: f32,
    recent: Vec<PathBuf>,
    confirm: Option<Discard>,
    render_job: Option<RenderJob>,
    last_title: String,
    /// Wall time of the last UI frame, milliseconds.
    ui_ms: f32,
    last_selection: Vec<String>,
    /// The look of the viewport, taken from the graph's first render node.
    look: RenderParams,
    /// For the simulation thread to ask for a repaint when a frame is ready.
    ctx: egui::Context,
}

/// Memory kept for scrubbing back through the session's frames.
pub const TIMELINE_BYTES: usize = 1 << 30;

impl App {
    pub fn new(cc: &eframe::CreationContext<'_>, doc: Document, opts: &Options) -> Self {
        let gpu = viewport::init(cc);
        let mut app = Self {
            doc,
            view: GraphView::default(),
            inspected: None,
            errors: BTreeMap::new(),
            graph_error: None,
            session: None,
            running: None,
            timeline: Timeline::new(TIMELINE_BYTES),
            shown: None,
            playing: false,
            generation: 0,
            viewport: Viewport::new(gpu),
            status: None,
            finder_at: None,
            clipboard: None,
            scale: if opts.scale > 0.0 { opts.scale } else { 0.5 },
            recent: load_recent(),
            confirm: None,
            render_job: None,
            last_title: String::new(),
            ui_ms: 0.0,
            last_selection: Vec::new(),
            look: RenderParams::default(),
            ctx: cc.egui_ctx.clone(),
        };
        app.graph_changed();
        if opts.play {
            app.set_playing(true);
        }
        app
    }

    /// Recompiles after an edit: node errors, and the simulation told what changed.
    fn graph_changed(&mut self) {
        self.errors.clear();
        self.graph_error = None;
        let g = &self.doc.graph;
        for n in &g.nodes {
            for p in &n.spec().inputs {
                if p.required && g.inputs(&n.id, p.name).next().is_none() {
                    self.errors.insert(
                        n.id.clone(),
                        format!("required input `{}` ({}) is not wired", p.name, p.ty.name()),
                    );
                }
            }
        }
        if let Some(n) = g.nodes.iter().find(|n| n.kind == "render") {
            self.look = compile::render_params(n);
        }
        let file = self.file_name();
        let schedule = match compile::compile(g, &file, self.scale) {
            Ok(s) => s,
            Err(e) => {
                let text = if e.hint.is_empty() {
                    e.message.clone()
                } else {
                    format!("{} ({})", e.message, e.hint)
                };
                match &e.node {
                    Some(id) => {
                        self.errors.entry(id.clone()).or_insert(text);
                    }
                    None => self.graph_error = Some(text),
                }
                return;
            }
        };
        let cost = match &self.running {
            Some(old) if self.session.is_some() => compile::change_cost(old, g),
            _ => ChangeCost::Reset,
        };
        match cost {
            // e.g. the frame range: no parameter changed, but playback must know
            ChangeCost::Nothing if self.running.as_ref().is_some_and(|r| r.frames != g.frames) => {
                if let Some(s) = &self.session {
                    s.send(Command::Live(Box::new(schedule)));
                }
            }
            ChangeCost::Nothing => {}
            ChangeCost::Live => {
                if let Some(s) = &self.session {
                    s.send(Command::Live(Box::new(schedule)));
                }
            }
            ChangeCost::Reset => {
                match &self.session {
                    Some(s) => s.send(Command::Reset(Box::new(schedule))),
                    None => {
                        let ctx = self.ctx.clone();
                        self.session = Some(Session::start_with_waker(
                            schedule,
                            std::sync::Arc::new(move || ctx.request_repaint()),
                        ));
                    }
                }
                if self.playing
                    && let Some(s) = &self.session
                {
                    s.send(Command::Play);
                }
            }
        }
        self.running = Some(g.clone());
    }

    fn file_name(&self) -> String {
        self.doc
            .path
            .as_ref()
            .map_or("untitled.ron".into(), |p| p.display().to_string())
    }

    pub fn set_playing(&mut self, on: bool) {
        self.playing = on;
        if let Some(s) = &self.session {
            s.send(if on { Command::Play } else { Command::Pause });
        }
        if on {
            self.shown = None;
        }
    }

    pub fn step_frame(&mut self) {
        self.set_playing(false);
        self.shown = None;
        if let Some(s) = &self.session {
            s.send(Command::Step);
        }
    }

    pub fn reset(&mut self) {
        self.running = None;
        self.graph_changed();
    }

    fn poll_session(&mut self) {
        let Some(s) = &self.session else { return };
        for ev in s.poll() {
            match ev {
                Event::Frame(f) => self.timeline.push(f),
                Event::Reset => {
                    self.timeline.clear();
                    self.shown = None;
                    self.generation += 1;
                }
                Event::Finished => self.playing = false,
                Event::Failed(e) => {
                    self.playing = false;
                    self.status = Some(format!("simulation stopped: {e}"));
                }
            }
        }
    }

    /// Applies one editor action to the document.
    pub fn apply(&mut self, a: Action) {
        let before = self.doc.graph.clone();
        let r = match a {
            Action::Connect(from, to) => self.doc.edit(|g| edit::connect(g, from, to)),
            Action::Disconnect(from, to) => self.doc.edit(|g| {
                edit::disconnect(g, &from, &to);
                Ok(())
            }),
            Action::DropPort(p, input) => self.doc.edit(|g| {
                edit::disconnect_port(g, &p, input);
                Ok(())
            }),
            Action::AddNode {
                kind,
                pos,
                wire_from,
            } => match self.doc.edit(|g| {
                let id = edit::add_node(g, &kind, pos)?;
                if let Some((port, is_input)) = wire_from {
                    wire_new_node(g, &id, &port, is_input)?;
                }
                Ok(id)
            }) {
                Ok(id) => {
                    self.inspected = Some(id);
                    Ok(())
                }
                Err(e) => Err(e),
            },
            Action::Remove(ids) => {
                if self.inspected.as_ref().is_some_and(|i| ids.contains(i)) {
                    self.inspected = None;
                }
                self.doc.edit(|g| {
                    edit::remove_nodes(g, &ids);
                    Ok(())
                })
            }
            Action::Duplicate(ids) => {
                let clip = edit::copy(&self.doc.graph, &ids);
                self.doc
                    .edit(|g| Ok(edit::paste(g, &clip, (40.0, 40.0))))
                    .map(|_| ())
            }
            Action::Frame(ids) => self
                .doc
                .edit(|g| edit::add_comment(g, "comment", &ids))
                .map(|_| ()),
            Action::Moved(moves) => self.doc.edit_continuous(|g| {
                for (id, p) in moves {
                    g.layout.insert(id, p);
                }
                Ok(())
            }),
            Action::SetParam {
                node,
                name,
                value,
                continuous,
            } => {
                let f = |g: &mut Graph| edit::set_param(g, &node, &name, value);
                if continuous {
                    self.doc.edit_continuous(f)
                } else {
                    self.doc.edit(f)
                }
            }
            Action::Inspect(id) => {
                self.inspected = Some(id);
                Ok(())
            }
        };
        match r {
            Ok(()) => {}
            Err(e) => self.status = Some(format!("refused: {e}")),
        }
        if self.doc.graph != before {
            self.graph_changed();
        }
    }

    fn undo(&mut self) {
        if self.doc.undo() {
            self.graph_changed();
        }
    }

    fn redo(&mut self) {
        if self.doc.redo() {
            self.graph_changed();
        }
    }

    fn selection(&self, ctx: &egui::Context) -> Vec<String> {
        let s = self.view.selected(ctx);
        if s.is_empty() {
            self.inspected.iter().cloned().collect()
        } else {
            s
        }
    }

    fn copy(&mut self, ctx: &egui::Context) {
        let ids = self.selection(ctx);
        if ids.is_empty() {
            return;
        }
        let clip = edit::copy(&self.doc.graph, &ids);
        ctx.copy_text(clip.to_ron());
        self.status = Some(format!("copied {} node(s)", clip.nodes.len()));
        self.clipboard = Some(clip);
    }

    fn paste(&mut self) {
        if let Some(clip) = self.clipboard.clone() {
            let before = self.doc.graph.clone();
            let _ = self.doc.edit(|g| Ok(edit::paste(g, &clip, (60.0, 60.0))));
            if self.doc.graph != before {
                self.graph_changed();
            }
        }
    }

    // ---- files ------------------------------------------------------------------------

    fn replace_doc(&mut self, doc: Document) {
        if let Some(p) = &doc.path {
            remember_recent(&mut self.recent, p);
        }
        self.doc = doc;
        self.inspected = None;
        self.view = GraphView::default();
        self.running = None;
        self.graph_changed();
    }

    /// Opens a graph file (asks about unsaved changes first).
    pub fn open_path(&mut self, path: &Path) {
        match Document::open(path) {
            Ok(d) => self.replace_doc(d),
            Err(e) => self.status = Some(format!("cannot open: {e}")),
        }
    }

    fn open_scene(&mut self, i: usize) {
        let (name, text) = SCENES[i];
        match graph::load_str(text, name) {
            Ok(g) => self.replace_doc(Document::new(g, None)),
            Err(e) => self.status = Some(format!("scene {name}: {e}")),
        }
    }

    fn guarded(&mut self, what: Discard, ctx: &egui::Context) {
        if self.doc.is_dirty() {
            self.confirm = Some(what);
        } else {
            self.carry_out(what, ctx);
        }
    }

    fn carry_out(&mut self, what: Discard, ctx: &egui::Context) {
        match what {
            Discard::New => self.replace_doc(Document::untitled()),
            Discard::Open(p) => self.open_path(&p),
            Discard::Scene(i) => self.open_scene(i),
            Discard::Quit => {
                self.doc = Document::new(self.doc.graph.clone(), self.doc.path.clone());
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
    }

    fn open_dialog(&mut self, ctx: &egui::Context) {
        if let Some(p) = rfd::FileDialog::new()
            .add_filter("gasfx graph", &["ron"])
            .pick_file()
        {
            self.guarded(Discard::Open(p), ctx);
        }
    }

    /// Saves to `path`; returns whether it worked.
    pub fn save_to(&mut self, path: &Path) -> bool {
        match self.doc.save_as(path) {
            Ok(()) => {
                remember_recent(&mut self.recent, path);
                self.status = Some(format!("saved {}", path.display()));
                true
            }
            Err(e) => {
                self.status = Some(format!("cannot save {}: {e}", path.display()));
                false
            }
        }
    }

    fn save(&mut self) -> bool {
        match self.doc.path.clone() {
            Some(p) => self.save_to(&p),
            None => self.save_as_dialog(),
        }
    }

    fn save_as_dialog(&mut self) -> bool {
        let name = format!("{}.ron", self.doc.graph.name);
        match rfd::FileDialog::new()
            .add_filter("gasfx graph", &["ron"])
            .set_file_name(name)
            .save_file()
        {
            Some(p) => self.save_to(&p),
            None => false,
        }
    }

    /// Writes the graph's frames at full resolution, as `gasfx run` does.
    pub fn render_frames(&mut self, out_dir: PathBuf) {
        match compile::compile(&self.doc.graph, &self.file_name(), 1.0) {
            Ok(s) => {
                let (first, last) = s.frames;
                self.render_job = Some(RenderJob {
                    events: live::start_render(s, out_dir.clone()),
                    frame: first - 1,
                    last,
                    out_dir,
                });
            }
            Err(e) => self.status = Some(format!("cannot render: {e}")),
        }
    }

    fn poll_render(&mut self) {
        let Some(job) = &mut self.render_job else {
            return;
        };
        let mut done = None;
        for ev in job.events.try_iter() {
            match ev {
                RenderEvent::Frame { frame, last } => {
                    job.frame = frame;
                    job.last = last;
                }
                RenderEvent::Done { frames, out_dir } => {
                    done = Some(format!("rendered {frames} frames to {}", out_dir.display()))
                }
                RenderEvent::Failed(e) => done = Some(format!("render failed: {e}")),
            }
        }
        if let Some(msg) = done {
            self.status = Some(msg);
            self.render_job = None;
        }
    }

    // ---- panels -----------------------------------------------------------------------

    fn shortcuts(&mut self, ctx: &egui::Context) {
        let typing = ctx.egui_wants_keyboard_input();
        let cmd = Modifiers::COMMAND;
        let sc = |m: Modifiers, k: Key| {
            ctx.input_mut(|i| i.consume_shortcut(&KeyboardShortcut::new(m, k)))
        };
        if sc(cmd | Modifiers::SHIFT, Key::Z) || sc(cmd, Key::Y) {
            self.redo();
        }
        if sc(cmd, Key::Z) {
            self.undo();
        }
        if sc(cmd | Modifiers::SHIFT, Key::S) {
            self.save_as_dialog();
        }
        if sc(cmd, Key::S) {
            self.save();
        }
        if sc(cmd, Key::O) {
            self.open_dialog(ctx);
        }
        if sc(cmd, Key::N) {
            self.guarded(Discard::New, ctx);
        }
        if sc(cmd, Key::R) {
            self.reset();
        }
        if typing {
            return;
        }
        let copy = ctx.input(|i| i.events.iter().any(|e| matches!(e, egui::Event::Copy)));
        let pasted = ctx.input(|i| {
            i.events.iter().find_map(|e| match e {
                egui::Event::Paste(t) => Some(t.clone()),
                _ => None,
            })
        });
        if copy || sc(cmd, Key::C) {
            self.copy(ctx);
        }
        if let Some(text) = pasted {
            // nodes copied in another gasfx window arrive as graph text
            if let Some(clip) = Clip::from_ron(&text) {
                self.clipboard = Some(clip);
            }
            self.paste();
        } else if sc(cmd, Key::V) {
            self.paste();
        }
        if sc(cmd, Key::D) {
            let ids = self.selection(ctx);
            self.apply(Action::Duplicate(ids));
        }
        if sc(Modifiers::NONE, Key::Delete) || sc(Modifiers::NONE, Key::Backspace) {
            let ids = self.selection(ctx);
            if !ids.is_empty() {
                self.apply(Action::Remove(ids));
            }
        }
        if sc(Modifiers::NONE, Key::Tab) {
            self.finder_at = ctx.pointer_latest_pos().or(Some(egui::pos2(400.0, 300.0)));
        }
        if sc(Modifiers::NONE, Key::Space) {
            self.set_playing(!self.playing);
        }
        if sc(Modifiers::NONE, Key::Period) {
            self.step_frame();
        }
        if sc(Modifiers::NONE, Key::F)
            && let Some(f) = self.timeline.latest().cloned()
        {
            self.viewport.fit(&f);
        }
        if sc(Modifiers::NONE, Key::Escape) {
            self.finder_at = None;
        }
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                if ui.button("New").clicked() {
                    self.guarded(Discard::New, &ctx);
                }
                if ui.button("Open…").clicked() {
                    self.open_dialog(&ctx);
                }
                ui.menu_button("Open recent", |ui| {
                    if self.recent.is_empty() {
                        ui.label("nothing yet");
                    }
                    for p in self.recent.clone() {
                        if ui.button(p.display().to_string()).clicked() {
                            self.guarded(Discard::Open(p), &ctx);
                        }
                    }
                });
                ui.menu_button("Open scene", |ui| {
                    for (i, (name, _)) in SCENES.iter().enumerate() {
                        if ui.button(*name).clicked() {
                            self.guarded(Discard::Scene(i), &ctx);
                        }
                    }
                });
                ui.separator();
                if ui.button("Save").clicked() {
                    self.save();
                }
                if ui.button("Save As…").clicked() {
                    self.save_as_dialog();
                }
                ui.separator();
                if ui
                    .add_enabled(
                        self.render_job.is_none(),
                        egui::Button::new("Render frames…"),
                    )
                    .on_disabled_hover_text("a render is running (progress below)")
                    .clicked()
                    && let Some(dir) = rfd::FileDialog::new().pick_folder()
                {
                    self.render_frames(dir);
                }
                ui.separator();
                if ui.button("Quit").clicked() {
                    self.guarded(Discard::Quit, &ctx);
                }
            });
            ui.menu_button("Edit", |ui| {
                if ui
                    .add_enabled(self.doc.can_undo(), egui::Button::new("Undo"))
                    .clicked()
                {
                    self.undo();
                }
                if ui
                    .add_enabled(self.doc.can_redo(), egui::Button::new("Redo"))
                    .clicked()
                {
                    self.redo();
                }
                ui.separator();
                if ui.button("Add node…").clicked() {
                    self.finder_at = Some(egui::pos2(420.0, 320.0));
                }
                if ui.button("Copy").clicked() {
                    self.copy(&ctx);
                }
                if ui.button("Paste").clicked() {
                    self.paste();
                }
                if ui.button("Duplicate").clicked() {
                    let ids = self.selection(&ctx);
                    self.apply(Action::Duplicate(ids));
                }
                if ui.button("Delete").clicked() {
                    let ids = self.selection(&ctx);
                    self.apply(Action::Remove(ids));
                }
                if ui.button("Frame selection in a comment").clicked() {
                    let ids = self.selection(&ctx);
                    self.apply(Action::Frame(ids));
                }
            });
            ui.menu_button("View", |ui| {
                ui.checkbox(&mut self.viewport.overlays.particles, "SPH particles");
                ui.checkbox(&mut self.viewport.overlays.solids, "Obstacles");
                ui.checkbox(&mut self.viewport.overlays.domain, "Domain box");
                if ui.button("Frame the domain (F)").clicked()
                    && let Some(f) = self.timeline.latest().cloned()
                {
                    self.viewport.fit(&f);
                }
            });
            ui.menu_button("Simulation", |ui| {
                let mut s = self.scale;
                ui.label("Preview resolution");
                for v in [0.25_f32, 0.5, 0.75, 1.0] {
                    ui.radio_value(&mut s, v, format!("{:.0} %", v * 100.0));
                }
                if s != self.scale {
                    self.scale = s;
                    self.reset();
                }
            });
        });
    }

    fn transport(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let play = if self.playing {
                "⏸ Pause"
            } else {
                "▶ Play"
            };
            if ui.button(play).on_hover_text("Space").clicked() {
                self.set_playing(!self.playing);
            }
            if ui.button("Step").on_hover_text("one frame (.)").clicked() {
                self.step_frame();
            }
            if ui
                .button("Reset")
                .on_hover_text("back to frame 0 (Ctrl+R)")
                .clicked()
            {
                self.reset();
            }
            ui.separator();
            let shown = self.shown_frame();
            let last = self.running.as_ref().map_or(0, |g| g.frames.1);
            match &shown {
                Some(f) => {
                    ui.label(format!("frame {} / {last}", f.frame));
                    ui.label(format!("t = {:.3} s", f.time));
                    ui.label(format!("{} particles", f.report.particles))
                        .on_hover_text("SPH particles alive");
                }
                None => {
                    ui.label(format!("frame 0 / {last}"));
                }
            }
            if let Some((first, newest)) = self.timeline.range() {
                ui.separator();
                let mut f = self.shown.unwrap_or(newest);
                let r = ui.add(
                    egui::Slider::new(&mut f, first..=newest.max(first))
                        .text("timeline")
                        .clamping(egui::SliderClamping::Always),
                );
                if r.changed() {
                    self.shown = if f == newest { None } else { Some(f) };
                }
                if self.shown.is_some() && ui.button("⏭ Newest").clicked() {
                    self.shown = None;
                }
            }
            // timings last on the row: their width changes, nothing after them moves
            ui.separator();
            let step = shown.as_ref().map_or(0.0, |f| f.step_seconds);
            ui.label(format!(
                "{step:.2} s/step · sim {:.1} fps · UI {:.1} ms",
                1.0 / step.max(1e-6),
                self.ui_ms
            ))
            .on_hover_text(
                "the worker's time for the shown frame, the frames it computes per second, \
                 and the time the last UI frame took (the UI never waits for the simulation)",
            );
        });
        if let Some(job) = &self.render_job {
            let n = (job.last - job.frame.min(job.last)).max(0);
            let p = if job.last > 0 {
                job.frame.max(0) as f32 / job.last as f32
            } else {
                0.0
            };
            ui.add(
                egui::ProgressBar::new(p)
                    .text(format!(
                        "rendering frame {} of {} to {} ({n} to go)",
                        job.frame,
                        job.last,
                        job.out_dir.display()
                    ))
                    .show_percentage(),
            );
        }
        if let Some(e) = &self.graph_error {
            ui.colored_label(egui::Color32::from_rgb(255, 120, 110), format!("⚠ {e}"));
        }
        if let Some(s) = &self.status {
            ui.label(s);
        }
    }

    fn shown_frame(&self) -> Option<std::sync::Arc<live::FrameView>> {
        match self.shown {
            Some(f) => self.timeline.get(f).cloned(),
            None => self.timeline.latest().cloned(),
        }
    }

    fn inspector(&mut self, ui: &mut egui::Ui) {
        ui.heading("Inspector");
        let Some(id) = self.inspected.clone() else {
            ui.label("Click a node's title to inspect it.");
            ui.separator();
            self.graph_settings(ui);
            return;
        };
        let Some(node) = self.doc.graph.node(&id).cloned() else {
            self.inspected = None;
            return;
        };
        let spec = node.spec();
        ui.label(egui::RichText::new(format!("{id} · {}", spec.kind)).strong());
        ui.label(egui::RichText::new(spec.description).weak());
        if let Some(e) = self.errors.get(&id) {
            ui.colored_label(egui::Color32::from_rgb(255, 120, 110), format!("⚠ {e}"));
        }
        ui.separator();
        let mut actions = Vec::new();
        egui::ScrollArea::vertical().show(ui, |ui| {
            if !spec.inputs.is_empty() {
                ui.label(egui::RichText::new("Inputs").strong());
            }
            for p in &spec.inputs {
                let to = PortRef {
                    node: id.clone(),
                    port: p.name.to_string(),
                };
                let wired: Vec<PortRef> = self
                    .doc
                    .graph
                    .inputs(&id, p.name)
                    .map(|l| l.from.clone())
                    .collect();
                ui.horizontal(|ui| {
                    ui.label(format!("{} ({})", p.name, p.ty.name()))
                        .on_hover_text(p.description);
                    for w in &wired {
                        if ui
                            .small_button(format!("{w} ✖"))
                            .on_hover_text("remove this wire")
                            .clicked()
                        {
                            actions.push(Action::Disconnect(w.clone(), to.clone()));
                        }
                    }
                    let offers: Vec<PortRef> = self
                        .doc
                        .graph
                        .nodes
                        .iter()
                        .flat_map(|n| {
                            n.spec().outputs.iter().map(|o| PortRef {
                                node: n.id.clone(),
                                port: o.name.to_string(),
                            })
                        })
                        .filter(|o| edit::output_type(&self.doc.graph, o) == Some(p.ty))
                        .filter(|o| !wired.contains(o) && o.node != id)
                        .collect();
                    egui::ComboBox::from_id_salt(("connect", &id, p.name))
                        .selected_text("connect…")
                        .show_ui(ui, |ui| {
                            for o in offers {
                                if ui.button(o.to_string()).clicked() {
                                    actions.push(Action::Connect(o, to.clone()));
                                }
                            }
                        });
                });
            }
            ui.separator();
            ui.label(egui::RichText::new("Parameters").strong());
            for ps in &spec.params {
                let Some(v) = node.get(ps.name) else { continue };
                if let Some((value, continuous)) =
                    params::widget(ui, ps, v, egui::Id::new(("inspector", &id, ps.name)))
                {
                    actions.push(Action::SetParam {
                        node: id.clone(),
                        name: ps.name.to_string(),
                        value,
                        continuous,
                    });
                }
            }
        });
        for a in actions {
            self.apply(a);
        }
    }

    fn graph_settings(&mut self, ui: &mut egui::Ui) {
        ui.label(egui::RichText::new("Graph").strong());
        let mut name = self.doc.graph.name.clone();
        ui.horizontal(|ui| {
            ui.label("name");
            ui.text_edit_singleline(&mut name);
        });
        let (mut a, mut b) = self.doc.graph.frames;
        ui.horizontal(|ui| {
            ui.label("frames");
            ui.add(egui::DragValue::new(&mut a).range(1..=b));
            ui.add(egui::DragValue::new(&mut b).range(a..=100_000));
        });
        if name != self.doc.graph.name || (a, b) != self.doc.graph.frames {
            let before = self.doc.graph.clone();
            let _ = self.doc.edit_continuous(|g| {
                g.name = name;
                g.frames = (a, b);
                Ok(())
            });
            if before.frames != self.doc.graph.frames {
                self.graph_changed();
            }
        }
        if !self.doc.graph.comments.is_empty() {
            ui.separator();
            ui.label(egui::RichText::new("Comments").strong());
            let mut titles: Vec<String> = self
                .doc
                .graph
                .comments
                .iter()
                .map(|c| c.title.clone())
                .collect();
            let mut remove = None;
            for (i, t) in titles.iter_mut().enumerate() {
                ui.horizontal(|ui| {
                    ui.text_edit_singleline(t);
                    if ui.small_button("✖").clicked() {
                        remove = Some(i);
                    }
                });
            }
            let changed = titles
                .iter()
                .zip(&self.doc.graph.comments)
                .any(|(t, c)| *t != c.title);
            if changed {
                let _ = self.doc.edit_continuous(|g| {
                    for (c, t) in g.comments.iter_mut().zip(titles) {
                        c.title = t;
                    }
                    Ok(())
                });
            }
            if let Some(i) = remove {
                let _ = self.doc.edit(|g| {
                    g.comments.remove(i);
                    Ok(())
                });
            }
        }
    }

    fn finder_window(&mut self, ctx: &egui::Context) {
        let Some(at) = self.finder_at else { return };
        let mut open = true;
        let mut picked = None;
        egui::Window::new("Add node")
            .id(egui::Id::new("gasfx-finder"))
            .default_pos(at)
            .collapsible(false)
            .resizable(false)
            .open(&mut open)
            .show(ctx, |ui| {
                picked = graph_view::finder(ui, &mut self.view.finder_filter, &|_| true);
            });
        if let Some(kind) = picked {
            self.view.finder_filter.clear();
            self.finder_at = None;
            // place it beside the nodes already there
            let x = self
                .doc
                .graph
                .layout
                .values()
                .map(|p| p.0)
                .fold(0.0_f32, f32::max);
            self.apply(Action::AddNode {
                kind: kind.to_string(),
                pos: (x + 220.0, 200.0),
                wire_from: None,
            });
        } else if !open {
            self.finder_at = None;
        }
    }

    fn confirm_dialog(&mut self, ctx: &egui::Context) {
        let Some(what) = self.confirm.clone() else {
            return;
        };
        let mut answer = None;
        egui::Modal::new(egui::Id::new("gasfx-unsaved")).show(ctx, |ui| {
            ui.label(format!(
                "{} has unsaved changes.",
                self.doc
                    .path
                    .as_ref()
                    .map_or("This graph".into(), |p| p.display().to_string())
            ));
            ui.horizontal(|ui| {
                if ui.button("Save").clicked() {
                    answer = Some(1);
                }
                if ui.button("Discard").clicked() {
                    answer = Some(2);
                }
                if ui.button("Cancel").clicked() {
                    answer = Some(0);
                }
            });
        });
        match answer {
            Some(1) => {
                self.confirm = None;
                if self.save() {
                    self.carry_out(what, ctx);
                }
            }
            Some(2) => {
                self.confirm = None;
                self.carry_out(what, ctx);
            }
            Some(_) => self.confirm = None,
            None => {}
        }
    }

    /// One frame of the whole UI (the eframe entry point calls this).
    pub fn frame(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let started = Instant::now();
        self.poll_session();
        self.poll_render();
        if ctx.input(|i| i.viewport().close_requested()) && self.doc.is_dirty() {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.confirm = Some(Discard::Quit);
        }
        self.shortcuts(&ctx);

        egui::Panel::top("gasfx-menu").show(ui, |ui| self.menu_bar(ui));
        egui::Panel::bottom("gasfx-transport").show(ui, |ui| self.transport(ui));
        egui::Panel::right("gasfx-inspector")
            .default_size(330.0)
            .resizable(true)
            .show(ui, |ui| self.inspector(ui));
        let shown = self.shown_frame();
        let key = (self.generation << 32) ^ shown.as_ref().map_or(0, |f| f.frame as u64);
        egui::Panel::top("gasfx-viewport")
            .default_size(ui.available_height() * 0.5)
            .resizable(true)
            .show(ui, |ui| {
                self.viewport.show(ui, shown.as_ref(), key, &self.look);
            });
        let actions = egui::CentralPanel::default()
            .show(ui, |ui| {
                self.view
                    .show(ui, &self.doc.graph, &self.errors, self.inspected.as_deref())
            })
            .inner;
        for a in actions {
            self.apply(a);
        }
        // selecting one node inspects it (as in Houdini's network editor)
        let selected = self.view.selected(&ctx);
        if selected != self.last_selection {
            match selected.as_slice() {
                [one] => self.inspected = Some(one.clone()),
                // clicking the empty canvas shows the graph's own settings
                [] => self.inspected = None,
                _ => {}
            }
            self.last_selection = selected;
        }
        self.finder_window(&ctx);
        self.confirm_dialog(&ctx);

        // a drag ends when the pointer is released: make it one undo step
        if !ctx.input(|i| i.pointer.any_down()) && !ctx.egui_wants_keyboard_input() {
            self.doc.settle();
        }
        let title = self.doc.title();
        if title != self.last_title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.last_title = title;
        }
        if self.render_job.is_some() {
            ctx.request_repaint_after(std::time::Duration::from_millis(100));
        }
        self.ui_ms = started.elapsed().as_secs_f32() * 1000.0;
    }
}

/// Wires a node just added from a dropped wire to the port the wire came from.
fn wire_new_node(
    g: &mut Graph,
    id: &str,
    port: &PortRef,
    port_is_input: bool,
) -> Result<(), edit::Refused> {
    let spec = g.node(id).expect("just added").spec();
    if port_is_input {
        let ty = edit::input_type(g, port);
        if let Some(o) = spec.outputs.iter().find(|o| Some(o.ty) == ty) {
            let from = PortRef {
                node: id.to_string(),
                port: o.name.to_string(),
            };
            return edit::connect(g, from, port.clone());
        }
    } else {
        let ty = edit::output_type(g, port);
        if let Some(i) = spec.inputs.iter().find(|i| Some(i.ty) == ty) {
            let to = PortRef {
                node: id.to_string(),
                port: i.name.to_string(),
            };
            return edit::connect(g, port.clone(), to);
        }
    }
    Ok(())
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame(ui);
    }
}

fn recent_file() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("gasfx").join("recent.txt"))
}

fn load_recent() -> Vec<PathBuf> {
    recent_file()
        .and_then(|f| std::fs::read_to_string(f).ok())
        .map(|s| s.lines().map(PathBuf::from).collect())
        .unwrap_or_default()
}

fn remember_recent(list: &mut Vec<PathBuf>, p: &Path) {
    let p = p.canonicalize().unwrap_or_else(|_| p.to_path_buf());
    list.retain(|q| q != &p);
    list.insert(0, p);
    list.truncate(10);
    if let Some(f) = recent_file() {
        let text: String = list.iter().map(|p| format!("{}\n", p.display())).collect();
        if let Some(dir) = f.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        // losing the recent list is harmless; never fail an open or save over it
        let _ = crate::export::atomic_write(&f, text.as_bytes());
    }
}
