//! Volume export for renderers: OpenVDB (`.vdb`, sparse float and vec3 grids) and
//! Mitsuba's grid volume (`.vol`, dense).
//!
//! No crate on the registry writes OpenVDB, so this writer is ours (the format is
//! documented by the OpenVDB sources, `openvdb/io/Compression.h`, `tree/RootNode.h`,
//! `InternalNode.h`, `LeafNode.h`). It writes file format 224 with grid offsets, a
//! `UniformScaleTranslateMap`, and the standard 5-4-3 tree: one root child per 4096³
//! block, internal nodes of 32³ and 16³ children, leaves of 8³ voxels. Only leaves that
//! hold an active voxel are written. By default the grids are stored as OpenVDB itself
//! stores them: active-mask compression (only active values are written; the inactive
//! ones are the background, 0) and each value buffer zlib-compressed ("zip"), with
//! density-like grids in half precision.
//!
//! Voxel (i, j, k) is cell (i, j, k) of the grid, centred at world origin +
//! (i + ½, j + ½, k + ½)·dx, in gasfx's y-up frame; with [`UpAxis::Z`] the voxels and
//! vectors are turned into a z-up frame (x, −z, y), the one Blender and glTF importers
//! use, so the volume stands upright there.

use crate::sim::Dims;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::io::Write;

/// One named grid's values.
pub enum Channel<'a> {
    Scalar(&'a [f32]),
    /// Cell-centred vectors, one per cell.
    Vector(&'a [Vec3]),
}

impl Channel<'_> {
    fn comps(&self) -> usize {
        match self {
            Channel::Scalar(_) => 1,
            Channel::Vector(_) => 3,
        }
    }
}

/// Which voxels of a grid are active (written); the others read back as 0.
#[derive(Clone, Copy)]
pub enum Active<'a> {
    /// Every voxel whose value is not exactly 0.
    NonZero,
    /// Voxels whose value (or vector length) is above this, absolute.
    Above(f32),
    /// The voxels this mask marks (one flag per cell), e.g. where density or flame is.
    Mask(&'a [bool]),
}

pub struct VdbGrid<'a> {
    pub name: &'a str,
    pub data: Channel<'a>,
    pub active: Active<'a>,
    /// Stored as 16-bit floats (`…_HalfFloat`).
    pub half: bool,
}

impl<'a> VdbGrid<'a> {
    /// Every non-zero voxel active, full precision: lossless.
    pub fn exact(name: &'a str, data: Channel<'a>) -> Self {
        Self {
            name,
            data,
            active: Active::NonZero,
            half: false,
        }
    }
}

/// The clip tolerance below which a density-like voxel is left inactive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clip {
    /// This fraction of the grid's largest value.
    Relative(f32),
    /// This value.
    Absolute(f32),
}

impl Clip {
    /// The absolute threshold for `values` (0 for an empty or all-zero grid).
    pub fn threshold(self, values: &[f32]) -> f32 {
        match self {
            Clip::Absolute(a) => a.max(0.0),
            Clip::Relative(r) => {
                let max = values
                    .par_iter()
                    .copied()
                    .filter(|v| v.is_finite())
                    .reduce(|| 0.0, f32::max);
                r.max(0.0) * max
            }
        }
    }
}

/// The up axis of the frame the file is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpAxis {
    /// gasfx's own frame (Houdini, Maya, EmberGen).
    #[default]
    Y,
    /// Blender's: gasfx (x, y, z) is written as (x, −z, y).
    Z,
}

impl UpAxis {
    fn vector(self, v: [f32; 3]) -> [f32; 3] {
        match self {
            UpAxis::Y => v,
            UpAxis::Z => [v[0], -v[2], v[1]],
        }
    }
}

/// How the file stores its grids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Storage {
    /// Active-mask plus zlib compression of every value buffer (OpenVDB's `COMPRESS_ZIP |
    /// COMPRESS_ACTIVE_MASK`); false writes every voxel of a leaf, uncompressed.
    pub compress: bool,
    pub up: UpAxis,
}

impl Default for Storage {
    fn default() -> Self {
        Self {
            compress: true,
            up: UpAxis::Y,
        }
    }
}

/// Voxel size and world position of the domain's minimum corner.
#[derive(Debug, Clone, Copy)]
pub struct Placement {
    pub dims: Dims,
    pub dx: f32,
    pub origin: Vec3,
}

const FILE_VERSION: u32 = 224;
const LEAF: usize = 8;
const COMPRESS_ZIP: u32 = 0x1;
const COMPRESS_ACTIVE_MASK: u32 = 0x2;
/// Per-buffer metadata bytes of `io/Compression.h`.
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;
const NO_MASK_AND_ALL_VALS: u8 = 6;

fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_i32(b: &mut Vec<u8>, v: i32) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_u64(b: &mut Vec<u8>, v: u64) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_f64(b: &mut Vec<u8>, v: f64) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_name(b: &mut Vec<u8>, s: &str) {
    put_u32(b, s.len() as u32);
    b.extend_from_slice(s.as_bytes());
}
fn put_mask(b: &mut Vec<u8>, bits: &[bool]) {
    for word in bits.chunks(64) {
        let mut w = 0u64;
        for (i, &on) in word.iter().enumerate() {
            if on {
                w |= 1 << i;
            }
        }
        put_u64(b, w);
    }
}

/// Values as the bytes the file stores (f32 or f16 per component).
fn value_bytes(v: &[f32], half: bool) -> Vec<u8> {
    let mut b = Vec::with_capacity(v.len() * if half { 2 } else { 4 });
    for &x in v {
        if half {
            b.extend_from_slice(&f32_to_f16(x).to_le_bytes());
        } else {
            b.extend_from_slice(&x.to_le_bytes());
        }
    }
    b
}

/// One value buffer, as `io::writeData`: with zip, the zlib stream behind its byte count
/// (or, where zlib would not shrink it, the negated count and the raw bytes).
fn put_buffer(b: &mut Vec<u8>, raw: &[u8], zip: bool) {
    if !zip {
        b.extend_from_slice(raw);
        return;
    }
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    let zipped = z
        .write_all(raw)
        .and_then(|()| z.finish())
        .expect("zlib into memory does not fail");
    if !raw.is_empty() && zipped.len() < raw.len() {
        b.extend_from_slice(&(zipped.len() as i64).to_le_bytes());
        b.extend_from_slice(&zipped);
    } else {
        b.extend_from_slice(&(-(raw.len() as i64)).to_le_bytes());
        b.extend_from_slice(raw);
    }
}

/// A node's values (`values`, `comps` floats each) with their active flags, as
/// `io::writeCompressedValues` stores them: the metadata byte, then every value, or with
/// active-mask compression only the active ones (the inactive ones are all background).
fn put_values(
    b: &mut Vec<u8>,
    values: &[f32],
    active: &[bool],
    comps: usize,
    half: bool,
    compress: bool,
) {
    if compress {
        b.push(NO_MASK_OR_INACTIVE_VALS);
        let kept: Vec<f32> = active
            .iter()
            .enumerate()
            .filter(|(_, a)| **a)
            .flat_map(|(n, _)| values[comps * n..comps * n + comps].iter().copied())
            .collect();
        put_buffer(b, &value_bytes(&kept, half), true);
    } else {
        b.push(NO_MASK_AND_ALL_VALS);
        put_buffer(b, &value_bytes(values, half), false);
    }
}

/// IEEE 754 binary16 with round-to-nearest-even (written by hand: the `half` crate would
/// be the only reason to add a dependency, and this is twenty lines).
pub fn f32_to_f16(x: f32) -> u16 {
    let bits = x.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let exp = ((bits >> 23) & 0xff) as i32;
    let man = bits & 0x7f_ffff;
    if exp == 0xff {
        return sign | 0x7c00 | if man != 0 { 0x200 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        if e < -10 {
            return sign;
        }
        let m = man | 0x80_0000;
        let shift = (14 - e) as u32;
        let half_m = m >> shift;
        let rem = m & ((1 << shift) - 1);
        let halfway = 1 << (shift - 1);
        let round = u32::from(rem > halfway || (rem == halfway && (half_m & 1) == 1));
        return sign | (half_m + round) as u16;
    }
    let half_m = man >> 13;
    let rem = man & 0x1fff;
    let round = u32::from(rem > 0x1000 || (rem == 0x1000 && (half_m & 1) == 1));
    // a carry out of the mantissa correctly bumps the exponent
    sign | (((e as u32) << 10) + half_m + round) as u16
}

/// One leaf: its origin in voxel coordinates and 512 voxels (x major, z fastest, as in
/// OpenVDB's `LeafNode::coordToOffset`), each `comps` floats; inactive voxels hold 0.
struct Leaf {
    origin: [i32; 3],
    values: Vec<f32>,
    active: Vec<bool>,
}

/// The file's voxel of local cell offset (x, y, z) in the block at (lx, ly, lz): the
/// leaf origin and the offset inside the leaf.
fn leaf_place(up: UpAxis, l: [usize; 3], o: [usize; 3]) -> ([i32; 3], usize) {
    let (origin, [x, y, z]) = match up {
        UpAxis::Y => (l.map(|v| v as i32), o),
        // cell (i, j, k) is voxel (i, −1 − k, j); blocks stay aligned to 8
        UpAxis::Z => (
            [l[0] as i32, -(LEAF as i32) - l[2] as i32, l[1] as i32],
            [o[0], LEAF - 1 - o[2], o[1]],
        ),
    };
    (origin, (x << 6) | (y << 3) | z)
}

fn leaves(p: &Placement, g: &VdbGrid, up: UpAxis) -> Vec<Leaf> {
    let d = p.dims;
    let comps = g.data.comps();
    let bd = Dims::new(
        d.nx.div_ceil(LEAF),
        d.ny.div_ceil(LEAF),
        d.nz.div_ceil(LEAF),
    );
    (0..bd.len())
        .into_par_iter()
        .filter_map(|b| {
            let (bi, bj, bk) = bd.ijk(b);
            let l = [bi * LEAF, bj * LEAF, bk * LEAF];
            let mut values = vec![0.0f32; 512 * comps];
            let mut active = vec![false; 512];
            let mut origin = [0; 3];
            let mut any = false;
            for x in 0..LEAF {
                for y in 0..LEAF {
                    for z in 0..LEAF {
                        let (i, j, k) = (l[0] + x, l[1] + y, l[2] + z);
                        if i >= d.nx || j >= d.ny || k >= d.nz {
                            continue;
                        }
                        let c = d.idx(i, j, k);
                        let v = match g.data {
                            Channel::Scalar(s) => [s[c], 0.0, 0.0],
                            Channel::Vector(v) => up.vector(v[c].to_array()),
                        };
                        let v = &v[..comps];
                        let on = match g.active {
                            Active::NonZero => v.iter().any(|&x| x != 0.0),
                            Active::Above(t) => v.iter().map(|x| x * x).sum::<f32>() > t * t,
                            Active::Mask(m) => m[c],
                        };
                        if on {
                            let (o, n) = leaf_place(up, l, [x, y, z]);
                            origin = o;
                            values[comps * n..comps * n + comps].copy_from_slice(v);
                            active[n] = true;
                            any = true;
                        }
                    }
                }
            }
            any.then_some(Leaf {
                origin,
                values,
                active,
            })
        })
        .collect()
}

/// Offsets inside the internal nodes (x major), per OpenVDB's `coordToOffset`.
fn n4_offset(o: [i32; 3]) -> usize {
    let f = |v: i32| ((v & 127) >> 3) as usize;
    (f(o[0]) << 8) | (f(o[1]) << 4) | f(o[2])
}
fn n5_offset(o: [i32; 3]) -> usize {
    let f = |v: i32| ((v & 4095) >> 7) as usize;
    (f(o[0]) << 10) | (f(o[1]) << 5) | f(o[2])
}

/// Writes one grid; its active voxel count.
fn write_grid(b: &mut Vec<u8>, g: &VdbGrid, p: &Placement, s: Storage) -> u64 {
    let comps = g.data.comps();
    let (half, compress) = (g.half, s.compress);
    let ty = if comps == 1 {
        "Tree_float_5_4_3"
    } else {
        "Tree_vec3s_5_4_3"
    };
    put_name(b, g.name);
    put_name(
        b,
        &if half {
            format!("{ty}_HalfFloat")
        } else {
            ty.to_string()
        },
    );
    put_name(b, ""); // instance parent
    let offsets_at = b.len();
    put_u64(b, 0);
    put_u64(b, 0);
    put_u64(b, 0);
    let grid_pos = b.len() as u64;
    put_u32(
        b,
        if compress {
            COMPRESS_ZIP | COMPRESS_ACTIVE_MASK
        } else {
            0
        },
    );
    let leaves = leaves(p, g, s.up);
    let (meta, count) = grid_metadata(g, &leaves);
    put_u32(b, meta.len() as u32);
    for (name, ty, data) in &meta {
        put_name(b, name);
        put_name(b, ty);
        put_u32(b, data.len() as u32);
        b.extend_from_slice(data);
    }
    put_transform(b, p, s.up);
    let order = put_topology(b, &leaves, comps, half, compress);
    let block_pos = b.len() as u64;
    // the leaves' buffers are independent: encode (and zip) them in parallel, in order
    let bufs: Vec<Vec<u8>> = order
        .par_iter()
        .map(|&li| {
            let l = &leaves[li];
            let mut lb = Vec::new();
            put_mask(&mut lb, &l.active);
            put_values(&mut lb, &l.values, &l.active, comps, half, compress);
            lb
        })
        .collect();
    for lb in bufs {
        b.extend_from_slice(&lb);
    }
    let end_pos = b.len() as u64;
    b[offsets_at..offsets_at + 8].copy_from_slice(&grid_pos.to_le_bytes());
    b[offsets_at + 8..offsets_at + 16].copy_from_slice(&block_pos.to_le_bytes());
    b[offsets_at + 16..offsets_at + 24].copy_from_slice(&end_pos.to_le_bytes());
    count as u64
}

/// A metadata entry: name, type name, value bytes.
type Meta<'g> = (&'g str, &'g str, Vec<u8>);

/// A grid's metadata (its class, name, precision and the active voxels' bounds and
/// count, as OpenVDB writes them) and the active voxel count.
fn grid_metadata<'g>(g: &'g VdbGrid, leaves: &[Leaf]) -> (Vec<Meta<'g>>, i64) {
    let (comps, half) = (g.data.comps(), g.half);
    let mut meta: Vec<Meta> = vec![
        (
            "class",
            "string",
            if comps == 1 {
                b"fog volume".to_vec()
            } else {
                b"unknown".to_vec()
            },
        ),
        ("is_local_space", "bool", vec![0]),
        ("is_saved_as_half_float", "bool", vec![u8::from(half)]),
        ("name", "string", g.name.as_bytes().to_vec()),
    ];
    if comps == 3 {
        meta.push(("vector_type", "string", b"contravariant relative".to_vec()));
    }
    let (mut lo, mut hi) = ([i32::MAX; 3], [i32::MIN; 3]);
    let mut count = 0i64;
    for l in leaves {
        for (n, &a) in l.active.iter().enumerate() {
            if a {
                let c = [
                    l.origin[0] + (n >> 6) as i32,
                    l.origin[1] + ((n >> 3) & 7) as i32,
                    l.origin[2] + (n & 7) as i32,
                ];
                for a in 0..3 {
                    lo[a] = lo[a].min(c[a]);
                    hi[a] = hi[a].max(c[a]);
                }
                count += 1;
            }
        }
    }
    if count == 0 {
        (lo, hi) = ([0; 3], [0; 3]);
    }
    let v3 = |v: [i32; 3]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    meta.push(("file_bbox_min", "vec3i", v3(lo)));
    meta.push(("file_bbox_max", "vec3i", v3(hi)));
    meta.push(("file_voxel_count", "int64", count.to_le_bytes().to_vec()));
    (meta, count)
}

/// The grid's transform: index (voxel centre) to world, a uniform scale and translation.
fn put_transform(b: &mut Vec<u8>, p: &Placement, up: UpAxis) {
    put_name(b, "UniformScaleTranslateMap");
    let dx = p.dx as f64;
    let t = (p.origin + Vec3::splat(0.5 * p.dx)).as_dvec3();
    let t = match up {
        UpAxis::Y => [t.x, t.y, t.z],
        // voxel (i, −1 − k, j) sits at (x, −z, y) of cell (i, j, k)'s centre
        UpAxis::Z => [t.x, -(p.origin.z as f64) + 0.5 * dx, t.y],
    };
    for v in [
        t,
        [dx; 3],
        [dx; 3],
        [1.0 / dx; 3],
        [1.0 / (dx * dx); 3],
        [0.5 / dx; 3],
    ] {
        for x in v {
            put_f64(b, x);
        }
    }
}

/// The tree's topology (root, one 32³ node per 4096³ block, 16³ nodes, the leaves'
/// masks); the leaves in the order their buffers follow.
fn put_topology(
    b: &mut Vec<u8>,
    leaves: &[Leaf],
    comps: usize,
    half: bool,
    compress: bool,
) -> Vec<usize> {
    let mut tree: BTreeMap<[i32; 3], BTreeMap<usize, BTreeMap<usize, usize>>> = BTreeMap::new();
    for (li, l) in leaves.iter().enumerate() {
        let o5 = l.origin.map(|x| x & !4095);
        tree.entry(o5)
            .or_default()
            .entry(n5_offset(l.origin))
            .or_default()
            .insert(n4_offset(l.origin), li);
    }
    put_u32(b, 1); // buffer count
    b.extend_from_slice(&value_bytes(&vec![0.0; comps], false)); // background
    put_u32(b, 0); // tiles
    put_u32(b, tree.len() as u32);
    let mut order = Vec::new();
    // Internal nodes hold no tiles: all their values are the background. They are
    // written in full (zipped, a few bytes): with active-mask compression they would be
    // zero values, which OpenVDB's half reader skips and vdb-rs does not.
    let internal = |n: usize| {
        let mut v = vec![NO_MASK_AND_ALL_VALS];
        put_buffer(&mut v, &value_bytes(&vec![0.0; n * comps], half), compress);
        v
    };
    let (values5, values4) = (internal(32768), internal(4096));
    let none5 = vec![false; 32768];
    let none4 = vec![false; 4096];
    for (o5, n4s) in &tree {
        for x in o5 {
            put_i32(b, *x);
        }
        let child5: Vec<bool> = (0..32768).map(|i| n4s.contains_key(&i)).collect();
        put_mask(b, &child5);
        put_mask(b, &none5);
        b.extend_from_slice(&values5);
        for n3s in n4s.values() {
            let child4: Vec<bool> = (0..4096).map(|i| n3s.contains_key(&i)).collect();
            put_mask(b, &child4);
            put_mask(b, &none4);
            b.extend_from_slice(&values4);
            for &li in n3s.values() {
                put_mask(b, &leaves[li].active);
                order.push(li);
            }
        }
    }
    order
}

/// An OpenVDB file holding `grids`, in memory, with each grid's active voxel count.
pub fn vdb_file(grids: &[VdbGrid], p: &Placement, s: Storage) -> (Vec<u8>, Vec<u64>) {
    let mut b = Vec::new();
    put_u64(&mut b, 0x5644_4220); // "VDB " as OpenVDB's int64 magic
    put_u32(&mut b, FILE_VERSION);
    put_u32(&mut b, 10); // library version the format matches
    put_u32(&mut b, 0);
    b.push(1); // grid offsets present
    // a UUID is only an identity for the file; derive it from the content's shape so the
    // output is deterministic
    let seed =
        xxhash_rust::xxh3::xxh3_128(format!("{:?}{}{}", p.dims, p.dx, grids.len()).as_bytes());
    let h = format!("{seed:032x}");
    let uuid = format!(
        "{}-{}-{}-{}-{}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    );
    b.extend_from_slice(uuid.as_bytes());
    // file metadata: who wrote it
    put_u32(&mut b, 1);
    put_name(&mut b, "creator");
    put_name(&mut b, "string");
    put_name(&mut b, concat!("gasfx ", env!("CARGO_PKG_VERSION")));
    put_u32(&mut b, grids.len() as u32);
    let counts = grids.iter().map(|g| write_grid(&mut b, g, p, s)).collect();
    (b, counts)
}

/// An OpenVDB file holding `grids`, in memory.
pub fn vdb_bytes(grids: &[VdbGrid], p: &Placement, s: Storage) -> Vec<u8> {
    vdb_file(grids, p, s).0
}

/// Mitsuba 0.6 / pbrt-style dense grid volume (`.vol`): "VOL", version 3, type 1 (f32),
/// the cell counts, channel count, bounding box, then the values x-fastest.
pub fn vol_bytes(data: &[f32], p: &Placement) -> Vec<u8> {
    let d = p.dims;
    let mut b = Vec::with_capacity(48 + 4 * data.len());
    b.extend_from_slice(b"VOL");
    b.push(3);
    put_i32(&mut b, 1);
    for n in [d.nx, d.ny, d.nz] {
        put_i32(&mut b, n as i32);
    }
    put_i32(&mut b, 1);
    let hi = p.origin + Vec3::new(d.nx as f32, d.ny as f32, d.nz as f32) * p.dx;
    for v in [p.origin.x, p.origin.y, p.origin.z, hi.x, hi.y, hi.z] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in data {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_conversion_matches_known_values() {
        for (x, h) in [
            (0.0f32, 0x0000u16),
            (1.0, 0x3c00),
            (-2.0, 0xc000),
            (0.5, 0x3800),
            (65504.0, 0x7bff),
            (1e6, 0x7c00),
            (6.1035156e-5, 0x0400),
            (5.9604645e-8, 0x0001),
            (0.33333334, 0x3555),
        ] {
            assert_eq!(f32_to_f16(x), h, "{x}");
        }
    }

    #[test]
    fn offsets_follow_openvdb_order() {
        assert_eq!(
            n4_offset([-8, 0, 0]),
            15 << 8,
            "negative coordinates wrap as in OpenVDB"
        );
        assert_eq!(n4_offset([8, 0, 0]), 1 << 8);
        assert_eq!(n4_offset([0, 0, 8]), 1);
        assert_eq!(n5_offset([128, 0, 0]), 1 << 10);
        assert_eq!(n5_offset([0, 128, 0]), 1 << 5);
    }

    #[test]
    fn vol_header_and_size() {
        let p = Placement {
            dims: Dims::new(2, 3, 4),
            dx: 0.5,
            origin: Vec3::ZERO,
        };
        let data: Vec<f32> = (0..24).map(|i| i as f32).collect();
        let b = vol_bytes(&data, &p);
        assert_eq!(&b[..4], b"VOL\x03");
        assert_eq!(b.len(), 48 + 24 * 4);
        assert_eq!(
            f32::from_le_bytes(b[44..48].try_into().unwrap()),
            2.0,
            "max z of the box"
        );
        assert_eq!(
            f32::from_le_bytes(b[48 + 4 * 23..].try_into().unwrap()),
            23.0
        );
    }
}
