//! Older graph file formats: what each version added, and the migration that gives an
//! older file's nodes the values that keep its meaning.

use super::file::FileGraph;
use super::spec::{ParamValue, find_spec};
use super::values::integer;

/// The newest file format this program reads and writes.
pub const FORMAT_VERSION: u32 = 7;

/// Parameters version 3 added (fire, EXR and sparse VDB): a file of an older version
/// gets each one's default, which is what the older program did (no fuel, no flame
/// light). The one default that changed for older files' meaning is none: every added
/// default reproduces version 2's behaviour, except the VDB storage options, whose old
/// behaviour (every voxel, raw) they keep too (clip 0, no compression).
pub(super) const ADDED_IN_3: &[(&str, &str)] = &[
    ("emitter", "fuel"),
    ("grid_source", "fuel_rate"),
    ("render", "flame_intensity"),
    ("render", "flame_exposure"),
    ("image_output", "format"),
    ("image_output", "backdrop"),
    ("image_output", "passes"),
    ("volume_output", "clip_mode"),
    ("volume_output", "up_axis"),
    ("volume_output", "fire"),
];

/// Parameters version 4 added (sparse grids): their defaults keep the dense grid that
/// older files had.
pub(super) const ADDED_IN_4: &[(&str, &str)] = &[
    ("grid", "sparse"),
    ("grid", "sparse_tolerance"),
    ("grid", "sparse_padding"),
];

/// Parameters version 5 added (soot, anti-aliasing): their defaults make none and one ray
/// a pixel, as older files had. It
/// also added the combustion's `max_temperature`, the converter's `speed` and the
/// render's `octaves`, which `migrate` sets apart: their defaults cap the heat where
/// older files had none, hold the threshold against the speed through the gas where
/// older files took the speed over the ground, and scatter light several times where
/// older files scattered it once (and `flame_light`: their flame lit nothing). The fill and point lights are off by default.
pub(super) const ADDED_IN_5: &[(&str, &str)] = &[
    ("combustion", "soot"),
    ("render", "soot_color"),
    ("render", "samples"),
    ("render", "fill_direction"),
    ("render", "fill_intensity"),
    ("render", "fill_color"),
    ("render", "point_position"),
    ("render", "point_intensity"),
    ("render", "point_color"),
];

/// Parameters version 6 added (light in Cycles' units, opt-in): the default keeps
/// gasfx's own units, which older files had.
pub(super) const ADDED_IN_6: &[(&str, &str)] = &[("render", "light_units")];

/// Parameters version 7 added (the sparse window's far field): `migrate` sets it off
/// for older files' sparse grids, whose windows opened onto still air.
pub(super) const ADDED_IN_7: &[(&str, &str)] = &[("grid", "sparse_far_field")];

/// A parameter value as it stands in a file.
pub(super) fn to_ron(v: &ParamValue) -> ron::Value {
    let num = |x: f64| ron::Value::Number(x.into());
    match v {
        ParamValue::Float(x) => num(*x),
        ParamValue::Int(x) => ron::Value::Number((*x).into()),
        ParamValue::Bool(b) => ron::Value::Bool(*b),
        ParamValue::Vec3(a) => ron::Value::Seq(a.iter().map(|x| num(*x)).collect()),
        ParamValue::Int3(a) => {
            ron::Value::Seq(a.iter().map(|x| ron::Value::Number((*x).into())).collect())
        }
        ParamValue::Text(t) => ron::Value::String(t.clone()),
    }
}

/// Brings a file of an older format version up to this one, in place. Version 2 added
/// the emitter's `ambient` (the rest density of its particles' pressure): a version-1
/// emitter that only bursts (compressed gas, like the Arch's) gets 0, the pressure that
/// version 1 always had; a continuous one (a nozzle) gets 1, the gas leaving at the
/// surrounding pressure, which is what its emission meant.
pub(super) fn migrate(fg: &mut FileGraph) {
    if fg.version < 2 {
        for n in fg.nodes.iter_mut().filter(|n| n.kind == "emitter") {
            let int = |k: &str| n.params.get(k).and_then(integer);
            let burst_only = int("rate") == Some(0) && int("burst").is_some_and(|b| b > 0);
            n.params
                .entry("ambient".to_string())
                .or_insert(ron::Value::Number(
                    if burst_only { 0.0 } else { 1.0 }.into(),
                ));
        }
    }
    for n in fg.nodes.iter_mut() {
        let Some(spec) = find_spec(&n.kind) else {
            continue; // the loader reports the unknown kind
        };
        let added = [
            (3, ADDED_IN_3),
            (4, ADDED_IN_4),
            (5, ADDED_IN_5),
            (6, ADDED_IN_6),
            (7, ADDED_IN_7),
        ]
        .into_iter()
        .filter(|(v, _)| fg.version < *v)
        .flat_map(|(_, list)| list.iter());
        for (_, name) in added.filter(|(k, _)| *k == n.kind) {
            if let Some(p) = spec.params.iter().find(|p| p.name == *name) {
                n.params
                    .entry(name.to_string())
                    .or_insert_with(|| to_ron(&p.default));
            }
        }
    }
    if fg.version < 7 {
        // older files' sparse windows opened onto still air (a dense grid has no window:
        // it takes the default, which changes nothing for it)
        for n in fg.nodes.iter_mut().filter(|n| n.kind == "grid") {
            if n.params.get("sparse") == Some(&ron::Value::Bool(true)) {
                n.params
                    .insert("sparse_far_field".into(), ron::Value::Bool(false));
            }
        }
    }
    if fg.version < 5 {
        // what older files meant where version 5's defaults differ: burning heated
        // without bound (the top of the range, 1e5 K, keeps it), light scattered once,
        // the flame lit nothing around it, and the converter held its threshold against
        // the speed over the ground
        let num = |x: f64| ron::Value::Number(x.into());
        let kept = [
            ("combustion", "max_temperature", num(1e5)),
            ("render", "octaves", ron::Value::Number(1i64.into())),
            ("render", "flame_light", num(0.0)),
            ("converter", "speed", ron::Value::String("absolute".into())),
        ];
        for n in fg.nodes.iter_mut() {
            for (_, name, value) in kept.iter().filter(|(k, ..)| *k == n.kind) {
                n.params
                    .entry(name.to_string())
                    .or_insert_with(|| value.clone());
            }
        }
    }
    if fg.version < 3 {
        for n in fg.nodes.iter_mut() {
            if n.kind == "volume_output" {
                // version 2 wrote every non-zero voxel, raw
                n.params
                    .entry("clip".into())
                    .or_insert(ron::Value::Number(0.0.into()));
                n.params
                    .entry("compression".into())
                    .or_insert(ron::Value::String("none".into()));
            }
        }
    }
    fg.version = FORMAT_VERSION;
}
