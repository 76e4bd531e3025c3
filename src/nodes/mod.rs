//! Node kinds: one module per kind, each holding its specification (ports, parameters
//! with unit, default, range and liveness) and its compilation (what the node contributes
//! to the step schedule), registered in [`KINDS`]. The document layer (`graph/`) looks
//! specifications up here; the compiler (`compile`) evaluates nodes through [`Cx`].
//!
//! A node's parameters are declared once, with [`params!`]: the macro writes the struct the
//! compilation reads (one field per parameter, named as in the file) and the parameter
//! specifications the loader validates against, so a misspelt parameter name is a compile
//! error, never a run-time lookup that fails in a user's run. Choices are enums declared
//! with [`choice!`]; every `match` on them is exhaustive.

use crate::graph::{ErrorKind, Graph, GraphError, Node, NodeSpec};
use crate::render::RenderParams;
use crate::schedule::{ImageOutput, VolumeOutput};
use crate::sim::SimulationSetup;
use crate::sim::coupling::{ConvertParams, DragParams};
use crate::sim::emitter::EmitterParams;
use crate::sim::forces::Force;
use crate::sim::shapes::Shape;
use crate::sim::sph::SphParams;
use crate::sim::world::{DivergenceSource, GridSource};
use std::collections::HashMap;
use std::sync::LazyLock;

pub mod param;

/// Declares a node kind's parameters: a struct with one public field per parameter, and
/// `specs()` / `read()` generated from the same list.
///
/// ```ignore
/// params! {
///     pub struct Params {
///         radius: f32 = f(0.01, 0.0, 10.0, "m", LIVE, "radius of the disc"),
///     }
/// }
/// ```
/// Each entry is `name: type = constructor(arguments…)` where the constructor is one of
/// [`param`]'s (`f`, `i`, `v3`, `int3`, `b`, `choice`, `text`) without the name, which the
/// field's identifier gives.
macro_rules! params {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $field:ident : $ty:ty = $ctor:ident ( $($arg:expr),* $(,)? ) ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name {
            $( pub $field: $ty, )*
        }

        impl $name {
            /// The parameter specifications, in file order.
            #[allow(dead_code)]
            pub fn specs() -> Vec<$crate::graph::ParamSpec> {
                vec![ $( $crate::nodes::param::$ctor(stringify!($field), $($arg),*) ),* ]
            }
            /// Reads a validated node's parameters.
            #[allow(dead_code, unused_variables)]
            pub fn read(n: &$crate::graph::Node) -> Self {
                Self {
                    $( $field: <$ty as $crate::nodes::FromParam>::from_param(n, stringify!($field)), )*
                }
            }
        }
    };
}

/// Declares a choice parameter's options as an enum (`Variant = "text"`).
macro_rules! choice {
    (
        $(#[$meta:meta])*
        pub enum $name:ident { $( $(#[$vmeta:meta])* $var:ident = $text:literal ),+ $(,)? }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum $name { $( $(#[$vmeta])* $var ),+ }

        impl $crate::nodes::Choice for $name {
            const OPTIONS: &'static [&'static str] = &[$($text),+];
            fn name(self) -> &'static str {
                match self { $( Self::$var => $text ),+ }
            }
            fn parse(s: &str) -> Option<Self> {
                $( if s == $text { return Some(Self::$var); } )+
                None
            }
        }

        impl $crate::nodes::FromParam for $name {
            fn from_param(n: &$crate::graph::Node, name: &str) -> Self {
                let text = n.text(name);
                <$name as $crate::nodes::Choice>::parse(text).unwrap_or_else(|| {
                    panic!("{}.{name}: `{text}` passed validation but is not an option", n.id)
                })
            }
        }
    };
}

pub use crate::graph::spec::Update;
/// A parameter that changes a running simulation at its next frame.
pub const LIVE: Update = Update::Live;
/// A parameter whose change restarts the simulation.
pub const RESET: Update = Update::Reset;
/// A motion parameter (a position, a translation, a rotation): it restarts the
/// simulation when changed, and may be keyed: the solver evaluates its curve at every
/// grid step and particle substep, not once per frame.
pub const TRACK: Update = Update::Track;

/// The options of a choice parameter.
pub trait Choice: Sized + Copy {
    const OPTIONS: &'static [&'static str];
    fn name(self) -> &'static str;
    fn parse(s: &str) -> Option<Self>;
}

/// Reading one parameter of a validated node (the loader guarantees presence and type;
/// `every_kind_reads_its_own_defaults` checks each declaration's type against its
/// constructor).
pub trait FromParam {
    fn from_param(n: &Node, name: &str) -> Self;
}

impl FromParam for f32 {
    fn from_param(n: &Node, name: &str) -> Self {
        n.f32(name)
    }
}
impl FromParam for i64 {
    fn from_param(n: &Node, name: &str) -> Self {
        n.i64(name)
    }
}
impl FromParam for bool {
    fn from_param(n: &Node, name: &str) -> Self {
        n.bool(name)
    }
}
impl FromParam for glam::Vec3 {
    fn from_param(n: &Node, name: &str) -> Self {
        n.vec3(name)
    }
}
impl FromParam for [i64; 3] {
    fn from_param(n: &Node, name: &str) -> Self {
        n.int3(name)
    }
}
impl FromParam for String {
    fn from_param(n: &Node, name: &str) -> Self {
        n.text(name).to_string()
    }
}

/// What a node contributes to the schedule: the value on its output port.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A solid shape (obstacles, source regions).
    Shape(Shape),
    /// Something the grid applies each step.
    Source(Source),
    /// One emitter's parameters.
    Emitter(EmitterParams),
    /// The particle chain so far (sph, then optional drag and converter).
    Particles(ParticleChain),
    /// The grid and everything feeding it.
    Grid(Box<GridPart>),
    /// The merged density.
    Density(Density),
    /// A rendered frame.
    Image(Image),
    /// A camera (position, lens, shutter) for a render node.
    Camera(camera::Camera),
    /// A sink: something written each frame.
    Output(Output),
    /// A bypassed node that passes nothing through.
    Bypassed,
}

impl Value {
    /// What the value is, for error messages.
    pub fn what(&self) -> &'static str {
        match self {
            Value::Shape(_) => "a shape",
            Value::Source(_) => "a grid source",
            Value::Emitter(_) => "an emitter",
            Value::Particles(_) => "a particle system",
            Value::Grid(_) => "a grid",
            Value::Density(_) => "a density",
            Value::Image(_) => "an image",
            Value::Camera(_) => "a camera",
            Value::Output(_) => "an output",
            Value::Bypassed => "a bypassed node",
        }
    }
}

/// What the grid's `sources` input receives.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    Injection(GridSource),
    Divergence(DivergenceSource),
    /// A force field (wind…).
    Force(Force),
    /// Burning of fuel (at most one per grid).
    Combustion(crate::sim::grid::Combustion),
}

/// How the particle substep count K is chosen (the sph node's parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubstepRule {
    pub cells_per_substep: f32,
    pub min: usize,
    pub max: usize,
}

/// The particle chain: emitters → sph → [drag] → [converter].
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleChain {
    pub sph: SphParams,
    pub substeps: SubstepRule,
    pub obstacles: Option<Shape>,
    pub emitters: Vec<EmitterParams>,
    pub emitter_ids: Vec<String>,
    pub drag: Option<DragParams>,
    pub convert: Option<ConvertParams>,
    pub cell_mass: f32,
    /// Node ids from the sph node downstream.
    pub ids: Vec<String>,
}

/// A compiled grid node.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPart {
    pub setup: SimulationSetup,
    /// Ids of the particle chain from the grid back to the sph node.
    pub chain: Vec<String>,
    pub emitters: Vec<String>,
    /// Each node the setup was compiled from with its place among its kind's entries
    /// (`NodeKind::retune`'s index): the grid, its chain, emitters, sources and forces.
    pub slots: Vec<(String, usize)>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Density {
    pub include_particles: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub render: RenderParams,
    pub include_particles: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    Image(ImageOutput),
    Volume(VolumeOutput),
    Flipbook(crate::schedule::FlipbookOutput),
    /// The stats file name.
    Stats(String),
}

/// One node kind: its specification and its compilation.
pub struct NodeKind {
    pub kind: &'static str,
    pub spec: fn() -> NodeSpec,
    /// The node's value from its parameters and its inputs' values.
    pub compile: fn(&mut Cx, &Node) -> Result<Value, GraphError>,
    /// Reads a node's parameters into its typed struct (checked by a test for every kind).
    pub read: fn(&Node),
    /// For kinds with live simulation parameters: sets them, as the node holds them
    /// (evaluated at a frame by `tracks`), into the part of the setup the node compiled
    /// into, the same way `compile` does. `index` is the node's place among its kind's
    /// entries (the emitter's in `emitters`, the force's in `forces`, 0 for one of a kind).
    pub retune: Option<crate::tracks::Retune>,
}

/// Registers a node module in [`KINDS`].
macro_rules! kind {
    ($m:ident) => {
        kind!(@ $m, None)
    };
    ($m:ident, retune) => {
        kind!(@ $m, Some($m::retune))
    };
    (@ $m:ident, $retune:expr) => {
        NodeKind {
            kind: $m::KIND,
            spec: $m::spec,
            compile: $m::compile,
            read: |n| {
                let _ = $m::Params::read(n);
            },
            retune: $retune,
        }
    };
}

pub mod r#box;
pub mod camera;
pub mod combustion;
pub mod converter;
pub mod cylinder;
pub mod divergence_source;
pub mod drag;
pub mod emitter;
pub mod flipbook_output;
pub mod grid;
pub mod grid_source;
pub mod image_output;
pub mod merge;
pub mod mesh;
pub mod render;
pub mod sph;
pub mod sphere;
pub mod stats;
pub mod subtract;
pub mod transform;
pub mod turbulence;
pub mod union;
pub mod volume_output;
pub mod wind;

/// Every node kind, in the order of the node reference and the editor's finder.
pub static KINDS: &[NodeKind] = &[
    kind!(emitter, retune),
    kind!(sph, retune),
    kind!(drag, retune),
    kind!(converter, retune),
    kind!(grid, retune),
    kind!(grid_source, retune),
    kind!(divergence_source, retune),
    kind!(wind, retune),
    kind!(turbulence, retune),
    kind!(combustion, retune),
    kind!(r#box),
    kind!(sphere),
    kind!(cylinder),
    kind!(union),
    kind!(subtract),
    kind!(mesh),
    kind!(transform),
    kind!(merge),
    kind!(camera),
    kind!(render),
    kind!(image_output),
    kind!(flipbook_output),
    kind!(volume_output),
    kind!(stats),
];

static CATALOGUE: LazyLock<Vec<NodeSpec>> = LazyLock::new(|| {
    KINDS
        .iter()
        .map(|k| {
            let s = (k.spec)();
            assert_eq!(s.kind, k.kind, "node module registered under another kind");
            s
        })
        .collect()
});

/// Every node kind's specification.
pub fn catalogue() -> &'static [NodeSpec] {
    &CATALOGUE
}

pub fn find_kind(kind: &str) -> Option<&'static NodeKind> {
    KINDS.iter().find(|k| k.kind == kind)
}

/// Nodes nested deeper than this (shapes in unions) are refused.
const MAX_DEPTH: usize = 64;

/// The compile context: evaluates nodes on demand (each once) from their inputs.
pub struct Cx<'g> {
    pub graph: &'g Graph,
    pub file: &'g str,
    /// Multiplies the grid resolution (1 = as written).
    pub scale: f32,
    memo: HashMap<String, Value>,
    depth: usize,
}

impl<'g> Cx<'g> {
    pub fn new(graph: &'g Graph, file: &'g str, scale: f32) -> Self {
        Self {
            graph,
            file,
            scale,
            memo: HashMap::new(),
            depth: 0,
        }
    }

    /// Seconds per animation frame: the grid node's dt × steps per frame (1/30 s without
    /// a grid node). Motions map their keyed frames onto time with it.
    pub fn frame_time(&self) -> f32 {
        self.graph
            .nodes
            .iter()
            .find(|n| n.kind == grid::KIND)
            .map_or(1.0 / 30.0, |g| {
                let p = grid::Params::read(g);
                p.dt * p.steps_per_frame.max(1) as f32
            })
    }

    /// The track of a motion parameter: its keys, or its constant.
    pub fn track(&self, n: &Node, name: &str) -> crate::sim::motion::Track {
        n.curve(name)
            .and_then(|c| c.track())
            .unwrap_or_else(|| crate::sim::motion::Track::constant(n.vec3(name)))
    }

    /// Ids of the nodes evaluated so far.
    pub fn evaluated(&self, id: &str) -> bool {
        self.memo.contains_key(id)
    }

    /// An error located at `node`.
    pub fn err(
        &self,
        kind: ErrorKind,
        node: &str,
        msg: impl Into<String>,
        hint: impl Into<String>,
    ) -> GraphError {
        GraphError::new(kind, self.file, msg).node(node).hint(hint)
    }

    /// A structural error located at `node`.
    pub fn structure(
        &self,
        node: &str,
        msg: impl Into<String>,
        hint: impl Into<String>,
    ) -> GraphError {
        self.err(ErrorKind::Structure, node, msg, hint)
    }

    /// The value of node `id`.
    pub fn value(&mut self, id: &str) -> Result<Value, GraphError> {
        if let Some(v) = self.memo.get(id) {
            return Ok(v.clone());
        }
        let graph = self.graph;
        let n = graph
            .node(id)
            .ok_or_else(|| self.structure(id, "no such node", "check the links"))?;
        let kind = find_kind(&n.kind).ok_or_else(|| {
            self.err(
                ErrorKind::UnknownKind,
                id,
                format!("unknown node kind `{}`", n.kind),
                "see `gasfx nodes` for the kinds",
            )
        })?;
        if self.depth >= MAX_DEPTH {
            return Err(self.structure(
                id,
                format!("nodes nest more than {MAX_DEPTH} deep here"),
                "flatten the union",
            ));
        }
        self.depth += 1;
        let v = if n.bypass {
            self.bypassed(n)
        } else {
            (kind.compile)(self, n)
        };
        self.depth -= 1;
        let v = v?;
        self.memo.insert(id.to_string(), v.clone());
        Ok(v)
    }

    /// What a bypassed node gives: the value on its first input of its output's type
    /// (passed through), or nothing (`Value::Bypassed`, which `inputs` leaves out).
    fn bypassed(&mut self, n: &Node) -> Result<Value, GraphError> {
        let spec = n.spec();
        let through = spec
            .outputs
            .first()
            .and_then(|o| spec.inputs.iter().find(|i| i.ty == o.ty).map(|i| i.name));
        match through {
            Some(port) => Ok(self.input(n, port)?.map_or(Value::Bypassed, |(_, v)| v)),
            None => Ok(Value::Bypassed),
        }
    }

    /// The values on input `port` of `n`, one per wire, with the upstream node's id;
    /// bypassed nodes that pass nothing through are left out.
    pub fn inputs(&mut self, n: &Node, port: &str) -> Result<Vec<(String, Value)>, GraphError> {
        let ids: Vec<String> = self
            .graph
            .inputs(&n.id, port)
            .map(|l| l.from.node.clone())
            .collect();
        let mut out = Vec::new();
        for id in ids {
            match self.value(&id)? {
                Value::Bypassed => {}
                v => out.push((id, v)),
            }
        }
        Ok(out)
    }

    /// The value on input `port` of `n` (its first wire), if wired.
    pub fn input(&mut self, n: &Node, port: &str) -> Result<Option<(String, Value)>, GraphError> {
        Ok(self.inputs(n, port)?.into_iter().next())
    }

    /// The value on a required input (validation guarantees the wire).
    pub fn required(&mut self, n: &Node, port: &str) -> Result<(String, Value), GraphError> {
        self.input(n, port)?.ok_or_else(|| {
            self.err(
                ErrorKind::UnconnectedInput,
                &n.id,
                format!("input `{}.{port}` is not connected", n.id),
                "wire it",
            )
        })
    }

    /// A shape from a wire, or an error naming what came instead.
    pub fn as_shape(&self, (id, v): (String, Value)) -> Result<Shape, GraphError> {
        match v {
            Value::Shape(s) => Ok(s),
            other => Err(self.structure(
                &id,
                format!("this node gives {}, not a shape", other.what()),
                "connect a box, sphere, cylinder, union or subtract node",
            )),
        }
    }

    /// The shape on input `port` of `n`, if wired.
    pub fn shape(&mut self, n: &Node, port: &str) -> Result<Option<Shape>, GraphError> {
        self.input(n, port)?.map(|w| self.as_shape(w)).transpose()
    }

    /// The particle chain on input `port` of `n`, wherever the chain may continue.
    pub fn chain(&mut self, n: &Node, port: &str) -> Result<Option<ParticleChain>, GraphError> {
        match self.input(n, port)? {
            None => Ok(None),
            Some((_, Value::Particles(c))) => Ok(Some(c)),
            Some((id, _)) => Err(self.misplaced(&id)),
        }
    }

    /// The particle chain on the required input `particles` of a chain stage.
    pub fn required_chain(&mut self, n: &Node) -> Result<ParticleChain, GraphError> {
        self.chain(n, "particles")?.ok_or_else(|| {
            self.err(
                ErrorKind::UnconnectedInput,
                &n.id,
                format!("`{}.particles` is not connected", n.id),
                "wire the sph node (or the stage after it) into it",
            )
        })
    }

    /// `id` stands where the particle chain cannot have it.
    pub fn misplaced(&self, id: &str) -> GraphError {
        let kind = self.graph.node(id).map_or("?", |u| u.kind.as_str());
        self.structure(
            id,
            format!("`{kind}` cannot stand here in the particle chain"),
            "wire emitter → sph → drag → converter → grid (drag and converter optional, in that order)",
        )
    }

    /// The merged density on the required input `density` (render, volume outputs).
    pub fn required_density(&mut self, n: &Node) -> Result<Density, GraphError> {
        match self.required(n, "density")? {
            (_, Value::Density(d)) => Ok(d),
            (id, other) => Err(self.mismatch(n, "density", &id, &other, "a merge")),
        }
    }

    /// The rendered image on the required input `image` (image outputs).
    pub fn required_image(&mut self, n: &Node) -> Result<Image, GraphError> {
        match self.required(n, "image")? {
            (_, Value::Image(i)) => Ok(i),
            (id, other) => Err(self.mismatch(n, "image", &id, &other, "a render")),
        }
    }

    /// Input `port` of `n` got `got` from node `from`; `source` names the kind that fits.
    fn mismatch(&self, n: &Node, port: &str, from: &str, got: &Value, source: &str) -> GraphError {
        let want = if port == "image" {
            "an image"
        } else {
            "a density"
        };
        self.err(
            ErrorKind::PortTypeMismatch,
            from,
            format!("`{}.{port}` needs {want}, not {}", n.id, got.what()),
            format!("connect {source} node"),
        )
    }

    /// The shape on a required input.
    pub fn required_shape(&mut self, n: &Node, port: &str) -> Result<Shape, GraphError> {
        let w = self.required(n, port)?;
        self.as_shape(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_reads_its_own_defaults() {
        // a field declared with another type than its constructor's panics here
        for k in KINDS {
            let n = Node::new(k.kind, "n").expect("registered kinds make nodes");
            (k.read)(&n);
        }
    }

    #[test]
    fn kinds_are_unique_and_their_specs_name_them() {
        let mut names: Vec<&str> = KINDS.iter().map(|k| k.kind).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), KINDS.len());
        for (k, s) in KINDS.iter().zip(catalogue()) {
            assert_eq!(k.kind, s.kind);
        }
    }
}
