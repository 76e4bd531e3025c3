//! Moving obstacles and moving emitters: the grid gives a moving solid's faces the
//! solid's normal velocity, a solid that sweeps through smoke pushes it instead of
//! deleting it, particles are pushed out along a moving surface with its velocity, and an
//! emitter that follows a moving shape moves, turns and carries with it.

use gasfx::sim::channels::Channel;
use gasfx::sim::emitter::{EmitShape, Emitter, EmitterParams};
use gasfx::sim::grid::{Boundary, GridParams};
use gasfx::sim::motion::{Interp, Motion, Track, TrackKey};
use gasfx::sim::shapes::Shape;
use gasfx::sim::sph::{self, Particles};
use gasfx::sim::{Dims, Simulation, SimulationSetup};
use glam::Vec3;

const N: usize = 24;
const DX: f32 = 1.0 / N as f32;

fn moving(velocity: Vec3, translation: Track) -> Motion {
    Motion {
        translation,
        rotation: Track::constant(Vec3::ZERO),
        pivot: Vec3::splat(0.5),
        velocity,
        acceleration: Vec3::ZERO,
        frame_time: 1.0 / 30.0,
    }
}

/// A track through `keys` (frame, value), linear between them.
fn linear(keys: &[(f64, Vec3)]) -> Track {
    Track {
        keys: keys
            .iter()
            .map(|&(frame, value)| TrackKey {
                frame,
                value,
                interp: Interp::Linear,
            })
            .collect(),
    }
}

/// A 5-cell cube centred at `centre` carried by `motion`.
fn cube(centre: Vec3, motion: Motion) -> Shape {
    Shape::Transform {
        shape: Box::new(Shape::Box {
            center: centre,
            half: Vec3::splat(2.5 * DX),
            rotation_deg: Vec3::ZERO,
        }),
        motion,
    }
}

/// A grid-only simulation of still air, no forces, open sides but the floor.
fn setup(obstacle: Shape) -> SimulationSetup {
    setup_in(Dims::new(N, N, N), obstacle)
}

/// The same in a box of `d` cells of `DX`.
fn setup_in(d: Dims, obstacle: Shape) -> SimulationSetup {
    let mut gp = GridParams::new(d, DX);
    gp.buoyancy_temperature = 0.0;
    gp.buoyancy_smoke = 0.0;
    gp.vorticity = 0.0;
    gp.boundary = [Boundary::Open; 6];
    SimulationSetup {
        obstacles: Some(obstacle.clone()),
        particle_obstacles: Some(obstacle),
        ..SimulationSetup::grid_only(gp)
    }
}

/// A point emitter at `position`, 1 particle a substep along +y at 1 m/s.
fn point_emitter(position: Vec3) -> EmitterParams {
    EmitterParams {
        shape: EmitShape::Point,
        position,
        velocity: Vec3::ZERO,
        acceleration: Vec3::ZERO,
        direction: Vec3::Y,
        speed: 1.0,
        spread_deg: 0.0,
        rate: 1,
        burst: 0,
        temperature: 0.0,
        start_frame: 0,
        end_frame: -1,
        seed: 3,
        ambient: 1.0,
        fuel: 0.0,
        path: None,
        parent: None,
    }
}

fn face_centre(gp: &GridParams, axis: usize, f: (usize, usize, usize)) -> Vec3 {
    let mut p = gp.cell_center(f.0, f.1, f.2);
    p[axis] -= 0.5 * gp.dx;
    p
}

#[test]
fn a_solid_moving_through_still_air_gives_its_faces_its_normal_velocity() {
    let v = Vec3::new(1.2, 0.0, -0.6);
    let mut sim = Simulation::new(setup(cube(
        Vec3::new(0.35, 0.5, 0.55),
        moving(v, Track::constant(Vec3::ZERO)),
    )));
    let mut solid_before = sim.grid.solid.clone();
    for frame in 1..=4 {
        let rep = sim.step_frame().unwrap();
        assert_ne!(
            sim.grid.solid, solid_before,
            "frame {frame}: the solid moved"
        );
        solid_before = sim.grid.solid.clone();
        let d = sim.grid.dims;
        let gp = sim.setup.grid.clone();
        let mut checked = 0;
        for axis in 0..3 {
            let fd = d.face(axis);
            let arr = sim.grid.face_array(axis);
            for (f, &value) in arr.iter().enumerate() {
                let (i, j, k) = fd.ijk(f);
                let ijk = [i, j, k];
                if ijk[axis] == 0 || ijk[axis] == [d.nx, d.ny, d.nz][axis] {
                    continue;
                }
                let mut lo = ijk;
                lo[axis] -= 1;
                let (a, b) = (
                    sim.grid.solid[d.idx(lo[0], lo[1], lo[2])],
                    sim.grid.solid[d.idx(i, j, k)],
                );
                if a != b {
                    // a face between the solid and the air: the solid's normal velocity
                    let want = v[axis];
                    assert!(
                        (value - want).abs() <= 1e-6 * v.length(),
                        "frame {frame}, axis {axis}, face {:?} at {}: {} vs {want}",
                        (i, j, k),
                        face_centre(&gp, axis, (i, j, k)),
                        value
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 100, "{checked} faces");
        // and the air around it is divergence-free with that flux as its boundary
        assert!(
            rep.max_divergence < 1e-3,
            "frame {frame}: {}",
            rep.max_divergence
        );
        assert!(rep.pressure_residual <= 1e-5, "{}", rep.pressure_residual);
    }
    // it pushed the air ahead of it along x
    let pushed = sim.grid.u.iter().filter(|&&u| u > 0.2).count();
    assert!(pushed > 50, "{pushed}");
}

/// Σ smoke before and after a 10 cm/frame cube sweeps five frames through a slab of
/// smoke in `steps` grid steps a frame, in a box `nx` cells long (the slab reaching from
/// cell 9 to 9 short of its end), checking on the way that no smoke is left inside the
/// solid and that the sweep covered the slab's cells.
fn sweep(steps: usize, nx: usize) -> (f64, f64) {
    let v = Vec3::new(3.0, 0.0, 0.0);
    let mut s = setup_in(
        Dims::new(nx, N, N),
        cube(
            Vec3::new(0.2, 0.5, 0.5),
            moving(v, Track::constant(Vec3::ZERO)),
        ),
    );
    s.grid.smoke_dissipation = 0.0;
    s.grid.dt /= steps as f32;
    s.grid_steps_per_frame = steps;
    let mut sim = Simulation::new(s);
    let d = sim.grid.dims;
    for c in 0..d.len() {
        let (i, j, k) = d.ijk(c);
        if (9..nx - 9).contains(&i) && (6..18).contains(&j) && (6..18).contains(&k) {
            sim.grid.scalars[Channel::Smoke][c] = 1.0;
        }
    }
    let total = |sim: &Simulation| -> f64 {
        sim.grid.scalars[Channel::Smoke]
            .iter()
            .map(|&x| x as f64)
            .sum()
    };
    let before = total(&sim);
    let mut covered_smoke = false;
    let mut covered = 0;
    for frame in 1..=5 {
        let r = sim.step_frame().unwrap();
        assert!(r.solid_stranded <= r.solid_covered, "{r:?}");
        assert!((0.0..0.5).contains(&r.solid_budget), "{r:?}");
        covered += r.solid_covered;
        let smoke = &sim.grid.scalars[Channel::Smoke];
        let inside: f64 = smoke
            .iter()
            .zip(&sim.grid.solid)
            .filter(|(_, s)| **s != 0)
            .map(|(&x, _)| x as f64)
            .sum();
        assert_eq!(inside, 0.0, "frame {frame}: smoke inside the solid");
        // the solid is inside the slab's old place by frame 3
        covered_smoke |= (0..d.len()).any(|c| {
            let (i, ..) = d.ijk(c);
            sim.grid.solid[c] != 0 && (9..15).contains(&i)
        });
        assert!(smoke.iter().all(|&x| x >= 0.0), "frame {frame}");
    }
    assert!(covered_smoke, "the solid crossed the slab");
    // the frames report the cells the sweep covered (a 10 cm/frame cube: hundreds)
    assert!(covered > 100, "covered cells reported: {covered}");
    (before, total(&sim))
}

#[test]
fn a_solid_sweeping_through_smoke_pushes_it_out_and_none_stays_inside() {
    // Without the gas budget next to the moving solid (grid/budget.rs) advection there
    // lost 0.67 % at one step a frame, 10 % at two and made 17 % at eight; in this box
    // the budget's zone (8–16 cells around the cube) holds all the slab. In the long box
    // the zone ends inside the slab, so what crosses its edge is counted (swept
    // fluxes), not only what it holds: there it lost 0.52 % at one step a frame and
    // 0.19 % at four, and the smoke far from the solid is advection's alone.
    let cases = [
        (1, N, 1e-5),
        (2, N, 1e-5),
        (4, N, 1e-5),
        (8, N, 1e-5),
        (1, 64, 1e-3),
        (4, 64, 2.5e-3),
    ];
    let runs: Vec<_> = cases
        .into_iter()
        .map(|(n, nx, tol)| ((n, nx, tol), sweep(n, nx)))
        .collect();
    for &((steps, nx, _), (before, after)) in &runs {
        eprintln!("{steps} steps a frame, {nx} cells long: Σ smoke {before} → {after}");
    }
    for ((steps, _, tol), (before, after)) in runs {
        assert!(
            (after - before).abs() <= tol * before,
            "{steps} steps a frame: Σ smoke {before} → {after}: a sweep must push the smoke, not delete or make it"
        );
    }
}

#[test]
fn particles_are_pushed_out_along_a_moving_surface_with_its_velocity() {
    // a wall moving +x at 2 m/s; a particle at rest just inside its front face
    let v = Vec3::new(2.0, 0.0, 0.0);
    let wall = cube(
        Vec3::new(0.5, 0.5, 0.5),
        moving(v, Track::constant(Vec3::ZERO)),
    );
    let posed = wall.at(3.0);
    let front = 0.5 + 2.5 * DX + 3.0 * (1.0 / 30.0) * 2.0;
    let mut ps = Particles::default();
    ps.push(Vec3::new(front - 0.2 * DX, 0.5, 0.5), Vec3::ZERO, 0.01, 0.0);
    ps.push(
        Vec3::new(front + 3.0 * DX, 0.5, 0.5),
        Vec3::new(-1.0, 0.0, 0.0),
        0.01,
        0.0,
    );
    let n = sph::collide(&mut ps, &posed, 0.25 * DX, 0, |p| wall.velocity(p, 3.0));
    assert_eq!(n, 1, "only the particle inside is pushed");
    assert!(ps.x[0].x >= front, "{} < {front}", ps.x[0].x);
    assert!(
        (ps.v[0].x - 2.0).abs() < 1e-3,
        "it leaves with the wall: {}",
        ps.v[0]
    );
    assert_eq!(
        ps.v[1],
        Vec3::new(-1.0, 0.0, 0.0),
        "the one outside is untouched"
    );
}

#[test]
fn an_emitter_that_follows_a_shape_moves_turns_and_carries_with_it() {
    // a body rising at 1 m/s and turning 90 degrees about z over 30 frames
    let motion = Motion {
        rotation: linear(&[(0.0, Vec3::ZERO), (30.0, Vec3::new(0.0, 0.0, 90.0))]),
        pivot: Vec3::new(0.5, 0.3, 0.5),
        ..moving(Vec3::new(0.0, 1.0, 0.0), Track::constant(Vec3::ZERO))
    };
    let params = EmitterParams {
        direction: Vec3::NEG_Y,
        speed: 3.0,
        parent: Some(motion.clone()),
        ..point_emitter(Vec3::new(0.5, 0.2, 0.5))
    };
    let e = Emitter::new(params);
    let ft = 1.0 / 30.0;
    // at t = 1 s (frame 30) the nozzle 0.1 m below the pivot has turned to +x of it
    let p = e.position_at(1.0, ft);
    let want = Vec3::new(0.6, 1.3, 0.5);
    assert!((p - want).length() < 1e-4, "{p} vs {want}");
    // its velocity: the rise plus ω × r (ω = π/2 rad/s about z, r = +0.1 x)
    let omega = std::f32::consts::FRAC_PI_2;
    let v = e.velocity_at(0.5, ft);
    let r = e.position_at(0.5, ft) - Vec3::new(0.5, 0.8, 0.5);
    let want_v = Vec3::new(0.0, 1.0, 0.0) + Vec3::Z.cross(r) * omega;
    assert!((v - want_v).length() < 1e-3, "{v} vs {want_v}");
    // a particle born at t = 1 leaves along the turned direction (+x) on top of that
    let mut e = e;
    let mut ps = Particles::default();
    e.emit(&mut ps, 1, false, 1.0, 0.0, 0.01, ft);
    let rel = ps.v[0] - e.velocity_at(1.0, ft);
    assert!((rel - Vec3::new(3.0, 0.0, 0.0)).length() < 1e-3, "{rel}");
}

#[test]
fn a_keyed_path_moves_an_emitter_between_frames_not_only_at_them() {
    let path = linear(&[
        (0.0, Vec3::new(0.1, 0.5, 0.5)),
        (10.0, Vec3::new(0.9, 0.5, 0.5)),
    ]);
    let e = Emitter::new(EmitterParams {
        speed: 0.0,
        path: Some(path),
        ..point_emitter(Vec3::new(0.1, 0.5, 0.5))
    });
    let ft = 0.1;
    // 0.08 m per frame, 0.8 m/s; halfway through frame 5 → frame 4.5
    let p = e.position_at(0.45, ft);
    assert!((p.x - (0.1 + 0.08 * 4.5)).abs() < 1e-5, "{p}");
    assert!((e.velocity_at(0.45, ft).x - 0.8).abs() < 1e-3);
}

mod common;
use common::{assert_success, graph, run};

/// The Rocket with its moving body: the same bits on one and two threads, and after a
/// resume from frame 2 (the solids are placed where the step left them).
#[test]
fn a_moving_body_is_the_same_bits_on_any_thread_count_and_after_a_resume() {
    let dir = tempfile::tempdir().unwrap();
    let go = |out: &std::path::Path, frames: &str, threads: &str, resume: bool| {
        common::run_scaled("rocket_body", "0.25", frames, threads, out, resume)
            .iter()
            .map(|v| v["density_hash"].clone())
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("c"),
    );
    let one = go(&a, "1-4", "1", false);
    assert_eq!(one, go(&b, "1-4", "2", false));
    go(&c, "1-2", "2", false);
    let resumed = go(&c, "1-4", "1", true);
    assert_eq!(one[2..], resumed[resumed.len() - 2..]);
    for f in 3..=4 {
        let name = format!("frames/beauty.{f:04}.png");
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(c.join(&name)).unwrap(),
            "{name}"
        );
    }
}

#[test]
fn a_closed_mesh_is_solid_inside_and_an_open_one_is_a_shell() {
    use gasfx::nodes::mesh::read_triangles;
    use gasfx::sim::shapes::{MeshSdf, is_closed};
    let path = common::repo_path("assets/launch_tube.obj");
    let tris = read_triangles(&path, &std::fs::read(&path).unwrap()).unwrap();
    assert!(is_closed(&tris), "the shipped tube is watertight");
    let tube = MeshSdf::build("tube".into(), 1, tris, 0.004, 0.01);
    assert!(tube.closed);
    // the wall (radius 36-45 mm) is inside, the bore and the outside are not
    let at = |r: f32, y: f32| tube.sdf(Vec3::new(r, y, 0.0));
    assert!(at(0.0405, 0.25) < 0.0, "{}", at(0.0405, 0.25));
    assert!(at(0.0, 0.25) > 0.03, "bore: {}", at(0.0, 0.25));
    assert!(
        (at(0.0, 0.25) - 0.036).abs() < 0.004,
        "bore distance {}",
        at(0.0, 0.25)
    );
    assert!(at(0.1, 0.25) > 0.05, "outside: {}", at(0.1, 0.25));
    assert!(
        at(0.0405, 0.7) > 0.15,
        "beyond the sampled box: {}",
        at(0.0405, 0.7)
    );
    // a single square has no inside: a shell 2 cm thick around it
    let (a, b, c, d) = (
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 0.0, 1.0),
    );
    let sheet = vec![[a, b, c], [a, c, d]];
    assert!(!is_closed(&sheet));
    let shell = MeshSdf::build("sheet".into(), 2, sheet, 0.02, 0.02);
    assert!(!shell.closed);
    assert!(shell.sdf(Vec3::new(0.5, 0.005, 0.5)) < 0.0);
    assert!(
        shell.sdf(Vec3::new(0.5, -0.005, 0.5)) < 0.0,
        "both sides of it"
    );
    assert!((shell.sdf(Vec3::new(0.5, 0.1, 0.5)) - 0.09).abs() < 1e-3);
}

#[test]
fn a_mesh_file_that_is_missing_or_not_a_mesh_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.obj");
    std::fs::write(&bad, "v 0 0 0\nv 1 0 0\nf 1 2 9\n").unwrap();
    for (file, want) in [
        ("nowhere/none.obj".to_string(), "cannot read mesh"),
        (bad.display().to_string(), "vertex"),
        (
            common::repo_path("README.md").display().to_string(),
            ".obj, .gltf or .glb",
        ),
    ] {
        let o = run(&[
            "check",
            &graph("missile_tube"),
            "--set",
            &format!("tube.file={file}"),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{file}");
        assert!(err.contains(want) && err.contains("tube"), "{file}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn a_mesh_emitter_emits_on_the_surface_along_its_normal_or_inside_it() {
    use gasfx::nodes::mesh::read_triangles;
    use gasfx::sim::shapes::MeshSdf;
    use std::sync::Arc;
    let path = common::repo_path("assets/launch_tube.obj");
    let tris = read_triangles(&path, &std::fs::read(&path).unwrap()).unwrap();
    let mesh = Arc::new(MeshSdf::build("tube".into(), 1, tris, 0.003, 0.01));
    let emitter = |volume: bool| {
        Emitter::new(EmitterParams {
            shape: EmitShape::Mesh {
                mesh: mesh.clone(),
                volume,
            },
            rate: 400,
            seed: 5,
            ..point_emitter(Vec3::ZERO)
        })
    };
    let mut ps = Particles::default();
    assert_eq!(
        emitter(false).emit(&mut ps, 1, false, 0.0, 0.0, 0.01, 1.0 / 30.0),
        400
    );
    for i in 0..ps.len() {
        let d = mesh.sdf(ps.x[i]);
        assert!(
            d.abs() < 0.003,
            "particle {i} at {} is {d} m off the surface",
            ps.x[i]
        );
        // it leaves along the outward normal: the distance grows along its velocity
        let ahead = mesh.sdf(ps.x[i] + ps.v[i] * 0.002);
        assert!(ahead > d, "particle {i} heads into the wall");
    }
    let mut ps = Particles::default();
    emitter(true).emit(&mut ps, 1, false, 0.0, 0.0, 0.01, 1.0 / 30.0);
    // inside (or, after 64 misses of the box, on the surface)
    assert!(
        ps.x.iter().all(|&p| mesh.sdf(p) < 1e-3),
        "volume particles are in the wall"
    );
    let inside = ps.x.iter().filter(|&&p| mesh.sdf(p) < 0.0).count();
    assert!(inside >= 399, "{inside} of 400 inside");
    assert!(ps.v.iter().all(|v| (*v - Vec3::Y).length() < 1e-5));
    // the graph says what a mesh shape needs
    let o = run(&[
        "check",
        &graph("missile_tube"),
        "--set",
        "emitter.shape=mesh_surface",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("needs a mesh"), "{err}");
}

/// A glTF file (JSON + a binary buffer) of a unit cube under a node that scales it by 0.1
/// and moves it: read with its node transform, watertight, and usable as the tube.
#[test]
fn a_gltf_cube_is_read_with_its_node_transform() {
    let dir = tempfile::tempdir().unwrap();
    let corners: Vec<[f32; 3]> = (0..8)
        .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, (i >> 2) as f32])
        .collect();
    // two triangles per face, wound outwards
    let faces: [[u16; 4]; 6] = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let indices: Vec<u16> = faces
        .iter()
        .flat_map(|q| [q[0], q[1], q[2], q[0], q[2], q[3]])
        .collect();
    let mut bin = Vec::new();
    for c in &corners {
        for x in c {
            bin.extend_from_slice(&x.to_le_bytes());
        }
    }
    for i in &indices {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    std::fs::write(dir.path().join("cube.bin"), &bin).unwrap();
    let json = format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}],
        "nodes": [{{"mesh": 0, "scale": [0.1, 0.1, 0.1], "translation": [0.4, 0.2, 0.3]}}],
        "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}]}}],
        "buffers": [{{"uri": "cube.bin", "byteLength": {}}}],
        "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 96}},
                        {{"buffer": 0, "byteOffset": 96, "byteLength": 72}}],
        "accessors": [
          {{"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3",
            "min": [0, 0, 0], "max": [1, 1, 1]}},
          {{"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"}}]}}"#,
        bin.len()
    );
    let path = dir.path().join("cube.gltf");
    std::fs::write(&path, json).unwrap();
    let tris = gasfx::nodes::mesh::read_triangles(&path, &std::fs::read(&path).unwrap()).unwrap();
    assert_eq!(tris.len(), 12);
    assert!(gasfx::sim::shapes::is_closed(&tris));
    let lo = tris
        .iter()
        .flatten()
        .fold(Vec3::splat(9.0), |a, b| a.min(*b));
    let hi = tris
        .iter()
        .flatten()
        .fold(Vec3::splat(-9.0), |a, b| a.max(*b));
    assert!((lo - Vec3::new(0.4, 0.2, 0.3)).length() < 1e-6, "{lo}");
    assert!((hi - Vec3::new(0.5, 0.3, 0.4)).length() < 1e-6, "{hi}");
    let cube = gasfx::sim::shapes::MeshSdf::build("cube".into(), 3, tris, 0.005, 0.01);
    assert!(cube.sdf(Vec3::new(0.45, 0.25, 0.35)) < -0.04);
    assert!((cube.sdf(Vec3::new(0.6, 0.25, 0.35)) - 0.1).abs() < 0.01);
    let o = run(&[
        "check",
        &graph("missile_tube"),
        "--set",
        &format!("tube.file={}", path.display()),
    ]);
    assert_success(&o);
}

/// A disc emitter on a turned parent lies across its turned direction (turned once).
#[test]
fn a_disc_on_a_turned_parent_faces_its_turned_direction() {
    let turned = Motion {
        rotation: Track::constant(Vec3::new(0.0, 0.0, 90.0)),
        pivot: Vec3::ZERO,
        ..moving(Vec3::ZERO, Track::constant(Vec3::ZERO))
    };
    let mut e = Emitter::new(EmitterParams {
        shape: EmitShape::Disc { radius: 0.05 },
        rate: 200,
        parent: Some(turned),
        ..point_emitter(Vec3::ZERO)
    });
    let mut ps = Particles::default();
    e.emit(&mut ps, 1, false, 0.0, 0.0, 0.01, 1.0 / 30.0);
    // +y turned 90 degrees about z is −x: the disc is the plane x = 0
    for (x, v) in ps.x.iter().zip(&ps.v) {
        assert!(x.x.abs() < 1e-5, "{x} off the disc's plane");
        assert!((v.normalize() - Vec3::NEG_X).length() < 1e-4, "{v}");
    }
    assert!(
        ps.x.iter().any(|x| x.length() > 0.02),
        "a disc, not a point"
    );
}

/// A mesh is identified by its content: the same file named two ways gives the same
/// setup (checkpoints of one are valid for the other).
#[test]
fn a_mesh_is_identified_by_its_content_not_its_path() {
    let g = gasfx::graph::load_file(&common::graph_path("missile_tube")).unwrap();
    let mut h = g.clone();
    let abs = common::repo_path("assets/launch_tube.obj");
    gasfx::graph::apply_override(&mut h, &format!("tube.file={}", abs.display())).unwrap();
    let file = common::graph("missile_tube");
    let a = gasfx::compile::compile(&g, &file, 0.25).unwrap().setup;
    let b = gasfx::compile::compile(&h, "elsewhere.ron", 0.25)
        .unwrap()
        .setup;
    assert_eq!(
        gasfx::checkpoint::setup_hash(&a),
        gasfx::checkpoint::setup_hash(&b)
    );
}
