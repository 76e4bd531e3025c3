//! Checkpoints: the full simulation state after a frame (grid fields, particles, emitter
//! random-number state, frame number, a hash of the compiled setup), written atomically
//! under `DIR/cache/`, verified by checksum on load, and refused when they come from a
//! different graph, resolution or program version.
//!
//! File layout (little endian): magic `GASFXCK6`, u32 header length, header JSON (with
//! the names of the grid's channels present and the window the state covers), the raw f32 payload (grid u, v, w,
//! pressure, then each channel present in `sim::channels::CHANNELS` order, then a sparse
//! window's far air (its coarse u, v, w, where the header says so); particle x, v,
//! density, ref_density, radius, temperature, age, ambient, then the channels they carry
//! (also in `CHANNELS` order, named in the header): the order of `Particles::scalars`),
//! then the xxh3-64 of everything before it. A file of an earlier layout (`GASFXCK1` to
//! `GASFXCK5`)
//! is refused as another version's, not skipped as corrupt. The
//! format is ours because it is only ever read back by the same gasfx build; volumes for
//! other programs go through the VDB/Mitsuba writers.

use crate::sim::emitter::Emitter;
use crate::sim::sph;
use crate::sim::window::Window;
use crate::sim::{Simulation, SimulationSetup};
use glam::Vec3;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

const MAGIC: &[u8; 8] = b"GASFXCK6";
/// The layouts before the channel list and the particles' `ambient` (1), and before
/// the fire channels and the particles' fuel and flame (2), before the window (3), and
/// before the particles carried only the channels of their simulation, soot among them (4),
/// and before a sparse window's far air (5).
const OLD_MAGICS: [&[u8; 8]; 5] = [
    b"GASFXCK1",
    b"GASFXCK2",
    b"GASFXCK3",
    b"GASFXCK4",
    b"GASFXCK5",
];

#[derive(Debug, Error)]
pub enum CheckpointError {
    #[error("checkpoint {path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(
        "checkpoint {path} was written for a different graph, resolution or gasfx version; it was not used (delete {cache} or choose another --out to start over)"
    )]
    Mismatch { path: PathBuf, cache: PathBuf },
    #[error("checkpoint {0}: {1}")]
    Io(PathBuf, std::io::Error),
}

#[derive(Serialize, Deserialize)]
struct Header {
    program: String,
    setup_hash: String,
    frame: i64,
    cells: usize,
    particles: usize,
    /// The grid's channels, in the order their values follow the pressure.
    channels: Vec<String>,
    /// The channels the particles carry, in the order their values follow `ambient`.
    particle_channels: Vec<String>,
    rngs: Vec<Pcg64Mcg>,
    /// The part of the box the state covers (a sparse simulation's window; the whole
    /// box otherwise).
    window: Window,
    /// Whether the far air's coarse velocity (`grid::FarField`) follows the channels.
    far: bool,
}

/// Identifies the simulation a checkpoint belongs to: every solver parameter, the
/// resolution and the program version (render settings are not part of it).
pub fn setup_hash(setup: &SimulationSetup) -> String {
    let text = format!("gasfx {} {:?}", env!("CARGO_PKG_VERSION"), setup);
    format!("{:016x}", xxhash_rust::xxh3::xxh3_64(text.as_bytes()))
}

pub fn cache_dir(out: &Path) -> PathBuf {
    out.join("cache")
}

pub fn path_for(out: &Path, frame: i64) -> PathBuf {
    cache_dir(out).join(format!("state.{frame:04}.gfxc"))
}

/// A writer that hashes (xxh3-64) what passes through it: the checksum of a file written
/// as it is made, the same as `xxh3_64` of the whole.
struct Hashing<W> {
    inner: W,
    hash: xxhash_rust::xxh3::Xxh3,
}

impl<W: std::io::Write> std::io::Write for Hashing<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hash.update(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// The values' little-endian bytes into `w`.
fn put_f32(w: &mut impl std::io::Write, v: &[f32]) -> std::io::Result<()> {
    w.write_all(&crate::render_cache::le_bytes(v))
}

fn put_vec3(w: &mut impl std::io::Write, v: &[Vec3]) -> std::io::Result<()> {
    // (glam's Vec3 is three packed f32)
    let flat: &[f32] = bytemuck::cast_slice(v);
    put_f32(w, flat)
}

/// Writes the state after the current frame; returns the file written. The file is made
/// as it is written, with no copy of the state in memory (a 256³ window's is 125 MB).
pub fn write(out: &Path, sim: &Simulation) -> std::io::Result<PathBuf> {
    std::fs::create_dir_all(cache_dir(out))?;
    let path = path_for(out, sim.frame);
    crate::export::atomic_write_with(&path, |w| emit(sim, w))?;
    Ok(path)
}

/// Writes the checkpoint `buf` (from [`bytes`]) of `frame` atomically.
pub fn write_bytes(out: &Path, frame: i64, buf: &[u8]) -> std::io::Result<PathBuf> {
    std::fs::create_dir_all(cache_dir(out))?;
    let path = path_for(out, frame);
    crate::export::atomic_write(&path, buf)?;
    Ok(path)
}

/// The checkpoint of `sim`'s current frame, in memory.
pub fn bytes(sim: &Simulation) -> std::io::Result<Vec<u8>> {
    let mut buf = Vec::with_capacity(size(sim));
    emit(sim, &mut buf)?;
    Ok(buf)
}

/// The header of `sim`'s checkpoint.
fn header(sim: &Simulation) -> Header {
    let (g, ps) = (&sim.grid, &sim.particles);
    Header {
        program: env!("CARGO_PKG_VERSION").into(),
        setup_hash: setup_hash(sim.identity()),
        frame: sim.frame,
        cells: g.dims.len(),
        particles: ps.len(),
        channels: g.scalars.iter().map(|(c, _)| c.name.to_string()).collect(),
        particle_channels: ps.carried.iter().map(|(c, _)| c.name.to_string()).collect(),
        rngs: sim.emitters.iter().map(|e| e.rng.clone()).collect(),
        window: *sim.window(),
        far: sim.far_velocity().is_some(),
    }
}

/// Bytes of `sim`'s checkpoint, about (its header's length aside, within a few hundred).
pub fn size(sim: &Simulation) -> usize {
    let (g, ps) = (&sim.grid, &sim.particles);
    let far: usize = sim
        .far_velocity()
        .map_or(0, |f| f.iter().map(|v| v.len()).sum());
    1024 + 4
        * (g.u.len()
            + g.v.len()
            + g.w.len()
            + (1 + g.scalars.count()) * g.dims.len()
            + far
            + (2 * 3 + ps.scalars().len()) * ps.len())
}

/// `sim`'s checkpoint into `w`, in the layout of the module's doc, the checksum last.
fn emit(sim: &Simulation, w: &mut dyn std::io::Write) -> std::io::Result<()> {
    let (g, ps) = (&sim.grid, &sim.particles);
    let head = serde_json::to_vec(&header(sim)).map_err(std::io::Error::other)?;
    let mut w = Hashing {
        inner: w,
        hash: xxhash_rust::xxh3::Xxh3::new(),
    };
    w.write_all(MAGIC)?;
    w.write_all(&(head.len() as u32).to_le_bytes())?;
    w.write_all(&head)?;
    for f in [&g.u, &g.v, &g.w, &g.pressure] {
        put_f32(&mut w, f)?;
    }
    for (_, f) in g.scalars.iter() {
        put_f32(&mut w, f)?;
    }
    for f in sim.far_velocity().into_iter().flatten() {
        put_f32(&mut w, f)?;
    }
    put_vec3(&mut w, &ps.x)?;
    put_vec3(&mut w, &ps.v)?;
    for f in ps.scalars() {
        put_f32(&mut w, f)?;
    }
    let sum = w.hash.digest();
    w.inner.write_all(&sum.to_le_bytes())
}

/// Reads `path` into `sim` (built from the same setup). Nothing is changed on error.
pub fn restore(path: &Path, sim: &mut Simulation) -> Result<i64, CheckpointError> {
    let buf = std::fs::read(path).map_err(|e| CheckpointError::Io(path.to_path_buf(), e))?;
    restore_bytes(&buf, path, sim)
}

/// The header and payload of a file of ours laid out as magic, u32 header length,
/// header JSON, payload, xxh3-64 of all before it (checkpoints and render caches);
/// refuses a wrong magic, a failed checksum and a bad header with the reason.
pub(crate) fn open<'b, H: serde::de::DeserializeOwned>(
    buf: &'b [u8],
    magic: &[u8; 8],
    what: &str,
    path: &Path,
) -> Result<(H, &'b [u8]), CheckpointError> {
    let bad = |m: &str| CheckpointError::Invalid {
        path: path.to_path_buf(),
        message: m.to_string(),
    };
    if buf.len() < 20 || &buf[..8] != magic {
        return Err(bad(&format!("not a gasfx {what}")));
    }
    let (body, tail) = buf.split_at(buf.len() - 8);
    let sum = u64::from_le_bytes(tail.try_into().expect("8 bytes"));
    if xxhash_rust::xxh3::xxh3_64(body) != sum {
        return Err(bad("checksum mismatch (truncated or corrupted)"));
    }
    let hlen = u32::from_le_bytes(body[8..12].try_into().expect("4 bytes")) as usize;
    let head = body
        .get(12..12usize.saturating_add(hlen))
        .ok_or_else(|| bad("header cut short"))?;
    let header = serde_json::from_slice(head).map_err(|e| bad(&format!("header: {e}")))?;
    Ok((header, &body[12 + hlen..]))
}

/// The next `n` little-endian f32 of `payload`, advancing it; None if there are fewer
/// (a corrupted count never overflows: anything beyond the payload is refused).
pub(crate) fn take_f32(payload: &mut &[u8], n: usize) -> Option<Vec<f32>> {
    let bytes = n.checked_mul(4).filter(|&b| b <= payload.len())?;
    let (a, rest) = payload.split_at(bytes);
    *payload = rest;
    Some(
        a.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect(),
    )
}

/// `restore` of a checkpoint already in memory (`path` names it in errors). Any input is
/// either restored or refused with an error: the tests feed it millions of corrupted ones.
pub fn restore_bytes(
    buf: &[u8],
    path: &Path,
    sim: &mut Simulation,
) -> Result<i64, CheckpointError> {
    let bad = |m: &str| CheckpointError::Invalid {
        path: path.to_path_buf(),
        message: m.to_string(),
    };
    if buf.len() >= 8 && OLD_MAGICS.iter().any(|m| &buf[..8] == *m) {
        return Err(CheckpointError::Mismatch {
            path: path.to_path_buf(),
            cache: path.parent().unwrap_or(Path::new(".")).to_path_buf(),
        });
    }
    let (header, payload): (Header, &[u8]) = open(buf, MAGIC, "checkpoint", path)?;
    let window = header.window;
    if header.setup_hash != setup_hash(sim.identity())
        || !sim.takes_window(&window)
        || header.cells != window.dims.len()
        || header.rngs.len() != sim.emitters.len()
        || !header.channels.iter().map(String::as_str).eq(sim
            .grid
            .scalars
            .iter()
            .map(|(c, _)| c.name))
        || !header.particle_channels.iter().map(String::as_str).eq(sim
            .particles
            .carried
            .iter()
            .map(|(c, _)| c.name))
    {
        return Err(CheckpointError::Mismatch {
            path: path.to_path_buf(),
            cache: path.parent().unwrap_or(Path::new(".")).to_path_buf(),
        });
    }
    let mut payload = payload;
    let mut take = |n: usize| take_f32(&mut payload, n).ok_or_else(|| bad("payload cut short"));
    let wd = window.dims;
    let (nu, nv, nw, nc, np) = (
        wd.face(0).len(),
        wd.face(1).len(),
        wd.face(2).len(),
        wd.len(),
        header.particles,
    );
    let fields = [take(nu)?, take(nv)?, take(nw)?, take(nc)?];
    let mut scalars = sim.grid.scalars.clone();
    for (_, f) in scalars.iter_mut() {
        *f = take(nc)?;
    }
    let far = match (header.far, sim.far_lengths(&window)) {
        (true, Some(n)) => Some([take(n[0])?, take(n[1])?, take(n[2])?]),
        (false, None) => None,
        _ => return Err(bad("the far air does not match the window")),
    };
    let to_vec3 = |v: Vec<f32>| {
        v.chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect::<Vec<_>>()
    };
    let np3 = np
        .checked_mul(3)
        .ok_or_else(|| bad("particle count out of range"))?;
    let x = to_vec3(take(np3)?);
    let v = to_vec3(take(np3)?);
    let count = sim.particles.scalars().len();
    let mut rest = Vec::with_capacity(count);
    for _ in 0..count {
        rest.push(take(np)?);
    }
    if !payload.is_empty() {
        return Err(bad("trailing bytes"));
    }
    // A checksum only says the bytes are the ones written; what a run could never have
    // written (non-finite values, particles outside the domain or with an impossible
    // radius) is refused too, so a forged or miscomputed file cannot crash a resume.
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if !fields.iter().all(|f| finite(f))
        || !scalars.iter().all(|(_, f)| finite(f))
        || !far.iter().flatten().all(|f| finite(f))
    {
        return Err(bad("non-finite grid values"));
    }
    let gp = &sim.setup.grid;
    let (lo, hi) = (gp.origin - gp.dx, gp.origin + gp.extent() + gp.dx);
    let inside = |p: &Vec3| p.is_finite() && p.cmpge(lo).all() && p.cmple(hi).all();
    let r_max = sim.setup.sph.map_or(0.0, |sp| sph::max_radius(&sp)) * 1.001;
    if !x.iter().all(inside)
        || !v.iter().all(|v| v.is_finite())
        || !rest.iter().all(|f| finite(f))
        // rest[2] is the radius (the order of `Particles::scalars`)
        || !rest[2].iter().all(|&r| r > 0.0 && r <= r_max)
    {
        return Err(bad("particles with non-finite or out-of-range values"));
    }
    let [u, vv, w, pressure] = fields;
    // the step's lists by cell belong to the running window, not the restored one
    sim.grid.effective_pressure.clear();
    sim.grid.divergence_target.clear();
    sim.restore_window(window, header.frame);
    sim.set_far_velocity(far);
    let g = &mut sim.grid;
    (g.u, g.v, g.w, g.pressure, g.scalars) = (u, vv, w, pressure, scalars);
    let ps = &mut sim.particles;
    (ps.x, ps.v) = (x, v);
    for (f, values) in ps.scalars_mut().into_iter().zip(rest) {
        *f = values;
    }
    for (e, rng) in sim.emitters.iter_mut().zip(header.rngs) {
        *e = Emitter {
            params: e.params.clone(),
            rng,
        };
    }
    sim.frame = header.frame;
    sim.place_moving_solids();
    sim.rebuild_output();
    Ok(header.frame)
}

/// Frames that have a checkpoint file in `out`, ascending.
pub fn frames_on_disk(out: &Path) -> Vec<i64> {
    frames_named(out, "state.", ".gfxc")
}

/// Frames of the files `<prefix><frame><suffix>` in `out`'s cache, ascending.
pub(crate) fn frames_named(out: &Path, prefix: &str, suffix: &str) -> Vec<i64> {
    let mut v: Vec<i64> = std::fs::read_dir(cache_dir(out))
        .into_iter()
        .flatten()
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            name.strip_prefix(prefix)?
                .strip_suffix(suffix)?
                .parse()
                .ok()
        })
        .collect();
    v.sort_unstable();
    v
}

/// Which checkpoints to keep on disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Retention {
    /// The newest this many are always kept. Default 2.
    pub keep_last: usize,
    /// Also every frame divisible by this (0 = none). Default 10.
    pub keep_every: i64,
}

impl Default for Retention {
    fn default() -> Self {
        Self {
            keep_last: 2,
            keep_every: 10,
        }
    }
}

/// Deletes checkpoints the retention policy does not keep.
pub fn prune(out: &Path, r: Retention) -> std::io::Result<()> {
    let frames = frames_on_disk(out);
    let newest: Vec<i64> = frames.iter().rev().take(r.keep_last).copied().collect();
    for f in frames {
        let keep = newest.contains(&f) || (r.keep_every > 0 && f % r.keep_every == 0);
        if !keep {
            std::fs::remove_file(path_for(out, f))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Dims, GridParams, SimulationSetup};

    fn sim() -> Simulation {
        Simulation::new(SimulationSetup::grid_only(GridParams::new(
            Dims::new(4, 4, 4),
            0.1,
        )))
    }

    #[test]
    fn a_checkpoint_of_the_earlier_layout_is_refused_as_another_version() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = sim();
        s.grid.scalars[crate::sim::channels::Channel::Temperature][5] = 2.5;
        let path = write(dir.path(), &s).unwrap();
        // round trip first
        let mut back = sim();
        restore(&path, &mut back).unwrap();
        assert_eq!(back.grid.scalars, s.grid.scalars);
        // the same bytes under the old magic: refused, not skipped as corrupt
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[..8].copy_from_slice(b"GASFXCK1");
        std::fs::write(&path, &bytes).unwrap();
        match restore(&path, &mut sim()) {
            Err(CheckpointError::Mismatch { .. }) => {}
            other => panic!("{other:?}"),
        }
    }
}
