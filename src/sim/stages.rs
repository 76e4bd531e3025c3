//! Named stage timers: the seconds each stage of a step took, accumulated in first-seen
//! order (the grid step and the frame step both report through it).

use std::time::Instant;

/// Seconds per named stage, in the order the stages first ran.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stages(Vec<(&'static str, f64)>);

impl Stages {
    /// Adds `seconds` to stage `name` (a new stage goes last).
    pub fn push(&mut self, name: &'static str, seconds: f64) {
        match self.0.iter_mut().find(|(n, _)| *n == name) {
            Some(e) => e.1 += seconds,
            None => self.0.push((name, seconds)),
        }
    }
    /// Adds the time since `t` to `name` and returns it.
    pub fn add(&mut self, name: &'static str, t: Instant) -> f64 {
        let s = t.elapsed().as_secs_f64();
        self.push(name, s);
        s
    }
    /// Adds every stage of `other`.
    pub fn merge(&mut self, other: &Stages) {
        for &(name, s) in &other.0 {
            self.push(name, s);
        }
    }
    pub fn as_slice(&self) -> &[(&'static str, f64)] {
        &self.0
    }
    /// The stages with owned names (the frame report's form).
    pub fn to_named(&self) -> Vec<(String, f64)> {
        self.0.iter().map(|&(n, s)| (n.to_string(), s)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_stages_accumulate_in_first_seen_order() {
        let mut s = Stages::default();
        s.push("emit", 1.0);
        s.push("forces", 2.0);
        s.push("emit", 0.5);
        let mut t = Stages::default();
        t.push("projection", 4.0);
        t.push("forces", 1.0);
        s.merge(&t);
        assert_eq!(
            s.as_slice(),
            &[("emit", 1.5), ("forces", 3.0), ("projection", 4.0)]
        );
    }
}
