//! Keys in the GUI: the strip of key markers under the transport row, going to a frame
//! (the previous or next key), and the small curve view of a keyed parameter.

use crate::graph::ParamSpec;
use crate::graph::keys::{Curve, components};
use crate::gui::App;
use eframe::egui;

/// Colour of the inspected node's keys (the others are grey).
const KEY: egui::Color32 = egui::Color32::from_rgb(240, 180, 60);

impl App {
    /// Shows `frame` where it has been simulated (and is still kept); otherwise says so.
    pub(in crate::gui) fn go_to_frame(&mut self, frame: i64) {
        match self.timeline.range() {
            Some((first, newest)) if (first..=newest).contains(&frame) => {
                self.shown = (frame != newest).then_some(frame);
            }
            Some((first, newest)) if frame < first => {
                self.status = Some(format!(
                    "frame {frame} is no longer kept (frames {first}–{newest} are): reset and play to see it"
                ));
            }
            _ => {
                self.status = Some(format!(
                    "frame {frame} is not simulated yet: play or step to reach it"
                ));
            }
        }
    }

    /// A strip across the window with a tick at every key of the graph (the inspected
    /// node's in amber), the simulated frames shaded and the shown frame marked; a click
    /// goes to the frame under the pointer.
    pub(in crate::gui) fn key_strip(&mut self, ui: &mut egui::Ui) {
        let g = &self.doc.graph;
        let keys: Vec<(f64, bool, String)> = g
            .nodes
            .iter()
            .flat_map(|n| {
                let mine = self.inspected.as_deref() == Some(n.id.as_str());
                n.keys.iter().flat_map(move |(name, c)| {
                    c.keys
                        .iter()
                        .map(move |k| (k.frame, mine, format!("{}.{name} @ {}", n.id, k.frame)))
                })
            })
            .collect();
        if keys.is_empty() {
            return;
        }
        let (a, b) = (g.frames.0 as f64, g.frames.1.max(g.frames.0 + 1) as f64);
        let (rect, resp) =
            ui.allocate_exact_size(egui::vec2(ui.available_width(), 14.0), egui::Sense::click());
        let x = |f: f64| rect.left() + ((f - a) / (b - a)).clamp(0.0, 1.0) as f32 * rect.width();
        let p = ui.painter_at(rect);
        p.rect_filled(rect, 2.0, egui::Color32::from_gray(30));
        if let Some((first, newest)) = self.timeline.range() {
            let done =
                egui::Rect::from_x_y_ranges(x(first as f64)..=x(newest as f64), rect.y_range());
            p.rect_filled(done, 0.0, egui::Color32::from_gray(55));
        }
        for (f, mine, _) in &keys {
            let c = if *mine {
                KEY
            } else {
                egui::Color32::from_gray(150)
            };
            let at = egui::pos2(x(*f), rect.center().y);
            p.add(egui::Shape::convex_polygon(
                vec![
                    at + egui::vec2(0.0, -5.0),
                    at + egui::vec2(4.0, 0.0),
                    at + egui::vec2(0.0, 5.0),
                    at + egui::vec2(-4.0, 0.0),
                ],
                c,
                egui::Stroke::NONE,
            ));
        }
        if let Some(f) = self.shown.or(self.timeline.latest().map(|v| v.frame)) {
            let sx = x(f as f64);
            p.line_segment(
                [egui::pos2(sx, rect.top()), egui::pos2(sx, rect.bottom())],
                egui::Stroke::new(1.5, egui::Color32::WHITE),
            );
        }
        let tip: Vec<&str> = keys.iter().map(|(_, _, t)| t.as_str()).collect();
        let resp = resp.on_hover_text(format!(
            "keys (click to go to a frame):\n{}",
            tip.join("\n")
        ));
        if resp.clicked()
            && let Some(pos) = resp.interact_pointer_pos()
        {
            let f = a + ((pos.x - rect.left()) / rect.width()) as f64 * (b - a);
            self.go_to_frame(f.round() as i64);
        }
    }
}

/// The frames of the keys of `c` before and after `frame`.
pub fn neighbour_keys(c: &Curve, frame: f64) -> (Option<f64>, Option<f64>) {
    let before = c
        .keys
        .iter()
        .rev()
        .find(|k| k.frame < frame)
        .map(|k| k.frame);
    let after = c.keys.iter().find(|k| k.frame > frame).map(|k| k.frame);
    (before, after)
}

/// A keyed parameter's curve over the graph's `frames` (one line per component, its keys
/// as dots, the shown `frame` as a line); a click gives the frame under the pointer.
pub fn curve_view(
    ui: &mut egui::Ui,
    spec: &ParamSpec,
    c: &Curve,
    frames: (i64, i64),
    frame: i64,
) -> Option<i64> {
    let (a, b) = (frames.0 as f64, frames.1.max(frames.0 + 1) as f64);
    let n = 120;
    let samples: Vec<Vec<f64>> = (0..=n)
        .map(|i| components(&c.at(spec, a + (b - a) * i as f64 / n as f64)))
        .collect();
    let flat = samples.iter().flatten().copied();
    let (lo, hi) = flat.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
        (l.min(v), h.max(v))
    });
    let (lo, hi) = if hi - lo < 1e-12 {
        (lo - 1.0, hi + 1.0)
    } else {
        (lo, hi)
    };
    let (rect, resp) =
        ui.allocate_exact_size(egui::vec2(ui.available_width(), 60.0), egui::Sense::click());
    let p = ui.painter_at(rect);
    p.rect_filled(rect, 2.0, egui::Color32::from_gray(25));
    let to = |f: f64, v: f64| {
        egui::pos2(
            rect.left() + ((f - a) / (b - a)) as f32 * rect.width(),
            rect.bottom() - 4.0 - ((v - lo) / (hi - lo)) as f32 * (rect.height() - 8.0),
        )
    };
    let colours = [
        egui::Color32::from_rgb(230, 110, 100),
        egui::Color32::from_rgb(120, 210, 110),
        egui::Color32::from_rgb(110, 150, 240),
    ];
    let dims = samples.first().map_or(0, Vec::len);
    for (d, colour) in colours.iter().enumerate().take(dims) {
        let line: Vec<egui::Pos2> = samples
            .iter()
            .enumerate()
            .map(|(i, s)| to(a + (b - a) * i as f64 / n as f64, s[d]))
            .collect();
        p.add(egui::Shape::line(line, egui::Stroke::new(1.5, *colour)));
        for k in &c.keys {
            p.circle_filled(to(k.frame, components(&k.value)[d]), 3.0, KEY);
        }
    }
    let fx = to(frame as f64, lo).x;
    p.line_segment(
        [egui::pos2(fx, rect.top()), egui::pos2(fx, rect.bottom())],
        egui::Stroke::new(1.0, egui::Color32::WHITE),
    );
    let resp = resp.on_hover_text(format!(
        "{} over frames {}–{} ({lo:.3} to {hi:.3}); click to go to a frame",
        spec.name, frames.0, frames.1
    ));
    if resp.clicked() {
        let pos = resp.interact_pointer_pos()?;
        let f = a + ((pos.x - rect.left()) / rect.width()) as f64 * (b - a);
        return Some(f.round() as i64);
    }
    None
}
