//! The inspector: the inspected node's inputs (wired from a list) and parameters, or the
//! graph's own settings and comments when no node is inspected.

use crate::edit;
use crate::graph::keys::Curve;
use crate::graph::{NodeSpec, ParamSpec, PortRef};
use crate::gui::{Action, App, params};
use eframe::egui;

impl App {
    pub(in crate::gui) fn inspector(&mut self, ui: &mut egui::Ui) {
        ui.heading("Inspector");
        let Some(id) = self.inspected.clone() else {
            ui.label("Click a node's title to inspect it.");
            ui.separator();
            self.graph_settings(ui);
            return;
        };
        let Some(node) = self.doc.graph.node(&id).cloned() else {
            // (a deleted node: the graph's settings, drawn in the next frame)
            self.inspected = None;
            ui.ctx().request_repaint();
            return;
        };
        let spec = node.spec();
        // the frame keys are set at: the one shown (the newest while simulating)
        let frame = self
            .shown
            .or(self.timeline.latest().map(|f| f.frame))
            .unwrap_or(1)
            .max(1);
        ui.label(egui::RichText::new(format!("{id} · {}", spec.kind)).strong());
        ui.label(egui::RichText::new(spec.description).weak());
        if let Some(e) = self.errors.get(&id) {
            ui.colored_label(egui::Color32::from_rgb(255, 120, 110), format!("⚠ {e}"));
        }
        ui.separator();
        let mut actions = Vec::new();
        let mut goto: Option<i64> = None;
        let frames = self.doc.graph.frames;
        egui::ScrollArea::vertical().show(ui, |ui| {
            self.input_rows(ui, &id, spec, &mut actions);
            ui.separator();
            let mut bypass = node.bypass;
            if ui
                .checkbox(&mut bypass, "Bypass")
                .on_hover_text("pass the input through (a drag or converter stage) or leave the node out (a source, force field or output); saved in the file")
                .changed()
            {
                actions.push(Action::Bypass(id.clone(), bypass));
            }
            ui.separator();
            ui.label(egui::RichText::new("Parameters").strong());
            for ps in &spec.params {
                let Some(v) = node.get(ps.name) else { continue };
                let keyable = (ps.live || ps.track) && crate::graph::keys::keyable(ps);
                if let Some(c) = node.curve(ps.name) {
                    if let Some(f) = keyed_param(ui, &id, ps, c, (frame, frames), &mut actions) {
                        goto = Some(f);
                    }
                    continue;
                }
                let edited = ui
                    .horizontal(|ui| {
                        if keyable
                            && ui
                                .small_button("key")
                                .on_hover_text(format!("key {} at frame {frame}", ps.name))
                                .clicked()
                        {
                            actions.push(Action::Key {
                                node: id.clone(),
                                name: ps.name.to_string(),
                                frame: frame as f64,
                                value: v.clone(),
                                continuous: false,
                            });
                        }
                        params::widget(ui, ps, v, egui::Id::new(("inspector", &id, ps.name)))
                    })
                    .inner;
                if let Some((value, continuous)) = edited {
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
        if let Some(f) = goto {
            self.go_to_frame(f);
        }
    }

    /// The inspected node's inputs: each one's wires (removable) and the outputs that
    /// could be wired to it.
    fn input_rows(&self, ui: &mut egui::Ui, id: &str, spec: &NodeSpec, actions: &mut Vec<Action>) {
        if !spec.inputs.is_empty() {
            ui.label(egui::RichText::new("Inputs").strong());
        }
        for p in &spec.inputs {
            let to = PortRef {
                node: id.to_string(),
                port: p.name.to_string(),
            };
            let wired: Vec<PortRef> = self
                .doc
                .graph
                .inputs(id, p.name)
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
    }

    pub(in crate::gui) fn graph_settings(&mut self, ui: &mut egui::Ui) {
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
}

/// A keyed parameter: its keys (with buttons to the previous and next and to unkey the
/// current frame's), the widget that edits the value at the current frame (an edit sets
/// the key there) and the curve; the frame to go to, if one was asked for.
fn keyed_param(
    ui: &mut egui::Ui,
    id: &str,
    ps: &ParamSpec,
    c: &Curve,
    (frame, frames): (i64, (i64, i64)),
    actions: &mut Vec<Action>,
) -> Option<i64> {
    let mut goto = None;
    // keyed: the widget shows and edits the value at the current frame
    // (an edit sets the key there); unkey removes that key
    let here = c.at(ps, frame as f64);
    let key_here = c.keys.iter().any(|k| k.frame == frame as f64);
    let tip = c
        .keys
        .iter()
        .map(|k| {
            format!(
                "frame {}: {} ({})",
                k.frame,
                k.value.display(),
                k.interp.name()
            )
        })
        .collect::<Vec<_>>()
        .join("\n");
    ui.horizontal(|ui| {
        let (a, b) = (c.keys[0].frame, c.keys[c.keys.len() - 1].frame);
        ui.label(format!(
            "{}: keyed, {} key{} over frames {a}–{b}",
            ps.name,
            c.keys.len(),
            if c.keys.len() == 1 { "" } else { "s" }
        ))
        .on_hover_text(tip);
        let (before, after) = super::keys::neighbour_keys(c, frame as f64);
        if let Some(f) = before
            && ui
                .small_button("◀ key")
                .on_hover_text(format!("go to the previous key (frame {f})"))
                .clicked()
        {
            goto = Some(f.round() as i64);
        }
        if let Some(f) = after
            && ui
                .small_button("key ▶")
                .on_hover_text(format!("go to the next key (frame {f})"))
                .clicked()
        {
            goto = Some(f.round() as i64);
        }
        if key_here
            && ui
                .small_button("unkey")
                .on_hover_text(format!("remove the key at frame {frame}"))
                .clicked()
        {
            actions.push(Action::Unkey {
                node: id.to_string(),
                name: ps.name.to_string(),
                frame: frame as f64,
            });
        }
    });
    if let Some((value, continuous)) = params::widget(
        ui,
        ps,
        &here,
        egui::Id::new(("inspector-key", &id, ps.name)),
    ) {
        actions.push(Action::Key {
            node: id.to_string(),
            name: ps.name.to_string(),
            frame: frame as f64,
            value,
            continuous,
        });
    }
    if let Some(f) = super::keys::curve_view(ui, ps, c, frames, frame) {
        goto = Some(f);
    }
    goto
}
