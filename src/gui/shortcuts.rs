//! The keyboard: menu shortcuts, clipboard events and the editor's single keys.

use super::App;
use super::files::Discard;
use super::graph_view::Action;
use crate::edit::Clip;
use eframe::egui::{self, Key, KeyboardShortcut, Modifiers};

impl App {
    pub(super) fn shortcuts(&mut self, ctx: &egui::Context) {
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
        if sc(Modifiers::NONE, Key::Home) {
            self.view.frame_all();
        }
        if sc(Modifiers::NONE, Key::Escape) {
            self.finder_at = None;
        }
    }
}
