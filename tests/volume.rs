//! Volume export read back by an independent reader (vdb-rs) and checked against the
//! in-memory grid.

mod common;

use common::{assert_success, graph, run};
use gasfx::sim::Dims;
use gasfx::volume::{Active, Channel, Placement, Storage, UpAxis, VdbGrid, vdb_bytes, vdb_file};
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
        VdbGrid::exact("density", Channel::Scalar(&density)),
        VdbGrid::exact("temperature", Channel::Scalar(&temperature)),
        VdbGrid::exact("vel", Channel::Vector(&vel)),
    ];
    for compress in [false, true] {
        let bytes = vdb_bytes(
            &grids,
            &p,
            Storage {
                compress,
                up: UpAxis::Y,
            },
        );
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
    let raw = Storage {
        compress: false,
        up: UpAxis::Y,
    };
    let grid = |half| VdbGrid {
        half,
        ..VdbGrid::exact("density", Channel::Scalar(&density))
    };
    let bytes = vdb_bytes(&[grid(true)], &p, raw);
    let full = vdb_bytes(&[grid(false)], &p, raw);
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
                half,
                ..VdbGrid::exact("density", Channel::Scalar(&density))
            },
            VdbGrid {
                half,
                ..VdbGrid::exact("vel", Channel::Vector(&vel))
            },
        ];
        std::fs::write(
            &path,
            vdb_bytes(
                &grids,
                &p,
                Storage {
                    compress: half,
                    up: UpAxis::Z,
                },
            ),
        )
        .unwrap();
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

/// `gasfx run --volumes vdb` (half precision, clipped at 1e-4 of the max): Σ exported
/// density × voxel volume equals the frame's `smoke_total` within 1e-3, and the temperature and velocity grids are there.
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
        (sum * dx.powi(3) - smoke_total).abs() <= 1e-3 * smoke_total,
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
    assert!((vsum * dx.powi(3) - smoke_total).abs() <= 1e-5 * smoke_total);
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

/// The default storage (active-mask + zip, half density, clipped, z-up) read back by
/// vdb-rs: each active voxel is where the up-axis turn puts it, holds its cell's value to
/// half-float accuracy, the clip keeps the total, `vel` is turned with the frame and
/// active exactly where density is, and the file is a fraction of the raw one.
#[test]
fn compressed_clipped_z_up_grids_read_back_where_blender_expects_them() {
    let d = Dims::new(21, 30, 13);
    let p = Placement {
        dims: d,
        dx: 0.01,
        origin: Vec3::new(-0.1, 0.0, 0.2),
    };
    let density: Vec<f32> = (0..d.len())
        .map(|c| {
            let (i, j, k) = d.ijk(c);
            let q = Vec3::new(i as f32 - 10.0, j as f32 - 14.0, k as f32 - 7.0);
            (-q.length_squared() / 6.0).exp() // never exactly 0: the clip must act
        })
        .collect();
    let vel_field: Vec<Vec3> = (0..d.len())
        .map(|c| Vec3::new(1.0, 2.0, 3.0) * (1.0 + c as f32 * 1e-3))
        .collect();
    let threshold = 1e-4;
    let support: Vec<bool> = density.iter().map(|&x| x > threshold).collect();
    let grids = [
        VdbGrid {
            name: "density",
            data: Channel::Scalar(&density),
            active: Active::Above(threshold),
            half: true,
        },
        VdbGrid {
            name: "vel",
            data: Channel::Vector(&vel_field),
            active: Active::Mask(&support),
            half: false,
        },
    ];
    let (bytes, counts) = vdb_file(
        &grids,
        &p,
        Storage {
            compress: true,
            up: UpAxis::Z,
        },
    );
    let kept = support.iter().filter(|&&a| a).count();
    assert!(kept > 100 && kept < d.len() / 2, "{kept}");
    assert_eq!(counts, [kept as u64, kept as u64]);
    let raw = vdb_bytes(
        &[VdbGrid::exact("density", Channel::Scalar(&density))],
        &p,
        Storage {
            compress: false,
            up: UpAxis::Y,
        },
    );
    let (voxels, grid) = read_back(bytes.clone(), "density");
    assert_eq!(voxels.len(), kept);
    let (mut sum, mut total) = (0.0f64, 0.0f64);
    for (c, &want) in density.iter().enumerate() {
        let (i, j, k) = d.ijk(c);
        total += want as f64;
        let key = [i as i32, -1 - k as i32, j as i32];
        match voxels.get(&key) {
            Some(v) => {
                assert!((v - want).abs() <= 1e-3 * want, "{key:?}");
                sum += *v as f64;
            }
            None => assert!(want <= threshold, "cell {:?} dropped", (i, j, k)),
        }
    }
    assert!((sum - total).abs() < 1e-3 * total, "{sum} vs {total}");
    match grid.transform {
        vdb_rs::Map::ScaleTranslateMap { translation, .. } => {
            // cell (0, 0, 0)'s centre (-0.095, 0.005, 0.205) as voxel (0, -1, 0) in z-up
            let want = [-0.095, -0.205 + 0.01, 0.005];
            for a in 0..3 {
                assert!((translation[a] - want[a]).abs() < 1e-7, "{translation}");
            }
        }
        other => panic!("unexpected transform {other:?}"),
    }
    // vel through OpenVDB's own reader (vdb-rs reads no vec3 grids)
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("z.vdb");
    std::fs::write(&path, &bytes).unwrap();
    let (i, j, k) = (10, 14, 7);
    let probe = format!("{},{},{}", i, -1 - k as i32, j);
    if let Some(o) = common::openvdb_grids(&path, &[&probe]) {
        let vel = &o["grids"][1];
        assert_eq!(vel["name"], "vel");
        assert_eq!(vel["active"].as_u64(), Some(kept as u64));
        let got: Vec<f32> = vel["probes"][0]["value"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect();
        let v = vel_field[d.idx(i, j, k)];
        assert_eq!(got, [v.x, -v.z, v.y], "vectors are turned with the frame");
        let dens = &o["grids"][0];
        assert_eq!(dens["active"].as_u64(), Some(kept as u64));
        let s = dens["sum"].as_f64().unwrap();
        assert!((s - sum).abs() < 1e-6 * sum, "{s} vs {sum}");
    }
    assert!(
        bytes.len() * 4 < raw.len(),
        "compressed {} B against raw {} B",
        bytes.len(),
        raw.len()
    );
}

/// Blender itself (Debian's `blender`, run headless) imports our default VDB as a volume
/// object, sees its grids, and with the z-up option the tall column stands along Blender's
/// z (written y-up it lies along Blender's y). CI sets GASFX_REQUIRE_BLENDER=1.
#[test]
fn blender_imports_the_volume_standing_with_z_up() {
    if std::process::Command::new("blender")
        .arg("--version")
        .output()
        .is_err()
    {
        assert!(
            std::env::var("GASFX_REQUIRE_BLENDER").is_err(),
            "blender is required but not installed"
        );
        eprintln!("blender not installed: skipped (apt-get install blender)");
        return;
    }
    // a column 4 times taller (y) than wide
    let d = Dims::new(16, 64, 16);
    let p = Placement {
        dims: d,
        dx: 0.01,
        origin: Vec3::ZERO,
    };
    let density: Vec<f32> = (0..d.len())
        .map(|c| {
            let (i, j, k) = d.ijk(c);
            let r2 = (i as f32 - 7.5).powi(2) + (k as f32 - 7.5).powi(2);
            if r2 < 36.0 && (4..60).contains(&j) {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let temperature: Vec<f32> = density.iter().map(|x| 500.0 * x).collect();
    let dir = tempfile::tempdir().unwrap();
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/clients/blender_grids.py"
    );
    for up in [UpAxis::Z, UpAxis::Y] {
        let grids = [
            VdbGrid {
                half: true,
                ..VdbGrid::exact("density", Channel::Scalar(&density))
            },
            VdbGrid::exact("temperature", Channel::Scalar(&temperature)),
        ];
        let path = dir.path().join(format!("{up:?}.vdb"));
        std::fs::write(&path, vdb_bytes(&grids, &p, Storage { compress: true, up })).unwrap();
        let o = std::process::Command::new("blender")
            .args(["-b", "--factory-startup", "--python", script, "--"])
            .arg(&path)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        let line = text
            .lines()
            .find_map(|l| l.strip_prefix("GASFX_BLENDER "))
            .unwrap_or_else(|| {
                panic!(
                    "no result from blender:\n{text}\n{}",
                    String::from_utf8_lossy(&o.stderr)
                )
            });
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(r["loaded"], true, "{r}");
        let names: Vec<&str> = r["grids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| g["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["density", "temperature"], "{r}");
        let ext: Vec<f64> = (0..3)
            .map(|a| r["max"][a].as_f64().unwrap() - r["min"][a].as_f64().unwrap())
            .collect();
        let tall = if up == UpAxis::Z { 2 } else { 1 };
        for a in 0..3 {
            if a != tall {
                assert!(ext[tall] > 3.0 * ext[a], "{up:?}: extents {ext:?}");
            }
        }
        // Blender bounds whole leaves: the 0.56 m column reads 0.56-0.64 m tall
        assert!((0.55..0.65).contains(&ext[tall]), "{up:?}: height {ext:?}");
    }
}
