//! Editor actions turned into document edits: wiring, adding, removing, duplicating,
//! parameter changes, undo/redo and the clipboard. Every change goes through
//! `crate::edit`, and the app recompiles when the graph really changed.

use super::App;
use super::graph_view::Action;
use crate::edit;
use crate::graph::{Graph, PortRef};
use eframe::egui;

impl App {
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
                    if p.0.is_finite() && p.1.is_finite() {
                        g.layout.insert(id, p);
                    }
                }
                Ok(())
            }),
            Action::Bypass(node, on) => self.doc.edit(|g| edit::set_bypass(g, &node, on)),
            Action::Key {
                node,
                name,
                frame,
                value,
                continuous,
            } => {
                let f = |g: &mut Graph| edit::set_key(g, &node, &name, frame, value);
                if continuous {
                    self.doc.edit_continuous(f)
                } else {
                    self.doc.edit(f)
                }
            }
            Action::Unkey { node, name, frame } => {
                self.doc.edit(|g| edit::remove_key(g, &node, &name, frame))
            }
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

    pub(super) fn undo(&mut self) {
        if self.doc.undo() {
            self.graph_changed();
        }
    }

    pub(super) fn redo(&mut self) {
        if self.doc.redo() {
            self.graph_changed();
        }
    }

    pub(super) fn selection(&self, ctx: &egui::Context) -> Vec<String> {
        let s = self.view.selected(ctx);
        if s.is_empty() {
            self.inspected.iter().cloned().collect()
        } else {
            s
        }
    }

    pub(super) fn copy(&mut self, ctx: &egui::Context) {
        let ids = self.selection(ctx);
        if ids.is_empty() {
            return;
        }
        let clip = edit::copy(&self.doc.graph, &ids);
        ctx.copy_text(clip.to_ron());
        self.status = Some(format!("copied {} node(s)", clip.nodes.len()));
        self.clipboard = Some(clip);
    }

    pub(super) fn paste(&mut self) {
        if let Some(clip) = self.clipboard.clone() {
            let before = self.doc.graph.clone();
            let _ = self.doc.edit(|g| Ok(edit::paste(g, &clip, (60.0, 60.0))));
            if self.doc.graph != before {
                self.graph_changed();
            }
        }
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
