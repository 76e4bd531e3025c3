//! The RON file: reading (strict, with file:line:column errors that say how to fix them)
//! and writing the exact format it reads.

use super::document::{Comment, Graph, Link, Node, PortRef};
use super::error::{ErrorKind, GraphError};
use super::keys::{Curve, is_curve};
use super::migrate::{FORMAT_VERSION, migrate, to_ron};
use super::spec::{ParamKind, ParamSpec, ParamValue, find_spec};
use super::validate::validate;
use super::values::{check_value, convert_value};
use serde::ser::{SerializeMap, SerializeTuple};
use serde::{Deserialize, Serialize, Serializer};
use std::collections::BTreeMap;

#[derive(Serialize)]
pub(super) struct FileGraphOut<'a> {
    pub(super) version: u32,
    pub(super) name: &'a str,
    pub(super) description: &'a str,
    pub(super) frames: (i64, i64),
    pub(super) nodes: Vec<FileNodeOut<'a>>,
    pub(super) links: Vec<FileLink>,
    pub(super) layout: &'a BTreeMap<String, (f32, f32)>,
    #[serde(skip_serializing_if = "<[Comment]>::is_empty")]
    pub(super) comments: &'a [Comment],
}

#[derive(Serialize)]
pub(super) struct FileNodeOut<'a> {
    pub(super) id: &'a str,
    pub(super) kind: &'a str,
    pub(super) params: ParamsOut<'a>,
    #[serde(skip_serializing_if = "is_false")]
    pub(super) bypass: bool,
}

pub(super) fn is_false(b: &bool) -> bool {
    !*b
}

pub(super) struct ParamsOut<'a>(
    pub(super) &'a [(String, ParamValue)],
    pub(super) &'a [(String, Curve)],
);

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

pub(super) struct ValueOut<'a>(&'a ParamValue);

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
pub(super) struct FileGraph {
    pub(super) version: u32,
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: String,
    #[serde(default = "super::document::default_frames")]
    pub(super) frames: (i64, i64),
    pub(super) nodes: Vec<FileNode>,
    #[serde(default)]
    pub(super) links: Vec<FileLink>,
    #[serde(default)]
    pub(super) layout: BTreeMap<String, (f32, f32)>,
    #[serde(default)]
    pub(super) comments: Vec<Comment>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FileNode {
    pub(super) id: String,
    pub(super) kind: String,
    #[serde(default)]
    pub(super) params: BTreeMap<String, ron::Value>,
    #[serde(default)]
    pub(super) bypass: bool,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FileLink {
    pub(super) from: String,
    pub(super) to: String,
}

/// 1-based line and column of byte offset `off` in `src`.
pub(super) fn line_col(src: &str, off: usize) -> (usize, usize) {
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
pub(super) fn layout_key(src: &str) -> Option<usize> {
    src.match_indices("layout")
        .find(|&(at, _)| {
            let line_start = src[..at].rfind('\n').map_or(0, |p| p + 1);
            src[line_start..at].trim().is_empty() && src[at + 6..].trim_start().starts_with(':')
        })
        .map(|(at, _)| at)
}

pub(super) fn locate_text(src: &str, text: &str) -> Option<(usize, usize)> {
    src.find(&format!("\"{text}\"")).map(|p| line_col(src, p))
}

/// Reads the version number without parsing the rest, so that a newer file is refused
/// with a clear message rather than with the first field this program does not know.
pub(super) fn sniff_version(src: &str) -> Option<(u32, usize)> {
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

pub(super) fn load(src: &str, file: &str, complete: bool) -> Result<Graph, GraphError> {
    let fg = parse(src, file)?;
    let nodes = fg
        .nodes
        .iter()
        .map(|n| read_node(n, src, file))
        .collect::<Result<Vec<_>, _>>()?;
    let links = read_links(&fg.links, src, file)?;
    check_frames_and_layout(&fg, src, file)?;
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

/// The file's RON, of a version this program reads, migrated to the current one.
fn parse(src: &str, file: &str) -> Result<FileGraph, GraphError> {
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
    Ok(fg)
}

/// A node of the file with every parameter of its kind, each value (or keyed curve)
/// checked against its specification.
fn read_node(n: &FileNode, src: &str, file: &str) -> Result<Node, GraphError> {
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
    Ok(Node {
        id: n.id.clone(),
        kind: n.kind.clone(),
        params,
        bypass: n.bypass,
        keys,
    })
}

/// The file's links as port references.
fn read_links(file_links: &[FileLink], src: &str, file: &str) -> Result<Vec<Link>, GraphError> {
    let mut links = Vec::new();
    for l in file_links {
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
    Ok(links)
}

/// The frame range is one, and every editor position is finite.
fn check_frames_and_layout(fg: &FileGraph, src: &str, file: &str) -> Result<(), GraphError> {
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
    Ok(())
}

pub(super) fn kind_hint(ps: &ParamSpec) -> String {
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

pub(super) fn read(path: &std::path::Path) -> Result<String, GraphError> {
    std::fs::read_to_string(path).map_err(|e| {
        GraphError::new(
            ErrorKind::Io,
            &path.display().to_string(),
            format!("cannot read the graph: {e}"),
        )
        .hint("check the path")
    })
}
