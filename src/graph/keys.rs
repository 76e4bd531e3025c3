//! Keyframed parameters: a float, integer or vector parameter may be a curve over the
//! animation frames instead of a constant. In a graph file:
//!
//! ```text
//! "rate": {"keys": [(1, 40), (10, 80, "constant"), (30, 20)]},
//! ```
//!
//! each key `(frame, value)` or `(frame, value, interpolation)`, the interpolation
//! ("linear" by default, "constant", "smooth": a cubic Hermite with Catmull-Rom tangents)
//! shaping the segment that starts at the key. Before the first key the curve holds its
//! first value, after the last its last. Frames strictly increase; values are checked
//! against the parameter's type and range like constants.

use super::spec::{ParamKind, ParamSpec, ParamValue};

pub use crate::sim::motion::Interp;

#[derive(Debug, Clone, PartialEq)]
pub struct Key {
    pub frame: f64,
    pub value: ParamValue,
    /// The segment from this key to the next.
    pub interp: Interp,
}

/// A keyed parameter (at least one key).
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub keys: Vec<Key>,
}

/// Whether a parameter of this kind can be keyed (it must be live or a motion track too).
pub fn keyable(spec: &ParamSpec) -> bool {
    matches!(
        spec.kind,
        ParamKind::Float { .. } | ParamKind::Int { .. } | ParamKind::Vec3 { .. }
    )
}

/// Whether a RON value is a keyed-parameter map (`{"keys": [...]}`).
pub fn is_curve(v: &ron::Value) -> bool {
    matches!(v, ron::Value::Map(m) if m.iter().any(|(k, _)| matches!(k, ron::Value::String(s) if s == "keys")))
}

/// A keyable value's numbers (one for a float or integer, three for a vector).
pub fn components(v: &ParamValue) -> Vec<f64> {
    match v {
        ParamValue::Float(x) => vec![*x],
        ParamValue::Int(x) => vec![*x as f64],
        ParamValue::Vec3(a) => a.to_vec(),
        _ => Vec::new(),
    }
}

impl Curve {
    /// Reads `{"keys": [...]}` for a parameter; `convert` turns one RON value into a
    /// checked value of the parameter (the loader's own conversion and range check).
    pub fn parse(
        spec: &ParamSpec,
        v: &ron::Value,
        convert: impl Fn(&ron::Value) -> Result<ParamValue, String>,
    ) -> Result<Self, String> {
        if !keyable(spec) {
            return Err(format!(
                "`{}` cannot be keyed: only float, integer and vector parameters can",
                spec.name
            ));
        }
        if !spec.live && !spec.track {
            return Err(format!(
                "`{}` cannot be keyed: changing it resets the simulation (only live parameters can be animated)",
                spec.name
            ));
        }
        let ron::Value::Map(m) = v else {
            return Err("expected {\"keys\": [(frame, value), ...]}".into());
        };
        let mut keys_v = None;
        for (k, val) in m.iter() {
            match k {
                ron::Value::String(s) if s == "keys" => keys_v = Some(val),
                other => {
                    return Err(format!(
                        "unknown entry {other:?} in a keyed parameter (it takes \"keys\")"
                    ));
                }
            }
        }
        let Some(ron::Value::Seq(list)) = keys_v else {
            return Err(
                "\"keys\" must be a list of (frame, value) or (frame, value, interpolation)".into(),
            );
        };
        if list.is_empty() {
            return Err("a keyed parameter needs at least one key".into());
        }
        let mut keys: Vec<Key> = Vec::new();
        for (i, item) in list.iter().enumerate() {
            let ron::Value::Seq(t) = item else {
                return Err(format!(
                    "key {}: expected (frame, value[, interpolation])",
                    i + 1
                ));
            };
            if !(2..=3).contains(&t.len()) {
                return Err(format!(
                    "key {}: expected (frame, value[, interpolation])",
                    i + 1
                ));
            }
            let frame = match &t[0] {
                ron::Value::Number(n) => n.into_f64(),
                _ => return Err(format!("key {}: the frame must be a number", i + 1)),
            };
            if !frame.is_finite() {
                return Err(format!("key {}: frame {frame} is not finite", i + 1));
            }
            let value =
                convert(&t[1]).map_err(|e| format!("key {} (frame {frame}): {e}", i + 1))?;
            let interp = match t.get(2) {
                None => Interp::Linear,
                Some(ron::Value::String(s)) => Interp::parse(s).ok_or_else(|| {
                    format!(
                        "key {}: interpolation `{s}`: use \"constant\", \"linear\" or \"smooth\"",
                        i + 1
                    )
                })?,
                Some(_) => {
                    return Err(format!(
                        "key {}: the interpolation must be a quoted name",
                        i + 1
                    ));
                }
            };
            if let Some(prev) = keys.last() {
                if frame == prev.frame {
                    return Err(format!("key {}: frame {frame} is keyed twice", i + 1));
                }
                if frame < prev.frame {
                    return Err(format!(
                        "key {}: frame {frame} comes after frame {}; keys must be in frame order",
                        i + 1,
                        prev.frame
                    ));
                }
            }
            keys.push(Key {
                frame,
                value,
                interp,
            });
        }
        Ok(Self { keys })
    }

    /// The value at `frame` (`spec` says the type and range; smooth overshoot is clamped).
    pub fn at(&self, spec: &ParamSpec, frame: f64) -> ParamValue {
        let k = &self.keys;
        let first = &k[0];
        if frame <= first.frame || k.len() == 1 {
            return first.value.clone();
        }
        let last = k.last().expect("at least one key");
        if frame >= last.frame {
            return last.value.clone();
        }
        let three = |v: &ParamValue| {
            let c = components(v);
            [
                c.first().copied().unwrap_or(0.0),
                c.get(1).copied().unwrap_or(0.0),
                c.get(2).copied().unwrap_or(0.0),
            ]
        };
        let out = crate::sim::motion::interpolate(
            k.len(),
            |i| (k[i].frame, three(&k[i].value), k[i].interp),
            frame,
        );
        let clamp = |x: f64| match &spec.kind {
            ParamKind::Float { min, max } | ParamKind::Vec3 { min, max } => x.clamp(*min, *max),
            ParamKind::Int { min, max } => x.round().clamp(*min as f64, *max as f64),
            _ => x,
        };
        // every key has the parameter's type
        match &first.value {
            ParamValue::Float(_) => ParamValue::Float(clamp(out[0])),
            ParamValue::Int(_) => ParamValue::Int(clamp(out[0]) as i64),
            ParamValue::Vec3(_) => ParamValue::Vec3([clamp(out[0]), clamp(out[1]), clamp(out[2])]),
            other => other.clone(),
        }
    }

    /// The curve of a vector parameter as a track the solver evaluates in time (None for a
    /// curve of another type).
    pub fn track(&self) -> Option<crate::sim::motion::Track> {
        let keys = self
            .keys
            .iter()
            .map(|k| match k.value {
                ParamValue::Vec3(a) => Some(crate::sim::motion::TrackKey {
                    frame: k.frame,
                    value: glam::Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32),
                    interp: k.interp,
                }),
                _ => None,
            })
            .collect::<Option<Vec<_>>>()?;
        Some(crate::sim::motion::Track { keys })
    }

    /// The curve as a RON value, as the file holds it.
    pub fn to_ron(&self, value: impl Fn(&ParamValue) -> ron::Value) -> ron::Value {
        let keys = self
            .keys
            .iter()
            .map(|k| {
                let mut t = vec![ron::Value::Number(k.frame.into()), value(&k.value)];
                if k.interp != Interp::Linear {
                    t.push(ron::Value::String(k.interp.name().into()));
                }
                ron::Value::Seq(t)
            })
            .collect();
        let mut m = ron::Map::new();
        m.insert(ron::Value::String("keys".into()), ron::Value::Seq(keys));
        ron::Value::Map(m)
    }
}
