//! Parameter values: from RON values and `--set` text, checked against their
//! specifications.

use super::document::Graph;
use super::keys::{Curve, is_curve};
use super::spec::{ParamKind, ParamSpec, ParamValue};

pub(super) fn number(v: &ron::Value) -> Option<f64> {
    match v {
        ron::Value::Number(n) => Some(n.into_f64()),
        _ => None,
    }
}

pub(super) fn integer(v: &ron::Value) -> Option<i64> {
    let x = number(v)?;
    (x.fract() == 0.0 && x.abs() < 9.0e18).then_some(x as i64)
}

pub(super) fn triple(v: &ron::Value) -> Option<[&ron::Value; 3]> {
    match v {
        ron::Value::Seq(s) if s.len() == 3 => Some([&s[0], &s[1], &s[2]]),
        _ => None,
    }
}

/// Converts a RON value to the parameter's type (no range check).
pub fn convert_value(spec: &ParamSpec, v: &ron::Value) -> Result<ParamValue, String> {
    let want = |what: &str| format!("expected {what}");
    Ok(match &spec.kind {
        ParamKind::Float { .. } => ParamValue::Float(number(v).ok_or_else(|| want("a number"))?),
        ParamKind::Int { .. } => ParamValue::Int(integer(v).ok_or_else(|| want("an integer"))?),
        ParamKind::Bool => match v {
            ron::Value::Bool(b) => ParamValue::Bool(*b),
            _ => return Err(want("true or false")),
        },
        ParamKind::Vec3 { .. } => {
            let t = triple(v).ok_or_else(|| want("a vector (x, y, z)"))?;
            let mut o = [0.0; 3];
            for (a, x) in t.iter().enumerate() {
                o[a] = number(x).ok_or_else(|| want("a vector of numbers (x, y, z)"))?;
            }
            ParamValue::Vec3(o)
        }
        ParamKind::Int3 { .. } => {
            let t = triple(v).ok_or_else(|| want("three integers (x, y, z)"))?;
            let mut o = [0; 3];
            for (a, x) in t.iter().enumerate() {
                o[a] = integer(x).ok_or_else(|| want("three integers (x, y, z)"))?;
            }
            ParamValue::Int3(o)
        }
        ParamKind::Choice(_) | ParamKind::Text => match v {
            ron::Value::String(s) => ParamValue::Text(s.clone()),
            _ => return Err(want("a quoted string")),
        },
    })
}

/// Checks type, finiteness and range; returns the value normalised to the spec's type.
pub fn check_value(spec: &ParamSpec, v: ParamValue) -> Result<ParamValue, String> {
    let range_f = |x: f64, min: f64, max: f64| -> Result<(), String> {
        if !x.is_finite() {
            return Err(format!("value {x} is not finite"));
        }
        if x < min || x > max {
            return Err(format!("value {x} is out of range [{min}, {max}]"));
        }
        Ok(())
    };
    let range_i = |x: i64, min: i64, max: i64| -> Result<(), String> {
        if x < min || x > max {
            return Err(format!("value {x} is out of range [{min}, {max}]"));
        }
        Ok(())
    };
    let v = match (&spec.kind, v) {
        (ParamKind::Float { .. }, ParamValue::Int(x)) => ParamValue::Float(x as f64),
        (_, v) => v,
    };
    match (&spec.kind, &v) {
        (ParamKind::Float { min, max }, ParamValue::Float(x)) => range_f(*x, *min, *max)?,
        (ParamKind::Int { min, max }, ParamValue::Int(x)) => range_i(*x, *min, *max)?,
        (ParamKind::Bool, ParamValue::Bool(_)) => {}
        (ParamKind::Vec3 { min, max }, ParamValue::Vec3(x)) => {
            x.iter().try_for_each(|c| range_f(*c, *min, *max))?
        }
        (ParamKind::Int3 { min, max }, ParamValue::Int3(x)) => {
            x.iter().try_for_each(|c| range_i(*c, *min, *max))?
        }
        (ParamKind::Choice(opts), ParamValue::Text(s)) => {
            if !opts.contains(&s.as_str()) {
                return Err(format!(
                    "\"{s}\" is not one of {}",
                    opts.iter()
                        .map(|o| format!("\"{o}\""))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        }
        (ParamKind::Text, ParamValue::Text(_)) => {}
        (_, other) => return Err(format!("wrong type of value {}", other.display())),
    }
    Ok(v)
}

/// Parses `text` (RON syntax, e.g. `0.5`, `(0, 1, 0)`, `"open"`) for parameter `spec`.
/// Applies one `--set NODE.PARAM=VALUE` override (VALUE in RON syntax, checked against
/// the parameter's type and range) to `g`; the error says what is wrong and what there is.
pub fn apply_override(g: &mut Graph, s: &str) -> Result<(), String> {
    let usage = || format!("--set `{s}`: write NODE.PARAM=VALUE");
    let (lhs, value) = s.split_once('=').ok_or_else(usage)?;
    let (node, param) = lhs.split_once('.').ok_or_else(usage)?;
    let ids: Vec<String> = g.nodes.iter().map(|n| n.id.clone()).collect();
    let n = g
        .node_mut(node)
        .ok_or_else(|| format!("--set `{s}`: no node `{node}` (nodes: {})", ids.join(", ")))?;
    let spec = n.spec().param(param).ok_or_else(|| {
        let names: Vec<&str> = n.spec().params.iter().map(|p| p.name).collect();
        format!(
            "--set `{s}`: node `{node}` ({}) has no parameter `{param}` (parameters: {})",
            n.kind,
            names.join(", ")
        )
    })?;
    if let Ok(raw) = ron::from_str::<ron::Value>(value)
        && is_curve(&raw)
    {
        let curve = Curve::parse(spec, &raw, |v| {
            convert_value(spec, v).and_then(|v| check_value(spec, v))
        })
        .map_err(|e| format!("--set `{s}`: {e}"))?;
        return n
            .set_curve(param, Some(curve))
            .map_err(|e| format!("--set `{s}`: {e}"));
    }
    let v = parse_value(spec, value).map_err(|e| format!("--set `{s}`: {e}"))?;
    n.set(param, v).map_err(|e| format!("--set `{s}`: {e}"))?;
    // a constant replaces the parameter's keys
    n.set_curve(param, None)
        .map_err(|e| format!("--set `{s}`: {e}"))
}

pub fn parse_value(spec: &ParamSpec, text: &str) -> Result<ParamValue, String> {
    // a bare word is accepted for text and choices on the command line (`name=beauty`)
    if matches!(spec.kind, ParamKind::Text | ParamKind::Choice(_))
        && !text.trim_start().starts_with('"')
    {
        return check_value(spec, ParamValue::Text(text.to_string()));
    }
    let v: ron::Value = ron::from_str(text).map_err(|e| format!("cannot read `{text}`: {e}"))?;
    check_value(spec, convert_value(spec, &v)?)
}
