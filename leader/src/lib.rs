//! Virtual leaders of cohort: analytic reference trajectories (thesis Sections 3.4 and
//! 4.7) sampled at any time, with their velocities and accelerations.
//!
//! Pure math, no IPC, no state: a leader is evaluated at `t_k`, never integrated
//! (docs/control-laws.md §10). Headings are continuous, never wrapped.

mod curve;
mod error;
mod sample;
mod trajectory;

pub use error::TrajectoryError;
pub use sample::LeaderSample;
pub use trajectory::{TURN_RATE_EPS, Trajectory};
