//! The memory policy, dense and sparse in one place: what a grid is expected to hold and
//! the limit it must fit (a job's `--max-memory`, else what the machine has available).
//! A dense grid is checked up front from bytes a cell measured at peak; a sparse window is
//! checked as it grows, from the bytes a cell of the running grid holds
//! (`Simulation::grid_bytes`).

use super::setup::SimulationSetup;

/// Bytes a running dense simulation holds per grid cell (fields, the pressure
/// hierarchy, scratch), rounded up from peak RSS (BENCHMARKS.md, session 22): 57 for the
/// Jet (120 MB for 2.10 M cells over 40 frames; 49 grid bytes).
pub const BYTES_PER_CELL: f64 = 70.0;
/// With combustion's fuel, flame, soot and their temporaries: 101 measured (the
/// explosion, 20 frames: 119 MB for 1.18 M cells; 90 grid bytes).
pub const BYTES_PER_CELL_FIRE: f64 = 115.0;

/// A grid that does not fit: what it needs, the limit and where the limit comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shortfall {
    pub need: u64,
    pub limit: u64,
    pub limit_from: &'static str,
}

/// Memory the system has available for a new allocation (Linux `MemAvailable`, bytes);
/// None where it cannot be read.
pub fn available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The limit: `max` if given, else what is available plus `held` (memory the grid holds
/// now and gives back when it is replaced), each with the words that name it; None where
/// neither is known.
fn limit(
    max: Option<u64>,
    held: u64,
    [max_from, available_from]: [&'static str; 2],
) -> Option<(u64, &'static str)> {
    match max {
        Some(m) => Some((m, max_from)),
        None => available().map(|a| (a + held, available_from)),
    }
}

/// Whether a dense simulation of `setup` fits (a sparse one is checked as its window
/// grows, [`window`]): None if it does or the limit is unknown.
pub fn dense(setup: &SimulationSetup, max: Option<u64>) -> Option<Shortfall> {
    if setup.grid.sparse.is_some() {
        return None;
    }
    let per_cell = if setup.grid.combustion.is_some() {
        BYTES_PER_CELL_FIRE
    } else {
        BYTES_PER_CELL
    };
    let need = (setup.grid.dims.len() as f64 * per_cell) as u64;
    let words = ["--max-memory allows", "this machine has available"];
    let (limit, limit_from) = limit(max, 0, words)?;
    (need > limit).then_some(Shortfall {
        need,
        limit,
        limit_from,
    })
}

/// Whether a sparse window of `to_cells` cells fits, from the `held` bytes of the
/// `held_cells` cells of the window now, of which `fixed` do not grow with the window (a
/// sparse window's far field, the same coarse grid over the box whatever the window's
/// size): None if it does or the limit is unknown.
pub fn window(
    held: u64,
    fixed: u64,
    held_cells: usize,
    to_cells: usize,
    max: Option<u64>,
) -> Option<Shortfall> {
    let fixed = fixed.min(held);
    let per_cell = (held - fixed) as f64 / held_cells.max(1) as f64;
    let need = (per_cell * to_cells as f64) as u64 + fixed;
    let words = [
        "the job's --max-memory",
        "what this machine has available plus what the grid holds now",
    ];
    let (limit, limit_from) = limit(max, held, words)?;
    (need > limit).then_some(Shortfall {
        need,
        limit,
        limit_from,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_is_refused_past_the_limit_from_the_bytes_a_cell_holds_now() {
        // 100 bytes a cell now: 1000 cells need 100 000 bytes
        assert_eq!(window(10_000, 0, 100, 1000, Some(100_000)), None);
        let s = window(10_000, 0, 100, 1001, Some(100_000)).unwrap();
        assert_eq!((s.need, s.limit), (100_100, 100_000));
        assert_eq!(s.limit_from, "the job's --max-memory");
    }

    /// Bytes that do not grow with the window (a far field's) are counted once: a
    /// tile-sized first window holding a 6 MB far field does not make a larger one look
    /// like gigabytes.
    #[test]
    fn fixed_bytes_do_not_scale_with_the_window() {
        // 512 cells of 100 bytes and 6 MB fixed: 400 000 cells need 40 MB + 6 MB
        let held = 51_200 + 6_000_000;
        assert_eq!(
            window(held, 6_000_000, 512, 400_000, Some(46_000_000)),
            None
        );
        let s = window(held, 6_000_000, 512, 400_001, Some(46_000_000)).unwrap();
        assert_eq!(s.need, 46_000_100);
        // counted per cell it would be some 4.7 GB
        let s = window(held, 0, 512, 400_000, Some(46_000_000)).unwrap();
        assert!(s.need > 4_000_000_000);
    }
}
