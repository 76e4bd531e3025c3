//! One specification per node kind: ports with types, parameters with unit, default,
//! range, description and whether they change live. It drives loading, validation,
//! defaults, the compiler and the generated node reference (`gasfx nodes --markdown`).

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::sync::LazyLock;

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
    /// Solid shapes (also the region of a source).
    Obstacles,
    /// Grid sources: smoke / temperature / velocity injection or artificial divergence.
    Sources,
}

impl PortType {
    pub fn name(self) -> &'static str {
        match self {
            PortType::Particles => "Particles",
            PortType::Grid => "Grid",
            PortType::Density => "Density",
            PortType::Image => "Image",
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

fn f(
    name: &'static str,
    default: f64,
    min: f64,
    max: f64,
    unit: &'static str,
    live: bool,
    description: &'static str,
) -> ParamSpec {
    ParamSpec {
        name,
        kind: ParamKind::Float { min, max },
        default: ParamValue::Float(default),
        unit,
        description,
        live,
    }
}
fn i(
    name: &'static str,
    default: i64,
    min: i64,
    max: i64,
    unit: &'static str,
    live: bool,
    description: &'static str,
) -> ParamSpec {
    ParamSpec {
        name,
        kind: ParamKind::Int { min, max },
        default: ParamValue::Int(default),
        unit,
        description,
        live,
    }
}
fn v3(
    name: &'static str,
    default: [f64; 3],
    min: f64,
    max: f64,
    unit: &'static str,
    live: bool,
    description: &'static str,
) -> ParamSpec {
    ParamSpec {
        name,
        kind: ParamKind::Vec3 { min, max },
        default: ParamValue::Vec3(default),
        unit,
        description,
        live,
    }
}
fn b(name: &'static str, default: bool, live: bool, description: &'static str) -> ParamSpec {
    ParamSpec {
        name,
        kind: ParamKind::Bool,
        default: ParamValue::Bool(default),
        unit: "",
        description,
        live,
    }
}
fn choice(
    name: &'static str,
    default: &'static str,
    options: &'static [&'static str],
    live: bool,
    description: &'static str,
) -> ParamSpec {
    ParamSpec {
        name,
        kind: ParamKind::Choice(options),
        default: ParamValue::Text(default.into()),
        unit: "",
        description,
        live,
    }
}
fn text(name: &'static str, default: &'static str, description: &'static str) -> ParamSpec {
    ParamSpec {
        name,
        kind: ParamKind::Text,
        default: ParamValue::Text(default.into()),
        unit: "",
        description,
        live: false,
    }
}
fn input(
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
fn output(name: &'static str, ty: PortType, description: &'static str) -> PortSpec {
    PortSpec {
        name,
        ty,
        required: false,
        multi: false,
        description,
    }
}

const BOUNDARY: &[&str] = &["open", "closed"];
const BIG: f64 = 1e6;

fn build() -> Vec<NodeSpec> {
    use PortType::*;
    let shape_out = || {
        vec![output(
            "shape",
            Obstacles,
            "the shape, for obstacles or source regions",
        )]
    };
    vec![
        NodeSpec {
            kind: "emitter",
            category: "particles",
            description: "Emits SPH particles every particle substep and/or in one burst, from a moving shape.",
            inputs: vec![],
            outputs: vec![output("particles", Particles, "newly emitted particles")],
            params: vec![
                choice(
                    "shape",
                    "disc",
                    &["point", "disc", "sphere", "box"],
                    false,
                    "where particles are born around the position",
                ),
                f(
                    "radius",
                    0.01,
                    0.0,
                    10.0,
                    "m",
                    true,
                    "radius of the disc or sphere shape",
                ),
                v3(
                    "half_extent",
                    [0.01, 0.01, 0.01],
                    0.0,
                    10.0,
                    "m",
                    true,
                    "half size of the box shape",
                ),
                v3(
                    "position",
                    [0.5, 0.1, 0.5],
                    -BIG,
                    BIG,
                    "m",
                    false,
                    "position at time 0",
                ),
                v3(
                    "velocity",
                    [0.0, 0.0, 0.0],
                    -BIG,
                    BIG,
                    "m/s",
                    false,
                    "emitter velocity (a moving source such as a rising rocket)",
                ),
                v3(
                    "acceleration",
                    [0.0, 0.0, 0.0],
                    -BIG,
                    BIG,
                    "m/s²",
                    false,
                    "emitter acceleration",
                ),
                v3(
                    "direction",
                    [0.0, 1.0, 0.0],
                    -1.0,
                    1.0,
                    "",
                    true,
                    "emission direction (normalised)",
                ),
                f(
                    "speed",
                    3.5,
                    0.0,
                    1000.0,
                    "m/s",
                    false,
                    "initial particle speed relative to the emitter; sets the substep count",
                ),
                f(
                    "spread",
                    5.0,
                    0.0,
                    180.0,
                    "deg",
                    true,
                    "half-angle of the emission cone",
                ),
                i(
                    "rate",
                    40,
                    0,
                    100_000,
                    "1/substep",
                    true,
                    "particles emitted per particle substep",
                ),
                i(
                    "burst",
                    0,
                    0,
                    10_000_000,
                    "",
                    false,
                    "particles emitted once at the start frame",
                ),
                f(
                    "temperature",
                    10.0,
                    -1e4,
                    1e5,
                    "K",
                    true,
                    "particle temperature above ambient",
                ),
                i(
                    "start_frame",
                    1,
                    1,
                    1_000_000,
                    "frame",
                    false,
                    "first frame of emission (frame 1 is the first step)",
                ),
                i(
                    "end_frame",
                    -1,
                    -1,
                    1_000_000,
                    "frame",
                    false,
                    "last frame of emission (-1 = forever)",
                ),
                i(
                    "seed",
                    1,
                    0,
                    i64::MAX,
                    "",
                    false,
                    "random seed of the emission pattern",
                ),
            ],
        },
        NodeSpec {
            kind: "sph",
            category: "particles",
            description: "Variable-radius SPH for the fast gas (paper §3.1, eqs 3–7).",
            inputs: vec![
                input(
                    "particles",
                    Particles,
                    true,
                    true,
                    "emitters feeding the particle system",
                ),
                input(
                    "obstacles",
                    Obstacles,
                    false,
                    false,
                    "solids the particles bounce off",
                ),
            ],
            outputs: vec![output("particles", Particles, "the simulated particles")],
            params: vec![
                f(
                    "r0",
                    0.015,
                    1e-5,
                    10.0,
                    "m",
                    false,
                    "initial kernel radius r_0 (Table 2)",
                ),
                f("kr", 1.0, 0.1, 10.0, "", false, "radius scale k_r of eq 6"),
                f(
                    "max_radius_factor",
                    2.0,
                    1.0,
                    10.0,
                    "",
                    false,
                    "cap on the radius as a multiple of r_0",
                ),
                f(
                    "kp",
                    1.0,
                    0.0,
                    1e6,
                    "",
                    true,
                    "pressure constant k_p of eq 7",
                ),
                f(
                    "rho0",
                    0.0,
                    0.0,
                    1e12,
                    "mass/m³",
                    true,
                    "reference density ρ_0 of eq 7 (0: always repulsive)",
                ),
                f(
                    "viscosity",
                    80.0,
                    0.0,
                    1e6,
                    "",
                    true,
                    "viscosity μ of eq 5 (Table 2's ν)",
                ),
                f(
                    "mass",
                    1.0,
                    1e-9,
                    1e9,
                    "mass unit",
                    false,
                    "particle mass m (the paper's unit)",
                ),
                f(
                    "substep_cells",
                    5.0,
                    0.1,
                    100.0,
                    "cells",
                    false,
                    "substeps are chosen so the fastest emitted particle moves at most this many cells per substep",
                ),
                i(
                    "min_substeps",
                    3,
                    1,
                    100,
                    "",
                    false,
                    "fewest particle substeps per grid step (paper: 3)",
                ),
                i(
                    "max_substeps",
                    10,
                    1,
                    100,
                    "",
                    false,
                    "most particle substeps per grid step (paper: 10)",
                ),
            ],
        },
        NodeSpec {
            kind: "drag",
            category: "coupling",
            description: "Drag between particles and grid (eq 8); the reaction goes to the grid cell holding the particle.",
            inputs: vec![input(
                "particles",
                Particles,
                true,
                false,
                "particles to couple",
            )],
            outputs: vec![output("particles", Particles, "the coupled particles")],
            params: vec![f(
                "kd",
                3.2,
                0.0,
                1e4,
                "1/m",
                true,
                "drag coefficient k_d (Table 2)",
            )],
        },
        NodeSpec {
            kind: "converter",
            category: "coupling",
            description: "Converts slow particles into grid velocity, smoke, temperature and effective pressure (eqs 11–15).",
            inputs: vec![input(
                "particles",
                Particles,
                true,
                false,
                "particles to convert",
            )],
            outputs: vec![output("particles", Particles, "the particles still fast")],
            params: vec![
                f(
                    "threshold",
                    5.0,
                    0.0,
                    1e3,
                    "dx/Δt",
                    true,
                    "particles slower than threshold·dx/Δt_grid are converted",
                ),
                f(
                    "rt",
                    0.015,
                    1e-5,
                    10.0,
                    "m",
                    true,
                    "transfer radius r_t (Table 2)",
                ),
                f(
                    "alpha",
                    0.6,
                    0.0,
                    1e6,
                    "1/mass",
                    true,
                    "smoke per unit mass α (eq 14)",
                ),
                f(
                    "beta",
                    0.2,
                    0.0,
                    1e6,
                    "m²/s² per mass",
                    true,
                    "effective pressure per unit mass β (eq 13)",
                ),
                f(
                    "cell_mass",
                    1.0,
                    1e-9,
                    1e9,
                    "mass unit",
                    true,
                    "constant cell fluid mass m_g (eqs 12, 15)",
                ),
                f(
                    "min_age",
                    1.0 / 30.0,
                    0.0,
                    100.0,
                    "s",
                    true,
                    "particles younger than this are not converted",
                ),
            ],
        },
        NodeSpec {
            kind: "grid",
            category: "grid",
            description: "Incompressible MAC grid for the slow gas (§3.2): forces, MacCormack advection, diffusion, MGPCG projection.",
            inputs: vec![
                input(
                    "particles",
                    Particles,
                    false,
                    false,
                    "coupled particles (drag reaction and conversion)",
                ),
                input("obstacles", Obstacles, false, false, "solid cells"),
                input(
                    "sources",
                    Sources,
                    false,
                    true,
                    "grid sources and divergence sources",
                ),
            ],
            outputs: vec![output("grid", Grid, "the grid state after the step")],
            params: vec![
                ParamSpec {
                    name: "resolution",
                    kind: ParamKind::Int3 { min: 4, max: 1024 },
                    default: ParamValue::Int3([64, 64, 64]),
                    unit: "cells",
                    description: "cells along x, y, z",
                    live: false,
                },
                f("dx", 0.0156, 1e-5, 100.0, "m", false, "cell size (Table 2)"),
                v3(
                    "origin",
                    [0.0, 0.0, 0.0],
                    -BIG,
                    BIG,
                    "m",
                    false,
                    "world position of the domain's minimum corner",
                ),
                f(
                    "dt",
                    1.0 / 30.0,
                    1e-5,
                    1.0,
                    "s",
                    false,
                    "grid time step (the paper: one animation frame)",
                ),
                i(
                    "steps_per_frame",
                    1,
                    1,
                    64,
                    "",
                    false,
                    "grid steps per animation frame (3 with dt = 1/90 for 30 frames per second)",
                ),
                f(
                    "buoyancy_smoke",
                    0.0,
                    -1e3,
                    1e3,
                    "m/s² per density",
                    true,
                    "downward pull of smoke",
                ),
                f(
                    "buoyancy_temperature",
                    0.02,
                    -1e3,
                    1e3,
                    "m/s²/K",
                    true,
                    "upward push of temperature",
                ),
                f(
                    "vorticity",
                    0.05,
                    0.0,
                    100.0,
                    "",
                    true,
                    "vorticity confinement ε (Table 2's τ, as we read it)",
                ),
                f(
                    "temperature_diffusion",
                    0.0,
                    0.0,
                    10.0,
                    "m²/s",
                    true,
                    "k_T of eq 10",
                ),
                f(
                    "smoke_dissipation",
                    0.0,
                    0.0,
                    100.0,
                    "1/s",
                    true,
                    "exponential smoke decay",
                ),
                f(
                    "cooling",
                    0.0,
                    0.0,
                    100.0,
                    "1/s",
                    true,
                    "exponential cooling toward ambient",
                ),
                choice(
                    "advection",
                    "maccormack",
                    &["maccormack", "semi_lagrangian"],
                    true,
                    "advection scheme",
                ),
                f(
                    "pressure_tolerance",
                    1e-5,
                    1e-12,
                    1.0,
                    "",
                    true,
                    "relative residual at which the pressure solve stops",
                ),
                i(
                    "pressure_max_iterations",
                    200,
                    1,
                    100_000,
                    "",
                    true,
                    "cap on pressure iterations",
                ),
                choice("boundary_x_min", "open", BOUNDARY, false, "the −x side"),
                choice("boundary_x_max", "open", BOUNDARY, false, "the +x side"),
                choice(
                    "boundary_y_min",
                    "closed",
                    BOUNDARY,
                    false,
                    "the −y side (the ground)",
                ),
                choice("boundary_y_max", "open", BOUNDARY, false, "the +y side"),
                choice("boundary_z_min", "open", BOUNDARY, false, "the −z side"),
                choice("boundary_z_max", "open", BOUNDARY, false, "the +z side"),
            ],
        },
        NodeSpec {
            kind: "grid_source",
            category: "grid",
            description: "Injects smoke, temperature and/or velocity into the grid cells inside a shape.",
            inputs: vec![input(
                "shape",
                Obstacles,
                true,
                false,
                "region of the source",
            )],
            outputs: vec![output("sources", Sources, "the source")],
            params: vec![
                f(
                    "smoke_rate",
                    1.0,
                    0.0,
                    1e6,
                    "1/s",
                    true,
                    "smoke density added per second",
                ),
                f(
                    "temperature",
                    0.0,
                    0.0,
                    1e5,
                    "K",
                    true,
                    "temperature the cells are raised to",
                ),
                v3(
                    "velocity",
                    [0.0, 0.0, 0.0],
                    -BIG,
                    BIG,
                    "m/s",
                    true,
                    "velocity imposed inside (zero: none)",
                ),
                f(
                    "start",
                    0.0,
                    0.0,
                    1e6,
                    "s",
                    false,
                    "when the source switches on",
                ),
                f(
                    "end",
                    -1.0,
                    -1.0,
                    1e6,
                    "s",
                    false,
                    "when it switches off (-1: never)",
                ),
            ],
        },
        NodeSpec {
            kind: "divergence_source",
            category: "grid",
            description: "Artificial divergence inside a shape (Feldman et al. 2003), the paper's grid-only baseline.",
            inputs: vec![input(
                "shape",
                Obstacles,
                true,
                false,
                "region of the source",
            )],
            outputs: vec![output("sources", Sources, "the source")],
            params: vec![
                f(
                    "divergence",
                    10.0,
                    -1e6,
                    1e6,
                    "1/s",
                    true,
                    "target ∇·u inside the shape",
                ),
                f(
                    "start",
                    0.0,
                    0.0,
                    1e6,
                    "s",
                    false,
                    "when the source switches on",
                ),
                f(
                    "end",
                    0.5,
                    -1.0,
                    1e6,
                    "s",
                    false,
                    "when it switches off (-1: never)",
                ),
            ],
        },
        NodeSpec {
            kind: "box",
            category: "shapes",
            description: "An oriented box.",
            inputs: vec![],
            outputs: shape_out(),
            params: vec![
                v3("center", [0.5, 0.5, 0.5], -BIG, BIG, "m", false, "centre"),
                v3(
                    "half_extent",
                    [0.1, 0.1, 0.1],
                    0.0,
                    BIG,
                    "m",
                    false,
                    "half size along each local axis",
                ),
                v3(
                    "rotation",
                    [0.0, 0.0, 0.0],
                    -360.0,
                    360.0,
                    "deg",
                    false,
                    "Euler angles, applied X then Y then Z",
                ),
            ],
        },
        NodeSpec {
            kind: "sphere",
            category: "shapes",
            description: "A sphere.",
            inputs: vec![],
            outputs: shape_out(),
            params: vec![
                v3("center", [0.5, 0.5, 0.5], -BIG, BIG, "m", false, "centre"),
                f("radius", 0.1, 0.0, BIG, "m", false, "radius"),
            ],
        },
        NodeSpec {
            kind: "cylinder",
            category: "shapes",
            description: "A capped cylinder.",
            inputs: vec![],
            outputs: shape_out(),
            params: vec![
                v3("center", [0.5, 0.5, 0.5], -BIG, BIG, "m", false, "centre"),
                v3(
                    "axis",
                    [0.0, 1.0, 0.0],
                    -1.0,
                    1.0,
                    "",
                    false,
                    "axis direction (normalised)",
                ),
                f("radius", 0.05, 0.0, BIG, "m", false, "radius"),
                f(
                    "half_height",
                    0.1,
                    0.0,
                    BIG,
                    "m",
                    false,
                    "half length along the axis",
                ),
            ],
        },
        NodeSpec {
            kind: "union",
            category: "shapes",
            description: "The union of several shapes.",
            inputs: vec![input("shapes", Obstacles, true, true, "shapes to join")],
            outputs: shape_out(),
            params: vec![],
        },
        NodeSpec {
            kind: "subtract",
            category: "shapes",
            description: "A shape with another carved out of it (e.g. a channel in the ground).",
            inputs: vec![
                input("base", Obstacles, true, false, "the shape to carve"),
                input("cut", Obstacles, true, false, "the part removed"),
            ],
            outputs: shape_out(),
            params: vec![],
        },
        NodeSpec {
            kind: "merge",
            category: "output",
            description: "Output density: grid smoke plus the fast particles' smoke splat (§3.4 step 4).",
            inputs: vec![input("grid", Grid, true, false, "the grid")],
            outputs: vec![output("density", Density, "merged density")],
            params: vec![b(
                "include_particles",
                true,
                true,
                "add the smoke of particles not yet converted",
            )],
        },
        NodeSpec {
            kind: "render",
            category: "output",
            description: "CPU volume ray-marcher: Beer–Lambert absorption, volume shadows, temperature emission, ground plane.",
            inputs: vec![input("density", Density, true, false, "the volume to draw")],
            outputs: vec![output("image", Image, "the rendered frame")],
            params: vec![
                i("width", 480, 1, 16384, "px", true, "image width"),
                i("height", 270, 1, 16384, "px", true, "image height"),
                v3(
                    "camera_position",
                    [0.5, 0.5, 2.0],
                    -BIG,
                    BIG,
                    "m",
                    true,
                    "camera position",
                ),
                v3(
                    "camera_target",
                    [0.5, 0.5, 0.5],
                    -BIG,
                    BIG,
                    "m",
                    true,
                    "point the camera looks at",
                ),
                f(
                    "fov",
                    40.0,
                    1.0,
                    170.0,
                    "deg",
                    true,
                    "vertical field of view",
                ),
                v3(
                    "light_direction",
                    [-0.5, 1.0, 0.6],
                    -1.0,
                    1.0,
                    "",
                    true,
                    "direction toward the light",
                ),
                f("light_intensity", 1.5, 0.0, 1e4, "", true, "light strength"),
                v3(
                    "light_color",
                    [1.0, 0.96, 0.9],
                    0.0,
                    100.0,
                    "",
                    true,
                    "light colour (linear RGB)",
                ),
                f("ambient", 0.3, 0.0, 10.0, "", true, "sky light"),
                f(
                    "density_scale",
                    60.0,
                    0.0,
                    1e6,
                    "1/m per density",
                    true,
                    "extinction per unit density",
                ),
                f("albedo", 0.9, 0.0, 1.0, "", true, "scattering albedo"),
                v3(
                    "smoke_color",
                    [0.92, 0.92, 0.95],
                    0.0,
                    10.0,
                    "",
                    true,
                    "smoke colour (linear RGB)",
                ),
                f(
                    "emission",
                    0.0,
                    0.0,
                    1e4,
                    "",
                    true,
                    "emission strength from temperature (0: off)",
                ),
                f(
                    "emission_temperature",
                    20.0,
                    1e-3,
                    1e5,
                    "K",
                    true,
                    "temperature drawn as the hottest colour",
                ),
                b(
                    "ground",
                    true,
                    true,
                    "draw a ground plane at the domain floor",
                ),
                v3(
                    "ground_color",
                    [0.2, 0.19, 0.17],
                    0.0,
                    10.0,
                    "",
                    true,
                    "ground colour",
                ),
                v3(
                    "background_top",
                    [0.15, 0.3, 0.65],
                    0.0,
                    10.0,
                    "",
                    true,
                    "backdrop colour at the top",
                ),
                v3(
                    "background_bottom",
                    [0.55, 0.6, 0.7],
                    0.0,
                    10.0,
                    "",
                    true,
                    "backdrop colour at the horizon",
                ),
                f("step", 0.75, 0.05, 4.0, "dx", true, "ray-march step"),
                f(
                    "exposure",
                    1.0,
                    0.0,
                    100.0,
                    "",
                    true,
                    "brightness before tone mapping",
                ),
            ],
        },
        NodeSpec {
            kind: "image_output",
            category: "output",
            description: "Writes the image as a PNG sequence frames/<name>.<frame:04>.png.",
            inputs: vec![input("image", Image, true, false, "the image to write")],
            outputs: vec![],
            params: vec![text("name", "beauty", "file name stem")],
        },
        NodeSpec {
            kind: "volume_output",
            category: "output",
            description: "Writes the merged density (and temperature, velocity) per frame as OpenVDB volumes/<name>.<frame:04>.vdb or Mitsuba .vol files.",
            inputs: vec![input(
                "density",
                Density,
                true,
                false,
                "the volume to write",
            )],
            outputs: vec![],
            params: vec![
                text("name", "gas", "file name stem"),
                choice(
                    "format",
                    "vdb",
                    &["vdb", "vol"],
                    false,
                    "OpenVDB (sparse; grids density, temperature, vel) or Mitsuba grid volume (dense; one file per channel)",
                ),
                choice(
                    "precision",
                    "full",
                    &["full", "half"],
                    false,
                    "32-bit or 16-bit floats (VDB only)",
                ),
                b(
                    "temperature",
                    true,
                    false,
                    "also write the temperature grid",
                ),
                b(
                    "velocity",
                    true,
                    false,
                    "also write the cell-centred velocity (VDB: vec3 grid `vel`)",
                ),
            ],
        },
        NodeSpec {
            kind: "stats",
            category: "output",
            description: "Per-frame figures (particles, smoke, energy, momentum, divergence, solver) as JSON lines.",
            inputs: vec![input("grid", Grid, true, false, "the grid")],
            outputs: vec![],
            params: vec![text(
                "file",
                "stats.jsonl",
                "file name under the output folder",
            )],
        },
    ]
}

static CATALOGUE: LazyLock<Vec<NodeSpec>> = LazyLock::new(build);

/// Every node kind.
pub fn catalogue() -> &'static [NodeSpec] {
    &CATALOGUE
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
                    if p.live { "yes" } else { "reset" },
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
