//! Face-row loops over the MAC grid's face arrays and the solid and closed-side masks
//! of the faces the solver zeroes.

use super::*;
use crate::sim::field::Dims;
use rayon::prelude::*;

/// Row by row over the face array `arr` of `axis` (dims `d.face(axis)`), in parallel
/// over z-slabs: `inner(faces, lo, hi)` for each run of faces with a cell on both sides
/// (`faces[i]` lies between cells `lo + i` below and `hi + i` above), `side(face, cell,
/// upper)` for each face on the domain's boundary (`cell` its one cell, `upper` whether
/// it is on the high side). The runs are whole rows (along x, the row less its two end
/// faces), so the callers' loops over them are branch-free and vectorise.
pub(super) fn for_each_face_row<I, S>(d: Dims, axis: usize, arr: &mut [f32], inner: I, side: S)
where
    I: Fn(&mut [f32], usize, usize) + Sync,
    S: Fn(&mut f32, usize, bool) + Sync,
{
    let fd = d.face(axis);
    arr.par_chunks_mut(fd.slab())
        .enumerate()
        .for_each(|(k, slab)| {
            for (j, row) in slab.chunks_mut(fd.nx).enumerate() {
                if axis == 0 {
                    let (c, n) = (d.idx(0, j, k), d.nx);
                    side(&mut row[0], c, false);
                    inner(&mut row[1..n], c, c + 1);
                    side(&mut row[n], c + n - 1, true);
                    continue;
                }
                // a row of a y or z face array lines up with the cell rows on either
                // side of it
                let a = [0, j, k][axis];
                let cell_row = |a: usize| {
                    let mut ijk = [0, j, k];
                    ijk[axis] = a;
                    d.idx(ijk[0], ijk[1], ijk[2])
                };
                if a > 0 && a < d.axis_len(axis) {
                    inner(row, cell_row(a - 1), cell_row(a));
                } else {
                    let upper = a > 0;
                    let c = cell_row(if upper { a - 1 } else { 0 });
                    for (i, o) in row.iter_mut().enumerate() {
                        side(o, c + i, upper);
                    }
                }
            }
        });
}

/// The faces `zero_solid_faces` sets to zero, as runs (first face, count) per axis:
/// found once per solid mask and boundary, so the grid step's three calls write only
/// those faces instead of reading the solid mask around every face.
/// `mask` is scratch (a cell temporary with room for a face array: `fit`); it is left
/// `d.len()` long.
pub(super) fn blocked_runs(
    d: Dims,
    axis: usize,
    solid: &[u8],
    closed: [bool; 6],
    mask: &mut Vec<f32>,
) -> Vec<(u32, u32)> {
    let fd = d.face(axis);
    fit(mask, fd.len(), face_room(d));
    mask.par_iter_mut().for_each(|m| *m = 1.0);
    zero_faces(d, axis, mask, solid, closed);
    // the runs of each slab of faces in parallel, then joined where one slab's last run
    // meets the next one's first: the runs a scan of the whole array finds
    let slab = fd.slab();
    let parts: Vec<Vec<(u32, u32)>> = mask
        .par_chunks(slab)
        .enumerate()
        .map(|(k, faces)| {
            let mut runs: Vec<(u32, u32)> = Vec::new();
            for (n, _) in faces.iter().enumerate().filter(|(_, m)| **m == 0.0) {
                let f = (k * slab + n) as u32;
                match runs.last_mut() {
                    Some((a, n)) if *a + *n == f => *n += 1,
                    _ => runs.push((f, 1)),
                }
            }
            runs
        })
        .collect();
    let mut runs: Vec<(u32, u32)> = Vec::with_capacity(parts.iter().map(Vec::len).sum());
    for (f, len) in parts.into_iter().flatten() {
        match runs.last_mut() {
            Some((a, n)) if *a + *n == f => *n += len,
            _ => runs.push((f, len)),
        }
    }
    fit(mask, d.len(), face_room(d));
    runs
}

/// `GridState::zero_solid_faces` from the solver's runs (`blocked_runs`: the same faces),
/// the moving solids' faces then set to their velocity.
pub(super) fn zero_blocked(blocked: &[Vec<(u32, u32)>; 3], s: &mut GridState) {
    for (axis, runs) in blocked.iter().enumerate() {
        let arr = s.face_array_mut(axis);
        for &(a, n) in runs {
            arr[a as usize..(a + n) as usize].fill(0.0);
        }
    }
    s.apply_solid_faces();
}

/// Sets the faces of the `axis` array that touch a solid cell or a closed side to zero.
pub(super) fn zero_faces(d: Dims, axis: usize, arr: &mut [f32], solid: &[u8], closed: [bool; 6]) {
    for_each_face_row(
        d,
        axis,
        arr,
        |faces, lo, hi| {
            let n = faces.len();
            for ((o, &a), &b) in faces
                .iter_mut()
                .zip(&solid[lo..lo + n])
                .zip(&solid[hi..hi + n])
            {
                *o = if (a | b) != 0 { 0.0 } else { *o };
            }
        },
        |o, c, upper| {
            if closed[2 * axis + usize::from(upper)] || solid[c] != 0 {
                *o = 0.0;
            }
        },
    );
}
