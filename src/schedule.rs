//! The compiled graph (`Schedule`): the simulation's setup, the image and volume outputs
//! to write each frame, the stats file and the frames, as `compile` makes it and the
//! executor runs it. Its own module so that the node kinds (which build its outputs) and
//! the compiler (which builds it from them) both import it and neither imports the other.

use crate::graph::Graph;
use crate::render::RenderParams;
use crate::sim::SimulationSetup;
use crate::sim::channels::{CHANNELS, Channel, Export, Presence};
use crate::volume::{Clip, Storage};
use std::fmt::Write as _;

/// An image sequence to write each frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageOutput {
    /// Id of the image_output node.
    pub node: String,
    /// File stem: frames/<name>.<frame:04>.png (or .exr).
    pub name: String,
    pub format: ImageFormat,
    pub render: RenderParams,
    /// Add the fast particles' splat to the grid smoke (the merge node).
    pub include_particles: bool,
}

/// The file format of an image sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// 8-bit sRGB, tone-mapped, the backdrop in it.
    Png,
    /// Linear half float, premultiplied RGBA; the backdrop optional; passes optional.
    Exr { backdrop: bool, passes: bool },
}

impl ImageFormat {
    pub fn extension(self) -> &'static str {
        match self {
            ImageFormat::Png => "png",
            ImageFormat::Exr { .. } => "exr",
        }
    }
}

/// A flipbook (sprite sheet) for game engines: frames `first..=last` every `step`-th,
/// rendered into one atlas of `columns` × `rows` tiles with a camera that frames the
/// effect over the whole range, written with its motion-vector, emissive and normal
/// atlases and a JSON sidecar under `flipbooks/` once the last of its frames is done
/// (`crate::flipbook`).
#[derive(Debug, Clone, PartialEq)]
pub struct FlipbookOutput {
    /// Id of the flipbook_output node (or `--flipbook`).
    pub node: String,
    /// File stem: flipbooks/<name>.png, <name>_motion.png, <name>_emissive.png, <name>.json.
    pub name: String,
    /// The look (lights, smoke, fire, exposure) and the view direction and field of view;
    /// the camera's position and target are re-aimed to frame the effect.
    pub render: RenderParams,
    pub include_particles: bool,
    pub first: i64,
    pub last: i64,
    pub step: i64,
    pub columns: u32,
    pub rows: u32,
    pub tile: (u32, u32),
    /// EXR (linear half, premultiplied) instead of 8-bit sRGB PNG.
    pub exr: bool,
    /// PNG: premultiplied instead of straight alpha.
    pub premultiplied: bool,
    /// Camera rays a pixel.
    pub samples: u32,
    pub motion: bool,
    pub emissive: bool,
    pub normals: bool,
    /// The last this many frames are cross-faded into the first for a seamless loop
    /// (the atlas then holds that many tiles fewer).
    pub loop_frames: u32,
    /// Share of the tile left free around the effect's bounds, per side.
    pub margin: f32,
    /// Draw the obstacles' surfaces (a launch tube, the rocket) into the tiles.
    pub solids: bool,
}

impl FlipbookOutput {
    /// The frames rendered, ascending.
    pub fn frames(&self) -> Vec<i64> {
        (self.first..=self.last)
            .step_by(self.step.max(1) as usize)
            .collect()
    }

    /// Tiles in the atlas: the frames, less the ones a loop folds into the first.
    pub fn tiles(&self) -> usize {
        self.frames()
            .len()
            .saturating_sub(self.loop_frames as usize)
    }

    /// The flipbook `--flipbook` adds: frames `frames` (every k-th, so that at most 64
    /// tiles), in a near-square layout of 256² tiles, with `image`'s look.
    pub fn shortcut(render: RenderParams, include_particles: bool, frames: (i64, i64)) -> Self {
        let n = (frames.1 - frames.0 + 1).max(1);
        let step = (n + 63) / 64;
        let tiles = ((n + step - 1) / step) as u32;
        let (columns, rows) = layout(tiles);
        Self {
            node: "--flipbook".into(),
            name: "flipbook".into(),
            render,
            include_particles,
            first: frames.0,
            last: frames.1,
            step,
            columns,
            rows,
            tile: (256, 256),
            exr: false,
            premultiplied: false,
            samples: 4,
            motion: true,
            emissive: true,
            normals: false,
            loop_frames: 0,
            margin: 0.05,
            solids: false,
        }
    }
}

/// The near-square atlas layout for `tiles` tiles: (columns, rows), columns ≥ rows.
pub fn layout(tiles: u32) -> (u32, u32) {
    let columns = (f64::from(tiles.max(1)).sqrt().ceil() as u32).max(1);
    (columns, tiles.max(1).div_ceil(columns))
}

/// A volume sequence to write each frame.
#[derive(Debug, Clone, PartialEq)]
pub struct VolumeOutput {
    pub node: String,
    /// File stem: volumes/<name>.<frame:04>.vdb (or <name>_<channel>.<frame:04>.vol).
    pub name: String,
    pub format: VolumeFormat,
    /// Density-like grids in half precision (VDB).
    pub half: bool,
    /// Density-like voxels at or below this are inactive (VDB).
    pub clip: Clip,
    /// Compression and up axis (VDB).
    pub storage: Storage,
    /// Grid channels written beside the density (each as its own grid or file).
    pub channels: Vec<Channel>,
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
            half: true,
            clip: Clip::Relative(1e-4),
            storage: Storage::default(),
            channels: CHANNELS
                .iter()
                .filter(|c| c.export != Export::No)
                .map(|c| c.channel)
                .collect(),
            velocity: true,
            include_particles: true,
        }
    }
}

/// A graph whose outputs have keyed parameters (a camera, an exposure), recompiled once
/// a frame for its outputs (`Executor::step`).
#[derive(Debug, Clone, PartialEq)]
pub struct Animation {
    pub graph: Graph,
    pub file: String,
    pub scale: f32,
}

/// The compiled graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Set where the outputs' parameters are keyed: the graph to evaluate at each frame.
    pub animation: Option<std::sync::Arc<Animation>>,
    /// Set where simulation parameters are keyed: what the solver evaluates at every
    /// grid step and particle substep.
    pub tracks: Option<std::sync::Arc<crate::tracks::Tracks>>,
    /// Ids of the bypassed nodes.
    pub bypassed: Vec<String>,
    /// Every keyed parameter with its keys, as `gasfx check` lists them.
    pub keyed: Vec<String>,
    pub name: String,
    pub setup: SimulationSetup,
    pub images: Vec<ImageOutput>,
    pub volumes: Vec<VolumeOutput>,
    pub flipbooks: Vec<FlipbookOutput>,
    pub stats_file: String,
    pub frames: (i64, i64),
    /// Node ids feeding each solver stage, for the printed schedule.
    pub emitters: Vec<String>,
    pub chain: Vec<String>,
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
        if !self.bypassed.is_empty() {
            let _ = writeln!(o, "bypassed: {}", self.bypassed.join(", "));
        }
        for k in &self.keyed {
            let _ = writeln!(o, "keyed {k}");
        }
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
        let forces: Vec<&str> = s.forces.iter().map(|f| f.name()).collect();
        let _ = writeln!(
            o,
            "  1. grid sources: {} injection, {} divergence{}",
            s.sources.len(),
            s.divergence_sources.len(),
            if forces.is_empty() {
                String::new()
            } else {
                format!("; force fields: {}", forces.join(", "))
            }
        );
        self.describe_combustion(&mut o);
        self.describe_particles(&mut o);
        self.describe_grid_and_outputs(&mut o);
        o
    }

    fn describe_combustion(&self, o: &mut String) {
        if let Some(c) = &self.setup.grid.combustion {
            let _ = writeln!(
                o,
                "     combustion on the grid and the particles: fuel burns at >= {} K (rate {}/s) into heat {} K, smoke {}, soot {}, flame {} (lifetime {} s), expansion {} per fuel; channels {}",
                c.ignition,
                c.burn_rate,
                c.heat,
                c.smoke,
                c.soot,
                c.flame,
                c.flame_lifetime,
                c.expansion,
                CHANNELS
                    .iter()
                    .filter(|c| c.presence == Presence::Fire)
                    .map(|c| c.name)
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }

    fn describe_particles(&self, o: &mut String) {
        let s = &self.setup;
        let gp = &s.grid;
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
                    "       [density & radius (r0 {} m) -> SPH forces (kp {}, viscosity {}){} -> leap-frog -> collide{}] x stable iterations -> emit (continuous in time){}",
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
    }

    fn describe_grid_and_outputs(&self, o: &mut String) {
        let s = &self.setup;
        let gp = &s.grid;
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
                v.channels
                    .iter()
                    .map(|c| format!(", {}", c.name()))
                    .collect::<String>(),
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
        for f in &self.flipbooks {
            let _ = writeln!(
                o,
                "  5. merge -> render frames {}-{} every {} into a {}x{} atlas of {}x{} tiles -> flipbooks/{}.{}{}{}{}",
                f.first,
                f.last,
                f.step,
                f.columns,
                f.rows,
                f.tile.0,
                f.tile.1,
                f.name,
                if f.exr { "exr" } else { "png" },
                if f.motion { ", _motion.png" } else { "" },
                if f.emissive { ", _emissive.png" } else { "" },
                if f.normals { ", _normal.png" } else { "" },
            );
        }
        let _ = writeln!(o, "  6. stats -> {}", self.stats_file);
    }
}
