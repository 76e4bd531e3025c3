//! Parameter specification constructors for [`super::params!`] (the name comes from the
//! field) and port constructors for the node modules.

use super::Choice;
use crate::graph::spec::PortSpec;
use crate::graph::spec::Update;
use crate::graph::{ParamKind, ParamSpec, ParamValue, PortType};

/// Bound of positions and velocities that have no natural range.
pub const BIG: f64 = 1e6;

fn spec(
    name: &'static str,
    kind: ParamKind,
    default: ParamValue,
    unit: &'static str,
    live: Update,
    description: &'static str,
) -> ParamSpec {
    ParamSpec {
        name,
        kind,
        default,
        unit,
        description,
        live: live == Update::Live,
        track: live == Update::Track,
    }
}

/// A float in [min, max].
pub fn f(
    name: &'static str,
    default: f64,
    min: f64,
    max: f64,
    unit: &'static str,
    live: Update,
    description: &'static str,
) -> ParamSpec {
    let kind = ParamKind::Float { min, max };
    spec(
        name,
        kind,
        ParamValue::Float(default),
        unit,
        live,
        description,
    )
}

/// An integer in [min, max].
pub fn i(
    name: &'static str,
    default: i64,
    min: i64,
    max: i64,
    unit: &'static str,
    live: Update,
    description: &'static str,
) -> ParamSpec {
    let kind = ParamKind::Int { min, max };
    spec(
        name,
        kind,
        ParamValue::Int(default),
        unit,
        live,
        description,
    )
}

/// Three floats, each in [min, max].
pub fn v3(
    name: &'static str,
    default: [f64; 3],
    min: f64,
    max: f64,
    unit: &'static str,
    live: Update,
    description: &'static str,
) -> ParamSpec {
    let kind = ParamKind::Vec3 { min, max };
    spec(
        name,
        kind,
        ParamValue::Vec3(default),
        unit,
        live,
        description,
    )
}

/// Three integers, each in [min, max].
pub fn int3(
    name: &'static str,
    default: [i64; 3],
    min: i64,
    max: i64,
    unit: &'static str,
    live: Update,
    description: &'static str,
) -> ParamSpec {
    let kind = ParamKind::Int3 { min, max };
    spec(
        name,
        kind,
        ParamValue::Int3(default),
        unit,
        live,
        description,
    )
}

pub fn b(name: &'static str, default: bool, live: Update, description: &'static str) -> ParamSpec {
    spec(
        name,
        ParamKind::Bool,
        ParamValue::Bool(default),
        "",
        live,
        description,
    )
}

/// One of the options of the enum `C`.
pub fn choice<C: Choice>(
    name: &'static str,
    default: C,
    live: Update,
    description: &'static str,
) -> ParamSpec {
    spec(
        name,
        ParamKind::Choice(C::OPTIONS),
        ParamValue::Text(default.name().into()),
        "",
        live,
        description,
    )
}

/// Free text (names of files); never live.
pub fn text(name: &'static str, default: &'static str, description: &'static str) -> ParamSpec {
    spec(
        name,
        ParamKind::Text,
        ParamValue::Text(default.into()),
        "",
        Update::Reset,
        description,
    )
}

pub fn input(
    name: &'static str,
    ty: PortType,
    required: bool,
    multi: bool,
    description: &'static str,
) -> PortSpec {
    PortSpec {
        name,
        ty,
        required,
        multi,
        description,
    }
}

pub fn output(name: &'static str, ty: PortType, description: &'static str) -> PortSpec {
    PortSpec {
        name,
        ty,
        required: false,
        multi: false,
        description,
    }
}

/// The ports of a grid source: its region (a shape) in, the source out.
pub fn source_ports() -> (Vec<PortSpec>, Vec<PortSpec>) {
    (
        vec![input(
            "shape",
            PortType::Obstacles,
            true,
            false,
            "region of the source",
        )],
        vec![output("sources", PortType::Sources, "the source")],
    )
}

/// The ports of a stage of the particle chain: particles in, particles out.
pub fn chain_ports(
    input_description: &'static str,
    output_description: &'static str,
) -> (Vec<PortSpec>, Vec<PortSpec>) {
    (
        vec![input(
            "particles",
            PortType::Particles,
            true,
            false,
            input_description,
        )],
        vec![output("particles", PortType::Particles, output_description)],
    )
}

/// The output of every shape node.
pub fn shape_output() -> Vec<PortSpec> {
    vec![output(
        "shape",
        PortType::Obstacles,
        "the shape, for obstacles or source regions",
    )]
}
