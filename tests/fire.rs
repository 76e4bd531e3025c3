//! Combustion: what burns, what it gives, where it expands, on the grid and on the
//! particles; and the explosion scene's frames are the same bits on 1 and 2 threads and
//! after a resume.

mod common;

use common::{assert_success, graph, run};
use gasfx::sim::channels::Channel;
use gasfx::sim::grid::{Combustion, GridParams, GridSolver, GridState};
use gasfx::sim::{Dims, Simulation, SimulationSetup};
use glam::Vec3;

fn combustion() -> Combustion {
    Combustion {
        ignition: 100.0,
        burn_rate: 6.0,
        heat: 800.0,
        max_temperature: 1e5,
        smoke: 0.5,
        soot: 0.25,
        flame: 1.5,
        flame_lifetime: 0.2,
        expansion: 0.0,
    }
}

/// A still grid with a block of fuel at `temperature`, no forces but burning.
fn block(temperature: f32, cb: Combustion) -> (GridParams, GridState, Vec<usize>) {
    let d = Dims::new(16, 16, 16);
    let mut gp = GridParams::new(d, 0.02);
    gp.buoyancy_temperature = 0.0;
    gp.vorticity = 0.0;
    gp.combustion = Some(cb);
    let mut s = GridState::with_fire(d, true);
    let mut cells = Vec::new();
    for c in 0..d.len() {
        let (i, j, k) = d.ijk(c);
        if (6..10).contains(&i) && (6..10).contains(&j) && (6..10).contains(&k) {
            s.scalars[Channel::Fuel][c] = 0.8;
            s.scalars[Channel::Temperature][c] = temperature;
            cells.push(c);
        }
    }
    (gp, s, cells)
}

fn total(v: &[f32]) -> f64 {
    v.iter().map(|&x| x as f64).sum()
}

#[test]
fn burnt_fuel_becomes_heat_smoke_soot_and_flame_in_the_stated_amounts() {
    let cb = combustion();
    let (gp, mut s, cells) = block(300.0, cb);
    let fuel0 = total(&s.scalars[Channel::Fuel]);
    let heat0 = total(&s.scalars[Channel::Temperature]);
    let mut solver = GridSolver::new(gp.clone(), &s);
    solver.step(&mut s, 1.0).unwrap();
    // nothing moves, so each cell burns 1 − e^(−rate·dt) of its fuel in place
    let f = 1.0 - (-cb.burn_rate * gp.dt).exp() as f64;
    let burnt = fuel0 - total(&s.scalars[Channel::Fuel]);
    assert!(
        (burnt - f * fuel0).abs() < 1e-5 * fuel0,
        "{burnt} vs {}",
        f * fuel0
    );
    for &c in &cells {
        let left = s.scalars[Channel::Fuel][c] as f64;
        assert!((left - 0.8 * (1.0 - f)).abs() < 1e-6, "{left}");
    }
    let heat = total(&s.scalars[Channel::Temperature]) - heat0;
    assert!(
        (heat - cb.heat as f64 * burnt).abs() < 1e-4 * heat,
        "{heat}"
    );
    let smoke = total(&s.scalars[Channel::Smoke]);
    assert!(
        (smoke - cb.smoke as f64 * burnt).abs() < 1e-5 * smoke,
        "{smoke}"
    );
    let soot = total(&s.scalars[Channel::Soot]);
    assert!(
        (soot - cb.soot as f64 * burnt).abs() < 1e-5 * soot,
        "{soot}"
    );
    // flame is made, then fades over the step with its lifetime
    let flame = total(&s.scalars[Channel::Flame]);
    let fade = (-gp.dt / cb.flame_lifetime).exp() as f64;
    let want = cb.flame as f64 * burnt * fade;
    assert!((flame - want).abs() < 1e-4 * want, "{flame} vs {want}");
}

#[test]
fn fuel_below_the_ignition_temperature_does_not_burn() {
    let (gp, mut s, _) = block(99.0, combustion());
    let fuel0 = s.scalars[Channel::Fuel].clone();
    let mut solver = GridSolver::new(gp, &s);
    solver.step(&mut s, 1.0).unwrap();
    assert_eq!(
        s.scalars[Channel::Fuel],
        fuel0,
        "cold fuel stays, bit for bit"
    );
    assert_eq!(total(&s.scalars[Channel::Flame]), 0.0);
    assert_eq!(total(&s.scalars[Channel::Smoke]), 0.0);
    assert_eq!(total(&s.scalars[Channel::Soot]), 0.0);
}

/// Grid burning heats a cell by heat × burnt / cell_mass, the same law as a particle of
/// that mass: twice the mass, half the rise (and the same fuel burnt).
#[test]
fn grid_heating_is_per_unit_of_the_cells_mass() {
    let rise = |mass: f32| {
        let (gp, mut s, cells) = block(300.0, combustion());
        let t0 = total(&s.scalars[Channel::Temperature]);
        let f0 = total(&s.scalars[Channel::Fuel]);
        GridSolver::new(gp, &s).step(&mut s, mass).unwrap();
        assert!(!cells.is_empty());
        (
            total(&s.scalars[Channel::Temperature]) - t0,
            f0 - total(&s.scalars[Channel::Fuel]),
        )
    };
    let (r1, b1) = rise(1.0);
    let (r2, b2) = rise(2.0);
    assert!(r1 > 0.0 && b1 > 0.0);
    assert!(
        (b1 - b2).abs() < 1e-9 * b1,
        "the same fuel burns: {b1} vs {b2}"
    );
    assert!((r2 - 0.5 * r1).abs() < 1e-4 * r1, "{r2} vs half of {r1}");
}

/// Burning heats the gas to at most the combustion's max_temperature (the adiabatic
/// flame temperature), on the grid and on a particle; gas already hotter keeps its heat.
#[test]
fn burning_stops_heating_at_the_flame_temperature() {
    let cb = Combustion {
        heat: 1e5,
        max_temperature: 1000.0,
        ..combustion()
    };
    let (gp, mut s, cells) = block(300.0, cb);
    // one cell already above the cap
    s.scalars[Channel::Temperature][cells[0]] = 1500.0;
    GridSolver::new(gp, &s).step(&mut s, 1.0).unwrap();
    let t = &s.scalars[Channel::Temperature];
    assert!(
        (t[cells[0]] - 1500.0).abs() < 1e-3,
        "hotter gas keeps its heat"
    );
    for &c in &cells[1..] {
        assert!(t[c] > 300.0 && t[c] <= 1000.0 + 1e-3, "cell {c}: {}", t[c]);
    }
    assert!(
        cells[1..].iter().any(|&c| (t[c] - 1000.0).abs() < 1e-3),
        "the cap is reached"
    );
    assert_eq!(cb.heated(900.0, 1.0), 1000.0);
    assert_eq!(cb.heated(900.0, 1e-6), 900.0 + 1e5 * 1e-6);
    assert_eq!(cb.heated(1200.0, 1.0), 1200.0);
}

/// Fuel a particle burns makes the same smoke on the grid as that fuel burnt in a cell
/// (smoke × burnt × the particle's mass, spread trilinearly), and the same soot on the
/// particle; before this, particle burning made no smoke at all.
#[test]
fn particle_burning_makes_the_smoke_grid_burning_makes() {
    let d = Dims::new(12, 12, 12);
    let mut gp = GridParams::new(d, 0.02);
    let cb = combustion();
    gp.combustion = Some(cb);
    let mut g = GridState::with_fire(d, true);
    let mut ps = gasfx::sim::sph::Particles::with_fire(true);
    for (n, x) in [
        [0.113, 0.121, 0.097],
        [0.05, 0.2, 0.17],
        [0.001, 0.239, 0.12],
    ]
    .into_iter()
    .enumerate()
    {
        ps.push(Vec3::from_array(x), Vec3::ZERO, 0.02, 400.0);
        ps.carried[Channel::Fuel][n] = 0.3 + 0.2 * n as f32;
    }
    let fuel0 = total(&ps.carried[Channel::Fuel]);
    let (dt, mass) = (0.01, 0.7);
    gasfx::sim::world::burn_particles(&mut ps, &mut g, &gp, &cb, dt, mass);
    let burnt = fuel0 - total(&ps.carried[Channel::Fuel]);
    assert!(burnt > 0.0);
    let smoke = total(&g.scalars[Channel::Smoke]);
    let want = cb.smoke as f64 * burnt * mass as f64;
    assert!((smoke - want).abs() < 1e-5 * want, "{smoke} vs {want}");
    let soot = total(&ps.carried[Channel::Soot]);
    assert!((soot - cb.soot as f64 * burnt).abs() < 1e-6, "{soot}");
    assert_eq!(
        total(&g.scalars[Channel::Soot]),
        0.0,
        "soot stays on the particle"
    );
}

/// A burning box closed on every side cannot grow: the step reports the expansion the
/// solve cancelled (all of it), where the same box with an open side reports none.
#[test]
fn a_closed_box_reports_the_expansion_it_cancels() {
    use gasfx::sim::grid::Boundary;
    let cb = Combustion {
        expansion: 2.0,
        ..combustion()
    };
    let cancelled = |closed: bool| {
        let (mut gp, mut s, cells) = block(300.0, cb);
        if closed {
            gp.boundary = [Boundary::Closed; 6];
        }
        let fuel0: f64 = cells
            .iter()
            .map(|&c| s.scalars[Channel::Fuel][c] as f64)
            .sum();
        let r = GridSolver::new(gp.clone(), &s).step(&mut s, 1.0).unwrap();
        let burnt = fuel0
            - cells
                .iter()
                .map(|&c| s.scalars[Channel::Fuel][c] as f64)
                .sum::<f64>();
        (
            r.cancelled_expansion,
            cb.expansion as f64 * burnt * (gp.dx as f64).powi(3),
        )
    };
    let (open, _) = cancelled(false);
    assert_eq!(open, 0.0);
    let (closed, asked) = cancelled(true);
    assert!(asked > 0.0);
    assert!((closed - asked).abs() < 1e-4 * asked, "{closed} vs {asked}");
}

#[test]
fn burning_gas_expands_at_the_stated_rate() {
    let cb = Combustion {
        expansion: 2.0,
        ..combustion()
    };
    let (gp, mut s, cells) = block(300.0, cb);
    let fuel0 = s.scalars[Channel::Fuel].clone();
    let mut solver = GridSolver::new(gp.clone(), &s);
    solver.step(&mut s, 1.0).unwrap();
    // the projection leaves ∇·u = expansion × burnt / dt in each burning cell
    let d = gp.dims;
    let div = |c: usize| {
        let (i, j, k) = d.ijk(c);
        let f = |a: usize, lo: [usize; 3]| {
            let fd = d.face(a);
            let mut hi = lo;
            hi[a] += 1;
            s.face_array(a)[fd.idx(hi[0], hi[1], hi[2])]
                - s.face_array(a)[fd.idx(lo[0], lo[1], lo[2])]
        };
        (f(0, [i, j, k]) + f(1, [i, j, k]) + f(2, [i, j, k])) / gp.dx
    };
    let mut outward = 0.0;
    for &c in &cells {
        let burnt = fuel0[c] - s.scalars[Channel::Fuel][c];
        let want = cb.expansion * burnt / gp.dt;
        assert!(
            (div(c) - want).abs() < 1e-3 * want,
            "cell {c}: {} vs {want}",
            div(c)
        );
        outward += div(c);
    }
    assert!(outward > 0.0);
    // and nowhere else
    for c in (0..d.len()).filter(|c| !cells.contains(c)) {
        assert!(
            div(c).abs() < 1e-3 * outward / cells.len() as f32,
            "cell {c}: {}",
            div(c)
        );
    }
}

/// The explosion's hot, fuel-laden particles (conversion threshold 0, so all stay particles):
/// each burns, its temperature rising by exactly heat × the fuel it burnt, and carries
/// flame and soot (soot × the fuel it burnt); the merged output shows the particles'
/// flame, soot and heat.
#[test]
fn particles_burn_and_their_fire_reaches_the_output() {
    let g = gasfx::graph::load_file(std::path::Path::new(&graph("explosion"))).unwrap();
    let mut setup: SimulationSetup = gasfx::compile::compile(&g, "explosion", 0.5).unwrap().setup;
    // convert nothing (the splat needs the converter's alpha)
    setup.coupling.convert.as_mut().unwrap().threshold = 0.0;
    setup
        .grid
        .combustion
        .as_mut()
        .expect("the explosion burns")
        .soot = 0.3;
    // no flame-temperature cap, so each rise is exactly heat × burnt
    setup.grid.combustion.as_mut().unwrap().max_temperature = 1e9;
    let cb = setup.grid.combustion.unwrap();
    let (t0, fuel0) = (setup.emitters[0].temperature, setup.emitters[0].fuel);
    let mut sim = Simulation::new(setup);
    let r = sim.step_frame().unwrap();
    assert_eq!(r.particles, 1500, "{r:?}");
    let ps = &sim.particles;
    for i in 0..ps.len() {
        let burnt = fuel0 - ps.carried[Channel::Fuel][i];
        assert!(burnt > 0.0, "particle {i} burnt nothing");
        let rise = ps.temperature[i] - t0;
        assert!(
            (rise - cb.heat * burnt).abs() <= 1e-3 * rise,
            "particle {i}: {rise} vs {}",
            cb.heat * burnt
        );
        let flame = ps.carried[Channel::Flame][i];
        assert!(flame > 0.0 && flame <= cb.flame * burnt);
        let soot = ps.carried[Channel::Soot][i];
        assert!(
            (soot - cb.soot * burnt).abs() <= 1e-5 * soot,
            "particle {i}: soot {soot} vs {}",
            cb.soot * burnt
        );
    }
    let m = sim.merged();
    for c in [Channel::Flame, Channel::Soot] {
        assert!(
            total(m.channel(c).unwrap()) > 0.0,
            "the particles' {} is in the output",
            c.name()
        );
    }
    assert_eq!(
        total(&sim.grid.scalars[Channel::Flame]),
        0.0,
        "none of it on the grid"
    );
    let hottest = m.fields[Channel::Temperature]
        .iter()
        .cloned()
        .fold(0.0f32, f32::max);
    assert!(hottest > t0, "{hottest}");
}

/// A converted particle gives the grid all its fuel, flame and soot (like its smoke, eq
/// 14): Σ over the cells = its fuel (flame, soot) × m.
#[test]
fn conversion_carries_the_particles_fuel_and_flame_into_the_grid() {
    use gasfx::sim::coupling::{ConvertParams, Masses, SpeedCriterion, convert_particle};
    let d = Dims::new(12, 12, 12);
    let mut gp = GridParams::new(d, 0.02);
    gp.combustion = Some(combustion());
    let mut g = GridState::with_fire(d, true);
    let mut ps = gasfx::sim::sph::Particles::with_fire(true);
    ps.push(
        Vec3::new(0.113, 0.121, 0.097),
        Vec3::new(0.5, 0.2, 0.0),
        0.02,
        200.0,
    );
    ps.carried[Channel::Fuel][0] = 0.7;
    ps.carried[Channel::Flame][0] = 0.3;
    ps.carried[Channel::Soot][0] = 0.2;
    let cp = ConvertParams {
        threshold: 5.0,
        criterion: SpeedCriterion::Absolute,
        rt: 0.03,
        alpha: 0.4,
        beta: 0.1,
        min_age: 0.0,
    };
    let m = Masses {
        particle: 2.0,
        cell: 1.0,
    };
    convert_particle(&ps, 0, &mut g, &gp, &cp, m, &mut Vec::new());
    let fuel = total(&g.scalars[Channel::Fuel]);
    let flame = total(&g.scalars[Channel::Flame]);
    assert!((fuel - 1.4).abs() < 1e-6, "{fuel}");
    assert!((flame - 0.6).abs() < 1e-6, "{flame}");
    let soot = total(&g.scalars[Channel::Soot]);
    assert!((soot - 0.4).abs() < 1e-6, "{soot}");
    let smoke = total(&g.scalars[Channel::Smoke]);
    assert!((smoke - 0.8).abs() < 1e-6, "{smoke}");
}

#[test]
fn the_explosion_is_the_same_bits_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let hashes_of = |threads: &str| {
        let out = dir.path().join(format!("ex{threads}"));
        assert_success(&run(&[
            "run",
            &graph("explosion"),
            "--scale",
            "0.25",
            "--frames",
            "1-4",
            "--threads",
            threads,
            "--quiet",
            "--volumes",
            "vdb",
            "--out",
            out.to_str().unwrap(),
        ]));
        let png = std::fs::read(out.join("frames/beauty.0004.png")).unwrap();
        let vdb = std::fs::read(out.join("volumes/volume.0004.vdb")).unwrap();
        (
            common::stats_lines(&out)
                .iter()
                .map(|v| v["density_hash"].clone())
                .collect::<Vec<_>>(),
            png,
            vdb,
        )
    };
    assert_eq!(hashes_of("1"), hashes_of("2"));
}

/// Fuel and flame, on the grid and on the particles, are in the checkpoint: a run
/// stopped after frame 2 and resumed gives frames 3-4 with the same bits as one run.
#[test]
fn a_resumed_explosion_is_the_same_bits() {
    let dir = tempfile::tempdir().unwrap();
    let go = |out: &std::path::Path, frames: &str, resume: bool| {
        let mut a = vec![
            "run".to_string(),
            graph("explosion"),
            "--scale".into(),
            "0.25".into(),
            "--frames".into(),
            frames.into(),
            "--quiet".into(),
            "--no-render".into(),
            "--volumes".into(),
            "vdb".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
        ];
        if resume {
            a.push("--resume".into());
        }
        assert_success(&run(&a));
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    go(&a, "1-4", false);
    go(&b, "1-2", false);
    go(&b, "1-4", true);
    for f in 3..=4 {
        let name = format!("volumes/volume.{f:04}.vdb");
        assert_eq!(
            std::fs::read(a.join(&name)).unwrap(),
            std::fs::read(b.join(&name)).unwrap(),
            "{name}"
        );
    }
}
