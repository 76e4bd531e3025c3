//! Errors a simulation step can raise.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// A stage produced NaN or infinity: the step is aborted instead of spreading it.
    #[error(
        "non-finite value in field `{field}` after stage `{stage}` (first at index {index}); \
         lower the time step, the drag coefficient k_d or the pressure constant k_p"
    )]
    NonFinite {
        stage: &'static str,
        field: &'static str,
        index: usize,
    },
    /// A sparse window would grow past the memory the simulation may use.
    #[error(
        "the sparse window would grow to {}x{}x{} cells, about {}, and the simulation may \
         use {} ({limit_from}): raise grid.sparse_tolerance, lower grid.resolution or \
         --scale, or run it with more memory",
        cells[0], cells[1], cells[2], size(*need), size(*limit)
    )]
    Memory {
        cells: [usize; 3],
        /// Bytes the window would hold.
        need: u64,
        /// Bytes it may hold.
        limit: u64,
        /// Where the limit came from.
        limit_from: &'static str,
    },
    /// The outputs' keyed parameters (a camera, an exposure) could not be compiled at a
    /// frame (the simulation's cannot fail: `tracks`).
    #[error("keyed output parameters at frame {frame}: {message}")]
    Animation { frame: i64, message: String },
}

/// Bytes for a message: MB below a gigabyte, GB above.
pub fn size(bytes: u64) -> String {
    let b = bytes as f64;
    if b < 1e9 {
        format!("{:.0} MB", b / 1e6)
    } else {
        format!("{:.2} GB", b / 1e9)
    }
}

/// [`check_finite`] for a list of (cell, value): the first non-finite value's cell.
pub fn check_finite_cells(
    stage: &'static str,
    field: &'static str,
    v: &[(u32, f32)],
) -> Result<(), SimError> {
    match v.iter().find(|(_, x)| !x.is_finite()) {
        None => Ok(()),
        Some(&(c, _)) => Err(SimError::NonFinite {
            stage,
            field,
            index: c as usize,
        }),
    }
}

/// Returns an error naming `stage` and `field` if any value is NaN or infinite.
pub fn check_finite(stage: &'static str, field: &'static str, v: &[f32]) -> Result<(), SimError> {
    use rayon::prelude::*;
    // Chunks scanned in parallel without early exit inside a chunk (a loop the compiler
    // vectorises); the first bad chunk, then the first bad index in it, is reported.
    const CHUNK: usize = 1 << 15;
    let finite = |c: &[f32]| c.iter().fold(true, |ok, x| ok & x.is_finite());
    match v.par_chunks(CHUNK).position_first(|c| !finite(c)) {
        None => Ok(()),
        Some(chunk) => {
            let lo = chunk * CHUNK;
            let index = lo + v[lo..].iter().position(|x| !x.is_finite()).unwrap_or(0);
            Err(SimError::NonFinite {
                stage,
                field,
                index,
            })
        }
    }
}
