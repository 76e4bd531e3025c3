//! Advection of staggered and cell-centred fields: semi-Lagrangian with an RK2 backtrace
//! (Stam 1999) and MacCormack with the extrema clamp (Selle et al. 2008).

use super::field::{Dims, SharedMut};
use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Which advection scheme the grid uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Scheme {
    SemiLagrangian,
    #[default]
    MacCormack,
}

/// A sampled field: its array dims and where sample (0,0,0) sits, in cells.
#[derive(Clone, Copy)]
pub struct Layout {
    pub dims: Dims,
    /// Grid-space position of sample (0,0,0): 0.5 along an axis for cell centres, 0 for
    /// the faces normal to that axis.
    pub offset: Vec3,
}

impl Layout {
    pub fn cells(dims: Dims) -> Self {
        Self {
            dims,
            offset: Vec3::splat(0.5),
        }
    }
    pub fn face(dims: Dims, axis: usize) -> Self {
        let mut offset = Vec3::splat(0.5);
        offset[axis] = 0.0;
        Self {
            dims: dims.face(axis),
            offset,
        }
    }
}

/// Lower corner index and weights of the trilinear stencil at grid-space point `g`,
/// clamped to the array (arrays have at least 2 samples per axis).
#[inline(always)]
fn stencil(l: Layout, g: Vec3) -> (usize, [usize; 3], Vec3) {
    let d = l.dims;
    let p = g - l.offset;
    // max/min rather than clamp: a NaN coordinate becomes 0 instead of NaN, so the
    // unchecked conversion below always gets a finite value in [0, n-1] (a NaN velocity
    // is still caught in the fields by the step's NaN check).
    let ((i0, tx), (j0, ty), (k0, tz)) = (axis(p.x, d.nx), axis(p.y, d.ny), axis(p.z, d.nz));
    (
        d.idx(i0, j0, k0),
        [1, d.nx, d.nx * d.ny],
        Vec3::new(tx, ty, tz),
    )
}

/// One axis of `stencil`: coordinate `p` in samples of an axis of `n` → (lower index,
/// weight).
#[inline(always)]
fn axis(p: f32, n: usize) -> (usize, f32) {
    let f = p.max(0.0).min((n - 1) as f32);
    // SAFETY: f is finite and in [0, n-1] (see `stencil`), so it fits in u32; this
    // skips the saturating-cast checks of `as` in the innermost loop.
    let i = (unsafe { f.to_int_unchecked::<u32>() } as usize).min(n - 2);
    (i, f - i as f32)
}

/// The 1-D stencils (`axis`) of the three velocity components at the lattice points of
/// a layout, per axis: the first RK2 stage starts on lattice points, whose stencils are
/// these products. `regular[i]`: the x-stencils of i … i+7 are one weight and
/// consecutive indices, so 8 lanes share weights and load contiguous corners.
struct LatticeAxes {
    x: Vec<(u32, f32)>,
    y: Vec<(u32, f32)>,
    z: Vec<(u32, f32)>,
    regular: Vec<bool>,
}

impl LatticeAxes {
    /// For component `a` of a velocity of cell dims `vd`, at the lattice of `l`.
    fn new(l: Layout, vd: Dims, a: usize) -> Self {
        let c = Layout::face(vd, a);
        let table = |n: usize, lo: f32, co: f32, cn: usize| -> Vec<(u32, f32)> {
            (0..n)
                .map(|i| {
                    let (b, t) = axis((i as f32 + lo) - co, cn);
                    (b as u32, t)
                })
                .collect()
        };
        let d = l.dims;
        let x = table(d.nx, l.offset.x, c.offset.x, c.dims.nx);
        let regular = (0..d.nx)
            .map(|i| {
                i + 8 <= d.nx
                    && (1..8).all(|m| {
                        x[i + m].0 == x[i].0 + m as u32 && x[i + m].1.to_bits() == x[i].1.to_bits()
                    })
            })
            .collect();
        Self {
            y: table(d.ny, l.offset.y, c.offset.y, c.dims.ny),
            z: table(d.nz, l.offset.z, c.offset.z, c.dims.nz),
            x,
            regular,
        }
    }
}

/// The min and max of the 8 corners of a stencil.
#[inline(always)]
fn min_max(v: &[f32; 8]) -> (f32, f32) {
    let mut lo = v[0];
    let mut hi = v[0];
    for &x in &v[1..] {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    (lo, hi)
}

/// The 8 corner values of the stencil at base index `b` with strides `s`.
#[inline(always)]
fn corners(f: &[f32], b: usize, [sx, sy, sz]: [usize; 3]) -> [f32; 8] {
    [
        f[b],
        f[b + sx],
        f[b + sy],
        f[b + sx + sy],
        f[b + sz],
        f[b + sx + sz],
        f[b + sy + sz],
        f[b + sx + sy + sz],
    ]
}

#[inline(always)]
fn lerp8(v: &[f32; 8], t: Vec3) -> f32 {
    let x00 = v[0] + (v[1] - v[0]) * t.x;
    let x10 = v[2] + (v[3] - v[2]) * t.x;
    let x01 = v[4] + (v[5] - v[4]) * t.x;
    let x11 = v[6] + (v[7] - v[6]) * t.x;
    let y0 = x00 + (x10 - x00) * t.y;
    let y1 = x01 + (x11 - x01) * t.y;
    y0 + (y1 - y0) * t.z
}

/// Trilinear sample at grid-space point `g`, clamped to the array.
#[inline(always)]
pub fn sample(f: &[f32], l: Layout, g: Vec3) -> f32 {
    let (b, s, t) = stencil(l, g);
    lerp8(&corners(f, b, s), t)
}

/// The stencils along one axis of layout `l` (0 x, 1 y, 2 z) at grid-space coordinates
/// `g` (one per point): a row of samples at points that differ along that axis alone
/// shares the others' (`sample_axes`).
pub fn axis_stencils(l: Layout, a: usize, g: impl Iterator<Item = f32>) -> Vec<(usize, f32)> {
    let n = l.dims.axis_len(a);
    g.map(|g| axis(g - l.offset[a], n)).collect()
}

/// `sample` at the point whose stencils along x, y and z are `x`, `y`, `z`
/// (`axis_stencils`): the same value, bit for bit.
#[inline(always)]
pub fn sample_axes(f: &[f32], l: Layout, x: (usize, f32), y: (usize, f32), z: (usize, f32)) -> f32 {
    let d = l.dims;
    let s = [1, d.nx, d.nx * d.ny];
    lerp8(
        &corners(f, d.idx(x.0, y.0, z.0), s),
        Vec3::new(x.1, y.1, z.1),
    )
}

/// Trilinear sample at a point whose weights are mostly 0 (a lattice point of another
/// layout: the first RK2 stage of a backtrace starts on one). It loads only the corners
/// with non-zero weight and gives the value `sample` gives, up to the sign of a zero
/// (lerp8 with a zero weight adds ±0, which only a zero result can show, and a zero
/// velocity moves a point by ±0 either way).
#[inline(always)]
fn sample_sparse(f: &[f32], l: Layout, g: Vec3) -> f32 {
    let (b, [sx, sy, sz], t) = stencil(l, g);
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    match (t.x != 0.0, t.y != 0.0, t.z != 0.0) {
        (false, false, false) => f[b],
        (true, false, false) => lerp(f[b], f[b + sx], t.x),
        (false, true, false) => lerp(f[b], f[b + sy], t.y),
        (false, false, true) => lerp(f[b], f[b + sz], t.z),
        (true, true, false) => lerp(
            lerp(f[b], f[b + sx], t.x),
            lerp(f[b + sy], f[b + sx + sy], t.x),
            t.y,
        ),
        (true, false, true) => lerp(
            lerp(f[b], f[b + sx], t.x),
            lerp(f[b + sz], f[b + sx + sz], t.x),
            t.z,
        ),
        (false, true, true) => lerp(
            lerp(f[b], f[b + sy], t.y),
            lerp(f[b + sz], f[b + sy + sz], t.y),
            t.z,
        ),
        (true, true, true) => lerp8(&corners(f, b, [sx, sy, sz]), t),
    }
}

/// The velocity field (three staggered components), in metres per second.
#[derive(Clone, Copy)]
pub struct Velocity<'a> {
    pub dims: Dims,
    pub u: &'a [f32],
    pub v: &'a [f32],
    pub w: &'a [f32],
}

impl Velocity<'_> {
    /// Velocity at grid-space point `g`.
    #[inline(always)]
    pub fn at(&self, g: Vec3) -> Vec3 {
        Vec3::new(
            sample(self.u, Layout::face(self.dims, 0), g),
            sample(self.v, Layout::face(self.dims, 1), g),
            sample(self.w, Layout::face(self.dims, 2), g),
        )
    }

    /// Velocity at a lattice point of some layout (see `sample_sparse`).
    #[inline(always)]
    fn at_lattice(&self, g: Vec3) -> Vec3 {
        Vec3::new(
            sample_sparse(self.u, Layout::face(self.dims, 0), g),
            sample_sparse(self.v, Layout::face(self.dims, 1), g),
            sample_sparse(self.w, Layout::face(self.dims, 2), g),
        )
    }
}

/// One field to advect: source, destination and a scratch array of the same layout
/// (MacCormack's forward values; the backward pass reads them at arbitrary points while
/// it writes `dst`, so they need their own array).
pub struct Field<'a> {
    pub src: &'a [f32],
    pub dst: &'a mut [f32],
    pub scratch: &'a mut [f32],
}

/// What every sample of a pass shares: the layout, the velocity and the step in cells.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    l: Layout,
    vel: Velocity<'a>,
    dt_cells: f32,
    /// The velocity components' stencils at this layout's lattice points.
    lattice: &'a [LatticeAxes; 3],
}

/// Advects every field of layout `l` through `vel` into its `dst`; `dt_cells` is the
/// time step divided by dx (velocity × dt_cells is a displacement in cells). `bases` is
/// scratch for one stencil base index per sample: the backtrace is computed once per
/// sample and shared by all fields of the layout, and MacCormack's clamp reuses its
/// stencil.
pub fn advect(
    scheme: Scheme,
    fields: &mut [Field],
    l: Layout,
    vel: Velocity,
    dt_cells: f32,
    bases: &mut [u32],
) {
    advect_with(
        scheme,
        fields,
        l,
        vel,
        dt_cells,
        bases,
        choice().kernel,
        None,
    );
}

/// [`advect`] for fields that are +0 outside the gas (smoke, temperature above ambient,
/// the fire channels): blocks of 8 samples along a row whose every field is +0 as far
/// around as two backtraces can reach (`Skip`) are written +0 without being traced, the
/// value the trace would give there (an interpolation of +0 corners is +0, and so is
/// MacCormack's correction of it). The same bits as `advect`, in less time where the
/// gas fills a small part of the grid.
pub fn advect_gas(
    scheme: Scheme,
    fields: &mut [Field],
    l: Layout,
    vel: Velocity,
    dt_cells: f32,
    bases: &mut [u32],
) {
    let skip = Skip::new(fields, l, vel, dt_cells);
    advect_with(
        scheme,
        fields,
        l,
        vel,
        dt_cells,
        bases,
        choice().kernel,
        skip.as_ref(),
    );
}

/// The blocks of 8 samples along x (per row, the last one short where the row is) that
/// advection leaves at +0: every field's source is +0 (its bits zero) within twice the
/// farthest a backtrace moves, plus the stencil's cell and one of slack, along each axis.
/// A block's forward value reads sources within one reach, and its MacCormack
/// correction reads forward values within one reach of it, so both are +0 there.
/// Written here: the mask is this solver's own (no crate does sparse blocks of a dense
/// array).
struct Skip {
    /// Blocks per row.
    blocks: usize,
    /// By block, then row j, then slab k: whether the block is left at +0.
    empty: Vec<bool>,
}

impl Skip {
    /// None where no block can be skipped (or the velocity is not finite).
    fn new(fields: &[Field], l: Layout, vel: Velocity, dt_cells: f32) -> Option<Self> {
        let d = l.dims;
        let nb = d.nx.div_ceil(8);
        // the farthest |component|: the largest of the bits without the sign (as u32 they
        // order as the magnitudes do, and NaN and ∞ above every finite value), a loop
        // of integer maxima
        let most = |f: &[f32]| {
            let bits = f
                .par_chunks(1 << 14)
                .map(|c| c.iter().fold(0u32, |m, v| m.max(v.to_bits() & 0x7fff_ffff)))
                .max()
                .unwrap_or(0);
            f32::from_bits(bits)
        };
        let mut reach = [0usize; 3];
        for (r, f) in reach.iter_mut().zip([vel.u, vel.v, vel.w]) {
            let cells = most(f) * dt_cells.abs();
            if !cells.is_finite() || cells > (1 << 20) as f32 {
                return None;
            }
            // twice (the forward value, then its correction) the move, the stencil's
            // second cell and a cell of slack for rounding
            *r = 2 * (cells.ceil() as usize + 2);
        }
        // occupied: some field's source is not +0 in the block
        let mut occ = vec![false; nb * d.ny * d.nz];
        occ.par_chunks_mut(nb * d.ny)
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..d.ny {
                    let c0 = d.idx(0, j, k);
                    for (b, o) in slab[j * nb..(j + 1) * nb].iter_mut().enumerate() {
                        let (i0, i1) = (8 * b, (8 * b + 8).min(d.nx));
                        *o = fields.iter().any(|f| {
                            f.src[c0 + i0..c0 + i1]
                                .iter()
                                .fold(0u32, |a, v| a | v.to_bits())
                                != 0
                        });
                    }
                }
            });
        // grown by the reach: along x in blocks, along y and z in rows
        let grown = grow(
            &occ,
            [nb, d.ny, d.nz],
            [reach[0].div_ceil(8), reach[1], reach[2]],
        );
        if grown.iter().all(|&g| g) {
            return None;
        }
        Some(Self {
            blocks: nb,
            empty: grown.into_iter().map(|g| !g).collect(),
        })
    }
}

/// `on` (dims `n`, x fastest) grown by `r[a]` entries along each axis a: an entry is set
/// where any within that many along each axis is. Along x line by line; along y and z a
/// count per entry of a row kept as the window of rows slides (`slide_rows`), so each
/// pass reads its rows in order; slab by slab (y) and row by row (z) in parallel.
fn grow(on: &[bool], n: [usize; 3], r: [usize; 3]) -> Vec<bool> {
    let [nx, ny, nz] = n;
    let slab = nx * ny;
    // along x: each line of nx, its entries the rows (of one)
    let mut a = vec![false; on.len()];
    a.par_chunks_mut(nx).zip(on.par_chunks(nx)).for_each_init(
        || [0u32],
        |count, (dst, src)| slide_rows(nx, r[0], |i| &src[i..=i], count, |i, c| dst[i] = c[0] > 0),
    );
    // along y: in each slab, its rows of nx
    let mut b = vec![false; on.len()];
    b.par_chunks_mut(slab)
        .zip(a.par_chunks(slab))
        .for_each_init(
            || vec![0u32; nx],
            |count, (dst, src)| {
                let row = |j: usize| &src[j * nx..(j + 1) * nx];
                slide_rows(ny, r[1], row, count, |j, c| {
                    for (d, &n) in dst[j * nx..(j + 1) * nx].iter_mut().zip(c) {
                        *d = n > 0;
                    }
                });
            },
        );
    // along z: for each row j, the rows j of every slab
    let mut c = vec![false; on.len()];
    let out = crate::sim::field::SharedMut(c.as_mut_ptr());
    (0..ny).into_par_iter().for_each_init(
        || vec![0u32; nx],
        |count, j| {
            let row = |k: usize| &b[k * slab + j * nx..][..nx];
            slide_rows(nz, r[2], row, count, |k, c| {
                for (i, &n) in c.iter().enumerate() {
                    // SAFETY: entry (i, j, k) lies in c and is written by row j's task alone
                    unsafe { *out.at(k * slab + j * nx + i) = n > 0 };
                }
            });
        },
    );
    c
}

/// Slides a window of 2r + 1 rows over rows `row(0) .. row(lines)` (each as long as
/// `count`, the caller's scratch, so no pass allocates per line): `set(l, count)` gets,
/// per entry, how many of rows l − r ..= l + r have it set.
fn slide_rows<'a>(
    lines: usize,
    r: usize,
    row: impl Fn(usize) -> &'a [bool],
    count: &mut [u32],
    mut set: impl FnMut(usize, &[u32]),
) {
    count.fill(0);
    let add = |count: &mut [u32], row: &[bool]| {
        for (c, &v) in count.iter_mut().zip(row) {
            *c += u32::from(v);
        }
    };
    let sub = |count: &mut [u32], row: &[bool]| {
        for (c, &v) in count.iter_mut().zip(row) {
            *c -= u32::from(v);
        }
    };
    for l in 0..lines.min(r) {
        add(count, row(l));
    }
    for l in 0..lines {
        if l + r < lines {
            add(count, row(l + r));
        }
        set(l, count);
        if l >= r {
            sub(count, row(l - r));
        }
    }
}

/// Which row kernels advection runs. All give the same bits (the tests compare them);
/// they differ in speed by CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// The portable code (no AVX2, or `GASFX_NO_SIMD`).
    Portable,
    /// AVX2, a backtraced stencil's corners fetched by gathers.
    Gathers,
    /// AVX2, the same corners fetched by one 8-byte load per lane and corner pair: for
    /// CPUs whose gathers are microcoded (AMD before Zen 3), where they lag.
    Loads,
}

/// The kernel this process advects with, and why.
#[derive(Debug, Clone, Copy)]
pub struct KernelChoice {
    pub kernel: Kernel,
    /// Seconds of the calibration pass with gathers and with loads (best of its
    /// rounds); None where the kernel was not measured (no AVX2, or set by
    /// `GASFX_ADVECT`).
    pub timed: Option<(f64, f64)>,
}

/// The advection kernel, chosen once per process, on the first advection:
/// `GASFX_ADVECT=gathers|loads|portable` where set; otherwise the portable code without
/// AVX2, and with it whichever of gathers and loads runs a small calibration pass faster
/// on this CPU (about 4 ms, in the first frame's advection; the results are the same
/// bits either way, only the speed differs).
pub fn choice() -> KernelChoice {
    static CHOICE: std::sync::OnceLock<KernelChoice> = std::sync::OnceLock::new();
    *CHOICE.get_or_init(|| {
        let set = std::env::var("GASFX_ADVECT").ok();
        let kernel = match set.as_deref() {
            Some("portable") => Some(Kernel::Portable),
            Some("gathers") if crate::sim::simd::avx2() => Some(Kernel::Gathers),
            Some("loads") if crate::sim::simd::avx2() => Some(Kernel::Loads),
            _ if !crate::sim::simd::avx2() => Some(Kernel::Portable),
            Some(v) if !v.is_empty() => {
                eprintln!(
                    "gasfx: GASFX_ADVECT={v} is none of gathers, loads, portable; choosing by calibration"
                );
                None
            }
            _ => None,
        };
        match kernel {
            Some(kernel) => KernelChoice {
                kernel,
                timed: None,
            },
            None => {
                let (g, l) = calibrate();
                KernelChoice {
                    kernel: if l < g {
                        Kernel::Loads
                    } else {
                        Kernel::Gathers
                    },
                    timed: Some((g, l)),
                }
            }
        }
    })
}

/// Best-of-five seconds of one forward pass with gathers and with loads, alternated, on
/// the calling thread: a 48 × 24 × 24 cell field in a swirling flow of up to 3 cells a
/// step, so that most stencils are scattered (the case where the two differ).
fn calibrate() -> (f64, f64) {
    let d = Dims::new(48, 24, 24);
    let swirl = |a: usize| -> Vec<f32> {
        let fd = d.face(a);
        (0..fd.len())
            .map(|c| {
                let (i, j, k) = fd.ijk(c);
                let (x, y, z) = (i as f32 * 0.37, j as f32 * 0.61, k as f32 * 0.23);
                3.0 * [(y + z).sin(), (z - x).cos(), (x * 1.3 + y).sin()][a]
            })
            .collect()
    };
    let (u, v, w) = (swirl(0), swirl(1), swirl(2));
    let vel = Velocity {
        dims: d,
        u: &u,
        v: &v,
        w: &w,
    };
    let l = Layout::cells(d);
    let src: Vec<f32> = (0..d.len()).map(|c| (c % 97) as f32 * 0.01).collect();
    let mut dst = vec![0.0; d.len()];
    let mut bases = vec![0u32; d.len()];
    let lattice = [0, 1, 2].map(|a| LatticeAxes::new(l, vel.dims, a));
    let ctx = Ctx {
        l,
        vel,
        dt_cells: 1.0,
        lattice: &lattice,
    };
    let mut best = [f64::INFINITY; 2];
    for _ in 0..5 {
        for (loads, b) in [false, true].into_iter().zip(best.iter_mut()) {
            let outs = [(&src[..], SharedMut(dst.as_mut_ptr()))];
            let t = std::time::Instant::now();
            for k in 0..d.nz {
                for j in 0..d.ny {
                    let row = &mut bases[d.idx(0, j, k)..d.idx(0, j, k) + d.nx];
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: only called with AVX2 present (`choice`); the rows are
                    // written one at a time
                    unsafe {
                        if loads {
                            avx2::forward_row::<true>(ctx, &outs, row, (0, d.nx), j, k);
                        } else {
                            avx2::forward_row::<false>(ctx, &outs, row, (0, d.nx), j, k);
                        }
                    }
                    #[cfg(not(target_arch = "x86_64"))]
                    let _ = (loads, row, &outs);
                }
            }
            *b = b.min(t.elapsed().as_secs_f64());
        }
    }
    std::hint::black_box(&dst);
    (best[0], best[1])
}

// (the kernel and the mask are what the callers vary: `advect`, `advect_gas`, the tests
// and the calibration)
#[allow(clippy::too_many_arguments)]
fn advect_with(
    scheme: Scheme,
    fields: &mut [Field],
    l: Layout,
    vel: Velocity,
    dt_cells: f32,
    bases: &mut [u32],
    kernel: Kernel,
    skip: Option<&Skip>,
) {
    let d = l.dims;
    let n = d.len();
    // the raw writes below rely on these lengths; base indices and the SIMD gathers'
    // offsets are 32-bit
    assert!(
        fields
            .iter()
            .all(|f| f.src.len() == n && f.dst.len() == n && f.scratch.len() == n),
        "advect: every field must have {n} samples"
    );
    assert!(
        d.nx >= 2 && d.ny >= 2 && d.nz >= 2,
        "advect: at least 2 samples per axis"
    );
    let vd = vel.dims;
    assert!(
        (0..3).all(|a| vd.face(a).len() < i32::MAX as usize) && n < i32::MAX as usize,
        "advect: arrays must have fewer than 2^31 samples"
    );
    // the velocity's stencils (and the kernels' unchecked loads) assume its own layout
    assert!(
        vd.nx >= 2
            && vd.ny >= 2
            && vd.nz >= 2
            && vel.u.len() == vd.face(0).len()
            && vel.v.len() == vd.face(1).len()
            && vel.w.len() == vd.face(2).len(),
        "advect: the velocity must have at least 2 cells per axis and one sample per face"
    );
    let bases = &mut bases[..n];
    let lattice = [0, 1, 2].map(|a| LatticeAxes::new(l, vel.dims, a));
    let ctx = Ctx {
        l,
        vel,
        dt_cells,
        lattice: &lattice,
    };
    // forward: φ̂ = φ at the backtraced point, every field from one stencil, in the same
    // pass as the backtrace; into dst when that is the result, else into scratch
    let mac = scheme == Scheme::MacCormack;
    {
        let outs: Vec<(&[f32], SharedMut)> = fields
            .iter_mut()
            .map(|f| {
                let out = if mac { &mut *f.scratch } else { &mut *f.dst };
                (f.src, SharedMut(out.as_mut_ptr()))
            })
            .collect();
        bases
            .par_chunks_mut(d.slab())
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..d.ny {
                    let row = &mut slab[j * d.nx..(j + 1) * d.nx];
                    row_runs(skip, d, j, k, &outs, |i0, i1| {
                        let mut i = i0;
                        // SAFETY: AVX2 is present (`choice`, or the tests' check); the
                        // kernel writes only samples i0..i1 of this row.
                        #[cfg(target_arch = "x86_64")]
                        match kernel {
                            Kernel::Portable => {}
                            Kernel::Gathers => {
                                i = unsafe {
                                    avx2::forward_row::<false>(ctx, &outs, row, (i0, i1), j, k)
                                }
                            }
                            Kernel::Loads => {
                                i = unsafe {
                                    avx2::forward_row::<true>(ctx, &outs, row, (i0, i1), j, k)
                                }
                            }
                        }
                        for (i, b) in row.iter_mut().enumerate().take(i1).skip(i) {
                            *b = forward_sample(ctx, &outs, i, j, k);
                        }
                    });
                }
            });
    }
    let bases = &*bases;
    if !mac {
        return;
    }
    // backward φ̃ = φ̂ traced forward, then φ̂ + (φ − φ̃)/2, clamped to the values the
    // forward sample came from (Selle et al. 2008), into dst (φ̂ stays in scratch, which
    // this pass reads at arbitrary points)
    {
        let views: Vec<(&[f32], &[f32], SharedMut)> = fields
            .iter_mut()
            .map(|f| (f.src, &*f.scratch, SharedMut(f.dst.as_mut_ptr())))
            .collect();
        let outs: Vec<(&[f32], SharedMut)> = views.iter().map(|v| (v.0, v.2)).collect();
        (0..d.nz).into_par_iter().for_each(|k| {
            for j in 0..d.ny {
                row_runs(skip, d, j, k, &outs, |i0, i1| {
                    let mut i = i0;
                    // SAFETY: as for the forward row
                    #[cfg(target_arch = "x86_64")]
                    match kernel {
                        Kernel::Portable => {}
                        Kernel::Gathers => {
                            i = unsafe {
                                avx2::backward_row::<false>(ctx, &views, bases, (i0, i1), j, k)
                            }
                        }
                        Kernel::Loads => {
                            i = unsafe {
                                avx2::backward_row::<true>(ctx, &views, bases, (i0, i1), j, k)
                            }
                        }
                    }
                    for i in i..i1 {
                        backward_sample(ctx, &views, bases, i, j, k);
                    }
                });
            }
        });
    }
}

/// Row (j, k) by runs of blocks: those `skip` leaves at +0 written +0 into `outs`, the
/// others traced by `trace(i0, i1)` (samples i0 .. i1, i0 a multiple of 8); without a
/// mask the whole row is one run. No allocation: it runs for every row of every pass.
#[inline]
fn row_runs(
    skip: Option<&Skip>,
    d: Dims,
    j: usize,
    k: usize,
    outs: &[(&[f32], SharedMut)],
    mut trace: impl FnMut(usize, usize),
) {
    let Some(s) = skip else {
        return trace(0, d.nx);
    };
    let row = &s.empty[(j + d.ny * k) * s.blocks..][..s.blocks];
    let mut b = 0;
    while b < row.len() {
        let empty = row[b];
        let end = b + row[b..].iter().take_while(|&&e| e == empty).count();
        let (i0, i1) = (8 * b, (8 * end).min(d.nx));
        if empty {
            zero(outs, d.idx(i0, j, k), i1 - i0);
        } else {
            trace(i0, i1);
        }
        b = end;
    }
}

/// Writes +0 to samples c .. c + len of every output.
#[inline]
fn zero(outs: &[(&[f32], SharedMut)], c: usize, len: usize) {
    for (_, out) in outs {
        // SAFETY: the samples lie in one row of the output, written only by this row's
        // task in this pass; all-zero bits are +0.0
        unsafe { std::ptr::write_bytes(out.at(c), 0, len) };
    }
}

/// Offsets of the 8 corners of a stencil from its base index.
#[inline(always)]
fn corner_offsets([sx, sy, sz]: [usize; 3]) -> [usize; 8] {
    [0, sx, sy, sx + sy, sz, sx + sz, sy + sz, sx + sy + sz]
}

/// The forward sample (i, j, k): backtrace, write every field's value at the traced
/// point into its output, return the stencil base for the MacCormack clamp.
#[inline(always)]
fn forward_sample(ctx: Ctx, outs: &[(&[f32], SharedMut)], i: usize, j: usize, k: usize) -> u32 {
    let l = ctx.l;
    let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
    let p = backtrace(ctx.vel, g, ctx.dt_cells);
    let (b, s, t) = stencil(l, p);
    let c = l.dims.idx(i, j, k);
    for (src, out) in outs {
        // SAFETY: sample c is written once, by the task of its row; the output is not
        // read in this pass.
        unsafe { *out.at(c) = lerp8(&corners(src, b, s), t) };
    }
    b as u32
}

/// The MacCormack correction of sample (i, j, k) of every field (views: source, forward
/// values, output).
#[inline(always)]
fn backward_sample(
    ctx: Ctx,
    views: &[(&[f32], &[f32], SharedMut)],
    bases: &[u32],
    i: usize,
    j: usize,
    k: usize,
) {
    let l = ctx.l;
    let d = l.dims;
    let c = d.idx(i, j, k);
    let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
    let fwd_pt = backtrace(ctx.vel, g, -ctx.dt_cells);
    let (fb, fs, ft) = stencil(l, fwd_pt);
    let bb = bases[c] as usize;
    for (src, dst, out) in views {
        let back = lerp8(&corners(dst, fb, fs), ft);
        let (lo, hi) = min_max(&corners(src, bb, fs));
        let fwd = dst[c];
        let corrected = fwd + 0.5 * (src[c] - back);
        let v = if corrected < lo || corrected > hi {
            fwd
        } else {
            corrected
        };
        // SAFETY: each sample c is written by exactly one iteration and `out` is not
        // read in this pass.
        unsafe { *out.at(c) = v };
    }
}

/// RK2 (midpoint) backtrace of a grid-space lattice point over `dt_cells` (seconds ×
/// 1/dx).
#[inline(always)]
fn backtrace(vel: Velocity, g: Vec3, dt_cells: f32) -> Vec3 {
    let v0 = vel.at_lattice(g);
    let mid = g - v0 * (0.5 * dt_cells);
    g - vel.at(mid) * dt_cells
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two fields `src` advected through `vel` over 0.9 cells a unit of velocity by
    /// `kernel`, with the gas mask where `masked` (`advect_gas`'s): their outputs (which
    /// start at 7, so a sample left unwritten shows), the stencil bases, and whether the
    /// mask left any block out.
    pub(super) fn advect_two(
        scheme: Scheme,
        src: &[Vec<f32>],
        l: Layout,
        vel: Velocity,
        kernel: Kernel,
        masked: bool,
    ) -> (Vec<Vec<f32>>, Vec<u32>, bool) {
        let n = l.dims.len();
        let mut dst = vec![vec![7.0; n]; 2];
        let mut scratch = vec![vec![7.0; n]; 2];
        let mut bases = vec![0u32; n];
        let (d0, d1) = dst.split_at_mut(1);
        let (s0, s1) = scratch.split_at_mut(1);
        let mut fields = [
            Field {
                src: &src[0],
                dst: &mut d0[0],
                scratch: &mut s0[0],
            },
            Field {
                src: &src[1],
                dst: &mut d1[0],
                scratch: &mut s1[0],
            },
        ];
        let skip = masked.then(|| Skip::new(&fields, l, vel, 0.9)).flatten();
        let skipping = skip.is_some();
        advect_with(
            scheme,
            &mut fields,
            l,
            vel,
            0.9,
            &mut bases,
            kernel,
            skip.as_ref(),
        );
        (dst, bases, skipping)
    }

    fn uniform_velocity(d: Dims, v: Vec3) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        (
            vec![v.x; d.face(0).len()],
            vec![v.y; d.face(1).len()],
            vec![v.z; d.face(2).len()],
        )
    }

    fn blob(d: Dims, c: Vec3, r: f32) -> Vec<f32> {
        (0..d.len())
            .map(|n| {
                let (i, j, k) = d.ijk(n);
                let p = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5);
                (-(p - c).length_squared() / (r * r)).exp()
            })
            .collect()
    }

    fn centroid(d: Dims, f: &[f32]) -> Vec3 {
        let mut s = Vec3::ZERO;
        let mut m = 0.0;
        for (n, &v) in f.iter().enumerate() {
            let (i, j, k) = d.ijk(n);
            s += Vec3::new(i as f32 + 0.5, j as f32 + 0.5, k as f32 + 0.5) * v;
            m += v;
        }
        s / m
    }

    #[test]
    fn sparse_sampling_at_lattice_points_equals_the_full_stencil() {
        let d = Dims::new(7, 6, 5);
        let f: Vec<f32> = (0..d.face(1).len())
            .map(|n| ((n * 7919) % 113) as f32 * 0.37 - 20.0)
            .collect();
        let target = Layout::face(d, 1);
        for from in [
            Layout::cells(d),
            Layout::face(d, 0),
            Layout::face(d, 1),
            Layout::face(d, 2),
        ] {
            for k in 0..from.dims.nz {
                for j in 0..from.dims.ny {
                    for i in 0..from.dims.nx {
                        let g = Vec3::new(i as f32, j as f32, k as f32) + from.offset;
                        let (a, b) = (sample(&f, target, g), sample_sparse(&f, target, g));
                        assert!(a == b, "{g}: {a} vs {b}");
                    }
                }
            }
        }
    }

    /// The lattice tables give, at every lattice point of every layout, the stencil the
    /// scalar code computes, and regular blocks are what `regular` says.
    #[test]
    fn lattice_tables_are_the_stencils_of_the_lattice_points() {
        let d = Dims::new(21, 9, 7);
        let mut regular_blocks = 0;
        for l in [
            Layout::cells(d),
            Layout::face(d, 0),
            Layout::face(d, 1),
            Layout::face(d, 2),
        ] {
            for a in 0..3 {
                let t = LatticeAxes::new(l, d, a);
                let c = Layout::face(d, a);
                let ld = l.dims;
                for cell in 0..ld.len() {
                    let (i, j, k) = ld.ijk(cell);
                    let g = Vec3::new(i as f32, j as f32, k as f32) + l.offset;
                    let (b, _, w) = stencil(c, g);
                    let (bx, tx) = t.x[i];
                    let (by, ty) = t.y[j];
                    let (bz, tz) = t.z[k];
                    let cd = c.dims;
                    assert_eq!(b, cd.idx(bx as usize, by as usize, bz as usize));
                    assert_eq!(
                        [w.x, w.y, w.z].map(f32::to_bits),
                        [tx, ty, tz].map(f32::to_bits)
                    );
                    if t.regular[i] {
                        regular_blocks += 1;
                        for m in 0..8 {
                            let gm = g + Vec3::new(m as f32, 0.0, 0.0);
                            let (bm, _, wm) = stencil(c, gm);
                            assert_eq!((bm, wm.x.to_bits()), (b + m, w.x.to_bits()));
                        }
                    }
                }
            }
        }
        assert!(regular_blocks > 0);
    }

    #[test]
    fn uniform_flow_translates_a_blob_and_maccormack_keeps_its_peak() {
        let d = Dims::new(32, 32, 32);
        let (u, v, w) = uniform_velocity(d, Vec3::new(1.0, 0.5, 0.0));
        let vel = Velocity {
            dims: d,
            u: &u,
            v: &v,
            w: &w,
        };
        let l = Layout::cells(d);
        let mut peaks = Vec::new();
        for scheme in [Scheme::SemiLagrangian, Scheme::MacCormack] {
            let mut f = blob(d, Vec3::new(10.0, 10.0, 16.0), 3.0);
            let mut dst = vec![0.0; d.len()];
            let mut scratch = vec![0.0; d.len()];
            let mut points = vec![0u32; d.len()];
            for _ in 0..10 {
                // 0.7 cells per step along x
                let mut fields = [Field {
                    src: &f,
                    dst: &mut dst,
                    scratch: &mut scratch,
                }];
                advect(scheme, &mut fields, l, vel, 0.7, &mut points);
                std::mem::swap(&mut f, &mut dst);
            }
            let c = centroid(d, &f);
            assert!(
                (c - Vec3::new(17.0, 13.5, 16.0)).length() < 0.1,
                "{scheme:?}: {c}"
            );
            let peak = f.iter().cloned().fold(0.0, f32::max);
            assert!(
                peak <= 1.0 + 1e-6,
                "clamp keeps values within the source range"
            );
            peaks.push(peak);
        }
        assert!(
            peaks[1] > peaks[0] + 0.05,
            "MacCormack is less diffusive: {peaks:?}"
        );
    }

    /// Leaving the blocks far from any gas at +0 (`advect_gas`) gives the bits of tracing
    /// them, with every kernel and scheme, for drifts slow and fast along each axis (the
    /// reach the mask grows by follows the velocity) and for sources with -0 and tiny
    /// values at the gas's edge; and the mask does leave blocks out (the test is not
    /// vacuous).
    #[test]
    fn leaving_empty_blocks_at_zero_gives_the_traced_bits() {
        let d = Dims::new(37, 30, 26);
        let mut seed = 5u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        let l = Layout::cells(d);
        let n = d.len();
        // two fields: gas in a box off-centre, zero elsewhere but for a -0 and a
        // denormal at its edge
        let gas = |i: usize, j: usize, k: usize| {
            (5..14).contains(&i) && (8..16).contains(&j) && (4..11).contains(&k)
        };
        let mut src: Vec<Vec<f32>> = (0..2)
            .map(|_| {
                (0..n)
                    .map(|c| {
                        let (i, j, k) = d.ijk(c);
                        let r = rnd();
                        if gas(i, j, k) { r.abs() + 0.01 } else { 0.0 }
                    })
                    .collect()
            })
            .collect();
        src[0][d.idx(14, 8, 4)] = -0.0;
        src[1][d.idx(4, 16, 11)] = f32::MIN_POSITIVE * 0.5;
        let mut kernels = vec![Kernel::Portable];
        if crate::sim::simd::avx2() {
            kernels.extend([Kernel::Gathers, Kernel::Loads]);
        }
        let mut skipped_some = false;
        for (drift, swirl) in [
            (Vec3::new(0.3, -0.2, 0.1), 0.8),
            (Vec3::new(-2.4, 0.7, 0.0), 0.8),
            (Vec3::new(0.2, 3.1, -1.3), 1.0),
            // backtraces every way, as far as the mask's reach allows
            (Vec3::ZERO, 5.0),
        ] {
            // a drift with a random swirl on top
            let f: Vec<Vec<f32>> = (0..3)
                .map(|a| {
                    (0..d.face(a).len())
                        .map(|_| drift[a] + swirl * rnd())
                        .collect()
                })
                .collect();
            let vel = Velocity {
                dims: d,
                u: &f[0],
                v: &f[1],
                w: &f[2],
            };
            for scheme in [Scheme::SemiLagrangian, Scheme::MacCormack] {
                for &kernel in &kernels {
                    let run = |gas: bool| {
                        let (dst, _, skipping) = advect_two(scheme, &src, l, vel, kernel, gas);
                        (dst, skipping)
                    };
                    let (traced, _) = run(false);
                    let (left, skipping) = run(true);
                    skipped_some |= skipping;
                    for (a, b) in traced.iter().zip(&left) {
                        for (c, (x, y)) in a.iter().zip(b).enumerate() {
                            assert_eq!(
                                x.to_bits(),
                                y.to_bits(),
                                "{scheme:?} {kernel:?} drift {drift} swirl {swirl} at {:?}",
                                d.ijk(c)
                            );
                        }
                    }
                }
            }
        }
        assert!(
            skipped_some,
            "no block was left out: the test would prove nothing"
        );
    }
}
