//! Render caches: per frame, only what the outputs draw, so that render tasks need no
//! full simulation state. The merged output field of every channel present (density,
//! temperature, and with combustion fuel, flame and soot: `sim::channels::CHANNELS`
//! order, under their merged names), the solid cells, and only where an output asks for
//! them the grid's own channels (`grid.<name>`, for an output that leaves the particles
//! out) and the face velocities (a VDB with `vel`).
//!
//! File layout (little endian): magic `GASFXRC3`, u32 header length, header JSON (frame,
//! setup hash, cells, the window they cover, the fields in order), then per field (and
//! last the solids) a u32 length and the lz4 block (`lz4_flex`) of its raw values (f32;
//! the solids as bytes), then the xxh3-64 of everything before it. A block per field,
//! so that a render task decompresses each straight into its field, all in parallel
//! (one block for all, `GASFXRC2`, took a buffer the size of every field and a copy
//! out of it: 34 % of a small render's time, mostly fresh pages). Like checkpoints they
//! are read only by the gasfx build that wrote them.

use crate::checkpoint::{CheckpointError, cache_dir, frames_named, open, setup_hash};
use crate::schedule::{Schedule, VolumeFormat};
use crate::sim::Simulation;
use crate::sim::channels::{Channel, Channels};
use crate::sim::grid::Merged;
use crate::sim::window::Window;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"GASFXRC3";
/// Render caches of earlier gasfx builds: refused as written for another version.
const OLD_MAGICS: [&[u8; 8]; 1] = [b"GASFXRC2"];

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
    let values: Vec<&[f32]> = names
        .iter()
        .map(|n| match n.as_str() {
            "u" => &sim.grid.u[..],
            "v" => &sim.grid.v[..],
            "w" => &sim.grid.w[..],
            other => match Channel::merged_named(other) {
                Some(c) => &m.fields[c][..],
                None => {
                    &sim.grid.scalars[grid_channel(other).expect("fields() names channels")][..]
                }
            },
        })
        .collect();
    // every field's block at once, then the solids'
    let mut blocks: Vec<Vec<u8>> = values
        .par_iter()
        .map(|v| lz4_flex::block::compress(&le_bytes(v)))
        .collect();
    blocks.push(lz4_flex::block::compress(&sim.grid.solid));
    let head = serde_json::to_vec(&Header {
        frame: sim.frame,
        setup_hash: setup_hash(sim.identity()),
        cells: sim.grid.dims.len(),
        window: *sim.window(),
        fields: names,
    })
    .expect("header serialises");
    let mut buf =
        Vec::with_capacity(16 + head.len() + blocks.iter().map(|b| b.len() + 4).sum::<usize>());
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&(head.len() as u32).to_le_bytes());
    buf.extend_from_slice(&head);
    for b in &blocks {
        buf.extend_from_slice(&(b.len() as u32).to_le_bytes());
        buf.extend_from_slice(b);
    }
    let sum = xxhash_rust::xxh3::xxh3_64(&buf);
    buf.extend_from_slice(&sum.to_le_bytes());
    buf
}

/// Writes the cache `buf` (from [`bytes`]) of `frame` atomically (`gasfx run` makes it
/// after the frame and writes it on its writer thread).
pub fn write_bytes(out: &Path, frame: i64, buf: &[u8]) -> std::io::Result<PathBuf> {
    let path = path_for(out, frame);
    std::fs::create_dir_all(cache_dir(out))?;
    crate::export::atomic_write(&path, buf)?;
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
    let mismatch = || CheckpointError::Mismatch {
        path: path.to_path_buf(),
        cache: cache_dir(
            path.parent()
                .and_then(Path::parent)
                .unwrap_or(Path::new(".")),
        ),
    };
    if buf.len() >= 8 && OLD_MAGICS.iter().any(|m| &buf[..8] == *m) {
        return Err(mismatch());
    }
    let (header, mut packed): (Header, &[u8]) = open(&buf, MAGIC, "render cache", path)?;
    let window = header.window;
    if header.setup_hash != setup_hash(sim.identity())
        || !sim.takes_window(&window)
        || header.cells != window.dims.len()
    {
        return Err(mismatch());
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
    let wd = window.dims;
    let n = wd.len();
    // each field's block (a length, then lz4) and its length in values
    let mut blocks: Vec<(&[u8], usize)> = Vec::with_capacity(header.fields.len() + 1);
    for name in &header.fields {
        let len = match name.as_str() {
            "u" => wd.face(0).len(),
            "v" => wd.face(1).len(),
            "w" => wd.face(2).len(),
            _ => n,
        };
        blocks.push((
            next_block(&mut packed).ok_or_else(|| bad("payload cut short"))?,
            len,
        ));
    }
    let solid_block = next_block(&mut packed).ok_or_else(|| bad("solids missing"))?;
    if !packed.is_empty() {
        return Err(bad("trailing bytes"));
    }
    let values: Vec<Vec<f32>> = blocks
        .into_par_iter()
        .map(|(block, len)| unpack_f32(block, len))
        .collect::<Option<_>>()
        .ok_or_else(|| bad("a field's block is corrupted"))?;
    let mut solid = vec![0u8; n];
    if lz4_flex::block::decompress_into(solid_block, &mut solid).ok() != Some(n) {
        return Err(bad("the solids' block is corrupted"));
    }
    let mut merged = Merged {
        fields: Channels::with(0, |s| sim.grid.scalars.has(s.channel)),
    };
    let mut grid = Vec::new();
    let mut faces = Vec::new();
    for (name, v) in header.fields.iter().zip(values) {
        match name.as_str() {
            "u" | "v" | "w" => faces.push(v),
            other => match Channel::merged_named(other) {
                Some(c) => merged.fields[c] = v,
                None => grid.push((grid_channel(other).ok_or_else(|| bad("unknown field"))?, v)),
            },
        }
    }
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

/// `v` as little-endian bytes (on a little-endian machine the values themselves, without
/// a copy): render caches' and checkpoints' payloads.
pub(crate) fn le_bytes(v: &[f32]) -> std::borrow::Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        std::borrow::Cow::Borrowed(bytemuck::cast_slice(v))
    } else {
        std::borrow::Cow::Owned(v.iter().flat_map(|x| x.to_le_bytes()).collect())
    }
}

/// The next block of a payload (a u32 length, then that many bytes), advancing it; None
/// if it is cut short (a corrupted length never reads past the payload).
fn next_block<'b>(payload: &mut &'b [u8]) -> Option<&'b [u8]> {
    let len = u32::from_le_bytes(payload.get(..4)?.try_into().ok()?) as usize;
    let block = payload.get(4..4usize.checked_add(len)?)?;
    *payload = &payload[4 + len..];
    Some(block)
}

/// `len` values from an lz4 block of their little-endian bytes, decompressed straight
/// into them; None unless it holds exactly that many.
fn unpack_f32(block: &[u8], len: usize) -> Option<Vec<f32>> {
    let mut v = vec![0.0f32; len];
    let out: &mut [u8] = bytemuck::cast_slice_mut(&mut v);
    (lz4_flex::block::decompress_into(block, out).ok()? == out.len()).then_some(())?;
    if cfg!(target_endian = "big") {
        for x in &mut v {
            *x = f32::from_bits(u32::from_le(x.to_bits()));
        }
    }
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_comes_back_from_its_block_bit_for_bit_and_a_bad_block_is_refused() {
        let v: Vec<f32> = (0..5000)
            .map(|i| if i % 7 == 0 { (i as f32).sin() } else { 0.0 })
            .chain([f32::MIN_POSITIVE, -0.0, 1e-40])
            .collect();
        let block = lz4_flex::block::compress(&le_bytes(&v));
        let back = unpack_f32(&block, v.len()).expect("its own block");
        assert!(back.iter().zip(&v).all(|(a, b)| a.to_bits() == b.to_bits()));
        // a block of another length, or cut short, is refused, not read past
        assert!(unpack_f32(&block, v.len() + 1).is_none());
        assert!(unpack_f32(&block, v.len() - 1).is_none());
        assert!(unpack_f32(&block[..block.len() / 2], v.len()).is_none());
        // a block's length beyond the payload is refused
        let mut payload: Vec<u8> = (block.len() as u32 + 1).to_le_bytes().to_vec();
        payload.extend_from_slice(&block);
        assert!(next_block(&mut payload.as_slice()).is_none());
        payload[..4].copy_from_slice(&(block.len() as u32).to_le_bytes());
        let mut rest = payload.as_slice();
        assert_eq!(next_block(&mut rest), Some(&block[..]));
        assert!(rest.is_empty());
        assert!(next_block(&mut rest).is_none());
    }
}
