//! CPU volume ray-marcher: turns one frame's smoke, temperature and solids into an sRGB image.

use crate::sim::Dims;
use crate::sim::channels::{COUNT, Channel};
use glam::Vec3;
use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A read-only view of one frame's volume.
#[derive(Clone, Copy)]
pub struct Volume<'a> {
    pub dims: Dims,
    /// Cell size, metres.
    pub dx: f32,
    /// World position of the min corner of the cells below.
    pub origin: Vec3,
    /// World height of the ground plane (the simulated box's floor, which a sparse
    /// simulation's window need not reach).
    pub ground: f32,
    /// Largest side of the simulated box, metres: the ground's checker and fade follow
    /// it (not a sparse window's, which changes as it moves).
    pub box_size: f32,
    /// Merged smoke density, len = dims.len().
    pub density: &'a [f32],
    /// The other channels the renderer shades (`ChannelSpec::shaded`), by
    /// `Channel::index`, None where absent: the temperature (kelvin above ambient, for
    /// emission), the flame (combustion: emission in the blackbody colour of the
    /// temperature) and soot (extinction scattering with `soot_color`). See [`shaded`].
    pub channels: Shaded<'a>,
    /// 1 = solid obstacle cell, drawn as a grey surface.
    pub solid: Option<&'a [u8]>,
}

/// A volume's shaded channels by `Channel::index`.
pub type Shaded<'a> = [Option<&'a [f32]>; COUNT];

/// The shaded channels of a list of (channel, values).
pub fn shaded<'a>(list: &[(Channel, &'a [f32])]) -> Shaded<'a> {
    let mut s = [None; COUNT];
    for &(c, v) in list {
        s[c.index()] = Some(v);
    }
    s
}

impl<'a> Volume<'a> {
    /// The values of shaded channel `c`, None where absent.
    pub fn channel(&self, c: Channel) -> Option<&'a [f32]> {
        self.channels[c.index()]
    }
}

/// Smoke and soot both absorb and scatter: the march's density is their sum (`soot`
/// then keeps the soot's share, which scatters with `soot_color`). The summed density
/// of `vol`, or None where it has no soot (the density alone is then marched, as without
/// combustion).
fn extinction(vol: &Volume) -> Option<Vec<f32>> {
    let n = vol.density.len();
    let soot = vol.channel(Channel::Soot).filter(|s| s.len() >= n)?;
    if !soot[..n].par_iter().any(|&s| s > 0.0) {
        return None;
    }
    Some(
        vol.density
            .par_iter()
            .zip(&soot[..n])
            .map(|(d, s)| d + s.max(0.0))
            .collect(),
    )
}

/// `vol` with the density `ext` made (smoke + soot), or without its soot where none.
fn marched<'b>(vol: &Volume<'b>, ext: &'b Option<Vec<f32>>) -> Volume<'b> {
    let mut v = *vol;
    match ext {
        Some(e) => v.density = e,
        None => v.channels[Channel::Soot.index()] = None,
    }
    v
}

/// How to light, shade and photograph a volume. Colours are linear RGB. The defaults,
/// ranges and units are the `render` node's (`nodes::render::defaults()`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RenderParams {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Eye position, metres ([`RenderParams::framed`] aims at a domain).
    pub camera_position: Vec3,
    /// Point looked at, metres.
    pub camera_target: Vec3,
    /// Vertical field of view, degrees (clamped to 1..179).
    pub fov_deg: f32,
    /// Direction toward the directional light, normalised on use.
    pub light_direction: Vec3,
    /// Colour of the light.
    pub light_color: Vec3,
    /// Irradiance multiplier of the light.
    pub light_intensity: f32,
    /// Unshadowed sky light on smoke and surfaces, as a fraction of the key light
    /// (light_color × light_intensity × ambient).
    pub ambient: f32,
    /// Extinction coefficient per unit density per metre.
    pub density_scale: f32,
    /// Single-scattering albedo, 0..1.
    pub albedo: f32,
    /// Tint of the scattered light.
    pub smoke_color: Vec3,
    /// Single-scattering albedo of soot (the soot channel), per colour: soot absorbs
    /// as smoke does per unit density but scatters this much.
    pub soot_color: Vec3,
    /// Emitted radiance per metre of gas at `emission_temperature` (0 = off).
    pub emission: f32,
    /// Temperature above ambient (K) of the hottest, yellow-white colour.
    pub emission_temperature: f32,
    /// Radiance per metre per unit of flame, before `flame_exposure`, in the blackbody
    /// colour of the gas's temperature (ambient 300 K plus the temperature above it; the
    /// colour only: brightness is the flame's).
    pub flame_intensity: f32,
    /// Flame brightness in stops (×2^flame_exposure).
    pub flame_exposure: f32,
    /// Draw a ground plane at y = origin.y that receives the volume's shadow.
    pub ground: bool,
    /// Diffuse albedo of the ground (alternate checker tiles are 18% darker).
    pub ground_color: Vec3,
    /// Backdrop straight up.
    pub background_top: Vec3,
    /// Backdrop straight down.
    pub background_bottom: Vec3,
    /// Camera-ray step as a fraction of dx (at least 0.05).
    pub step: f32,
    /// Multiplies radiance before the filmic tone map.
    pub exposure: f32,
}

impl RenderParams {
    /// These parameters with the camera aimed at `vol`'s centre from the front (+z) and a
    /// little above, far enough back for the whole box to fit the field of view.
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

/// Forward lobe of the Henyey–Greenstein phase function: smoke scatters mildly forward.
const HG_G: f32 = 0.25;
/// Side of an empty-space-skipping block, cells.
const BLOCK: usize = 8;
/// The shadow volume never exceeds this many cells per axis, which bounds its cost.
const MAX_SHADOW_RES: usize = 64;
/// A block whose optical depth (or emitted radiance) across its diagonal is below this is
/// skipped: the error is far below one 8-bit level, and smoke tails no longer cost a march.
const SKIP_EPS: f32 = 2e-5;
/// Light marches stop at this optical depth (transmittance 1e-5).
const TAU_MAX: f32 = 11.5;
/// Camera marches stop once this little of what lies behind remains visible.
const T_MIN: f32 = 1e-4;
const SOLID_ALBEDO: f32 = 0.3;

/// Renders the volume to an 8-bit sRGB image (row-major RGB, top row first).
pub fn render(vol: &Volume, p: &RenderParams) -> RgbImage {
    let mut img = RgbImage::new(p.width, p.height);
    if p.width == 0 || p.height == 0 {
        return img;
    }
    let ext = extinction(vol);
    let vol = marched(vol, &ext);
    let scene = Scene::new(&vol, p);
    let cam = Camera::new(p);
    // Every pixel depends only on its own coordinates: the image is the same for any split.
    img.par_chunks_mut(p.width as usize * 3)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, px) in row.chunks_exact_mut(3).enumerate() {
                let c = scene
                    .shade(cam.pos, cam.ray(x, y), pixel_jitter(x, y), true)
                    .beauty;
                px.copy_from_slice(&encode(c * p.exposure));
            }
        });
    img
}

/// The linear passes of one frame for compositing, row-major, top row first, each
/// multiplied by the exposure and not tone-mapped.
#[derive(Debug, Clone, PartialEq)]
pub struct Passes {
    pub width: u32,
    pub height: u32,
    /// Premultiplied RGB and alpha: the gas over the solids (and over the backdrop,
    /// sky and ground, if asked for; alpha is then 1).
    pub rgba: Vec<[f32; 4]>,
    /// Light the gas emits (flame, hot gas) as it reaches the camera.
    pub emission: Vec<Vec3>,
    /// Key light single-scattered by the gas toward the camera (shadowed).
    pub direct: Vec<Vec3>,
    /// Distance along the ray, metres: the opacity-weighted mean depth of the gas, else
    /// the solid's (or with the backdrop the ground's); 1e10 where nothing is hit.
    pub depth: Vec<f32>,
}

/// Depth of a pixel that hits nothing (Blender's convention for its Z pass).
pub const FAR_DEPTH: f32 = 1e10;

/// Renders the linear passes: `backdrop` false leaves sky and ground out (alpha 0 there),
/// for compositing over a plate.
pub fn render_passes(vol: &Volume, p: &RenderParams, backdrop: bool) -> Passes {
    let (w, h) = (p.width as usize, p.height as usize);
    let ext = extinction(vol);
    let vol = marched(vol, &ext);
    let scene = Scene::new(&vol, p);
    let cam = Camera::new(p);
    let px: Vec<Shade> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            scene.shade(cam.pos, cam.ray(x, y), pixel_jitter(x, y), backdrop)
        })
        .collect();
    let e = p.exposure;
    Passes {
        width: p.width,
        height: p.height,
        rgba: px
            .iter()
            .map(|s| {
                let c = s.beauty * e;
                [c.x, c.y, c.z, s.alpha]
            })
            .collect(),
        emission: px.iter().map(|s| s.emission * e).collect(),
        direct: px.iter().map(|s| s.direct * e).collect(),
        depth: px.iter().map(|s| s.depth).collect(),
    }
}

/// What one camera ray sees.
#[derive(Debug, Clone, Copy)]
struct Shade {
    /// Radiance of the whole ray, premultiplied (the backdrop in it if asked for).
    beauty: Vec3,
    alpha: f32,
    emission: Vec3,
    direct: Vec3,
    depth: f32,
}

/// Light transmittance from each cell centre toward the light (a "shadow volume"), at
/// reduced resolution for speed. Exposed for tests and reuse by render().
///
/// Coarse cell (I, J, K) covers fine cells I·divisor .. (I+1)·divisor on each axis and is
/// centred at origin + (I + 0.5)·divisor·dx. Rays march through the block-averaged density,
/// the right prefilter for steps one coarse cell long.
pub fn transmittance_volume(vol: &Volume, p: &RenderParams, divisor: usize) -> (Dims, Vec<f32>) {
    let div = divisor.max(1);
    let d = vol.dims;
    let cd = Dims::new(d.nx.div_ceil(div), d.ny.div_ceil(div), d.nz.div_ceil(div));
    if !valid(vol) {
        return (cd, vec![1.0; cd.len()]);
    }
    let ext = extinction(vol);
    let vol = marched(vol, &ext);
    (cd, Coarse::new(&vol, p, div).transmittance(light_dir(p)))
}

fn valid(vol: &Volume) -> bool {
    let finite = vol.dx > 0.0 && vol.dx.is_finite() && vol.origin.is_finite();
    finite && !vol.dims.is_empty() && vol.density.len() >= vol.dims.len()
}

fn extent(d: Dims, dx: f32) -> Vec3 {
    Vec3::new(d.nx as f32, d.ny as f32, d.nz as f32) * dx
}

fn light_dir(p: &RenderParams) -> Vec3 {
    p.light_direction.try_normalize().unwrap_or(Vec3::Y)
}

/// World bounds of the cells (side `w`) of `d` for which `on` holds, or None.
fn bounds(d: Dims, w: f32, origin: Vec3, on: impl Fn(usize) -> bool) -> Option<(Vec3, Vec3)> {
    let (mut lo, mut hi) = ([usize::MAX; 3], [0; 3]);
    for c in (0..d.len()).filter(|&c| on(c)) {
        let (i, j, k) = d.ijk(c);
        for (a, v) in [i, j, k].into_iter().enumerate() {
            lo[a] = lo[a].min(v);
            hi[a] = hi[a].max(v + 1);
        }
    }
    let f = |a: [usize; 3]| origin + Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32) * w;
    (lo[0] != usize::MAX).then(|| (f(lo), f(hi)))
}

/// A cell-centred scalar field with clamped trilinear lookups.
#[derive(Clone, Copy)]
struct Field<'a> {
    dims: Dims,
    /// Largest cell-centre coordinate on each axis.
    top: Vec3,
    data: &'a [f32],
}

impl<'a> Field<'a> {
    fn new(dims: Dims, data: &'a [f32]) -> Self {
        assert!(
            data.len() >= dims.len() && !dims.is_empty(),
            "render: a field of {} samples for {dims:?}",
            data.len()
        );
        let top = Vec3::new(dims.nx as f32, dims.ny as f32, dims.nz as f32) - 1.0;
        Self { dims, top, data }
    }

    /// `g` is in cell-centre units (cell i's centre is at i). Clamping stretches the edge
    /// cells to the domain faces; callers never sample outside the domain.
    #[inline(always)]
    fn sample(&self, g: Vec3) -> f32 {
        let d = self.dims;
        // max() before min() also sends a NaN coordinate to 0, keeping indices in range.
        let g = g.max(Vec3::ZERO).min(self.top);
        // the integer clamp too: `top` is rounded to f32, which past 2²⁴ samples an axis
        // can exceed n − 1 (a no-op below that, so the same values)
        let (i, j, k) = (
            (g.x as usize).min(d.nx - 1),
            (g.y as usize).min(d.ny - 1),
            (g.z as usize).min(d.nz - 1),
        );
        let f = g - Vec3::new(i as f32, j as f32, k as f32);
        let si = usize::from(i + 1 < d.nx);
        let sj = if j + 1 < d.ny { d.nx } else { 0 };
        let sk = if k + 1 < d.nz { d.slab() } else { 0 };
        let b = d.idx(i, j, k);
        let a = &self.data[b..];
        // SAFETY: i ≤ nx − 1, j ≤ ny − 1, k ≤ nz − 1 after the clamps (a NaN goes to 0),
        // and a step is taken along an axis only where a next sample exists, so every
        // index b + o + si below is at most d.idx(nx − 1, ny − 1, nz − 1) < data.len()
        // (asserted by `new`). Unchecked: this is the ray march's innermost load, eight
        // bounds checks a sample.
        let at = |o: usize| unsafe { *a.get_unchecked(o) };
        let lx = |o: usize| at(o) + (at(o + si) - at(o)) * f.x;
        let y0 = lx(0) + (lx(sj) - lx(0)) * f.y;
        let y1 = lx(sk) + (lx(sk + sj) - lx(sk)) * f.y;
        y0 + (y1 - y0) * f.z
    }
}

/// Ray against an axis-aligned box: (t_enter, t_exit, axis of the entered face), or None
/// when the ray misses it or it lies behind the origin.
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
        let (ta, tb) = ((lo[a] - ro[a]) / rd[a], (hi[a] - ro[a]) / rd[a]);
        if ta.min(tb) > t0 {
            (t0, axis) = (ta.min(tb), a);
        }
        t1 = t1.min(ta.max(tb));
    }
    (t1 >= t0.max(0.0)).then_some((t0, t1, axis))
}

/// The block-averaged density that light rays march through.
struct Coarse {
    dims: Dims,
    data: Vec<f32>,
    origin: Vec3,
    cdx: f32,
    /// Where the trilinear coarse density is non-zero, clipped to the domain.
    bounds: Option<(Vec3, Vec3)>,
    sigma: f32,
}

impl Coarse {
    fn new(vol: &Volume, p: &RenderParams, div: usize) -> Self {
        let d = vol.dims;
        let cd = Dims::new(d.nx.div_ceil(div), d.ny.div_ceil(div), d.nz.div_ceil(div));
        let span = |c: usize, n: usize| c * div..((c + 1) * div).min(n);
        let data: Vec<f32> = (0..cd.len())
            .into_par_iter()
            .map(|c| {
                let (ci, cj, ck) = cd.ijk(c);
                let (mut sum, mut n) = (0.0f32, 0.0f32);
                for k in span(ck, d.nz) {
                    for j in span(cj, d.ny) {
                        for i in span(ci, d.nx) {
                            sum += vol.density[d.idx(i, j, k)].max(0.0);
                            n += 1.0;
                        }
                    }
                }
                sum / n
            })
            .collect();
        let cdx = vol.dx * div as f32;
        let box_hi = vol.origin + extent(d, vol.dx);
        // A non-zero coarse cell reaches half a cell further through interpolation.
        let grow = Vec3::splat(0.5 * cdx);
        let bounds = bounds(cd, cdx, vol.origin, |c| data[c] > 0.0)
            .map(|(lo, hi)| ((lo - grow).max(vol.origin), (hi + grow).min(box_hi)));
        let sigma = p.density_scale.max(0.0);
        Self {
            dims: cd,
            data,
            origin: vol.origin,
            cdx,
            bounds,
            sigma,
        }
    }

    /// exp(−optical depth) toward the light from every coarse cell centre.
    fn transmittance(&self, light: Vec3) -> Vec<f32> {
        (0..self.dims.len())
            .into_par_iter()
            .map(|c| {
                let (i, j, k) = self.dims.ijk(c);
                let centre = Vec3::new(i as f32, j as f32, k as f32) + 0.5;
                (-self.optical_depth(self.origin + centre * self.cdx, light)).exp()
            })
            .collect()
    }

    /// Optical depth from `p0` toward the light along `l`: midpoint rule, one-cell steps.
    fn optical_depth(&self, p0: Vec3, l: Vec3) -> f32 {
        let Some((t0, t1, _)) = self.bounds.and_then(|(lo, hi)| ray_box(p0, l, lo, hi)) else {
            return 0.0;
        };
        let f = Field::new(self.dims, &self.data);
        let (mut t, mut tau) = (t0.max(0.0), 0.0);
        while t < t1 && tau < TAU_MAX {
            let seg = self.cdx.min(t1 - t);
            let g = (p0 + l * (t + 0.5 * seg) - self.origin) / self.cdx - 0.5;
            tau += self.sigma * f.sample(g) * seg;
            t += seg;
        }
        tau
    }
}

/// Transmittance toward the light from the ground plane, on a lattice over the only area
/// the volume can shadow; a ground pixel then costs a bilinear lookup, not a march.
struct GroundShadow {
    lo: Vec3,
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
        // A ground point is shadowed only if its light ray meets the gas bounds, i.e. if it
        // lies in the hull of the bounds' corners projected along the light.
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for k in 0..8 {
            let corner = Vec3::select(glam::BVec3::new(k & 1 > 0, k & 2 > 0, k & 4 > 0), bhi, blo);
            let q = corner - light * ((corner.y - y) / light.y);
            (lo, hi) = (lo.min(q), hi.max(q));
        }
        // Grazing light stretches the area; the node cap keeps the cost bounded.
        let cell = c.cdx.max((hi - lo).max_element() / 511.0);
        let n = (
            ((hi.x - lo.x) / cell) as usize + 3,
            ((hi.z - lo.z) / cell) as usize + 3,
        );
        let data = (0..n.0 * n.1)
            .into_par_iter()
            .map(|q| {
                let p = lo + Vec3::new((q % n.0) as f32, 0.0, (q / n.0) as f32) * cell;
                (-c.optical_depth(p, light)).exp()
            })
            .collect();
        Some(Self { lo, cell, n, data })
    }

    fn at(&self, p: Vec3) -> f32 {
        let (u, w) = ((p.x - self.lo.x) / self.cell, (p.z - self.lo.z) / self.cell);
        let inside = u >= 0.0 && w >= 0.0;
        if !(inside && u < (self.n.0 - 1) as f32 && w < (self.n.1 - 1) as f32) {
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

struct Camera {
    pos: Vec3,
    fwd: Vec3,
    right: Vec3,
    up: Vec3,
    /// Half-extents of the image plane at distance 1, and the image size.
    tan: (f32, f32),
    size: (f32, f32),
}

impl Camera {
    fn new(p: &RenderParams) -> Self {
        let fwd = (p.camera_target - p.camera_position).try_normalize();
        let fwd = fwd.unwrap_or(Vec3::NEG_Z);
        // Looking straight up or down leaves "right" undefined; any horizontal axis will do.
        let right = fwd.cross(Vec3::Y).try_normalize().unwrap_or(Vec3::X);
        let ty = (p.fov_deg.clamp(1.0, 179.0).to_radians() * 0.5).tan();
        let size = (p.width.max(1) as f32, p.height.max(1) as f32);
        let (pos, up, tan) = (
            p.camera_position,
            right.cross(fwd),
            (ty * size.0 / size.1, ty),
        );
        Self {
            pos,
            fwd,
            right,
            up,
            tan,
            size,
        }
    }

    fn ray(&self, x: usize, y: usize) -> Vec3 {
        let sx = ((x as f32 + 0.5) / self.size.0 * 2.0 - 1.0) * self.tan.0;
        let sy = (1.0 - (y as f32 + 0.5) / self.size.1 * 2.0) * self.tan.1;
        (self.fwd + self.right * sx + self.up * sy).normalize()
    }
}

/// Per-pixel sample offset in (0, 1): decorrelates the march between pixels, turning
/// slicing artefacts into fine noise, and depends only on the pixel, so it is deterministic.
fn pixel_jitter(x: usize, y: usize) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x9E37_79B1) ^ (y as u32).wrapping_mul(0x85EB_CA77);
    h = (h ^ (h >> 15)).wrapping_mul(0x2C1B_3C6D);
    h = (h ^ (h >> 12)).wrapping_mul(0x297A_2D39);
    h ^= h >> 15;
    ((h >> 8) as f32 + 0.5) / (1u32 << 24) as f32
}

fn henyey_greenstein(cos: f32) -> f32 {
    // Normalised to a sphere average of 1, so that g = 0 is the plain isotropic case.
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

/// Ambient temperature the grid's "kelvin above ambient" are added to.
pub const AMBIENT_K: f32 = 300.0;
/// Entries of the blackbody colour table, 500 K apart from 0 K… (see `blackbody_rgb`).
const BB_STEPS: usize = 64;
const BB_MAX_K: f32 = 12_000.0;

/// The colour of a blackbody at `kelvin`, in linear sRGB with its largest component 1:
/// Planck's law integrated against the CIE 1931 observer (the multi-lobe Gaussian fit of
/// Wyman, Sloan and Shirley 2013), XYZ to linear sRGB (D65), negatives clipped. Written
/// here: no maintained crate gives it, and it is a dozen lines.
pub fn blackbody_rgb(kelvin: f32) -> Vec3 {
    let t = kelvin.max(100.0) as f64;
    let g = |l: f64, mu: f64, s1: f64, s2: f64| {
        let s = if l < mu { s1 } else { s2 };
        (-0.5 * ((l - mu) / s).powi(2)).exp()
    };
    let (mut x, mut y, mut z) = (0.0f64, 0.0f64, 0.0f64);
    for n in 0..95 {
        let l = 360.0 + 5.0 * n as f64; // nm
        let lm = l * 1e-9;
        // Planck (constant factors drop out in the normalisation)
        let b = 1.0 / (lm.powi(5) * ((1.438_776_9e-2 / (lm * t)).exp() - 1.0));
        x += b
            * (1.056 * g(l, 599.8, 37.9, 31.0) + 0.362 * g(l, 442.0, 16.0, 26.7)
                - 0.065 * g(l, 501.1, 20.4, 26.2));
        y += b * (0.821 * g(l, 568.8, 46.9, 40.5) + 0.286 * g(l, 530.9, 16.3, 31.1));
        z += b * (1.217 * g(l, 437.0, 11.8, 36.0) + 0.681 * g(l, 459.0, 26.0, 13.8));
    }
    let rgb = Vec3::new(
        (3.2406 * x - 1.5372 * y - 0.4986 * z) as f32,
        (-0.9689 * x + 1.8758 * y + 0.0415 * z) as f32,
        (0.0557 * x - 0.2040 * y + 1.0570 * z) as f32,
    )
    .max(Vec3::ZERO);
    let m = rgb.max_element();
    if m > 0.0 && m.is_finite() {
        rgb / m
    } else {
        Vec3::X
    }
}

/// Blackbody colours for the flame, a table over 0..BB_MAX_K kelvin.
struct FlameColour {
    table: Vec<Vec3>,
    scale: f32,
}

impl FlameColour {
    fn new(p: &RenderParams) -> Self {
        let table = (0..=BB_STEPS)
            .map(|n| blackbody_rgb((n as f32 * BB_MAX_K / BB_STEPS as f32).max(500.0)))
            .collect();
        Self {
            table,
            scale: p.flame_intensity.max(0.0) * 2f32.powf(p.flame_exposure),
        }
    }
    /// Emitted radiance per metre of `flame` at `temperature` above ambient.
    #[inline]
    fn at(&self, flame: f32, temperature: f32) -> Vec3 {
        if flame <= 0.0 {
            return Vec3::ZERO;
        }
        let k = (AMBIENT_K + temperature).clamp(0.0, BB_MAX_K);
        let x = k / BB_MAX_K * BB_STEPS as f32;
        let i = (x as usize).min(BB_STEPS - 1);
        let c = self.table[i].lerp(self.table[i + 1], x - i as f32);
        c * (flame * self.scale)
    }
}

/// Exposed linear radiance → 8-bit sRGB through the Narkowicz ACES filmic curve, which keeps
/// lit smoke from clipping flat white.
pub fn encode(c: Vec3) -> [u8; 3] {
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

/// The volume made ready for marching: checked slices, skip blocks, shadows.
struct Prepared<'a> {
    dims: Dims,
    dx: f32,
    origin: Vec3,
    hi: Vec3,
    ground: f32,
    density: Field<'a>,
    temperature: Option<Field<'a>>,
    flame: Option<Field<'a>>,
    flame_colour: FlameColour,
    /// The soot's share of `density` (which is smoke + soot), where there is soot.
    soot: Option<Field<'a>>,
    solid: Option<&'a [u8]>,
    /// Per BLOCK³ block: can a sample inside it see non-negligible gas?
    occ: Vec<bool>,
    bdims: Dims,
    occ_bounds: Option<(Vec3, Vec3)>,
    solid_bounds: Option<(Vec3, Vec3)>,
    coarse: Coarse,
    shadow: Vec<f32>,
    ground_shadow: Option<GroundShadow>,
}

impl<'a> Prepared<'a> {
    fn new(vol: &Volume<'a>, p: &RenderParams) -> Self {
        let (d, dx, origin) = (vol.dims, vol.dx, vol.origin);
        let n = d.len();
        let flame_colour = FlameColour::new(p);
        let flame = vol
            .channel(Channel::Flame)
            .filter(|f| f.len() >= n && flame_colour.scale > 0.0)
            .map(|f| Field::new(d, f));
        let soot = vol
            .channel(Channel::Soot)
            .filter(|f| f.len() >= n)
            .map(|f| Field::new(d, f));
        let temperature = vol
            .channel(Channel::Temperature)
            .filter(|t| t.len() >= n && (p.emission > 0.0 || flame.is_some()));
        let temperature = temperature.map(|t| Field::new(d, t));
        let solid = vol.solid.filter(|s| s.len() >= n);
        let bd = Dims::new(
            d.nx.div_ceil(BLOCK),
            d.ny.div_ceil(BLOCK),
            d.nz.div_ceil(BLOCK),
        );
        let diag = BLOCK as f32 * dx * 3f32.sqrt();
        let (tau_k, emit_k) = (p.density_scale.max(0.0) * diag, p.emission * diag);
        let inv_te = 1.0 / p.emission_temperature.max(1e-6);
        // Samples in a block interpolate cells up to one beyond it, so look there too.
        let reach =
            |c: usize, n: usize| (c * BLOCK).saturating_sub(1)..(c * BLOCK + BLOCK + 1).min(n);
        let occ: Vec<bool> = (0..bd.len())
            .into_par_iter()
            .map(|b| {
                let (bi, bj, bk) = bd.ijk(b);
                let hot = |c: usize| {
                    let t = temperature.map_or(0.0, |t| t.data[c]);
                    temperature.is_some_and(|_| blackbody(t * inv_te).x * emit_k > SKIP_EPS)
                        || flame.is_some_and(|f| {
                            flame_colour.at(f.data[c], t).max_element() * diag > SKIP_EPS
                        })
                };
                reach(bk, d.nz).any(|k| {
                    reach(bj, d.ny).any(|j| {
                        reach(bi, d.nx).any(|i| {
                            let c = d.idx(i, j, k);
                            vol.density[c] * tau_k > SKIP_EPS || hot(c)
                        })
                    })
                })
            })
            .collect();
        let hi = origin + extent(d, dx);
        let occ_bounds = bounds(bd, BLOCK as f32 * dx, origin, |b| occ[b]);
        let solid_bounds = solid.and_then(|s| bounds(d, dx, origin, |c| s[c] != 0));
        let div = 2usize.max(d.nx.max(d.ny).max(d.nz).div_ceil(MAX_SHADOW_RES));
        let coarse = Coarse::new(vol, p, div);
        let shadow = coarse.transmittance(light_dir(p));
        let ground_shadow = p
            .ground
            .then(|| GroundShadow::new(&coarse, light_dir(p), vol.ground));
        Self {
            dims: d,
            dx,
            origin,
            hi,
            ground: vol.ground,
            density: Field::new(d, vol.density),
            temperature,
            flame,
            flame_colour,
            soot,
            solid,
            occ,
            bdims: bd,
            occ_bounds: occ_bounds.map(|(l, h)| (l, h.min(hi))),
            solid_bounds,
            coarse,
            shadow,
            ground_shadow: ground_shadow.flatten(),
        }
    }

    fn shadow_at(&self, pt: Vec3) -> f32 {
        let f = Field::new(self.coarse.dims, &self.shadow);
        f.sample((pt - self.origin) / self.coarse.cdx - 0.5)
    }

    /// First solid cell along the ray within [t0, t1], by a 3D DDA over the fine grid:
    /// (distance, outward normal of the face the ray came in through).
    fn first_solid(
        &self,
        ro: Vec3,
        rd: Vec3,
        t0: f32,
        t1: f32,
        axis: usize,
    ) -> Option<(f32, Vec3)> {
        let (solid, (lo, hi)) = (self.solid?, self.solid_bounds?);
        let (a, b, s_axis) = ray_box(ro, rd, lo, hi)?;
        let (ta, tb) = (t0.max(a), t1.min(b));
        if ta > tb {
            return None;
        }
        let face = |ax: usize| {
            let mut n = Vec3::ZERO;
            n[ax] = -rd[ax].signum();
            n
        };
        // An eye inside a solid has no entry face; let the surface face the eye.
        let mut normal = if ta <= 0.0 {
            -rd
        } else {
            face(if a >= t0 { s_axis } else { axis })
        };
        let d = self.dims;
        let n = [d.nx as i64, d.ny as i64, d.nz as i64];
        let g = (ro + rd * ta - self.origin) / self.dx;
        let (mut cell, mut step) = ([0i64; 3], [0i64; 3]);
        let (mut t_next, mut t_delta) = ([f32::INFINITY; 3], [f32::INFINITY; 3]);
        for ax in 0..3 {
            cell[ax] = (g[ax].floor() as i64).clamp(0, n[ax] - 1);
            if rd[ax].abs() > 1e-12 {
                step[ax] = if rd[ax] > 0.0 { 1 } else { -1 };
                let edge = (cell[ax] + i64::from(rd[ax] > 0.0)) as f32;
                t_next[ax] = (self.origin[ax] + edge * self.dx - ro[ax]) / rd[ax];
                t_delta[ax] = self.dx / rd[ax].abs();
            }
        }
        let mut t = ta;
        for _ in 0..n[0] + n[1] + n[2] + 3 {
            if solid[d.idx(cell[0] as usize, cell[1] as usize, cell[2] as usize)] != 0 {
                return Some((t, normal));
            }
            let ax = (0..3)
                .min_by(|&i, &j| t_next[i].total_cmp(&t_next[j]))
                .unwrap_or(0);
            cell[ax] += step[ax];
            if t_next[ax] > tb || cell[ax] < 0 || cell[ax] >= n[ax] {
                return None;
            }
            t = t_next[ax].max(t);
            t_next[ax] += t_delta[ax];
            normal = face(ax);
        }
        None
    }
}

/// A camera ray's march through the gas.
struct March {
    radiance: Vec3,
    trans: f32,
    emission: Vec3,
    direct: Vec3,
    /// Σ (opacity added) × distance, and Σ opacity added.
    depth_sum: f32,
    opacity: f32,
}

struct Scene<'a> {
    p: &'a RenderParams,
    light: Vec3,
    light_rad: Vec3,
    amb_rad: Vec3,
    /// Largest side of the domain, metres: sets the checker size and the ground's fade.
    size: f32,
    vol: Option<Prepared<'a>>,
}

impl<'a> Scene<'a> {
    fn new(vol: &Volume<'a>, p: &'a RenderParams) -> Self {
        let light_rad = p.light_color * p.light_intensity;
        let size = vol.box_size;
        Self {
            p,
            light: light_dir(p),
            light_rad,
            amb_rad: light_rad * p.ambient,
            size: if size.is_finite() && size > 0.0 {
                size
            } else {
                1.0
            },
            vol: valid(vol).then(|| Prepared::new(vol, p)),
        }
    }

    fn background(&self, rd: Vec3) -> Vec3 {
        let t = (rd.y * 0.5 + 0.5).clamp(0.0, 1.0);
        self.p.background_bottom.lerp(self.p.background_top, t)
    }

    /// What arrives at `ro` from direction `rd`; without `backdrop`, sky and ground are
    /// left out (transparent).
    fn shade(&self, ro: Vec3, rd: Vec3, jitter: f32, backdrop: bool) -> Shade {
        let ground_y = self.vol.as_ref().map_or(0.0, |v| v.ground);
        let (mut far, mut t_far) = (self.background(rd), f32::INFINITY);
        if self.p.ground && rd.y < 0.0 && ro.y > ground_y {
            t_far = (ground_y - ro.y) / rd.y;
            far = self.ground(ro + rd * t_far, t_far, rd);
        }
        let (mut far_alpha, mut far_depth) = if backdrop {
            (1.0, if t_far.is_finite() { t_far } else { FAR_DEPTH })
        } else {
            far = Vec3::ZERO;
            (0.0, FAR_DEPTH)
        };
        let empty = |far: Vec3, alpha: f32, depth: f32| Shade {
            beauty: far,
            alpha,
            emission: Vec3::ZERO,
            direct: Vec3::ZERO,
            depth,
        };
        let Some(v) = &self.vol else {
            return empty(far, far_alpha, far_depth);
        };
        let Some((t0, t1, axis)) = ray_box(ro, rd, v.origin, v.hi) else {
            return empty(far, far_alpha, far_depth);
        };
        let (t0, mut t1) = (t0.max(0.0), t1.min(t_far));
        if let Some((ts, n)) = v.first_solid(ro, rd, t0, t1, axis) {
            t1 = ts;
            far = self.solid(v, ro + rd * ts, n);
            (far_alpha, far_depth) = (1.0, ts);
        }
        let Some((a, b, _)) = v.occ_bounds.and_then(|(lo, hi)| ray_box(ro, rd, lo, hi)) else {
            return empty(far, far_alpha, far_depth);
        };
        let m = self.march(v, ro, rd, (t0.max(a), t1.min(b)), jitter);
        let gas_alpha = 1.0 - m.trans;
        Shade {
            beauty: m.radiance + far * m.trans,
            alpha: gas_alpha + far_alpha * m.trans,
            emission: m.emission,
            direct: m.direct,
            depth: if m.opacity > 1e-6 {
                m.depth_sum / m.opacity
            } else {
                far_depth
            },
        }
    }

    /// Single scattering plus emission over `span` of the ray.
    fn march(&self, v: &Prepared, ro: Vec3, rd: Vec3, span: (f32, f32), jitter: f32) -> March {
        let p = self.p;
        let h = p.step.max(0.05) * v.dx;
        let sigma_k = p.density_scale.max(0.0);
        let scatter = p.smoke_color * p.albedo * sigma_k;
        let soot_scatter = p.soot_color * sigma_k;
        let light = self.light_rad * henyey_greenstein(rd.dot(self.light));
        let inv_te = 1.0 / p.emission_temperature.max(1e-6);
        // Sample positions in fine and coarse cell-centre units are linear in t.
        let (g0, gd) = ((ro - v.origin) / v.dx - 0.5, rd / v.dx);
        let (s0, sd) = ((ro - v.origin) / v.coarse.cdx - 0.5, rd / v.coarse.cdx);
        let shadow = Field::new(v.coarse.dims, &v.shadow);
        // Light transmittance only varies on the coarse grid's scale: look it up at knots a
        // coarse cell apart along the ray and interpolate linearly in between.
        let knot = v.coarse.cdx;
        let (mut ka, mut kb) = ((f32::NEG_INFINITY, 0.0f32), (f32::NEG_INFINITY, 0.0f32));
        let (bd, block_w) = (v.bdims, BLOCK as f32 * v.dx);
        let top = Vec3::new(bd.nx as f32, bd.ny as f32, bd.nz as f32) - 1.0;
        let (mut l, mut trans, mut t, t1) = (Vec3::ZERO, 1.0f32, span.0, span.1);
        let (mut emission, mut direct) = (Vec3::ZERO, Vec3::ZERO);
        let (mut depth_sum, mut opacity) = (0.0f32, 0.0f32);
        // Where the ray leaves the occupied block it is in; only then is the test redone.
        let mut block_end = f32::NEG_INFINITY;
        while t < t1 && trans > T_MIN {
            if t >= block_end {
                let b = ((ro + rd * t - v.origin) / block_w)
                    .floor()
                    .clamp(Vec3::ZERO, top);
                let lo = v.origin + b * block_w;
                let exit = ray_box(ro, rd, lo, lo + block_w).map_or(t + h, |r| r.1);
                // The nudge guarantees progress when t sits exactly on a block face.
                block_end = exit.max(t) + 1e-4 * v.dx;
                if !v.occ[bd.idx(b.x as usize, b.y as usize, b.z as usize)] {
                    t = block_end;
                    continue;
                }
            }
            let seg = h.min(t1 - t);
            let ts = t + jitter * seg;
            t += seg;
            let gc = g0 + gd * ts;
            let rho = v.density.sample(gc).max(0.0);
            let temp = v.temperature.map_or(0.0, |tf| tf.sample(gc));
            let mut emit = if p.emission > 0.0 {
                blackbody(temp * inv_te) * p.emission
            } else {
                Vec3::ZERO
            };
            if let Some(ff) = v.flame {
                emit += v.flame_colour.at(ff.sample(gc), temp);
            }
            let sigma = sigma_k * rho;
            if sigma <= 0.0 && emit == Vec3::ZERO {
                continue;
            }
            if ts > kb.0 {
                ka = if ts <= kb.0 + knot {
                    kb
                } else {
                    (ts, shadow.sample(s0 + sd * ts))
                };
                kb = (ka.0 + knot, shadow.sample(s0 + sd * (ka.0 + knot)));
            }
            let lt = ka.1 + (kb.1 - ka.1) * ((ts - ka.0) / knot);
            // rho is smoke + soot; each scatters with its own albedo
            let scattering = match v.soot {
                Some(sf) => {
                    let rs = sf.sample(gc).clamp(0.0, rho);
                    scatter * (rho - rs) + soot_scatter * rs
                }
                None => scatter * rho,
            };
            let source = scattering * (light * lt + self.amb_rad) + emit;
            let x = sigma * seg;
            let st = (-x).exp();
            // Exact integral of a constant source over the segment: (1 − e^{−σs}) / σ.
            let w = if x > 1e-5 { (1.0 - st) / sigma } else { seg };
            l += source * (trans * w);
            emission += emit * (trans * w);
            direct += scattering * light * lt * (trans * w);
            let absorbed = trans * (1.0 - st);
            depth_sum += absorbed * ts;
            opacity += absorbed;
            trans *= st;
        }
        March {
            radiance: l,
            trans,
            emission,
            direct,
            depth_sum,
            opacity,
        }
    }

    fn ground(&self, pt: Vec3, dist: f32, rd: Vec3) -> Vec3 {
        let tile = 0.25 * self.size;
        let odd = ((pt.x / tile).floor() + (pt.z / tile).floor()).rem_euclid(2.0) >= 1.0;
        // Far away the checker would alias; let it melt into the plain ground colour.
        let dim = if odd {
            0.18 * (-dist / (8.0 * self.size)).exp()
        } else {
            0.0
        };
        let gs = self.vol.as_ref().and_then(|v| v.ground_shadow.as_ref());
        let shadow = gs.map_or(1.0, |g| g.at(pt));
        let irradiance = self.light_rad * (self.light.y.max(0.0) * shadow) + self.amb_rad;
        let lit = self.p.ground_color * (1.0 - dim) * irradiance;
        let fog = dist / (30.0 * self.size);
        lit.lerp(self.background(rd), 1.0 - (-fog * fog).exp())
    }

    fn solid(&self, v: &Prepared, pt: Vec3, n: Vec3) -> Vec3 {
        // The shadow is read half a cell outside the face, in the gas the face borders.
        let lt = v.shadow_at(pt + n * (0.5 * v.dx));
        SOLID_ALBEDO * (self.light_rad * (n.dot(self.light).max(0.0) * lt) + self.amb_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::field::on_threads;

    /// An independent copy of the output transform, so the backdrop test checks the formula.
    fn expected_u8(c: Vec3) -> [u8; 3] {
        let f = |x: f32| {
            let y = ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0);
            let s = if y <= 0.003_130_8 {
                12.92 * y
            } else {
                1.055 * y.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0).round() as u8
        };
        [f(c.x), f(c.y), f(c.z)]
    }

    /// Density on an n³ unit domain: a sphere (hard) or a Gaussian of width r around `c`.
    fn blob(n: usize, c: Vec3, r: f32, rho: f32, hard: bool) -> Vec<f32> {
        let d = Dims::new(n, n, n);
        let at = |i: usize| {
            let (a, b, k) = d.ijk(i);
            let q = (Vec3::new(a as f32, b as f32, k as f32) + 0.5) / n as f32 - c;
            match hard {
                true => rho * f32::from(u8::from(q.length() < r)),
                false => rho * (-q.length_squared() / (2.0 * r * r)).exp(),
            }
        };
        (0..d.len()).map(at).collect()
    }

    fn vol(n: usize, density: &[f32]) -> Volume<'_> {
        let (dims, dx) = (Dims::new(n, n, n), 1.0 / n as f32);
        Volume {
            dims,
            dx,
            origin: Vec3::ZERO,
            ground: 0.0,
            box_size: extent(dims, dx).max_element(),
            density,
            channels: [None; COUNT],
            solid: None,
        }
    }

    /// Soot absorbs per unit density as smoke does and scatters with its own albedo: a
    /// blob of soot has the alpha of the same blob of smoke, is darker with a dark
    /// soot_color, and is the same picture when soot_color is the smoke's scattering
    /// (smoke_color × albedo); half smoke, half soot lies between the two.
    #[test]
    fn soot_absorbs_as_smoke_does_and_scatters_its_own_albedo() {
        let n = 24;
        let b = blob(n, Vec3::splat(0.5), 0.2, 0.08, false);
        let zero = vec![0.0; b.len()];
        let half: Vec<f32> = b.iter().map(|x| 0.5 * x).collect();
        let p = small(40, 30, false);
        let with_soot = |smoke: &[f32], soot: &[f32], p: &RenderParams| {
            let mut v = vol(n, smoke);
            v.channels = shaded(&[(Channel::Soot, soot)]);
            render_passes(&v, p, false)
        };
        let smoke = render_passes(&vol(n, &b), &p, false);
        let soot = with_soot(&zero, &b, &p);
        let mixed = with_soot(&half, &half, &p);
        let sum = |ps: &Passes, k: usize| ps.rgba.iter().map(|c| c[k] as f64).sum::<f64>();
        let (a_smoke, a_soot, a_mixed) = (sum(&smoke, 3), sum(&soot, 3), sum(&mixed, 3));
        assert!(a_smoke > 1.0, "the blob is seen: {a_smoke}");
        for a in [a_soot, a_mixed] {
            assert!(
                (a - a_smoke).abs() < 1e-4 * a_smoke,
                "alpha {a} vs {a_smoke}"
            );
        }
        let (l_smoke, l_soot, l_mixed) = (sum(&smoke, 1), sum(&soot, 1), sum(&mixed, 1));
        assert!(
            l_soot < 0.4 * l_smoke,
            "soot is dark: {l_soot} vs {l_smoke}"
        );
        assert!(
            l_soot < l_mixed && l_mixed < l_smoke,
            "{l_soot} {l_mixed} {l_smoke}"
        );
        let white = RenderParams {
            soot_color: p.smoke_color * p.albedo,
            ..p.clone()
        };
        let same = with_soot(&zero, &b, &white);
        for (x, y) in same.rgba.iter().zip(&smoke.rgba) {
            for k in 0..4 {
                assert!(
                    (x[k] - y[k]).abs() <= 1e-5 * (1.0 + y[k].abs()),
                    "{x:?} vs {y:?}"
                );
            }
        }
    }

    /// The render node's defaults for a small w×h image, with or without the ground, and
    /// a thin smoke (8 per unit density) that the tests' blobs do not saturate.
    fn small(w: u32, h: u32, ground: bool) -> RenderParams {
        RenderParams {
            width: w,
            height: h,
            ground,
            density_scale: 8.0,
            ..crate::nodes::render::defaults()
        }
    }

    fn px(v: &Volume, p: &RenderParams, x: u32, y: u32) -> [u8; 3] {
        render(v, p).get_pixel(x, y).0
    }

    fn brightness(c: [u8; 3]) -> i32 {
        c.iter().map(|&v| i32::from(v)).sum()
    }

    #[test]
    fn empty_volume_renders_the_backdrop_gradient() {
        let density = vec![0.0; 16 * 16 * 16];
        let mut p = small(31, 21, false);
        (p.camera_position, p.camera_target) = (Vec3::new(0.5, 0.5, 3.0), Vec3::splat(0.5));
        let img = render(&vol(16, &density), &p);
        let ty = (p.fov_deg.to_radians() * 0.5).tan();
        for y in 0..p.height {
            // Centre column of a level camera: the ray is fwd + up·s, so its y is s/√(1+s²).
            let s = ty * (1.0 - (y as f32 + 0.5) / p.height as f32 * 2.0);
            let t = 0.5 * (s / (1.0 + s * s).sqrt()) + 0.5;
            let want = expected_u8(p.background_bottom * (1.0 - t) + p.background_top * t);
            let got = img.get_pixel(15, y).0;
            let off = (0..3).map(|c| (i32::from(got[c]) - i32::from(want[c])).abs());
            assert!(off.max() <= Some(1), "row {y}: {got:?} vs {want:?}");
        }
        assert_ne!(img.get_pixel(15, 0), img.get_pixel(15, 20), "no gradient");
    }

    #[test]
    fn shadow_volume_follows_beer_lambert_through_a_slab() {
        let (d, dx, k) = (Dims::new(48, 32, 48), 1.0 / 16.0, 2.0);
        let density: Vec<f32> = (0..d.len())
            .map(|c| f32::from(u8::from(d.ijk(c).1 >= 16)))
            .collect();
        let v = Volume {
            dims: d,
            dx,
            ..vol(1, &density)
        };
        let check = |dir: Vec3, div: usize, (i, j, l): (usize, usize, usize), path: f32| {
            let p = RenderParams {
                light_direction: dir,
                density_scale: k,
                ..crate::nodes::render::defaults()
            };
            let (cd, t) = transmittance_volume(&v, &p, div);
            let (got, want) = (t[cd.idx(i, j, l)], (-k * 1.0 * path).exp());
            assert!(
                (got / want - 1.0).abs() < 0.03,
                "div {div} ({i},{j},{l}): {got} vs {want}"
            );
        };
        // Below the 1 m slab of unit density, light straight above.
        check(Vec3::Y, 1, (24, 4, 24), 1.0);
        check(Vec3::Y, 2, (12, 2, 12), 1.0);
        // Inside it: from the cell centre (y = 24.5 dx) to the top (32 dx).
        check(Vec3::Y, 1, (24, 24, 24), 7.5 * dx);
        check(Vec3::Y, 1, (24, 31, 24), 0.5 * dx);
        // 30° off vertical the path grows by 1/cos 30°; the light vector's length is moot.
        let dir = Vec3::new(0.5, 0.75f32.sqrt(), 0.0) * 3.0;
        check(dir, 1, (24, 4, 24), 1.0 / 0.75f32.sqrt());
        check(dir, 2, (12, 2, 12), 1.0 / 0.75f32.sqrt());
        let (cd, t) = transmittance_volume(&v, &crate::nodes::render::defaults(), 3);
        assert_eq!(cd, Dims::new(16, 11, 16));
        assert!(t.iter().all(|x| (0.0..=1.0).contains(x)));
    }

    #[test]
    fn denser_smoke_hides_more_and_hot_gas_glows() {
        let n = 24;
        let empty = vec![0.0; n * n * n];
        let p = small(21, 21, false).framed(&vol(n, &empty));
        // Lit from the eye against black, smoke brightens with density as 1 − e^{−2τ}; with
        // no light at all it is a pure absorber and the backdrop can only darken.
        let mut front = p.clone();
        (front.background_top, front.background_bottom) = (Vec3::ZERO, Vec3::ZERO);
        front.light_direction = p.camera_position - p.camera_target;
        let dark = RenderParams {
            light_intensity: 0.0,
            ..p.clone()
        };
        assert_eq!(brightness(px(&vol(n, &empty), &front, 10, 10)), 0);
        let (mut lit, mut absorbed) = (0, brightness(px(&vol(n, &empty), &dark, 10, 10)));
        for rho in [0.05, 0.2, 0.8, 3.2] {
            let d = blob(n, Vec3::splat(0.5), 0.15, rho, false);
            let (a, b) = (
                brightness(px(&vol(n, &d), &front, 10, 10)),
                brightness(px(&vol(n, &d), &dark, 10, 10)),
            );
            assert!(
                a > lit && b < absorbed,
                "rho {rho}: lit {lit} -> {a}, absorber {absorbed} -> {b}"
            );
            (lit, absorbed) = (a, b);
        }
        let d = blob(n, Vec3::splat(0.5), 0.15, 0.2, false);
        let temp = blob(n, Vec3::splat(0.5), 0.15, 1000.0, false);
        let hot = Volume {
            channels: shaded(&[(Channel::Temperature, &temp)]),
            ..vol(n, &d)
        };
        let off = px(&hot, &p, 10, 10);
        let on = px(
            &hot,
            &RenderParams {
                emission: 3.0,
                emission_temperature: 1000.0,
                ..p.clone()
            },
            10,
            10,
        );
        assert!(
            on[0] > off[0] + 10,
            "emission should redden: {off:?} -> {on:?}"
        );
        assert!(
            on[0] > on[1] && on[1] > on[2],
            "hot gas is warm-coloured: {on:?}"
        );
    }

    #[test]
    fn a_blob_shadows_the_ground_below_it() {
        let n = 32;
        let d = blob(n, Vec3::new(0.5, 0.6, 0.5), 0.15, 5.0, true);
        let mut p = small(21, 21, true);
        (p.light_direction, p.density_scale) = (Vec3::Y, 10.0);
        // The centre pixel sees the ground under the blob, past it, not through it.
        (p.camera_position, p.camera_target) = (Vec3::new(0.5, 1.2, 2.5), Vec3::new(0.5, 0.0, 0.5));
        let under = px(&vol(n, &d), &p, 10, 10);
        // The same view 2 m aside (8 checker tiles, so the same tile shade) sees open ground.
        let mut q = p.clone();
        q.camera_position.x -= 2.0;
        q.camera_target.x -= 2.0;
        let open = px(&vol(n, &d), &q, 10, 10);
        assert!(
            (0..3).all(|c| f32::from(under[c]) < 0.75 * f32::from(open[c])),
            "{under:?} vs {open:?}"
        );
        // Without the blob both views agree, so the difference is the shadow.
        let none = vec![0.0; d.len()];
        let bare = px(&vol(n, &none), &p, 10, 10);
        assert!(
            (0..3).all(|c| bare[c].abs_diff(open[c]) <= 1),
            "{bare:?} vs {open:?}"
        );
    }

    /// Smoke, a hot core and a solid box, as (density, temperature, solid).
    fn busy_scene(n: usize) -> (Vec<f32>, Vec<f32>, Vec<u8>) {
        let d = blob(n, Vec3::new(0.45, 0.55, 0.5), 0.12, 2.0, false);
        let t = blob(n, Vec3::new(0.45, 0.5, 0.5), 0.08, 1200.0, false);
        let dm = Dims::new(n, n, n);
        let inside = |c: usize| {
            let (i, j, k) = dm.ijk(c);
            (n * 5 / 8 < i && i < n * 7 / 8) && j < n / 3 && (n / 4 < k && k < n * 3 / 4)
        };
        (d, t, (0..dm.len()).map(|c| u8::from(inside(c))).collect())
    }

    #[test]
    fn same_bytes_for_any_thread_count() {
        let n = 32;
        let (d, t, s) = busy_scene(n);
        let v = Volume {
            channels: shaded(&[(Channel::Temperature, &t)]),
            solid: Some(&s),
            ..vol(n, &d)
        };
        let p = RenderParams {
            emission: 2.0,
            ..small(64, 48, true)
        }
        .framed(&v);
        let images: Vec<Vec<u8>> = [1, 2, 3]
            .iter()
            .map(|&k| on_threads(k, || render(&v, &p).into_raw()))
            .collect();
        assert!(images[0] == images[1] && images[0] == images[2]);
        // The scene must hold something, or the comparison proves little.
        let bg = render(&vol(n, &vec![0.0; d.len()]), &p).into_raw();
        assert_ne!(images[0], bg);
    }

    #[test]
    fn solid_cells_are_grey_opaque_surfaces() {
        let (n, dm) = (16, Dims::new(16, 16, 16));
        let d = vec![0.0; dm.len()];
        let in_cube = |c: usize| {
            let (i, j, k) = dm.ijk(c);
            [i, j, k].iter().all(|x| (4..12).contains(x))
        };
        let s: Vec<u8> = (0..dm.len()).map(|c| u8::from(in_cube(c))).collect();
        let v = Volume {
            solid: Some(&s),
            ..vol(n, &d)
        };
        let p = RenderParams {
            light_color: Vec3::ONE,
            ..small(21, 21, false)
        }
        .framed(&v);
        let (hit, bg) = (px(&v, &p, 10, 10), px(&vol(n, &d), &p, 10, 10));
        assert!(
            hit != bg && hit[0] == hit[1] && hit[1] == hit[2],
            "grey: {hit:?} vs {bg:?}"
        );
        // The front (+z) face is lit by the default light, so it beats ambient alone.
        let amb = px(
            &v,
            &RenderParams {
                light_direction: Vec3::NEG_Z,
                ..p.clone()
            },
            10,
            10,
        );
        assert!(hit[0] > amb[0] + 20, "{hit:?} vs {amb:?}");
        // Smoke in front of the surface hides part of it.
        let fog = vec![1.0; dm.len()];
        let veiled = px(
            &Volume {
                solid: Some(&s),
                ..vol(n, &fog)
            },
            &p,
            10,
            10,
        );
        assert_ne!(veiled, hit);
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        let n = 8;
        let (d, t, s) = busy_scene(n);
        let v = Volume {
            channels: shaded(&[(Channel::Temperature, &t)]),
            solid: Some(&s),
            ..vol(n, &d)
        };
        let hot = RenderParams {
            emission: 1.0,
            ..small(9, 7, true)
        };
        for (w, h) in [(0, 0), (0, 7), (7, 0), (1, 1), (1, 5), (2, 1)] {
            let img = render(
                &v,
                &RenderParams {
                    width: w,
                    height: h,
                    ..hot.clone()
                },
            );
            assert_eq!(
                (img.dimensions(), img.as_raw().len()),
                ((w, h), (w * h * 3) as usize)
            );
        }
        // The eye inside the gas, inside a solid, looking straight down, up, and nowhere.
        let c = Vec3::splat(0.5);
        let views = [
            (Vec3::splat(0.45), Vec3::X),
            (Vec3::new(0.75, 0.1, 0.5), Vec3::ZERO),
            (c, -Vec3::Y),
            (c, 2.0 * Vec3::Y),
            (c, c),
        ];
        for (eye, target) in views {
            let q = RenderParams {
                camera_position: eye,
                camera_target: target,
                ..hot.clone()
            };
            assert_eq!(render(&v, &q).dimensions(), (9, 7));
        }
        let inside = RenderParams {
            camera_position: c,
            camera_target: Vec3::X,
            ..hot.clone()
        };
        let empty = vec![0.0; d.len()];
        assert_ne!(
            render(&v, &inside),
            render(&vol(n, &empty), &inside),
            "the eye in the gas sees it"
        );
        // Empty, short and single-cell volumes; odd parameters.
        let e = Volume {
            dims: Dims::new(0, 0, 0),
            ..vol(n, &[])
        };
        assert_eq!(render(&e, &hot).dimensions(), (9, 7));
        assert!(transmittance_volume(&e, &hot, 2).1.is_empty());
        let short = Volume {
            density: &d[..10],
            channels: shaded(&[(Channel::Temperature, &t[..3])]),
            solid: Some(&s[..1]),
            ..vol(4, &d)
        };
        render(&short, &hot);
        let one = [3.0f32];
        let single = Volume {
            dims: Dims::new(1, 1, 1),
            dx: 1.0,
            channels: shaded(&[(Channel::Temperature, &one)]),
            ..vol(1, &one)
        };
        let mut odd = hot.clone();
        (
            odd.step,
            odd.fov_deg,
            odd.light_direction,
            odd.emission_temperature,
        ) = (0.0, 0.0, Vec3::ZERO, 0.0);
        render(&single, &odd);
        for div in [0, 1, 3, 100] {
            let (cd, tv) = transmittance_volume(&v, &hot, div);
            assert_eq!(cd.len(), tv.len());
        }
    }

    /// `cargo test --lib render::tests::timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn timing_960x540_of_a_128_cubed_blob() {
        let n = 128;
        let d = blob(n, Vec3::splat(0.5), 0.15, 2.0, false);
        let v = vol(n, &d);
        let p = small(960, 540, true).framed(&v);
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let best = |q: &RenderParams| {
                let run = || pool.install(|| time(|| render(&v, q)));
                (0..3).map(|_| run()).min().unwrap()
            };
            let sv = pool.install(|| time(|| transmittance_volume(&v, &p, 2)));
            let bare = RenderParams {
                ground: false,
                ..p.clone()
            };
            eprintln!(
                "{threads} thread(s): {:?}, no ground {:?}, shadow volume {sv:?}",
                best(&p),
                best(&bare)
            );
        }
        render(&v, &p)
            .save(std::env::temp_dir().join("gasfx_render_timing.png"))
            .unwrap();
    }

    fn time<T>(f: impl FnOnce() -> T) -> std::time::Duration {
        let t0 = std::time::Instant::now();
        std::hint::black_box(f());
        t0.elapsed()
    }
}
