//! The camera ray's march through the gas: the volume made ready (checked slices, skip
//! blocks, shadows), single scattering and emission along the ray.

use super::*;

/// The volume made ready for marching: checked slices, skip blocks, shadows.
pub(super) struct Prepared<'a> {
    pub(super) dims: Dims,
    pub(super) dx: f32,
    pub(super) origin: Vec3,
    pub(super) hi: Vec3,
    pub(super) ground: f32,
    pub(super) density: Field<'a>,
    pub(super) temperature: Option<Field<'a>>,
    pub(super) flame: Option<Field<'a>>,
    pub(super) flame_colour: FlameColour,
    /// The soot's share of `density` (which is smoke + soot), where there is soot.
    pub(super) soot: Option<Field<'a>>,
    pub(super) solid: Option<&'a [u8]>,
    /// Per BLOCK³ block: can a sample inside it see non-negligible gas?
    pub(super) occ: Vec<bool>,
    /// Per block: 0 where occupied, else its Chebyshev distance in blocks to the nearest
    /// occupied one (at most 16, `chebyshev_distance`): every block within `d − 1` of it is empty, so a ray
    /// leaves that whole cube of blocks in one step.
    pub(super) empty_reach: Vec<u8>,
    pub(super) bdims: Dims,
    pub(super) occ_bounds: Option<(Vec3, Vec3)>,
    pub(super) solid_bounds: Option<(Vec3, Vec3)>,
    pub(super) coarse: Coarse,
    /// Transmittance toward the light from each coarse cell: the smoke's, times whether
    /// the traced solids let the light through.
    pub(super) shadow: Vec<f32>,
    /// The smoke's alone where there are traced solids (a solid's own point takes the
    /// solids' share from an exact ray); None: `shadow` is the smoke's.
    pub(super) smoke_shadow: Option<Vec<f32>>,
    /// Transmittance toward the fill light, where it is on.
    pub(super) fill_shadow: Option<Vec<f32>>,
    /// The sky's light through the smoke, where there is an ambient.
    pub(super) sky: Option<SkyLight>,
    /// The point lights: the render node's and the flame's own light.
    pub(super) points: Vec<PointLight>,
    pub(super) ground_shadow: Option<GroundShadow>,
    /// The obstacles' surfaces, where the volume gives them.
    pub(super) surface: Option<Surface<'a>>,
    /// Motion blur, where the shutter opens: the velocity (m/s) and the cells a unit of
    /// shutter time carries gas at 1 m/s (a sample at shutter time τ in [-0.5, 0.5] looks
    /// the gas up at gc − v(gc)·k·τ).
    pub(super) motion: Option<([Field<'a>; 3], f32)>,
}

/// The gas's velocity as motion blur reads it: the fields (m/s), the cells a unit of
/// shutter time carries gas at 1 m/s (shutter × frame seconds / dx), and the furthest a
/// sample's lookup moves, in cells.
fn blur_fields<'a>(vol: &Volume<'a>, p: &RenderParams) -> Option<([Field<'a>; 3], f32, f32)> {
    let m = vol.motion?;
    let n = vol.dims.len();
    let k = p.shutter * m.frame_seconds / vol.dx;
    if !(k > 0.0 && k.is_finite()) || m.velocity.iter().any(|v| v.len() < n) {
        return None;
    }
    let fastest = (0..n)
        .into_par_iter()
        .map(|c| Vec3::new(m.velocity[0][c], m.velocity[1][c], m.velocity[2][c]).length())
        .reduce(|| 0.0f32, f32::max);
    Some((
        m.velocity.map(|v| Field::new(vol.dims, v)),
        k,
        0.5 * fastest * k,
    ))
}

/// `occ` with every occupied block's neighbours within `r` blocks occupied too (gas a
/// blurred sample may fetch from there).
fn dilate(occ: &[bool], bd: Dims, r: usize) -> Vec<bool> {
    if r == 0 {
        return occ.to_vec();
    }
    (0..bd.len())
        .into_par_iter()
        .map(|b| {
            let (i, j, k) = bd.ijk(b);
            let span = |c: usize, n: usize| c.saturating_sub(r)..(c + r + 1).min(n);
            span(k, bd.nz)
                .any(|kk| span(j, bd.ny).any(|jj| span(i, bd.nx).any(|ii| occ[bd.idx(ii, jj, kk)])))
        })
        .collect()
}

/// How far [`chebyshev_distance`] looks: a ray skips 31 blocks a step at most.
pub(super) const EMPTY_REACH: u8 = 16;

/// Per 8³ block: 0 where occupied, else its Chebyshev distance to the nearest occupied
/// block, saturated at [`EMPTY_REACH`] (`field::chebyshev_distance`).
pub(super) fn chebyshev_distance(on: &[bool], d: Dims) -> Vec<u8> {
    crate::sim::field::chebyshev_distance(on, d, EMPTY_REACH)
}

impl<'a> Prepared<'a> {
    pub(super) fn new(vol: &Volume<'a>, p: &RenderParams) -> Self {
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
        let blur = blur_fields(vol, p);
        let occ = match &blur {
            Some((_, _, reach)) => dilate(&occ, bd, (reach / BLOCK as f32).ceil() as usize),
            None => occ,
        };
        let occ_bounds = bounds(bd, BLOCK as f32 * dx, origin, |b| occ[b]);
        let empty_reach = chebyshev_distance(&occ, bd);
        let solid_bounds = solid.and_then(|s| bounds(d, dx, origin, |c| s[c] != 0));
        let div = 2usize.max(d.nx.max(d.ny).max(d.nz).div_ceil(MAX_SHADOW_RES));
        let coarse = Coarse::new(vol, p, div);
        let smoke = coarse.transmittance(light_dir(p));
        let surface = vol
            .surface
            .and_then(|s| Surface::new(s, origin, origin + extent(d, dx), dx));
        let (shadow, smoke_shadow) = match &surface {
            Some(s) => (s.shade_coarse(&coarse, &smoke, light_dir(p)), Some(smoke)),
            None => (smoke, None),
        };
        let fill_shadow = fill_light(p).map(|(l, _)| coarse.transmittance(l));
        let sky = SkyLight::new(vol, p);
        let mut points: Vec<PointLight> = point_light(p)
            .map(|(at, rad)| PointLight::new(&coarse, at, rad, dx * dx))
            .into_iter()
            .collect();
        points.extend(
            flame_point_light(vol, p).map(|f| PointLight::new(&coarse, f.at, f.rad, f.min_d2)),
        );
        // (a knot has a slot for each: `KnotValues`)
        assert!(
            points.len() <= MAX_POINTS,
            "the render node's and the flame's"
        );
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
            empty_reach,
            bdims: bd,
            occ_bounds: occ_bounds.map(|(l, h)| (l, h.min(hi))),
            solid_bounds,
            coarse,
            shadow,
            smoke_shadow,
            fill_shadow,
            sky,
            points,
            ground_shadow: ground_shadow.flatten(),
            surface,
            motion: blur.map(|(f, k, _)| (f, k)),
        }
    }

    pub(super) fn shadow_at(&self, pt: Vec3) -> f32 {
        self.coarse.sample(&self.shadow, pt)
    }

    /// Transmittance toward the fill light at `pt` (1 where off).
    pub(super) fn fill_shadow_at(&self, pt: Vec3) -> f32 {
        self.fill_shadow
            .as_ref()
            .map_or(1.0, |s| self.coarse.sample(s, pt))
    }

    /// The sky's light through the smoke at `pt`, per unit of the unshadowed sky.
    pub(super) fn sky_at(&self, pt: Vec3) -> f32 {
        self.sky.as_ref().map_or(1.0, |s| s.at(pt))
    }

    /// The smoke's transmittance toward the light at `pt`, solids left out.
    pub(super) fn smoke_shadow_at(&self, pt: Vec3) -> f32 {
        self.coarse
            .sample(self.smoke_shadow.as_ref().unwrap_or(&self.shadow), pt)
    }
}

/// The key's scattered light and the sky's at the knots of one pixel's rays (see
/// `Scene::march`), by knot index, for the pixel's other rays to reuse: a slot per knot
/// index modulo its length, tagged with the pixel's stamp, so a new pixel starts empty
/// without clearing anything. A knot's values are looked up along the pixel's first ray
/// (`ro`, `rd`) whichever of its rays needs it first, so they are its index's alone: the
/// same whatever order the rays are marched in (one after the other, or four side by
/// side) and for any thread count.
pub(super) struct Knots {
    stamp: u64,
    /// The pixel's first ray.
    ro: Vec3,
    rd: Vec3,
    /// Per slot: (pixel stamp, knot index) and the knot's values.
    slots: Vec<((u64, i64), KnotValues)>,
}

/// The point lights a scene may hold: the render node's and the flame's.
pub(super) const MAX_POINTS: usize = 2;
/// What a knot holds ([`KnotRay::at_all`]): the key's light through the smoke (its
/// octaves), the sky's, and where the scene lights more than those two (`Scene::lean`
/// false) the fill's octaves through its transmittance and each point light's.
const KNOT_VALUES: usize = 3 + MAX_POINTS;
type KnotValues = [f32; KNOT_VALUES];

impl Knots {
    const SLOTS: usize = 256;

    pub(super) fn new() -> Self {
        Self {
            stamp: 0,
            ro: Vec3::ZERO,
            rd: Vec3::Z,
            slots: vec![((0, 0), [0.0; KNOT_VALUES]); Self::SLOTS],
        }
    }

    /// The rays that follow belong to a pixel of their own, whose first ray is (`ro`,
    /// `rd`) (stamps start at 1, so no slot is valid before its first).
    pub(super) fn next_pixel(&mut self, ro: Vec3, rd: Vec3) {
        self.stamp += 1;
        (self.ro, self.rd) = (ro, rd);
    }

    /// Knot `i`'s values, found by `f` unless this pixel's rays found them already.
    #[inline(always)]
    fn at(&mut self, i: i64, f: impl FnOnce() -> KnotValues) -> KnotValues {
        let slot = &mut self.slots[i.rem_euclid(Self::SLOTS as i64) as usize];
        if slot.0 != (self.stamp, i) {
            *slot = ((self.stamp, i), f());
        }
        slot.1
    }
}

/// How a pixel's knots are looked up (`Knots`): along its first ray, the key's octaves
/// and the coarse grids' coordinates linear in t.
struct KnotRay<'v> {
    key: Octaves,
    s0: Vec3,
    sd: Vec3,
    shadow: Field<'v>,
    sky: Option<(Field<'v>, Vec3, Vec3)>,
    /// The knots' spacing along the ray: a coarse cell.
    knot: f32,
    /// The first ray (world), for the point lights' directions.
    ro: Vec3,
    rd: Vec3,
    octaves: u32,
    /// Where the scene is not lean: the fill's octaves along the first ray and its
    /// shadow volume; each point light's position and shadow volume.
    fill: Option<(Octaves, Field<'v>)>,
    points: [Option<(&'v PointLight, Field<'v>)>; MAX_POINTS],
}

impl<'v> KnotRay<'v> {
    fn new(scene: &Scene, v: &'v Prepared, knots: &Knots) -> Self {
        let (ro, rd) = (knots.ro, knots.rd);
        let lit = !scene.lean;
        let cd = v.coarse.dims;
        Self {
            key: Octaves::new(scene.p.octaves, rd.dot(scene.light)),
            s0: (ro - v.origin) / v.coarse.cdx - 0.5,
            sd: rd / v.coarse.cdx,
            shadow: Field::new(cd, &v.shadow),
            sky: v.sky.as_ref().map(|s| {
                let o = (ro - s.origin) / s.cell - 0.5;
                (Field::new(s.dims, &s.light), o, rd / s.cell)
            }),
            knot: v.coarse.cdx,
            ro,
            rd,
            octaves: scene.p.octaves,
            fill: scene
                .fill
                .zip(v.fill_shadow.as_ref())
                .filter(|_| lit)
                .map(|((l, _), s)| (Octaves::new(scene.p.octaves, rd.dot(l)), Field::new(cd, s))),
            points: std::array::from_fn(|j| {
                v.points
                    .get(j)
                    .filter(|_| lit)
                    .map(|pl| (pl, Field::new(cd, &pl.shadow)))
            }),
        }
    }

    /// Knot `i`: its distance along the ray, the key's light through the smoke there
    /// (its octaves) and the sky's.
    #[inline(always)]
    fn at(&self, knots: &mut Knots, i: i64) -> (f32, f32, f32) {
        let (t, k) = self.at_all(knots, i);
        (t, k[0], k[1])
    }

    /// Knot `i`: its distance along the ray and its values (`KnotValues`). A point
    /// light's octaves take the angle at the knot between the first ray and the light,
    /// and its 1/d² is left to the sample (it varies faster than a coarse cell near the
    /// light).
    #[inline(always)]
    fn at_all(&self, knots: &mut Knots, i: i64) -> (f32, KnotValues) {
        let t = i as f32 * self.knot;
        let values = knots.at(i, || {
            let s = self.s0 + self.sd * t;
            let mut k = [0.0; KNOT_VALUES];
            k[0] = self.key.through(self.shadow.sample(s));
            k[1] = self
                .sky
                .as_ref()
                .map_or(1.0, |(f, o, d)| f.sample(*o + *d * t));
            if let Some((o, f)) = &self.fill {
                k[2] = o.through(f.sample(s));
            }
            for (j, point) in self.points.iter().enumerate() {
                if let Some((pl, f)) = point {
                    k[3 + j] = pl.seen(self.octaves, self.rd, self.ro + self.rd * t, f.sample(s));
                }
            }
            k
        });
        (t, values)
    }
}

/// A camera ray's walk through the gas's blocks: where it is, where its stretch of the
/// gas ends, and where it leaves the occupied block it is in (only then is the test
/// redone).
pub(super) struct Walk {
    ro: Vec3,
    rd: Vec3,
    /// Which way the ray heads on each axis, and 1/rd (∞ where it runs parallel).
    ahead: glam::BVec3,
    inv: Vec3,
    t: f32,
    t1: f32,
    block_end: f32,
    /// Where in its segment each sample lies, and the segments' length.
    jitter: f32,
    h: f32,
}

impl Walk {
    #[inline(always)]
    pub(super) fn new(ro: Vec3, rd: Vec3, span: (f32, f32), jitter: f32, h: f32) -> Self {
        Self {
            ro,
            rd,
            ahead: rd.cmpgt(Vec3::ZERO),
            inv: Vec3::select(
                rd.abs().cmpge(Vec3::splat(1e-12)),
                rd.recip(),
                Vec3::INFINITY,
            ),
            t: span.0,
            t1: span.1,
            block_end: f32::NEG_INFINITY,
            jitter,
            h,
        }
    }

    /// The next sample's distance along the ray and its segment's length, skipping the
    /// empty blocks; None once the ray leaves its stretch or the gas before it lets
    /// less than `T_MIN` through (`trans`).
    #[inline(always)]
    pub(super) fn next(&mut self, v: &Prepared, trans: f32) -> Option<(f32, f32)> {
        let (bd, block_w) = (v.bdims, BLOCK as f32 * v.dx);
        while self.t < self.t1 && trans > T_MIN {
            let t = self.t;
            if t >= self.block_end {
                let top = Vec3::new(bd.nx as f32, bd.ny as f32, bd.nz as f32) - 1.0;
                let b = floor3((self.ro + self.rd * t - v.origin) / block_w).clamp(Vec3::ZERO, top);
                let lo = v.origin + b * block_w;
                let bi = bd.idx(b.x as usize, b.y as usize, b.z as usize);
                // an empty block d from the nearest occupied one: the cube of blocks
                // d − 1 around it is empty too, and the ray leaves it in one step
                let reach = f32::from(v.empty_reach[bi].max(1) - 1) * block_w;
                // where the ray leaves that cube: the nearest of the three faces it
                // heads for (an axis it runs parallel to never ends it)
                let face = Vec3::select(self.ahead, lo + block_w + reach, lo - reach);
                let exit = (face - self.ro) * self.inv;
                let exit = Vec3::select(self.inv.is_finite_mask(), exit, Vec3::INFINITY);
                // The nudge guarantees progress when t sits exactly on a block face.
                self.block_end = exit.min_element().max(t) + 1e-4 * v.dx;
                if !v.occ[bi] {
                    self.t = self.block_end;
                    continue;
                }
            }
            let seg = self.h.min(self.t1 - t);
            self.t += seg;
            return Some((t + self.jitter * seg, seg));
        }
        None
    }
}

/// A camera ray's march through the gas.
pub(super) struct March {
    pub(super) radiance: Vec3,
    pub(super) trans: f32,
    pub(super) emission: Vec3,
    pub(super) direct: Vec3,
    /// Σ (opacity added) × distance, and Σ opacity added.
    pub(super) depth_sum: f32,
    pub(super) opacity: f32,
}

/// What a camera ray meets behind the gas ([`Scene::behind`]): the radiance, alpha and
/// depth there, and the stretch of the ray to march (None: it misses the gas's blocks).
pub(super) struct Behind {
    pub(super) far: Vec3,
    pub(super) alpha: f32,
    pub(super) depth: f32,
    pub(super) span: Option<(f32, f32)>,
}

impl Behind {
    /// The ray's shade where no gas lies before it.
    #[inline(always)]
    fn alone(&self) -> Shade {
        Shade {
            beauty: self.far,
            alpha: self.alpha,
            emission: Vec3::ZERO,
            direct: Vec3::ZERO,
            depth: self.depth,
        }
    }
}

pub(super) struct Scene<'a> {
    pub(super) p: &'a RenderParams,
    pub(super) light: Vec3,
    pub(super) light_rad: Vec3,
    pub(super) amb_rad: Vec3,
    /// The phase function's normalisation (1/4π in Cycles' units, 1 in gasfx's) and a
    /// surface's reflectance per unit albedo of directional light (1/π, 1).
    pub(super) phase_k: f32,
    pub(super) lambert_k: f32,
    /// The fill light (direction toward it, radiance), where on.
    pub(super) fill: Option<(Vec3, Vec3)>,
    /// Largest side of the domain, metres: sets the checker size and the ground's fade.
    pub(super) size: f32,
    pub(super) vol: Option<Prepared<'a>>,
    /// Whether only smoke, the key and the sky are lit (no motion blur, fire, emission,
    /// soot, fill or point light): the march then runs a loop without their lookups,
    /// which the compiler keeps in registers.
    pub(super) lean: bool,
    /// Whether the march keeps the passes (emission, direct, depth) beside the beauty:
    /// `render`, which writes the beauty alone, turns them off.
    pub(super) passes: bool,
    /// Tests only: the fill's and the point lights' shadows and phases looked up at every
    /// sample (`Scene::lights_at`) instead of at the knots, the reference the knots are
    /// measured against.
    #[cfg(test)]
    pub(super) exact_lights: bool,
}

impl<'a> Scene<'a> {
    pub(super) fn new(vol: &Volume<'a>, p: &'a RenderParams) -> Self {
        let size = vol.box_size;
        let u = LightTerms::of(p);
        let vol = valid(vol).then(|| Prepared::new(vol, p));
        let fill = fill_light(p);
        let lean = fill.is_none()
            && p.emission <= 0.0
            && vol.as_ref().is_none_or(|v| {
                v.motion.is_none()
                    && v.temperature.is_none()
                    && v.flame.is_none()
                    && v.soot.is_none()
                    && v.points.is_empty()
            });
        Self {
            p,
            light: light_dir(p),
            light_rad: u.light_rad,
            amb_rad: u.amb_rad,
            phase_k: u.phase_k,
            lambert_k: u.lambert_k,
            fill,
            size: if size.is_finite() && size > 0.0 {
                size
            } else {
                1.0
            },
            vol,
            lean,
            passes: true,
            #[cfg(test)]
            exact_lights: false,
        }
    }

    pub(super) fn background(&self, rd: Vec3) -> Vec3 {
        let t = (rd.y * 0.5 + 0.5).clamp(0.0, 1.0);
        self.p.background_bottom.lerp(self.p.background_top, t)
    }

    /// Whether the march blurs the gas over a shutter (`Prepared::motion`).
    pub(super) fn blurs(&self) -> bool {
        self.vol.as_ref().is_some_and(|v| v.motion.is_some())
    }

    /// What ray (`ro`, `rd`) meets behind the gas (the backdrop, or the solid it hits
    /// first) and the stretch of it the gas may fill; without `backdrop`, sky and ground
    /// are left out (transparent).
    #[inline(always)]
    pub(super) fn behind(&self, ro: Vec3, rd: Vec3, backdrop: bool) -> Behind {
        let ground_y = self.vol.as_ref().map_or(0.0, |v| v.ground);
        let (mut far, mut t_far) = (self.background(rd), f32::INFINITY);
        if self.p.ground && rd.y < 0.0 && ro.y > ground_y {
            t_far = (ground_y - ro.y) / rd.y;
            far = self.ground(ro + rd * t_far, t_far, rd);
        }
        let (mut alpha, mut depth) = if backdrop {
            (1.0, if t_far.is_finite() { t_far } else { FAR_DEPTH })
        } else {
            far = Vec3::ZERO;
            (0.0, FAR_DEPTH)
        };
        let mut b = Behind {
            far,
            alpha,
            depth,
            span: None,
        };
        let Some(v) = &self.vol else {
            return b;
        };
        let Some((t0, t1, axis)) = ray_box(ro, rd, v.origin, v.hi) else {
            return b;
        };
        let (t0, mut t1) = (t0.max(0.0), t1.min(t_far));
        if let Some((ts, n)) = v.first_solid(ro, rd, t0, t1, axis) {
            t1 = ts;
            far = self.solid(v, ro + rd * ts, n);
            (alpha, depth) = (1.0, ts);
            b = Behind {
                far,
                alpha,
                depth,
                span: None,
            };
        }
        if let Some((a, c, _)) = v.occ_bounds.and_then(|(lo, hi)| ray_box(ro, rd, lo, hi)) {
            b.span = Some((t0.max(a), t1.min(c)));
        }
        b
    }

    /// The gas's march `m` over what lies behind it.
    #[inline(always)]
    pub(super) fn over(b: &Behind, m: &March) -> Shade {
        let gas_alpha = 1.0 - m.trans;
        Shade {
            beauty: m.radiance + b.far * m.trans,
            alpha: gas_alpha + b.alpha * m.trans,
            emission: m.emission,
            direct: m.direct,
            depth: if m.opacity > 1e-6 {
                m.depth_sum / m.opacity
            } else {
                b.depth
            },
        }
    }

    /// What arrives at `ro` from direction `rd` (see [`Scene::behind`]). `time`: the
    /// ray's moment of the shutter, in [-0.5, 0.5] (0 without motion blur).
    pub(super) fn shade(
        &self,
        ro: Vec3,
        rd: Vec3,
        jitter: f32,
        time: f32,
        backdrop: bool,
        knots: &mut Knots,
    ) -> Shade {
        let b = self.behind(ro, rd, backdrop);
        let (Some(v), Some(span)) = (&self.vol, b.span) else {
            return Behind::alone(&b);
        };
        let m = match (self.lean, self.passes) {
            (true, false) => self.march::<true, false>(v, ro, rd, span, jitter, time, knots),
            (true, true) => self.march::<true, true>(v, ro, rd, span, jitter, time, knots),
            (false, false) => self.march::<false, false>(v, ro, rd, span, jitter, time, knots),
            (false, true) => self.march::<false, true>(v, ro, rd, span, jitter, time, knots),
        };
        Self::over(&b, &m)
    }

    /// Whether [`Scene::shade4`] may march a pixel's rays four at a time: only smoke,
    /// the key and the sky lit, the beauty alone, no shutter.
    pub(super) fn packs(&self) -> bool {
        self.lean && !self.passes && !self.blurs()
    }

    /// Four rays from `ro` at once, each as [`Scene::shade`] shades it (time 0), their
    /// marches side by side ([`Scene::march4`]); only where [`Scene::packs`].
    pub(super) fn shade4(
        &self,
        ro: Vec3,
        rays: &[(Vec3, f32); 4],
        backdrop: bool,
        knots: &mut Knots,
    ) -> [Shade; 4] {
        let b = rays.map(|(rd, _)| self.behind(ro, rd, backdrop));
        let Some(v) = self
            .vol
            .as_ref()
            .filter(|_| b.iter().any(|b| b.span.is_some()))
        else {
            return [0, 1, 2, 3].map(|i| Behind::alone(&b[i]));
        };
        let m = self.march4(v, ro, rays, [0, 1, 2, 3].map(|i| b[i].span), knots);
        [0, 1, 2, 3].map(|i| match b[i].span {
            Some(_) => Self::over(&b[i], &m[i]),
            None => Behind::alone(&b[i]),
        })
    }

    /// The light a sample emits at grid point `gc`: blackbody by temperature (the
    /// render's `emission`) and the flame's.
    #[inline(always)]
    fn emission_at(&self, v: &Prepared, st: &Stencil, inv_te: f32) -> Vec3 {
        let p = self.p;
        // the temperature only where something glows by it (most of a fire's smoke has
        // no flame left, and `FlameColour::at` is 0 without flame)
        let flame = v.flame.map_or(0.0, |ff| ff.at(st));
        if p.emission <= 0.0 && flame <= 0.0 {
            return Vec3::ZERO;
        }
        let temp = v.temperature.map_or(0.0, |tf| tf.at(st));
        let mut emit = if p.emission > 0.0 {
            blackbody(temp * inv_te) * p.emission
        } else {
            Vec3::ZERO
        };
        if v.flame.is_some() {
            emit += v.flame_colour.at(flame, temp);
        }
        emit
    }

    /// The light reaching world point `q` to scatter toward the eye (along −`rd`): the
    /// key's `key_light` and the sky's `sky` (each through the smoke already), the fill
    /// and the point lights, each looked up at `q` itself: what the march's knots stand
    /// for (`Scene::exact_lights`).
    #[cfg(test)]
    fn lights_at(
        &self,
        v: &Prepared,
        fill: &Option<(Octaves, Vec3)>,
        rd: Vec3,
        q: Vec3,
        key_light: Vec3,
        sky: f32,
    ) -> Vec3 {
        let mut lights = key_light + self.amb_rad * sky;
        if let Some((o, rad)) = fill {
            lights += *rad * (o.through(v.fill_shadow_at(q)) * self.phase_k);
        }
        for pl in &v.points {
            let d2 = pl.at.distance_squared(q).max(pl.min_d2);
            let seen = pl.seen(self.p.octaves, rd, q, pl.shadow_at(&v.coarse, q));
            lights += pl.rad * (seen * self.phase_k / d2);
        }
        lights
    }

    /// Single scattering plus emission over `span` of the ray; `LEAN` where only smoke,
    /// the key and the sky are lit (`Scene::lean`: the same values as without it); the
    /// passes (emission, direct, depth) only with `PASSES` (else left 0: the radiance and
    /// the transmittance are the same).
    // (each variant its own function: inlined into `shade`, the two loops crowd its
    // registers)
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    pub(super) fn march<const LEAN: bool, const PASSES: bool>(
        &self,
        v: &Prepared,
        ro: Vec3,
        rd: Vec3,
        span: (f32, f32),
        jitter: f32,
        time: f32,
        knots: &mut Knots,
    ) -> March {
        let p = self.p;
        // several rays a pixel, each with its own jittered start, sample the ray
        // between them: each may step √samples (at most 2×) further for the same
        // density of samples along the pixel's rays
        let h = p.step.max(0.05) * v.dx * (p.samples.clamp(1, 4) as f32).sqrt();
        let sigma_k = p.density_scale.max(0.0);
        let scatter = p.smoke_color * p.albedo * sigma_k;
        let soot_scatter = p.soot_color * sigma_k;
        #[cfg(test)]
        let fill = self
            .fill
            .map(|(l, rad)| (Octaves::new(p.octaves, rd.dot(l)), rad));
        let inv_te = 1.0 / p.emission_temperature.max(1e-6);
        // Sample positions in fine cell-centre units are linear in t.
        let (g0, gd) = ((ro - v.origin) / v.dx - 0.5, rd / v.dx);
        // The key's transmittance and the sky's light only vary on the coarse grid's
        // scale: look them up at knots a coarse cell apart along the ray and interpolate
        // linearly in between (the key's octaves of it too: three square roots a knot,
        // not a sample).
        // The knots lie at whole multiples of a coarse cell along the pixel's first ray
        // from the eye, which all its rays share (`Knots`: the rays are a fraction of a
        // pixel apart where the knots' lookups vary over a coarse cell).
        // The fill's and the point lights' octaves through their shadows are looked up
        // at the knots too where the scene has them (not `LEAN`).
        let kr = KnotRay::new(self, v, knots);
        let knot = kr.knot;
        let mut at_knot = |i: i64| kr.at_all(knots, i);
        let none = {
            let mut k = [0.0; KNOT_VALUES];
            k[1] = 1.0;
            (f32::NEG_INFINITY, k)
        };
        let (mut ka, mut kb) = (none, none);
        // kb's knot index (none yet)
        let mut kb_i = i64::MIN;
        let (mut l, mut trans) = (Vec3::ZERO, 1.0f32);
        let (mut emission, mut direct) = (Vec3::ZERO, Vec3::ZERO);
        let (mut depth_sum, mut opacity) = (0.0f32, 0.0f32);
        let mut walk = Walk::new(ro, rd, span, jitter, h);
        while let Some((ts, seg)) = walk.next(v, trans) {
            let mut gc = g0 + gd * ts;
            if let (false, Some(([u, w, z], k)), true) = (LEAN, &v.motion, time != 0.0) {
                // the gas here at shutter time τ was at gc − v·τ at the frame
                let st = u.stencil(gc);
                gc -= Vec3::new(u.at(&st), w.at(&st), z.at(&st)) * (time * k);
            }
            // the volume's fields share the lookup's clamps and indices
            let st = v.density.stencil(gc);
            let rho = v.density.at(&st).max(0.0);
            let emit = if LEAN {
                Vec3::ZERO
            } else {
                self.emission_at(v, &st, inv_te)
            };
            let sigma = sigma_k * rho;
            if sigma <= 0.0 && emit == Vec3::ZERO {
                continue;
            }
            if ts > kb.0 {
                let i = floor(ts / knot) as i64;
                // the next knot along is the last one's end (the same values: a knot's
                // are its index's alone)
                ka = if i == kb_i { kb } else { at_knot(i) };
                kb = at_knot(i + 1);
                kb_i = i + 1;
            }
            let f = (ts - ka.0) / knot;
            let lerp = |n: usize| ka.1[n] + (kb.1[n] - ka.1[n]) * f;
            // the key's light scattered here per unit radiance (its octaves through the
            // transmittance)
            let lt = lerp(0);
            let sky_light = lerp(1);
            // rho is smoke + soot; each scatters with its own albedo
            let scattering = match v.soot.filter(|_| !LEAN) {
                Some(sf) => {
                    let rs = sf.at(&st).clamp(0.0, rho);
                    scatter * (rho - rs) + soot_scatter * rs
                }
                None => scatter * rho,
            };
            let key_light = self.light_rad * (lt * self.phase_k);
            let lights = if LEAN {
                key_light + self.amb_rad * sky_light
            } else {
                let q = ro + rd * ts;
                let mut lights = key_light + self.amb_rad * sky_light;
                if let Some((_, rad)) = self.fill {
                    lights += rad * (lerp(2) * self.phase_k);
                }
                for (j, pl) in v.points.iter().enumerate() {
                    let d2 = pl.at.distance_squared(q);
                    // near the light its direction turns faster than the knots follow:
                    // its phase and shadow at the sample itself there
                    let seen = if d2 < pl.near2 {
                        pl.seen(p.octaves, rd, q, pl.shadow_at(&v.coarse, q))
                    } else {
                        lerp(3 + j)
                    };
                    lights += pl.rad * (seen * self.phase_k / d2.max(pl.min_d2));
                }
                #[cfg(test)]
                if self.exact_lights {
                    lights = self.lights_at(v, &fill, rd, q, key_light, sky_light);
                }
                lights
            };
            let source = if LEAN {
                scattering * lights
            } else {
                scattering * lights + emit
            };
            let x = sigma * seg;
            let st = (-x).exp();
            // Exact integral of a constant source over the segment: (1 − e^{−σs}) / σ.
            let w = if x > 1e-5 { (1.0 - st) / sigma } else { seg };
            l += source * (trans * w);
            if PASSES {
                emission += emit * (trans * w);
                direct += scattering * key_light * (trans * w);
                let absorbed = trans * (1.0 - st);
                depth_sum += absorbed * ts;
                opacity += absorbed;
            }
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

    /// Four rays from `ro` (direction, jitter) marched side by side, each over its
    /// stretch (None: not marched), as `march::<true, false>` marches each alone (time 0):
    /// the same operations on each ray's numbers, a ray a lane, so the same values
    /// (`four_rays_side_by_side_give_each_rays_own_values`). The lanes' loads and
    /// exponentials overlap where one ray's wait on each other; the walks through the
    /// blocks and the knots stay a ray at a time.
    #[inline(never)]
    pub(super) fn march4(
        &self,
        v: &Prepared,
        ro: Vec3,
        rays: &[(Vec3, f32); 4],
        spans: [Option<(f32, f32)>; 4],
        knots: &mut Knots,
    ) -> [March; 4] {
        use glam::Vec4;
        let p = self.p;
        let h = p.step.max(0.05) * v.dx * (p.samples.clamp(1, 4) as f32).sqrt();
        let sigma_k = p.density_scale.max(0.0);
        let scatter = p.smoke_color * p.albedo * sigma_k;
        let g0 = (ro - v.origin) / v.dx - 0.5;
        let gd = rays.map(|(rd, _)| rd / v.dx);
        let kr = KnotRay::new(self, v, knots);
        let knot = kr.knot;
        let mut walks = [0, 1, 2, 3].map(|i| {
            // a ray without a stretch ends before its first step
            let span = spans[i].unwrap_or((0.0, 0.0));
            Walk::new(ro, rays[i].0, span, rays[i].1, h)
        });
        let none = (f32::NEG_INFINITY, 0.0f32, 1.0f32);
        let (mut ka, mut kb, mut kb_i) = ([none; 4], [none; 4], [i64::MIN; 4]);
        let mut l = [Vec4::ZERO; 3];
        let mut trans = Vec4::ONE;
        let amb = self.amb_rad;
        loop {
            let (mut ts, mut seg) = ([0.0f32; 4], [0.0f32; 4]);
            let (mut c, mut fr) = ([[0.0f32; 4]; 8], [[0.0f32; 4]; 3]);
            let mut walking = [false; 4];
            for i in 0..4 {
                let Some((t, sg)) = walks[i].next(v, trans[i]) else {
                    continue;
                };
                let (ci, fi) = v.density.corners(g0 + gd[i] * t);
                for (cc, x) in c.iter_mut().zip(ci) {
                    cc[i] = x;
                }
                for (ff, x) in fr.iter_mut().zip(fi.to_array()) {
                    ff[i] = x;
                }
                (ts[i], seg[i], walking[i]) = (t, sg, true);
            }
            if !walking.contains(&true) {
                break;
            }
            // `Field::sample`'s interpolation, a ray a lane
            let c = c.map(Vec4::from);
            let [fx, fy, fz] = fr.map(Vec4::from);
            let lx = |a: Vec4, b: Vec4| a + (b - a) * fx;
            let y0 = lx(c[0], c[1]) + (lx(c[2], c[3]) - lx(c[0], c[1])) * fy;
            let y1 = lx(c[4], c[5]) + (lx(c[6], c[7]) - lx(c[4], c[5])) * fy;
            let rho = (y0 + (y1 - y0) * fz).max(Vec4::ZERO);
            // `march` skips a sample where σ ≤ 0 (a NaN goes on, as there)
            let on = [0, 1, 2, 3].map(|i| {
                let sigma = sigma_k * rho[i];
                walking[i] && (sigma > 0.0 || sigma.is_nan())
            });
            for i in (0..4).filter(|&i| on[i]) {
                if ts[i] > kb[i].0 {
                    let k = floor(ts[i] / knot) as i64;
                    ka[i] = if k == kb_i[i] { kb[i] } else { kr.at(knots, k) };
                    kb[i] = kr.at(knots, k + 1);
                    kb_i[i] = k + 1;
                }
            }
            let lane = |f: &dyn Fn(usize) -> f32| Vec4::new(f(0), f(1), f(2), f(3));
            let (ts, seg) = (Vec4::from(ts), Vec4::from(seg));
            let f = (ts - lane(&|i| ka[i].0)) / knot;
            let (ka1, kb1) = (lane(&|i| ka[i].1), lane(&|i| kb[i].1));
            let (ka2, kb2) = (lane(&|i| ka[i].2), lane(&|i| kb[i].2));
            let lt = ka1 + (kb1 - ka1) * f;
            let sky_light = ka2 + (kb2 - ka2) * f;
            let sigma = sigma_k * rho;
            let x = sigma * seg;
            let st = lane(&|i| if on[i] { (-x[i]).exp() } else { 1.0 });
            // exact integral of a constant source over the segment, as `march`
            let w = Vec4::select(x.cmpgt(Vec4::splat(1e-5)), (1.0 - st) / sigma, seg);
            let tw = trans * w;
            let mask = glam::BVec4A::from_array(on);
            for (c, lc) in l.iter_mut().enumerate() {
                let scattering = scatter[c] * rho;
                let key_light = self.light_rad[c] * (lt * self.phase_k);
                let lights = key_light + amb[c] * sky_light;
                let source = scattering * lights;
                *lc = Vec4::select(mask, *lc + source * tw, *lc);
            }
            trans = Vec4::select(mask, trans * st, trans);
        }
        [0, 1, 2, 3].map(|i| March {
            radiance: Vec3::new(l[0][i], l[1][i], l[2][i]),
            trans: trans[i],
            emission: Vec3::ZERO,
            direct: Vec3::ZERO,
            depth_sum: 0.0,
            opacity: 0.0,
        })
    }
}

/// A point light: where it is, its irradiance at 1 m, the least squared distance its
/// 1/d² is taken at (its size), and the transmittance toward it from each coarse cell.
pub(super) struct PointLight {
    pub(super) at: Vec3,
    pub(super) rad: Vec3,
    pub(super) min_d2: f32,
    /// Within this squared distance of the light the march looks its phase and shadow
    /// up at every sample, not at the knots ([`NEAR_KNOTS`] knots).
    pub(super) near2: f32,
    shadow: Vec<f32>,
}

/// How many knot spacings (coarse cells) from a point light the march takes its phase
/// and shadow at every sample: beyond, the light's direction turns by less than a
/// quarter radian between two knots.
const NEAR_KNOTS: f32 = 4.0;

impl PointLight {
    fn new(coarse: &Coarse, at: Vec3, rad: Vec3, min_d2: f32) -> Self {
        Self {
            at,
            rad,
            min_d2,
            near2: (NEAR_KNOTS * coarse.cdx).powi(2),
            shadow: coarse.transmittance_to(at),
        }
    }

    pub(super) fn shadow_at(&self, coarse: &Coarse, pt: Vec3) -> f32 {
        coarse.sample(&self.shadow, pt)
    }

    /// The light scattered toward the eye along −`rd` at `q` per unit of its radiance
    /// and 1/d², through transmittance `t` (its `octaves`, the phase at the angle between
    /// `rd` and the light).
    #[inline(always)]
    pub(super) fn seen(&self, octaves: u32, rd: Vec3, q: Vec3, t: f32) -> f32 {
        Octaves::new(octaves, rd.dot((self.at - q).normalize_or(rd))).through(t)
    }
}

/// The flame's light on the gas around it (see [`flame_light`]): where it is, its
/// radiant intensity and the least squared distance its 1/d² is taken at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlamePoint {
    pub at: Vec3,
    pub rad: Vec3,
    pub min_d2: f32,
}

/// The flame's point light as the CPU renderer casts it, None where nothing glows or
/// `flame_light` is 0; the GPU viewport lights its smoke by the same.
pub fn flame_point_light(vol: &Volume, p: &RenderParams) -> Option<FlamePoint> {
    let (d, dx) = (vol.dims, vol.dx);
    let n = d.len();
    let colour = FlameColour::new(p);
    let flame = vol
        .channel(Channel::Flame)
        .filter(|f| f.len() >= n && n > 0 && colour.scale > 0.0 && p.flame_light > 0.0)?;
    let temperature = vol
        .channel(Channel::Temperature)
        .filter(|t| t.len() >= n)
        .map(|t| Field::new(d, t));
    flame_light(
        d,
        dx,
        vol.origin,
        Field::new(d, flame),
        temperature,
        &colour,
        p,
    )
    .map(|(at, rad, r2)| FlamePoint {
        at,
        rad,
        min_d2: r2.max(dx * dx),
    })
}

/// The flame as a light on the gas around it (issue 26: "the fire lights nothing"): one
/// point light at the luminance-weighted centre of the flame's emission, as strong as
/// all of it (Σ emitted radiance per metre × cell volume, the radiant intensity of the
/// whole flame seen from afar) times `flame_light`, and as large as the emission's
/// spread (its 1/d² is taken no closer than the luminance-weighted RMS radius). A
/// fireball lights its own smoke and the ground under it; the light is shadowed by the
/// smoke between. None where nothing glows.
fn flame_light(
    d: Dims,
    dx: f32,
    origin: Vec3,
    flame: Field,
    temperature: Option<Field>,
    colour: &FlameColour,
    p: &RenderParams,
) -> Option<(Vec3, Vec3, f32)> {
    // (Σ emission, Σ w, Σ w x, Σ w |x|²) over the cells, in f64 and in index order per
    // slab, then summed in slab order: the same for any thread count
    let slabs: Vec<(Vec3, f64, [f64; 3], f64)> = (0..d.nz)
        .into_par_iter()
        .map(|k| {
            let mut acc = (Vec3::ZERO, 0.0f64, [0.0f64; 3], 0.0f64);
            for j in 0..d.ny {
                for i in 0..d.nx {
                    let c = d.idx(i, j, k);
                    let f = flame.data[c];
                    if f <= 0.0 {
                        continue;
                    }
                    let e = colour.at(f, temperature.map_or(0.0, |t| t.data[c]));
                    let w = f64::from(luminance(e));
                    if w <= 0.0 {
                        continue;
                    }
                    let x = origin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * dx;
                    acc.0 += e;
                    acc.1 += w;
                    for a in 0..3 {
                        acc.2[a] += w * f64::from(x[a]);
                    }
                    acc.3 += w * f64::from(x.length_squared());
                }
            }
            acc
        })
        .collect();
    let (mut e, mut w, mut wx, mut wx2) = (Vec3::ZERO, 0.0f64, [0.0f64; 3], 0.0f64);
    for s in &slabs {
        e += s.0;
        w += s.1;
        for (a, b) in wx.iter_mut().zip(s.2) {
            *a += b;
        }
        wx2 += s.3;
    }
    if w <= 0.0 {
        return None;
    }
    let c = Vec3::new((wx[0] / w) as f32, (wx[1] / w) as f32, (wx[2] / w) as f32);
    let r2 = ((wx2 / w) as f32 - c.length_squared()).max(0.0);
    Some((c, e * (dx * dx * dx * p.flame_light), r2))
}
