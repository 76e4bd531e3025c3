//! The graph document: nodes, their parameters and keys, links, the editor's layout
//! and comments. Its RON file format (versioned, strict on load) is read and written by
//! `file.rs`, migrated by `migrate.rs`, its values checked by `values.rs` and the graph
//! validated by `validate.rs`:
//!
//! ```text
//! (
//!     version: 2,
//!     name: "jet",
//!     description: "…",
//!     frames: (1, 120),
//!     nodes: [ (id: "emitter", kind: "emitter", params: { "rate": 40, … }), … ],
//!     links: [ (from: "emitter.particles", to: "sph.particles"), … ],
//!     layout: { "emitter": (0.0, 0.0), … },
//!     comments: [ (title: "fast gas", nodes: ["emitter", "sph"]), … ],
//! )
//! ```
//! Every parameter of a node must be given (files are golden tests: nothing changes
//! silently when a default does). `layout` holds editor positions only; `comments`
//! (optional) are the editor's titled frames around groups of nodes.

use super::error::GraphError;
use super::file::{FileGraphOut, FileLink, FileNodeOut, ParamsOut};
use super::keys::Curve;
use super::migrate::FORMAT_VERSION;
use super::spec::{NodeSpec, ParamValue, find_spec};
use super::values::check_value;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub id: String,
    pub kind: String,
    /// In the order of the node's specification.
    pub params: Vec<(String, ParamValue)>,
    /// Bypassed: the node passes its input through (a node whose first input has its
    /// output's type: a drag or converter stage) or is left out (a source, a force
    /// field, an output). Saved as `bypass: true`.
    pub bypass: bool,
    /// Keyed parameters: their curves over the frames (the constant in `params` is the
    /// first key's value). In the order of the node's specification.
    pub keys: Vec<(String, Curve)>,
}

impl Node {
    /// A node of `kind` with every parameter at its default.
    pub fn new(kind: &str, id: &str) -> Option<Self> {
        let spec = find_spec(kind)?;
        Some(Self {
            id: id.to_string(),
            kind: kind.to_string(),
            params: spec
                .params
                .iter()
                .map(|p| (p.name.to_string(), p.default.clone()))
                .collect(),
            bypass: false,
            keys: Vec::new(),
        })
    }
    /// Whether any of its live parameters is keyed.
    pub fn keys_live(&self) -> bool {
        self.keys
            .iter()
            .any(|(name, _)| self.spec().param(name).is_some_and(|p| p.live))
    }
    /// This node with every keyed live parameter set to its value at `frame` (motion
    /// tracks keep their curves and constants: the solver evaluates them in time).
    pub fn at_frame(&self, frame: f64) -> Node {
        let mut n = self.clone();
        for (name, curve) in &self.keys {
            let spec = self.spec().param(name).expect("keys name parameters");
            if spec.track {
                // a motion track: the solver evaluates its curve itself; the constant
                // stays the first key's value (where the motion starts)
                continue;
            }
            // values are clamped to the range, so this cannot fail for finite keys; a
            // value it refused would leave the constant (the first key's value)
            let _ = n.set(name, curve.at(spec, frame));
        }
        n
    }
    /// The curve of parameter `name`, if it is keyed.
    pub fn curve(&self, name: &str) -> Option<&Curve> {
        self.keys.iter().find(|(n, _)| n == name).map(|(_, c)| c)
    }
    /// Keys parameter `name` with `curve` (None: back to its constant, the first key's
    /// value). The curve must be checked (`Curve::parse`).
    pub fn set_curve(&mut self, name: &str, curve: Option<Curve>) -> Result<(), String> {
        self.keys.retain(|(n, _)| n != name);
        if let Some(c) = curve {
            self.set(name, c.keys[0].value.clone())?;
            let spec = self.spec();
            self.keys.push((name.to_string(), c));
            self.keys
                .sort_by_key(|(n, _)| spec.params.iter().position(|p| p.name == n));
        }
        Ok(())
    }
    pub fn spec(&self) -> &'static NodeSpec {
        find_spec(&self.kind).expect("nodes are validated on creation")
    }
    pub fn get(&self, name: &str) -> Option<&ParamValue> {
        self.params.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
    /// Typed accessors for validated nodes (the spec guarantees type and presence).
    pub fn f32(&self, name: &str) -> f32 {
        match self.get(name) {
            Some(ParamValue::Float(v)) => *v as f32,
            Some(ParamValue::Int(v)) => *v as f32,
            other => panic!("{}.{name} is not a float: {other:?}", self.id),
        }
    }
    pub fn i64(&self, name: &str) -> i64 {
        match self.get(name) {
            Some(ParamValue::Int(v)) => *v,
            other => panic!("{}.{name} is not an integer: {other:?}", self.id),
        }
    }
    pub fn bool(&self, name: &str) -> bool {
        match self.get(name) {
            Some(ParamValue::Bool(v)) => *v,
            other => panic!("{}.{name} is not a bool: {other:?}", self.id),
        }
    }
    pub fn vec3(&self, name: &str) -> glam::Vec3 {
        match self.get(name) {
            Some(ParamValue::Vec3(v)) => glam::Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32),
            other => panic!("{}.{name} is not a vector: {other:?}", self.id),
        }
    }
    pub fn int3(&self, name: &str) -> [i64; 3] {
        match self.get(name) {
            Some(ParamValue::Int3(v)) => *v,
            other => panic!("{}.{name} is not an integer triple: {other:?}", self.id),
        }
    }
    pub fn text(&self, name: &str) -> &str {
        match self.get(name) {
            Some(ParamValue::Text(v)) => v,
            other => panic!("{}.{name} is not text: {other:?}", self.id),
        }
    }
    /// Sets a parameter after checking it against the spec.
    pub fn set(&mut self, name: &str, value: ParamValue) -> Result<(), String> {
        let spec = self
            .spec()
            .param(name)
            .ok_or_else(|| format!("`{}` has no parameter `{name}`", self.kind))?;
        let value = check_value(spec, value)?;
        match self.params.iter_mut().find(|(n, _)| n == name) {
            Some(slot) => slot.1 = value,
            None => self.params.push((name.to_string(), value)),
        }
        Ok(())
    }
}

/// One end of a link: `node.port`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PortRef {
    pub node: String,
    pub port: String,
}

impl PortRef {
    pub fn parse(s: &str) -> Option<Self> {
        let (node, port) = s.split_once('.')?;
        if node.is_empty() || port.is_empty() {
            return None;
        }
        Some(Self {
            node: node.into(),
            port: port.into(),
        })
    }
}

impl std::fmt::Display for PortRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.node, self.port)
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Link {
    pub from: PortRef,
    pub to: PortRef,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    pub version: u32,
    pub name: String,
    pub description: String,
    pub nodes: Vec<Node>,
    pub links: Vec<Link>,
    /// Frames simulated and written by default (inclusive; frame 1 is the state after
    /// the first step).
    pub frames: (i64, i64),
    /// Editor positions by node id.
    pub layout: BTreeMap<String, (f32, f32)>,
    /// Editor frames: a title drawn around a group of nodes (no effect on the result).
    pub comments: Vec<Comment>,
}

/// A titled frame around nodes in the editor; it follows its nodes when they move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Comment {
    pub title: String,
    pub nodes: Vec<String>,
}

pub const DEFAULT_FRAMES: (i64, i64) = (1, 120);

pub(super) fn default_frames() -> (i64, i64) {
    DEFAULT_FRAMES
}

impl Graph {
    pub fn new(name: &str) -> Self {
        Self {
            version: FORMAT_VERSION,
            name: name.into(),
            description: String::new(),
            nodes: vec![],
            links: vec![],
            frames: DEFAULT_FRAMES,
            layout: BTreeMap::new(),
            comments: Vec::new(),
        }
    }
    pub fn node(&self, id: &str) -> Option<&Node> {
        self.nodes.iter().find(|n| n.id == id)
    }
    pub fn node_mut(&mut self, id: &str) -> Option<&mut Node> {
        self.nodes.iter_mut().find(|n| n.id == id)
    }
    /// Links into input `port` of node `id`, in file order.
    pub fn inputs<'a>(&'a self, id: &'a str, port: &'a str) -> impl Iterator<Item = &'a Link> + 'a {
        self.links
            .iter()
            .filter(move |l| l.to.node == id && l.to.port == port)
    }
    /// Whether any live parameter is keyed (the simulation's are compiled into tracks,
    /// the outputs' evaluated at each frame; keyed motion tracks are evaluated by the
    /// solver itself).
    pub fn animated(&self) -> bool {
        self.nodes.iter().any(Node::keys_live)
    }
    /// This graph with every keyed live parameter set to its value at `frame` (motion
    /// tracks keep their curves and constants: the solver evaluates them in time).
    pub fn at_frame(&self, frame: f64) -> Graph {
        let mut g = self.clone();
        for n in &mut g.nodes {
            *n = n.at_frame(frame);
        }
        g
    }
    /// Saves as RON text (the exact format `load_str` reads).
    pub fn to_ron(&self) -> String {
        let file = FileGraphOut {
            version: self.version,
            name: &self.name,
            description: &self.description,
            frames: self.frames,
            nodes: self
                .nodes
                .iter()
                .map(|n| FileNodeOut {
                    id: &n.id,
                    kind: &n.kind,
                    params: ParamsOut(&n.params, &n.keys),
                    bypass: n.bypass,
                })
                .collect(),
            links: self
                .links
                .iter()
                .map(|l| FileLink {
                    from: l.from.to_string(),
                    to: l.to.to_string(),
                })
                .collect(),
            layout: &self.layout,
            comments: &self.comments,
        };
        let cfg = ron::ser::PrettyConfig::new()
            .struct_names(false)
            .indentor("    ".to_string());
        let mut s = ron::ser::to_string_pretty(&file, cfg).expect("graphs always serialise");
        s.push('\n');
        s
    }
    /// Checks the document's nodes, parameters and links, as `load_str` does (the file's
    /// own fields, frames and layout, are checked when it is read).
    pub fn validate(&self, file: &str, src: &str) -> Result<(), GraphError> {
        super::validate::validate(self, file, src, true)
    }
}
