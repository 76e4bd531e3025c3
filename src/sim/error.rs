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
    /// The graph's keyed parameters could not be applied at a frame.
    #[error("keyed parameters at frame {frame}: {message}")]
    Animation { frame: i64, message: String },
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
