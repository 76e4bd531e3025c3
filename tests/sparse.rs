//! Sparse simulation (`grid.sparse`, `sim::window`): the window follows the gas without
//! losing any at its edges, matches the dense solver on the Jet, gives the same bits on
//! any thread count and after a resume, and lets a 1024³ box cost what its gas holds.

mod common;

use gasfx::compile;
use gasfx::graph as doc;
use gasfx::runtime::Executor;
use gasfx::sim::advect::Scheme;
use gasfx::sim::channels::Channel;
use gasfx::sim::forces::{Force, Wind};
use gasfx::sim::grid::{Boundary, GridParams};
use gasfx::sim::shapes::Shape;
use gasfx::sim::window::{Sparse, Window};
use gasfx::sim::world::GridSource;
use gasfx::sim::{Dims, Simulation, SimulationSetup};
use glam::Vec3;

/// A grid that only carries: no buoyancy, confinement or dissipation.
fn carrier(d: Dims, dx: f32) -> GridParams {
    let mut p = GridParams::new(d, dx);
    p.buoyancy_temperature = 0.0;
    p.vorticity = 0.0;
    p.advection = Scheme::SemiLagrangian;
    p.sparse = Some(Sparse::default());
    p
}

/// A wind that holds the air at `v` (relaxation complete each step).
fn gale(v: Vec3) -> Force {
    Force::Wind(Wind {
        velocity: v,
        strength: 1e4,
        gust: 0.0,
        gust_period: 0.0,
        start: 0.0,
        end: -1.0,
    })
}

/// A smoke ball of radius `r` cells at box cell `c`, written into the window's cells.
fn ball(sim: &mut Simulation, c: [f32; 3], r: f32) {
    let w = *sim.window();
    let d = sim.grid.dims;
    for n in 0..d.len() {
        let (i, j, k) = d.ijk(n);
        let q = Vec3::new(
            (i + w.offset[0]) as f32 + 0.5 - c[0],
            (j + w.offset[1]) as f32 + 0.5 - c[1],
            (k + w.offset[2]) as f32 + 0.5 - c[2],
        );
        // a smooth bump, so that interpolation sees gradients, not a step
        let s = (1.0 - q.length_squared() / (r * r)).max(0.0);
        sim.grid.scalars[Channel::Smoke][n] = s * s;
    }
}

fn total(sim: &Simulation) -> f64 {
    sim.grid.scalars[Channel::Smoke]
        .iter()
        .map(|&x| x as f64)
        .sum()
}

/// A blob blown 168 cells (21 tiles) along a 256-cell box at 1.4 cells a step:
/// the window moves with it, growing ahead and retiring behind, and the blob's
/// Σ smoke·dx³ stays what it was to 1e-4 (a uniform wind's linear advection is exactly
/// conservative, so all a loss could come from is the window's edges).
#[test]
fn a_blob_carried_across_many_tiles_keeps_its_smoke() {
    let (d, dx) = (Dims::new(256, 32, 32), 0.01);
    let mut setup = SimulationSetup::grid_only(carrier(d, dx));
    let dt = setup.grid.dt;
    setup.forces = vec![gale(Vec3::new(1.4 * dx / dt, 0.0, 0.0))];
    let mut sim = Simulation::new(setup);
    sim.set_window(
        Window {
            offset: [0, 0, 0],
            dims: Dims::new(40, 32, 32),
        },
        0,
    );
    ball(&mut sim, [16.0, 16.0, 16.0], 6.0);
    let start = total(&sim);
    let mut offsets = Vec::new();
    let mut largest = 0;
    let mut held = 0;
    for _ in 0..120 {
        sim.step_frame().unwrap();
        held += sim.grid.dims.len();
        offsets.push(sim.window().offset[0]);
        largest = largest.max(sim.grid.dims.len());
        let now = total(&sim);
        assert!(
            ((now - start) / start).abs() < 1e-4,
            "frame {}: {now} against {start} (window {:?})",
            sim.frame,
            sim.window()
        );
    }
    assert!(
        offsets.last().unwrap() >= &100,
        "the window followed the blob: {offsets:?}"
    );
    let moves = offsets.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(moves >= 3, "it retired tiles behind the blob {moves} times");
    let mean = held as f64 / 120.0 / d.len() as f64;
    eprintln!("largest {largest}, mean share {mean}");
    assert!(
        largest * 2 < d.len(),
        "it never held half the box: {largest} of {}",
        d.len()
    );
    assert!(mean < 0.4, "on average it held {mean} of the box");
    // the blob's centre went where the wind took it: 16 + 168 cells
    let w = *sim.window();
    let s = &sim.grid.scalars[Channel::Smoke];
    let cx: f64 = s
        .iter()
        .enumerate()
        .map(|(n, &x)| x as f64 * (sim.grid.dims.ijk(n).0 + w.offset[0]) as f64)
        .sum::<f64>()
        / total(&sim);
    assert!((cx + 0.5 - 184.0).abs() < 0.5, "centre at {cx}");
}

/// The merged density of `exec`'s last frame on the whole box (zero outside the window).
fn on_box(exec: &Executor) -> Vec<f32> {
    let bx = exec.schedule.setup.grid.dims;
    let w = *exec.sim.window();
    let d = exec.sim.grid.dims;
    let mut out = vec![0.0; bx.len()];
    for (n, &x) in exec.sim.merged_density().iter().enumerate() {
        let (i, j, k) = d.ijk(n);
        out[bx.idx(i + w.offset[0], j + w.offset[1], k + w.offset[2])] = x;
    }
    out
}

/// The shipped graph `name` with the grid's `sparse` and `sparse_padding` set (and its
/// far field, `sparse_far_field`, as shipped: on).
fn scene(name: &str, sparse: bool, padding: i64, scale: f32) -> Executor {
    scene_far(name, sparse, padding, scale, true)
}

/// `scene` with the sparse window's far field on or off.
fn scene_far(name: &str, sparse: bool, padding: i64, scale: f32, far: bool) -> Executor {
    let mut g = doc::load_file(&common::graph_path(name)).unwrap();
    let grid = g.nodes.iter_mut().find(|n| n.kind == "grid").unwrap();
    for (param, v) in grid.params.iter_mut() {
        match param.as_str() {
            "sparse" => *v = doc::ParamValue::Bool(sparse),
            "sparse_padding" => *v = doc::ParamValue::Int(padding),
            "sparse_far_field" => *v = doc::ParamValue::Bool(far),
            _ => {}
        }
    }
    Executor::new(compile::compile(&g, name, scale).unwrap())
}

/// The air outside a sparse window keeps its motion on the far field's coarse grid
/// (`grid::FarField`), and its momentum counts: at a quarter scale the smokestack's wind
/// drags the whole box's air, the Missile's exhaust pushes the air around it. Measured
/// (the largest relative difference from the dense run over the frames, from frame 5):
/// the smokestack's downwind momentum (20 frames) 0.55 % with the far field (2.3 % before
/// session 23, when the turbulence pushed only the window's air), 39 % without
/// it (the still air beyond the window never feels the wind); the Missile's momentum
/// along its flight (24 frames) 0.4 % with it, 4.6 % without. Tolerances: 5 % and 2 %;
/// without the far field both fail them.
#[test]
fn the_air_outside_a_sparse_window_keeps_its_momentum() {
    let rel = |x: f64, y: f64| (x - y).abs() / x.abs().max(1e-30);
    for (name, frames, axis, tolerance) in [("smokestack", 20, 0, 0.05), ("missile", 24, 1, 0.02)] {
        let worst = |far: bool| {
            let (mut dense, mut sparse) = (
                scene_far(name, false, 8, 0.25, far),
                scene_far(name, true, 8, 0.25, far),
            );
            let mut worst = 0.0f64;
            for _ in 0..frames {
                let (a, b) = (dense.step().unwrap(), sparse.step().unwrap());
                assert!(b.cells < a.cells, "{name}: the window is the box");
                if a.frame >= 5 {
                    worst = worst.max(rel(a.momentum[axis], b.momentum[axis]));
                }
            }
            worst
        };
        let (on, off) = (worst(true), worst(false));
        eprintln!("{name}: momentum {on:e} with the far field, {off:e} without");
        assert!(
            on < tolerance,
            "{name}: momentum {on:e} from the dense run's"
        );
        assert!(off > tolerance, "{name}: {off:e} without the far field");
    }
}

fn jet(sparse: bool, scale: f32) -> Executor {
    scene("jet", sparse, 8, scale)
}

/// With padding enough for the window to hold the whole box from the first step, a
/// sparse run is the dense run, bit for bit: the window machinery (its sides, the
/// particles' confinement, the outputs' placement) adds nothing of its own. The Rocket at
/// a quarter (a moving emitter over a solid channel) for 6 frames.
#[test]
fn a_window_as_large_as_the_box_gives_the_dense_bits() {
    let (mut dense, mut sparse) = (
        scene("rocket", false, 8, 0.25),
        scene("rocket", true, 256, 0.25),
    );
    for _ in 0..6 {
        let (a, b) = (dense.step().unwrap(), sparse.step().unwrap());
        assert_eq!(b.window, Some([0, 0, 0, 32, 32, 32]), "frame {}", b.frame);
        assert_eq!(
            a.smoke_total.to_bits(),
            b.smoke_total.to_bits(),
            "frame {}",
            a.frame
        );
        let bits = |e: &Executor| {
            e.sim
                .merged_density()
                .iter()
                .map(|x| x.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&dense), bits(&sparse), "frame {}", a.frame);
    }
}

/// The Jet on a sparse grid against the dense one, at its full 128³ for 30 frames.
/// Measured (session 21, largest over the frames): smoke total 3.3e-3 apart, upward
/// momentum 1.1 %, and at frame 30 the density's L1 difference is 9.9 % of its norm (the
/// plume's eddies drift apart) and the graph's 480×270 pictures are 65.2 dB PSNR apart.
/// Before the window's far field (session 15: its open sides at ambient pressure, the
/// still air beyond taking no part in the projection) they were 6.9e-3, 19.6 %, 18.3 %
/// and 56.0 dB. Tolerances: about twice those measured (the PSNR above 55 dB).
#[test]
fn the_sparse_jet_matches_the_dense_one() {
    const SMOKE: f64 = 7e-3;
    const MOMENTUM: f64 = 0.025;
    const DENSITY: f64 = 0.2;
    const PSNR_DB: f64 = 55.0;
    let (mut dense, mut sparse) = (jet(false, 1.0), jet(true, 1.0));
    let rel = |x: f64, y: f64| (x - y).abs() / x.abs().max(1e-30);
    let (mut smoke, mut momentum) = (0.0f64, 0.0f64);
    for _ in 0..30 {
        let a = dense.step().unwrap();
        let b = sparse.step().unwrap();
        assert_eq!(a.emitted, b.emitted);
        smoke = smoke.max(rel(a.smoke_total, b.smoke_total));
        momentum = momentum.max(rel(a.momentum[1], b.momentum[1]));
        assert!(b.cells < a.cells, "frame {}: {} cells", b.frame, b.cells);
    }
    eprintln!("smoke {smoke:e}, momentum {momentum:e}");
    assert!(smoke < SMOKE, "smoke total differs by {smoke:e}");
    assert!(
        momentum < MOMENTUM,
        "upward momentum differs by {momentum:e}"
    );
    let (x, y) = (on_box(&dense), on_box(&sparse));
    let diff: f64 = x.iter().zip(&y).map(|(a, b)| (a - b).abs() as f64).sum();
    let norm: f64 = x.iter().map(|a| a.abs() as f64).sum();
    eprintln!("L1 {:e}", diff / norm);
    assert!(diff / norm < DENSITY, "L1 difference {}", diff / norm);
    // the frame-30 pictures as the graph's render node draws them (480×270)
    let out = &dense.schedule.images[0];
    let (a, b) = (dense.render(out).into_raw(), sparse.render(out).into_raw());
    let mse = a
        .iter()
        .zip(&b)
        .map(|(&p, &q)| (f64::from(p) - f64::from(q)).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    let psnr = 10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10();
    eprintln!("PSNR {psnr:.1} dB");
    assert!(psnr > PSNR_DB, "the pictures are {psnr:.1} dB PSNR apart");
}

/// The shipped plume, explosion and missile scenes against their dense runs at half
/// scale (64³-odd boxes), 24 frames: the largest relative difference of the smoke total
/// over the frames, and fewer cells simulated over the run. Measured (session 21, with the
/// window's far field): smokestack 0.70 % (0.24 % since session 23, the turbulence
/// pushing the far air too), explosion 0.28 %, missile 1.01 %. Before it
/// (sessions 10–14, the window's open sides at ambient pressure): 0.38 %, 1.49 % (the
/// fuel its particles burn makes smoke while its window is still growing) and 6.2 % (the
/// open sides, a tile beyond the exhaust, changed the flow it meets: docs/sparse.md).
/// Tolerances about twice those. The Rockets are left out: a 20 % change of the pressure
/// tolerance alone moves their smoke total by 10–42 % (BENCHMARKS.md, session 9).
#[test]
fn the_shipped_scenes_match_their_dense_runs() {
    let rel = |x: f64, y: f64| (x - y).abs() / x.abs().max(1e-30);
    for (name, tolerance) in [
        ("smokestack", 0.012),
        ("explosion", 0.006),
        ("missile", 0.02),
    ] {
        let (mut dense, mut sparse) = (scene(name, false, 8, 0.5), scene(name, true, 8, 0.5));
        let (mut worst, mut cells_dense, mut cells_sparse) = (0.0f64, 0, 0);
        for _ in 0..24 {
            let (a, b) = (dense.step().unwrap(), sparse.step().unwrap());
            worst = worst.max(rel(a.smoke_total, b.smoke_total));
            (cells_dense, cells_sparse) = (cells_dense + a.cells, cells_sparse + b.cells);
        }
        eprintln!("{name}: smoke total {worst:e}, cells {cells_sparse} of {cells_dense}");
        assert!(
            worst < tolerance,
            "{name}: smoke total {worst:e} from the dense run's"
        );
        assert!(cells_sparse < cells_dense, "{name}: {cells_sparse} cells");
    }
}

/// The sparse Jet (its window grows within the first frames): the same bits on one and
/// two threads, and after a resume from frame 3, which restores the window too.
#[test]
fn a_sparse_run_is_the_same_bits_on_any_thread_count_and_after_a_resume() {
    let dir = tempfile::tempdir().unwrap();
    let go = |out: &std::path::Path, frames: &str, threads: &str, resume: bool| {
        common::run_scaled("jet_sparse", "0.25", frames, threads, out, resume)
            .iter()
            .map(|v| (v["density_hash"].clone(), v["cells"].clone()))
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("c"),
    );
    let one = go(&a, "1-8", "1", false);
    let cells: Vec<_> = one.iter().map(|(_, c)| c.clone()).collect();
    assert!(
        cells.windows(2).any(|w| w[0] != w[1]),
        "the window changed: {cells:?}"
    );
    assert_eq!(one, go(&b, "1-8", "2", false));
    go(&c, "1-3", "2", false);
    let resumed = go(&c, "1-8", "1", true);
    assert_eq!(one[3..], resumed[resumed.len() - 5..]);
}

/// A hot smoke source near the floor of a 1024³ box: the simulation holds a window
/// around the plume, not the box (which would be 1.07 G cells and over 100 GB).
#[test]
fn a_1024_box_costs_what_its_gas_holds() {
    let d = Dims::new(1024, 1024, 1024);
    let dx = 0.01;
    let mut gp = GridParams::new(d, dx);
    gp.boundary = [Boundary::Open; 6];
    gp.boundary[2] = Boundary::Closed;
    gp.sparse = Some(Sparse::default());
    let mut setup = SimulationSetup::grid_only(gp);
    setup.sources = vec![GridSource {
        shape: Shape::Sphere {
            center: Vec3::new(5.12, 0.2, 5.12),
            radius: 0.06,
        },
        smoke_rate: 1.0,
        temperature: 20.0,
        fuel_rate: 0.0,
        velocity: Vec3::new(0.0, 0.3, 0.0),
        start: 0.0,
        end: -1.0,
    }];
    let mut sim = Simulation::new(setup);
    let mut smoke = Vec::new();
    for _ in 0..12 {
        smoke.push(sim.step_frame().unwrap().smoke_total);
    }
    let w = *sim.window();
    assert!(
        w.dims.len() < 1_000_000,
        "window {w:?}: {} cells",
        w.dims.len()
    );
    assert!(sim.grid.bytes() < 100 << 20, "{} bytes", sim.grid.bytes());
    // the plume is where the source is: the window holds the source's cell
    let c = [512usize, 20, 512];
    assert!((0..3).all(|a| w.offset[a] <= c[a] && c[a] < w.offset[a] + w.dims.axis_len(a)));
    assert!(
        smoke.windows(2).all(|s| s[1] > s[0]),
        "smoke grows: {smoke:?}"
    );
}

/// Density voxels of a VDB file (vdb-rs) as world positions of their centres and values.
fn vdb_world(path: &std::path::Path) -> Vec<(Vec3, f32)> {
    let bytes = std::fs::read(path).unwrap();
    let mut r = vdb_rs::VdbReader::new(std::io::Cursor::new(bytes)).unwrap();
    let grid = r.read_grid::<f32>("density").unwrap();
    let (scale, t) = match grid.transform {
        vdb_rs::Map::ScaleTranslateMap {
            scale_values,
            translation,
            ..
        } => (scale_values, translation),
        other => panic!("unexpected transform {other:?}"),
    };
    grid.iter()
        .map(|(p, v, _)| {
            let w = Vec3::new(
                (p.x as f64 * scale[0] + t[0]) as f32,
                (p.y as f64 * scale[1] + t[1]) as f32,
                (p.z as f64 * scale[2] + t[2]) as f32,
            );
            (w, v)
        })
        .collect()
}

/// The VDB files of a sparse run place the window where it lies in the box: the sparse
/// and the dense Jet's frame-6 density read back (vdb-rs, and OpenVDB's own Python module
/// where installed) hold the same smoke at the same world positions, though the sparse
/// file's voxel (0, 0, 0) is the window's corner, not the box's.
#[test]
fn sparse_vdb_files_sit_where_the_window_is() {
    let dir = tempfile::tempdir().unwrap();
    let go = |name: &str, sparse: bool| {
        let out = dir.path().join(name);
        common::assert_success(&common::run(&[
            "run".to_string(),
            common::graph("jet_sparse"),
            "--scale".into(),
            "0.5".into(),
            "--frames".into(),
            "1-6".into(),
            "--volumes".into(),
            "vdb".into(),
            "--no-render".into(),
            "--no-checkpoints".into(),
            "--quiet".into(),
            "--set".into(),
            format!("grid.sparse={sparse}"),
            "--out".into(),
            out.to_str().unwrap().into(),
        ]));
        let window = common::stats_lines(&out).last().unwrap()["window"].clone();
        (out.join("volumes/volume.0006.vdb"), window)
    };
    let ((dense, none), (sparse, window)) = (go("dense", false), go("sparse", true));
    assert!(none.is_null(), "a dense run has no window: {none}");
    let w: Vec<u64> = serde_json::from_value(window).unwrap();
    assert!(
        w[0] > 0 && w[2] > 0,
        "the window starts inside the box: {w:?}"
    );
    let moments = |v: &[(Vec3, f32)]| {
        let m: f64 = v.iter().map(|(_, x)| *x as f64).sum();
        let c = v
            .iter()
            .fold(glam::DVec3::ZERO, |a, (p, x)| a + p.as_dvec3() * *x as f64)
            / m;
        (m, c)
    };
    let (a, b) = (vdb_world(&dense), vdb_world(&sparse));
    let ((ma, ca), (mb, cb)) = (moments(&a), moments(&b));
    let dx = 0.0078;
    assert!((ma - mb).abs() < 5e-3 * ma, "density {ma} vs {mb}");
    assert!(
        (ca - cb).length() < 0.25 * dx,
        "centre of the smoke {ca} vs {cb}"
    );
    if let Some(o) = common::openvdb_grids(&sparse, &[]) {
        let g = &o["grids"][0];
        assert_eq!(g["name"], "density");
        let origin: Vec<f64> = serde_json::from_value(g["origin"].clone()).unwrap();
        // voxel (0, 0, 0) is the centre of the window's first cell (y up)
        for (a, want) in [(0, w[0]), (1, w[1]), (2, w[2])] {
            let expect = (want as f64 + 0.5) * dx;
            assert!(
                (origin[a] - expect).abs() < 1e-6,
                "{origin:?} vs window {w:?}"
            );
        }
        let s = g["sum"].as_f64().unwrap();
        assert!((s - mb).abs() < 1e-6 * mb, "OpenVDB sums {s}, vdb-rs {mb}");
    }
}

/// `gasfx render` redraws a sparse run's frames from its render caches, each restoring
/// its frame's window: the same pictures, byte for byte, as the run drew (frames 1–6 of
/// the sparse Jet at a quarter, whose window grows in between).
#[test]
fn a_sparse_run_renders_again_from_its_caches() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    let stats = common::run_scaled("jet_sparse", "0.25", "1-6", "2", &out, false);
    let cells: Vec<_> = stats.iter().map(|v| v["cells"].clone()).collect();
    assert!(cells.windows(2).any(|w| w[0] != w[1]), "{cells:?}");
    let pictures = || {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(out.join("frames"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| {
                let name = p.file_name().unwrap().to_string_lossy().into_owned();
                (name, std::fs::read(&p).unwrap())
            })
            .collect();
        v.sort();
        v
    };
    let drawn = pictures();
    assert_eq!(drawn.len(), 6);
    std::fs::remove_dir_all(out.join("frames")).unwrap();
    common::assert_success(&common::run(&[
        "render".to_string(),
        common::graph("jet_sparse"),
        "--scale".into(),
        "0.25".into(),
        "--frames".into(),
        "1-6".into(),
        "--quiet".into(),
        "--out".into(),
        out.to_str().unwrap().into(),
    ]));
    assert!(pictures() == drawn, "the re-rendered frames differ");
}

/// The window's tiles without gas held at the far field's pressure and velocity
/// (`GASFX_SPARSE_TILES=1`, `window::Tiles`): the half-scale sparse Jet over 16 frames
/// keeps its smoke total within 1 % and its momentum within 2 % of the run that solves
/// the whole window (measured: at full scale over 40 frames 0.11 % and 0.55 %, with 39 %
/// of the window simulated at frame 40), holds some cells in most frames, and gives the
/// same bits on 1 and 2 threads.
#[test]
fn held_tiles_keep_the_sparse_jets_smoke_and_momentum() {
    let dir = tempfile::tempdir().unwrap();
    let go = |out: &std::path::Path, threads: &str, tiles: bool| {
        let o = common::gasfx()
            .env("GASFX_SPARSE_TILES", if tiles { "1" } else { "0" })
            .args([
                "run",
                &common::graph("jet_sparse"),
                "--scale",
                "0.5",
                "--frames",
                "1-16",
                "--threads",
                threads,
                "--no-render",
                "--no-checkpoints",
                "--quiet",
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        common::assert_success(&o);
        common::stats_lines(out)
    };
    let whole = go(&dir.path().join("whole"), "2", false);
    let held = go(&dir.path().join("held"), "2", true);
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    let mom = |v: &serde_json::Value| -> Vec<f64> {
        v["momentum"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (mut smoke, mut momentum, mut holding) = (0.0f64, 0.0f64, 0);
    for (a, b) in whole.iter().zip(&held) {
        assert!(
            a.get("held_cells").is_none(),
            "no cell is held without the switch"
        );
        if b.get("held_cells").is_some_and(|h| h.as_u64().unwrap() > 0) {
            holding += 1;
        }
        smoke = smoke.max((f(a, "smoke_total") - f(b, "smoke_total")).abs() / f(a, "smoke_total"));
        if f(a, "frame") >= 5.0 {
            let (p, q) = (mom(a), mom(b));
            let d: f64 = p
                .iter()
                .zip(&q)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt();
            let n: f64 = p.iter().map(|x| x * x).sum::<f64>().sqrt();
            momentum = momentum.max(d / n);
        }
    }
    eprintln!(
        "held tiles: smoke {smoke:e}, momentum {momentum:e}, {holding} of 16 frames holding cells"
    );
    assert!(holding >= 8, "cells held in {holding} frames");
    assert!(
        smoke < 0.01,
        "smoke total {smoke:e} from the whole window's"
    );
    assert!(
        momentum < 0.02,
        "momentum {momentum:e} from the whole window's"
    );
    let one = go(&dir.path().join("one"), "1", true);
    let hashes = |v: &[serde_json::Value]| -> Vec<String> {
        v.iter().map(|r| r["density_hash"].to_string()).collect()
    };
    assert_eq!(hashes(&one), hashes(&held), "1 and 2 threads");
}
