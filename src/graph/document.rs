//! The graph document and its RON file format (versioned, strict on load).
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

use super::error::{ErrorKind, GraphError};
use super::keys::{Curve, is_curve};
use super::spec::{NodeSpec, ParamKind, ParamSpec, ParamValue, find_spec};
use serde::ser::{SerializeMap, SerializeTuple};
use serde::{Deserialize, Serialize, Serializer};
use std::collections::BTreeMap;

/// The newest file format this program reads and writes.
pub const FORMAT_VERSION: u32 = 5;

/// Parameters version 3 added (fire, EXR and sparse VDB): a file of an older version
/// gets each one's default, which is what the older program did (no fuel, no flame
/// light). The one default that changed for older files' meaning is none: every added
/// default reproduces version 2's behaviour, except the VDB storage options, whose old
/// behaviour (every voxel, raw) they keep too (clip 0, no compression).
const ADDED_IN_3: &[(&str, &str)] = &[
    ("emitter", "fuel"),
    ("grid_source", "fuel_rate"),
    ("render", "flame_intensity"),
    ("render", "flame_exposure"),
    ("image_output", "format"),
    ("image_output", "backdrop"),
    ("image_output", "passes"),
    ("volume_output", "clip_mode"),
    ("volume_output", "up_axis"),
    ("volume_output", "fire"),
];

/// Parameters version 4 added (sparse grids): their defaults keep the dense grid that
/// older files had.
const ADDED_IN_4: &[(&str, &str)] = &[
    ("grid", "sparse"),
    ("grid", "sparse_tolerance"),
    ("grid", "sparse_padding"),
];

/// Parameters version 5 added (soot): their defaults make none, as older files had.
const ADDED_IN_5: &[(&str, &str)] = &[("combustion", "soot"), ("render", "soot_color")];

/// A parameter value as it stands in a file.
fn to_ron(v: &ParamValue) -> ron::Value {
    let num = |x: f64| ron::Value::Number(x.into());
    match v {
        ParamValue::Float(x) => num(*x),
        ParamValue::Int(x) => ron::Value::Number((*x).into()),
        ParamValue::Bool(b) => ron::Value::Bool(*b),
        ParamValue::Vec3(a) => ron::Value::Seq(a.iter().map(|x| num(*x)).collect()),
        ParamValue::Int3(a) => {
            ron::Value::Seq(a.iter().map(|x| ron::Value::Number((*x).into())).collect())
        }
        ParamValue::Text(t) => ron::Value::String(t.clone()),
    }
}

/// Brings a file of an older format version up to this one, in place. Version 2 added
/// the emitter's `ambient` (the rest density of its particles' pressure): a version-1
/// emitter that only bursts (compressed gas, like the Arch's) gets 0, the pressure that
/// version 1 always had; a continuous one (a nozzle) gets 1, the gas leaving at the
/// surrounding pressure, which is what its emission meant.
fn migrate(fg: &mut FileGraph) {
    if fg.version < 2 {
        for n in fg.nodes.iter_mut().filter(|n| n.kind == "emitter") {
            let int = |k: &str| n.params.get(k).and_then(integer);
            let burst_only = int("rate") == Some(0) && int("burst").is_some_and(|b| b > 0);
            n.params
                .entry("ambient".to_string())
                .or_insert(ron::Value::Number(
                    if burst_only { 0.0 } else { 1.0 }.into(),
                ));
        }
    }
    for n in fg.nodes.iter_mut() {
        let Some(spec) = find_spec(&n.kind) else {
            continue; // the loader reports the unknown kind
        };
        let added = [(3, ADDED_IN_3), (4, ADDED_IN_4), (5, ADDED_IN_5)]
            .into_iter()
            .filter(|(v, _)| fg.version < *v)
            .flat_map(|(_, list)| list.iter());
        for (_, name) in added.filter(|(k, _)| *k == n.kind) {
            if let Some(p) = spec.params.iter().find(|p| p.name == *name) {
                n.params
                    .entry(name.to_string())
                    .or_insert_with(|| to_ron(&p.default));
            }
        }
    }
    if fg.version < 3 {
        for n in fg.nodes.iter_mut() {
            if n.kind == "volume_output" {
                // version 2 wrote every non-zero voxel, raw
                n.params
                    .entry("clip".into())
                    .or_insert(ron::Value::Number(0.0.into()));
                n.params
                    .entry("compression".into())
                    .or_insert(ron::Value::String("none".into()));
            }
        }
    }
    fg.version = FORMAT_VERSION;
}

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

fn default_frames() -> (i64, i64) {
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
    /// Whether any live parameter is keyed (the graph is then recompiled at each frame;
    /// keyed motion tracks are evaluated by the solver itself).
    pub fn animated(&self) -> bool {
        self.nodes.iter().any(|n| {
            n.keys
                .iter()
                .any(|(name, _)| n.spec().param(name).is_some_and(|p| p.live))
        })
    }
    /// This graph with every keyed live parameter set to its value at `frame` (motion
    /// tracks keep their curves and constants: the solver evaluates them in time).
    pub fn at_frame(&self, frame: f64) -> Graph {
        let mut g = self.clone();
        for n in &mut g.nodes {
            for (name, curve) in n.keys.clone() {
                let spec = n.spec().param(&name).expect("keys name parameters");
                if spec.track {
                    // a motion track: the solver evaluates its curve itself; the constant
                    // stays the first key's value (where the motion starts)
                    continue;
                }
                // values are clamped to the range, so this cannot fail for finite keys; a
                // value it refused would leave the constant (the first key's value)
                let _ = n.set(&name, curve.at(spec, frame));
            }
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
        validate(self, file, src, true)
    }
}

#[derive(Serialize)]
struct FileGraphOut<'a> {
    version: u32,
    name: &'a str,
    description: &'a str,
    frames: (i64, i64),
    nodes: Vec<FileNodeOut<'a>>,
    links: Vec<FileLink>,
    layout: &'a BTreeMap<String, (f32, f32)>,
    #[serde(skip_serializing_if = "<[Comment]>::is_empty")]
    comments: &'a [Comment],
}

#[derive(Serialize)]
struct FileNodeOut<'a> {
    id: &'a str,
    kind: &'a str,
    params: ParamsOut<'a>,
    #[serde(skip_serializing_if = "is_false")]
    bypass: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

struct ParamsOut<'a>(&'a [(String, ParamValue)], &'a [(String, Curve)]);

impl Serialize for ParamsOut<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in self.0 {
            match self.1.iter().find(|(n, _)| n == k) {
                Some((_, c)) => m.serialize_entry(k, &c.to_ron(to_ron))?,
                None => m.serialize_entry(k, &ValueOut(v))?,
            }
        }
        m.end()
    }
}

struct ValueOut<'a>(&'a ParamValue);

impl Serialize for ValueOut<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            ParamValue::Float(v) => s.serialize_f64(*v),
            ParamValue::Int(v) => s.serialize_i64(*v),
            ParamValue::Bool(v) => s.serialize_bool(*v),
            ParamValue::Vec3(v) => {
                let mut t = s.serialize_tuple(3)?;
                for x in v {
                    t.serialize_element(x)?;
                }
                t.end()
            }
            ParamValue::Int3(v) => {
                let mut t = s.serialize_tuple(3)?;
                for x in v {
                    t.serialize_element(x)?;
                }
                t.end()
            }
            ParamValue::Text(v) => s.serialize_str(v),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileGraph {
    version: u32,
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default = "default_frames")]
    frames: (i64, i64),
    nodes: Vec<FileNode>,
    #[serde(default)]
    links: Vec<FileLink>,
    #[serde(default)]
    layout: BTreeMap<String, (f32, f32)>,
    #[serde(default)]
    comments: Vec<Comment>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileNode {
    id: String,
    kind: String,
    #[serde(default)]
    params: BTreeMap<String, ron::Value>,
    #[serde(default)]
    bypass: bool,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileLink {
    from: String,
    to: String,
}

/// 1-based line and column of byte offset `off` in `src`.
fn line_col(src: &str, off: usize) -> (usize, usize) {
    let before = &src[..off.min(src.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |p| before.len() - p - 1)
        + 1;
    (line, col)
}

/// Where node `id` (and, if given, its parameter `param`) is written in `src`.
/// The parser does not keep spans for values, so this searches the text.
pub fn locate(src: &str, id: &str, param: Option<&str>) -> Option<(usize, usize)> {
    let needle = format!("\"{id}\"");
    let mut node_at = None;
    let mut from = 0;
    while let Some(p) = src[from..].find(&needle) {
        let at = from + p;
        let before = src[..at].trim_end();
        if before.ends_with("id:") {
            node_at = Some(at);
            break;
        }
        from = at + needle.len();
    }
    let node_at = node_at?;
    if let Some(param) = param {
        let end = src[node_at..]
            .find("kind:")
            .and_then(|k| src[node_at + k..].find("id:").map(|i| node_at + k + i))
            .unwrap_or(src.len());
        if let Some(p) = src[node_at..end].find(&format!("\"{param}\"")) {
            return Some(line_col(src, node_at + p));
        }
    }
    Some(line_col(src, node_at))
}

/// Byte offset of the file's `layout:` key (not the word in a description or comment).
fn layout_key(src: &str) -> Option<usize> {
    src.match_indices("layout")
        .find(|&(at, _)| {
            let line_start = src[..at].rfind('\n').map_or(0, |p| p + 1);
            src[line_start..at].trim().is_empty() && src[at + 6..].trim_start().starts_with(':')
        })
        .map(|(at, _)| at)
}

fn locate_text(src: &str, text: &str) -> Option<(usize, usize)> {
    src.find(&format!("\"{text}\"")).map(|p| line_col(src, p))
}

fn number(v: &ron::Value) -> Option<f64> {
    match v {
        ron::Value::Number(n) => Some(n.into_f64()),
        _ => None,
    }
}

fn integer(v: &ron::Value) -> Option<i64> {
    let x = number(v)?;
    (x.fract() == 0.0 && x.abs() < 9.0e18).then_some(x as i64)
}

fn triple(v: &ron::Value) -> Option<[&ron::Value; 3]> {
    match v {
        ron::Value::Seq(s) if s.len() == 3 => Some([&s[0], &s[1], &s[2]]),
        _ => None,
    }
}

/// Converts a RON value to the parameter's type (no range check).
pub fn convert_value(spec: &ParamSpec, v: &ron::Value) -> Result<ParamValue, String> {
    let want = |what: &str| format!("expected {what}");
    Ok(match &spec.kind {
        ParamKind::Float { .. } => ParamValue::Float(number(v).ok_or_else(|| want("a number"))?),
        ParamKind::Int { .. } => ParamValue::Int(integer(v).ok_or_else(|| want("an integer"))?),
        ParamKind::Bool => match v {
            ron::Value::Bool(b) => ParamValue::Bool(*b),
            _ => return Err(want("true or false")),
        },
        ParamKind::Vec3 { .. } => {
            let t = triple(v).ok_or_else(|| want("a vector (x, y, z)"))?;
            let mut o = [0.0; 3];
            for (a, x) in t.iter().enumerate() {
                o[a] = number(x).ok_or_else(|| want("a vector of numbers (x, y, z)"))?;
            }
            ParamValue::Vec3(o)
        }
        ParamKind::Int3 { .. } => {
            let t = triple(v).ok_or_else(|| want("three integers (x, y, z)"))?;
            let mut o = [0; 3];
            for (a, x) in t.iter().enumerate() {
                o[a] = integer(x).ok_or_else(|| want("three integers (x, y, z)"))?;
            }
            ParamValue::Int3(o)
        }
        ParamKind::Choice(_) | ParamKind::Text => match v {
            ron::Value::String(s) => ParamValue::Text(s.clone()),
            _ => return Err(want("a quoted string")),
        },
    })
}

/// Checks type, finiteness and range; returns the value normalised to the spec's type.
pub fn check_value(spec: &ParamSpec, v: ParamValue) -> Result<ParamValue, String> {
    let range_f = |x: f64, min: f64, max: f64| -> Result<(), String> {
        if !x.is_finite() {
            return Err(format!("value {x} is not finite"));
        }
        if x < min || x > max {
            return Err(format!("value {x} is out of range [{min}, {max}]"));
        }
        Ok(())
    };
    let range_i = |x: i64, min: i64, max: i64| -> Result<(), String> {
        if x < min || x > max {
            return Err(format!("value {x} is out of range [{min}, {max}]"));
        }
        Ok(())
    };
    let v = match (&spec.kind, v) {
        (ParamKind::Float { .. }, ParamValue::Int(x)) => ParamValue::Float(x as f64),
        (_, v) => v,
    };
    match (&spec.kind, &v) {
        (ParamKind::Float { min, max }, ParamValue::Float(x)) => range_f(*x, *min, *max)?,
        (ParamKind::Int { min, max }, ParamValue::Int(x)) => range_i(*x, *min, *max)?,
        (ParamKind::Bool, ParamValue::Bool(_)) => {}
        (ParamKind::Vec3 { min, max }, ParamValue::Vec3(x)) => {
            x.iter().try_for_each(|c| range_f(*c, *min, *max))?
        }
        (ParamKind::Int3 { min, max }, ParamValue::Int3(x)) => {
            x.iter().try_for_each(|c| range_i(*c, *min, *max))?
        }
        (ParamKind::Choice(opts), ParamValue::Text(s)) => {
            if !opts.contains(&s.as_str()) {
                return Err(format!(
                    "\"{s}\" is not one of {}",
                    opts.iter()
                        .map(|o| format!("\"{o}\""))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        }
        (ParamKind::Text, ParamValue::Text(_)) => {}
        (_, other) => return Err(format!("wrong type of value {}", other.display())),
    }
    Ok(v)
}

/// Parses `text` (RON syntax, e.g. `0.5`, `(0, 1, 0)`, `"open"`) for parameter `spec`.
/// Applies one `--set NODE.PARAM=VALUE` override (VALUE in RON syntax, checked against
/// the parameter's type and range) to `g`; the error says what is wrong and what there is.
pub fn apply_override(g: &mut Graph, s: &str) -> Result<(), String> {
    let usage = || format!("--set `{s}`: write NODE.PARAM=VALUE");
    let (lhs, value) = s.split_once('=').ok_or_else(usage)?;
    let (node, param) = lhs.split_once('.').ok_or_else(usage)?;
    let ids: Vec<String> = g.nodes.iter().map(|n| n.id.clone()).collect();
    let n = g
        .node_mut(node)
        .ok_or_else(|| format!("--set `{s}`: no node `{node}` (nodes: {})", ids.join(", ")))?;
    let spec = n.spec().param(param).ok_or_else(|| {
        let names: Vec<&str> = n.spec().params.iter().map(|p| p.name).collect();
        format!(
            "--set `{s}`: node `{node}` ({}) has no parameter `{param}` (parameters: {})",
            n.kind,
            names.join(", ")
        )
    })?;
    if let Ok(raw) = ron::from_str::<ron::Value>(value)
        && is_curve(&raw)
    {
        let curve = Curve::parse(spec, &raw, |v| {
            convert_value(spec, v).and_then(|v| check_value(spec, v))
        })
        .map_err(|e| format!("--set `{s}`: {e}"))?;
        return n
            .set_curve(param, Some(curve))
            .map_err(|e| format!("--set `{s}`: {e}"));
    }
    let v = parse_value(spec, value).map_err(|e| format!("--set `{s}`: {e}"))?;
    n.set(param, v).map_err(|e| format!("--set `{s}`: {e}"))?;
    // a constant replaces the parameter's keys
    n.set_curve(param, None)
        .map_err(|e| format!("--set `{s}`: {e}"))
}

pub fn parse_value(spec: &ParamSpec, text: &str) -> Result<ParamValue, String> {
    // a bare word is accepted for text and choices on the command line (`name=beauty`)
    if matches!(spec.kind, ParamKind::Text | ParamKind::Choice(_))
        && !text.trim_start().starts_with('"')
    {
        return check_value(spec, ParamValue::Text(text.to_string()));
    }
    let v: ron::Value = ron::from_str(text).map_err(|e| format!("cannot read `{text}`: {e}"))?;
    check_value(spec, convert_value(spec, &v)?)
}

/// Reads the version number without parsing the rest, so that a newer file is refused
/// with a clear message rather than with the first field this program does not know.
fn sniff_version(src: &str) -> Option<(u32, usize)> {
    src.match_indices("version").find_map(|(at, _)| {
        let rest = src[at + 7..].trim_start().strip_prefix(':')?.trim_start();
        let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        digits.parse().ok().map(|v| (v, at))
    })
}

/// Loads and validates a graph from RON text; `file` names it in errors.
pub fn load_str(src: &str, file: &str) -> Result<Graph, GraphError> {
    load(src, file, true)
}

/// Loads a graph the editor may still be working on: every check of [`load_str`] except
/// that required inputs may be unwired (the editor shows those on the node).
pub fn load_draft_str(src: &str, file: &str) -> Result<Graph, GraphError> {
    load(src, file, false)
}

fn load(src: &str, file: &str, complete: bool) -> Result<Graph, GraphError> {
    if let Some((v, at)) = sniff_version(src)
        && v > FORMAT_VERSION
    {
        return Err(GraphError::new(
            ErrorKind::Version,
            file,
            format!(
                "graph format version {v} is newer than this gasfx reads (up to {FORMAT_VERSION})"
            ),
        )
        .at(Some(line_col(src, at)))
        .hint(format!(
            "open it with a newer gasfx, or save it from that version in format {FORMAT_VERSION}"
        )));
    }
    let mut fg: FileGraph = ron::from_str(src).map_err(|e| {
        GraphError::new(ErrorKind::Syntax, file, e.code.to_string())
            .at(Some((e.span.start.line, e.span.start.col)))
            .hint("check the RON syntax near this position (brackets, commas, quotes); see docs/format.md")
    })?;
    if fg.version == 0 {
        return Err(GraphError::new(
            ErrorKind::Version,
            file,
            "graph format version 0 does not exist",
        )
        .hint(format!("use `version: {FORMAT_VERSION}`")));
    }
    migrate(&mut fg);
    let mut nodes = Vec::new();
    for n in &fg.nodes {
        let spec = find_spec(&n.kind).ok_or_else(|| {
            let known: Vec<&str> = super::spec::catalogue().iter().map(|s| s.kind).collect();
            GraphError::new(
                ErrorKind::UnknownKind,
                file,
                format!("unknown node kind `{}`", n.kind),
            )
            .node(&n.id)
            .at(locate(src, &n.id, None))
            .hint(format!("use one of: {}", known.join(", ")))
        })?;
        for name in n.params.keys() {
            if spec.param(name).is_none() {
                let known: Vec<&str> = spec.params.iter().map(|p| p.name).collect();
                return Err(GraphError::new(
                    ErrorKind::UnknownParam,
                    file,
                    format!("`{}` has no parameter `{name}`", n.kind),
                )
                .node(&n.id)
                .param(name)
                .at(locate(src, &n.id, Some(name)))
                .hint(if known.is_empty() {
                    "this node takes no parameters; remove it".to_string()
                } else {
                    format!("parameters of `{}`: {}", n.kind, known.join(", "))
                }));
            }
        }
        let mut params = Vec::new();
        let mut keys = Vec::new();
        for ps in &spec.params {
            let raw = n.params.get(ps.name).ok_or_else(|| {
                GraphError::new(
                    ErrorKind::MissingParam,
                    file,
                    format!("parameter `{}` is missing", ps.name),
                )
                .node(&n.id)
                .param(ps.name)
                .at(locate(src, &n.id, None))
                .hint(format!(
                    "add `\"{}\": {}` ({}; {})",
                    ps.name,
                    ps.default.display(),
                    ps.unit,
                    ps.description
                ))
            })?;
            let bad = |m: String| {
                GraphError::new(ErrorKind::BadValue, file, m)
                    .node(&n.id)
                    .param(ps.name)
                    .at(locate(src, &n.id, Some(ps.name)))
                    .hint(format!("{}: {}", ps.description, kind_hint(ps)))
            };
            let value = if is_curve(raw) {
                let curve = Curve::parse(ps, raw, |v| {
                    convert_value(ps, v).and_then(|v| check_value(ps, v))
                })
                .map_err(bad)?;
                let first = curve.keys[0].value.clone();
                keys.push((ps.name.to_string(), curve));
                first
            } else {
                convert_value(ps, raw)
                    .and_then(|v| check_value(ps, v))
                    .map_err(bad)?
            };
            params.push((ps.name.to_string(), value));
        }
        nodes.push(Node {
            id: n.id.clone(),
            kind: n.kind.clone(),
            params,
            bypass: n.bypass,
            keys,
        });
    }
    let mut links = Vec::new();
    for l in &fg.links {
        let parse = |s: &str| {
            PortRef::parse(s).ok_or_else(|| {
                GraphError::new(
                    ErrorKind::BadLink,
                    file,
                    format!("`{s}` is not a port reference"),
                )
                .at(locate_text(src, s))
                .hint("write links as \"node.port\"")
            })
        };
        links.push(Link {
            from: parse(&l.from)?,
            to: parse(&l.to)?,
        });
    }
    if fg.frames.0 < 1 || fg.frames.1 < fg.frames.0 {
        return Err(GraphError::new(
            ErrorKind::BadValue,
            file,
            format!(
                "frames ({}, {}) is not a range of frames",
                fg.frames.0, fg.frames.1
            ),
        )
        .at(locate_text(src, "frames").or(src.find("frames").map(|p| line_col(src, p))))
        .hint("write `frames: (first, last)` with 1 <= first <= last"));
    }
    // the editor draws nodes at these positions: a NaN or an infinity there crashed the
    // node editor's wire drawing (egui-snarl), so it is refused like a bad parameter
    if let Some((id, pos)) = fg
        .layout
        .iter()
        .find(|(_, (x, y))| !x.is_finite() || !y.is_finite())
    {
        return Err(GraphError::new(
            ErrorKind::BadValue,
            file,
            format!(
                "layout position of `{id}` is not finite: ({}, {})",
                pos.0, pos.1
            ),
        )
        .at(layout_key(src).and_then(|at| {
            let q = src[at..].find(&format!("\"{id}\""))?;
            Some(line_col(src, at + q))
        }))
        .node(id)
        .hint("give finite editor coordinates, e.g. (0.0, 0.0), or drop the entry"));
    }
    let g = Graph {
        version: fg.version,
        name: fg.name,
        description: fg.description,
        frames: fg.frames,
        nodes,
        links,
        layout: fg.layout,
        comments: fg.comments,
    };
    validate(&g, file, src, complete)?;
    Ok(g)
}

fn kind_hint(ps: &ParamSpec) -> String {
    let unit = if ps.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", ps.unit)
    };
    match &ps.kind {
        ParamKind::Float { min, max } => format!("a number in [{min}, {max}]{unit}"),
        ParamKind::Int { min, max } => format!("an integer in [{min}, {max}]{unit}"),
        ParamKind::Bool => "true or false".into(),
        ParamKind::Vec3 { min, max } => format!("(x, y, z) with each in [{min}, {max}]{unit}"),
        ParamKind::Int3 { min, max } => format!("three integers (x, y, z) in [{min}, {max}]{unit}"),
        ParamKind::Choice(o) => format!("one of {}", o.join(", ")),
        ParamKind::Text => "a quoted string".into(),
    }
}

/// Loads a graph file.
pub fn load_file(path: &std::path::Path) -> Result<Graph, GraphError> {
    let file = path.display().to_string();
    load(&read(path)?, &file, true)
}

/// Loads a graph file that may be a draft (see [`load_draft_str`]).
pub fn load_draft_file(path: &std::path::Path) -> Result<Graph, GraphError> {
    let file = path.display().to_string();
    load(&read(path)?, &file, false)
}

fn read(path: &std::path::Path) -> Result<String, GraphError> {
    std::fs::read_to_string(path).map_err(|e| {
        GraphError::new(
            ErrorKind::Io,
            &path.display().to_string(),
            format!("cannot read the graph: {e}"),
        )
        .hint("check the path")
    })
}

/// Document checks; `complete` adds the check that every required input is wired (a
/// draft saved from the editor may be unfinished).
fn validate(g: &Graph, file: &str, src: &str, complete: bool) -> Result<(), GraphError> {
    let mut seen = std::collections::HashSet::new();
    for n in &g.nodes {
        if n.id.is_empty() || !n.id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(GraphError::new(
                ErrorKind::BadNodeId,
                file,
                format!("node id `{}` must be letters, digits and _", n.id),
            )
            .node(&n.id)
            .at(locate(src, &n.id, None))
            .hint("rename the node, e.g. `emitter2`"));
        }
        if !seen.insert(n.id.as_str()) {
            return Err(GraphError::new(
                ErrorKind::DuplicateNode,
                file,
                format!("node id `{}` is used twice", n.id),
            )
            .node(&n.id)
            .at(locate(src, &n.id, None))
            .hint("give each node its own id"));
        }
        if find_spec(&n.kind).is_none() {
            return Err(GraphError::new(
                ErrorKind::UnknownKind,
                file,
                format!("unknown node kind `{}`", n.kind),
            )
            .node(&n.id));
        }
    }
    for c in &g.comments {
        if let Some(missing) = c.nodes.iter().find(|id| g.node(id).is_none()) {
            return Err(GraphError::new(
                ErrorKind::BadLink,
                file,
                format!(
                    "comment `{}` frames node `{missing}`, which does not exist",
                    c.title
                ),
            )
            .at(locate_text(src, &c.title))
            .hint("remove the id from the comment's `nodes`, or add the node"));
        }
    }
    for l in &g.links {
        let at =
            locate_text(src, &l.to.to_string()).or_else(|| locate_text(src, &l.from.to_string()));
        let bad = |m: String, node: &str| {
            GraphError::new(ErrorKind::BadLink, file, m)
                .node(node)
                .at(at)
        };
        let from = g.node(&l.from.node).ok_or_else(|| {
            bad(
                format!("link from unknown node `{}`", l.from.node),
                &l.from.node,
            )
            .hint("check the node id in the link")
        })?;
        let to = g.node(&l.to.node).ok_or_else(|| {
            bad(format!("link to unknown node `{}`", l.to.node), &l.to.node)
                .hint("check the node id in the link")
        })?;
        let out = from.spec().output(&l.from.port).ok_or_else(|| {
            let names: Vec<&str> = from.spec().outputs.iter().map(|p| p.name).collect();
            bad(
                format!("`{}` has no output `{}`", from.kind, l.from.port),
                &from.id,
            )
            .hint(format!(
                "outputs of `{}`: {}",
                from.kind,
                if names.is_empty() {
                    "none".into()
                } else {
                    names.join(", ")
                }
            ))
        })?;
        let inp = to.spec().input(&l.to.port).ok_or_else(|| {
            let names: Vec<&str> = to.spec().inputs.iter().map(|p| p.name).collect();
            bad(
                format!("`{}` has no input `{}`", to.kind, l.to.port),
                &to.id,
            )
            .hint(format!(
                "inputs of `{}`: {}",
                to.kind,
                if names.is_empty() {
                    "none".into()
                } else {
                    names.join(", ")
                }
            ))
        })?;
        if out.ty != inp.ty {
            return Err(GraphError::new(
                ErrorKind::PortTypeMismatch,
                file,
                format!(
                    "cannot link {} ({}) to {} ({})",
                    l.from,
                    out.ty.name(),
                    l.to,
                    inp.ty.name()
                ),
            )
            .node(&to.id)
            .at(at)
            .hint(format!("connect a {} output to `{}`", inp.ty.name(), l.to)));
        }
        if !inp.multi && g.inputs(&to.id, &l.to.port).count() > 1 {
            return Err(GraphError::new(
                ErrorKind::TooManyLinks,
                file,
                format!(
                    "input {} takes one wire, it has {}",
                    l.to,
                    g.inputs(&to.id, &l.to.port).count()
                ),
            )
            .node(&to.id)
            .at(at)
            .hint("remove the extra links (or join shapes with a `union` node)"));
        }
    }
    for n in g.nodes.iter().filter(|_| complete) {
        for p in &n.spec().inputs {
            if p.required && g.inputs(&n.id, p.name).next().is_none() {
                return Err(GraphError::new(
                    ErrorKind::UnconnectedInput,
                    file,
                    format!(
                        "required input `{}` ({}) is not connected",
                        p.name,
                        p.ty.name()
                    ),
                )
                .node(&n.id)
                .at(locate(src, &n.id, None))
                .hint(format!(
                    "link a {} output to `{}.{}`",
                    p.ty.name(),
                    n.id,
                    p.name
                )));
            }
        }
    }
    if let Some(cycle) = find_cycle(g) {
        return Err(GraphError::new(
            ErrorKind::Cycle,
            file,
            format!("the links form a cycle: {}", cycle.join(" -> ")),
        )
        .node(&cycle[0])
        .at(locate(src, &cycle[0], None))
        .hint(
            "remove one of the links in the cycle; state carries over between frames by itself",
        ));
    }
    Ok(())
}

/// Node ids along a cycle (first repeated at the end), if any.
fn find_cycle(g: &Graph) -> Option<Vec<String>> {
    let idx: BTreeMap<&str, usize> = g
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| (n.id.as_str(), i))
        .collect();
    let mut adj = vec![Vec::new(); g.nodes.len()];
    for l in &g.links {
        if let (Some(&a), Some(&b)) = (idx.get(l.from.node.as_str()), idx.get(l.to.node.as_str())) {
            adj[a].push(b);
        }
    }
    // iterative DFS with colours: 0 new, 1 on stack, 2 done
    let mut colour = vec![0u8; g.nodes.len()];
    for s in 0..g.nodes.len() {
        if colour[s] != 0 {
            continue;
        }
        let mut stack = vec![(s, 0usize)];
        colour[s] = 1;
        while let Some((v, e)) = stack.last_mut() {
            if *e < adj[*v].len() {
                let w = adj[*v][*e];
                *e += 1;
                if colour[w] == 1 {
                    let mut path: Vec<String> =
                        stack.iter().map(|(n, _)| g.nodes[*n].id.clone()).collect();
                    let start = path.iter().position(|id| *id == g.nodes[w].id).unwrap_or(0);
                    path.drain(..start);
                    path.push(g.nodes[w].id.clone());
                    return Some(path);
                }
                if colour[w] == 0 {
                    colour[w] = 1;
                    stack.push((w, 0));
                }
            } else {
                colour[*v] = 2;
                stack.pop();
            }
        }
    }
    None
}

/// Node ids in an order where every node comes after the nodes feeding it.
pub fn topological_order(g: &Graph) -> Vec<String> {
    let mut done: Vec<String> = Vec::new();
    let mut remaining: Vec<&Node> = g.nodes.iter().collect();
    while !remaining.is_empty() {
        let before = remaining.len();
        remaining.retain(|n| {
            let ready = g
                .links
                .iter()
                .filter(|l| l.to.node == n.id)
                .all(|l| done.contains(&l.from.node));
            if ready {
                done.push(n.id.clone());
            }
            !ready
        });
        if remaining.len() == before {
            break; // a cycle; validation reports it
        }
    }
    done
}
