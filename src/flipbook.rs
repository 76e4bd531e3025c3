//! Flipbooks (sprite sheets) for game engines: a frame range rendered into one atlas of
//! tiles, with the camera aimed once for the whole range so that the effect never leaves
//! its tile, and beside it the atlases an engine's flipbook shader reads (motion vectors
//! to blend between tiles without stutter, the fire's emission, optional normals) and a
//! JSON sidecar that says how to read them.
//!
//! While a job runs, each frame a flipbook wants is kept as a [`Snapshot`] (what the
//! renderer draws, cropped to the visible gas); once its last frame is in, the camera is
//! fitted to the union of the snapshots' bounds ([`frame_camera`]), every tile rendered
//! ([`render_tile`]) and the files written ([`write`]). Motion vectors are the volume's
//! own motion: at each pixel the gas velocity at the opacity-weighted mean depth,
//! carried over the time to the next tile and projected to the screen, then spread a
//! few pixels into the empty surround (so that gas moving outward is pulled in by the
//! blend). [`play`] is what an engine's motion-vector flipbook shader computes between
//! two tiles.

use crate::render::{self, FAR_DEPTH, Lens, Passes, RenderParams, Volume};
use crate::runtime::Executor;
use crate::schedule::FlipbookOutput;
use crate::sim::Dims;
use crate::sim::channels::{CHANNELS, Channel};
use crate::sim::shapes::Shape;
use glam::Vec3;
use rayon::prelude::*;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A voxel is visible (kept by the crop and framed) where its smoke and soot absorb at
/// least this much across one cell, or it holds this share of the largest flame.
const VISIBLE_TAU: f32 = 1e-3;
const VISIBLE_FLAME: f32 = 1e-3;
/// Cells kept around the visible gas by the crop (the march's trilinear reach).
const CROP_MARGIN: usize = 2;

/// One frame as a flipbook draws it, cropped to its visible gas.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub frame: i64,
    /// The look at this frame (a keyed exposure holds per tile).
    pub render: RenderParams,
    pub dims: Dims,
    pub dx: f32,
    pub origin: Vec3,
    pub density: Vec<f32>,
    /// The other shaded channels (temperature, flame, soot) present.
    pub channels: Vec<(Channel, Vec<f32>)>,
    pub solid: Option<Vec<u8>>,
    pub surface: Option<Shape>,
    /// Cell-centred velocity components, m/s (empty where the flipbook draws no motion).
    pub velocity: [Vec<f32>; 3],
    /// World bounds of the visible gas; None where nothing is visible.
    pub bounds: Option<(Vec3, Vec3)>,
}

impl Snapshot {
    /// The executor's current frame as `fb` draws it.
    pub fn take(exec: &Executor, fb: &FlipbookOutput) -> Self {
        let gp = exec.sim.grid_params();
        let d = gp.dims;
        let density = exec.density_for(fb.include_particles);
        let channels: Vec<(Channel, &[f32])> = CHANNELS
            .iter()
            .filter(|s| s.shaded && s.channel != Channel::Smoke)
            .filter_map(|s| {
                Some((
                    s.channel,
                    exec.channel_for(s.channel, fb.include_particles)?,
                ))
            })
            .collect();
        let find = |c: Channel| channels.iter().find(|(k, _)| *k == c).map(|(_, v)| *v);
        let (soot, flame) = (find(Channel::Soot), find(Channel::Flame));
        let per_cell = fb.render.density_scale.max(0.0) * gp.dx;
        let flame_max = flame.map_or(0.0, |f| f.iter().fold(0.0f32, |m, &v| m.max(v)));
        let visible = |c: usize| {
            let ext = density[c] + soot.map_or(0.0, |s| s[c].max(0.0));
            ext * per_cell > VISIBLE_TAU
                || flame.is_some_and(|f| flame_max > 0.0 && f[c] > VISIBLE_FLAME * flame_max)
        };
        // the velocity only where motion vectors are drawn from it
        let vel = fb.motion.then(|| exec.sim.grid.cell_velocity_components());
        let surface = if fb.solids {
            exec.posed_obstacles()
        } else {
            None
        };
        let bounds = cell_bounds(d, &visible);
        // solids are traced inside the volume's box: keep the whole window with them
        let (lo, hi) = match bounds {
            _ if fb.solids => ([0; 3], [d.nx, d.ny, d.nz]),
            Some((lo, hi)) => (
                lo.map(|v| v.saturating_sub(CROP_MARGIN)),
                [
                    (hi[0] + CROP_MARGIN).min(d.nx),
                    (hi[1] + CROP_MARGIN).min(d.ny),
                    (hi[2] + CROP_MARGIN).min(d.nz),
                ],
            ),
            None => ([0; 3], [1.min(d.nx), 1.min(d.ny), 1.min(d.nz)]),
        };
        let cd = Dims::new(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
        let crop = |v: &[f32]| crop(d, v, lo, cd);
        let origin = gp.origin + Vec3::new(lo[0] as f32, lo[1] as f32, lo[2] as f32) * gp.dx;
        let world =
            |c: [usize; 3]| gp.origin + Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) * gp.dx;
        Self {
            frame: exec.frame(),
            render: fb.render.clone(),
            dims: cd,
            dx: gp.dx,
            origin,
            density: crop(density),
            channels: channels.iter().map(|&(c, v)| (c, crop(v))).collect(),
            solid: fb.solids.then(|| exec.sim.grid.solid.clone()),
            surface,
            velocity: vel.map_or_else(Default::default, |v| v.map(|c| crop(&c))),
            bounds: bounds.map(|(l, h)| (world(l), world(h))),
        }
    }

    /// The renderer's view of this frame (no ground: a flipbook is the effect alone).
    pub fn volume(&self) -> Volume<'_> {
        let list: Vec<(Channel, &[f32])> = self
            .channels
            .iter()
            .map(|(c, v)| (*c, v.as_slice()))
            .collect();
        Volume {
            dims: self.dims,
            dx: self.dx,
            origin: self.origin,
            ground: self.origin.y,
            box_size: 1.0,
            density: &self.density,
            channels: render::shaded(&list),
            solid: self.solid.as_deref(),
            surface: self.surface.as_ref(),
            motion: None,
        }
    }

    /// The smoke and soot's extinction density at world point `x`.
    fn extinction_at(&self, x: Vec3) -> f32 {
        let s = |v: &[f32]| render::sample(self.dims, self.dx, self.origin, v, x);
        let soot = self.channels.iter().find(|(c, _)| *c == Channel::Soot);
        s(&self.density) + soot.map_or(0.0, |(_, v)| s(v).max(0.0))
    }

    fn velocity_at(&self, x: Vec3) -> Vec3 {
        let s = |v: &[f32]| render::sample(self.dims, self.dx, self.origin, v, x);
        Vec3::new(
            s(&self.velocity[0]),
            s(&self.velocity[1]),
            s(&self.velocity[2]),
        )
    }
}

/// Cell-index bounds [lo, hi) of the cells of `d` where `on` holds.
fn cell_bounds(d: Dims, on: &(impl Fn(usize) -> bool + Sync)) -> Option<([usize; 3], [usize; 3])> {
    let slab = |k: usize| {
        let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
        for j in 0..d.ny {
            for i in 0..d.nx {
                if on(d.idx(i, j, k)) {
                    for (a, v) in [i, j, k].into_iter().enumerate() {
                        lo[a] = lo[a].min(v);
                        hi[a] = hi[a].max(v + 1);
                    }
                }
            }
        }
        (lo, hi)
    };
    let (lo, hi) = (0..d.nz).into_par_iter().map(slab).reduce(
        || ([usize::MAX; 3], [0; 3]),
        |a, b| {
            (
                std::array::from_fn(|i| a.0[i].min(b.0[i])),
                std::array::from_fn(|i| a.1[i].max(b.1[i])),
            )
        },
    );
    (lo[0] != usize::MAX).then_some((lo, hi))
}

fn crop(d: Dims, v: &[f32], lo: [usize; 3], cd: Dims) -> Vec<f32> {
    let mut out = Vec::with_capacity(cd.len());
    for k in 0..cd.nz {
        for j in 0..cd.ny {
            let start = d.idx(lo[0], lo[1] + j, lo[2] + k);
            out.extend_from_slice(&v[start..start + cd.nx]);
        }
    }
    out
}

/// The eight corners of the box `lo..hi`.
fn corners(lo: Vec3, hi: Vec3) -> impl Iterator<Item = Vec3> {
    (0..8).map(move |c: usize| {
        let pick = |bit: usize, a: f32, b: f32| if c >> bit & 1 == 1 { b } else { a };
        Vec3::new(
            pick(0, lo.x, hi.x),
            pick(1, lo.y, hi.y),
            pick(2, lo.z, hi.z),
        )
    })
}

/// `p` with its camera re-aimed along its own view direction at the box `lo..hi`, as
/// close as lets the whole box fit the image with `margin` of it left free per side.
pub fn frame_camera(p: &RenderParams, lo: Vec3, hi: Vec3, margin: f32) -> RenderParams {
    let mut p = p.clone();
    let (f, r, u) = Lens::new(&p).basis();
    let centre = 0.5 * (lo + hi);
    let ty = (p.fov_deg.clamp(1.0, 179.0).to_radians() * 0.5).tan();
    let aspect = p.width.max(1) as f32 / p.height.max(1) as f32;
    let room = (1.0 - 2.0 * margin.clamp(0.0, 0.45)).max(0.1);
    let (tx, ty) = (ty * aspect * room, ty * room);
    // a corner at offset o from the centre sits at depth D + o·f from an eye D behind
    // the centre; it fits where |o·r| ≤ (D + o·f)·tan_x, and likewise up
    let mut dist = 1e-3f32;
    for corner in corners(lo, hi) {
        let o = corner - centre;
        let depth = o.dot(f);
        dist = dist
            .max(o.dot(r).abs() / tx - depth)
            .max(o.dot(u).abs() / ty - depth)
            .max(1e-3 - depth);
    }
    p.camera_target = centre;
    p.camera_position = centre - f * dist;
    p
}

/// Rays a side of the probe renders that [`tighten`] measures the effect's outline by.
const PROBE: u32 = 96;
/// What the probe counts as the effect: pixels at least this opaque.
const PROBE_ALPHA: f32 = 0.01;

/// `p` (framing the visible voxels' box, which faint wisps and the box's corners make
/// loose) re-aimed at what the camera sees: small renders of every snapshot give the
/// outline of their pixels at least [`PROBE_ALPHA`] opaque, and the camera moves in its
/// image plane and along its axis until that outline fills the image but `margin` on
/// each side. Twice, since a perspective outline moves with the eye.
fn tighten(
    p: &RenderParams,
    snaps: &[Snapshot],
    bounds: (Vec3, Vec3),
    margin: f32,
) -> RenderParams {
    let mut p = p.clone();
    let room = (1.0 - 2.0 * margin.clamp(0.0, 0.45)).max(0.1);
    for _ in 0..2 {
        let mut probe = p.clone();
        let aspect = p.width.max(1) as f32 / p.height.max(1) as f32;
        (probe.width, probe.height) = if aspect >= 1.0 {
            (PROBE, ((PROBE as f32 / aspect).round() as u32).max(8))
        } else {
            (((PROBE as f32 * aspect).round() as u32).max(8), PROBE)
        };
        probe.samples = 1;
        let (w, h) = (probe.width as usize, probe.height as usize);
        // the outline in normalised image coordinates, x right and y up in [-1, 1]
        let mut lo = [f32::INFINITY; 2];
        let mut hi = [f32::NEG_INFINITY; 2];
        for s in snaps.iter().filter(|s| s.bounds.is_some()) {
            let passes = render::render_passes(&s.volume(), &probe, false);
            for (i, c) in passes.rgba.iter().enumerate() {
                if c[3] >= PROBE_ALPHA {
                    let x = ((i % w) as f32 + 0.5) / w as f32 * 2.0 - 1.0;
                    let y = 1.0 - ((i / w) as f32 + 0.5) / h as f32 * 2.0;
                    lo = [lo[0].min(x), lo[1].min(y)];
                    hi = [hi[0].max(x), hi[1].max(y)];
                }
            }
        }
        if lo[0] > hi[0] {
            return p;
        }
        // a pixel's half width on each side, so an outline of one pixel is not a point
        let (px, py) = (1.0 / w as f32, 1.0 / h as f32);
        let (cx, cy) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
        let (ex, ey) = (0.5 * (hi[0] - lo[0]) + px, 0.5 * (hi[1] - lo[1]) + py);
        let (f, r, u) = Lens::new(&p).basis();
        let dist = (p.camera_target - p.camera_position).length();
        let ty = (p.fov_deg.clamp(1.0, 179.0).to_radians() * 0.5).tan();
        let tx = ty * aspect;
        let target = p.camera_target + r * (cx * tx * dist) + u * (cy * ty * dist);
        // the eye stays outside the box the gas is in
        let outside = corners(bounds.0, bounds.1)
            .map(|corner| -(corner - target).dot(f))
            .fold(0.0f32, f32::max);
        let want = dist * ex.max(ey) / room;
        let dist = want.max(1.05 * outside).max(1e-3);
        p.camera_target = target;
        p.camera_position = target - f * dist;
    }
    p
}

/// One rendered tile: the renderer's linear passes, and where asked the motion (to the
/// next tile, in tile UV units, v up) and the camera-space normal of each pixel.
#[derive(Debug, Clone)]
pub struct Tile {
    pub passes: Passes,
    pub motion: Vec<[f32; 2]>,
    pub normal: Vec<Vec3>,
}

/// Pixels with at least this alpha carry their own motion and normal; the rest take
/// their neighbours' motion ([`dilate`]).
const COVERED: f32 = 0.02;

/// Renders snapshot `s` with camera `p` (size, samples and framing set), its normals,
/// and its motion over `dt` seconds (0: none) to `next`, the snapshot of the next tile:
/// Heun's step, the mean of `s`'s velocity at a pixel's gas and `next`'s where that
/// carries it, so that an expansion that slows between the tiles is not overshot
/// (without `next`, `s`'s velocity alone).
pub fn render_tile(
    s: &Snapshot,
    next: Option<&Snapshot>,
    p: &RenderParams,
    dt: f32,
    normals: bool,
) -> Tile {
    let passes = render::render_passes(&s.volume(), p, false);
    let lens = Lens::new(p);
    let (w, h) = (p.width as usize, p.height as usize);
    let (fwd, right, up) = lens.basis();
    let hit = |i: usize| {
        let a = passes.rgba[i][3];
        let d = passes.depth[i];
        (a >= COVERED && d < 0.5 * FAR_DEPTH && s.bounds.is_some())
            .then(|| lens.eye() + lens.ray(i % w, i / w) * d)
    };
    let motion: Vec<Option<[f32; 2]>> = if dt > 0.0 {
        (0..w * h)
            .into_par_iter()
            .map(|i| {
                let x = hit(i)?;
                let d1 = s.velocity_at(x) * dt;
                let d = next.map_or(d1, |n| 0.5 * (d1 + n.velocity_at(x + d1) * dt));
                let (a, b) = (lens.project(x)?, lens.project(x + d)?);
                Some([(b.0 - a.0) / w as f32, -(b.1 - a.1) / h as f32])
            })
            .collect()
    } else {
        vec![None; w * h]
    };
    let normal = if normals {
        let e = s.dx;
        (0..w * h)
            .into_par_iter()
            .map(|i| {
                let Some(x) = hit(i) else {
                    return Vec3::Z;
                };
                let g = |a: Vec3| s.extinction_at(x + a * e) - s.extinction_at(x - a * e);
                let n = -Vec3::new(g(Vec3::X), g(Vec3::Y), g(Vec3::Z));
                n.try_normalize()
                    .map_or(Vec3::Z, |n| Vec3::new(n.dot(right), n.dot(up), -n.dot(fwd)))
            })
            .collect()
    } else {
        Vec::new()
    };
    Tile {
        motion: if dt > 0.0 {
            dilate(&motion, w, h, w.max(h).div_ceil(8))
        } else {
            Vec::new()
        },
        passes,
        normal,
    }
}

/// Spreads the known motion vectors `passes` pixels into their unknown surround, each
/// pass giving an unknown pixel the mean of its known 4-neighbours; what stays unknown
/// is 0. In pixel order: the same on any thread count.
fn dilate(v: &[Option<[f32; 2]>], w: usize, h: usize, passes: usize) -> Vec<[f32; 2]> {
    let mut cur = v.to_vec();
    for _ in 0..passes {
        let prev = cur.clone();
        let mut grew = false;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if prev[i].is_some() {
                    continue;
                }
                let mut sum = [0.0f32; 2];
                let mut n = 0;
                let mut add = |j: usize| {
                    if let Some(m) = prev[j] {
                        sum[0] += m[0];
                        sum[1] += m[1];
                        n += 1;
                    }
                };
                if x > 0 {
                    add(i - 1);
                }
                if x + 1 < w {
                    add(i + 1);
                }
                if y > 0 {
                    add(i - w);
                }
                if y + 1 < h {
                    add(i + w);
                }
                if n > 0 {
                    cur[i] = Some([sum[0] / n as f32, sum[1] / n as f32]);
                    grew = true;
                }
            }
        }
        if !grew {
            break;
        }
    }
    cur.into_iter().map(|m| m.unwrap_or([0.0; 2])).collect()
}

/// `f` of the elements of `a` and `b` pairwise.
fn zip_with<T: Copy, U>(a: &[T], b: &[T], f: impl Fn(T, T) -> U) -> Vec<U> {
    a.iter().zip(b).map(|(&x, &y)| f(x, y)).collect()
}

/// `a` and `b` mixed, `b` with weight `t`.
fn mix(a: &Tile, b: &Tile, t: f32) -> Tile {
    let l = |x: f32, y: f32| x + (y - x) * t;
    let lv = |x: Vec3, y: Vec3| x.lerp(y, t);
    let (pa, pb) = (&a.passes, &b.passes);
    Tile {
        passes: Passes {
            width: pa.width,
            height: pa.height,
            rgba: zip_with(&pa.rgba, &pb.rgba, |x, y| {
                std::array::from_fn(|c| l(x[c], y[c]))
            }),
            emission: zip_with(&pa.emission, &pb.emission, lv),
            direct: zip_with(&pa.direct, &pb.direct, lv),
            depth: zip_with(&pa.depth, &pb.depth, f32::min),
        },
        motion: zip_with(&a.motion, &b.motion, |x, y| [l(x[0], y[0]), l(x[1], y[1])]),
        normal: zip_with(&a.normal, &b.normal, |x, y| {
            x.lerp(y, t).try_normalize().unwrap_or(Vec3::Z)
        }),
    }
}

/// The tiles of a looping flipbook: the last `n` frames cross-faded into the first `n`
/// (tile j < n is frame j mixed with frame N − n + j, the later one weighing
/// (n − j)/(n + 1)), so that after the last tile shown (frame N − n − 1) comes, nearly,
/// its own next frame.
pub fn fold_loop(tiles: Vec<Tile>, n: usize) -> Vec<Tile> {
    let total = tiles.len();
    if n == 0 || 2 * n > total {
        return tiles;
    }
    let keep = total - n;
    (0..keep)
        .map(|j| {
            if j < n {
                let late = (n - j) as f32 / (n + 1) as f32;
                mix(&tiles[j], &tiles[keep + j], late)
            } else {
                tiles[j].clone()
            }
        })
        .collect()
}

/// What an engine's motion-vector flipbook shader shows at phase `t` from tile `a`
/// toward the next tile `b`: `a` sampled at uv − mv_a·t ([`warp`]), `b` at
/// uv + mv_b·(1 − t), mixed by t (premultiplied linear RGBA). The shader in the README
/// and docs/pipeline.md does the same.
pub fn play(a: &Tile, b: &Tile, t: f32) -> Vec<[f32; 4]> {
    let (ca, cb) = (warp(a, t), warp(b, t - 1.0));
    ca.iter()
        .zip(&cb)
        .map(|(x, y)| std::array::from_fn(|c| x[c] + (y[c] - x[c]) * t))
        .collect()
}

/// Tile `a` carried `s` of the way along its motion vectors: each pixel at uv takes the
/// tile's colour at uv − s·mv(uv) (bilinear; transparent outside the tile). `s` = 1
/// predicts the next tile from this one alone.
pub fn warp(a: &Tile, s: f32) -> Vec<[f32; 4]> {
    let (w, h) = (a.passes.width as usize, a.passes.height as usize);
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
            let m = a.motion.get(i).copied().unwrap_or([0.0; 2]);
            bilinear(
                &a.passes.rgba,
                w,
                h,
                x - s * m[0] * w as f32,
                y + s * m[1] * h as f32,
            )
        })
        .collect()
}

/// Bilinear lookup of `img` at image point (fx, fy) in pixels; 0 outside.
fn bilinear(img: &[[f32; 4]], w: usize, h: usize, fx: f32, fy: f32) -> [f32; 4] {
    let (gx, gy) = (fx - 0.5, fy - 0.5);
    let (x0, y0) = (gx.floor(), gy.floor());
    let (tx, ty) = (gx - x0, gy - y0);
    let at = |x: f32, y: f32| {
        if x < 0.0 || y < 0.0 || x >= w as f32 || y >= h as f32 {
            [0.0; 4]
        } else {
            img[y as usize * w + x as usize]
        }
    };
    let (a, b, c, d) = (
        at(x0, y0),
        at(x0 + 1.0, y0),
        at(x0, y0 + 1.0),
        at(x0 + 1.0, y0 + 1.0),
    );
    std::array::from_fn(|k| {
        let top = a[k] + (b[k] - a[k]) * tx;
        let bot = c[k] + (d[k] - c[k]) * tx;
        top + (bot - top) * ty
    })
}

/// Mean absolute difference of two premultiplied RGBA images, over channels and pixels.
pub fn difference(a: &[[f32; 4]], b: &[[f32; 4]]) -> f32 {
    let s: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (0..4).map(|c| f64::from((x[c] - y[c]).abs())).sum::<f64>())
        .sum();
    (s / (4 * a.len().max(1)) as f64) as f32
}

/// A flipbook's tiles from its snapshots: the camera fitted to the union of their
/// visible bounds, each tile rendered with its motion to the next snapshot (over the
/// frames between them, `frame_time` seconds a frame), the loop folded.
pub fn tiles(
    fb: &FlipbookOutput,
    snaps: &[Snapshot],
    frame_time: f32,
) -> (RenderParams, Vec<Tile>) {
    let mut p = fb.render.clone();
    (p.width, p.height, p.samples, p.ground) = (fb.tile.0, fb.tile.1, fb.samples, false);
    // tiles are sharp: the engine blends between them by the motion vectors
    (p.aperture, p.shutter) = (0.0, 0.0);
    let bounds = snaps
        .iter()
        .filter_map(|s| s.bounds)
        .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
    if let Some((lo, hi)) = bounds {
        p = frame_camera(&p, lo, hi, 0.0);
        p = tighten(&p, snaps, (lo, hi), fb.margin);
    }
    let dt = if fb.motion {
        fb.step.max(1) as f32 * frame_time
    } else {
        0.0
    };
    let tiles = snaps
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let mut q = s.render.clone();
            (q.width, q.height, q.samples, q.ground) = (p.width, p.height, p.samples, false);
            (q.camera_position, q.camera_target) = (p.camera_position, p.camera_target);
            (q.aperture, q.shutter) = (0.0, 0.0);
            render_tile(s, snaps.get(k + 1), &q, dt, fb.normals)
        })
        .collect();
    (p, fold_loop(tiles, fb.loop_frames as usize))
}

/// The tiles laid out in the atlas: its passes, motion vectors and normals. Tile 0 is
/// the top left; rows fill left to right, top to bottom (Unity's, Unreal's and
/// Houdini's order).
fn assemble(fb: &FlipbookOutput, tiles: &[Tile]) -> (Passes, Vec<[f32; 2]>, Vec<Vec3>) {
    let (tw, th) = (fb.tile.0 as usize, fb.tile.1 as usize);
    let cols = fb.columns as usize;
    let (aw, ah) = (tw * cols, th * fb.rows as usize);
    // pixel (x, y) of tile k lands at this atlas index
    let place = |k: usize, i: usize| ((k / cols) * th + i / tw) * aw + (k % cols) * tw + i % tw;
    let mut atlas = Passes {
        width: aw as u32,
        height: ah as u32,
        rgba: vec![[0.0; 4]; aw * ah],
        emission: vec![Vec3::ZERO; aw * ah],
        direct: vec![Vec3::ZERO; aw * ah],
        depth: vec![FAR_DEPTH; aw * ah],
    };
    let mut motion = vec![[0.0f32; 2]; aw * ah];
    let mut normal = vec![Vec3::Z; aw * ah];
    for (k, t) in tiles.iter().enumerate() {
        for i in 0..tw * th {
            let a = place(k, i);
            atlas.rgba[a] = t.passes.rgba[i];
            atlas.emission[a] = t.passes.emission[i];
            atlas.direct[a] = t.passes.direct[i];
            atlas.depth[a] = t.passes.depth[i];
            if let Some(&m) = t.motion.get(i) {
                motion[a] = m;
            }
            if let Some(&n) = t.normal.get(i) {
                normal[a] = n;
            }
        }
    }
    (atlas, motion, normal)
}

/// The files of a flipbook, written atomically under `dir/flipbooks/`; returns them.
pub fn write(
    fb: &FlipbookOutput,
    snaps: &[Snapshot],
    frame_time: f32,
    dir: &Path,
) -> std::io::Result<Vec<PathBuf>> {
    let (camera, tiles) = tiles(fb, snaps, frame_time);
    let (tw, th) = (fb.tile.0 as usize, fb.tile.1 as usize);
    let (cols, rows) = (fb.columns as usize, fb.rows as usize);
    let (aw, ah) = (tw * cols, th * rows);
    let (atlas, motion, normal) = assemble(fb, &tiles);
    let fdir = dir.join("flipbooks");
    std::fs::create_dir_all(&fdir)?;
    let file = |suffix: &str, ext: &str| fdir.join(format!("{}{suffix}.{ext}", fb.name));
    let mut written = Vec::new();
    let mut put = |path: PathBuf, bytes: Vec<u8>| -> std::io::Result<()> {
        crate::export::atomic_write(&path, &bytes)?;
        written.push(path);
        Ok(())
    };
    let colour = if fb.exr {
        let p = file("", "exr");
        put(p.clone(), crate::export::exr_bytes(&atlas, true)?)?;
        p
    } else {
        let p = file("", "png");
        put(
            p.clone(),
            png_rgba(aw, ah, &colour_bytes(&atlas.rgba, fb.premultiplied))?,
        )?;
        p
    };
    let scale = motion
        .iter()
        .flat_map(|m| [m[0].abs(), m[1].abs()])
        .fold(0.0f32, f32::max)
        .max(1e-6);
    let mut meta = json!({
        "name": fb.name,
        "generator": concat!("gasfx ", env!("CARGO_PKG_VERSION")),
        "image": file_name(&colour),
        "columns": cols,
        "rows": rows,
        "tile_width": tw,
        "tile_height": th,
        "tiles": tiles.len(),
        "order": "row-major from the top left tile",
        "frames": fb.frames().iter().take(tiles.len()).collect::<Vec<_>>(),
        "frame_step": fb.step,
        "fps": if fb.step > 0 && frame_time > 0.0 { 1.0 / (f64::from(frame_time) * fb.step as f64) } else { 0.0 },
        "loop_frames": fb.loop_frames,
        "color_space": if fb.exr { "linear" } else { "sRGB" },
        "alpha": if fb.exr || fb.premultiplied { "premultiplied" } else { "straight" },
        "camera": {
            "position": camera.camera_position.to_array(),
            "target": camera.camera_target.to_array(),
            "fov_deg": camera.fov_deg,
        },
    });
    if fb.motion {
        let p = file("_motion", "png");
        let enc = |v: f32| ((0.5 + 0.5 * v / scale).clamp(0.0, 1.0) * 255.0).round() as u8;
        let bytes: Vec<u8> = motion
            .iter()
            .flat_map(|m| [enc(m[0]), enc(m[1]), 0])
            .collect();
        put(p.clone(), png_rgb(aw, ah, &bytes)?)?;
        meta["motion"] = json!({
            "image": file_name(&p),
            "encoding": "RG = 0.5 + 0.5 * motion / scale, linear (import without sRGB)",
            "scale": scale,
            "units": "tile widths (u, to the right) and tile heights (v, up) that the gas at a pixel moves from this tile to the next",
            "decode": "motion = (rg * 2 - 1) * scale",
        });
    }
    if fb.emissive {
        let p = file("_emissive", "png");
        let bytes: Vec<u8> = atlas
            .emission
            .iter()
            .flat_map(|&e| render::encode(e))
            .collect();
        put(p.clone(), png_rgb(aw, ah, &bytes)?)?;
        meta["emissive"] = json!({"image": file_name(&p), "color_space": "sRGB (tone-mapped, as the colour atlas)"});
    }
    if fb.normals {
        let p = file("_normal", "png");
        let enc = |v: f32| ((0.5 + 0.5 * v).clamp(0.0, 1.0) * 255.0).round() as u8;
        let bytes: Vec<u8> = normal
            .iter()
            .flat_map(|n| [enc(n.x), enc(n.y), enc(n.z)])
            .collect();
        put(p.clone(), png_rgb(aw, ah, &bytes)?)?;
        meta["normal"] = json!({"image": file_name(&p), "encoding": "camera space, x right, y up, z toward the viewer; RGB = 0.5 + 0.5 * n, linear"});
    }
    let text = serde_json::to_string_pretty(&meta).map_err(std::io::Error::other)?;
    put(file("", "json"), text.into_bytes())?;
    Ok(written)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map_or(String::new(), |n| n.to_string_lossy().into_owned())
}

/// Premultiplied linear RGBA → 8-bit sRGB RGBA, tone-mapped as the renderer's PNGs: the
/// straight colour is encoded, then (premultiplied) scaled by the coverage.
fn colour_bytes(rgba: &[[f32; 4]], premultiplied: bool) -> Vec<u8> {
    rgba.iter()
        .flat_map(|c| {
            let a = c[3].clamp(0.0, 1.0);
            let straight = if a > 1e-4 {
                Vec3::new(c[0], c[1], c[2]) / a
            } else {
                Vec3::ZERO
            };
            let mut e = render::encode(straight);
            if premultiplied {
                e = e.map(|v| (f32::from(v) * a).round() as u8);
            }
            [e[0], e[1], e[2], (a * 255.0).round() as u8]
        })
        .collect()
}

fn png_rgba(w: usize, h: usize, bytes: &[u8]) -> std::io::Result<Vec<u8>> {
    let img = image::RgbaImage::from_raw(w as u32, h as u32, bytes.to_vec())
        .ok_or_else(|| std::io::Error::other("flipbook atlas size"))?;
    encode_png(&image::DynamicImage::ImageRgba8(img))
}

fn png_rgb(w: usize, h: usize, bytes: &[u8]) -> std::io::Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(w as u32, h as u32, bytes.to_vec())
        .ok_or_else(|| std::io::Error::other("flipbook atlas size"))?;
    encode_png(&image::DynamicImage::ImageRgb8(img))
}

fn encode_png(img: &image::DynamicImage) -> std::io::Result<Vec<u8>> {
    let mut buf = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut buf), image::ImageFormat::Png)
        .map_err(std::io::Error::other)?;
    Ok(buf)
}

/// A flipbook written: its files, its tiles and the seconds its rendering and writing took.
#[derive(Debug, Clone)]
pub struct Written {
    pub files: Vec<PathBuf>,
    pub tiles: usize,
    pub seconds: f64,
}

/// The flipbooks of a job: the snapshots each still waits for, written once complete.
#[derive(Debug, Default)]
pub struct Flipbooks {
    books: Vec<Book>,
}

#[derive(Debug)]
struct Book {
    out: FlipbookOutput,
    snaps: BTreeMap<i64, Snapshot>,
    done: bool,
}

impl Flipbooks {
    pub fn new(outs: &[FlipbookOutput]) -> Self {
        Self {
            books: outs
                .iter()
                .map(|o| Book {
                    out: o.clone(),
                    snaps: BTreeMap::new(),
                    done: false,
                })
                .collect(),
        }
    }

    /// Whether some flipbook not yet written wants frame `frame`.
    pub fn wants(&self, frame: i64) -> bool {
        self.books
            .iter()
            .any(|b| !b.done && b.out.frames().contains(&frame))
    }

    /// Keeps the executor's current frame for every flipbook that wants it (the
    /// flipbook's parameters as the executor's schedule has them now).
    pub fn capture(&mut self, exec: &Executor) {
        let frame = exec.frame();
        for b in self.books.iter_mut().filter(|b| !b.done) {
            if !b.out.frames().contains(&frame) {
                continue;
            }
            let now = exec
                .schedule
                .flipbooks
                .iter()
                .find(|f| f.node == b.out.node)
                .unwrap_or(&b.out);
            b.snaps.insert(frame, Snapshot::take(exec, now));
        }
    }

    /// Writes every flipbook whose frames are all in, under `dir`.
    pub fn write_ready(&mut self, dir: &Path, frame_time: f32) -> std::io::Result<Vec<Written>> {
        let mut done = Vec::new();
        for b in self.books.iter_mut().filter(|b| !b.done) {
            if b.out.frames().iter().all(|f| b.snaps.contains_key(f)) {
                let t = std::time::Instant::now();
                let snaps: Vec<Snapshot> = std::mem::take(&mut b.snaps).into_values().collect();
                let files = write(&b.out, &snaps, frame_time, dir)?;
                done.push(Written {
                    files,
                    tiles: b.out.tiles(),
                    seconds: t.elapsed().as_secs_f64(),
                });
                b.done = true;
            }
        }
        Ok(done)
    }

    /// What the job leaves unwritten: one line per flipbook still missing frames.
    pub fn unfinished(&self) -> Vec<String> {
        self.books
            .iter()
            .filter(|b| !b.done)
            .map(|b| {
                let missing: Vec<i64> = b
                    .out
                    .frames()
                    .into_iter()
                    .filter(|f| !b.snaps.contains_key(f))
                    .collect();
                format!(
                    "flipbook `{}` (frames {}-{} every {}): frames {} were not rendered by this run; run a range that covers them",
                    b.out.name,
                    b.out.first,
                    b.out.last,
                    b.out.step,
                    span(&missing)
                )
            })
            .collect()
    }
}

/// `[3, 5, 7]` as "3, 5, 7", a long list shortened.
fn span(f: &[i64]) -> String {
    match f {
        [] => String::new(),
        [a] => a.to_string(),
        _ if f.len() <= 6 => f.iter().map(i64::to_string).collect::<Vec<_>>().join(", "),
        [a, .., b] => format!("{a}..{b} ({} frames)", f.len()),
    }
}
