//! The application state and its frame loop: recompiling after each edit, talking to the
//! simulation session, and laying out the panels.

use super::Options;
use super::compiler::{Compiled, Compiler};
use super::files::{Discard, load_recent};
use super::graph_view::GraphView;
use super::render_job::RenderJob;
use super::viewport::{self, Viewport};
use crate::compile::{self, ChangeCost};
use crate::edit::{Clip, Document};
use crate::graph::Graph;
use crate::live::{self, Command, Event, Session, Timeline};
use crate::render::RenderParams;
use eframe::egui;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

/// The application state.
/// What a path typed into the app's own prompt is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathPurpose {
    Open,
    SaveAs,
    RenderFolder,
}

/// The app's own path prompt, shown where the system's file dialog did not open.
#[derive(Debug, Clone)]
pub struct PathPrompt {
    pub purpose: PathPurpose,
    pub text: String,
}

pub struct App {
    pub doc: Document,
    pub(super) view: GraphView,
    pub inspected: Option<String>,
    /// Problems by node id, shown on the nodes: unwired required inputs (found at the
    /// edit) and the last compile's error.
    pub errors: BTreeMap<String, String>,
    /// A problem of the whole graph (no node to show it on).
    pub graph_error: Option<String>,
    /// The last compile's error, on a node (Some(id)) or on the whole graph.
    compile_error: Option<(Option<String>, String)>,
    /// Compiles the edited graph off the UI thread.
    compiler: Compiler,
    pub(super) session: Option<Session>,
    /// The graph the running simulation was built from.
    pub(super) running: Option<Graph>,
    pub timeline: Timeline,
    /// The frame shown (None: the newest).
    pub shown: Option<i64>,
    pub playing: bool,
    pub(super) generation: u64,
    /// Single steps asked for while an edit compiled: sent after its result, in order.
    steps_waiting: usize,
    pub viewport: Viewport,
    pub status: Option<String>,
    pub(super) finder_at: Option<egui::Pos2>,
    pub(super) clipboard: Option<Clip>,
    pub scale: f32,
    pub(super) recent: Vec<PathBuf>,
    pub(super) confirm: Option<Discard>,
    /// A file path asked for in the app, where the system's file dialog cannot open.
    pub path_prompt: Option<PathPrompt>,
    pub(super) render_job: Option<RenderJob>,
    pub(super) last_title: String,
    /// Wall time of the last UI frame, milliseconds.
    pub(super) ui_ms: f32,
    pub(super) last_selection: Vec<String>,
    /// The look of the viewport, taken from the graph's first render node.
    pub(super) look: RenderParams,
    /// For the simulation thread to ask for a repaint when a frame is ready.
    pub(super) ctx: egui::Context,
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
            compile_error: None,
            compiler: {
                let ctx = cc.egui_ctx.clone();
                Compiler::start(std::sync::Arc::new(move || ctx.request_repaint()))
            },
            session: None,
            running: None,
            timeline: Timeline::new(TIMELINE_BYTES),
            shown: None,
            playing: false,
            generation: 0,
            steps_waiting: 0,
            viewport: Viewport::new(gpu),
            status: None,
            finder_at: None,
            clipboard: None,
            scale: if opts.scale > 0.0 { opts.scale } else { 0.5 },
            recent: load_recent(),
            confirm: None,
            path_prompt: None,
            render_job: None,
            last_title: String::new(),
            ui_ms: 0.0,
            last_selection: Vec::new(),
            look: crate::nodes::render::defaults(),
            ctx: cc.egui_ctx.clone(),
        };
        app.graph_changed();
        if opts.play {
            app.set_playing(true);
        }
        app
    }

    /// After an edit: the unwired inputs shown at once, and the graph handed to the
    /// compile thread (its result is taken by [`App::poll_compiled`]).
    pub(super) fn graph_changed(&mut self) {
        if let Some(n) = self.doc.graph.nodes.iter().find(|n| n.kind == "render") {
            self.look = compile::render_params(n);
        }
        self.show_errors();
        let file = self.file_name();
        self.compiler.ask(self.doc.graph.clone(), file, self.scale);
    }

    /// Wall time of the last UI frame, milliseconds.
    pub fn ui_ms(&self) -> f32 {
        self.ui_ms
    }

    /// Whether an edit's compile is still running (the simulation has not taken it yet).
    pub fn compiling(&self) -> bool {
        self.compiler.busy()
    }

    /// The problems shown on the nodes: each unwired required input, and the last
    /// compile's error while its node is still there.
    fn show_errors(&mut self) {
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
        match &self.compile_error {
            Some((Some(id), text)) if g.node(id).is_some() => {
                self.errors.entry(id.clone()).or_insert(text.clone());
            }
            Some((None, text)) => self.graph_error = Some(text.clone()),
            _ => {}
        }
    }

    /// Takes a finished compile: its error shown, or the simulation told what changed.
    pub(super) fn poll_compiled(&mut self) {
        let Some(Compiled {
            graph: g,
            result,
            last,
        }) = self.compiler.poll()
        else {
            return;
        };
        let cost = match &self.running {
            Some(old) if self.session.is_some() => compile::change_cost(old, &g),
            _ => ChangeCost::Reset,
        };
        // an interim result (an edit made since is compiling) moves live parameters only:
        // no error shown that the next edit may mend, no reset the next may redo
        if !last && (result.is_err() || cost != ChangeCost::Live) {
            return;
        }
        let schedule = match result {
            Ok(s) => s,
            Err(e) => {
                let text = if e.hint.is_empty() {
                    e.message.clone()
                } else {
                    format!("{} ({})", e.message, e.hint)
                };
                self.compile_error = Some((e.node.clone(), text));
                self.show_errors();
                self.send_waiting_steps();
                return;
            }
        };
        if self.compile_error.take().is_some() {
            self.show_errors();
        }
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
        self.running = Some(g);
        if last {
            self.send_waiting_steps();
        }
    }

    pub(super) fn file_name(&self) -> String {
        self.doc
            .path
            .as_ref()
            .map_or("untitled.ron".into(), |p| p.display().to_string())
    }

    pub fn set_playing(&mut self, on: bool) {
        self.playing = on;
        // (while an edit compiles, playing starts once its result is in: `poll_compiled`)
        if let Some(s) = &self.session
            && !(on && self.compiling())
        {
            s.send(if on { Command::Play } else { Command::Pause });
        }
        if on {
            self.shown = None;
        }
    }

    pub fn step_frame(&mut self) {
        self.set_playing(false);
        self.shown = None;
        match &self.session {
            // after the edit being compiled, not before it
            Some(s) if !self.compiling() => s.send(Command::Step),
            _ if self.compiling() => self.steps_waiting += 1,
            // nothing compiled to step
            _ => {}
        }
    }

    /// Sends the steps asked for while a compile ran (to the simulation there is, if
    /// any), and plays on if playing.
    fn send_waiting_steps(&mut self) {
        let steps = std::mem::take(&mut self.steps_waiting);
        if let Some(s) = &self.session {
            for _ in 0..steps {
                s.send(Command::Step);
            }
            if self.playing {
                s.send(Command::Play);
            }
        }
    }

    pub fn reset(&mut self) {
        self.running = None;
        self.graph_changed();
    }

    pub(super) fn poll_session(&mut self) {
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

    pub(super) fn shown_frame(&self) -> Option<std::sync::Arc<live::FrameView>> {
        match self.shown {
            Some(f) => self.timeline.get(f).cloned(),
            None => self.timeline.latest().cloned(),
        }
    }

    /// One frame of the whole UI (the eframe entry point calls this).
    pub fn frame(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let started = Instant::now();
        self.poll_compiled();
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
        self.path_prompt_dialog(&ctx);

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

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame(ui);
    }
}
