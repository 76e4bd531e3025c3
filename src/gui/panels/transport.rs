//! The transport row: play, step, reset, the timeline, the timings, a running render's
//! progress and the status line.

use crate::gui::App;
use eframe::egui;

impl App {
    pub(in crate::gui) fn transport(&mut self, ui: &mut egui::Ui) {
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
                    let memory = crate::sim::error::size(f.report.grid_bytes as u64);
                    if f.report.window.is_some() {
                        let (a, b) = f.domain;
                        let box_cells = ((b - a) / f.dx).round().element_product().max(1.0);
                        ui.label(format!(
                            "window {:.2} M cells ({:.0} %), {memory}",
                            f.report.cells as f64 / 1e6,
                            100.0 * f.report.cells as f64 / box_cells as f64
                        ))
                        .on_hover_text(
                            "a sparse grid simulates this window of the box (outlined in \
                             amber); the grid's memory",
                        );
                    } else {
                        ui.label(format!("grid {memory}"))
                            .on_hover_text("the grid's memory: fields, solver, output");
                    }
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
            if self.compiling() {
                ui.separator();
                // no spinner: it would repaint the UI without pause (the compile
                // thread's waker repaints when the result is in)
                ui.label("compiling…").on_hover_text(
                    "the edited graph is compiling on its own thread (a mesh node samples \
                     its file there); the simulation takes it when it is done",
                );
            }
            // timings last on the row: their width changes, nothing after them moves
            ui.separator();
            let step = shown.as_ref().map(|f| f.step_seconds);
            ui.label(match step {
                // before the first step there is no rate to show
                Some(step) if step > 0.0 => format!(
                    "{step:.2} s/step · sim {:.1} fps · UI {:.1} ms",
                    1.0 / step,
                    self.ui_ms
                ),
                _ => format!("– s/step · sim – fps · UI {:.1} ms", self.ui_ms),
            })
            .on_hover_text(
                "the worker's time for the shown frame, the frames it computes per second, \
                 and the time the last UI frame took (the UI never waits for the simulation)",
            );
        });
        self.key_strip(ui);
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
}
