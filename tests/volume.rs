//! Volume export read back by an independent reader (vdb-rs) and checked against the
//! in-memory grid.

mod common;

use common::{assert_success, graph, run};
use gasfx::sim::Dims;
use gasfx::volume::{Channel, Placement, VdbGrid, vdb_bytes};
use glam::Vec3;
use std::collections::HashMap;
use std::io::Cursor;

fn blob(d: Dims) -> Vec<f32> {
    (0..d.len())
        .map(|c| {
            let (i, j, k) = d.ijk(c);
            let p = Vec3::new(i as f32 - 10.0, j as f32 - 14.0, k as f32 - 7.0);
            let v = (-p.length_squared() / 20.0).exp();
            if v > 1e-3 { v } else { 0.0 }
        })
        .collect()
}

fn read_back(bytes: Vec<u8>, name: &str) -> (HashMap<[i32; 3], f32>, vdb_rs::Grid<f32>) {
    let mut r = vdb_rs::VdbReader::new(Cursor::new(bytes)).expect("vdb-rs reads the header");
    let grid = r.read_grid::<f32>(name).expect("vdb-rs reads the grid");
    let mut voxels = HashMap::new();
    for (pos, v, level) in grid.iter() {
        assert!(level == vdb_rs::VdbLevel::Voxel, "no tiles are written");
        voxels.insert([pos.x as i32, pos.y as i32, pos.z as i32], v);
    }
    (voxels, grid)
}

#[test]
fn vdb_density_reads_back_exactly_and_conserves_the_total() {
    // dimensions that are not multiples of the 8³ leaves, and more than one leaf per axis
    let d = Dims::new(21, 30, 13);
    let p = Placement {
        dims: d,
        dx: 0.01,
        origin: Vec3::new(-0.1, 0.0, 0.2),
    };
    let density = blob(d);
    let temperature: Vec<f32> = density.iter().map(|x| 30.0 * x).collect();
    let vel: Vec<Vec3> = density.iter().map(|x| Vec3::new(*x, 2.0 * x, -x)).collect();
    let grids = [
        VdbGrid {
            name: "density",
            data: Channel::Scalar(&density),
        },
        VdbGrid {
            name: "temperature",
            data: Channel::Scalar(&temperature),
        },
        VdbGrid {
            name: "vel",
            data: Channel::Vector(&vel),
        },
    ];
    let bytes = vdb_bytes(&grids, &p, false);
    let mut r = vdb_rs::VdbReader::new(Cursor::new(bytes.clone())).unwrap();
    let mut names = r.available_grids();
    names.sort();
    assert_eq!(names, ["density", "temperature", "vel"]);
    let t = r.read_grid::<f32>("temperature").unwrap();
    assert!(t.iter().count() > 100);
    let (voxels, grid) = read_back(bytes, "density");
    let nonzero = density.iter().filter(|&&x| x != 0.0).count();
    assert_eq!(
        voxels.len(),
        nonzero,
        "every non-zero cell is an active voxel"
    );
    let mut sum = 0.0f64;
    for (c, v) in &voxels {
        let want = density[d.idx(c[0] as usize, c[1] as usize, c[2] as usize)];
        assert_eq!(*v, want, "voxel {c:?}");
        sum += *v as f64;
    }
    let total: f64 = density.iter().map(|&x| x as f64).sum();
    assert!((sum - total).abs() < 1e-9 * total);
    // the transform puts voxel centres at origin + (i + ½) dx
    match grid.transform {
        vdb_rs::Map::ScaleTranslateMap {
            translation,
            voxel_size,
            ..
        } => {
            let want = [-0.095, 0.005, 0.205];
            for a in 0..3 {
                assert!((voxel_size[a] - 0.01).abs() < 1e-8, "{voxel_size}");
                assert!((translation[a] - want[a]).abs() < 1e-7, "{translation}");
            }
        }
        other => panic!("unexpected transform {other:?}"),
    }
}

#[test]
fn vdb_half_precision_reads_back_within_half_float_accuracy() {
    let d = Dims::new(16, 16, 16);
    let p = Placement {
        dims: d,
        dx: 0.02,
        origin: Vec3::ZERO,
    };
    let density = blob(d);
    let bytes = vdb_bytes(
        &[VdbGrid {
            name: "density",
            data: Channel::Scalar(&density),
        }],
        &p,
        true,
    );
    let full = vdb_bytes(
        &[VdbGrid {
            name: "density",
            data: Channel::Scalar(&density),
        }],
        &p,
        false,
    );
    assert!(bytes.len() < full.len() * 2 / 3, "half storage is smaller");
    let (voxels, _) = read_back(bytes, "density");
    assert_eq!(voxels.len(), density.iter().filter(|&&x| x != 0.0).count());
    for (c, v) in voxels {
        let want = density[d.idx(c[0] as usize, c[1] as usize, c[2] as usize)];
        assert!(
            (v - want).abs() <= 1e-3 * want.abs().max(1e-3),
            "{c:?}: {v} vs {want}"
        );
    }
}

/// OpenVDB's own reader (`vdb_print`, Debian's libopenvdb-tools). CI installs it and sets
/// GASFX_REQUIRE_VDB_PRINT=1 so that a missing tool fails there instead of skipping.
#[test]
fn openvdb_reads_our_files() {
    let have = std::process::Command::new("vdb_print")
        .arg("-version")
        .output()
        .is_ok();
    if !have {
        assert!(
            std::env::var("GASFX_REQUIRE_VDB_PRINT").is_err(),
            "vdb_print is required but not installed"
        );
        eprintln!("vdb_print not installed: skipped (apt-get install libopenvdb-tools)");
        return;
    }
    let d = Dims::new(21, 30, 13);
    let p = Placement {
        dims: d,
        dx: 0.01,
        origin: Vec3::ZERO,
    };
    let density = blob(d);
    let vel: Vec<Vec3> = density.iter().map(|x| Vec3::new(*x, 0.0, 0.0)).collect();
    let dir = tempfile::tempdir().unwrap();
    for half in [false, true] {
        let path = dir.path().join(format!("t{half}.vdb"));
        let grids = [
            VdbGrid {
                name: "density",
                data: Channel::Scalar(&density),
            },
            VdbGrid {
                name: "vel",
                data: Channel::Vector(&vel),
            },
        ];
        std::fs::write(&path, vdb_bytes(&grids, &p, half)).unwrap();
        let o = std::process::Command::new("vdb_print")
            .arg("-l")
            .arg("-m")
            .arg(&path)
            .output()
            .unwrap();
        let out =
            String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{out}");
        assert!(out.contains("density") && out.contains("vel"), "{out}");
        let voxels = density.iter().filter(|&&x| x != 0.0).count();
        assert!(
            out.contains(&voxels.to_string()),
            "active voxel count {voxels} not in\n{out}"
        );
    }
}

/// `gasfx run --volumes vdb`: Σ exported density × voxel volume equals the frame's
/// `smoke_total`, and the temperature and velocity grids are there.
#[test]
fn exported_density_sums_to_the_frames_smoke_total() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let graph = graph("jet");
    for fmt in ["vdb", "vol"] {
        let o = run(&[
            "run",
            &graph,
            "--scale",
            "0.25",
            "--frames",
            "3",
            "--quiet",
            "--no-checkpoints",
            "--volumes",
            fmt,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_success(&o);
    }
    let stats = common::stats_lines(&out).pop().unwrap();
    let smoke_total = stats["smoke_total"].as_f64().unwrap();
    assert!(smoke_total > 0.0);
    let bytes = std::fs::read(out.join("volumes/volume.0003.vdb")).unwrap();
    let mut r = vdb_rs::VdbReader::new(Cursor::new(bytes)).unwrap();
    let mut names = r.available_grids();
    names.sort();
    assert_eq!(names, ["density", "temperature", "vel"]);
    let g = r.read_grid::<f32>("density").unwrap();
    let dx = match g.transform {
        vdb_rs::Map::ScaleTranslateMap { voxel_size, .. } => voxel_size.x,
        ref other => panic!("{other:?}"),
    };
    let sum: f64 = g.iter().map(|(_, v, _)| v as f64).sum();
    assert!(
        (sum * dx.powi(3) - smoke_total).abs() <= 1e-5 * smoke_total,
        "{} vs {smoke_total}",
        sum * dx.powi(3)
    );
    // the Mitsuba file holds the same density, dense
    let vol = std::fs::read(out.join("volumes/volume_density.0003.vol")).unwrap();
    let n = [8, 12, 16].map(|o| i32::from_le_bytes(vol[o..o + 4].try_into().unwrap()) as usize);
    assert_eq!(vol.len(), 48 + 4 * n[0] * n[1] * n[2]);
    let vsum: f64 = vol[48..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64)
        .sum();
    assert!((vsum - sum).abs() <= 1e-6 * sum);
}

/// `--no-render --volumes vol` is a simulation-only pass that still writes the volumes
/// asked for, and no images (it used to write neither, silently).
#[test]
fn no_render_with_volumes_writes_the_volumes_and_no_images() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = run(&[
        "run",
        &graph("arch"),
        "--scale",
        "0.25",
        "--frames",
        "1-2",
        "--quiet",
        "--no-checkpoints",
        "--no-render",
        "--volumes",
        "vol",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_success(&o);
    assert!(out.join("volumes/volume_density.0002.vol").is_file());
    assert!(out.join("volumes/volume_temperature.0002.vol").is_file());
    let images = std::fs::read_dir(out.join("frames")).map_or(0, |d| d.count());
    assert_eq!(images, 0, "no images with --no-render");
    assert_eq!(common::stats_lines(&out).len(), 2);
}
