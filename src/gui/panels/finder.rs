//! The node finder window (Tab or Edit ▸ Add node…).

use crate::gui::{Action, App, graph_view};
use eframe::egui;

impl App {
    pub(in crate::gui) fn finder_window(&mut self, ctx: &egui::Context) {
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
}
