//! Tests of the grid's face masks and of the projection after a solid change.

use super::faces::*;
use super::*;
use crate::sim::field::Dims;

/// The faces to zero, face by face from their cells' (i, j, k) (no row logic).
fn blocked_reference(d: Dims, axis: usize, solid: &[u8], closed: [bool; 6]) -> Vec<bool> {
    let fd = d.face(axis);
    (0..fd.len())
        .map(|f| {
            let (i, j, k) = fd.ijk(f);
            let a = [i, j, k][axis];
            let cell = |a: usize| {
                let mut ijk = [i, j, k];
                ijk[axis] = a;
                solid[d.idx(ijk[0], ijk[1], ijk[2])] != 0
            };
            if a == 0 {
                closed[2 * axis] || cell(0)
            } else if a == d.axis_len(axis) {
                closed[2 * axis + 1] || cell(a - 1)
            } else {
                cell(a - 1) || cell(a)
            }
        })
        .collect()
}

#[test]
fn blocked_runs_and_zero_solid_faces_zero_exactly_the_faces_touching_solids_or_walls() {
    let d = Dims::new(9, 7, 6);
    let mut params = GridParams::new(d, 0.1);
    params.boundary = [
        Boundary::Open,
        Boundary::Closed,
        Boundary::Closed,
        Boundary::Open,
        Boundary::Closed,
        Boundary::Open,
    ];
    let closed = params.boundary.map(|b| b == Boundary::Closed);
    let mut state = GridState::new(d);
    // a block, a single cell and a cell on the domain's edge
    for c in 0..d.len() {
        let (i, j, k) = d.ijk(c);
        let block = (2..5).contains(&i) && (1..3).contains(&j) && (2..4).contains(&k);
        state.solid[c] = u8::from(block || (i, j, k) == (7, 5, 1) || (i, j, k) == (0, 3, 5));
    }
    let ones = |s: &mut GridState| {
        for a in 0..3 {
            s.face_array_mut(a).iter_mut().for_each(|v| *v = 1.0);
        }
    };
    let mut by_rows = state.clone();
    ones(&mut by_rows);
    by_rows.zero_solid_faces(&params);
    let mut by_runs = state.clone();
    ones(&mut by_runs);
    let solver = {
        let mut s = GridSolver::new(params.clone(), &state);
        s.refresh_blocked(&state.solid);
        s
    };
    zero_blocked(&solver.blocked, &mut by_runs);
    for axis in 0..3 {
        let want = blocked_reference(d, axis, &state.solid, closed);
        assert!(want.iter().any(|&b| b) && want.iter().any(|&b| !b));
        for (name, got) in [("rows", &by_rows), ("runs", &by_runs)] {
            let zeroed: Vec<bool> = got.face_array(axis).iter().map(|&v| v == 0.0).collect();
            assert_eq!(zeroed, want, "{name}, axis {axis}");
        }
    }
}

#[test]
fn project_after_a_solid_change_blocks_the_new_solid_faces() {
    let d = Dims::new(8, 8, 8);
    let params = GridParams::new(d, 0.1);
    let mut state = GridState::new(d);
    let mut solver = GridSolver::new(params.clone(), &state);
    // a solid cell appears after the solver was built (no `step` in between)
    let c = d.idx(4, 4, 4);
    state.solid[c] = 1;
    for a in 0..3 {
        state.face_array_mut(a).iter_mut().for_each(|v| *v = 0.5);
    }
    solver.project(&mut state);
    let (fu, fv, fw) = (d.face(0), d.face(1), d.face(2));
    for (a, f) in [(0, fu.idx(4, 4, 4)), (0, fu.idx(5, 4, 4))]
        .into_iter()
        .chain([(1, fv.idx(4, 4, 4)), (1, fv.idx(4, 5, 4))])
        .chain([(2, fw.idx(4, 4, 4)), (2, fw.idx(4, 4, 5))])
    {
        assert_eq!(state.face_array(a)[f], 0.0, "axis {a} face {f}");
    }
}

/// `solid_mask` evaluates the shape only inside its solid bounds: the same mask as every
/// cell evaluated, for a turned box, a cylinder minus a sphere, a moving part posed, and
/// an open mesh (a flat square, whose shell of thickness reaches past its bounds).
#[test]
fn the_solid_mask_in_the_bounds_is_the_mask_everywhere() {
    use crate::sim::shapes::{MeshSdf, Shape};
    use glam::Vec3;
    use std::sync::Arc;
    let mut p = GridParams::new(Dims::new(23, 19, 21), 0.05);
    p.origin = Vec3::new(-0.1, 0.0, 0.2);
    let square = vec![
        [
            Vec3::new(0.2, 0.4, 0.4),
            Vec3::new(0.7, 0.4, 0.4),
            Vec3::new(0.7, 0.4, 0.9),
        ],
        [
            Vec3::new(0.2, 0.4, 0.4),
            Vec3::new(0.7, 0.4, 0.9),
            Vec3::new(0.2, 0.4, 0.9),
        ],
    ];
    let shapes = [
        Shape::Box {
            center: Vec3::new(0.5, 0.4, 0.7),
            half: Vec3::new(0.2, 0.1, 0.15),
            rotation_deg: Vec3::new(10.0, 35.0, -20.0),
        },
        Shape::Subtract {
            base: Box::new(Shape::Cylinder {
                center: Vec3::new(0.4, 0.5, 0.6),
                axis: Vec3::new(0.3, 1.0, 0.1),
                radius: 0.2,
                half_height: 0.3,
            }),
            cut: Box::new(Shape::Sphere {
                center: Vec3::new(0.4, 0.7, 0.6),
                radius: 0.15,
            }),
        },
        Shape::Mesh(Arc::new(MeshSdf::build(
            "square".into(),
            1,
            square,
            0.02,
            0.3,
        ))),
    ];
    let everywhere = |s: &Shape| -> Vec<u8> {
        let d = p.dims;
        (0..d.len())
            .map(|c| {
                let (i, j, k) = d.ijk(c);
                u8::from(s.contains(p.cell_center(i, j, k)))
            })
            .collect()
    };
    for s in &shapes {
        let m = solid_mask(&p, s);
        assert!(m.iter().any(|&x| x != 0), "{s:?} covers cells");
        assert_eq!(m, everywhere(s), "{s:?}");
    }
    // the open mesh's shell reaches outside its triangles' bounds (a zero-height box)
    let (lo, hi) = shapes[2].bounds_at(0.0);
    assert_eq!(lo.y, hi.y);
    let m = solid_mask(&p, &shapes[2]);
    assert!(m.iter().filter(|&&x| x != 0).count() > 20);
}

/// The solver holds a solid mask to its list of solid cells instead of a copy of the
/// mask: any cell that turns solid or fluid, in any slab, must read as a change, and
/// another nonzero value in a solid cell must not (the build sees only zero/nonzero).
#[test]
fn a_changed_solid_mask_is_seen_by_its_cell_list() {
    let d = Dims::new(7, 5, 6);
    let mut solid = vec![0u8; d.len()];
    for c in [0, 3, 40, 41, d.slab() * 2 + 4, d.len() - 1] {
        solid[c] = 1;
    }
    let cells: Vec<u32> = (0..d.len() as u32)
        .filter(|&c| solid[c as usize] != 0)
        .collect();
    use super::solver::same_solids;
    assert!(same_solids(d, &solid, &cells));
    let mut other = solid.clone();
    other[3] = 2;
    assert!(
        same_solids(d, &other, &cells),
        "the value of a solid cell is not a change"
    );
    for c in [0, 1, 40, d.slab() * 3, d.len() - 1, d.len() - 2] {
        let mut changed = solid.clone();
        changed[c] = u8::from(changed[c] == 0);
        assert!(!same_solids(d, &changed, &cells), "cell {c} flipped");
    }
    // one solid cell moved to another slab: the same count, another place
    let mut moved = solid.clone();
    moved[40] = 0;
    moved[d.slab() * 4 + 1] = 1;
    assert!(!same_solids(d, &moved, &cells));
    assert!(!same_solids(d, &vec![0u8; d.len()], &cells));
}
