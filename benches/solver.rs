//! Solver benchmarks: pressure solve, full grid step, SPH substep, render splat.
//! `cargo bench --bench solver`; prints the machine load first (these machines are
//! shared: compare medians, and ratios measured in one run).

use criterion::{Criterion, criterion_group, criterion_main};
use gasfx::bench::{rand01, smoke_state};
use gasfx::sim::Dims;
use gasfx::sim::grid::GridSolver;
use gasfx::sim::pressure::{PoissonSolver, SolveParams};
use gasfx::sim::sph::{self, NeighbourGrid, Particles};
use glam::Vec3;
use std::hint::black_box;

fn pressure(c: &mut Criterion) {
    let mut g = c.benchmark_group("pressure_solve");
    g.sample_size(10);
    for n in [64usize, 128] {
        let d = Dims::new(n, n, n);
        let fluid = vec![1u8; d.len()];
        let mut open = [false; 6];
        open[3] = true;
        let mut solver = PoissonSolver::new(d, &fluid, open);
        let mut seed = 3;
        let b: Vec<f32> = (0..d.len()).map(|_| rand01(&mut seed) - 0.5).collect();
        let mut p = vec![0.0; d.len()];
        let st = solver.solve(&mut b.clone(), &mut p, SolveParams::default());
        eprintln!(
            "pressure {n}³: {} iterations to relative residual {:.2e}",
            st.iterations, st.relative_residual
        );
        g.bench_function(format!("{n}^3"), |bench| {
            bench.iter(|| {
                p.iter_mut().for_each(|x| *x = 0.0);
                black_box(solver.solve(&mut b.clone(), &mut p, SolveParams::default()))
            })
        });
    }
    g.finish();
}

fn grid_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("grid_step");
    g.sample_size(10);
    for (d, dx) in [
        (Dims::new(64, 64, 64), 0.0156),
        (Dims::new(128, 128, 128), 0.0078),
        (Dims::new(192, 128, 128), 0.0052),
    ] {
        let (p, s0) = smoke_state(d, dx);
        let mut solver = GridSolver::new(p, &s0);
        let mut s = s0.clone();
        g.bench_function(format!("{}x{}x{}", d.nx, d.ny, d.nz), |bench| {
            bench.iter(|| black_box(solver.step(&mut s, 1.0).unwrap()))
        });
    }
    g.finish();
}

fn sph_substep(c: &mut Criterion) {
    let mut g = c.benchmark_group("sph_substep");
    let p = gasfx::nodes::sph::defaults();
    for n in [600usize, 5000] {
        // a jet-like cloud: particles at about r0/2 spacing
        let mut ps = Particles::default();
        let mut seed = 5;
        let side = (n as f32).cbrt() * p.r0 * 0.5;
        for _ in 0..n {
            let x = Vec3::new(rand01(&mut seed), rand01(&mut seed), rand01(&mut seed)) * side;
            ps.push(x, Vec3::X * 3.0, p.r0, 10.0);
        }
        let mut nb = NeighbourGrid::default();
        let mut acc = Vec::new();
        g.bench_function(format!("{n}_particles"), |bench| {
            bench.iter(|| {
                nb.build(&ps.x, sph::max_radius(&p));
                sph::density_and_radius(&mut ps, &nb, &p);
                sph::sph_accelerations(&ps, &nb, &p, &mut acc);
                black_box(acc.len())
            })
        });
    }
    g.finish();
}

/// The render splat of the 256³ sparse Jet's last frame: its window (144 × 248 × 144
/// cells of 3.9 mm) and 3,600 particles in a column, radii between r_0 and 2 r_0 (each
/// splatted over 1.5 radii: ~3,300 cells a particle, 12 M transfers).
fn render_splat(c: &mut Criterion) {
    use gasfx::sim::coupling::splat_render_density;
    use gasfx::sim::grid::Merged;
    let mut g = c.benchmark_group("render_splat");
    g.sample_size(10);
    let d = Dims::new(144, 248, 144);
    let (mut gp, _) = smoke_state(Dims::new(8, 8, 8), 0.0039);
    gp.dims = d;
    let grid = gasfx::sim::GridState::new(d);
    let sp = gasfx::nodes::sph::defaults();
    let mut ps = Particles::default();
    let mut seed = 9;
    let size = gp.extent();
    for _ in 0..3600 {
        let (a, b, h) = (rand01(&mut seed), rand01(&mut seed), rand01(&mut seed));
        let x = Vec3::new(
            0.5 + 0.15 * (a - 0.5),
            0.05 + 0.9 * h,
            0.5 + 0.15 * (b - 0.5),
        ) * size;
        ps.push(x, Vec3::Y, sp.r0 * (1.0 + rand01(&mut seed)), 10.0);
    }
    let (mut out, mut lists) = (Merged::default(), Vec::new());
    g.bench_function("144x248x144_3600", |bench| {
        bench.iter(|| {
            out.reset(d.len(), false);
            splat_render_density(&ps, &grid, &mut out, &gp, 0.5, sp.mass, &mut lists);
            black_box(out.density()[d.len() / 2])
        })
    });
    g.finish();
}

fn load(_: &mut Criterion) {
    let l = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    eprintln!(
        "machine load (1/5/15 min): {} | threads: {}",
        l.trim(),
        rayon::current_num_threads()
    );
}

criterion_group!(
    benches,
    load,
    pressure,
    grid_step,
    sph_substep,
    render_splat
);
criterion_main!(benches);
