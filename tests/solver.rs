//! Physics properties of the solver core, through its public API.

use gasfx::sim::channels::Channel;
use gasfx::sim::coupling::{ConvertParams, CouplingParams, DragParams, SpeedCriterion};
use gasfx::sim::emitter::{EmitShape, EmitterParams};
use gasfx::sim::grid::{Boundary, GridParams, GridSolver, GridState};
use gasfx::sim::shapes::Shape;
use gasfx::sim::{Dims, Simulation, SimulationSetup};
use glam::Vec3;

fn rand_field(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f32 / (1u64 << 31) as f32) - 0.5
        })
        .collect()
}

fn quiet(mut p: GridParams) -> GridParams {
    p.buoyancy_temperature = 0.0;
    p.buoyancy_smoke = 0.0;
    p.vorticity = 0.0;
    p
}

fn flux(s: &GridState, i: usize, j: usize, k: usize) -> f32 {
    let d = s.dims;
    (s.u[d.face(0).idx(i + 1, j, k)] - s.u[d.face(0).idx(i, j, k)])
        + (s.v[d.face(1).idx(i, j + 1, k)] - s.v[d.face(1).idx(i, j, k)])
        + (s.w[d.face(2).idx(i, j, k + 1)] - s.w[d.face(2).idx(i, j, k)])
}

#[test]
fn projection_removes_divergence_and_blocks_solid_faces() {
    let d = Dims::new(32, 32, 32);
    let p = quiet(GridParams::new(d, 0.01));
    let mut s = GridState::new(d);
    s.rasterize_solids(
        &p,
        &Shape::Sphere {
            center: Vec3::splat(0.16),
            radius: 0.06,
        },
    );
    s.u = rand_field(s.u.len(), 1);
    s.v = rand_field(s.v.len(), 2);
    s.w = rand_field(s.w.len(), 3);
    s.zero_solid_faces(&p);
    let before = (0..d.len())
        .map(|c| {
            let (i, j, k) = d.ijk(c);
            (flux(&s, i, j, k) / p.dx).abs()
        })
        .fold(0.0, f32::max);
    let mut solver = GridSolver::new(p.clone(), &s);
    let (stats, maxdiv) = solver.project(&mut s);
    assert!(stats.relative_residual <= 1e-5);
    // The residual is ‖b‖-relative with b = (dx/Δt)·flux: a 1e-5 relative residual leaves
    // divergences around 1e-5 of the initial ones per cell; allow 100x for the max norm.
    assert!(
        maxdiv < 1e-3 * before as f64,
        "max div {maxdiv} (before {before})"
    );
    for c in 0..d.len() {
        if s.solid[c] != 0 {
            let (i, j, k) = d.ijk(c);
            assert_eq!(s.u[d.face(0).idx(i, j, k)], 0.0);
            assert_eq!(s.u[d.face(0).idx(i + 1, j, k)], 0.0);
            assert_eq!(s.v[d.face(1).idx(i, j, k)], 0.0);
            assert_eq!(s.v[d.face(1).idx(i, j + 1, k)], 0.0);
            assert_eq!(s.w[d.face(2).idx(i, j, k)], 0.0);
            assert_eq!(s.w[d.face(2).idx(i, j, k + 1)], 0.0);
        }
    }
    // the closed floor carries no flow
    for k in 0..d.nz {
        for i in 0..d.nx {
            assert_eq!(s.v[d.face(1).idx(i, 0, k)], 0.0);
        }
    }
}

#[test]
fn effective_pressure_produces_the_divergence_it_should() {
    let d = Dims::new(24, 24, 24);
    let mut p = quiet(GridParams::new(d, 0.01));
    p.boundary = [Boundary::Open; 6];
    let mut s = GridState::new(d);
    let c = d.idx(12, 12, 12);
    let q = 0.05f32;
    // two conversions' shares in one cell: the projection sums them
    s.effective_pressure.push((c as u32, 0.25 * q));
    s.effective_pressure.push((c as u32, 0.75 * q));
    let mut solver = GridSolver::new(p.clone(), &s);
    solver.project(&mut s);
    // u −= Δt/dx ∇Δp on a field that was divergence free: the cell gets a source of
    // 6 q Δt/dx² and each face neighbour a sink of q Δt/dx²
    let k = p.dt / (p.dx * p.dx);
    let div_c = flux(&s, 12, 12, 12) / p.dx;
    let div_n = flux(&s, 13, 12, 12) / p.dx;
    assert!((div_c - 6.0 * q * k).abs() < 1e-3 * 6.0 * q * k, "{div_c}");
    assert!((div_n + q * k).abs() < 1e-3 * q * k, "{div_n}");
    // far away the field stays divergence free
    assert!((flux(&s, 3, 3, 3) / p.dx).abs() < 1e-4);
}

#[test]
fn buoyant_hot_blob_rises() {
    let d = Dims::new(24, 32, 24);
    let mut p = GridParams::new(d, 0.01);
    p.buoyancy_temperature = 1.0;
    p.vorticity = 0.0;
    let mut s = GridState::new(d);
    let centroid_y = |s: &GridState| {
        let mut m = 0.0f64;
        let mut y = 0.0f64;
        for c in 0..d.len() {
            let (_, j, _) = d.ijk(c);
            m += s.scalars[Channel::Smoke][c] as f64;
            y += s.scalars[Channel::Smoke][c] as f64 * j as f64;
        }
        y / m
    };
    for c in 0..d.len() {
        let (i, j, k) = d.ijk(c);
        let r2 = ((i as f32 - 12.0).powi(2) + (j as f32 - 8.0).powi(2) + (k as f32 - 12.0).powi(2))
            / 9.0;
        let b = (-r2).exp();
        s.scalars[Channel::Smoke][c] = b;
        s.scalars[Channel::Temperature][c] = 10.0 * b;
    }
    let y0 = centroid_y(&s);
    let mut solver = GridSolver::new(p, &s);
    for _ in 0..10 {
        solver.step(&mut s, 1.0).unwrap();
    }
    let y1 = centroid_y(&s);
    assert!(y1 > y0 + 2.0, "centroid {y0} -> {y1}");
}

#[test]
fn temperature_diffuses_and_smoke_does_not() {
    let d = Dims::new(16, 16, 16);
    let mut p = quiet(GridParams::new(d, 0.01));
    p.temperature_diffusion = 1e-3;
    let mut s = GridState::new(d);
    let c = d.idx(8, 8, 8);
    s.scalars[Channel::Smoke][c] = 1.0;
    s.scalars[Channel::Temperature][c] = 1.0;
    let mut solver = GridSolver::new(p, &s);
    solver.step(&mut s, 1.0).unwrap();
    // no flow: advection leaves both alone, diffusion spreads the temperature only
    assert_eq!(s.scalars[Channel::Smoke][c], 1.0);
    assert_eq!(s.scalars[Channel::Smoke][c + 1], 0.0);
    assert!(s.scalars[Channel::Temperature][c] < 0.9);
    assert!(s.scalars[Channel::Temperature][c + 1] > 0.01);
    let total: f64 = s.scalars[Channel::Temperature]
        .iter()
        .map(|&t| t as f64)
        .sum();
    assert!(
        (total - 1.0).abs() < 1e-5,
        "diffusion conserves heat: {total}"
    );
}

fn coupled_setup() -> SimulationSetup {
    let obstacle = Shape::Sphere {
        center: Vec3::new(0.078, 0.15, 0.078),
        radius: 0.02,
    };
    let d = Dims::new(20, 28, 20);
    let mut grid = GridParams::new(d, 0.0078);
    grid.buoyancy_temperature = 0.05;
    SimulationSetup {
        grid,
        sph: Some(gasfx::nodes::sph::defaults()),
        coupling: CouplingParams {
            drag: Some(DragParams { kd: 3.2 }),
            convert: Some(ConvertParams {
                threshold: 5.0,
                criterion: SpeedCriterion::Absolute,
                rt: 0.015,
                alpha: 0.6,
                beta: 0.2,
                min_age: 0.0,
            }),
            cell_mass: 1.0,
        },
        emitters: vec![EmitterParams {
            shape: EmitShape::Disc { radius: 0.01 },
            position: Vec3::new(0.078, 0.02, 0.078),
            velocity: Vec3::ZERO,
            acceleration: Vec3::ZERO,
            direction: Vec3::Y,
            speed: 2.0,
            spread_deg: 8.0,
            rate: 20,
            burst: 0,
            temperature: 5.0,
            start_frame: 0,
            end_frame: -1,
            seed: 9,
            ambient: 1.0,
            fuel: 0.0,
            path: None,
            parent: None,
        }],
        substeps: 3,
        grid_steps_per_frame: 1,
        obstacles: Some(obstacle.clone()),
        particle_obstacles: Some(obstacle),
        sources: vec![],
        divergence_sources: vec![],
        forces: vec![],
    }
}

#[test]
fn coupled_run_is_bit_identical_on_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = Simulation::new(coupled_setup());
            let mut reports = Vec::new();
            for _ in 0..6 {
                reports.push(sim.step_frame().unwrap());
            }
            (sim.grid.clone(), sim.particles.clone(), reports)
        })
    };
    let (g1, p1, r1) = run(1);
    let (g2, p2, r2) = run(2);
    assert!(
        r1.iter().map(|r| r.converted).sum::<usize>() > 0,
        "the run must convert"
    );
    assert!(!p1.is_empty());
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&g1.u), bits(&g2.u));
    assert_eq!(bits(&g1.v), bits(&g2.v));
    assert_eq!(
        bits(&g1.scalars[Channel::Smoke]),
        bits(&g2.scalars[Channel::Smoke])
    );
    assert_eq!(
        bits(&g1.scalars[Channel::Temperature]),
        bits(&g2.scalars[Channel::Temperature])
    );
    assert_eq!(p1, p2);
    for (a, b) in r1.iter().zip(&r2) {
        assert_eq!(a.smoke_total.to_bits(), b.smoke_total.to_bits());
        assert_eq!(a.pressure_iterations, b.pressure_iterations);
    }
}

#[test]
fn coupled_frame_reports_are_consistent() {
    let mut sim = Simulation::new(coupled_setup());
    let mut alive = 0i64;
    for f in 1..=5 {
        let r = sim.step_frame().unwrap();
        assert_eq!(r.frame, f);
        alive += r.emitted as i64 - r.converted as i64 - r.lost as i64;
        assert_eq!(r.particles as i64, alive, "particle bookkeeping");
        assert!(r.pressure_residual <= 1e-5);
        assert!(r.smoke_total > 0.0);
        assert!(r.max_divergence < 1e-2, "{}", r.max_divergence);
    }
}

#[test]
fn nan_is_reported_with_stage_and_field() {
    let d = Dims::new(8, 8, 8);
    let p = GridParams::new(d, 0.01);
    let mut s = GridState::new(d);
    s.scalars[Channel::Smoke][10] = f32::NAN;
    let mut solver = GridSolver::new(p, &s);
    let e = solver.step(&mut s, 1.0).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("`smoke`") && msg.contains("`forces`"), "{msg}");
}
