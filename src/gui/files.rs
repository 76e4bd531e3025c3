//! Files: the built-in scenes, opening and saving (with the system dialogs), the recent
//! list, and the question asked before unsaved changes would be dropped.

use super::App;
use super::app::{PathPrompt, PathPurpose};
use super::graph_view::GraphView;
use crate::edit::Document;
use crate::graph;
use eframe::egui;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A system dialog that returns no path sooner than this never opened.
const NO_DIALOG: Duration = Duration::from_millis(250);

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
    (
        "Smokestack in wind",
        include_str!("../../graphs/smokestack.ron"),
    ),
    (
        "Explosion (fire)",
        include_str!("../../graphs/explosion.ron"),
    ),
    (
        "Missile, burning",
        include_str!("../../graphs/missile_fire.ron"),
    ),
    (
        "Rocket, burning",
        include_str!("../../graphs/rocket_fire.ron"),
    ),
    (
        "Rocket with its rising body",
        include_str!("../../graphs/rocket_body.ron"),
    ),
    (
        "Missile from a launch tube (mesh)",
        include_str!("../../graphs/missile_tube.ron"),
    ),
    (
        "Fly-by (keyed path)",
        include_str!("../../graphs/flyby.ron"),
    ),
];

/// Something that would drop unsaved changes, waiting for the artist's answer.
#[derive(Debug, Clone)]
pub(super) enum Discard {
    New,
    Open(PathBuf),
    Scene(usize),
    Quit,
}

impl App {
    pub(super) fn replace_doc(&mut self, doc: Document) {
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

    pub(super) fn open_scene(&mut self, i: usize) {
        let (name, text) = SCENES[i];
        match graph::load_str(text, name) {
            Ok(g) => self.replace_doc(Document::new(g, None)),
            Err(e) => self.status = Some(format!("scene {name}: {e}")),
        }
    }

    pub(super) fn guarded(&mut self, what: Discard, ctx: &egui::Context) {
        if self.doc.is_dirty() {
            self.confirm = Some(what);
        } else {
            self.carry_out(what, ctx);
        }
    }

    pub(super) fn carry_out(&mut self, what: Discard, ctx: &egui::Context) {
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

    pub(super) fn open_dialog(&mut self, ctx: &egui::Context) {
        let asked = Instant::now();
        match rfd::FileDialog::new()
            .add_filter("gasfx graph", &["ron"])
            .pick_file()
        {
            Some(p) => self.guarded(Discard::Open(p), ctx),
            None => self.dialog_unavailable(asked, PathPurpose::Open),
        }
    }

    /// The system file dialog gave no path. Faster than anyone can press Cancel means it
    /// never opened (no xdg-desktop-portal, no display server dialog): say so and ask
    /// for the path in the app instead of doing nothing.
    fn dialog_unavailable(&mut self, asked: Instant, purpose: PathPurpose) {
        if asked.elapsed() < NO_DIALOG {
            self.status = Some(
                "no system file dialog could open (is xdg-desktop-portal running?): type the path instead"
                    .into(),
            );
            self.ask_path(purpose);
        }
    }

    /// Opens the app's own path prompt.
    pub fn ask_path(&mut self, purpose: PathPurpose) {
        let text = match (purpose, &self.doc.path) {
            (PathPurpose::SaveAs, Some(p)) => p.display().to_string(),
            (PathPurpose::SaveAs, None) => format!("{}.ron", self.doc.graph.name),
            (PathPurpose::RenderFolder, _) => format!("out/{}", self.doc.graph.name),
            (PathPurpose::Open, _) => String::new(),
        };
        self.path_prompt = Some(PathPrompt { purpose, text });
    }

    /// Acts on a path from the prompt.
    pub fn use_path(&mut self, purpose: PathPurpose, path: PathBuf, ctx: &egui::Context) {
        match purpose {
            PathPurpose::Open => self.guarded(Discard::Open(path), ctx),
            PathPurpose::SaveAs => {
                self.save_to(&path);
            }
            PathPurpose::RenderFolder => self.render_frames(path),
        }
    }

    pub(super) fn path_prompt_dialog(&mut self, ctx: &egui::Context) {
        let Some(prompt) = self.path_prompt.as_mut() else {
            return;
        };
        let title = match prompt.purpose {
            PathPurpose::Open => "Open graph file",
            PathPurpose::SaveAs => "Save graph as",
            PathPurpose::RenderFolder => "Render frames into folder",
        };
        let mut answer = None;
        egui::Modal::new(egui::Id::new("gasfx-path")).show(ctx, |ui| {
            ui.label(title);
            let label = ui.label("Path");
            let edit = ui
                .add(
                    egui::TextEdit::singleline(&mut prompt.text)
                        .desired_width(420.0)
                        .hint_text("path"),
                )
                .labelled_by(label.id);
            edit.request_focus();
            let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            ui.horizontal(|ui| {
                if ui.button("OK").clicked() || enter {
                    answer = Some(true);
                }
                if ui.button("Cancel").clicked() {
                    answer = Some(false);
                }
            });
        });
        match answer {
            Some(true) => {
                let p = self.path_prompt.take().expect("shown");
                let text = p.text.trim();
                if text.is_empty() {
                    self.status = Some("no path given".into());
                } else {
                    self.use_path(p.purpose, PathBuf::from(text), ctx);
                }
            }
            Some(false) => self.path_prompt = None,
            None => {}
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

    pub(super) fn save(&mut self) -> bool {
        match self.doc.path.clone() {
            Some(p) => self.save_to(&p),
            None => self.save_as_dialog(),
        }
    }

    pub(super) fn save_as_dialog(&mut self) -> bool {
        let name = format!("{}.ron", self.doc.graph.name);
        let asked = Instant::now();
        match rfd::FileDialog::new()
            .add_filter("gasfx graph", &["ron"])
            .set_file_name(name)
            .save_file()
        {
            Some(p) => self.save_to(&p),
            None => {
                self.dialog_unavailable(asked, PathPurpose::SaveAs);
                false
            }
        }
    }

    pub(super) fn render_folder_dialog(&mut self) {
        let asked = Instant::now();
        match rfd::FileDialog::new().pick_folder() {
            Some(dir) => self.render_frames(dir),
            None => self.dialog_unavailable(asked, PathPurpose::RenderFolder),
        }
    }

    pub(super) fn confirm_dialog(&mut self, ctx: &egui::Context) {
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
}

fn recent_file() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
    Some(base.join("gasfx").join("recent.txt"))
}

pub(super) fn load_recent() -> Vec<PathBuf> {
    recent_file()
        .and_then(|f| std::fs::read_to_string(f).ok())
        .map(|s| s.lines().map(PathBuf::from).collect())
        .unwrap_or_default()
}

pub(super) fn remember_recent(list: &mut Vec<PathBuf>, p: &Path) {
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
