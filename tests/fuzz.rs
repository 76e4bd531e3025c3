//! Hostile input, generated: mutated graph files, `--set` overrides, `--wedge` lists and
//! corrupted checkpoints (their checksum made right again, so the parser behind it is
//! reached) must each be accepted or refused with an error — never a panic, never a hang.
//!
//! `cargo test` runs a short pass (2000 cases per target); the documented long run, a
//! million inputs per target:
//!
//!     PROPTEST_CASES=1000000 cargo test --release --test fuzz -- --nocapture
//!
//! Each target also reports the slowest input it saw (a hang would show there first).

mod common;

use gasfx::graph::{self, Graph};
use gasfx::sim::Simulation;
use proptest::prelude::*;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Every shipped graph and every broken one: the seeds the mutations start from.
fn seeds() -> &'static Vec<String> {
    static SEEDS: OnceLock<Vec<String>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let mut v = Vec::new();
        for dir in ["graphs", "tests/broken", "tests/v1"] {
            let mut files: Vec<_> = std::fs::read_dir(common::repo_path(dir))
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|e| e == "ron"))
                .collect();
            files.sort();
            for f in files {
                v.push(std::fs::read_to_string(f).unwrap());
            }
        }
        v
    })
}

/// Bytes RON is made of, so that insertions build plausible syntax too.
const ALPHABET: &[u8] = b"()[]{}:,\\\"-+.0123456789eE_abcdefghijklmnopqrstuvwxyz \\n/*#inf NaN";

#[derive(Debug, Clone)]
enum Edit {
    Replace(usize, u8),
    Insert(usize, u8),
    Delete(usize, usize),
    Duplicate(usize, usize),
    /// Splice in a piece of another seed.
    Splice(usize, usize, usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let b = prop::sample::select(ALPHABET);
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, c)| Edit::Replace(i, c)),
        (any::<usize>(), b).prop_map(|(i, c)| Edit::Insert(i, c)),
        (any::<usize>(), 0usize..64).prop_map(|(i, n)| Edit::Delete(i, n)),
        (any::<usize>(), 0usize..64).prop_map(|(i, n)| Edit::Duplicate(i, n)),
        (any::<usize>(), any::<usize>(), any::<usize>(), 0usize..200)
            .prop_map(|(s, i, j, n)| Edit::Splice(s, i, j, n)),
    ]
}

fn mutate(mut b: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    let seeds = seeds();
    for e in edits {
        let len = b.len().max(1);
        match *e {
            Edit::Replace(i, c) => {
                if !b.is_empty() {
                    b[i % len] = c;
                }
            }
            Edit::Insert(i, c) => b.insert(i % (b.len() + 1), c),
            Edit::Delete(i, n) => {
                let i = i % len;
                let j = (i + n).min(b.len());
                b.drain(i.min(b.len())..j);
            }
            Edit::Duplicate(i, n) => {
                let i = i % len;
                let j = (i + n).min(b.len());
                let piece: Vec<u8> = b[i.min(b.len())..j].to_vec();
                let at = j.min(b.len());
                b.splice(at..at, piece);
            }
            Edit::Splice(s, i, j, n) => {
                let other = seeds[s % seeds.len()].as_bytes();
                let from = j % other.len().max(1);
                let piece = &other[from..(from + n).min(other.len())];
                let at = i % (b.len() + 1);
                b.splice(at..at, piece.iter().copied());
            }
        }
    }
    b
}

/// The slowest case of a target, in microseconds, and the cases run; every 2^17 cases
/// both are printed (seen with --nocapture).
struct Slowest(&'static str, AtomicU64, AtomicU64);

impl Slowest {
    const fn new(name: &'static str) -> Self {
        Self(name, AtomicU64::new(0), AtomicU64::new(0))
    }
    fn time<T>(&self, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let r = f();
        let us = t.elapsed().as_micros() as u64;
        let slowest = self.1.fetch_max(us, Ordering::Relaxed).max(us);
        let n = self.2.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_multiple_of(1 << 17) {
            eprintln!("{}: {n} inputs, slowest {slowest} µs", self.0);
        }
        r
    }
}

/// 2000 cases per target in `cargo test`; PROPTEST_CASES sets another count.
fn config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(2000),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// A loaded graph compiles (or is refused) and saves to text that loads back equal.
fn exercise(g: &Graph) {
    let _ = gasfx::compile::compile(g, "fuzz", 0.05);
    let text = g.to_ron();
    let back = graph::load_str(&text, "fuzz-saved").expect("a loaded graph's own text loads");
    assert_eq!(&back, g, "save/load round trip");
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn graph_files_load_or_are_refused(seed in any::<usize>(), edits in prop::collection::vec(edit(), 1..8)) {
        static SLOW: Slowest = Slowest::new("graph loader");
        let slow = &SLOW;
        let src = &seeds()[seed % seeds().len()];
        let bytes = mutate(src.clone().into_bytes(), &edits);
        let text = String::from_utf8_lossy(&bytes);
        slow.time(|| {
            if let Ok(g) = graph::load_str(&text, "fuzz.ron") {
                exercise(&g);
            }
            let _ = graph::load_draft_str(&text, "fuzz.ron");
        });
    }

    #[test]
    fn set_overrides_apply_or_are_refused(
        node in prop::sample::select(vec!["emitter", "sph", "grid", "render", "output", "converter", "nope", ""]),
        param in prop::sample::select(vec!["rate", "speed", "resolution", "dx", "shape", "name", "format", "direction", "boundary_y_min", "x", ""]),
        value in prop::sample::select(vec!["1", "-1", "1e40", "inf", "NaN", "(1, 2, 3)", "(1, 2)", "\"disc\"", "\"exr\"", "true", "[", "", "0x10", "9223372036854775808"]),
        edits in prop::collection::vec(edit(), 0..4),
    ) {
        static SLOW: Slowest = Slowest::new("--set parser");
        static JET: OnceLock<Graph> = OnceLock::new();
        let slow = &SLOW;
        let jet = JET.get_or_init(|| graph::load_file(&common::graph_path("jet")).unwrap());
        let s = String::from_utf8_lossy(&mutate(format!("{node}.{param}={value}").into_bytes(), &edits)).to_string();
        let mut g = jet.clone();
        slow.time(|| {
            if graph::apply_override(&mut g, &s).is_ok() {
                // what --set accepted is a valid graph again
                g.validate("fuzz", "").expect("an accepted override keeps the graph valid");
            } else {
                assert_eq!(&g, jet, "a refused override changes nothing");
            }
        });
    }

    #[test]
    fn wedge_lists_parse_or_are_refused(
        text in "[a-z_.=,0-9 e+-]{0,40}",
        edits in prop::collection::vec(edit(), 0..4),
    ) {
        static SLOW: Slowest = Slowest::new("--wedge parser");
        let slow = &SLOW;
        let s = String::from_utf8_lossy(&mutate(format!("grid.vorticity={text}").into_bytes(), &edits)).to_string();
        slow.time(|| {
            if let Ok(w) = gasfx::wedge::parse(&s) {
                assert!(!gasfx::wedge::combinations(&[w]).is_empty());
            }
        });
    }

    #[test]
    fn corrupted_checkpoints_restore_or_are_refused(
        edits in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        cut in prop::option::of(any::<usize>()),
        header_edits in prop::collection::vec(edit(), 0..3),
    ) {
        static SLOW: Slowest = Slowest::new("checkpoint reader");
        static GOOD: OnceLock<(Vec<u8>, Simulation)> = OnceLock::new();
        let slow = &SLOW;
        let (good, sim) = GOOD.get_or_init(|| {
            let g = graph::load_file(&common::graph_path("arch")).unwrap();
            let s = gasfx::compile::compile(&g, "arch", 0.1).unwrap();
            let mut sim = Simulation::new(s.setup);
            sim.step_frame().unwrap();
            let dir = tempfile::tempdir().unwrap();
            let p = gasfx::checkpoint::write(dir.path(), &sim).unwrap();
            (std::fs::read(p).unwrap(), sim)
        });
        let mut b = good.clone();
        // edits in the header (JSON) or anywhere in the payload
        let hlen = u32::from_le_bytes(b[8..12].try_into().unwrap()) as usize;
        let header = mutate(b[12..12 + hlen].to_vec(), &header_edits);
        b.splice(12..12 + hlen, header.iter().copied());
        let new_len = header.len() as u32;
        b[8..12].copy_from_slice(&new_len.to_le_bytes());
        let body_end = b.len() - 8;
        for (i, v) in &edits {
            b[i % body_end] = *v;
        }
        if let Some(c) = cut {
            b.truncate(12 + c % (body_end - 12));
        } else {
            // the checksum made right, so the parser behind it is reached
            let end = b.len() - 8;
            let sum = xxhash_rust::xxh3::xxh3_64(&b[..end]);
            b[end..].copy_from_slice(&sum.to_le_bytes());
        }
        let mut s = sim.clone();
        slow.time(|| {
            let _ = gasfx::checkpoint::restore_bytes(&b, std::path::Path::new("fuzz.gfxc"), &mut s);
        });
    }
}
