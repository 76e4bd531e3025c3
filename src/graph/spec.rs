//! One specification per node kind: ports with types, parameters with unit, default,
//! range, description and whether they change live. It drives loading, validation,
//! defaults, the compiler and the generated node reference (`gasfx nodes --markdown`).

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// What flows along a wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PortType {
    /// SPH particles (fast gas).
    Particles,
    /// The MAC grid state (velocity, pressure, smoke, temperature, solids).
    Grid,
    /// A scalar volume (the merged output density).
    Density,
    /// A rendered frame.
    Image,
    /// A camera for a render node.
    Camera,
    /// Solid shapes (also the region of a source).
    Obstacles,
    /// Grid sources: smoke / temperature / velocity injection, artificial divergence, or a
    /// force field (wind, turbulence).
    Sources,
}

impl PortType {
    pub fn name(self) -> &'static str {
        match self {
            PortType::Particles => "Particles",
            PortType::Grid => "Grid",
            PortType::Density => "Density",
            PortType::Image => "Image",
            PortType::Camera => "Camera",
            PortType::Obstacles => "Obstacles",
            PortType::Sources => "Sources",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct PortSpec {
    pub name: &'static str,
    pub ty: PortType,
    /// An input that must be connected.
    pub required: bool,
    /// An input that accepts several wires.
    pub multi: bool,
    pub description: &'static str,
}

/// The type and range of a parameter.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamKind {
    Float {
        min: f64,
        max: f64,
    },
    Int {
        min: i64,
        max: i64,
    },
    Bool,
    /// Three floats, each in [min, max].
    Vec3 {
        min: f64,
        max: f64,
    },
    /// Three integers, each in [min, max].
    Int3 {
        min: i64,
        max: i64,
    },
    Choice(&'static [&'static str]),
    Text,
}

/// A parameter value as stored in a graph file.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    Float(f64),
    Int(i64),
    Bool(bool),
    Vec3([f64; 3]),
    Int3([i64; 3]),
    /// Choices and free text.
    Text(String),
}

impl ParamValue {
    pub fn display(&self) -> String {
        match self {
            ParamValue::Float(v) => format!("{v}"),
            ParamValue::Int(v) => format!("{v}"),
            ParamValue::Bool(v) => format!("{v}"),
            ParamValue::Vec3(v) => format!("({}, {}, {})", v[0], v[1], v[2]),
            ParamValue::Int3(v) => format!("({}, {}, {})", v[0], v[1], v[2]),
            ParamValue::Text(s) => format!("\"{s}\""),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    pub name: &'static str,
    pub kind: ParamKind,
    pub default: ParamValue,
    /// SI unit or "" for dimensionless.
    pub unit: &'static str,
    pub description: &'static str,
    /// Changes take effect at the next frame of a running simulation; otherwise the
    /// simulation is reset.
    pub live: bool,
    /// A motion parameter: changing its constant resets, but it may be keyed, and the
    /// solver evaluates the curve in continuous time (`sim::motion::Track`).
    pub track: bool,
}

/// When a parameter's change takes effect (the parameter constructors' argument).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Update {
    Live,
    Reset,
    Track,
}

#[derive(Debug, Clone, PartialEq)]
pub struct NodeSpec {
    pub kind: &'static str,
    pub category: &'static str,
    pub description: &'static str,
    pub inputs: Vec<PortSpec>,
    pub outputs: Vec<PortSpec>,
    pub params: Vec<ParamSpec>,
}

impl NodeSpec {
    pub fn param(&self, name: &str) -> Option<&ParamSpec> {
        self.params.iter().find(|p| p.name == name)
    }
    pub fn input(&self, name: &str) -> Option<&PortSpec> {
        self.inputs.iter().find(|p| p.name == name)
    }
    pub fn output(&self, name: &str) -> Option<&PortSpec> {
        self.outputs.iter().find(|p| p.name == name)
    }
}

/// Every node kind's specification (each kind's module in `crate::nodes` holds its own).
pub fn catalogue() -> &'static [NodeSpec] {
    crate::nodes::catalogue()
}

pub fn find_spec(kind: &str) -> Option<&'static NodeSpec> {
    catalogue().iter().find(|s| s.kind == kind)
}

fn kind_text(k: &ParamKind) -> String {
    match k {
        ParamKind::Float { min, max } => format!("float in [{min}, {max}]"),
        ParamKind::Int { min, max } => format!("integer in [{min}, {max}]"),
        ParamKind::Bool => "bool".into(),
        ParamKind::Vec3 { min, max } => format!("(x, y, z), each in [{min}, {max}]"),
        ParamKind::Int3 { min, max } => format!("(x, y, z) integers, each in [{min}, {max}]"),
        ParamKind::Choice(opts) => format!(
            "one of {}",
            opts.iter()
                .map(|o| format!("\"{o}\""))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        ParamKind::Text => "text".into(),
    }
}

/// The node reference, generated from the catalogue (committed as docs/nodes.md).
pub fn markdown() -> String {
    let mut s = String::from(
        "# gasfx node reference\n\nGenerated by `gasfx nodes --markdown`; do not edit by hand.\n\n",
    );
    for n in catalogue() {
        let _ = writeln!(s, "## `{}` ({})\n\n{}\n", n.kind, n.category, n.description);
        for (title, ports) in [("Inputs", &n.inputs), ("Outputs", &n.outputs)] {
            if ports.is_empty() {
                continue;
            }
            let _ = writeln!(s, "{title}:\n");
            for p in ports {
                let mut flags = Vec::new();
                if p.required {
                    flags.push("required");
                }
                if p.multi {
                    flags.push("several wires");
                }
                let flags = if flags.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", flags.join(", "))
                };
                let _ = writeln!(
                    s,
                    "- `{}`: {}{} — {}",
                    p.name,
                    p.ty.name(),
                    flags,
                    p.description
                );
            }
            s.push('\n');
        }
        if !n.params.is_empty() {
            s.push_str("| parameter | type | default | unit | live | description |\n|---|---|---|---|---|---|\n");
            for p in &n.params {
                let _ = writeln!(
                    s,
                    "| `{}` | {} | `{}` | {} | {} | {} |",
                    p.name,
                    kind_text(&p.kind),
                    p.default.display(),
                    p.unit,
                    if p.live {
                        "yes"
                    } else if p.track {
                        "reset; keys run in time"
                    } else {
                        "reset"
                    },
                    p.description
                );
            }
            s.push('\n');
        }
    }
    s
}

/// Short text for the CLI listing.
pub fn listing() -> String {
    let mut s = String::new();
    for n in catalogue() {
        let _ = writeln!(s, "{:<18} {:<9} {}", n.kind, n.category, n.description);
    }
    s
}
