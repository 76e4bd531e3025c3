//! Editing a graph document: the operations the node editor offers (add, delete, wire,
//! copy/paste, parameters, frames), each checked against the node specifications, and an
//! undo history. Nothing here knows about egui: the GUI's adapter translates widget
//! events into these calls, and tests drive them directly.

use crate::graph::check_value;
use crate::graph::spec::{ParamValue, PortType, find_spec};
use crate::graph::{self, Comment, Graph, Link, Node, PortRef};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Why an edit was refused (shown to the artist as is).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused(pub String);

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

fn refuse<T>(msg: impl Into<String>) -> Result<T, Refused> {
    Err(Refused(msg.into()))
}

/// A free node id derived from `base` (`sph`, `sph_2`, `sph_3`, …).
pub fn fresh_id(g: &Graph, base: &str) -> String {
    if g.node(base).is_none() {
        return base.to_string();
    }
    (2..)
        .map(|i| format!("{base}_{i}"))
        .find(|id| g.node(id).is_none())
        .expect("unbounded")
}

/// Adds a node of `kind` with default parameters at `pos`; returns its id.
pub fn add_node(g: &mut Graph, kind: &str, pos: (f32, f32)) -> Result<String, Refused> {
    if find_spec(kind).is_none() {
        return refuse(format!("unknown node kind `{kind}`"));
    }
    let id = fresh_id(g, kind);
    g.nodes.push(Node::new(kind, &id).expect("kind checked"));
    g.layout.insert(id.clone(), pos);
    Ok(id)
}

/// Removes nodes with their wires, positions and frame memberships.
pub fn remove_nodes(g: &mut Graph, ids: &[String]) {
    let gone: BTreeSet<&str> = ids.iter().map(String::as_str).collect();
    g.nodes.retain(|n| !gone.contains(n.id.as_str()));
    g.links
        .retain(|l| !gone.contains(l.from.node.as_str()) && !gone.contains(l.to.node.as_str()));
    g.layout.retain(|id, _| !gone.contains(id.as_str()));
    for c in &mut g.comments {
        c.nodes.retain(|id| !gone.contains(id.as_str()));
    }
    g.comments.retain(|c| !c.nodes.is_empty());
}

/// The type carried by an output port.
pub fn output_type(g: &Graph, p: &PortRef) -> Option<PortType> {
    Some(g.node(&p.node)?.spec().output(&p.port)?.ty)
}

/// The type an input port accepts.
pub fn input_type(g: &Graph, p: &PortRef) -> Option<PortType> {
    Some(g.node(&p.node)?.spec().input(&p.port)?.ty)
}

/// Whether `to` can be reached from `from` along wires.
fn reaches(g: &Graph, from: &str, to: &str) -> bool {
    let mut stack = vec![from];
    let mut seen = BTreeSet::new();
    while let Some(n) = stack.pop() {
        if n == to {
            return true;
        }
        if seen.insert(n) {
            stack.extend(
                g.links
                    .iter()
                    .filter(|l| l.from.node == n)
                    .map(|l| l.to.node.as_str()),
            );
        }
    }
    false
}

/// Checks a wire from output `from` to input `to` without making it.
pub fn check_connect(g: &Graph, from: &PortRef, to: &PortRef) -> Result<(), Refused> {
    let Some(out_ty) = output_type(g, from) else {
        return refuse(format!("`{from}` is not an output port"));
    };
    let Some(in_ty) = input_type(g, to) else {
        return refuse(format!("`{to}` is not an input port"));
    };
    if out_ty != in_ty {
        return refuse(format!(
            "cannot wire {from} ({}) into {to} ({}): the port types differ",
            out_ty.name(),
            in_ty.name()
        ));
    }
    if from.node == to.node || reaches(g, &to.node, &from.node) {
        return refuse(format!(
            "cannot wire {from} into {to}: it would make a loop"
        ));
    }
    Ok(())
}

/// Wires output `from` into input `to`. An input that takes one wire drops its old one.
pub fn connect(g: &mut Graph, from: PortRef, to: PortRef) -> Result<(), Refused> {
    check_connect(g, &from, &to)?;
    let multi = g
        .node(&to.node)
        .and_then(|n| n.spec().input(&to.port))
        .is_some_and(|p| p.multi);
    let link = Link { from, to };
    if g.links.contains(&link) {
        return Ok(());
    }
    if !multi {
        g.links.retain(|l| l.to != link.to);
    }
    g.links.push(link);
    Ok(())
}

/// Removes the wire from `from` to `to` (if any).
pub fn disconnect(g: &mut Graph, from: &PortRef, to: &PortRef) {
    g.links.retain(|l| !(&l.from == from && &l.to == to));
}

/// Removes every wire into input `to`, or out of output `from`.
pub fn disconnect_port(g: &mut Graph, port: &PortRef, is_input: bool) {
    g.links.retain(|l| {
        if is_input {
            &l.to != port
        } else {
            &l.from != port
        }
    });
}

/// Sets a parameter after checking it against its specification.
pub fn set_param(g: &mut Graph, node: &str, name: &str, value: ParamValue) -> Result<(), Refused> {
    let Some(n) = g.node_mut(node) else {
        return refuse(format!("no node `{node}`"));
    };
    let Some(spec) = n.spec().param(name) else {
        return refuse(format!("node `{node}` has no parameter `{name}`"));
    };
    let v = check_value(spec, value).map_err(|e| Refused(format!("{node}.{name}: {e}")))?;
    n.set(name, v).map_err(Refused)
}

/// Keys parameter `name` of `node` at `frame` with `value` (replacing a key there; the
/// first key of an unkeyed parameter makes it keyed). Only live float, integer and
/// vector parameters can be keyed.
pub fn set_key(
    g: &mut Graph,
    node: &str,
    name: &str,
    frame: f64,
    value: ParamValue,
) -> Result<(), Refused> {
    use crate::graph::keys::{Curve, Interp, Key, keyable};
    let Some(n) = g.node_mut(node) else {
        return refuse(format!("no node `{node}`"));
    };
    let Some(spec) = n.spec().param(name) else {
        return refuse(format!("node `{node}` has no parameter `{name}`"));
    };
    if !keyable(spec) || !(spec.live || spec.track) {
        return refuse(format!(
            "{node}.{name} cannot be keyed (only live numbers and vectors, and motion tracks)"
        ));
    }
    let value = check_value(spec, value).map_err(|e| Refused(format!("{node}.{name}: {e}")))?;
    let mut curve = n.curve(name).cloned().unwrap_or(Curve { keys: Vec::new() });
    match curve.keys.iter_mut().find(|k| k.frame == frame) {
        Some(k) => k.value = value,
        None => {
            let at = curve.keys.partition_point(|k| k.frame < frame);
            curve.keys.insert(
                at,
                Key {
                    frame,
                    value,
                    interp: Interp::Linear,
                },
            );
        }
    }
    n.set_curve(name, Some(curve)).map_err(Refused)
}

/// Removes the key of `node.name` at `frame`; the last key removed leaves the
/// parameter a constant (that key's value).
pub fn remove_key(g: &mut Graph, node: &str, name: &str, frame: f64) -> Result<(), Refused> {
    let Some(n) = g.node_mut(node) else {
        return refuse(format!("no node `{node}`"));
    };
    let Some(mut curve) = n.curve(name).cloned() else {
        return refuse(format!("{node}.{name} is not keyed"));
    };
    let Some(i) = curve.keys.iter().position(|k| k.frame == frame) else {
        return refuse(format!("{node}.{name} has no key at frame {frame}"));
    };
    let removed = curve.keys.remove(i);
    if curve.keys.is_empty() {
        n.set_curve(name, None).map_err(Refused)?;
        n.set(name, removed.value).map_err(Refused)
    } else {
        n.set_curve(name, Some(curve)).map_err(Refused)
    }
}

/// Bypasses node `node` (or turns its bypass off).
pub fn set_bypass(g: &mut Graph, node: &str, on: bool) -> Result<(), Refused> {
    let Some(n) = g.node_mut(node) else {
        return refuse(format!("no node `{node}`"));
    };
    n.bypass = on;
    Ok(())
}

/// Nodes with their internal wires, as copied to the clipboard.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub nodes: Vec<Node>,
    pub links: Vec<Link>,
    pub layout: BTreeMap<String, (f32, f32)>,
}

impl Clip {
    /// The clip as graph-file text (what goes on the system clipboard).
    pub fn to_ron(&self) -> String {
        let mut g = Graph::new("clipboard");
        g.nodes = self.nodes.clone();
        g.links = self.links.clone();
        g.layout = self.layout.clone();
        g.to_ron()
    }

    /// A clip from graph-file text (e.g. pasted from another gasfx window).
    pub fn from_ron(text: &str) -> Option<Clip> {
        let g = graph::load_draft_str(text, "clipboard").ok()?;
        Some(Clip {
            nodes: g.nodes,
            links: g.links,
            layout: g.layout,
        })
    }
}

/// Copies nodes and the wires among them.
pub fn copy(g: &Graph, ids: &[String]) -> Clip {
    let set: BTreeSet<&str> = ids.iter().map(String::as_str).collect();
    Clip {
        nodes: g
            .nodes
            .iter()
            .filter(|n| set.contains(n.id.as_str()))
            .cloned()
            .collect(),
        links: g
            .links
            .iter()
            .filter(|l| set.contains(l.from.node.as_str()) && set.contains(l.to.node.as_str()))
            .cloned()
            .collect(),
        layout: g
            .layout
            .iter()
            .filter(|(id, _)| set.contains(id.as_str()))
            .map(|(k, v)| (k.clone(), *v))
            .collect(),
    }
}

/// Pastes a clip with fresh ids, moved by `offset`; returns the new ids in clip order.
pub fn paste(g: &mut Graph, clip: &Clip, offset: (f32, f32)) -> Vec<String> {
    let mut renamed = BTreeMap::new();
    let mut out = Vec::new();
    for n in &clip.nodes {
        let id = fresh_id(g, &n.id);
        let mut node = n.clone();
        node.id = id.clone();
        g.nodes.push(node);
        let p = clip.layout.get(&n.id).copied().unwrap_or((0.0, 0.0));
        g.layout
            .insert(id.clone(), (p.0 + offset.0, p.1 + offset.1));
        renamed.insert(n.id.clone(), id.clone());
        out.push(id);
    }
    for l in &clip.links {
        let (Some(a), Some(b)) = (renamed.get(&l.from.node), renamed.get(&l.to.node)) else {
            continue;
        };
        g.links.push(Link {
            from: PortRef {
                node: a.clone(),
                port: l.from.port.clone(),
            },
            to: PortRef {
                node: b.clone(),
                port: l.to.port.clone(),
            },
        });
    }
    out
}

/// Frames `ids` with a titled comment; returns its index.
pub fn add_comment(g: &mut Graph, title: &str, ids: &[String]) -> Result<usize, Refused> {
    let nodes: Vec<String> = ids
        .iter()
        .filter(|id| g.node(id).is_some())
        .cloned()
        .collect();
    if nodes.is_empty() {
        return refuse("select the nodes to frame first");
    }
    g.comments.push(Comment {
        title: title.to_string(),
        nodes,
    });
    Ok(g.comments.len() - 1)
}

/// Where the editor puts the `i`-th node of a graph that has no position for it.
pub fn default_position(i: usize) -> (f32, f32) {
    ((i % 6) as f32 * 440.0, (i / 6) as f32 * 420.0)
}

/// Gives every node without a layout entry its default position (the layout is optional
/// in files; the editor needs one).
pub fn fill_layout(g: &mut Graph) {
    for (i, n) in g.nodes.iter().enumerate() {
        g.layout
            .entry(n.id.clone())
            .or_insert_with(|| default_position(i));
    }
}

/// The document being edited: the graph, where it lives, and its undo history.
///
/// Undo keeps whole-graph snapshots: a graph is a few kilobytes, so a deep history costs
/// little and every edit (including ones made by code we do not own, like the node
/// widget's drags) is undoable the same way.
#[derive(Debug, Clone)]
pub struct Document {
    pub graph: Graph,
    pub path: Option<PathBuf>,
    saved: Graph,
    undo: Vec<Graph>,
    redo: Vec<Graph>,
    /// The graph before a continuous edit (a slider drag) began.
    pending: Option<Graph>,
}

/// Undo steps kept.
const HISTORY: usize = 500;

impl Document {
    pub fn new(mut graph: Graph, path: Option<PathBuf>) -> Self {
        fill_layout(&mut graph);
        Self {
            saved: graph.clone(),
            graph,
            path,
            undo: Vec::new(),
            redo: Vec::new(),
            pending: None,
        }
    }

    /// Opens a graph file (a draft with unwired inputs opens too).
    pub fn open(path: &Path) -> Result<Self, graph::GraphError> {
        Ok(Self::new(
            graph::load_draft_file(path)?,
            Some(path.to_path_buf()),
        ))
    }

    /// A new document holding the minimal effect: an emitter into SPH, drag, converter,
    /// grid, merge and render.
    pub fn untitled() -> Self {
        Self::new(starter_graph(), None)
    }

    /// Unsaved changes?
    pub fn is_dirty(&self) -> bool {
        self.graph != self.saved
    }

    pub fn title(&self) -> String {
        let name = self
            .path
            .as_ref()
            .and_then(|p| p.file_name())
            .map_or("untitled.ron".to_string(), |f| {
                f.to_string_lossy().into_owned()
            });
        format!("{}{name} — gasfx", if self.is_dirty() { "● " } else { "" })
    }

    fn push_undo(&mut self, before: Graph) {
        self.undo.push(before);
        if self.undo.len() > HISTORY {
            self.undo.remove(0);
        }
        self.redo.clear();
    }

    /// Applies one edit as one undo step; a refused edit changes nothing.
    pub fn edit<R>(
        &mut self,
        f: impl FnOnce(&mut Graph) -> Result<R, Refused>,
    ) -> Result<R, Refused> {
        self.settle();
        let mut g = self.graph.clone();
        let r = f(&mut g)?;
        if g != self.graph {
            let before = std::mem::replace(&mut self.graph, g);
            self.push_undo(before);
        }
        Ok(r)
    }

    /// Applies part of a continuous edit (a drag): all parts up to `settle` are one step.
    pub fn edit_continuous<R>(
        &mut self,
        f: impl FnOnce(&mut Graph) -> Result<R, Refused>,
    ) -> Result<R, Refused> {
        let mut g = self.graph.clone();
        let r = f(&mut g)?;
        if g != self.graph {
            let before = std::mem::replace(&mut self.graph, g);
            self.pending.get_or_insert(before);
        }
        Ok(r)
    }

    /// Ends a continuous edit, making it one undo step.
    pub fn settle(&mut self) {
        if let Some(before) = self.pending.take()
            && before != self.graph
        {
            self.push_undo(before);
        }
    }

    pub fn can_undo(&self) -> bool {
        self.pending.is_some() || !self.undo.is_empty()
    }
    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    pub fn undo(&mut self) -> bool {
        self.settle();
        match self.undo.pop() {
            Some(g) => {
                self.redo.push(std::mem::replace(&mut self.graph, g));
                true
            }
            None => false,
        }
    }

    pub fn redo(&mut self) -> bool {
        self.settle();
        match self.redo.pop() {
            Some(g) => {
                self.undo.push(std::mem::replace(&mut self.graph, g));
                true
            }
            None => false,
        }
    }

    /// Writes the graph atomically (the exact text `gasfx run` reads) and marks it saved.
    pub fn save_as(&mut self, path: &Path) -> std::io::Result<()> {
        self.settle();
        crate::export::atomic_write(path, self.graph.to_ron().as_bytes())?;
        self.saved = self.graph.clone();
        self.path = Some(path.to_path_buf());
        Ok(())
    }
}

/// The graph of a new document: the smallest complete hybrid effect.
pub fn starter_graph() -> Graph {
    let mut g = Graph::new("untitled");
    g.description = "A new effect: a jet of fast gas slowing into smoke.".into();
    let chain = [
        ("emitter", (0.0, 0.0)),
        ("sph", (350.0, 0.0)),
        ("drag", (700.0, 0.0)),
        ("converter", (1050.0, 0.0)),
        ("grid", (1400.0, 0.0)),
        ("merge", (1750.0, 0.0)),
        ("render", (2100.0, 0.0)),
        ("image_output", (2450.0, 0.0)),
    ];
    for (kind, pos) in chain {
        add_node(&mut g, kind, pos).expect("catalogue kind");
    }
    for (a, b) in [
        ("emitter.particles", "sph.particles"),
        ("sph.particles", "drag.particles"),
        ("drag.particles", "converter.particles"),
        ("converter.particles", "grid.particles"),
        ("grid.grid", "merge.grid"),
        ("merge.density", "render.density"),
        ("render.image", "image_output.image"),
    ] {
        let (Some(from), Some(to)) = (PortRef::parse(a), PortRef::parse(b)) else {
            unreachable!("literal port names")
        };
        connect(&mut g, from, to).unwrap_or_else(|e| panic!("starter graph wire {a}->{b}: {e}"));
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> PortRef {
        PortRef::parse(s).unwrap()
    }

    #[test]
    fn starter_graph_compiles_and_round_trips() {
        let g = starter_graph();
        crate::compile::compile(&g, "untitled", 0.25).expect("starter graph compiles");
        let back = graph::load_str(&g.to_ron(), "x").unwrap();
        assert_eq!(back, g);
    }

    #[test]
    fn mismatched_wire_is_refused_with_both_types() {
        let mut g = starter_graph();
        let before = g.clone();
        let e = connect(&mut g, p("emitter.particles"), p("render.density")).unwrap_err();
        assert!(e.0.contains("Particles") && e.0.contains("Density"), "{e}");
        assert_eq!(g, before);
    }

    #[test]
    fn loops_are_refused() {
        let mut g = starter_graph();
        let id = add_node(&mut g, "sph", (0.0, 0.0)).unwrap();
        connect(&mut g, p("sph.particles"), p(&format!("{id}.particles"))).unwrap();
        let e = connect(&mut g, p(&format!("{id}.particles")), p("sph.particles")).unwrap_err();
        assert!(e.0.contains("loop"), "{e}");
    }

    #[test]
    fn single_inputs_replace_their_wire_and_multi_inputs_add() {
        let mut g = starter_graph();
        let e2 = add_node(&mut g, "emitter", (0.0, 100.0)).unwrap();
        connect(&mut g, p(&format!("{e2}.particles")), p("sph.particles")).unwrap();
        let into: Vec<_> = g.inputs("sph", "particles").collect();
        // sph.particles takes several emitters
        let multi = g
            .node("sph")
            .unwrap()
            .spec()
            .input("particles")
            .unwrap()
            .multi;
        assert_eq!(into.len(), if multi { 2 } else { 1 });
        connect(&mut g, p("grid.grid"), p("render.density")).unwrap_err();
        let d = add_node(&mut g, "merge", (0.0, 0.0)).unwrap();
        connect(&mut g, p(&format!("{d}.density")), p("render.density")).unwrap();
        assert_eq!(g.inputs("render", "density").count(), 1);
    }

    #[test]
    fn copy_paste_keeps_internal_wires_only() {
        let mut g = starter_graph();
        let clip = copy(&g, &["sph".into(), "drag".into()]);
        assert_eq!(clip.links.len(), 1);
        let n0 = g.links.len();
        let new = paste(&mut g, &clip, (10.0, 20.0));
        assert_eq!(new, vec!["sph_2".to_string(), "drag_2".to_string()]);
        assert_eq!(g.links.len(), n0 + 1);
        assert!(g.links.contains(&Link {
            from: p("sph_2.particles"),
            to: p("drag_2.particles")
        }));
        assert_eq!(g.layout["sph_2"], (360.0, 20.0));
        // through text too
        let again = Clip::from_ron(&clip.to_ron()).unwrap();
        assert_eq!(again, clip);
    }

    #[test]
    fn remove_drops_wires_layout_and_frames() {
        let mut g = starter_graph();
        add_comment(&mut g, "fast", &["emitter".into(), "sph".into()]).unwrap();
        remove_nodes(&mut g, &["sph".into()]);
        assert!(g.node("sph").is_none());
        assert!(
            g.links
                .iter()
                .all(|l| l.from.node != "sph" && l.to.node != "sph")
        );
        assert!(!g.layout.contains_key("sph"));
        assert_eq!(g.comments[0].nodes, vec!["emitter".to_string()]);
        graph::load_draft_str(&g.to_ron(), "x").expect("still a valid draft");
    }

    #[test]
    fn parameters_are_checked_against_their_range() {
        let mut g = starter_graph();
        set_param(&mut g, "grid", "vorticity", ParamValue::Float(0.2)).unwrap();
        assert_eq!(g.node("grid").unwrap().f32("vorticity"), 0.2);
        let e = set_param(&mut g, "grid", "vorticity", ParamValue::Float(1e9)).unwrap_err();
        assert!(e.0.contains("vorticity"), "{e}");
    }

    #[test]
    fn undo_redo_and_one_step_per_drag() {
        let mut d = Document::untitled();
        let g0 = d.graph.clone();
        d.edit(|g| add_node(g, "sphere", (0.0, 0.0))).unwrap();
        let g1 = d.graph.clone();
        for v in [0.1, 0.2, 0.3] {
            d.edit_continuous(|g| set_param(g, "grid", "vorticity", ParamValue::Float(v)))
                .unwrap();
        }
        d.settle();
        assert!(d.is_dirty());
        assert!(d.undo());
        assert_eq!(d.graph, g1, "the whole drag is one step");
        assert!(d.undo());
        assert_eq!(d.graph, g0);
        assert!(!d.undo());
        assert!(!d.is_dirty());
        assert!(d.redo() && d.redo());
        assert_eq!(d.graph.node("grid").unwrap().f32("vorticity"), 0.3);
        // a refused edit leaves no step
        let steps = d.undo.len();
        d.edit(|g| connect(g, p("grid.grid"), p("render.density")))
            .unwrap_err();
        assert_eq!(d.undo.len(), steps);
    }

    #[test]
    fn save_marks_clean_and_writes_what_run_reads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.ron");
        let mut d = Document::untitled();
        d.edit(|g| set_param(g, "emitter", "rate", ParamValue::Int(12)))
            .unwrap();
        assert!(d.title().starts_with('●'));
        d.save_as(&path).unwrap();
        assert!(!d.is_dirty());
        assert_eq!(graph::load_file(&path).unwrap(), d.graph);
    }
}
