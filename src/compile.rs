//! Graph → fixed step schedule: which solvers run, with which parameters, how many
//! particle substeps per grid step (§3.4), and which outputs are written. The headless
//! runner and the GUI both execute the result with the same kernels.

use crate::graph::{ErrorKind, Graph, GraphError, Node};
use crate::render::RenderParams;
use crate::sim::advect::Scheme;
use crate::sim::coupling::{ConvertParams, CouplingParams, DragParams};
use crate::sim::emitter::{EmitShape, EmitterParams};
use crate::sim::grid::{Boundary, GridParams};
use crate::sim::pressure::SolveParams;
use crate::sim::shapes::Shape;
use crate::sim::sph::SphParams;
use crate::sim::world::{DivergenceSource, GridSource, substeps_for_speed};
use crate::sim::{Dims, SimulationSetup};
use std::fmt::Write as _;

/// An image sequence to write each frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageOutput {
    /// Id of the image_output node.
    pub node: String,
    /// File stem: frames/<name>.<frame:04>.png.
    pub name: String,
    pub render: RenderParams,
    /// Add the fast particles' splat to the grid smoke (the merge node).
    pub include_particles: bool,
}

/// A volume sequence to write each frame.
#[derive(Debug, Clone, PartialEq)]
pub struct VolumeOutput {
    pub node: String,
    /// File stem: volumes/<name>.<frame:04>.vdb (or <name>_<channel>.<frame:04>.vol).
    pub name: String,
    pub format: VolumeFormat,
    pub half: bool,
    pub temperature: bool,
    pub velocity: bool,
    pub include_particles: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VolumeFormat {
    Vdb,
    Vol,
}

impl VolumeOutput {
    /// The output `--volumes FORMAT` adds when the graph has none of that format.
    pub fn shortcut(format: VolumeFormat) -> Self {
        Self {
            node: "--volumes".into(),
            name: "volume".into(),
            format,
            half: false,
            temperature: true,
            velocity: true,
            include_particles: true,
        }
    }
}

/// The compiled graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    pub name: String,
    pub setup: SimulationSetup,
    pub images: Vec<ImageOutput>,
    pub volumes: Vec<VolumeOutput>,
    pub stats_file: String,
    pub frames: (i64, i64),
    /// Node ids feeding each solver stage, for the printed schedule.
    pub emitters: Vec<String>,
    pub chain: Vec<String>,
}

fn err(
    kind: ErrorKind,
    file: &str,
    node: &str,
    msg: impl Into<String>,
    hint: impl Into<String>,
) -> GraphError {
    GraphError::new(kind, file, msg).node(node).hint(hint)
}

/// The node feeding input `port` of `node` (the first wire).
fn upstream<'a>(g: &'a Graph, node: &str, port: &str) -> Option<&'a Node> {
    g.inputs(node, port)
        .next()
        .and_then(|l| g.node(&l.from.node))
}

fn shape_of(g: &Graph, n: &Node, file: &str, depth: usize) -> Result<Shape, GraphError> {
    if depth > 64 {
        return Err(err(
            ErrorKind::Structure,
            file,
            &n.id,
            "shapes nest too deeply",
            "flatten the union",
        ));
    }
    Ok(match n.kind.as_str() {
        "box" => Shape::Box {
            center: n.vec3("center"),
            half: n.vec3("half_extent"),
            rotation_deg: n.vec3("rotation"),
        },
        "sphere" => Shape::Sphere {
            center: n.vec3("center"),
            radius: n.f32("radius"),
        },
        "cylinder" => Shape::Cylinder {
            center: n.vec3("center"),
            axis: n.vec3("axis"),
            radius: n.f32("radius"),
            half_height: n.f32("half_height"),
        },
        "union" => {
            let mut parts = Vec::new();
            for l in g.inputs(&n.id, "shapes") {
                let src = g.node(&l.from.node).expect("validated link");
                parts.push(shape_of(g, src, file, depth + 1)?);
            }
            Shape::Union(parts)
        }
        "subtract" => {
            let base = upstream(g, &n.id, "base").expect("required input");
            let cut = upstream(g, &n.id, "cut").expect("required input");
            Shape::Subtract {
                base: Box::new(shape_of(g, base, file, depth + 1)?),
                cut: Box::new(shape_of(g, cut, file, depth + 1)?),
            }
        }
        other => {
            return Err(err(
                ErrorKind::Structure,
                file,
                &n.id,
                format!("`{other}` is not a shape"),
                "connect a box, sphere, cylinder, union or subtract node",
            ));
        }
    })
}

fn boundary(n: &Node, p: &str) -> Boundary {
    if n.text(p) == "closed" {
        Boundary::Closed
    } else {
        Boundary::Open
    }
}

/// Grid parameters of a `grid` node, with the resolution multiplied by `scale` and the
/// domain kept (dx grows as the resolution shrinks).
pub fn grid_params(n: &Node, scale: f32) -> GridParams {
    let res = n.int3("resolution");
    let scaled = res.map(|r| ((r as f32 * scale).round() as usize).max(4));
    let dx = n.f32("dx") * res[0] as f32 / scaled[0] as f32;
    let mut p = GridParams::new(Dims::new(scaled[0], scaled[1], scaled[2]), dx);
    p.origin = n.vec3("origin");
    p.dt = n.f32("dt");
    p.buoyancy_smoke = n.f32("buoyancy_smoke");
    p.buoyancy_temperature = n.f32("buoyancy_temperature");
    p.vorticity = n.f32("vorticity");
    p.temperature_diffusion = n.f32("temperature_diffusion");
    p.smoke_dissipation = n.f32("smoke_dissipation");
    p.cooling = n.f32("cooling");
    p.advection = if n.text("advection") == "semi_lagrangian" {
        Scheme::SemiLagrangian
    } else {
        Scheme::MacCormack
    };
    p.pressure = SolveParams {
        tolerance: n.f32("pressure_tolerance") as f64,
        max_iterations: n.i64("pressure_max_iterations") as usize,
    };
    p.boundary = [
        boundary(n, "boundary_x_min"),
        boundary(n, "boundary_x_max"),
        boundary(n, "boundary_y_min"),
        boundary(n, "boundary_y_max"),
        boundary(n, "boundary_z_min"),
        boundary(n, "boundary_z_max"),
    ];
    p
}

fn emitter_params(n: &Node) -> EmitterParams {
    let shape = match n.text("shape") {
        "point" => EmitShape::Point,
        "sphere" => EmitShape::Sphere {
            radius: n.f32("radius"),
        },
        "box" => EmitShape::Box {
            half: n.vec3("half_extent"),
        },
        _ => EmitShape::Disc {
            radius: n.f32("radius"),
        },
    };
    EmitterParams {
        shape,
        position: n.vec3("position"),
        velocity: n.vec3("velocity"),
        acceleration: n.vec3("acceleration"),
        direction: n.vec3("direction"),
        speed: n.f32("speed"),
        spread_deg: n.f32("spread"),
        rate: n.i64("rate") as u32,
        burst: n.i64("burst") as u32,
        temperature: n.f32("temperature"),
        start_frame: n.i64("start_frame"),
        end_frame: n.i64("end_frame"),
        seed: n.i64("seed") as u64,
    }
}

pub fn sph_params(n: &Node) -> SphParams {
    SphParams {
        r0: n.f32("r0"),
        kr: n.f32("kr"),
        max_radius_factor: n.f32("max_radius_factor"),
        kp: n.f32("kp"),
        rho0: n.f32("rho0"),
        viscosity: n.f32("viscosity"),
        mass: n.f32("mass"),
    }
}

pub fn render_params(n: &Node) -> RenderParams {
    RenderParams {
        width: n.i64("width") as u32,
        height: n.i64("height") as u32,
        camera_position: n.vec3("camera_position"),
        camera_target: n.vec3("camera_target"),
        fov_deg: n.f32("fov"),
        light_direction: n.vec3("light_direction"),
        light_color: n.vec3("light_color"),
        light_intensity: n.f32("light_intensity"),
        ambient: n.f32("ambient"),
        density_scale: n.f32("density_scale"),
        albedo: n.f32("albedo"),
        smoke_color: n.vec3("smoke_color"),
        emission: n.f32("emission"),
        emission_temperature: n.f32("emission_temperature"),
        ground: n.bool("ground"),
        ground_color: n.vec3("ground_color"),
        background_top: n.vec3("background_top"),
        background_bottom: n.vec3("background_bottom"),
        step: n.f32("step"),
        exposure: n.f32("exposure"),
    }
}

/// Compiles a validated graph. `scale` multiplies the grid resolution (1 = as written).
pub fn compile(g: &Graph, file: &str, scale: f32) -> Result<Schedule, GraphError> {
    // the editor hands over drafts (inputs still unwired): check what the compiler
    // relies on instead of assuming a graph loaded by `load_str`
    g.validate(file, "")?;
    let grids: Vec<&Node> = g.nodes.iter().filter(|n| n.kind == "grid").collect();
    let grid = match grids.as_slice() {
        [one] => *one,
        [] => {
            return Err(GraphError::new(
                ErrorKind::Structure,
                file,
                "the graph has no `grid` node",
            )
            .hint("add a grid node: every gasfx effect ends on the grid"));
        }
        [_, second, ..] => {
            return Err(err(
                ErrorKind::Structure,
                file,
                &second.id,
                "only one `grid` node is supported",
                "merge the effects into one grid",
            ));
        }
    };
    let gp = grid_params(grid, scale);
    let obstacles = upstream(g, &grid.id, "obstacles")
        .map(|n| shape_of(g, n, file, 0))
        .transpose()?;

    let mut sources = Vec::new();
    let mut divergence_sources = Vec::new();
    for l in g.inputs(&grid.id, "sources") {
        let n = g.node(&l.from.node).expect("validated link");
        let shape = shape_of(
            g,
            upstream(g, &n.id, "shape").expect("required input"),
            file,
            0,
        )?;
        match n.kind.as_str() {
            "grid_source" => sources.push(GridSource {
                shape,
                smoke_rate: n.f32("smoke_rate"),
                temperature: n.f32("temperature"),
                velocity: n.vec3("velocity"),
                start: n.f32("start"),
                end: n.f32("end"),
            }),
            _ => divergence_sources.push(DivergenceSource {
                shape,
                divergence: n.f32("divergence"),
                start: n.f32("start"),
                end: n.f32("end"),
            }),
        }
    }

    // Walk the particle chain back from the grid: [converter] ← [drag] ← sph ← emitters.
    let mut chain = Vec::new();
    let mut drag = None;
    let mut convert = None;
    let mut cell_mass = 1.0;
    let mut sph = None;
    let mut particle_obstacles = None;
    let mut emitters = Vec::new();
    let mut emitter_ids = Vec::new();
    let mut cur = upstream(g, &grid.id, "particles");
    while let Some(n) = cur {
        chain.push(n.id.clone());
        match n.kind.as_str() {
            "converter" if convert.is_none() && drag.is_none() && sph.is_none() => {
                convert = Some(ConvertParams {
                    threshold: n.f32("threshold"),
                    rt: n.f32("rt"),
                    alpha: n.f32("alpha"),
                    beta: n.f32("beta"),
                    min_age: n.f32("min_age"),
                });
                cell_mass = n.f32("cell_mass");
                cur = upstream(g, &n.id, "particles");
            }
            "drag" if drag.is_none() && sph.is_none() => {
                drag = Some(DragParams { kd: n.f32("kd") });
                cur = upstream(g, &n.id, "particles");
            }
            "sph" => {
                sph = Some(sph_params(n));
                particle_obstacles = upstream(g, &n.id, "obstacles")
                    .map(|o| shape_of(g, o, file, 0))
                    .transpose()?;
                for l in g.inputs(&n.id, "particles") {
                    let e = g.node(&l.from.node).expect("validated link");
                    if e.kind != "emitter" {
                        return Err(err(
                            ErrorKind::Structure,
                            file,
                            &e.id,
                            format!("`sph.particles` must come from emitters, not `{}`", e.kind),
                            "connect emitter nodes to the SPH node",
                        ));
                    }
                    emitter_ids.push(e.id.clone());
                    emitters.push(emitter_params(e));
                }
                cur = None;
            }
            other => {
                return Err(err(
                    ErrorKind::Structure,
                    file,
                    &n.id,
                    format!("`{other}` cannot stand here in the particle chain"),
                    "wire emitter → sph → drag → converter → grid (drag and converter optional, in that order)",
                ));
            }
        }
    }
    if !chain.is_empty() && sph.is_none() {
        return Err(err(
            ErrorKind::Structure,
            file,
            chain.last().unwrap(),
            "the particle chain into the grid has no `sph` node",
            "put an sph node after the emitters",
        ));
    }
    for n in &g.nodes {
        if matches!(n.kind.as_str(), "emitter" | "sph" | "drag" | "converter")
            && !chain.contains(&n.id)
            && !emitter_ids.contains(&n.id)
        {
            return Err(err(
                ErrorKind::Structure,
                file,
                &n.id,
                "this particle node does not feed the grid, so it would do nothing",
                format!(
                    "link it into the chain that ends at `{}.particles`",
                    grid.id
                ),
            ));
        }
    }
    let substeps = match (&sph, g.nodes.iter().find(|n| n.kind == "sph")) {
        (Some(_), Some(sn)) => {
            let fastest = emitters
                .iter()
                .map(|e| e.speed + e.velocity.length())
                .fold(0.0f32, f32::max);
            substeps_for_speed(
                fastest,
                gp.dt,
                gp.dx,
                sn.f32("substep_cells"),
                sn.i64("min_substeps") as usize,
                sn.i64("max_substeps").max(sn.i64("min_substeps")) as usize,
            )
        }
        _ => 1,
    };

    let mut images = Vec::new();
    for n in g.nodes.iter().filter(|n| n.kind == "image_output") {
        let render = upstream(g, &n.id, "image").expect("required input");
        let merge = upstream(g, &render.id, "density").expect("required input");
        images.push(ImageOutput {
            node: n.id.clone(),
            name: n.text("name").to_string(),
            render: render_params(render),
            include_particles: merge.bool("include_particles"),
        });
    }
    let mut volumes = Vec::new();
    for n in g.nodes.iter().filter(|n| n.kind == "volume_output") {
        let merge = upstream(g, &n.id, "density").expect("required input");
        volumes.push(VolumeOutput {
            node: n.id.clone(),
            name: n.text("name").to_string(),
            format: if n.text("format") == "vol" {
                VolumeFormat::Vol
            } else {
                VolumeFormat::Vdb
            },
            half: n.text("precision") == "half",
            temperature: n.bool("temperature"),
            velocity: n.bool("velocity"),
            include_particles: merge.bool("include_particles"),
        });
    }
    let mut names: Vec<&str> = images.iter().map(|i| i.name.as_str()).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        return Err(GraphError::new(
            ErrorKind::Structure,
            file,
            format!("two image outputs are both named `{}`", w[0]),
        )
        .hint("give each image_output its own name"));
    }
    let stats_file = g
        .nodes
        .iter()
        .find(|n| n.kind == "stats")
        .map_or("stats.jsonl".to_string(), |n| n.text("file").to_string());
    if stats_file.contains('/')
        || stats_file.contains('\\')
        || stats_file.is_empty()
        || stats_file == "frames"
    {
        return Err(GraphError::new(
            ErrorKind::BadValue,
            file,
            format!("stats file `{stats_file}` must be a plain file name"),
        )
        .param("file")
        .hint("e.g. \"stats.jsonl\""));
    }
    for (node, name) in images
        .iter()
        .map(|i| (&i.node, &i.name))
        .chain(volumes.iter().map(|v| (&v.node, &v.name)))
    {
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_-".contains(c))
        {
            return Err(err(
                ErrorKind::BadValue,
                file,
                node,
                format!("output name `{name}` must be letters, digits, _ or -"),
                "e.g. \"beauty\"",
            )
            .param("name"));
        }
    }

    Ok(Schedule {
        name: g.name.clone(),
        setup: SimulationSetup {
            grid: gp,
            sph,
            coupling: CouplingParams {
                drag,
                convert,
                cell_mass,
            },
            emitters,
            substeps,
            grid_steps_per_frame: grid.i64("steps_per_frame") as usize,
            obstacles,
            particle_obstacles,
            sources,
            divergence_sources,
        },
        images,
        volumes,
        stats_file,
        frames: g.frames,
        emitters: emitter_ids,
        chain,
    })
}

impl Schedule {
    /// The schedule as `gasfx check` prints it.
    pub fn describe(&self) -> String {
        let s = &self.setup;
        let gp = &s.grid;
        let d = gp.dims;
        let mut o = String::new();
        let _ = writeln!(
            o,
            "schedule for `{}`: frames {}-{}",
            self.name, self.frames.0, self.frames.1
        );
        let _ = writeln!(
            o,
            "grid {}x{}x{} cells ({} total), dx {} m, domain {:?} m from {:?}, dt {:.5} s",
            d.nx,
            d.ny,
            d.nz,
            d.len(),
            gp.dx,
            gp.extent().to_array(),
            gp.origin.to_array(),
            gp.dt
        );
        let _ = writeln!(
            o,
            "per frame ({} grid step{} of {:.5} s):",
            s.grid_steps_per_frame,
            if s.grid_steps_per_frame == 1 { "" } else { "s" },
            gp.dt
        );
        let _ = writeln!(
            o,
            "  1. grid sources: {} injection, {} divergence",
            s.sources.len(),
            s.divergence_sources.len()
        );
        match &s.sph {
            Some(sp) => {
                let _ = writeln!(
                    o,
                    "  2. particle phase, K = {} substeps of {:.5} s (emitters: {}):",
                    s.substeps,
                    gp.dt / s.substeps as f32,
                    self.emitters.join(", ")
                );
                let _ = writeln!(
                    o,
                    "       emit -> density & radius (r0 {} m) -> SPH forces (kp {}, viscosity {}){} -> leap-frog -> collide{}{}",
                    sp.r0,
                    sp.kp,
                    sp.viscosity,
                    s.coupling
                        .drag
                        .map_or(String::new(), |d| format!(" + drag (kd {})", d.kd)),
                    if s.particle_obstacles.is_some() {
                        " (obstacles)"
                    } else {
                        " (domain only)"
                    },
                    s.coupling
                        .convert
                        .map_or(" (no conversion)".to_string(), |c| format!(
                            " -> convert below {} dx/dt (rt {} m, alpha {}, beta {})",
                            c.threshold, c.rt, c.alpha, c.beta
                        ))
                );
                let _ = writeln!(o, "  3. splat fast particles into the render density");
            }
            None => {
                let _ = writeln!(o, "  2. no particle phase (grid only)");
            }
        }
        let _ = writeln!(
            o,
            "  4. grid step: reaction drag, buoyancy, vorticity -> advection ({:?}) -> temperature diffusion -> projection (MGPCG to {:e}) with effective pressure{}",
            gp.advection,
            gp.pressure.tolerance,
            if s.obstacles.is_some() {
                ", solids"
            } else {
                ""
            }
        );
        for v in &self.volumes {
            let _ = writeln!(
                o,
                "  5. merge -> volumes/{}.####.{} ({}density{}{})",
                v.name,
                if v.format == VolumeFormat::Vdb {
                    "vdb"
                } else {
                    "vol"
                },
                if v.half { "half, " } else { "" },
                if v.temperature { ", temperature" } else { "" },
                if v.velocity { ", vel" } else { "" }
            );
        }
        for i in &self.images {
            let _ = writeln!(
                o,
                "  5. merge{} -> render {}x{} -> frames/{}.####.png",
                if i.include_particles {
                    " (grid + particles)"
                } else {
                    " (grid only)"
                },
                i.render.width,
                i.render.height,
                i.name
            );
        }
        let _ = writeln!(o, "  6. stats -> {}", self.stats_file);
        o
    }
}

/// What applying `new` over a running `old` graph costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChangeCost {
    Nothing,
    /// Only live parameters changed: the running simulation continues.
    Live,
    /// Structure or a non-live parameter changed: the simulation restarts.
    Reset,
}

pub fn change_cost(old: &Graph, new: &Graph) -> ChangeCost {
    if old.nodes.len() != new.nodes.len() || old.links != new.links {
        return ChangeCost::Reset;
    }
    let mut cost = ChangeCost::Nothing;
    for (a, b) in old.nodes.iter().zip(&new.nodes) {
        if a.id != b.id || a.kind != b.kind {
            return ChangeCost::Reset;
        }
        for ((name, va), (_, vb)) in a.params.iter().zip(&b.params) {
            if va != vb {
                if a.spec().param(name).is_some_and(|p| p.live) {
                    cost = ChangeCost::Live;
                } else {
                    return ChangeCost::Reset;
                }
            }
        }
    }
    cost
}
