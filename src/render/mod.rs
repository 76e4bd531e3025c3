//! CPU volume ray-marcher: turns one frame's smoke, soot, temperature, flame and solids
//! into an sRGB image and linear passes. `camera.rs` (the eye's rays), `march.rs` (the
//! march through the gas), `lights.rs` (shadows and the phase function), `solids.rs`
//! (solid surfaces, traced from their signed distance, and the ground), `fire.rs` (blackbody emission), `tone.rs` (tone
//! mapping), `field.rs` (trilinear lookups).

use crate::sim::Dims;
use crate::sim::channels::{COUNT, Channel};
use crate::sim::shapes::Shape;
use glam::Vec3;
use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

mod camera;
mod field;
mod fire;
mod lights;
mod march;
mod solids;
mod tone;

#[cfg(test)]
mod tests;

use camera::*;
use field::*;
use fire::*;
use lights::*;
use march::*;
use solids::Surface;

pub use fire::{
    AMBIENT_K, FLAME_REFERENCE_K, FlameTable, GPU_TABLE_ENTRIES, GPU_TABLE_STEP_K,
    blackbody_relative_luminance, blackbody_rgb, blackbody_xyz, luminance,
};
pub use lights::{LightTerms, SkyLight};
pub use march::{FlamePoint, flame_point_light};
pub use tone::encode;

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
    /// 1 = solid obstacle cell, drawn as a grey surface where there is no `surface`.
    pub solid: Option<&'a [u8]>,
    /// The obstacles where they are at this frame: their surfaces are ray-traced from
    /// the signed distance (smooth, at any resolution), shadowed by the smoke and
    /// shadowing it and the ground. None: the `solid` cells are drawn instead.
    pub surface: Option<&'a Shape>,
    /// The gas's motion, for motion blur (`RenderParams::shutter`); None: none.
    pub motion: Option<Motion<'a>>,
}

/// The gas's velocity at this frame, for motion blur.
#[derive(Clone, Copy)]
pub struct Motion<'a> {
    /// Cell-centred velocity components, m/s, each len = dims.len().
    pub velocity: [&'a [f32]; 3],
    /// Seconds a frame lasts (the shutter is a fraction of it).
    pub frame_seconds: f32,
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
    /// Luminance per metre per unit of flame of gas at [`FLAME_REFERENCE_K`] (2,000 K),
    /// before `flame_exposure`; gas at another temperature (ambient 300 K plus the
    /// temperature above it) glows in its blackbody colour and brighter or dimmer by
    /// Planck's law ([`FlameTable`]).
    pub flame_intensity: f32,
    /// Flame brightness in stops (×2^flame_exposure).
    pub flame_exposure: f32,
    /// How strongly the flame lights the gas, solids and ground around it: a point
    /// light at the flame's centre carrying this times all the flame emits (0: the
    /// flame lights nothing, as in files before version 5).
    pub flame_light: f32,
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
    /// Camera rays a pixel (at least 1), spread over it by a low-discrepancy pattern and
    /// averaged in linear radiance: anti-aliasing.
    pub samples: u32,
    /// Octaves of attenuated single scattering that stand in for multiple scattering
    /// (Wrenninge, Villemin, Hery 2017): octave i is lit through the smoke's
    /// transmittance to the power 0.5^i (light that has scattered on reaches deeper),
    /// adds 0.5^i of its light and scatters with the phase's eccentricity × 0.5^i. Dense
    /// smoke glows through at its core instead of going flat and dark. 1: single
    /// scattering (files before version 5).
    pub octaves: u32,
    /// A second directional light (a fill): direction toward it, colour, strength (0:
    /// off). Shadowed by the smoke like the key light.
    pub fill_direction: Vec3,
    pub fill_color: Vec3,
    pub fill_intensity: f32,
    /// A point light (a fire's glow on its smoke, a pad light): position, colour and
    /// intensity, the irradiance at 1 m (falling off as 1/d²; 0: off). Shadowed by the
    /// smoke.
    pub point_position: Vec3,
    pub point_color: Vec3,
    pub point_intensity: f32,
    /// Motion blur: how long the shutter is open, as a fraction of a frame, centred on
    /// the frame (0: off; 0.5 is a film camera's 180° shutter). Each camera ray sees the
    /// gas at its own moment of the interval, carried there by the volume's velocity
    /// (`Volume::motion`), as Cycles blurs a VDB by its `vel` grid.
    #[serde(default)]
    pub shutter: f32,
    /// Depth of field: the thin lens's radius, metres (0: a pinhole, all sharp).
    #[serde(default)]
    pub aperture: f32,
    /// Distance to the plane in focus along the view, metres (0: the camera target's).
    #[serde(default)]
    pub focus_distance: f32,
    /// What the light strengths mean ([`LightUnits`]).
    #[serde(default)]
    pub light_units: LightUnits,
}

/// What the render node's light strengths mean.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LightUnits {
    /// gasfx's own (files before version 6): the phase function peaks near 1 (the
    /// Henyey–Greenstein lobe without its 1/4π), surfaces reflect albedo × irradiance,
    /// and `ambient` is a fraction of the key light, in its colour.
    #[default]
    Gasfx,
    /// Cycles': `light_intensity` is a sun's strength (irradiance, W/m²), the phase
    /// function integrates to 1 over the sphere, surfaces are Lambertian (albedo/π), and
    /// `ambient` is the strength of a world whose colour is the backdrop's mean — the
    /// smoke is lit as Cycles lights it from a sun of that strength and that world (the
    /// world unshadowed here).
    Cycles,
}

impl RenderParams {
    /// The flame's brightness: `flame_intensity × 2^flame_exposure` (one home for the CPU
    /// renderer and the GPU viewport).
    pub fn flame_scale(&self) -> f32 {
        self.flame_intensity.max(0.0) * 2f32.powf(self.flame_exposure)
    }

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

/// The pinhole camera of a render, as the renderer casts its rays: for outputs that
/// relate pixels and world points (a flipbook's motion vectors and normals).
pub struct Lens(Camera);

impl Lens {
    pub fn new(p: &RenderParams) -> Self {
        Self(Camera::new(p))
    }

    /// The eye.
    pub fn eye(&self) -> Vec3 {
        self.0.pos
    }

    /// The unit ray through the centre of pixel (x, y).
    pub fn ray(&self, x: usize, y: usize) -> Vec3 {
        self.0.ray(x, y)
    }

    /// (forward, right, up), unit vectors.
    pub fn basis(&self) -> (Vec3, Vec3, Vec3) {
        (self.0.fwd, self.0.right, self.0.up)
    }

    /// The image point (in pixels, (0, 0) the top left corner) that `point` projects to;
    /// None where it lies at or behind the eye's plane.
    pub fn project(&self, point: Vec3) -> Option<(f32, f32)> {
        let c = &self.0;
        let d = point - c.pos;
        let z = d.dot(c.fwd);
        if z.is_nan() || z <= 1e-6 {
            return None;
        }
        let sx = d.dot(c.right) / (z * c.tan.0);
        let sy = d.dot(c.up) / (z * c.tan.1);
        Some(((sx + 1.0) * 0.5 * c.size.0, (1.0 - sy) * 0.5 * c.size.1))
    }
}

/// A cell-centred field's clamped trilinear value at world point `x` (cells of side
/// `dx` from `origin`), the renderer's own lookup.
pub fn sample(dims: Dims, dx: f32, origin: Vec3, data: &[f32], x: Vec3) -> f32 {
    Field::new(dims, data).sample((x - origin) / dx - 0.5)
}

/// Forward lobe of the Henyey–Greenstein phase function: smoke scatters mildly forward.
pub(super) const HG_G: f32 = 0.25;
/// Side of an empty-space-skipping block, cells.
pub(super) const BLOCK: usize = 8;
/// The shadow volume never exceeds this many cells per axis, which bounds its cost.
pub(super) const MAX_SHADOW_RES: usize = 64;
/// The most cells of the sky-light volume along an axis.
pub(super) const MAX_SKY_RES: usize = 32;
/// A block whose optical depth (or emitted radiance) across its diagonal is below this is
/// skipped: the error is far below one 8-bit level, and smoke tails no longer cost a march.
pub(super) const SKIP_EPS: f32 = 2e-5;
/// Light marches stop at this optical depth (transmittance 1e-5).
pub(super) const TAU_MAX: f32 = 11.5;
/// Camera marches stop once this little of what lies behind remains visible.
pub(super) const T_MIN: f32 = 1e-4;
/// The obstacles' and the grid's solid cells' albedo (the GPU viewport's too).
pub const SOLID_ALBEDO: f32 = 0.3;

/// Renders the volume to an 8-bit sRGB image (row-major RGB, top row first).
pub fn render(vol: &Volume, p: &RenderParams) -> RgbImage {
    let mut img = RgbImage::new(p.width, p.height);
    if p.width == 0 || p.height == 0 {
        return img;
    }
    let ext = extinction(vol);
    let vol = marched(vol, &ext);
    let mut scene = Scene::new(&vol, p);
    scene.passes = false;
    let cam = Camera::new(p);
    // Every pixel depends only on its own coordinates: the image is the same for any split.
    img.par_chunks_mut(p.width as usize * 3)
        .enumerate()
        .for_each_init(Knots::new, |knots, (y, row)| {
            for (x, px) in row.chunks_exact_mut(3).enumerate() {
                let c = pixel(&scene, &cam, p.samples, x, y, true, knots).beauty;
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
    /// Key light scattered by the gas toward the camera (shadowed; its octaves of
    /// multiple scattering included).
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
        .map_init(Knots::new, |knots, i| {
            let (x, y) = (i % w, i / w);
            pixel(&scene, &cam, p.samples, x, y, backdrop, knots)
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

/// What pixel (x, y) sees: one ray through its centre, or the mean of `samples` rays
/// spread over it ([`PixelSamples`]) in linear radiance, alpha and passes, the depth the
/// nearest of theirs. Depends only on the pixel: the same for any thread count.
#[allow(clippy::too_many_arguments)]
fn pixel(
    scene: &Scene,
    cam: &Camera,
    samples: u32,
    x: usize,
    y: usize,
    backdrop: bool,
    knots: &mut Knots,
) -> Shade {
    let n = samples.max(1);
    // a lens or a shutter spreads even one sample over them
    let spread = cam.aperture > 0.0 || scene.blurs();
    if n == 1 && !spread {
        let rd = cam.ray(x, y);
        knots.next_pixel(cam.pos, rd);
        return scene.shade(cam.pos, rd, pixel_jitter(x, y), 0.0, backdrop, knots);
    }
    let mut sum = Shade {
        beauty: Vec3::ZERO,
        alpha: 0.0,
        emission: Vec3::ZERO,
        direct: Vec3::ZERO,
        depth: FAR_DEPTH,
    };
    let samples = PixelSamples::new(x, y);
    let point = |k: u32| {
        if n == 1 {
            (x as f32 + 0.5, y as f32 + 0.5, pixel_jitter(x, y))
        } else {
            samples.at(k)
        }
    };
    let mut add = |s: Shade| {
        sum.beauty += s.beauty;
        sum.alpha += s.alpha;
        sum.emission += s.emission;
        sum.direct += s.direct;
        sum.depth = sum.depth.min(s.depth);
    };
    if spread {
        for k in 0..n {
            let (fx, fy, jitter) = point(k);
            let (lens, time) = lens_time_sample(x, y, k);
            let (ro, rd) = cam.ray_lens(fx, fy, lens);
            // rays through other points of the lens or at other moments share no knots
            knots.next_pixel(ro, rd);
            add(scene.shade(ro, rd, jitter, time, backdrop, knots));
        }
    } else {
        // the rays' directions four at a time before their marches: their divisions and
        // square roots then overlap (one after each march, they wait on each other)
        for k0 in (0..n).step_by(4) {
            let m = (n - k0).min(4) as usize;
            let mut rays = [(Vec3::ZERO, 0.0f32); 4];
            for (k, r) in (k0..).zip(&mut rays[..m]) {
                let (fx, fy, jitter) = point(k);
                *r = (cam.ray_at(fx, fy), jitter);
            }
            if k0 == 0 {
                knots.next_pixel(cam.pos, rays[0].0);
            }
            if m == 4 && scene.packs() {
                for s in scene.shade4(cam.pos, &rays, backdrop, knots) {
                    add(s);
                }
            } else {
                for &(rd, jitter) in &rays[..m] {
                    add(scene.shade(cam.pos, rd, jitter, 0.0, backdrop, knots));
                }
            }
        }
    }
    let w = 1.0 / n as f32;
    Shade {
        beauty: sum.beauty * w,
        alpha: sum.alpha * w,
        emission: sum.emission * w,
        direct: sum.direct * w,
        depth: sum.depth,
    }
}

/// What one camera ray sees.
#[derive(Debug, Clone, Copy)]
pub(super) struct Shade {
    /// Radiance of the whole ray, premultiplied (the backdrop in it if asked for).
    pub(super) beauty: Vec3,
    pub(super) alpha: f32,
    pub(super) emission: Vec3,
    pub(super) direct: Vec3,
    pub(super) depth: f32,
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

/// The fill light where it is on: (direction toward it, radiance).
pub(crate) fn fill_light(p: &RenderParams) -> Option<(Vec3, Vec3)> {
    let on = p.fill_intensity > 0.0 && p.fill_intensity.is_finite();
    let l = p.fill_direction.try_normalize().filter(|_| on)?;
    Some((l, p.fill_color * p.fill_intensity))
}

/// The point light where it is on: (position, irradiance at 1 m).
pub(crate) fn point_light(p: &RenderParams) -> Option<(Vec3, Vec3)> {
    let on = p.point_intensity > 0.0 && p.point_intensity.is_finite();
    (on && p.point_position.is_finite())
        .then(|| (p.point_position, p.point_color * p.point_intensity))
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
