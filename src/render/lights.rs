//! Light: the coarse shadow volume toward the key light, the sky's light through the
//! smoke, the ground's shadow, and the Henyey–Greenstein phase function.

use super::*;

/// The block-averaged density that light rays march through.
pub(super) struct Coarse {
    pub(super) dims: Dims,
    pub(super) data: Vec<f32>,
    pub(super) origin: Vec3,
    pub(super) cdx: f32,
    /// Where the trilinear coarse density is non-zero, clipped to the domain.
    pub(super) bounds: Option<(Vec3, Vec3)>,
    pub(super) sigma: f32,
}

impl Coarse {
    pub(super) fn new(vol: &Volume, p: &RenderParams, div: usize) -> Self {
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
    pub(super) fn transmittance(&self, light: Vec3) -> Vec<f32> {
        (0..self.dims.len())
            .into_par_iter()
            .map(|c| {
                let (i, j, k) = self.dims.ijk(c);
                let centre = Vec3::new(i as f32, j as f32, k as f32) + 0.5;
                (-self.optical_depth(self.origin + centre * self.cdx, light)).exp()
            })
            .collect()
    }

    /// The sky's light reaching each coarse cell centre through the smoke, per unit of
    /// the unshadowed sky: the mean over [`SKY_DIRECTIONS`] of the isotropic octaves
    /// (`Octaves::isotropic`) through the transmittance toward each. 1 in clear air; the
    /// inside of a dense cloud sees little sky, as it does under a path tracer's world
    /// light (the frame-40 explosion was lit 1.4× as brightly as Cycles lights it
    /// without this: BENCHMARKS.md, session 16). Each direction runs along the lattice's
    /// own points (a running sum of the density from the far side of the grid), so
    /// the whole volume costs a few adds a cell a direction, not a march.
    pub(super) fn sky(&self, octaves: u32) -> Vec<f32> {
        let d = self.dims;
        let o = Octaves::isotropic(octaves);
        let lit: Vec<Vec<f32>> = SKY_DIRECTIONS
            .par_iter()
            .map(|&s| {
                let step = Vec3::new(s[0] as f32, s[1] as f32, s[2] as f32).length() * self.cdx;
                // Σ of the density from the cell on along s (trapezoid: half its own)
                let mut sum = vec![0.0f32; d.len()];
                let order = |c: usize, n: usize, s: i32| if s > 0 { n - 1 - c } else { c };
                let next = |c: usize, n: usize, s: i32| {
                    let m = c as i64 + i64::from(s);
                    (0..n as i64).contains(&m).then_some(m as usize)
                };
                for kk in 0..d.nz {
                    let k = order(kk, d.nz, s[2]);
                    for jj in 0..d.ny {
                        let j = order(jj, d.ny, s[1]);
                        for ii in 0..d.nx {
                            let i = order(ii, d.nx, s[0]);
                            let c = d.idx(i, j, k);
                            let beyond = match (
                                next(i, d.nx, s[0]),
                                next(j, d.ny, s[1]),
                                next(k, d.nz, s[2]),
                            ) {
                                (Some(a), Some(b), Some(e)) => sum[d.idx(a, b, e)],
                                _ => 0.0,
                            };
                            sum[c] = self.data[c] + beyond;
                        }
                    }
                }
                sum.iter()
                    .zip(&self.data)
                    .map(|(&sm, &rho)| o.through((-(self.sigma * step * (sm - 0.5 * rho))).exp()))
                    .collect()
            })
            .collect();
        let w = 1.0 / SKY_DIRECTIONS.len() as f32;
        (0..d.len())
            .into_par_iter()
            // summed in the directions' order: the same for any thread count
            .map(|c| lit.iter().map(|l| l[c]).sum::<f32>() * w)
            .collect()
    }

    /// Trilinear lookup at world point `pt` of `values`, one per coarse cell (a shadow
    /// volume of this grid).
    pub(super) fn sample(&self, values: &[f32], pt: Vec3) -> f32 {
        Field::new(self.dims, values).sample((pt - self.origin) / self.cdx - 0.5)
    }

    /// exp(−optical depth) toward a point light at `at` from every coarse cell centre.
    pub(super) fn transmittance_to(&self, at: Vec3) -> Vec<f32> {
        (0..self.dims.len())
            .into_par_iter()
            .map(|c| {
                let (i, j, k) = self.dims.ijk(c);
                let p = self.origin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * self.cdx;
                let (l, d) = ((at - p).normalize_or(Vec3::Y), at.distance(p));
                (-self.optical_depth_within(p, l, d)).exp()
            })
            .collect()
    }

    /// Optical depth from `p0` toward the light along `l`: midpoint rule, one-cell steps.
    pub(super) fn optical_depth(&self, p0: Vec3, l: Vec3) -> f32 {
        self.optical_depth_within(p0, l, f32::INFINITY)
    }

    /// [`Coarse::optical_depth`] over the first `t_max` metres only.
    pub(super) fn optical_depth_within(&self, p0: Vec3, l: Vec3, t_max: f32) -> f32 {
        let Some((t0, t1, _)) = self.bounds.and_then(|(lo, hi)| ray_box(p0, l, lo, hi)) else {
            return 0.0;
        };
        let t1 = t1.min(t_max);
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
pub(super) struct GroundShadow {
    pub(super) lo: Vec3,
    pub(super) cell: f32,
    pub(super) n: (usize, usize),
    pub(super) data: Vec<f32>,
}

impl GroundShadow {
    pub(super) fn new(c: &Coarse, light: Vec3, y: f32) -> Option<Self> {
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

    pub(super) fn at(&self, p: Vec3) -> f32 {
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

/// What the render node's light strengths mean in its `light_units`: one home for the
/// CPU renderer and the GPU viewport.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightTerms {
    /// The key light's radiance (colour × intensity).
    pub light_rad: Vec3,
    /// The sky's radiance (unshadowed): a fraction `ambient` of the key light in gasfx's
    /// units, a world of the backdrop's mean colour at strength `ambient` in Cycles'.
    pub amb_rad: Vec3,
    /// The phase function's normalisation (1 in gasfx's units, where it peaks near 1;
    /// 1/4π in Cycles', where it integrates to 1) and a surface's reflectance per unit
    /// albedo of directional light (1; 1/π, Lambert's).
    pub phase_k: f32,
    pub lambert_k: f32,
}

impl LightTerms {
    pub fn of(p: &RenderParams) -> Self {
        let light_rad = p.light_color * p.light_intensity;
        let (amb_rad, phase_k, lambert_k) = match p.light_units {
            LightUnits::Gasfx => (light_rad * p.ambient, 1.0, 1.0),
            LightUnits::Cycles => (
                0.5 * (p.background_top + p.background_bottom) * p.ambient,
                1.0 / (4.0 * std::f32::consts::PI),
                std::f32::consts::FRAC_1_PI,
            ),
        };
        Self {
            light_rad,
            amb_rad,
            phase_k,
            lambert_k,
        }
    }
}

/// The sky's light through the smoke (`Coarse::sky`) on a grid of its own, at most
/// [`MAX_SKY_RES`] cells along an axis (it varies more slowly than the key's shadow):
/// what the CPU renderer and the GPU viewport light the smoke's ambient by.
pub struct SkyLight {
    pub dims: Dims,
    /// The grid's min corner and cell size.
    pub origin: Vec3,
    pub cell: f32,
    /// Per cell, the share of the unshadowed sky that reaches its centre.
    pub light: Vec<f32>,
}

impl SkyLight {
    /// None where there is no sky to shadow (`ambient` 0) or no volume.
    pub fn new(vol: &Volume, p: &RenderParams) -> Option<Self> {
        let d = vol.dims;
        if p.ambient <= 0.0 || d.is_empty() || vol.density.len() < d.len() {
            return None;
        }
        let div = 2usize
            .max(d.nx.max(d.ny).max(d.nz).div_ceil(MAX_SHADOW_RES))
            .max(d.nx.max(d.ny).max(d.nz).div_ceil(MAX_SKY_RES));
        let grid = Coarse::new(vol, p, div);
        Some(Self {
            light: grid.sky(p.octaves),
            dims: grid.dims,
            origin: grid.origin,
            cell: grid.cdx,
        })
    }

    /// Trilinear at world point `pt`.
    pub(super) fn at(&self, pt: Vec3) -> f32 {
        Field::new(self.dims, &self.light).sample((pt - self.origin) / self.cell - 0.5)
    }
}

/// The directions a coarse cell looks at the sky through: the lattice's 6 faces and 8
/// corners (each followed exactly along lattice points; equal weights).
pub(super) const SKY_DIRECTIONS: [[i32; 3]; 14] = [
    [1, 0, 0],
    [-1, 0, 0],
    [0, 1, 0],
    [0, -1, 0],
    [0, 0, 1],
    [0, 0, -1],
    [1, 1, 1],
    [1, 1, -1],
    [1, -1, 1],
    [1, -1, -1],
    [-1, 1, 1],
    [-1, 1, -1],
    [-1, -1, 1],
    [-1, -1, -1],
];

/// Henyey–Greenstein of eccentricity `g`, normalised to a sphere average of 1, so that
/// g = 0 is the plain isotropic case.
pub(super) fn henyey_greenstein_g(g: f32, cos: f32) -> f32 {
    let g2 = g * g;
    let d = (1.0 + g2 - 2.0 * g * cos).max(1e-6);
    (1.0 - g2) / (d * d.sqrt())
}

/// The most octaves of multiple scattering.
pub(super) const MAX_OCTAVES: usize = 8;
/// Per octave: the transmittance's exponent, the light's weight and the phase's
/// eccentricity are each halved (Wrenninge, Villemin, Hery 2017 use a = b = c ≈ 0.5).
pub(super) const OCTAVE_FALLOFF: f32 = 0.5;
const _: () = assert!(OCTAVE_FALLOFF == 0.5, "Octaves::through takes square roots");

/// A light's octaves along one view direction: each octave's weight times its phase for
/// the angle `cos` between the view ray and the light (the transmittance exponents,
/// 0.5^i, are square roots taken in `through`).
#[derive(Clone, Copy)]
pub(super) struct Octaves {
    pub(super) n: usize,
    pub(super) weight: [f32; MAX_OCTAVES],
}

impl Octaves {
    pub(super) fn new(n: u32, cos: f32) -> Self {
        let n = (n as usize).clamp(1, MAX_OCTAVES);
        let mut weight = [0.0; MAX_OCTAVES];
        let mut f = 1.0;
        for w in weight.iter_mut().take(n) {
            *w = f * henyey_greenstein_g(HG_G * f, cos);
            f *= OCTAVE_FALLOFF;
        }
        Self { n, weight }
    }

    /// The octaves of light from every direction at once (the sky's): weights 0.5^i, no
    /// phase (the phase averages to 1 over the sphere).
    pub(super) fn isotropic(n: u32) -> Self {
        let n = (n as usize).clamp(1, MAX_OCTAVES);
        let mut weight = [0.0; MAX_OCTAVES];
        let mut f = 1.0;
        for w in weight.iter_mut().take(n) {
            *w = f;
            f *= OCTAVE_FALLOFF;
        }
        Self { n, weight }
    }

    /// The light scattered toward the eye per unit of the light's radiance and of the
    /// scattering coefficient, through transmittance `t`: w_0 t + Σ_{i≥1} w_i (t^(a^i) − t).
    /// Each higher octave adds only the light that reaches deeper than single scattering
    /// says, so thin smoke (t → 1), where light scatters about once, is lit as before and
    /// dense smoke gets back some of what its extinction took.
    #[inline]
    pub(super) fn through(&self, t: f32) -> f32 {
        let single = self.weight[0] * t;
        if self.n == 1 || t <= 0.0 {
            return single.max(0.0);
        }
        // t^(0.5^i) is t square-rooted i times (OCTAVE_FALLOFF = 0.5): a square root
        // an octave where exp and ln cost several times that
        let mut root = t;
        let mut sum = single;
        for i in 1..self.n {
            root = root.sqrt();
            sum += self.weight[i] * (root - t).max(0.0);
        }
        sum
    }
}
