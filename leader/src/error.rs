//! The error type of trajectory validation.

use thiserror::Error;

/// A trajectory parameter outside its allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    #[error("{trajectory} leader: {param} = {value}, but it must be {need}")]
    BadParameter {
        /// `circle`, `line`, `figure_eight`, `sinusoid` or `harmonic`.
        trajectory: &'static str,
        param: &'static str,
        value: f64,
        /// What the value must be, e.g. "positive and finite".
        need: &'static str,
    },
}
