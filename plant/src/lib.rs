//! Vehicle plants of cohort: state layouts, the models of thesis Ch. 3-5, the RK4 step,
//! and the chained-form transform and dynamics used by the laws.
//!
//! Pure math, no IPC. The fixed-size [`State`] / [`Input`] arrays keep every model in the
//! same message slot; the layout per model is the table in `docs/design.md`.

pub mod chained;
pub mod chained_dynamics;
mod integrate;
mod model;

pub use integrate::{rk4_step, rk4_step_with};
pub use model::{
    CarParams, DynamicParams, Model, STEER_FADE_SPEED, SpeedLimit, TorqueLimit, clip_speed,
    saturate, steering_command,
};

/// Plant state, padded with zeros past [`Model::dim`]:
/// `[s]`, `[sigma, d]`, `[x, y, th]`, `[x, y, th, phi]` (car) or `[x, y, th, v, w]`.
pub type State = [f64; 5];

/// Plant input, padded with zeros: `[u]`, `[v, w]` or wheel torques `[tau1, tau2]`.
pub type Input = [f64; 2];

/// Rejected plant parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// A model or speed-limit parameter that is not finite and positive (a speed limit
    /// may be infinite), or a car's `phi_max` not below `pi/2`.
    #[error("plant parameter `{name}` = {value} is out of range")]
    InvalidParam {
        /// Field name (`m`, `inertia`, `r1`, `r2`, `b`, `v_max`, ...).
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A torque limit that is not finite and positive.
    #[error("torque limit max_abs = {0} must be finite and > 0")]
    InvalidTorqueLimit(f64),
}
