//! CPU volume ray-marcher: turns one frame's smoke, temperature and solids into an sRGB image.

use crate::sim::Dims;
use glam::Vec3;
use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A read-only view of one frame's volume.
pub struct Volume<'a> {
    pub dims: Dims,
    /// Cell size, metres.
    pub dx: f32,
    /// World position of the domain's min corner.
    pub origin: Vec3,
    /// Merged smoke density, len = dims.len().
    pub density: &'a [f32],
    /// Kelvin above ambient, for emission.
    pub temperature: Option<&'a [f32]>,
    /// 1 = solid obstacle cell, drawn as a grey surface.
    pub solid: Option<&'a [u8]>,
}

/// How to light, shade and photograph a volume. Colours are linear RGB.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderParams {
    /// Image width in pixels. Default 320.
    pub width: u32,
    /// Image height in pixels. Default 240.
    pub height: u32,
    /// Eye position, metres. Default (0.5, 0.65, 3.2): in front (+z) of a 1 m cube at the origin.
    pub camera_position: Vec3,
    /// Point looked at, metres. Default (0.5, 0.5, 0.5); see [`RenderParams::framed`].
    pub camera_target: Vec3,
    /// Vertical field of view, degrees (clamped to 1..179). Default 35.
    pub fov_deg: f32,
    /// Direction toward the (directional) light, normalised on use. Default (-0.5, 1, 0.6):
    /// upper left, in front.
    pub light_direction: Vec3,
    /// Default (1, 0.96, 0.9), a warm white.
    pub light_color: Vec3,
    /// Irradiance multiplier of the light. Default 1.5.
    pub light_intensity: f32,
    /// Unshadowed sky light on smoke and surfaces as a fraction of the key light
    /// (light_color × light_intensity × ambient). Default 0.3.
    pub ambient: f32,
    /// Extinction coefficient per unit density per metre. Default 8.
    pub density_scale: f32,
    /// Single-scattering albedo, 0..1. Default 0.9.
    pub albedo: f32,
    /// Tint of the scattered light. Default (0.92, 0.92, 0.95).
    pub smoke_color: Vec3,
    /// Emitted radiance per metre of gas at `emission_temperature` (0 = off). Default 0.
    pub emission: f32,
    /// Temperature above ambient (K) that maps to the hottest, yellow-white colour. Default 1000.
    pub emission_temperature: f32,
    /// Draw a ground plane at y = origin.y that receives the volume's shadow. Default true.
    pub ground: bool,
    /// Default (0.2, 0.19, 0.17).
    pub ground_color: Vec3,
    /// Backdrop straight up. Default (0.15, 0.3, 0.65).
    pub background_top: Vec3,
    /// Backdrop straight down. Default (0.55, 0.6, 0.7).
    pub background_bottom: Vec3,
    /// Ray-march step as a fraction of dx (clamped to ≥ 0.05). Default 0.75.
    pub step: f32,
    /// Multiplies radiance before the filmic tone map. Default 1.
    pub exposure: f32,
}

impl Default for RenderParams {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            camera_position: Vec3::new(0.5, 0.65, 3.2),
            camera_target: Vec3::splat(0.5),
            fov_deg: 35.0,
            light_direction: Vec3::new(-0.5, 1.0, 0.6),
            light_color: Vec3::new(1.0, 0.96, 0.9),
            light_intensity: 1.5,
            ambient: 0.3,
            density_scale: 8.0,
            albedo: 0.9,
            smoke_color: Vec3::new(0.92, 0.92, 0.95),
            emission: 0.0,
            emission_temperature: 1000.0,
            ground: true,
            ground_color: Vec3::new(0.2, 0.19, 0.17),
            background_top: Vec3::new(0.15, 0.3, 0.65),
            background_bottom: Vec3::new(0.55, 0.6, 0.7),
            step: 0.75,
            exposure: 1.0,
        }
    }
}

impl RenderParams {
    /// These parameters with the camera moved to look at `vol`'s centre from the front
    /// (+z), slightly above, far enough back that the whole box fits the field of view.
    pub fn framed(mut self, vol: &Volume) -> Self {
        let ext = extent(vol.dims, vol.dx);
        let centre = vol.origin + 0.5 * ext;
        let half_tan = (self.fov_deg.clamp(1.0, 179.0).to_radians() * 0.5).tan();
        let aspect = self.width.max(1) as f32 / self.height.max(1) as f32;
        let fit = (0.5 * ext.y / half_tan).max(0.5 * ext.x / (half_tan * aspect));
        self.camera_target = centre;
        self.camera_position = centre + Vec3::new(0.0, 0.15 * ext.y, 1.25 * fit + 0.5 * ext.z);
        self
    }
}

/// Forward lobe of the Henyey–Greenstein phase function; smoke scatters mildly forward.
const HG_G: f32 = 0.25;
/// Side of an empty-space-skipping block, cells.
const BLOCK: usize = 8;
/// The shadow volume never exceeds this many cells per axis, which bounds its cost.
const MAX_SHADOW_RES: usize = 64;
/// A block whose optical depth (or emitted radiance) across its diagonal is below this is
/// skipped: the error it can cause is far below one 8-bit level.
const SKIP_EPS: f32 = 2e-5;
/// Light marches stop once this optical depth is reached (transmittance < 1e-5).
const TAU_MAX: f32 = 11.5;
/// Camera marches stop once this little of the background remains visible.
const T_MIN: f32 = 1e-4;
const SOLID_ALBEDO: f32 = 0.5;

/// Renders the volume to an 8-bit sRGB image (row-major RGB, top row first).
pub fn render(vol: &Volume, p: &RenderParams) -> RgbImage {
    let mut img = RgbImage::new(p.width, p.height);
    if p.width == 0 || p.height == 0 {
        return img;
    }
    let scene = Scene::new(vol, p);
    let cam = Camera::new(p);
    let row_len = p.width as usize * 3;
    img.par_chunks_mut(row_len)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, px) in row.chunks_exact_mut(3).enumerate() {
                let c = scene.radiance(cam.pos, cam.ray(x as u32, y as u32), pixel_jitter(x, y));
                px.copy_from_slice(&encode(c * p.exposure));
            }
        });
    img
}

/// Light transmittance from each cell centre toward the light (a "shadow volume"), at
/// reduced resolution for speed. Exposed for tests and reuse by render().
///
/// Coarse cell (I, J, K) covers fine cells I·divisor .. (I+1)·divisor along each axis and
/// is centred at origin + (I + 0.5)·divisor·dx. The march goes through the block-averaged
/// density, which is the right prefilter for the coarse step.
pub fn transmittance_volume(vol: &Volume, p: &RenderParams, divisor: usize) -> (Dims, Vec<f32>) {
    let div = divisor.max(1);
    let d = vol.dims;
    let cd = Dims::new(d.nx.div_ceil(div), d.ny.div_ceil(div), d.nz.div_ceil(div));
    if !valid(vol) {
        return (cd, vec![1.0; cd.len()]);
    }
    (cd, Coarse::new(vol, p, div).transmittance(light_dir(p)))
}

fn valid(vol: &Volume) -> bool {
    !vol.dims.is_empty()
        && vol.dx > 0.0
        && vol.dx.is_finite()
        && vol.density.len() >= vol.dims.len()
}

fn extent(d: Dims, dx: f32) -> Vec3 {
    Vec3::new(d.nx as f32, d.ny as f32, d.nz as f32) * dx
}

fn light_dir(p: &RenderParams) -> Vec3 {
    p.light_direction.try_normalize().unwrap_or(Vec3::Y)
}

/// A cell-centred scalar field with clamped trilinear lookups.
#[derive(Clone, Copy)]
struct Field<'a> {
    dims: Dims,
    data: &'a [f32],
}

impl Field<'_> {
    /// `g` is in cell-centre units (cell i's centre is at i). Clamping makes the edge cells
    /// extend to the domain faces; callers never sample outside the domain.
    #[inline(always)]
    fn sample(&self, g: Vec3) -> f32 {
        let d = self.dims;
        let top = Vec3::new(d.nx as f32, d.ny as f32, d.nz as f32) - 1.0;
        // max() before min() also maps a NaN coordinate to 0, keeping the index in range.
        let g = g.max(Vec3::ZERO).min(top);
        let (i, j, k) = (g.x as usize, g.y as usize, g.z as usize);
        let f = g - Vec3::new(i as f32, j as f32, k as f32);
        let si = usize::from(i + 1 < d.nx);
        let sj = if j + 1 < d.ny { d.nx } else { 0 };
        let sk = if k + 1 < d.nz { d.slab() } else { 0 };
        let b = d.idx(i, j, k);
        let a = &self.data[b..=b + si + sj + sk];
        let lx = |o: usize| a[o] + (a[o + si] - a[o]) * f.x;
        let y0 = lx(0) + (lx(sj) - lx(0)) * f.y;
        let y1 = lx(sk) + (lx(sk + sj) - lx(sk)) * f.y;
        y0 + (y1 - y0) * f.z
    }
}

/// Ray against an axis-aligned box: (t_enter, t_exit, axis of the entered face), or None
/// when the ray misses or the box is entirely behind the origin.
fn ray_box(ro: Vec3, rd: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32, usize)> {
    let (mut t0, mut t1, mut axis) = (f32::NEG_INFINITY, f32::INFINITY, 0);
    for a in 0..3 {
        // An axis-parallel ray would give 0·∞ = NaN on a face plane; test the slab directly.
        if rd[a].abs() < 1e-12 {
            if ro[a] < lo[a] || ro[a] > hi[a] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / rd[a];
        let (ta, tb) = ((lo[a] - ro[a]) * inv, (hi[a] - ro[a]) * inv);
        let (tn, tf) = (ta.min(tb), ta.max(tb));
        if tn > t0 {
            t0 = tn;
            axis = a;
        }
        t1 = t1.min(tf);
    }
    (t1 >= t0.max(0.0)).then_some((t0, t1, axis))
}

/// The block-averaged density that light (shadow) rays march through.
struct Coarse {
    dims: Dims,
    data: Vec<f32>,
    origin: Vec3,
    cdx: f32,
    /// World bounds of the non-zero coarse cells (grown by the trilinear support), clipped
    /// to the domain; None when there is nothing to cast a shadow.
    bounds: Option<(Vec3, Vec3)>,
    sigma: f32,
    h: f32,
}

impl Coarse {
    fn new(vol: &Volume, p: &RenderParams, div: usize) -> Self {
        let d = vol.dims;
        let cd = Dims::new(d.nx.div_ceil(div), d.ny.div_ceil(div), d.nz.div_ceil(div));
        let data: Vec<f32> = (0..cd.len())
            .into_par_iter()
            .map(|c| {
                let (ci, cj, ck) = cd.ijk(c);
                let (mut sum, mut n) = (0.0f32, 0u32);
                for k in ck * div..((ck + 1) * div).min(d.nz) {
                    for j in cj * div..((cj + 1) * div).min(d.ny) {
                        for i in ci * div..((ci + 1) * div).min(d.nx) {
                            sum += vol.density[d.idx(i, j, k)].max(0.0);
                            n += 1;
                        }
                    }
                }
                sum / n.max(1) as f32
            })
            .collect();
        let cdx = vol.dx * div as f32;
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        for (c, _) in data.iter().enumerate().filter(|(_, v)| **v > 0.0) {
            let (i, j, k) = cd.ijk(c);
            for (a, v) in [i, j, k].into_iter().enumerate() {
                lo[a] = lo[a].min(v);
                hi[a] = hi[a].max(v);
            }
        }
        let box_hi = vol.origin + extent(d, vol.dx);
        let bounds = (lo[0] != usize::MAX).then(|| {
            let l = Vec3::new(lo[0] as f32, lo[1] as f32, lo[2] as f32) - 0.5;
            let h = Vec3::new(hi[0] as f32, hi[1] as f32, hi[2] as f32) + 1.5;
            (
                (vol.origin + l * cdx).max(vol.origin),
                (vol.origin + h * cdx).min(box_hi),
            )
        });
        Self {
            dims: cd,
            data,
            origin: vol.origin,
            cdx,
            bounds,
            sigma: p.density_scale.max(0.0),
            // The coarse data is already low-passed to cdx; finer light steps buy nothing.
            h: cdx,
        }
    }

    /// exp(−optical depth) toward the light from every coarse cell centre.
    fn transmittance(&self, light: Vec3) -> Vec<f32> {
        let cd = self.dims;
        (0..cd.len())
            .into_par_iter()
            .map(|c| {
                let (i, j, k) = cd.ijk(c);
                let centre = Vec3::new(i as f32, j as f32, k as f32) + 0.5;
                (-self.optical_depth(self.origin + centre * self.cdx, light)).exp()
            })
            .collect()
    }

    /// Optical depth from `p0` to the light along `l`, midpoint rule on a fixed step.
    fn optical_depth(&self, p0: Vec3, l: Vec3) -> f32 {
        let Some((lo, hi)) = self.bounds else {
            return 0.0;
        };
        let Some((t0, t1, _)) = ray_box(p0, l, lo, hi) else {
            return 0.0;
        };
        let f = Field {
            dims: self.dims,
            data: &self.data,
        };
        let (mut t, mut tau) = (t0.max(0.0), 0.0);
        while t < t1 && tau < TAU_MAX {
            let seg = self.h.min(t1 - t);
            let g = (p0 + l * (t + 0.5 * seg) - self.origin) / self.cdx - 0.5;
            tau += self.sigma * f.sample(g) * seg;
            t += seg;
        }
        tau
    }
}

struct Camera {
    pos: Vec3,
    fwd: Vec3,
    right: Vec3,
    up: Vec3,
    tx: f32,
    ty: f32,
    w: f32,
    h: f32,
}

impl Camera {
    fn new(p: &RenderParams) -> Self {
        let fwd = (p.camera_target - p.camera_position)
            .try_normalize()
            .unwrap_or(Vec3::NEG_Z);
        // Looking straight up or down leaves "right" undefined; any horizontal axis will do.
        let right = fwd.cross(Vec3::Y).try_normalize().unwrap_or(Vec3::X);
        let ty = (p.fov_deg.clamp(1.0, 179.0).to_radians() * 0.5).tan();
        let (w, h) = (p.width.max(1) as f32, p.height.max(1) as f32);
        Self {
            pos: p.camera_position,
            fwd,
            right,
            up: right.cross(fwd),
            tx: ty * w / h,
            ty,
            w,
            h,
        }
    }
    fn ray(&self, x: u32, y: u32) -> Vec3 {
        let sx = ((x as f32 + 0.5) / self.w * 2.0 - 1.0) * self.tx;
        let sy = (1.0 - (y as f32 + 0.5) / self.h * 2.0) * self.ty;
        (self.fwd + self.right * sx + self.up * sy).normalize()
    }
}

/// Per-pixel sample offset in (0, 1): decorrelates the march between pixels, turning
/// slicing artefacts into fine noise, and depends only on the pixel, so it is deterministic.
fn pixel_jitter(x: usize, y: usize) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x9E37_79B1) ^ (y as u32).wrapping_mul(0x85EB_CA77);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297A_2D39);
    h ^= h >> 15;
    ((h >> 8) as f32 + 0.5) / (1u32 << 24) as f32
}

fn henyey_greenstein(cos: f32) -> f32 {
    // Normalised to a sphere average of 1, so g = 0 reduces to the plain isotropic case.
    let g2 = HG_G * HG_G;
    let d = (1.0 + g2 - 2.0 * HG_G * cos).max(1e-6);
    (1.0 - g2) / (d * d.sqrt())
}

/// Blackbody-like emission at `x` = temperature / emission_temperature: intensity rises as
/// x⁴ (Stefan–Boltzmann), the colour goes dark red → orange → yellow-white.
fn blackbody(x: f32) -> Vec3 {
    let x = x.clamp(0.0, 1.5);
    let s = |a: f32, b: f32| {
        let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    Vec3::new(1.0, 0.05 + 0.8 * s(0.2, 1.0), 0.75 * s(0.6, 1.3)) * (x * x * x * x)
}

/// Exposure-scaled linear radiance → 8-bit sRGB via the Narkowicz ACES filmic curve.
fn encode(c: Vec3) -> [u8; 3] {
    let f = |x: f32| {
        let x = x.max(0.0);
        let y = ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0);
        let s = if y <= 0.003_130_8 {
            12.92 * y
        } else {
            1.055 * y.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0 + 0.5) as u8
    };
    [f(c.x), f(c.y), f(c.z)]
}

/// The volume prepared for marching: validated slices, skip blocks, shadows.
struct Prepared<'a> {
    dims: Dims,
    dx: f32,
    origin: Vec3,
    hi: Vec3,
    density: Field<'a>,
    temperature: Option<Field<'a>>,
    solid: Option<&'a [u8]>,
    /// Per BLOCK³ block: may a sample inside it see non-negligible gas?
    occ: Vec<bool>,
    bdims: Dims,
    occ_bounds: Option<(Vec3, Vec3)>,
    solid_bounds: Option<(Vec3, Vec3)>,
    coarse: Coarse,
    shadow: Vec<f32>,
    ground_shadow: Option<GroundShadow>,
}

/// Transmittance toward the light from points of the ground plane, on a 2D lattice over the
/// area where the volume can cast a shadow at all; a ground pixel then costs one bilinear
/// lookup instead of a march of its own.
struct GroundShadow {
    lo: (f32, f32),
    cell: f32,
    n: (usize, usize),
    data: Vec<f32>,
}

impl GroundShadow {
    fn new(c: &Coarse, light: Vec3, y: f32) -> Option<Self> {
        let (blo, bhi) = c.bounds?;
        if light.y < 1e-3 {
            return None;
        }
        // A ground point is shadowed only if its light ray meets the gas bounds, i.e. it is
        // a projection of the box along the light, inside the hull of the projected corners.
        let (mut lo, mut hi) = (
            (f32::INFINITY, f32::INFINITY),
            (f32::NEG_INFINITY, f32::NEG_INFINITY),
        );
        for k in 0..8 {
            let corner = Vec3::select(
                glam::BVec3::new(k & 1 != 0, k & 2 != 0, k & 4 != 0),
                bhi,
                blo,
            );
            let q = corner - light * ((corner.y - y) / light.y);
            lo = (lo.0.min(q.x), lo.1.min(q.z));
            hi = (hi.0.max(q.x), hi.1.max(q.z));
        }
        // Grazing light stretches the area; the node cap keeps the cost bounded.
        let span = (hi.0 - lo.0).max(hi.1 - lo.1);
        let cell = c.cdx.max(span / 511.0);
        let n = (
            ((hi.0 - lo.0) / cell).ceil() as usize + 2,
            ((hi.1 - lo.1) / cell).ceil() as usize + 2,
        );
        let data = (0..n.0 * n.1)
            .into_par_iter()
            .map(|q| {
                let p = Vec3::new(
                    lo.0 + (q % n.0) as f32 * cell,
                    y,
                    lo.1 + (q / n.0) as f32 * cell,
                );
                (-c.optical_depth(p, light)).exp()
            })
            .collect();
        Some(Self { lo, cell, n, data })
    }

    fn at(&self, p: Vec3) -> f32 {
        let (u, w) = ((p.x - self.lo.0) / self.cell, (p.z - self.lo.1) / self.cell);
        if !(u >= 0.0 && w >= 0.0 && u < (self.n.0 - 1) as f32 && w < (self.n.1 - 1) as f32) {
            return 1.0;
        }
        let (i, j) = (u as usize, w as usize);
        let (fu, fw) = (u - i as f32, w - j as f32);
        let at = |a: usize, b: usize| self.data[a + self.n.0 * b];
        let r0 = at(i, j) + (at(i + 1, j) - at(i, j)) * fu;
        let r1 = at(i, j + 1) + (at(i + 1, j + 1) - at(i, j + 1)) * fu;
        r0 + (r1 - r0) * fw
    }
}

struct Scene<'a> {
    p: &'a RenderParams,
    light: Vec3,
    light_rad: Vec3,
    amb_rad: Vec3,
    /// Largest side of the domain, metres: sets the checker size and the ground fade.
    size: f32,
    vol: Option<Prepared<'a>>,
}

impl<'a> Scene<'a> {
    fn new(vol: &Volume<'a>, p: &'a RenderParams) -> Self {
        let light_rad = p.light_color * p.light_intensity;
        let size = extent(vol.dims, vol.dx).max_element();
        let mut s = Self {
            p,
            light: light_dir(p),
            light_rad,
            amb_rad: light_rad * p.ambient,
            size: if size.is_finite() && size > 0.0 {
                size
            } else {
                1.0
            },
            vol: None,
        };
        if valid(vol) {
            s.vol = Some(Prepared::new(vol, p));
        }
        s
    }

    fn background(&self, rd: Vec3) -> Vec3 {
        let t = (rd.y * 0.5 + 0.5).clamp(0.0, 1.0);
        self.p.background_bottom.lerp(self.p.background_top, t)
    }

    /// Linear radiance arriving at `ro` from direction `rd`.
    fn radiance(&self, ro: Vec3, rd: Vec3, jitter: f32) -> Vec3 {
        let p = self.p;
        let ground_y = self.vol.as_ref().map_or(0.0, |v| v.origin.y);
        let mut far = self.background(rd);
        let mut t_far = f32::INFINITY;
        if p.ground && rd.y < 0.0 && ro.y > ground_y {
            t_far = (ground_y - ro.y) / rd.y;
            far = self.ground(ro + rd * t_far, t_far, rd);
        }
        let Some(v) = &self.vol else { return far };
        let Some((t0, t1, axis)) = ray_box(ro, rd, v.origin, v.hi) else {
            return far;
        };
        let (t0, mut t1) = (t0.max(0.0), t1.min(t_far));
        if let Some((ts, n)) = v.first_solid(ro, rd, t0, t1, axis) {
            t1 = ts;
            far = self.solid(ro + rd * ts, n);
        }
        let Some((lo, hi)) = v.occ_bounds else {
            return far;
        };
        let Some((a, b, _)) = ray_box(ro, rd, lo, hi) else {
            return far;
        };
        let (l, t) = self.march(v, ro, rd, t0.max(a), t1.min(b), jitter);
        l + far * t
    }

    /// Single scattering plus emission between t0 and t1: (radiance, transmittance).
    fn march(
        &self,
        v: &Prepared,
        ro: Vec3,
        rd: Vec3,
        t0: f32,
        t1: f32,
        jitter: f32,
    ) -> (Vec3, f32) {
        let p = self.p;
        let h = p.step.max(0.05) * v.dx;
        let phase = henyey_greenstein(rd.dot(self.light));
        let scatter = p.smoke_color * p.albedo * p.density_scale.max(0.0);
        let (light, amb) = (self.light_rad * phase, self.amb_rad);
        let inv_te = 1.0 / p.emission_temperature.max(1e-6);
        // Sample positions in fine and coarse cell-centre units, linear in t.
        let (g0, gd) = ((ro - v.origin) / v.dx - 0.5, rd / v.dx);
        let (s0, sd) = ((ro - v.origin) / v.coarse.cdx - 0.5, rd / v.coarse.cdx);
        let shadow = Field {
            dims: v.coarse.dims,
            data: &v.shadow,
        };
        let block_w = BLOCK as f32 * v.dx;
        let (mut l, mut trans, mut t) = (Vec3::ZERO, 1.0f32, t0);
        // Where the ray leaves the occupied block it is in; the block test is only redone then.
        let mut block_end = f32::NEG_INFINITY;
        while t < t1 && trans > T_MIN {
            if t >= block_end {
                let g = (ro + rd * t - v.origin) / v.dx;
                let bd = v.bdims;
                let b = (g / BLOCK as f32).floor().clamp(
                    Vec3::ZERO,
                    Vec3::new(bd.nx as f32, bd.ny as f32, bd.nz as f32) - 1.0,
                );
                let lo = v.origin + b * block_w;
                let exit = ray_box(ro, rd, lo, lo + block_w).map_or(t + h, |r| r.1);
                if !v.occ[bd.idx(b.x as usize, b.y as usize, b.z as usize)] {
                    // The nudge guarantees progress when t sits exactly on a block face.
                    t = exit.max(t) + 1e-4 * v.dx;
                    continue;
                }
                block_end = exit.max(t + 1e-4 * v.dx);
            }
            let seg = h.min(t1 - t);
            let ts = t + jitter * seg;
            t += seg;
            let gc = g0 + gd * ts;
            let rho = v.density.sample(gc).max(0.0);
            let emit = match v.temperature {
                Some(tf) => blackbody(tf.sample(gc) * inv_te) * p.emission,
                None => Vec3::ZERO,
            };
            let sigma = p.density_scale.max(0.0) * rho;
            if sigma <= 0.0 && emit == Vec3::ZERO {
                continue;
            }
            let lt = shadow.sample(s0 + sd * ts);
            let source = scatter * rho * (light * lt + amb) + emit;
            let x = sigma * seg;
            let st = (-x).exp();
            // Exact integral of a constant source over the segment: (1 − e^{−σs}) / σ.
            let w = if x > 1e-5 { (1.0 - st) / sigma } else { seg };
            l += source * (trans * w);
            trans *= st;
        }
        (l, trans)
    }

    fn ground(&self, pt: Vec3, dist: f32, rd: Vec3) -> Vec3 {
        let p = self.p;
        let tile = 0.25 * self.size;
        let odd = ((pt.x / tile).floor() + (pt.z / tile).floor()).rem_euclid(2.0) >= 1.0;
        // Far away the checker would alias; let it melt into the plain ground colour.
        let amp = (-dist / (8.0 * self.size)).exp();
        let albedo = p.ground_color * (1.0 - if odd { 0.18 * amp } else { 0.0 });
        let ndotl = self.light.y.max(0.0);
        let shadow = self
            .vol
            .as_ref()
            .and_then(|v| v.ground_shadow.as_ref())
            .map_or(1.0, |g| g.at(pt));
        let lit = albedo * (self.light_rad * ndotl * shadow + self.amb_rad);
        let fade = 30.0 * self.size;
        lit.lerp(
            self.background(rd),
            1.0 - (-(dist / fade) * (dist / fade)).exp(),
        )
    }

    fn solid(&self, pt: Vec3, n: Vec3) -> Vec3 {
        let Some(v) = &self.vol else {
            return Vec3::ZERO;
        };
        let ndotl = n.dot(self.light).max(0.0);
        // Look the shadow up half a cell outside the face, in the gas the face borders.
        let g = (pt + n * (0.5 * v.dx) - v.origin) / v.coarse.cdx - 0.5;
        let lt = Field {
            dims: v.coarse.dims,
            data: &v.shadow,
        }
        .sample(g);
        SOLID_ALBEDO * (self.light_rad * ndotl * lt + self.amb_rad)
    }
}

impl<'a> Prepared<'a> {
    fn new(vol: &Volume<'a>, p: &RenderParams) -> Self {
        let d = vol.dims;
        let n = d.len();
        let temperature = vol
            .temperature
            .filter(|t| t.len() >= n && p.emission > 0.0)
            .map(|data| Field { dims: d, data });
        let solid = vol.solid.filter(|s| s.len() >= n);
        let bd = Dims::new(
            d.nx.div_ceil(BLOCK),
            d.ny.div_ceil(BLOCK),
            d.nz.div_ceil(BLOCK),
        );
        let diag = BLOCK as f32 * vol.dx * 3f32.sqrt();
        let (tau_k, emit_k) = (p.density_scale.max(0.0) * diag, p.emission * diag);
        let inv_te = 1.0 / p.emission_temperature.max(1e-6);
        // A block's samples read cells up to one beyond it (trilinear), so look there too.
        let occ: Vec<bool> = (0..bd.len())
            .into_par_iter()
            .map(|b| {
                let (bi, bj, bk) = bd.ijk(b);
                let r = |c: usize, n: usize| {
                    c * BLOCK - usize::from(c > 0)..(c * BLOCK + BLOCK + 1).min(n)
                };
                for k in r(bk, d.nz) {
                    for j in r(bj, d.ny) {
                        for i in r(bi, d.nx) {
                            let c = d.idx(i, j, k);
                            if vol.density[c] * tau_k > SKIP_EPS {
                                return true;
                            }
                            if let Some(t) = temperature
                                && blackbody(t.data[c] * inv_te).x * emit_k > SKIP_EPS
                            {
                                return true;
                            }
                        }
                    }
                }
                false
            })
            .collect();
        let cells = |on: &dyn Fn(usize) -> bool, total: usize, dm: Dims, w: f32| {
            let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
            for c in (0..total).filter(|&c| on(c)) {
                let (i, j, k) = dm.ijk(c);
                for (a, v) in [i, j, k].into_iter().enumerate() {
                    lo[a] = lo[a].min(v);
                    hi[a] = hi[a].max(v + 1);
                }
            }
            let box_hi = vol.origin + extent(d, vol.dx);
            let f = |a: [usize; 3]| Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32) * w;
            (lo[0] != usize::MAX).then(|| (vol.origin + f(lo), (vol.origin + f(hi)).min(box_hi)))
        };
        let occ_bounds = cells(&|b| occ[b], bd.len(), bd, BLOCK as f32 * vol.dx);
        let solid_bounds = solid.and_then(|s| cells(&|c| s[c] != 0, n, d, vol.dx));
        let div = 2usize.max(d.nx.max(d.ny).max(d.nz).div_ceil(MAX_SHADOW_RES));
        let coarse = Coarse::new(vol, p, div);
        let shadow = coarse.transmittance(light_dir(p));
        let ground_shadow = if p.ground {
            GroundShadow::new(&coarse, light_dir(p), vol.origin.y)
        } else {
            None
        };
        Self {
            dims: d,
            dx: vol.dx,
            origin: vol.origin,
            hi: vol.origin + extent(d, vol.dx),
            density: Field {
                dims: d,
                data: vol.density,
            },
            temperature,
            solid,
            occ,
            bdims: bd,
            occ_bounds,
            solid_bounds,
            coarse,
            shadow,
            ground_shadow,
        }
    }

    /// First solid cell along the ray within [t0, t1] (3D DDA over the fine grid):
    /// (distance, outward normal of the face the ray entered through).
    fn first_solid(
        &self,
        ro: Vec3,
        rd: Vec3,
        t0: f32,
        t1: f32,
        box_axis: usize,
    ) -> Option<(f32, Vec3)> {
        let (solid, (lo, hi)) = (self.solid?, self.solid_bounds?);
        let (a, b, s_axis) = ray_box(ro, rd, lo, hi)?;
        let (ta, tb) = (t0.max(a), t1.min(b));
        if ta > tb {
            return None;
        }
        let axis = if a >= t0 { s_axis } else { box_axis };
        let face = |ax: usize| {
            let mut n = Vec3::ZERO;
            n[ax] = -rd[ax].signum();
            n
        };
        // Starting inside a solid (camera in an obstacle) has no entry face: face the eye.
        let mut normal = if ta <= 0.0 { -rd } else { face(axis) };
        let d = self.dims;
        let n = [d.nx as i64, d.ny as i64, d.nz as i64];
        let g = (ro + rd * ta - self.origin) / self.dx;
        let mut cell = [0i64; 3];
        let (mut t_max, mut t_delta, mut stp) = ([f32::INFINITY; 3], [f32::INFINITY; 3], [0i64; 3]);
        for ax in 0..3 {
            cell[ax] = (g[ax].floor() as i64).clamp(0, n[ax] - 1);
            if rd[ax].abs() > 1e-12 {
                stp[ax] = if rd[ax] > 0.0 { 1 } else { -1 };
                let edge = cell[ax] + i64::from(rd[ax] > 0.0);
                t_max[ax] = (self.origin[ax] + edge as f32 * self.dx - ro[ax]) / rd[ax];
                t_delta[ax] = self.dx / rd[ax].abs();
            }
        }
        let mut t = ta;
        for _ in 0..(n[0] + n[1] + n[2] + 3) {
            if solid[d.idx(cell[0] as usize, cell[1] as usize, cell[2] as usize)] != 0 {
                return Some((t, normal));
            }
            let ax = if t_max[0] <= t_max[1] && t_max[0] <= t_max[2] {
                0
            } else if t_max[1] <= t_max[2] {
                1
            } else {
                2
            };
            if t_max[ax] > tb {
                return None;
            }
            t = t_max[ax].max(t);
            cell[ax] += stp[ax];
            if cell[ax] < 0 || cell[ax] >= n[ax] {
                return None;
            }
            t_max[ax] += t_delta[ax];
            normal = face(ax);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An independent copy of the output transform, so the backdrop test checks the formula.
    fn expected_u8(c: Vec3) -> [u8; 3] {
        let f = |x: f32| {
            let y = ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0);
            let s = if y <= 0.003_130_8 {
                12.92 * y
            } else {
                1.055 * y.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0).round() as i32
        };
        [f(c.x), f(c.y), f(c.z)].map(|v| v as u8)
    }

    /// Density of a sphere (hard = true) or Gaussian around `c` (metres), unit domain.
    fn blob(n: usize, c: Vec3, r: f32, rho: f32, hard: bool) -> Vec<f32> {
        let d = Dims::new(n, n, n);
        let dx = 1.0 / n as f32;
        (0..d.len())
            .map(|i| {
                let (a, b, k) = d.ijk(i);
                let q = (Vec3::new(a as f32, b as f32, k as f32) + 0.5) * dx - c;
                if hard {
                    if q.length() < r { rho } else { 0.0 }
                } else {
                    rho * (-q.length_squared() / (2.0 * r * r)).exp()
                }
            })
            .collect()
    }

    fn vol(n: usize, density: &[f32]) -> Volume<'_> {
        Volume {
            dims: Dims::new(n, n, n),
            dx: 1.0 / n as f32,
            origin: Vec3::ZERO,
            density,
            temperature: None,
            solid: None,
        }
    }

    fn px(img: &RgbImage, x: u32, y: u32) -> [u8; 3] {
        img.get_pixel(x, y).0
    }

    #[test]
    fn empty_volume_renders_the_backdrop_gradient() {
        let density = vec![0.0; 16 * 16 * 16];
        let v = vol(16, &density);
        let p = RenderParams {
            width: 31,
            height: 21,
            ground: false,
            camera_position: Vec3::new(0.5, 0.5, 3.0),
            camera_target: Vec3::splat(0.5),
            ..RenderParams::default()
        };
        let img = render(&v, &p);
        let ty = (p.fov_deg.to_radians() * 0.5).tan();
        for y in 0..p.height {
            // Centre column of a horizontal camera: the ray is fwd + up·s, so its y is s/√(1+s²).
            let s = ty * (1.0 - (y as f32 + 0.5) / p.height as f32 * 2.0);
            let t = 0.5 * (s / (1.0 + s * s).sqrt()) + 0.5;
            let want = expected_u8(p.background_bottom * (1.0 - t) + p.background_top * t);
            let got = px(&img, 15, y);
            for c in 0..3 {
                assert!(
                    (got[c] as i32 - want[c] as i32).abs() <= 1,
                    "row {y}: {got:?} vs {want:?}"
                );
            }
        }
        assert_ne!(px(&img, 15, 0), px(&img, 15, 20), "the gradient must vary");
    }

    #[test]
    fn shadow_volume_follows_beer_lambert_through_a_slab() {
        let d = Dims::new(48, 32, 48);
        let dx = 1.0 / 16.0;
        let density: Vec<f32> = (0..d.len())
            .map(|c| if d.ijk(c).1 >= 16 { 1.0 } else { 0.0 })
            .collect();
        let v = Volume {
            dims: d,
            dx,
            origin: Vec3::ZERO,
            density: &density,
            temperature: None,
            solid: None,
        };
        let k = 2.0;
        let check = |dir: Vec3, div: usize, cell: (usize, usize, usize), path: f32| {
            let p = RenderParams {
                light_direction: dir,
                density_scale: k,
                ..RenderParams::default()
            };
            let (cd, t) = transmittance_volume(&v, &p, div);
            let got = t[cd.idx(cell.0, cell.1, cell.2)];
            let want = (-k * 1.0 * path).exp();
            assert!(
                (got / want - 1.0).abs() < 0.03,
                "div {div} {cell:?}: {got} vs {want}"
            );
        };
        // Below the slab, straight up: the whole 1 m slab.
        check(Vec3::Y, 1, (24, 4, 24), 1.0);
        check(Vec3::Y, 2, (12, 2, 12), 1.0);
        // Inside it: from the cell centre (y = 24.5 dx) to the top (32 dx).
        check(Vec3::Y, 1, (24, 24, 24), 7.5 * dx);
        // 30° off vertical the path grows by 1/cos 30°; the light's length must not matter.
        let dir = Vec3::new(0.5, 0.75f32.sqrt(), 0.0) * 3.0;
        check(dir, 1, (24, 4, 24), 1.0 / 0.75f32.sqrt());
        check(dir, 2, (12, 2, 12), 1.0 / 0.75f32.sqrt());
        // Nothing above the slab's top cells' upper halves except themselves.
        let (cd, t) = transmittance_volume(&v, &RenderParams::default(), 2);
        assert_eq!(cd, Dims::new(24, 16, 24));
        assert!(t.iter().all(|x| (0.0..=1.0).contains(x)));
    }

    #[test]
    fn denser_smoke_hides_more_and_hot_gas_glows() {
        let n = 24;
        let base = RenderParams {
            width: 21,
            height: 21,
            ground: false,
            ..RenderParams::default()
        };
        let empty = vec![0.0; n * n * n];
        let p = base.clone().framed(&vol(n, &empty));
        let bg = px(&render(&vol(n, &empty), &p), 10, 10);
        let centre = Vec3::splat(0.5);
        let mut last_lit = 0;
        let mut last_dark = i32::MAX;
        let dark = RenderParams {
            light_intensity: 0.0,
            ..p.clone()
        };
        for rho in [0.1, 0.4, 1.6, 6.4] {
            let d = blob(n, centre, 0.15, rho, false);
            let lit = px(&render(&vol(n, &d), &p), 10, 10);
            let diff: i32 = (0..3).map(|c| (lit[c] as i32 - bg[c] as i32).abs()).sum();
            assert!(
                diff > last_lit,
                "rho {rho}: difference {diff} not above {last_lit}"
            );
            last_lit = diff;
            // A pure absorber (no light at all) can only get darker.
            let a = px(&render(&vol(n, &d), &dark), 10, 10);
            let sum: i32 = a.iter().map(|&c| c as i32).sum();
            assert!(
                sum < last_dark,
                "rho {rho}: absorber {sum} not below {last_dark}"
            );
            last_dark = sum;
        }
        let d = blob(n, centre, 0.15, 1.0, false);
        let temp: Vec<f32> = blob(n, centre, 0.15, 1000.0, false);
        let hot = Volume {
            temperature: Some(&temp),
            ..vol(n, &d)
        };
        let off = px(&render(&hot, &p), 10, 10);
        let on = px(
            &render(
                &hot,
                &RenderParams {
                    emission: 3.0,
                    ..p.clone()
                },
            ),
            10,
            10,
        );
        assert!(
            on[0] > off[0] + 10,
            "emission should redden: {off:?} -> {on:?}"
        );
        assert!(on[0] > on[2], "hot gas is warm-coloured: {on:?}");
    }

    #[test]
    fn a_blob_shadows_the_ground_below_it() {
        let n = 32;
        let d = blob(n, Vec3::new(0.5, 0.6, 0.5), 0.15, 5.0, true);
        let v = vol(n, &d);
        let p = RenderParams {
            width: 21,
            height: 21,
            light_direction: Vec3::Y,
            density_scale: 10.0,
            camera_position: Vec3::new(0.5, 1.2, 2.5),
            camera_target: Vec3::new(0.5, 0.0, 0.5),
            ..RenderParams::default()
        };
        let under = px(&render(&v, &p), 10, 10);
        // The same view shifted 2 m (8 checker tiles, same tile parity) sees open ground.
        let shift = Vec3::new(-2.0, 0.0, 0.0);
        let q = RenderParams {
            camera_position: p.camera_position + shift,
            camera_target: p.camera_target + shift,
            ..p.clone()
        };
        let open = px(&render(&v, &q), 10, 10);
        for c in 0..3 {
            assert!(
                (under[c] as f32) < 0.75 * open[c] as f32,
                "shadow {under:?} vs lit {open:?}"
            );
        }
        // Without the blob the two views agree, so the difference is the shadow.
        let none = vec![0.0; d.len()];
        let bare = px(&render(&vol(n, &none), &p), 10, 10);
        for c in 0..3 {
            assert!(
                (bare[c] as i32 - open[c] as i32).abs() <= 1,
                "{bare:?} vs {open:?}"
            );
        }
    }

    fn busy_scene(n: usize) -> (Vec<f32>, Vec<f32>, Vec<u8>) {
        let d = blob(n, Vec3::new(0.45, 0.55, 0.5), 0.12, 2.0, false);
        let t = blob(n, Vec3::new(0.45, 0.5, 0.5), 0.08, 1200.0, false);
        let dm = Dims::new(n, n, n);
        let s = (0..dm.len())
            .map(|c| {
                let (i, j, k) = dm.ijk(c);
                u8::from(i > n * 5 / 8 && i < n * 7 / 8 && j < n / 3 && k > n / 4 && k < n * 3 / 4)
            })
            .collect();
        (d, t, s)
    }

    #[test]
    fn same_bytes_for_any_thread_count() {
        let n = 32;
        let (d, t, s) = busy_scene(n);
        let v = Volume {
            temperature: Some(&t),
            solid: Some(&s),
            ..vol(n, &d)
        };
        let p = RenderParams {
            width: 64,
            height: 48,
            emission: 2.0,
            ..RenderParams::default()
        }
        .framed(&v);
        let images: Vec<Vec<u8>> = [1, 2, 3]
            .iter()
            .map(|&k| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(k)
                    .build()
                    .unwrap();
                pool.install(|| render(&v, &p).into_raw())
            })
            .collect();
        assert_eq!(images[0], images[1]);
        assert_eq!(images[0], images[2]);
        // The scene must actually contain something, or the comparison proves little.
        let bg = render(
            &vol(n, &vec![0.0; d.len()]),
            &RenderParams {
                ground: false,
                ..p.clone()
            },
        )
        .into_raw();
        assert_ne!(images[0], bg);
    }

    #[test]
    fn solid_cells_are_grey_opaque_surfaces() {
        let n = 16;
        let d = vec![0.0; n * n * n];
        let dm = Dims::new(n, n, n);
        let s: Vec<u8> = (0..dm.len())
            .map(|c| {
                let (i, j, k) = dm.ijk(c);
                u8::from((4..12).contains(&i) && (4..12).contains(&j) && (4..12).contains(&k))
            })
            .collect();
        let white = RenderParams {
            width: 21,
            height: 21,
            light_color: Vec3::ONE,
            ground: false,
            ..RenderParams::default()
        };
        let v = Volume {
            solid: Some(&s),
            ..vol(n, &d)
        };
        let p = white.clone().framed(&v);
        let hit = px(&render(&v, &p), 10, 10);
        let bg = px(&render(&vol(n, &d), &p), 10, 10);
        assert_ne!(hit, bg);
        assert!(hit[0] == hit[1] && hit[1] == hit[2], "grey: {hit:?}");
        // The front face (+z) is lit (light is in front), so it is brighter than ambient alone.
        let amb = px(
            &render(
                &v,
                &RenderParams {
                    light_direction: Vec3::NEG_Z,
                    ..p.clone()
                },
            ),
            10,
            10,
        );
        assert!(hit[0] > amb[0] + 20, "{hit:?} vs {amb:?}");
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        let n = 8;
        let (d, t, s) = busy_scene(n);
        let v = Volume {
            temperature: Some(&t),
            solid: Some(&s),
            ..vol(n, &d)
        };
        for (w, h) in [(0, 0), (0, 7), (7, 0), (1, 1), (1, 5), (2, 1)] {
            let img = render(
                &v,
                &RenderParams {
                    width: w,
                    height: h,
                    emission: 1.0,
                    ..RenderParams::default()
                },
            );
            assert_eq!((img.width(), img.height()), (w, h));
            assert_eq!(img.as_raw().len(), (w * h * 3) as usize);
        }
        // Eye inside the gas, inside a solid cell, looking straight down and straight up.
        let small = RenderParams {
            width: 9,
            height: 7,
            emission: 1.0,
            ..RenderParams::default()
        };
        for (eye, target) in [
            (Vec3::splat(0.45), Vec3::new(0.9, 0.5, 0.1)),
            (Vec3::new(0.75, 0.1, 0.5), Vec3::ZERO),
            (Vec3::splat(0.5), Vec3::new(0.5, -1.0, 0.5)),
            (Vec3::splat(0.5), Vec3::new(0.5, 2.0, 0.5)),
            (Vec3::splat(0.5), Vec3::splat(0.5)),
        ] {
            let img = render(
                &v,
                &RenderParams {
                    camera_position: eye,
                    camera_target: target,
                    ..small.clone()
                },
            );
            assert_eq!(img.dimensions(), (9, 7));
        }
        // Empty, mismatched and single-cell volumes; odd parameters.
        let e = Volume {
            dims: Dims::new(0, 0, 0),
            dx: 0.1,
            origin: Vec3::ZERO,
            density: &[],
            temperature: None,
            solid: None,
        };
        assert_eq!(render(&e, &small).dimensions(), (9, 7));
        assert_eq!(transmittance_volume(&e, &small, 2).1.len(), 0);
        let short = Volume {
            dims: Dims::new(4, 4, 4),
            density: &d[..10],
            temperature: Some(&t[..3]),
            solid: Some(&s[..1]),
            ..vol(n, &d)
        };
        render(&short, &small);
        let one = [3.0f32];
        let single = Volume {
            dims: Dims::new(1, 1, 1),
            dx: 1.0,
            origin: Vec3::ZERO,
            density: &one,
            temperature: Some(&one),
            solid: None,
        };
        let odd = RenderParams {
            step: 0.0,
            fov_deg: 0.0,
            light_direction: Vec3::ZERO,
            emission_temperature: 0.0,
            ..small.clone()
        };
        render(&single, &odd);
        for div in [0, 1, 3, 100] {
            let (cd, tv) = transmittance_volume(&v, &small, div);
            assert_eq!(cd.len(), tv.len());
        }
    }

    /// Timing: `cargo test --lib render::tests::timing -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn timing_960x540_of_a_128_cubed_blob() {
        let n = 128;
        let d = blob(n, Vec3::splat(0.5), 0.15, 2.0, false);
        let v = vol(n, &d);
        let p = RenderParams {
            width: 960,
            height: 540,
            ..RenderParams::default()
        }
        .framed(&v);
        let time = |threads: usize, p: &RenderParams| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let _ = render(&v, p);
                let t0 = std::time::Instant::now();
                let img = render(&v, p);
                let t1 = std::time::Instant::now();
                let _ = transmittance_volume(&v, p, 2);
                (img, t1 - t0, t1.elapsed())
            })
        };
        for threads in [1, 2] {
            let (_, dt, ts) = time(threads, &p);
            let bare = RenderParams {
                ground: false,
                ..p.clone()
            };
            eprintln!(
                "{threads} thread(s): 960x540 of 128^3 {dt:?} (shadow volume {ts:?}); no ground {:?}",
                time(threads, &bare).1
            );
        }
        let img = time(2, &p).0;
        img.save(std::env::temp_dir().join("gasfx_render_timing.png"))
            .unwrap();
    }
}
