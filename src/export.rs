//! Files a run leaves behind: PNG and EXR frames, the stats JSON lines, all written atomically
//! (a temporary file in the same folder, then a rename), so a reader never sees half a
//! file and a crash never damages an earlier complete one.

use crate::sim::FrameReport;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Fault injection for tests: with `GASFX_TEST_FAIL_WRITES=TEXT` in the environment,
/// every atomic write of a file whose name contains TEXT fails halfway with "no space
/// left on device", as a full disk would (the tests check what a full disk leaves
/// behind). Read once.
fn injected_failure(path: &Path) -> bool {
    static PATTERN: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();
    PATTERN
        .get_or_init(|| {
            std::env::var("GASFX_TEST_FAIL_WRITES")
                .ok()
                .filter(|p| !p.is_empty())
        })
        .as_ref()
        .is_some_and(|p| {
            path.file_name()
                .is_some_and(|n| n.to_string_lossy().contains(p.as_str()))
        })
}

/// Writes `bytes` to `path` atomically; an error names the file.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    atomic_write_with(path, |w| w.write_all(bytes))
}

/// `atomic_write` of what `fill` writes (through a buffer), for files made as they are
/// written rather than from a copy in memory (a large checkpoint).
pub fn atomic_write_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    write_atomically(path, fill)
        .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))
}

fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = tempfile::Builder::new()
        .prefix(".gasfx-")
        .suffix(".tmp")
        .tempfile_in(dir)?;
    {
        let mut w = std::io::BufWriter::with_capacity(1 << 20, tmp.as_file_mut());
        if injected_failure(path) {
            // a disk that fills up part-way: some of the file, then the error (the
            // temporary file is removed when `tmp` drops, as after a real failure)
            let mut half = Vec::new();
            fill(&mut half)?;
            w.write_all(&half[..half.len() / 2])?;
            w.flush()?;
            return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
        }
        fill(&mut w)?;
        w.flush()?;
    }
    // temporary files are created 0600; outputs are for the farm's other users too
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.as_file().sync_data()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// Encodes an RGB image as PNG in memory and writes it atomically.
pub fn write_png(path: &Path, img: &image::RgbImage) -> std::io::Result<()> {
    let mut buf = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut buf), image::ImageFormat::Png)
        .map_err(std::io::Error::other)?;
    atomic_write(path, &buf)
}

/// `frames/<name>.<frame:04>.<ext>`, the naming farm tools expect.
pub fn frame_path(out: &Path, name: &str, frame: i64, ext: &str) -> PathBuf {
    out.join("frames").join(format!("{name}.{frame:04}.{ext}"))
}

/// An OpenEXR image in memory (the `exr` crate): linear half-float premultiplied RGBA
/// and, with `passes`, the layers `emission.{R,G,B}` and `direct.{R,G,B}` (half) and
/// the depth `Z` (32-bit float), in one part, zip-compressed.
pub fn exr_bytes(p: &crate::render::Passes, passes: bool) -> std::io::Result<Vec<u8>> {
    use exr::prelude::*;
    let (w, h) = (p.width as usize, p.height as usize);
    let half = |name: &str, v: Vec<f32>| {
        AnyChannel::new(
            name,
            FlatSamples::F16(v.into_iter().map(f16::from_f32).collect()),
        )
    };
    let comp = |i: usize| p.rgba.iter().map(|c| c[i]).collect::<Vec<f32>>();
    let mut channels = vec![
        half("R", comp(0)),
        half("G", comp(1)),
        half("B", comp(2)),
        half("A", comp(3)),
    ];
    if passes {
        for (layer, v) in [("emission", &p.emission), ("direct", &p.direct)] {
            for (a, c) in ["R", "G", "B"].iter().enumerate() {
                channels.push(half(
                    &format!("{layer}.{c}"),
                    v.iter().map(|x| x[a]).collect(),
                ));
            }
        }
        channels.push(AnyChannel::new("Z", FlatSamples::F32(p.depth.clone())));
    }
    let attributes = LayerAttributes {
        software_name: Some(Text::from(concat!("gasfx ", env!("CARGO_PKG_VERSION")))),
        ..Default::default()
    };
    let layer = Layer::new(
        (w, h),
        attributes,
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(channels)),
    );
    let mut buf = std::io::Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut buf)
        .map_err(std::io::Error::other)?;
    Ok(buf.into_inner())
}

/// 64-bit hash of the density's bits (xxh3), as 16 hex digits.
pub fn density_hash(density: &[f32]) -> String {
    let bytes: Vec<u8> = density
        .iter()
        .flat_map(|v| v.to_bits().to_le_bytes())
        .collect();
    format!("{:016x}", xxhash_rust::xxh3::xxh3_64(&bytes))
}

/// The stats.jsonl record of one frame.
pub fn stats_record(r: &FrameReport, render_seconds: f64, hash: &str) -> serde_json::Value {
    let stages: serde_json::Map<String, serde_json::Value> = r
        .stages
        .iter()
        .map(|(n, s)| (n.clone(), serde_json::json!(s)))
        .collect();
    let mut rec = serde_json::json!({
        "frame": r.frame,
        "time": r.time,
        "particles": r.particles,
        "emitted": r.emitted,
        "converted": r.converted,
        "lost": r.lost,
        "cells": r.cells,
        "window": r.window,
        "grid_bytes": r.grid_bytes,
        "smoke_total": r.smoke_total,
        "kinetic_energy": r.kinetic_energy,
        "momentum": r.momentum,
        "max_divergence": r.max_divergence,
        "pressure_iterations": r.pressure_iterations,
        "sph_iterations": r.sph_iterations,
        "sph_capped": r.sph_capped,
        "cancelled_expansion": r.cancelled_expansion,
        "solid_covered": r.solid_covered,
        "solid_stranded": r.solid_stranded,
        "solid_budget": r.solid_budget,
        "pressure_residual": r.pressure_residual,
        "sph_seconds": r.sph_seconds,
        "grid_seconds": r.grid_seconds,
        "render_seconds": render_seconds,
        "density_hash": hash,
        "stages": stages,
    });
    if r.held_cells > 0 {
        // a window's tiles held at the far field (`window::tiles_requested`) only
        rec["held_cells"] = serde_json::json!(r.held_cells);
    }
    rec
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn hash_depends_on_every_bit() {
        let a = vec![0.0f32, 1.0, 2.0];
        let mut b = a.clone();
        b[2] = f32::from_bits(b[2].to_bits() ^ 1);
        assert_ne!(density_hash(&a), density_hash(&b));
        assert_eq!(density_hash(&a), density_hash(&a.clone()));
        assert_eq!(
            frame_path(Path::new("o"), "beauty", 7, "png"),
            Path::new("o/frames/beauty.0007.png")
        );
    }
}
