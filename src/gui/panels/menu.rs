//! The menu bar: File, Edit, View and Simulation.

use crate::gui::Action;
use crate::gui::App;
use crate::gui::files::{Discard, SCENES};
use eframe::egui;

impl App {
    pub(in crate::gui) fn menu_bar(&mut self, ui: &mut egui::Ui) {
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
                {
                    self.render_folder_dialog();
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
}
