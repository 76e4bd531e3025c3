//! Parameter wedges: `--wedge NODE.PARAM=v1,v2,...` (repeatable) expands into the product
//! of the value lists; each combination runs into its own subfolder named after its
//! values. The expansion order is fixed (the first wedge varies slowest), so a wedge
//! index names the same combination on every machine of a farm.

use std::fmt;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Wedge {
    /// `node.param`
    pub target: String,
    pub values: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WedgeError(pub String);

impl fmt::Display for WedgeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for WedgeError {}

/// Splits at commas that are not inside parentheses or quotes, so vector values like
/// `(0, 1, 0)` stay whole.
fn split_top(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quoted) = (Vec::new(), String::new(), 0i32, false);
    for ch in s.chars() {
        match ch {
            '"' => quoted = !quoted,
            '(' | '[' if !quoted => depth += 1,
            ')' | ']' if !quoted => depth -= 1,
            ',' if !quoted && depth == 0 => {
                out.push(cur.trim().to_string());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    out.push(cur.trim().to_string());
    out
}

pub fn parse(spec: &str) -> Result<Wedge, WedgeError> {
    let bad = || {
        WedgeError(format!(
            "--wedge `{spec}`: write NODE.PARAM=v1,v2,... (e.g. grid.vorticity=0.02,0.05,0.1)"
        ))
    };
    let (target, values) = spec.split_once('=').ok_or_else(bad)?;
    if !target.contains('.') {
        return Err(bad());
    }
    let values = split_top(values);
    if values.iter().any(|v| v.is_empty()) {
        return Err(bad());
    }
    Ok(Wedge {
        target: target.trim().to_string(),
        values,
    })
}

/// One combination: its folder name and the `NODE.PARAM=VALUE` overrides it applies.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Combination {
    pub name: String,
    pub sets: Vec<String>,
}

fn clean(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect::<String>()
        .trim_matches('_')
        .to_string()
}

/// All combinations, in a fixed order (the first wedge varies slowest).
pub fn combinations(wedges: &[Wedge]) -> Vec<Combination> {
    let mut out = vec![Combination {
        name: String::new(),
        sets: Vec::new(),
    }];
    for w in wedges {
        let param = w.target.rsplit('.').next().unwrap_or(&w.target);
        let mut next = Vec::new();
        for c in &out {
            for v in &w.values {
                let part = format!("{}-{}", clean(param), clean(v));
                let name = if c.name.is_empty() {
                    part
                } else {
                    format!("{}__{part}", c.name)
                };
                let mut sets = c.sets.clone();
                sets.push(format!("{}={v}", w.target));
                next.push(Combination { name, sets });
            }
        }
        out = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_in_fixed_order_with_readable_names() {
        let w = [
            parse("grid.vorticity=0.02,0.05").unwrap(),
            parse("emitter.direction=(0, 1, 0),(1,0,0)").unwrap(),
            parse("drag.kd=3").unwrap(),
        ];
        assert_eq!(w[1].values, ["(0, 1, 0)", "(1,0,0)"]);
        let c = combinations(&w);
        assert_eq!(c.len(), 4);
        assert_eq!(c[0].name, "vorticity-0.02__direction-0__1__0__kd-3");
        assert_eq!(
            c[1].sets,
            [
                "grid.vorticity=0.02",
                "emitter.direction=(1,0,0)",
                "drag.kd=3"
            ]
        );
        assert_eq!(c[3].sets[0], "grid.vorticity=0.05");
        let names: std::collections::HashSet<_> = c.iter().map(|c| c.name.clone()).collect();
        assert_eq!(names.len(), 4, "distinct folders");
        assert!(parse("grid.vorticity").is_err());
        assert!(parse("vorticity=1,2").is_err());
        assert!(parse("grid.vorticity=1,,2").is_err());
        assert_eq!(combinations(&[]).len(), 1);
    }
}
