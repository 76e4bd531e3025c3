//! The solver's tests: convergence (flat iteration counts, thin channels, a closed box)
//! and the fused passes against the per-cell definitions, bit for bit, on 1–4 threads.

use super::smoother::{Pass, smooth, smooth_dot};
use super::system::{Level, inner_row, nb_sum, residual, weighted_nb_sum};
use super::transfer::{Coarse, prolong_slab};
use super::*;
use crate::sim::field::on_threads;

fn random_rhs(n: usize, seed: u64) -> Vec<f32> {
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

fn iterations_for(n: usize) -> usize {
    let d = Dims::new(n, n, n);
    let mut fluid = vec![1u8; d.len()];
    // a solid block in the middle, so the hierarchy has to cope with obstacles
    for k in n / 3..n / 2 {
        for j in n / 3..2 * n / 3 {
            for i in n / 4..n / 2 {
                fluid[d.idx(i, j, k)] = 0;
            }
        }
    }
    let mut open = [false; 6];
    open[3] = true; // open top, like a smoke scene
    let mut solver = PoissonSolver::new(d, &fluid, open);
    let b = random_rhs(d.len(), 7);
    let mut p = vec![0.0; d.len()];
    let st = solver.solve(&mut b.clone(), &mut p, SolveParams::default());
    assert!(st.relative_residual <= 1e-5, "{st:?}");
    // Check the reported residual independently.
    let mut ap = vec![0.0; d.len()];
    solver.apply(&p, &mut ap);
    let (mut rr, mut bb) = (0.0f64, 0.0f64);
    for c in 0..d.len() {
        if solver.fluid()[c] != 0 {
            rr += ((b[c] - ap[c]) as f64).powi(2);
            bb += (b[c] as f64).powi(2);
        }
    }
    assert!((rr / bb).sqrt() <= 1.01e-5);
    st.iterations
}

#[test]
fn mgpcg_converges_with_flat_iteration_count() {
    let small = iterations_for(32);
    let large = iterations_for(64);
    eprintln!("MGPCG iterations: 32³ {small}, 64³ {large}");
    assert!(small <= 20, "32³ took {small} iterations");
    assert!(large <= small + 3, "32³: {small}, 64³: {large}");
}

/// A wall across the box with a one-cell slit (the rocket's underground channel in
/// miniature): the coarse levels carry the slit as face fractions, which keeps the
/// iteration count within a bound the plain coarse operator exceeds. A box without
/// solids keeps the plain operator on every level.
#[test]
fn a_thin_slit_keeps_the_iteration_count_low() {
    let n = 64;
    let d = Dims::new(n, n, n);
    let mut fluid = vec![1u8; d.len()];
    for k in 0..n {
        for i in 0..n {
            for j in n / 3..n / 3 + 3 {
                if i != n / 2 + 1 {
                    fluid[d.idx(i, j, k)] = 0;
                }
            }
        }
    }
    let mut open = [false; 6];
    open[3] = true;
    let mut solver = PoissonSolver::new(d, &fluid, open);
    let mut b = random_rhs(d.len(), 5);
    let mut p = vec![0.0; d.len()];
    let st = solver.solve(&mut b, &mut p, SolveParams::default());
    eprintln!("slit 64³: {st:?}");
    assert!(solver.levels[1..].iter().any(|l| l.weights.is_some()));
    assert!(st.relative_residual <= 1e-5, "{st:?}");
    assert!(st.iterations <= 15, "{st:?}");
    let plain = PoissonSolver::new(d, &vec![1u8; d.len()], open);
    assert!(plain.levels.iter().all(|l| l.weights.is_none()));
}

/// The level's smoothing passes and residual one cell at a time, straight from the
/// definitions (`nb_sum` / `weighted_nb_sum`): the reference of the row kernels.
fn reference_pass(lv: &mut Level, pass: Pass) {
    let d = lv.dims;
    for c in 0..d.len() {
        let (i, j, k) = d.ijk(c);
        let red = (i + j + k) % 2 == 0;
        let diag = |c: usize| match &lv.weights {
            Some(w) => w.diag[c],
            None => f32::from(lv.diag[c]),
        };
        match pass {
            Pass::FirstRed => {
                lv.x[c] = if red && lv.fluid[c] != 0 {
                    (lv.b[c] + 0.0) / diag(c)
                } else {
                    0.0
                };
            }
            Pass::Colour(col) if (i + j + k) % 2 == col && lv.fluid[c] != 0 => {
                let nb = match &lv.weights {
                    Some(w) => weighted_nb_sum(d, w, |n| lv.x[n], (i, j, k), c),
                    None => nb_sum(d, &lv.x, (i, j, k), c, inner_row(d, j, k)),
                };
                lv.x[c] = (lv.b[c] + nb) / diag(c);
            }
            Pass::Colour(_) => {}
            Pass::Prolong(_) => unreachable!("the prolongation test forms it itself"),
            Pass::Residual => {
                lv.r[c] = if lv.fluid[c] == 0 {
                    0.0
                } else {
                    let ax = match &lv.weights {
                        Some(w) => {
                            w.diag[c] * lv.x[c] - weighted_nb_sum(d, w, |n| lv.x[n], (i, j, k), c)
                        }
                        None => {
                            f32::from(lv.diag[c]) * lv.x[c]
                                - nb_sum(d, &lv.x, (i, j, k), c, inner_row(d, j, k))
                        }
                    };
                    lv.b[c] - ax
                };
            }
        }
    }
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn fused_smoothing_and_the_residual_equal_the_per_cell_definitions_bit_for_bit() {
    // a plain level with scattered solids and a level with face fractions (the first
    // coarse level of a 64³ box with a slit wall)
    let d = Dims::new(41, 36, 48);
    let mut fluid: Vec<u8> = random_rhs(d.len(), 9)
        .iter()
        .map(|&r| u8::from(r > -0.35))
        .collect();
    fluid[d.idx(5, 5, 5)] = 1;
    let plain = PoissonSolver::new(d, &fluid, [true, false, false, true, false, true]);
    let n = 64;
    let sd = Dims::new(n, n, n);
    let mut slit = vec![1u8; sd.len()];
    for (c, f) in slit.iter_mut().enumerate() {
        let (i, j, _) = sd.ijk(c);
        if (n / 3..n / 3 + 3).contains(&j) && i != n / 2 + 1 {
            *f = 0;
        }
    }
    let weighted = PoissonSolver::new(sd, &slit, [false, false, false, true, false, false]);
    let passes = [
        Pass::FirstRed,
        Pass::Colour(1),
        Pass::Colour(0),
        Pass::Colour(1),
        Pass::Residual,
    ];
    assert!(
        plain.levels[0].weights.is_none() && weighted.levels[1].weights.is_some(),
        "one plain level and one with face fractions are under test"
    );
    // and a level with held tiles: rows that hold no fluid, and rows whose fluid span
    // ends inside the row (the kernels visit the spans only)
    let held_input: Vec<u8> = (0..d.len())
        .map(|c| {
            let (i, j, k) = d.ijk(c);
            if fluid[c] == 0 {
                0
            } else if i / 8 >= 3 || (j / 8 == 2 && k / 8 != 1) || (i < 2 && j > 30) {
                HELD
            } else {
                1
            }
        })
        .collect();
    let held = PoissonSolver::new(d, &held_input, [false; 6]);
    assert!(
        held.levels[0].spans.iter().any(|&(a, b)| a == b)
            && held.levels[0].spans.iter().any(|&(a, b)| a > 0 && b < d.nx),
        "empty rows and inner spans are under test"
    );
    for mut lv in [
        plain.levels[0].clone(),
        weighted.levels[1].clone(),
        held.levels[0].clone(),
    ] {
        assert!(
            lv.dims.len() >= SERIAL_BELOW,
            "the parallel schedule is under test"
        );
        lv.b = random_rhs(lv.dims.len(), 11);
        // the finest level borrows its x and r from the CG; standing alone it needs its own
        lv.x.resize(lv.dims.len(), 0.0);
        lv.r.resize(lv.dims.len(), 0.0);
        let mut want = lv.clone();
        for &p in &passes {
            reference_pass(&mut want, p);
        }
        for &p in &[Pass::Colour(0), Pass::Colour(1)] {
            reference_pass(&mut want, p);
        }
        for threads in [1, 2, 3, 4] {
            let mut got = lv.clone();
            on_threads(threads, || {
                smooth(&mut got, &passes);
                smooth(&mut got, &[Pass::Colour(0), Pass::Colour(1)]);
            });
            assert_eq!(
                bits(&got.x),
                bits(&want.x),
                "{threads} threads, weighted: {}",
                lv.weights.is_some()
            );
            assert_eq!(
                bits(&got.r),
                bits(&want.r),
                "{threads} threads: residual pass"
            );
        }
        // the residual against b − A x cell by cell
        let x = want.x.clone();
        let mut r = vec![0.0; x.len()];
        residual(
            lv.dims,
            &lv.diag,
            lv.weights.as_ref(),
            &lv.fluid,
            &lv.spans,
            &x,
            Some(&lv.b),
            &mut r,
            |_, _| (),
        );
        let dd = lv.dims;
        for c in 0..dd.len() {
            let (i, j, k) = dd.ijk(c);
            let want_r = if lv.fluid[c] == 0 {
                0.0
            } else {
                match &lv.weights {
                    Some(w) => {
                        lv.b[c]
                            - (w.diag[c] * x[c] - weighted_nb_sum(dd, w, |n| x[n], (i, j, k), c))
                    }
                    None => {
                        lv.b[c]
                            - (f32::from(lv.diag[c]) * x[c]
                                - nb_sum(dd, &x, (i, j, k), c, inner_row(dd, j, k)))
                    }
                }
            };
            assert_eq!(
                r[c].to_bits(),
                want_r.to_bits(),
                "residual at {:?}",
                (i, j, k)
            );
        }
    }
}

#[test]
fn r_dot_z_summed_by_the_last_pass_equals_its_own_pass_bit_for_bit() {
    // slabs of 64 × 64 = one SUM_CHUNK; scattered solids, one open side
    let d = Dims::new(64, 64, 40);
    let fluid: Vec<u8> = random_rhs(d.len(), 31)
        .iter()
        .map(|&r| u8::from(r > -0.4))
        .collect();
    let open = [false, false, false, true, false, false];
    let solver = PoissonSolver::new(d, &fluid, open);
    assert_eq!(solver.dots.len(), d.len() / SUM_CHUNK);
    let mut lv = solver.levels[0].clone();
    lv.b = random_rhs(d.len(), 32);
    lv.x.resize(d.len(), 0.0);
    lv.r.resize(d.len(), 0.0);
    let passes = [
        Pass::FirstRed,
        Pass::Colour(1),
        Pass::Colour(0),
        Pass::Colour(1),
    ];
    for threads in [1, 2, 3] {
        let mut got = lv.clone();
        let mut dots = vec![f64::NAN; d.len() / SUM_CHUNK];
        on_threads(threads, || smooth_dot(&mut got, &passes, Some(&mut dots)));
        let want = det_dot(&got.b, &got.x);
        let sum: f64 = dots.iter().sum();
        assert_eq!(sum.to_bits(), want.to_bits(), "{threads} threads");
    }
    // a whole solve: fused r·z against the separate pass (the solver without slots)
    let b = random_rhs(d.len(), 33);
    let params = SolveParams {
        tolerance: 1e-6,
        max_iterations: 40,
    };
    let run = |fused: bool| {
        let mut s = solver.clone();
        if !fused {
            s.dots.clear();
        }
        let (mut bb, mut p) = (b.clone(), vec![0.0; d.len()]);
        let stats = s.solve(&mut bb, &mut p, params);
        (stats.iterations, bits(&p))
    };
    let (fused, separate) = (run(true), run(false));
    assert!(fused.0 > 2, "{} iterations", fused.0);
    assert_eq!(fused, separate);
}

#[test]
fn the_fused_prolongation_pass_equals_prolongation_then_smoothing() {
    let n = 48;
    let d = Dims::new(n, n + 2, n - 3);
    let mut fluid = vec![1u8; d.len()];
    for (c, f) in fluid.iter_mut().enumerate() {
        let (i, j, _) = d.ijk(c);
        if j == n / 3 && i != 7 {
            *f = 0;
        }
    }
    let solver = PoissonSolver::new(d, &fluid, [false, false, false, true, false, false]);
    let (fine, coarse) = (&solver.levels[0], &solver.levels[1]);
    let cx = random_rhs(coarse.dims.len(), 21);
    let c = Coarse {
        t: &solver.transfers[0],
        dims: coarse.dims,
        x: &cx,
    };
    let mut lv = fine.clone();
    lv.b = random_rhs(d.len(), 22);
    lv.x = random_rhs(d.len(), 23);
    lv.r.resize(d.len(), 0.0);
    let mut want = lv.clone();
    let mut tmp = vec![0.0; d.nx];
    for (k, slab) in want.x.chunks_mut(d.slab()).enumerate() {
        prolong_slab(c, d, &fine.fluid, k, slab, &mut tmp);
    }
    for p in [Pass::Colour(1), Pass::Colour(0)] {
        reference_pass(&mut want, p);
    }
    for threads in [1, 2, 3] {
        let mut got = lv.clone();
        on_threads(threads, || {
            smooth(
                &mut got,
                &[Pass::Prolong(c), Pass::Colour(1), Pass::Colour(0)],
            )
        });
        assert_eq!(bits(&got.x), bits(&want.x), "{threads} threads");
    }
}

#[test]
fn closed_box_is_solved_up_to_a_constant() {
    let d = Dims::new(16, 16, 16);
    let fluid = vec![1u8; d.len()];
    let mut solver = PoissonSolver::new(d, &fluid, [false; 6]);
    let mut b = random_rhs(d.len(), 3);
    remove_mean(&mut b, &fluid);
    let mut p = vec![0.0; d.len()];
    let st = solver.solve(&mut b, &mut p, SolveParams::default());
    assert!(st.relative_residual <= 1e-5, "{st:?}");
}

/// Air sealed in by solids (a hollow shell in a box open at the top, and a second pocket
/// in a box closed all round) leaves the system: the solve converges to the tolerance
/// with a right-hand side whose mean in the pocket is not zero, where CG on the singular
/// pocket diverged (the coarse Missile tube did, its bore sealed at a quarter scale).
#[test]
fn sealed_pockets_leave_the_system_and_the_solve_converges() {
    let n = 24;
    let d = Dims::new(n, n, n);
    let mut fluid = vec![1u8; d.len()];
    // a solid shell from 6 to 17 with a hollow 8..15 inside
    for (c, f) in fluid.iter_mut().enumerate() {
        let (i, j, k) = d.ijk(c);
        let inside = |lo: usize, hi: usize| [i, j, k].iter().all(|&x| (lo..hi).contains(&x));
        if inside(6, 18) && !inside(8, 16) {
            *f = 0;
        }
    }
    let pocket = d.idx(10, 10, 10);
    for open in [[false, false, false, true, false, false], [false; 6]] {
        let mut solver = PoissonSolver::new(d, &fluid, open);
        assert_eq!(solver.fluid()[pocket], 0, "the pocket is no unknown");
        assert_eq!(solver.fluid()[d.idx(2, 2, 2)], 1, "the outside is");
        // a mean of 0.3 in the pocket: what no pressure there could balance
        let b: Vec<f32> = random_rhs(d.len(), 5)
            .iter()
            .enumerate()
            .map(|(c, x)| {
                let (i, j, k) = d.ijk(c);
                let sealed = [i, j, k].iter().all(|x| (8..16).contains(x));
                if sealed { x + 0.3 } else { *x }
            })
            .collect();
        let mut p = vec![0.0; d.len()];
        let st = solver.solve(&mut b.clone(), &mut p, SolveParams::default());
        assert!(st.relative_residual <= 1e-5, "{open:?}: {st:?}");
        assert!(p.iter().all(|x| x.is_finite()));
        assert_eq!(p[pocket], 0.0);
    }
}

/// The sealed-pocket finder by runs against a flood fill cell by cell (the definition):
/// random masks from sparse to dense solids, every side open or closed, the same cells.
#[test]
fn sealed_pockets_by_runs_are_the_flood_fills() {
    fn flood(d: Dims, fluid: &[u8], open: &Sides) -> Vec<u8> {
        let n = d.len();
        let mut label = vec![u32::MAX; n];
        let mut regions: Vec<(usize, bool)> = Vec::new();
        let len = [d.nx, d.ny, d.nz];
        let stride = [1, d.nx, d.nx * d.ny];
        for seed in 0..n {
            if fluid[seed] == 0 || label[seed] != u32::MAX {
                continue;
            }
            let id = regions.len() as u32;
            let (mut cells, mut side) = (0, false);
            label[seed] = id;
            let mut stack = vec![seed];
            while let Some(c) = stack.pop() {
                cells += 1;
                let (i, j, k) = d.ijk(c);
                let at = [i, j, k];
                for a in 0..3 {
                    let mut visit = |nb: usize, stack: &mut Vec<usize>| {
                        if fluid[nb] != 0 && label[nb] == u32::MAX {
                            label[nb] = id;
                            stack.push(nb);
                        }
                    };
                    if at[a] == 0 {
                        side |= open[2 * a];
                    } else {
                        visit(c - stride[a], &mut stack);
                    }
                    if at[a] + 1 == len[a] {
                        side |= open[2 * a + 1];
                    } else {
                        visit(c + stride[a], &mut stack);
                    }
                }
            }
            regions.push((cells, side));
        }
        let closed = !open.iter().any(|&o| o);
        let largest = regions
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.0.cmp(&b.1.0).then(b.0.cmp(&a.0)))
            .map(|(i, _)| i as u32);
        (0..n)
            .map(|c| {
                let l = label[c];
                u8::from(fluid[c] != 0 && (regions[l as usize].1 || (closed && Some(l) == largest)))
            })
            .collect()
    }
    let d = Dims::new(13, 9, 11);
    let mut pockets = 0;
    for (t, solid_share) in [0.1f32, 0.3, 0.5, 0.7].into_iter().enumerate() {
        for sides in [0u8, 0b000100, 0b111111, 0b101010, 0b010000] {
            let open: Sides = std::array::from_fn(|a| sides & (1 << a) != 0);
            let r = random_rhs(d.len(), 7 + t as u64 + 13 * sides as u64);
            let fluid: Vec<u8> = r
                .iter()
                .map(|&x| u8::from(x + 0.5 >= solid_share))
                .collect();
            let want = flood(d, &fluid, &open);
            assert_eq!(
                without_sealed_pockets(d, &fluid, &open, false),
                want,
                "{solid_share} {sides:b}"
            );
            pockets += fluid.iter().zip(&want).filter(|(f, w)| f != w).count();
        }
    }
    assert!(pockets > 100, "the masks seal cells away: {pockets}");
}

/// A solver rebuilt for a moved solid (`rebuild`, keeping its vectors) solves as one
/// built afresh on that mask, bit for bit, and differently from the old mask's.
#[test]
fn a_rebuilt_solver_is_a_new_one() {
    let d = Dims::new(21, 18, 20);
    let ball = |c: [f32; 3]| -> Vec<u8> {
        (0..d.len())
            .map(|i| {
                let (x, y, z) = d.ijk(i);
                let r2 = (x as f32 - c[0]).powi(2)
                    + (y as f32 - c[1]).powi(2)
                    + (z as f32 - c[2]).powi(2);
                u8::from(r2 > 16.0)
            })
            .collect()
    };
    let open = [true, true, false, true, true, true];
    let b = random_rhs(d.len(), 11);
    let solve = |s: &mut PoissonSolver| {
        let mut p = vec![0.0; d.len()];
        s.solve(&mut b.clone(), &mut p, SolveParams::default());
        p
    };
    let mut moved = PoissonSolver::new(d, &ball([6.0, 6.0, 6.0]), open);
    let before = solve(&mut moved);
    moved.rebuild(&ball([12.0, 9.0, 11.0]));
    let mut fresh = PoissonSolver::new(d, &ball([12.0, 9.0, 11.0]), open);
    let (p, q) = (solve(&mut moved), solve(&mut fresh));
    assert!(p.iter().zip(&q).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(p != before);
}

/// A level's equations, diagonal and face fractions (with their diagonal), as bits.
type LevelBits = (Vec<u8>, Vec<u8>, Option<Vec<u32>>);

/// Every level's [`LevelBits`].
fn level_bits(s: &PoissonSolver) -> Vec<LevelBits> {
    s.levels
        .iter()
        .map(|l| {
            let w = l.weights.as_ref().map(|w| {
                w.w.iter()
                    .flatten()
                    .chain(&w.diag)
                    .map(|x| x.to_bits())
                    .collect()
            });
            (l.fluid.clone(), l.diag.clone(), w)
        })
        .collect()
}

#[test]
fn a_rebuild_for_a_moved_solid_equals_a_solver_built_anew() {
    // odd dims (coarse levels round up), a still wall with a slit (weighted coarse
    // levels), and boxes of random sizes moving 0-3 cells a step each way, through the
    // wall and the sides
    let d = Dims::new(37, 30, 21);
    let wall = |i: usize, j: usize| i == 20 && !(10..12).contains(&j);
    let r = random_rhs(64, 99);
    let boxes: Vec<([i64; 3], [i64; 3], [i64; 3])> = (0..5)
        .map(|n| {
            let at = |x: f32, m: i64| ((x + 0.5) * m as f32) as i64;
            let start = [at(r[n], 37), at(r[n + 5], 30), at(r[n + 10], 21)];
            let size = [0, 1, 2].map(|a| 1 + at(r[n + 15 + a * 5], 6));
            let step = [0, 1, 2].map(|a| at(r[n + 30 + a * 5], 7) - 3);
            (start, size, step)
        })
        .collect();
    let mask = |t: i64| -> Vec<u8> {
        (0..d.len())
            .map(|c| {
                let (i, j, k) = d.ijk(c);
                let p = [i as i64, j as i64, k as i64];
                let inside = boxes.iter().any(|(s, z, v)| {
                    (0..3).all(|a| (s[a] + v[a] * t..s[a] + v[a] * t + z[a]).contains(&p[a]))
                });
                u8::from(!(wall(i, j) || inside))
            })
            .collect()
    };
    let mut updates = 0;
    for open in [[false, false, false, true, false, false], [true; 6]] {
        let mut s = PoissonSolver::new(d, &mask(0), open);
        for t in 1..24 {
            let before = s.inputs.is_some();
            s.rebuild(&mask(t));
            updates += usize::from(before);
            let fresh = PoissonSolver::new(d, &mask(t), open);
            assert_eq!(s.levels.len(), fresh.levels.len());
            assert!(
                level_bits(&s) == level_bits(&fresh),
                "step {t}, open {open:?}"
            );
            // and they solve alike
            if t % 6 == 0 {
                let b = random_rhs(d.len(), t as u64);
                let (mut p, mut q) = (vec![0.0; d.len()], vec![0.0; d.len()]);
                let mut fresh = fresh;
                let a = s.solve(&mut b.clone(), &mut p, SolveParams::default());
                let c = fresh.solve(&mut b.clone(), &mut q, SolveParams::default());
                assert_eq!(a, c);
                assert!(p.iter().zip(&q).all(|(x, y)| x.to_bits() == y.to_bits()));
            }
        }
    }
    assert!(updates > 40, "{updates} rebuilds after the first");
}

/// Held cells (Dirichlet cells inside the domain, `HELD`) against the whole system: a
/// pressure p* over every non-solid cell of a box with a solid block, its right-hand
/// side b = A p* from the solver without held cells; then tiles of 8³ held (as a sparse
/// window's tiles without gas are), each fluid cell's b plus its held neighbours' p*,
/// solved: p* again on the fluid cells. Closed all round the held cells alone bound
/// the system (no mean taken out); with an open side too. The multigrid keeps its
/// iteration count (the held tiles' faces reach the coarse levels as open faces), and
/// a held pocket behind a solid wall keeps the fluid beside it in the system.
#[test]
// the loops read a cell's neighbours by index
#[allow(clippy::needless_range_loop)]
fn held_cells_give_the_whole_systems_pressure_on_the_fluid() {
    let d = Dims::new(40, 32, 24);
    let mut fluid = vec![1u8; d.len()];
    for (c, f) in fluid.iter_mut().enumerate() {
        let (i, j, k) = d.ijk(c);
        if (12..20).contains(&i) && (4..10).contains(&j) && (6..18).contains(&k) {
            *f = 0;
        }
    }
    let want: Vec<f32> = random_rhs(d.len(), 11)
        .iter()
        .zip(&fluid)
        .map(|(&x, &f)| if f != 0 { x } else { 0.0 })
        .collect();
    // held: the tiles (i/8, j/8, k/8) with i/8 ≥ 3 (a slab of tiles along +x), and the
    // tile (0, 2, 1) (one inside the box, touching the −x side)
    let held_cell = |c: usize| {
        let (i, j, k) = d.ijk(c);
        i / 8 >= 3 || (i / 8, j / 8, k / 8) == (0, 2, 1)
    };
    for open in [[false; 6], [false, false, false, true, false, false]] {
        let mut whole = PoissonSolver::new(d, &fluid, open);
        let mut b = vec![0.0; d.len()];
        whole.apply(&want, &mut b);
        let mut dense_p = vec![0.0; d.len()];
        let mut dense_b = b.clone();
        let dense = whole.solve(&mut dense_b, &mut dense_p, SolveParams::default());
        let input: Vec<u8> = (0..d.len())
            .map(|c| {
                if fluid[c] != 0 && held_cell(c) {
                    HELD
                } else {
                    fluid[c]
                }
            })
            .collect();
        let mut solver = PoissonSolver::new(d, &input, open);
        for c in 0..d.len() {
            if solver.fluid()[c] == 0 {
                continue;
            }
            for n in d.neighbours(c).into_iter().flatten() {
                if input[n] == HELD {
                    b[c] += want[n];
                }
            }
        }
        let mut p = vec![0.0; d.len()];
        let st = solver.solve(
            &mut b,
            &mut p,
            SolveParams {
                tolerance: 1e-6,
                ..Default::default()
            },
        );
        assert!(st.relative_residual <= 1e-6, "{open:?}: {st:?}");
        assert!(
            st.iterations <= dense.iterations + 4,
            "{open:?}: {} iterations against {} without held cells",
            st.iterations,
            dense.iterations
        );
        let scale = want.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        let mut worst = 0.0f32;
        for c in 0..d.len() {
            if input[c] == HELD {
                assert_eq!(p[c], 0.0, "a held cell's p stays 0");
            } else if fluid[c] != 0 {
                assert_eq!(solver.fluid()[c], 1, "{:?} is an unknown", d.ijk(c));
                worst = worst.max((p[c] - want[c]).abs());
            }
        }
        eprintln!(
            "{open:?}: {} iterations ({} whole), worst {worst:e} of {scale}",
            st.iterations, dense.iterations
        );
        assert!(worst <= 1e-3 * scale, "{open:?}: worst {worst} of {scale}");
    }
}

/// In a closed box with held cells every region must touch one: a region a solid wall
/// seals off from them leaves the system (it would be singular, and with held cells no
/// mean is taken out), however large it is, and the solve converges.
#[test]
fn with_held_cells_a_region_away_from_them_is_a_sealed_pocket() {
    let d = Dims::new(24, 16, 16);
    let input: Vec<u8> = (0..d.len())
        .map(|c| match d.ijk(c).0 {
            0..4 => HELD,
            8 => 0,
            _ => 1,
        })
        .collect();
    let mut solver = PoissonSolver::new(d, &input, [false; 6]);
    assert_eq!(
        solver.fluid()[d.idx(6, 5, 5)],
        1,
        "the side with held cells"
    );
    assert_eq!(
        solver.fluid()[d.idx(20, 5, 5)],
        0,
        "the larger side, sealed off"
    );
    let mut b: Vec<f32> = random_rhs(d.len(), 4).iter().map(|x| x + 0.3).collect();
    let mut p = vec![0.0; d.len()];
    let st = solver.solve(&mut b, &mut p, SolveParams::default());
    assert!(st.relative_residual <= 1e-5, "{st:?}");
}
