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
}

/// Returns an error naming `stage` and `field` if any value is NaN or infinite.
pub fn check_finite(stage: &'static str, field: &'static str, v: &[f32]) -> Result<(), SimError> {
    // A plain scan is fast enough (memory bound) and finds the first bad index.
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(SimError::NonFinite {
            stage,
            field,
            index,
        }),
    }
}
