// gasfx viewport: ray-marches the merged density of one frame inside the domain box, in
// front of the obstacles' surfaces (sphere-traced from their sampled signed distance,
// shaded and shadowed by the smoke and by themselves, and shadowing the smoke), with
// Beer–Lambert absorption, a short shadow ray
// toward the light (lit through octaves of multiple scattering, as the CPU renderer) and
// the render node's colours; its fill and point lights and the flame's light the smoke
// and the surfaces too. Drawn as one full-rect triangle inside
// the egui paint callback's viewport.

struct Uniforms {
    inv_view_proj: mat4x4<f32>,
    camera: vec4<f32>,        // xyz: eye position, w: 1 to encode sRGB here (linear target)
    box_min: vec4<f32>,       // xyz: domain corner, w: octaves of multiple scattering
    box_max: vec4<f32>,       // xyz: opposite corner
    dims: vec4<f32>,          // xyz: cells, w: march step in cells
    shading: vec4<f32>,       // x: density scale (1/m), y: show solids, z: phase normalisation, w: surfaces' per directional light
    light_dir: vec4<f32>,     // xyz: toward the light (normalised), w: exposure
    smoke_color: vec4<f32>,   // rgb, a: albedo
    light_color: vec4<f32>,   // rgb: the key light's radiance
    ambient: vec4<f32>,       // rgb: the sky's radiance (render::LightTerms, as the CPU renderer)
    sky_top: vec4<f32>,
    sky_bottom: vec4<f32>,
    rect: vec4<f32>,          // viewport in physical pixels: x, y, width, height
    soot_color: vec4<f32>,    // rgb: soot's scattering albedo, w: 1 where the frame has soot
    fire: vec4<f32>,          // x: flame radiance scale (0: no fire), y: last table entry, z: kelvin per entry, w: ambient K
    solid_min: vec4<f32>,     // xyz: corner of the distance samples' first cell, w: their spacing
    solid_max: vec4<f32>,     // xyz: their far corner, w: 1 to draw the obstacles
    sky_min: vec4<f32>,       // xyz: the sky-light volume's min corner, w: its cell size
    extra: vec4<f32>,         // x: the surfaces' albedo, y: 1 where there is a sky-light volume
    flame_point: vec4<f32>,   // xyz: the flame's point light, w: the least d² of its 1/d²
    flame_rad: vec4<f32>,     // rgb: its intensity at unit scale, w: the scale (0: off)
    fill_dir: vec4<f32>,      // xyz: toward the render node's fill light, w: 1 where on
    fill_rad: vec4<f32>,      // rgb: its radiance
    point_at: vec4<f32>,      // xyz: the render node's point light, w: the least d² of its 1/d²
    point_rad: vec4<f32>,     // rgb: its irradiance at 1 m, w: 1 where on
    blackbody: array<vec4<f32>, 49>, // blackbody chromaticity (luminance 1) and, in w, ln luminance relative to 2000 K; fire.z kelvin apart
};

@group(0) @binding(0) var<uniform> u: Uniforms;
// density (smoke + soot; r32float, unfilterable, so we interpolate by hand) and the
// obstacles' signed distance, metres, at the centres of its cells from solid_min
@group(0) @binding(1) var density: texture_3d<f32>;
@group(0) @binding(2) var solid_sdf: texture_3d<f32>;
// temperature above ambient, flame and soot (rgba32float; one texel where the graph does
// not burn)
@group(0) @binding(3) var fire: texture_3d<f32>;
// the share of the sky that reaches each cell of a coarse grid through the smoke
// (render::SkyLight, as the CPU renderer lights its ambient)
@group(0) @binding(4) var sky_light: texture_3d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    return vec4<f32>(x * 2.0 - 1.0, y * 2.0 - 1.0, 0.0, 1.0);
}

// One texel, clamped to the texture's edge (the fields are r32float or rgba32float,
// unfilterable, so the shader interpolates by hand).
fn texel(t: texture_3d<f32>, i: vec3<i32>) -> vec4<f32> {
    let n = vec3<i32>(textureDimensions(t)) - vec3<i32>(1);
    return textureLoad(t, clamp(i, vec3<i32>(0), n), 0);
}

// Trilinear at `g` in texel units (texel i's centre at g = i).
fn trilinear(t: texture_3d<f32>, g: vec3<f32>) -> vec4<f32> {
    let b = floor(g);
    let f = g - b;
    let i = vec3<i32>(b);
    let c00 = mix(texel(t, i), texel(t, i + vec3<i32>(1, 0, 0)), f.x);
    let c10 = mix(texel(t, i + vec3<i32>(0, 1, 0)), texel(t, i + vec3<i32>(1, 1, 0)), f.x);
    let c01 = mix(texel(t, i + vec3<i32>(0, 0, 1)), texel(t, i + vec3<i32>(1, 0, 1)), f.x);
    let c11 = mix(texel(t, i + vec3<i32>(0, 1, 1)), texel(t, i + vec3<i32>(1, 1, 1)), f.x);
    return mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);
}

// A world position in the frame's cells (cell centres at (i + 0.5) dx).
fn to_cells(p: vec3<f32>) -> vec3<f32> {
    return (p - u.box_min.xyz) / (u.box_max.xyz - u.box_min.xyz) * u.dims.xyz - vec3<f32>(0.5);
}

// Trilinear density at a world position.
fn sample(p: vec3<f32>) -> f32 {
    return trilinear(density, to_cells(p)).r;
}

// Trilinear (temperature, flame, soot) at a world position.
fn fire_sample(p: vec3<f32>) -> vec3<f32> {
    return trilinear(fire, to_cells(p)).rgb;
}

// The obstacles' distance at a world position: trilinear between the samples inside
// their box, plus the distance to the box outside it (a lower bound, which is all
// sphere tracing needs).
fn sdf(p: vec3<f32>) -> f32 {
    let q = clamp(p, u.solid_min.xyz, u.solid_max.xyz);
    let out = length(p - q);
    let d = trilinear(solid_sdf, (q - u.solid_min.xyz) / u.solid_min.w - vec3<f32>(0.5)).r;
    if out > 0.0 {
        return max(d, 0.0) + out;
    }
    return d;
}

// The share of the sky reaching a world position through the smoke (1 without a volume).
fn sky_at(p: vec3<f32>) -> f32 {
    if u.extra.y < 0.5 {
        return 1.0;
    }
    return trilinear(sky_light, (p - u.sky_min.xyz) / u.sky_min.w - vec3<f32>(0.5)).r;
}

fn has_solids() -> bool {
    return u.solid_max.w > 0.5;
}

// The first point of the obstacles' surface along the ray within [t0, t1] (sphere
// tracing, as the CPU renderer's `Surface::hit`), or -1 where it misses. An eye inside
// a solid sees its surface at t0.
fn trace_solid(o: vec3<f32>, d: vec3<f32>, t0: f32, t1: f32) -> f32 {
    if !has_solids() {
        return -1.0;
    }
    let inv = 1.0 / d;
    let a = (u.solid_min.xyz - o) * inv;
    let b = (u.solid_max.xyz - o) * inv;
    let lo = min(a, b);
    let hi = max(a, b);
    var t = max(t0, max(max(lo.x, lo.y), lo.z));
    let tb = min(t1, min(min(hi.x, hi.y), hi.z));
    let eps = 0.02 * u.solid_min.w;
    for (var k = 0; k < 160; k = k + 1) {
        if t > tb {
            return -1.0;
        }
        let dist = sdf(o + d * t);
        if dist < eps {
            return t;
        }
        // the trilinear distance may grow a little faster than 1 per metre
        t = t + 0.9 * dist;
    }
    return -1.0;
}

// Outward normal of the obstacles' surface by central differences of the distance.
fn solid_normal(p: vec3<f32>) -> vec3<f32> {
    let h = 0.5 * u.solid_min.w;
    let n = vec3<f32>(
        sdf(p + vec3<f32>(h, 0.0, 0.0)) - sdf(p - vec3<f32>(h, 0.0, 0.0)),
        sdf(p + vec3<f32>(0.0, h, 0.0)) - sdf(p - vec3<f32>(0.0, h, 0.0)),
        sdf(p + vec3<f32>(0.0, 0.0, h)) - sdf(p - vec3<f32>(0.0, 0.0, h)),
    );
    let l = length(n);
    if l < 1e-12 {
        return vec3<f32>(0.0, 1.0, 0.0);
    }
    return n / l;
}

// Light the flame emits per metre, by Planck's law as the CPU renderer's FlameTable::at:
// the blackbody chromaticity (linear in T) times the luminance relative to 2,000 K (its
// log, `.w`, linear in 1/T), times the flame and the render node's scale.
fn flame_light(tf: vec2<f32>) -> vec3<f32> {
    if tf.y <= 0.0 {
        return vec3<f32>(0.0);
    }
    let k = clamp(u.fire.w + tf.x, 500.0, u.fire.y * u.fire.z);
    let x = k / u.fire.z;
    let i = min(u32(x), u32(u.fire.y) - 1u);
    let t0 = max(f32(i) * u.fire.z, 500.0);
    let t1 = max(f32(i + 1u) * u.fire.z, 500.0);
    let c = mix(u.blackbody[i].rgb, u.blackbody[i + 1u].rgb, x - f32(i));
    var w = 0.0;
    if t1 > t0 {
        w = (1.0 / k - 1.0 / t0) / (1.0 / t1 - 1.0 / t0);
    }
    let ln_y = mix(u.blackbody[i].w, u.blackbody[i + 1u].w, w);
    return c * exp(ln_y) * tf.y * u.fire.x;
}

// Entry and exit distances of the ray through the box (t0 > t1: miss).
fn hit_box(o: vec3<f32>, d: vec3<f32>) -> vec2<f32> {
    let inv = 1.0 / d;
    let a = (u.box_min.xyz - o) * inv;
    let b = (u.box_max.xyz - o) * inv;
    let lo = min(a, b);
    let hi = max(a, b);
    return vec2<f32>(max(max(lo.x, lo.y), max(lo.z, 0.0)), min(min(hi.x, hi.y), hi.z));
}

// Outward normal of the box's face through which the ray enters it (facing the eye
// when it is inside the box).
fn entry_normal(o: vec3<f32>, d: vec3<f32>) -> vec3<f32> {
    let inv = 1.0 / d;
    let lo = min((u.box_min.xyz - o) * inv, (u.box_max.xyz - o) * inv);
    if max(max(lo.x, lo.y), lo.z) <= 0.0 {
        return -d;
    }
    if lo.x >= lo.y && lo.x >= lo.z {
        return vec3<f32>(-sign(d.x), 0.0, 0.0);
    }
    if lo.y >= lo.z {
        return vec3<f32>(0.0, -sign(d.y), 0.0);
    }
    return vec3<f32>(0.0, 0.0, -sign(d.z));
}

fn sky(d: vec3<f32>) -> vec3<f32> {
    return mix(u.sky_bottom.rgb, u.sky_top.rgb, clamp(d.y * 1.5 + 0.2, 0.0, 1.0));
}

// Transmittance toward the light over a few growing steps (0 where a step lands in a
// solid: the obstacles shadow the smoke).
fn shadow(p: vec3<f32>, dx: f32) -> f32 {
    return shadow_along(p, u.light_dir.xyz, 1e30, dx);
}

// The same along `l` for at most `reach` metres (toward a point light).
fn shadow_along(p: vec3<f32>, l: vec3<f32>, reach: f32, dx: f32) -> f32 {
    var tau = 0.0;
    var s = 2.0 * dx;
    var q = p;
    var gone = 0.0;
    let solids = has_solids();
    for (var k = 0; k < 6; k = k + 1) {
        s = min(s, reach - gone);
        if s <= 0.0 {
            break;
        }
        gone = gone + s;
        q = q + l * s;
        if solids && sdf(q) < 0.0 {
            return 0.0;
        }
        tau = tau + sample(q) * u.shading.x * s;
        s = s * 1.6;
    }
    return exp(-tau);
}

// A point of the obstacles' surface facing `n`, lit as the CPU renderer's `Scene::solid`
// in the render node's light units: albedo × (the key light through the smoke and past
// the solids, Lambert, + the sky).
fn shade_solid(p: vec3<f32>, n: vec3<f32>, dx: f32) -> vec3<f32> {
    let lit = u.light_color.rgb;
    let l = u.light_dir.xyz;
    var key = max(dot(n, l), 0.0);
    if key > 0.0 {
        key = key * shadow(p + n * (0.5 * dx), dx);
        let start = p + n * (0.1 * u.solid_min.w);
        if key > 0.0 && trace_solid(start, l, 0.0, 1e30) >= 0.0 {
            key = 0.0;
        }
    }
    let out = p + n * (0.5 * dx);
    return u.extra.x * ((lit * key + extra_lights(out, n, dx)) * u.shading.w + u.ambient.rgb * sky_at(out));
}

// The fill and the point lights (the render node's and the flame's) on a surface at `p`
// facing `n`, through the smoke, as the CPU renderer's `Scene::extra_lights` (the
// solids' shadows are the key light's only). The flame's intensity carries the phase's
// normalisation (`flame_rad.w`), which a surface, lit per directional light
// (`shading.w`), takes back out.
fn extra_lights(p: vec3<f32>, n: vec3<f32>, dx: f32) -> vec3<f32> {
    var e = vec3<f32>(0.0);
    if u.fill_dir.w > 0.5 {
        let l = u.fill_dir.xyz;
        e = e + u.fill_rad.rgb * (max(dot(n, l), 0.0) * shadow_along(p, l, 1e30, dx));
    }
    if u.point_rad.w > 0.5 {
        let t = toward(p, u.point_at, dx);
        e = e + u.point_rad.rgb * (max(dot(n, t.l), 0.0) * t.tr / t.d2);
    }
    if u.flame_rad.w > 0.0 {
        let t = toward(p, u.flame_point, dx);
        let k = u.flame_rad.w / max(u.shading.z, 1e-12);
        e = e + u.flame_rad.rgb * (k * max(dot(n, t.l), 0.0) * t.tr / t.d2);
    }
    return e;
}

// A point light at `at.xyz` seen from `p`: the direction toward it, the transmittance
// of the smoke on the way and the squared distance its 1/d² is taken at (no less than
// `at.w`, its size).
struct Toward {
    l: vec3<f32>,
    tr: f32,
    d2: f32,
};

fn toward(p: vec3<f32>, at: vec4<f32>, dx: f32) -> Toward {
    let to = at.xyz - p;
    let l2 = dot(to, to);
    let dist = sqrt(l2);
    let l = to / max(dist, 1e-6);
    return Toward(l, shadow_along(p, l, dist, dx), max(l2, at.w));
}

// Octaves of multiple scattering through transmittance t, as the CPU renderer's
// `Octaves::through` (octave i adds 0.5^i of the light that reaches deeper than single
// scattering, t^(0.5^i) − t) with the phase left out: the viewport scatters isotropically.
fn through(t: f32) -> f32 {
    let n = i32(u.box_min.w);
    if n <= 1 || t <= 0.0 {
        return max(t, 0.0);
    }
    let ln_t = log(t);
    var l = t;
    var f = 0.5;
    for (var i = 1; i < n; i = i + 1) {
        l = l + f * max(exp(ln_t * f) - t, 0.0);
        f = f * 0.5;
    }
    return l;
}

@fragment
fn fs_main(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let ndc = vec2<f32>(
        (frag.x - u.rect.x) / u.rect.z * 2.0 - 1.0,
        1.0 - (frag.y - u.rect.y) / u.rect.w * 2.0,
    );
    let far = u.inv_view_proj * vec4<f32>(ndc, 1.0, 1.0);
    let eye = u.camera.xyz;
    let dir = normalize(far.xyz / far.w - eye);
    let bg = sky(dir);
    let span = hit_box(eye, dir);
    if span.x >= span.y {
        return vec4<f32>(encode(bg), 1.0);
    }
    let size = u.box_max.xyz - u.box_min.xyz;
    let dx = size.x / u.dims.x;
    let ds = dx * u.dims.w;
    var t = span.x + ds * 0.5;
    var trans = 1.0;
    var color = vec3<f32>(0.0);
    let lit = u.light_color.rgb * u.shading.z;
    let amb = u.ambient.rgb;
    let albedo = u.smoke_color.a;
    // the gas is marched up to the first surface, which shows through what is left
    var behind = bg;
    var end = span.y;
    let ts = trace_solid(eye, dir, span.x, span.y);
    if ts >= 0.0 {
        let p = eye + dir * ts;
        var n = solid_normal(p);
        // the ray enters the box inside a solid (one that the box cuts, or around the
        // eye): the face it enters by is what shows. So too within half a cell of that
        // face where the surface is no further than that: the sampled distance is
        // clamped at the box, and its differences there (the edge where a cut face meets
        // the solid's own surface) would shade a ragged seam
        let h = 0.5 * u.solid_min.w;
        let dp = sdf(p);
        if dp < 0.0 || (ts <= span.x + h && dp < h) {
            n = entry_normal(eye, dir);
        }
        behind = shade_solid(p, n, dx);
        end = ts;
    }
    loop {
        if t >= end || trans < 0.01 {
            break;
        }
        let p = eye + dir * t;
        let rho = sample(p);
        let sigma = rho * u.shading.x;
        var soot_share = 0.0;
        if u.fire.x > 0.0 || u.soot_color.w > 0.5 {
            let tfs = fire_sample(p);
            if u.fire.x > 0.0 {
                // emitted light, attenuated by the gas in front
                color = color + trans * flame_light(tfs.xy) * ds;
            }
            soot_share = clamp(tfs.z / max(rho, 1e-12), 0.0, 1.0);
        }
        if sigma > 1e-4 {
            let a = 1.0 - exp(-sigma * ds);
            var sun = lit * through(shadow(p, dx));
            if u.flame_rad.w > 0.0 {
                // the flame lights the smoke around it, as the CPU renderer's point light
                let t = toward(p, u.flame_point, dx);
                sun = sun + u.flame_rad.rgb * (u.flame_rad.w * through(t.tr) / t.d2);
            }
            if u.fill_dir.w > 0.5 {
                // the render node's fill light, through the smoke
                let tr = shadow_along(p, u.fill_dir.xyz, 1e30, dx);
                sun = sun + u.fill_rad.rgb * (u.shading.z * through(tr));
            }
            if u.point_rad.w > 0.5 {
                // and its point light
                let t = toward(p, u.point_at, dx);
                sun = sun + u.point_rad.rgb * (u.shading.z * through(t.tr) / t.d2);
            }
            let sky = amb * sky_at(p);
            // smoke and soot mix per voxel, each with its own albedo (as the CPU renderer)
            let smoke = u.smoke_color.rgb * (albedo * (sun + sky));
            let soot = u.soot_color.rgb * (sun + sky);
            color = color + trans * a * mix(smoke, soot, soot_share);
            trans = trans * (1.0 - a);
        }
        t = t + ds;
    }
    return vec4<f32>(encode(color + trans * behind), 1.0);
}

// Exposure and the Narkowicz ACES filmic curve, as the CPU renderer's `encode`, so
// bright flame rolls off instead of clipping white.
fn encode(c: vec3<f32>) -> vec3<f32> {
    let e = max(c * u.light_dir.w, vec3<f32>(0.0));
    let x = clamp((e * (2.51 * e + 0.03)) / (e * (2.43 * e + 0.59) + 0.14), vec3<f32>(0.0), vec3<f32>(1.0));
    if u.camera.w > 0.5 {
        return pow(x, vec3<f32>(1.0 / 2.2));
    }
    return x;
}
