//! Volume export for renderers: OpenVDB (`.vdb`, sparse float and vec3 grids) and
//! Mitsuba's grid volume (`.vol`, dense).
//!
//! No crate on the registry writes OpenVDB, so this writer is ours (the format is
//! documented by the OpenVDB sources, `openvdb/io`, `tree/RootNode.h`, `InternalNode.h`,
//! `LeafNode.h`). It writes file format 224 with grid offsets, no stream compression, a
//! `UniformScaleTranslateMap`, and the standard 5-4-3 tree: one root child per 4096³
//! block, internal nodes of 32³ and 16³ children, leaves of 8³ voxels; only leaves that
//! hold a non-zero value are written, and their non-zero voxels are the active ones.
//! Voxel (i, j, k) is cell (i, j, k) of the grid; its centre is world
//! origin + (i + ½, j + ½, k + ½)·dx.

use crate::sim::Dims;
use glam::Vec3;
use std::collections::BTreeMap;

/// One named grid to export.
pub enum Channel<'a> {
    Scalar(&'a [f32]),
    /// Cell-centred vectors, one per cell.
    Vector(&'a [Vec3]),
}

pub struct VdbGrid<'a> {
    pub name: &'a str,
    pub data: Channel<'a>,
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

/// Values of one voxel as the bytes the file stores (f32 or f16 per component).
fn put_values(b: &mut Vec<u8>, v: &[f32], half: bool) {
    for &x in v {
        if half {
            b.extend_from_slice(&f32_to_f16(x).to_le_bytes());
        } else {
            b.extend_from_slice(&x.to_le_bytes());
        }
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
/// OpenVDB's `LeafNode::coordToOffset`), each `comps` floats.
struct Leaf {
    origin: [usize; 3],
    values: Vec<f32>,
    active: Vec<bool>,
}

fn leaves(p: &Placement, data: &Channel) -> Vec<Leaf> {
    let d = p.dims;
    let comps = match data {
        Channel::Scalar(_) => 1,
        Channel::Vector(_) => 3,
    };
    let mut out = Vec::new();
    for lx in (0..d.nx).step_by(LEAF) {
        for ly in (0..d.ny).step_by(LEAF) {
            for lz in (0..d.nz).step_by(LEAF) {
                let mut values = vec![0.0f32; 512 * comps];
                let mut active = vec![false; 512];
                for x in 0..LEAF {
                    for y in 0..LEAF {
                        for z in 0..LEAF {
                            let (i, j, k) = (lx + x, ly + y, lz + z);
                            if i >= d.nx || j >= d.ny || k >= d.nz {
                                continue;
                            }
                            let c = d.idx(i, j, k);
                            let n = (x << 6) | (y << 3) | z;
                            match data {
                                Channel::Scalar(s) => values[n] = s[c],
                                Channel::Vector(v) => {
                                    values[3 * n..3 * n + 3].copy_from_slice(&v[c].to_array())
                                }
                            }
                            active[n] = values[comps * n..comps * n + comps]
                                .iter()
                                .any(|&x| x != 0.0);
                        }
                    }
                }
                if active.iter().any(|&a| a) {
                    out.push(Leaf {
                        origin: [lx, ly, lz],
                        values,
                        active,
                    });
                }
            }
        }
    }
    out
}

/// Offsets inside the internal nodes (x major), per OpenVDB's `coordToOffset`.
fn n4_offset(o: [usize; 3]) -> usize {
    (((o[0] & 127) >> 3) << 8) | (((o[1] & 127) >> 3) << 4) | ((o[2] & 127) >> 3)
}
fn n5_offset(o: [usize; 3]) -> usize {
    (((o[0] & 4095) >> 7) << 10) | (((o[1] & 4095) >> 7) << 5) | ((o[2] & 4095) >> 7)
}

fn write_grid(b: &mut Vec<u8>, g: &VdbGrid, p: &Placement, half: bool) {
    let comps = match g.data {
        Channel::Scalar(_) => 1,
        Channel::Vector(_) => 3,
    };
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
    put_u32(b, 0); // no compression
    let leaves = leaves(p, &g.data);
    // grid metadata
    let mut meta: Vec<(&str, &str, Vec<u8>)> = vec![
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
    for l in &leaves {
        for (n, &a) in l.active.iter().enumerate() {
            if a {
                let c = [
                    l.origin[0] + (n >> 6),
                    l.origin[1] + ((n >> 3) & 7),
                    l.origin[2] + (n & 7),
                ];
                for a in 0..3 {
                    lo[a] = lo[a].min(c[a] as i32);
                    hi[a] = hi[a].max(c[a] as i32);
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
    put_u32(b, meta.len() as u32);
    for (name, ty, data) in &meta {
        put_name(b, name);
        put_name(b, ty);
        put_u32(b, data.len() as u32);
        b.extend_from_slice(data);
    }
    // transform: index (voxel centre) -> world
    put_name(b, "UniformScaleTranslateMap");
    let dx = p.dx as f64;
    let t = (p.origin + Vec3::splat(0.5 * p.dx)).as_dvec3();
    for v in [
        [t.x, t.y, t.z],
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
    // topology: root -> one 32³ node per 4096³ block -> 16³ nodes -> leaf masks
    let mut tree: BTreeMap<[usize; 3], BTreeMap<usize, BTreeMap<usize, usize>>> = BTreeMap::new();
    for (li, l) in leaves.iter().enumerate() {
        let o5 = l.origin.map(|x| x & !4095);
        tree.entry(o5)
            .or_default()
            .entry(n5_offset(l.origin))
            .or_default()
            .insert(n4_offset(l.origin), li);
    }
    put_u32(b, 1); // buffer count
    put_values(b, &vec![0.0; comps], false); // background
    put_u32(b, 0); // tiles
    put_u32(b, tree.len() as u32);
    let mut order = Vec::new();
    for (o5, n4s) in &tree {
        for x in o5 {
            put_i32(b, *x as i32);
        }
        let child5: Vec<bool> = (0..32768).map(|i| n4s.contains_key(&i)).collect();
        put_mask(b, &child5);
        put_mask(b, &vec![false; 32768]);
        b.push(6); // NO_MASK_AND_ALL_VALS
        put_values(b, &vec![0.0; 32768 * comps], half);
        for n3s in n4s.values() {
            let child4: Vec<bool> = (0..4096).map(|i| n3s.contains_key(&i)).collect();
            put_mask(b, &child4);
            put_mask(b, &vec![false; 4096]);
            b.push(6);
            put_values(b, &vec![0.0; 4096 * comps], half);
            for &li in n3s.values() {
                put_mask(b, &leaves[li].active);
                order.push(li);
            }
        }
    }
    let block_pos = b.len() as u64;
    for li in order {
        let l = &leaves[li];
        put_mask(b, &l.active);
        b.push(6);
        put_values(b, &l.values, half);
    }
    let end_pos = b.len() as u64;
    b[offsets_at..offsets_at + 8].copy_from_slice(&grid_pos.to_le_bytes());
    b[offsets_at + 8..offsets_at + 16].copy_from_slice(&block_pos.to_le_bytes());
    b[offsets_at + 16..offsets_at + 24].copy_from_slice(&end_pos.to_le_bytes());
}

/// An OpenVDB file holding `grids`, in memory.
pub fn vdb_bytes(grids: &[VdbGrid], p: &Placement, half: bool) -> Vec<u8> {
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
    put_u32(&mut b, 0); // file metadata
    put_u32(&mut b, grids.len() as u32);
    for g in grids {
        write_grid(&mut b, g, p, half);
    }
    b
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
