//! Render caches: per frame, only what the outputs draw, so that render tasks need no
//! full simulation state. The merged output field of every channel present (density,
//! temperature, and with combustion fuel, flame and soot: `sim::channels::CHANNELS`
//! order, under their merged names), the solid cells, and only where an output asks for
//! them the grid's own channels (`grid.<name>`, for an output that leaves the particles
//! out) and the face velocities (a VDB with `vel`).
//!
//! File layout (little endian): magic `GASFXRC2`, u32 header length, header JSON (frame,
//! setup hash, cells, the window they cover, the fields in order), the lz4 block (`lz4_flex`, size prepended) of
//! the fields' raw values (f32; the solids as bytes), then the xxh3-64 of everything
//! before it. Like checkpoints they are read only by the gasfx build that wrote them.

use crate::checkpoint::{CheckpointError, cache_dir, frames_named, open, setup_hash, take_f32};
use crate::schedule::{Schedule, VolumeFormat};
use crate::sim::Simulation;
use crate::sim::channels::{Channel, Channels};
use crate::sim::grid::Merged;
use crate::sim::window::Window;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"GASFXRC2";

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    frame: i64,
    setup_hash: String,
    cells: usize,
    /// The part of the box the fields cover (a sparse simulation's window).
    window: Window,
    /// Field names in payload order; `solid` (bytes) is always last.
    fields: Vec<String>,
}

pub fn path_for(out: &Path, frame: i64) -> PathBuf {
    cache_dir(out).join(format!("render.{frame:04}.gfxr"))
}

/// The fields the render cache of `frame` in `out` holds (None: no readable cache).
pub fn fields_on_disk(out: &Path, frame: i64) -> Option<Vec<String>> {
    let path = path_for(out, frame);
    let buf = std::fs::read(&path).ok()?;
    let (header, _): (Header, &[u8]) = open(&buf, MAGIC, "render cache", &path).ok()?;
    Some(header.fields)
}

/// Frames that have a render cache in `out`, ascending.
pub fn frames_on_disk(out: &Path) -> Vec<i64> {
    frames_named(out, "render.", ".gfxr")
}

/// The fields a schedule's outputs draw for a simulation with the grid channels `grid`,
/// in payload order (the solids follow).
fn fields(s: &Schedule, grid: &Channels) -> Vec<String> {
    let present = || grid.iter().map(|(c, _)| c);
    let mut f: Vec<String> = present().map(|c| c.merged_name.to_string()).collect();
    let grid_only = s.images.iter().any(|i| !i.include_particles)
        || s.volumes.iter().any(|v| !v.include_particles)
        || s.flipbooks.iter().any(|f| !f.include_particles);
    if grid_only {
        f.extend(present().map(|c| format!("grid.{}", c.name)));
    }
    // a VDB's `vel`, a flipbook's motion vectors and motion blur read the velocity
    if s.volumes
        .iter()
        .any(|v| v.velocity && v.format == VolumeFormat::Vdb)
        || s.flipbooks.iter().any(|f| f.motion)
        || s.images.iter().any(|i| i.render.shutter > 0.0)
    {
        f.extend(["u", "v", "w"].map(String::from));
    }
    f
}

fn grid_channel(name: &str) -> Option<Channel> {
    Channel::named(name.strip_prefix("grid.")?)
}

/// The cache of the simulation's current frame, for the outputs of `schedule`, in memory.
pub fn bytes(schedule: &Schedule, sim: &Simulation) -> Vec<u8> {
    let m = sim.merged();
    let names = fields(schedule, &sim.grid.scalars);
    let mut raw = Vec::new();
    for n in &names {
        let v: &[f32] = match n.as_str() {
            "u" => &sim.grid.u,
            "v" => &sim.grid.v,
            "w" => &sim.grid.w,
            other => match Channel::merged_named(other) {
                Some(c) => &m.fields[c],
                None => &sim.grid.scalars[grid_channel(other).expect("fields() names channels")],
            },
        };
        for x in v {
            raw.extend_from_slice(&x.to_le_bytes());
        }
    }
    raw.extend_from_slice(&sim.grid.solid);
    let head = serde_json::to_vec(&Header {
        frame: sim.frame,
        setup_hash: setup_hash(sim.identity()),
        cells: sim.grid.dims.len(),
        window: *sim.window(),
        fields: names,
    })
    .expect("header serialises");
    let mut buf = Vec::with_capacity(raw.len() / 4);
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&(head.len() as u32).to_le_bytes());
    buf.extend_from_slice(&head);
    buf.extend_from_slice(&lz4_flex::compress_prepend_size(&raw));
    let sum = xxhash_rust::xxh3::xxh3_64(&buf);
    buf.extend_from_slice(&sum.to_le_bytes());
    buf
}

/// Writes the current frame's cache atomically.
pub fn write(out: &Path, schedule: &Schedule, sim: &Simulation) -> std::io::Result<PathBuf> {
    let path = path_for(out, sim.frame);
    std::fs::create_dir_all(cache_dir(out))?;
    crate::export::atomic_write(&path, &bytes(schedule, sim))?;
    Ok(path)
}

/// Loads a cache into the executor so that its outputs draw that frame; refuses one of
/// another graph, resolution or version, and anything corrupted.
pub fn restore(
    path: &Path,
    schedule: &Schedule,
    sim: &mut Simulation,
) -> Result<i64, CheckpointError> {
    let bad = |m: &str| CheckpointError::Invalid {
        path: path.to_path_buf(),
        message: m.to_string(),
    };
    let buf = std::fs::read(path).map_err(|e| CheckpointError::Io(path.to_path_buf(), e))?;
    let (header, packed): (Header, &[u8]) = open(&buf, MAGIC, "render cache", path)?;
    let window = header.window;
    if header.setup_hash != setup_hash(sim.identity())
        || !sim.takes_window(&window)
        || header.cells != window.dims.len()
    {
        return Err(CheckpointError::Mismatch {
            path: path.to_path_buf(),
            cache: cache_dir(
                path.parent()
                    .and_then(Path::parent)
                    .unwrap_or(Path::new(".")),
            ),
        });
    }
    // a cache may hold more than these outputs draw (a render with fewer outputs than
    // the run), never less
    if let Some(missing) = fields(schedule, &sim.grid.scalars)
        .into_iter()
        .find(|f| !header.fields.contains(f))
    {
        return Err(bad(&format!(
            "holds no `{missing}`, which this graph's outputs draw and the simulation run's did not: simulate again with these outputs (`gasfx run`)"
        )));
    }
    let raw =
        lz4_flex::decompress_size_prepended(packed).map_err(|e| bad(&format!("payload: {e}")))?;
    let mut rest = raw.as_slice();
    let mut take = |n: usize| take_f32(&mut rest, n).ok_or_else(|| bad("payload cut short"));
    let wd = window.dims;
    let n = wd.len();
    let mut merged = Merged {
        fields: Channels::with(0, |s| sim.grid.scalars.has(s.channel)),
    };
    let mut grid = Vec::new();
    let mut faces = Vec::new();
    for name in &header.fields {
        match name.as_str() {
            "u" => faces.push(take(wd.face(0).len())?),
            "v" => faces.push(take(wd.face(1).len())?),
            "w" => faces.push(take(wd.face(2).len())?),
            other => match Channel::merged_named(other) {
                Some(c) => merged.fields[c] = take(n)?,
                None => grid.push((
                    grid_channel(other).ok_or_else(|| bad("unknown field"))?,
                    take(n)?,
                )),
            },
        }
    }
    if rest.len() != n {
        return Err(bad("solids missing or trailing bytes"));
    }
    let solid = rest.to_vec();
    sim.restore_window(window, header.frame);
    sim.grid.solid = solid;
    for (c, v) in grid {
        sim.grid.scalars[c] = v;
    }
    if let Ok([u, v, w]) = <[Vec<f32>; 3]>::try_from(faces) {
        (sim.grid.u, sim.grid.v, sim.grid.w) = (u, v, w);
    }
    sim.frame = header.frame;
    sim.set_merged(merged);
    Ok(header.frame)
}
