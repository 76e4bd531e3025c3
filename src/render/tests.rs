//! Tests of the renderer: the backdrop's transform, shadows, emission, soot, solids,
//! determinism across threads and the passes.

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
        surface: None,
        motion: None,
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
    // (the key light alone: the sky lights dense smoke's inside less, see
    // the_sky_reaches_into_smoke_as_its_transmittance_allows)
    front.ambient = 0.0;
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

/// Planck's luminance ∫ B(λ, T) ȳ(λ) dλ at 1 nm steps over 380–780 nm, with ȳ the CIE
/// 1931 table at 10 nm (linearly interpolated): written apart from the renderer's
/// integral (the Gaussian fit of the observer) so the test checks it, not itself.
fn planck_luminance(kelvin: f64) -> f64 {
    const YBAR: [f64; 41] = [
        0.000039, 0.00012, 0.000396, 0.00121, 0.004, 0.0116, 0.023, 0.038, 0.06, 0.09098, 0.13902,
        0.20802, 0.323, 0.503, 0.71, 0.862, 0.954, 0.99495, 0.995, 0.952, 0.87, 0.757, 0.631,
        0.503, 0.381, 0.265, 0.175, 0.107, 0.061, 0.032, 0.017, 0.00821, 0.004102, 0.002091,
        0.001047, 0.00052, 0.000249, 0.00012, 0.00006, 0.00003, 0.000015,
    ];
    (380..=780)
        .map(|nm: usize| {
            let i = ((nm - 380) / 10).min(39);
            let f = (nm - 380 - 10 * i) as f64 / 10.0;
            let ybar = YBAR[i] * (1.0 - f) + YBAR[i + 1] * f;
            let l = nm as f64 * 1e-9;
            ybar / (l.powi(5) * ((1.438_776_9e-2 / (l * kelvin)).exp() - 1.0))
        })
        .sum()
}

/// The flame's brightness follows Planck's law: the luminance ratio between two gas
/// temperatures is Planck's within 5 %, over the range where fire glows (800–3,000 K);
/// a unit of flame at 2,000 K emits flame_intensity × 2^flame_exposure in luminance;
/// the colour runs from red to near white, and cold gas is black.
#[test]
fn flame_luminance_follows_plancks_law() {
    let p = RenderParams {
        flame_intensity: 3.0,
        flame_exposure: 1.0,
        ..crate::nodes::render::defaults()
    };
    let fc = FlameColour::new(&p);
    let lum = |kelvin: f32| luminance(fc.at(1.0, kelvin - AMBIENT_K)) as f64;
    assert!(
        (lum(FLAME_REFERENCE_K) - 6.0).abs() < 1e-3 * 6.0,
        "{}",
        lum(2000.0)
    );
    for (a, b) in [
        (1000.0, 2000.0),
        (1234.0, 1876.0),
        (800.0, 1500.0),
        (2000.0, 2900.0),
        (1450.0, 1550.0),
    ] {
        let got = lum(a) / lum(b);
        let want = planck_luminance(a as f64) / planck_luminance(b as f64);
        assert!(
            (got / want - 1.0).abs() < 0.05,
            "{a} K / {b} K: {got:e} vs Planck's {want:e}"
        );
    }
    // the fall the old, colour-only law did not have: 1,000 K is under 1e-4 of 2,000 K
    assert!(lum(1000.0) < 1e-4 * lum(2000.0));
    assert!(
        lum(300.0) < 1e-12 * lum(2000.0),
        "ambient gas does not glow"
    );
    let red = fc.at(1.0, 1000.0 - AMBIENT_K);
    let white = fc.at(1.0, 6500.0 - AMBIENT_K);
    assert!(red.x > 5.0 * red.y && red.y > red.z, "{red}");
    let w = white / white.max_element();
    assert!(w.min_element() > 0.85, "6,500 K is near white: {w}");
}

/// The GPU viewport's coarser table (GPU_TABLE_ENTRIES, GPU_TABLE_STEP_K apart, looked up by
/// `assets/viewport.wgsl`'s `flame_light` with FlameTable::at's interpolation)
/// keeps Planck's luminance ratios within 5 % too, and agrees with the renderer's table.
#[test]
fn the_viewports_flame_table_keeps_plancks_ratios() {
    let gpu = FlameTable::new(GPU_TABLE_ENTRIES, GPU_TABLE_STEP_K);
    let cpu = FlameTable::new(BB_STEPS + 1, BB_MAX_K / BB_STEPS as f32);
    let lum = |t: &FlameTable, k: f32| luminance(t.at(k)) as f64;
    for k in [850.0, 1111.0, 1500.0, 1740.0, 2222.0, 3100.0] {
        let want = planck_luminance(k as f64) / planck_luminance(2000.0);
        let got = lum(&gpu, k) / lum(&gpu, 2000.0);
        assert!(
            (got / want - 1.0).abs() < 0.05,
            "{k} K: {got:e} vs {want:e}"
        );
        let (g, c) = (gpu.at(k), cpu.at(k));
        assert!(
            (g - c).length() <= 0.05 * c.length(),
            "{k} K: viewport {g} vs renderer {c}"
        );
    }
}

/// Anti-aliasing: a dense cube's silhouette against the sky. Rendered with `samples` rays
/// a pixel, its alpha converges to the pixels' coverage: 16 samples are much closer to a
/// 256-sample reference than one ray a pixel is (whose edge is a staircase of 0s and 1s),
/// and the image is the same on 1 and 2 threads.
#[test]
fn samples_antialias_edges_toward_the_pixels_coverage() {
    let n = 16;
    // an opaque, slightly turned cube in the middle of the box
    let density: Vec<f32> = (0..n * n * n)
        .map(|c| {
            let (i, j, k) = Dims::new(n, n, n).ijk(c);
            let inside = |a: usize| (4..12).contains(&a);
            f32::from(u8::from(inside(i) && inside(j) && inside(k)))
        })
        .collect();
    let v = vol(n, &density);
    let at = |samples: u32| {
        let mut p = small(40, 30, false);
        (p.camera_position, p.camera_target) = (Vec3::new(0.9, 0.7, 2.4), Vec3::splat(0.5));
        p.density_scale = 400.0;
        p.samples = samples;
        render_passes(&v, &p, false)
    };
    let alpha = |ps: &Passes| ps.rgba.iter().map(|c| c[3]).collect::<Vec<f32>>();
    let (one, sixteen, reference) = (alpha(&at(1)), alpha(&at(16)), alpha(&at(256)));
    let err = |a: &[f32]| -> f32 { a.iter().zip(&reference).map(|(x, r)| (x - r).abs()).sum() };
    let edge = reference.iter().filter(|&&a| a > 0.05 && a < 0.95).count();
    assert!(edge > 20, "the reference has soft edge pixels: {edge}");
    assert!(
        err(&sixteen) < 0.3 * err(&one),
        "16 samples {} vs one {}",
        err(&sixteen),
        err(&one)
    );
    let mut p = small(40, 30, false);
    (p.camera_position, p.camera_target) = (Vec3::new(0.9, 0.7, 2.4), Vec3::splat(0.5));
    p.samples = 8;
    let imgs: Vec<Vec<u8>> = [1, 2]
        .iter()
        .map(|&k| on_threads(k, || render(&v, &p).into_raw()))
        .collect();
    assert_eq!(imgs[0], imgs[1], "the same bits on 1 and 2 threads");
}

/// Rays of a `w`×`h` picture from `p`'s camera, each with whether it meets the sphere
/// (centre `c`, radius `r`).
fn sphere_rays(p: &RenderParams, c: Vec3, r: f32) -> Vec<(Vec3, bool)> {
    let cam = Camera::new(p);
    let (w, h) = (p.width as usize, p.height as usize);
    (0..w * h)
        .map(|i| {
            let rd = cam.ray(i % w, i / w);
            let oc = cam.pos - c;
            let b = oc.dot(rd);
            (rd, b * b - (oc.length_squared() - r * r) >= 0.0)
        })
        .collect()
}

/// A traced obstacle is its exact surface: every pixel's hit point (eye + ray × depth
/// pass) of a sphere lies on it to a hundredth of a cell, the pixels off it are empty, where
/// the same sphere drawn from a 16³ cell mask is off by up to a cell (a stair-stepped rod
/// is what the README's pictures showed).
#[test]
fn traced_solids_are_their_exact_surfaces_not_cells() {
    let n = 16;
    let (c, r) = (Vec3::splat(0.5), 0.3);
    let sphere = Shape::Sphere {
        center: c,
        radius: r,
    };
    let d = vec![0.0; n * n * n];
    let dm = Dims::new(n, n, n);
    let mask: Vec<u8> = (0..dm.len())
        .map(|i| {
            let (a, b, k) = dm.ijk(i);
            let q = (Vec3::new(a as f32, b as f32, k as f32) + 0.5) / n as f32;
            u8::from(q.distance(c) < r)
        })
        .collect();
    let traced = Volume {
        surface: Some(&sphere),
        ..vol(n, &d)
    };
    let cells = Volume {
        solid: Some(&mask),
        ..vol(n, &d)
    };
    let p = small(48, 36, false).framed(&traced);
    let eye = Camera::new(&p).pos;
    let rays = sphere_rays(&p, c, r);
    // the worst distance of a hit point from the sphere, and how many pixels were hit
    let err = |v: &Volume| {
        let passes = render_passes(v, &p, false);
        let mut worst = 0.0f32;
        let mut drawn = 0usize;
        for (k, &(rd, meets)) in rays.iter().enumerate() {
            if passes.rgba[k][3] == 1.0 {
                worst = worst.max(((eye + rd * passes.depth[k]).distance(c) - r).abs());
                drawn += 1;
            } else {
                // a grazing ray may fall either side of the silhouette
                assert!(!meets || passes.rgba[k][3] == 0.0, "pixel {k}");
            }
        }
        (worst, drawn)
    };
    let hits = rays.iter().filter(|r| r.1).count();
    let (traced_err, traced_n) = err(&traced);
    assert!(
        traced_n.abs_diff(hits) <= 8,
        "{traced_n} of {hits} pixels drawn"
    );
    assert!(
        traced_err < 0.01 / n as f32,
        "traced hit points off by {traced_err}"
    );
    let (cell_err, _) = err(&cells);
    assert!(
        cell_err > 20.0 * traced_err.max(1e-5),
        "cells {cell_err}, traced {traced_err}"
    );
}

/// A traced solid casts its shadow into the gas and onto the ground: behind a sphere
/// (as the light sees it) the fog's light is gone, beside it untouched, and the ground
/// under it is darker than the ground beside it; the sphere's own lit side is lit.
#[test]
fn traced_solids_cast_shadows_into_the_gas_and_onto_the_ground() {
    let n = 24;
    let fog = vec![0.02; n * n * n];
    let sphere = Shape::Sphere {
        center: Vec3::new(0.5, 0.6, 0.5),
        radius: 0.12,
    };
    let v = Volume {
        surface: Some(&sphere),
        ..vol(n, &fog)
    };
    let p = RenderParams {
        light_direction: Vec3::Y,
        ..small(32, 24, true)
    };
    let prep = Prepared::new(&v, &p);
    let (below, beside) = (Vec3::new(0.5, 0.3, 0.5), Vec3::new(0.15, 0.3, 0.5));
    assert!(prep.shadow_at(below) < 0.05, "{}", prep.shadow_at(below));
    let open = prep.smoke_shadow_at(beside);
    assert!(open > 0.5 && (prep.shadow_at(beside) - open).abs() < 1e-6);
    let scene = Scene::new(&v, &p);
    let ground = |x: f32| scene.ground(Vec3::new(x, 0.0, 0.5), 1.0, Vec3::NEG_Y).x;
    assert!(
        ground(0.5) < 0.8 * ground(0.15),
        "{} vs {}",
        ground(0.5),
        ground(0.15)
    );
    let top = Vec3::new(0.5, 0.72, 0.5);
    let lit = scene.solid(&prep, top, Vec3::Y);
    let under = scene.solid(&prep, Vec3::new(0.5, 0.48, 0.5), Vec3::NEG_Y);
    assert!(lit.x > 2.0 * under.x, "lit {lit} vs unlit {under}");
}

/// Multiple scattering by octaves leaves thin smoke as single scattering lit it (the
/// extra octaves add only light that reaches deeper than single scattering says) and
/// gives dense smoke back light that single scattering loses: through a transmittance of
/// e^-4 four octaves carry more than three times what one does.
#[test]
fn octaves_lift_dense_smoke_and_leave_thin_smoke() {
    let (one, four) = (Octaves::new(1, 0.3), Octaves::new(4, 0.3));
    assert_eq!(four.through(1.0), one.through(1.0));
    for t in [0.99f32, 0.5, 0.1, 0.01] {
        assert!(four.through(t) >= one.through(t), "t {t}");
    }
    let deep = (-4.0f32).exp();
    assert!(four.through(deep) > 3.0 * one.through(deep));
    assert!((four.through(0.999) / one.through(0.999) - 1.0).abs() < 0.01);
    // in a picture: a dense blob's lit light grows, a faint one's hardly
    let n = 24;
    let direct = |rho: f32, octaves: u32| {
        let b = blob(n, Vec3::splat(0.5), 0.2, rho, false);
        let p = RenderParams {
            octaves,
            ..small(32, 24, false)
        };
        let passes = render_passes(&vol(n, &b), &p, false);
        passes.direct.iter().map(|c| c.x as f64).sum::<f64>()
    };
    let (dense1, dense4) = (direct(2.0, 1), direct(2.0, 4));
    let (thin1, thin4) = (direct(0.005, 1), direct(0.005, 4));
    assert!(dense4 > 1.2 * dense1, "dense {dense1} -> {dense4}");
    assert!(thin4 < 1.02 * thin1, "thin {thin1} -> {thin4}");
}

/// The fill light lights the smoke and is shadowed by it; the point light's irradiance
/// falls off as 1/d² on the ground and its light is shadowed by smoke between.
#[test]
fn fill_and_point_lights_light_and_are_shadowed() {
    let n = 24;
    let b = blob(n, Vec3::splat(0.5), 0.15, 1.0, false);
    let dark = RenderParams {
        light_intensity: 0.0,
        ambient: 0.0,
        ..small(32, 24, false)
    };
    let lit = RenderParams {
        fill_intensity: 2.0,
        fill_direction: Vec3::X,
        ..dark.clone()
    };
    let sum = |p: &RenderParams| {
        render_passes(&vol(n, &b), p, false)
            .rgba
            .iter()
            .map(|c| c[0] as f64)
            .sum::<f64>()
    };
    assert_eq!(sum(&dark), 0.0);
    assert!(sum(&lit) > 0.0);
    let prep = Prepared::new(&vol(n, &b), &lit);
    let (near, far) = (Vec3::new(0.8, 0.5, 0.5), Vec3::new(0.2, 0.5, 0.5));
    assert!(prep.fill_shadow_at(far) < 0.5 * prep.fill_shadow_at(near));
    // the point light above an empty box: 1/d² on the ground
    let empty = vec![0.0; n * n * n];
    let point = RenderParams {
        point_intensity: 1.0,
        point_position: Vec3::new(0.5, 0.8, 0.5),
        ..dark.clone()
    };
    let v = vol(n, &empty);
    let scene = Scene::new(&v, &point);
    let prep = Prepared::new(&v, &point);
    let at = |y: f32| scene.extra_lights(&prep, Vec3::new(0.5, y, 0.5), Vec3::Y).x;
    assert!(
        (at(0.4) / at(0.0) - 4.0).abs() < 0.01,
        "{} {}",
        at(0.4),
        at(0.0)
    );
    // and smoke between the light and the ground shadows it
    let scene = Scene::new(&v, &point);
    let open = scene
        .extra_lights(&prep, Vec3::new(0.5, 0.0, 0.5), Vec3::Y)
        .x;
    let v = vol(n, &b);
    let (scene, prep) = (Scene::new(&v, &point), Prepared::new(&v, &point));
    let behind = scene
        .extra_lights(&prep, Vec3::new(0.5, 0.0, 0.5), Vec3::Y)
        .x;
    assert!(behind < 0.5 * open, "{behind} vs {open}");
}

/// The flame lights what is around it: a point light at the luminance-weighted centre of
/// its emission carrying all it emits; smoke beside a flame is brighter with
/// `flame_light` on than off, and the light's centre is the flame blob's.
#[test]
fn the_flame_lights_the_smoke_around_it() {
    let n = 24;
    let c = Vec3::new(0.35, 0.5, 0.5);
    let flame = blob(n, c, 0.06, 1.0, false);
    let hot = vec![1700.0; n * n * n];
    let smoke = blob(n, Vec3::new(0.7, 0.5, 0.5), 0.08, 0.5, false);
    let v = Volume {
        channels: shaded(&[(Channel::Flame, &flame), (Channel::Temperature, &hot)]),
        ..vol(n, &smoke)
    };
    let p = |flame_light: f32| RenderParams {
        flame_light,
        light_intensity: 0.0,
        ambient: 0.0,
        ..small(32, 24, false)
    };
    let prep = Prepared::new(&v, &p(1.0));
    assert_eq!(prep.points.len(), 1);
    assert!(
        prep.points[0].at.distance(c) < 1e-3,
        "{}",
        prep.points[0].at
    );
    assert!(Prepared::new(&v, &p(0.0)).points.is_empty());
    // the smoke blob's side of the picture, without the flame's own glow: the scattered
    // light of the smoke alone
    let lit = |fl: f32| {
        let ps = render_passes(&v, &p(fl), false);
        let (w, h) = (32usize, 24usize);
        let mut s = 0.0f64;
        for y in 0..h {
            for x in 0..w {
                let e = ps.emission[y * w + x];
                let c = ps.rgba[y * w + x];
                s += f64::from(c[0] - e.x);
            }
        }
        s
    };
    let (off, on) = (lit(0.0), lit(1.0));
    assert!(off.abs() < 1e-6, "{off}");
    assert!(on > 1e-3, "{on}");
}

/// The alpha of `p`'s passes, row-major.
fn alphas(v: &Volume, p: &RenderParams) -> Vec<f32> {
    render_passes(v, p, false)
        .rgba
        .iter()
        .map(|c| c[3])
        .collect()
}

/// (Σ alpha, alpha-weighted variance of x, of y) of an image's alpha, in pixels².
fn spread_xy(a: &[f32], w: usize) -> (f32, f32, f32) {
    let sum: f32 = a.iter().sum();
    let m =
        |f: &dyn Fn(usize) -> f32| a.iter().enumerate().map(|(i, &v)| v * f(i)).sum::<f32>() / sum;
    let (mx, my) = (m(&|i| (i % w) as f32), m(&|i| (i / w) as f32));
    let vx = m(&|i| ((i % w) as f32 - mx).powi(2));
    let vy = m(&|i| ((i / w) as f32 - my).powi(2));
    (sum, vx, vy)
}

/// Motion blur smears a moving blob along its motion and not across it, keeps its
/// coverage, and does nothing where the gas stands still; off (shutter 0) it is the
/// unblurred picture to the bit.
#[test]
fn motion_blur_smears_along_the_velocity_and_keeps_the_coverage() {
    let n = 32;
    let b = blob(n, Vec3::splat(0.5), 0.08, 3.0, false);
    let (vx, still) = (vec![1.2f32; b.len()], vec![0.0f32; b.len()]);
    let mut p = small(64, 64, false);
    (p.camera_position, p.camera_target, p.samples) =
        (Vec3::new(0.5, 0.5, 2.0), Vec3::splat(0.5), 16);
    let sharp = alphas(&vol(n, &b), &p);
    let moving = Volume {
        motion: Some(Motion {
            velocity: [&vx, &still, &still],
            frame_seconds: 1.0 / 30.0,
        }),
        ..vol(n, &b)
    };
    let resting = Volume {
        motion: Some(Motion {
            velocity: [&still, &still, &still],
            frame_seconds: 1.0 / 30.0,
        }),
        ..vol(n, &b)
    };
    assert_eq!(
        alphas(&moving, &p),
        sharp,
        "shutter 0: no blur, the same bits"
    );
    p.shutter = 1.0; // 1.2 m/s over 1/30 s: 0.04 m, 1.3 cells, ~3 px
    let blurred = alphas(&moving, &p);
    let (s0, x0, y0) = spread_xy(&sharp, 64);
    let (s1, x1, y1) = spread_xy(&blurred, 64);
    assert!(x1 > x0 + 0.4, "smeared along x: variance {x0} -> {x1}");
    assert!((y1 - y0).abs() < 0.15 * y0, "not across: {y0} -> {y1}");
    assert!((s1 - s0).abs() < 0.03 * s0, "coverage kept: {s0} -> {s1}");
    let calm = alphas(&resting, &p);
    let off = calm
        .iter()
        .zip(&sharp)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(off < 0.02, "still gas under an open shutter: {off}");
}

/// A thin lens keeps the plane in focus sharp and blurs what lies before or behind it.
#[test]
fn depth_of_field_blurs_out_of_focus_gas_only() {
    let n = 32;
    let b = blob(n, Vec3::splat(0.5), 0.05, 4.0, false);
    let mut p = small(64, 64, false);
    (p.camera_position, p.camera_target, p.samples) =
        (Vec3::new(0.5, 0.5, 2.0), Vec3::splat(0.5), 32);
    let v = vol(n, &b);
    let (_, pin, _) = spread_xy(&alphas(&v, &p), 64);
    p.aperture = 0.08;
    let (_, focused, _) = spread_xy(&alphas(&v, &p), 64);
    p.focus_distance = 0.8;
    let (_, defocused, _) = spread_xy(&alphas(&v, &p), 64);
    assert!(
        (focused - pin).abs() < 0.1 * pin,
        "in focus: {pin} -> {focused}"
    );
    // gas 1.5 m away with the focus at 0.8 m spreads over a disc of angular radius
    // aperture × |1/0.8 − 1/1.5|: a uniform disc of R pixels adds R²/4 to the variance
    let px = (p.fov_deg.to_radians() * 0.5).tan() * 2.0 / 64.0;
    let r = 0.08 * (1.0 / 0.8 - 1.0 / 1.5) / px;
    let added = defocused - pin;
    assert!(
        (added - r * r / 4.0).abs() < 0.3 * r * r / 4.0,
        "out of focus: variance {pin} -> {defocused}, a disc of {r} px adds {}",
        r * r / 4.0
    );
}

/// In Cycles' units the smoke scatters the key light through a phase function that
/// integrates to 1 (the gasfx units' lobe over 4π), the ground reflects albedo/π of a
/// sun, and the ambient is the backdrop's mean colour times its strength.
#[test]
fn cycles_units_normalise_the_phase_and_the_ground() {
    let n = 24;
    let b = blob(n, Vec3::splat(0.5), 0.1, 0.2, false);
    let mut p = small(24, 24, false);
    (p.camera_position, p.camera_target, p.octaves, p.ambient) =
        (Vec3::new(0.5, 0.5, 2.5), Vec3::splat(0.5), 1, 0.0);
    let gasfx = render_passes(&vol(n, &b), &p, false);
    p.light_units = LightUnits::Cycles;
    let cycles = render_passes(&vol(n, &b), &p, false);
    let sum = |ps: &Passes| ps.direct.iter().map(|c| c.x + c.y + c.z).sum::<f32>();
    let ratio = sum(&cycles) / sum(&gasfx);
    let want = 1.0 / (4.0 * std::f32::consts::PI);
    assert!(
        (ratio - want).abs() < 1e-3 * want,
        "direct light {ratio} vs 1/4π {want}"
    );
    // the ground under a sun alone: albedo/π of its irradiance (within the little of the
    // backdrop that the ground's haze mixes in at 1 m)
    let mut g = small(8, 8, true);
    (g.camera_position, g.camera_target, g.ambient) =
        (Vec3::new(0.5, 1.0, 0.5), Vec3::new(0.5, 0.0, 0.5), 0.0);
    let empty = vec![0.0; n * n * n];
    let lit = |units| {
        let q = RenderParams {
            light_units: units,
            ..g.clone()
        };
        render_passes(&vol(n, &empty), &q, true).rgba[36]
    };
    let (a, c) = (lit(LightUnits::Gasfx), lit(LightUnits::Cycles));
    for k in 0..3 {
        assert!(
            (c[k] / a[k] / std::f32::consts::FRAC_1_PI - 1.0).abs() < 0.015,
            "{a:?} {c:?}"
        );
    }
    // the ambient: the backdrop's mean at strength `ambient`, in place of the key light's colour
    let world = |units| {
        let q = RenderParams {
            light_units: units,
            light_intensity: 0.0,
            ambient: 1.0,
            ..g.clone()
        };
        render_passes(&vol(n, &empty), &q, true).rgba[36]
    };
    let w = world(LightUnits::Cycles);
    let sky = 0.5 * (g.background_top + g.background_bottom) * g.ground_color;
    assert!(
        (Vec3::new(w[0], w[1], w[2]) - sky).abs().max_element() < 0.02,
        "{w:?} vs {sky}"
    );
    let dark = world(LightUnits::Gasfx);
    assert!(
        dark[..3].iter().all(|&v| v < 2e-3),
        "gasfx's ambient follows the key light: {dark:?}"
    );
}

/// The sky lights the smoke through the smoke: in clear air every coarse cell sees all
/// of it; at the centre of a uniform cube with one octave, the mean over the 14 lattice
/// directions of exp(−σ·path) to the cube's faces (worked out here by hand: the 6 face
/// directions cross half the cube, the 8 corners √3 times that); outside the cube more
/// than inside; and with octaves, dense smoke's inside gets back some of the sky but
/// never more than clear air's.
#[test]
fn the_sky_reaches_into_smoke_as_its_transmittance_allows() {
    let n = 32;
    let empty = vec![0.0; n * n * n];
    let p = crate::nodes::render::defaults();
    let clear = Coarse::new(&vol(n, &empty), &p, 2).sky(4);
    assert!(clear.iter().all(|&s| s == 1.0));
    // a cube of 8 coarse cells a side (16 fine) in the middle, density 1
    let d = Dims::new(n, n, n);
    let cube: Vec<f32> = (0..d.len())
        .map(|c| {
            let (i, j, k) = d.ijk(c);
            f32::from(u8::from([i, j, k].iter().all(|&a| (8..24).contains(&a))))
        })
        .collect();
    let sigma = 16.0;
    let q = RenderParams {
        density_scale: sigma,
        ..p.clone()
    };
    let coarse = Coarse::new(&vol(n, &cube), &q, 2);
    let (cd, cdx) = (coarse.dims, coarse.cdx);
    let one = coarse.sky(1);
    // the coarse cell (8, 8, 8) is the cube's, next to its centre: 3.5 cells of it lie
    // toward the low faces, 4.5 toward the high ones (half its own cell, trapezoid)
    let (lo, hi) = (3.5 * cdx, 4.5 * cdx);
    let face: f32 = [lo, hi].iter().map(|&l| 3.0 * (-sigma * l).exp()).sum();
    let corner: f32 = (0..8)
        .map(|c| {
            // a corner direction leaves by the nearest of its three faces
            let l = [c & 1, c & 2, c & 4]
                .iter()
                .map(|&b| if b == 0 { lo } else { hi })
                .fold(f32::INFINITY, f32::min);
            (-sigma * l * 3f32.sqrt()).exp()
        })
        .sum();
    let want = (face + corner) / 14.0;
    let got = one[cd.idx(8, 8, 8)];
    assert!((got / want - 1.0).abs() < 1e-3, "{got} vs {want}");
    let outside = one[cd.idx(8, 8, 1)];
    assert!(
        outside > 0.5 && outside < 1.0 && outside > 4.0 * got,
        "{outside}"
    );
    let four = coarse.sky(4);
    assert!(four[cd.idx(8, 8, 8)] > 2.0 * got);
    assert!(four.iter().all(|&s| (0.0..=1.0 + 1e-6).contains(&s)));
    // and in a picture: with the sky alone, the dense cube's light falls as the sky's
    // reach does (it was the unshadowed sky on every voxel)
    let mut r = small(24, 24, false);
    (r.light_intensity, r.ambient, r.density_scale, r.octaves) = (0.0, 1.0, sigma, 1);
    r.light_units = LightUnits::Cycles;
    let dense = render_passes(&vol(n, &cube), &r, false);
    let centre = dense.rgba[12 * 24 + 12];
    let sky = 0.5 * (r.background_top + r.background_bottom) * r.smoke_color * r.albedo;
    assert!(
        centre[1] < 0.8 * sky.y && centre[1] > 0.05 * sky.y,
        "{centre:?} vs the unshadowed {sky}"
    );
}

/// The empty-space distance is the Chebyshev distance to the nearest occupied block,
/// brute force over every pair, saturated at 16.
#[test]
fn the_empty_reach_of_a_block_is_its_chebyshev_distance_to_gas() {
    let d = Dims::new(23, 5, 40);
    let on: Vec<bool> = (0..d.len()).map(|c| c % 97 == 3 || c == 4000).collect();
    let got = march::chebyshev_distance(&on, d);
    for (c, &g) in got.iter().enumerate() {
        let (i, j, k) = d.ijk(c);
        let want = (0..d.len())
            .filter(|&o| on[o])
            .map(|o| {
                let (a, b, e) = d.ijk(o);
                i.abs_diff(a).max(j.abs_diff(b)).max(k.abs_diff(e))
            })
            .min()
            .unwrap_or(16)
            .min(16);
        assert_eq!(g as usize, want, "cell {c}");
    }
    // nothing on: the cap everywhere
    assert!(
        march::chebyshev_distance(&[false; 8], Dims::new(2, 2, 2))
            .iter()
            .all(|&x| x == 16)
    );
}

#[test]
fn the_three_slab_ray_box_gives_the_loops_values() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(26);
    let (lo, hi) = (Vec3::new(-0.5, 0.0, 0.25), Vec3::new(1.0, 2.0, 0.75));
    let mut hits = 0;
    for case in 0..20_000 {
        let mut v = || {
            Vec3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            )
        };
        let mut ro = v();
        let mut rd = v().normalize();
        // axis-parallel rays, rays from a corner or a face plane, an eye inside
        match case % 6 {
            1 => rd[case / 6 % 3] = 0.0,
            2 => {
                rd[case / 6 % 3] = 0.0;
                rd[(case / 6 + 1) % 3] = 0.0;
            }
            3 => ro = lo,
            4 => ro.x = hi.x,
            5 => ro = (lo + hi) * 0.5,
            _ => {}
        }
        let (a, b) = (ray_box(ro, rd, lo, hi), ray_box_axes(ro, rd, lo, hi));
        // equal as numbers (a face plane through the eye may give −0 for +0)
        assert_eq!(a, b, "ray {ro} {rd}");
        hits += usize::from(a.is_some());
    }
    // both outcomes are exercised
    assert!((2000..18_000).contains(&hits), "{hits} hits");
}

/// A pixel's four rays marched side by side (`Scene::shade4`) give each ray the bits
/// it gets marched alone, and after it in any order (the knots are their index's
/// alone): dense smoke that stops rays (T_MIN) and thin smoke, a hard-edged blob whose
/// occupied blocks hold samples of no smoke, empty blocks skipped, pixels whose rays
/// partly miss the gas, the ground, the sky light and the octaves of multiple
/// scattering.
#[test]
fn four_rays_side_by_side_give_each_rays_own_values() {
    let n = 32;
    // a dense core in thin haze (over part of the box only), and a hard-edged blob
    let mut d = blob(n, Vec3::new(0.45, 0.5, 0.5), 0.15, 8.0, false);
    // cut off at 1 % of its peak: the blocks about its edge hold samples of no smoke
    d.iter_mut()
        .for_each(|x| *x = if *x < 0.08 { 0.0 } else { *x });
    let dims = Dims::new(n, n, n);
    for (c, (a, b)) in d
        .iter_mut()
        .zip(blob(n, Vec3::new(0.8, 0.3, 0.4), 0.06, 0.5, true))
        .enumerate()
    {
        let haze = dims.ijk(c).0 < n / 2;
        *a += b + if haze { 0.002 } else { 0.0 };
    }
    let v = vol(n, &d);
    let p = RenderParams {
        samples: 4,
        ambient: 0.4,
        octaves: 4,
        camera_position: Vec3::new(0.5, 0.6, 2.2),
        camera_target: Vec3::new(0.5, 0.45, 0.5),
        ..small(48, 32, true)
    };
    let mut scene = Scene::new(&v, &p);
    scene.passes = false;
    assert!(scene.packs(), "the scene is lean");
    let prep = scene.vol.as_ref().unwrap();
    let cam = Camera::new(&p);
    let mut knots = Knots::new();
    let (mut marched, mut stopped, mut mixed, mut empty_samples) = (0, 0, 0, 0);
    let bits = |s: &Shade| (s.beauty.to_array().map(f32::to_bits), s.alpha.to_bits());
    let h = p.step.max(0.05) * prep.dx * 2.0;
    for y in 0..p.height as usize {
        for x in 0..p.width as usize {
            let samples = PixelSamples::new(x, y);
            let rays = [0, 1, 2, 3].map(|k| {
                let (fx, fy, jitter) = samples.at(k);
                (cam.ray_at(fx, fy), jitter)
            });
            knots.next_pixel(cam.pos, rays[0].0);
            let four = scene.shade4(cam.pos, &rays, true, &mut knots);
            let spans = rays.map(|(rd, _)| scene.behind(cam.pos, rd, true).span);
            mixed +=
                usize::from(spans.iter().any(Option::is_some) && spans.iter().any(Option::is_none));
            // alone, last ray first, each in a fresh pixel's knots but for the first ray
            for k in [3, 2, 1, 0] {
                knots.next_pixel(cam.pos, rays[0].0);
                let (rd, jitter) = rays[k];
                let one = scene.shade(cam.pos, rd, jitter, 0.0, true, &mut knots);
                assert_eq!(bits(&four[k]), bits(&one), "pixel ({x}, {y}) ray {k}");
                let Some(span) = spans[k] else { continue };
                marched += usize::from(one.beauty != scene.behind(cam.pos, rd, true).far);
                let m =
                    scene.march::<true, false>(prep, cam.pos, rd, span, jitter, 0.0, &mut knots);
                stopped += usize::from(m.trans <= T_MIN);
                // samples the walk takes where there is no smoke (σ = 0: skipped)
                let (g0, gd) = ((cam.pos - prep.origin) / prep.dx - 0.5, rd / prep.dx);
                let mut walk = Walk::new(cam.pos, rd, span, jitter, h);
                while let Some((ts, _)) = walk.next(prep, 1.0) {
                    empty_samples += usize::from(prep.density.sample(g0 + gd * ts) <= 0.0);
                }
            }
        }
    }
    // not vacuous: every path of the side-by-side march is taken
    assert!(marched > 500, "{marched} rays marched");
    assert!(stopped > 20, "{stopped} rays stopped by the smoke");
    assert!(mixed > 5, "{mixed} pixels whose rays partly miss the gas");
    assert!(empty_samples > 100, "{empty_samples} samples without smoke");
}

/// The fill's and the point lights' shadows and phases are looked up at the knots a
/// coarse cell apart along each pixel's first ray, each point light's 1/d² at the sample
/// itself: the picture stays within a few per mille of looking all of them up at every
/// sample (`Scene::exact_lights`), with a point light inside the smoke, where its
/// direction and distance change fastest (within `NEAR_KNOTS` of it the march looks them
/// up at every sample too), and the lights make a large part of it.
#[test]
fn fill_and_point_lights_at_the_knots_match_every_sample() {
    let n = 32;
    let d = blob(n, Vec3::new(0.5, 0.45, 0.5), 0.14, 1.5, false);
    let v = vol(n, &d);
    let base = RenderParams {
        samples: 4,
        octaves: 4,
        camera_position: Vec3::new(0.5, 0.6, 2.2),
        camera_target: Vec3::new(0.5, 0.45, 0.5),
        ..small(48, 32, false)
    };
    let lit = RenderParams {
        fill_intensity: 1.5,
        fill_direction: Vec3::new(-1.0, 0.3, 0.4),
        point_intensity: 0.4,
        // inside the blob, off its centre
        point_position: Vec3::new(0.56, 0.5, 0.47),
        ..base.clone()
    };
    let image = |p: &RenderParams, exact: bool| -> Vec<Vec3> {
        let mut scene = Scene::new(&v, p);
        scene.exact_lights = exact;
        assert!(!scene.lean || !exact, "the lit scene is not lean");
        let cam = Camera::new(p);
        let mut knots = Knots::new();
        let (w, h) = (p.width as usize, p.height as usize);
        (0..w * h)
            .map(|i| pixel(&scene, &cam, p.samples, i % w, i / w, true, &mut knots).beauty)
            .collect()
    };
    let (knotted, exact, unlit) = (image(&lit, false), image(&lit, true), image(&base, false));
    let worst = knotted
        .iter()
        .zip(&exact)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0f32, f32::max);
    let mean = |a: &[Vec3], b: &[Vec3]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| f64::from((*x - *y).abs().max_element()))
            .sum::<f64>()
            / a.len() as f64
    };
    let zero = vec![Vec3::ZERO; exact.len()];
    let (err, lights, level) = (
        mean(&knotted, &exact),
        mean(&exact, &unlit),
        mean(&exact, &zero),
    );
    // measured: the lights 47 % of the mean pixel, the worst pixel 2.2 % of it, the
    // mean difference 0.09 %
    assert!(
        lights > 0.3 * level,
        "the lights matter: {lights} of {level}"
    );
    assert!(
        f64::from(worst) < 0.05 * level,
        "worst pixel {worst} of {level}"
    );
    assert!(err < 0.002 * level, "mean {err} of {level}");
}
