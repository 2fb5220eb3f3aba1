//! The plant models (thesis (3.1), (3.19), (4.1), (4.2), (5.1)-(5.5)), the car's
//! steering actuator and the input limits (torque, speed).

use serde::{Deserialize, Serialize};

use crate::{Input, PlantError, State};

/// Physical parameters of the dynamic unicycle (docs/control-laws.md §2.4).
///
/// `b` is the half axle length; the thesis's (5.1) is the case `b = 1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DynamicParams {
    /// Mass `m`.
    pub m: f64,
    /// Yaw inertia `I`.
    pub inertia: f64,
    /// Radius `R1` of wheel 1.
    pub r1: f64,
    /// Radius `R2` of wheel 2.
    pub r2: f64,
    /// Half axle length `b`.
    pub b: f64,
}

impl DynamicParams {
    /// Checks that every parameter is finite and strictly positive: `m, I` appear as
    /// divisors in (5.5), and `Bt` of (5.7) is singular for `b = 0`.
    pub fn validate(&self) -> Result<(), PlantError> {
        let fields = [
            ("m", self.m),
            ("inertia", self.inertia),
            ("r1", self.r1),
            ("r2", self.r2),
            ("b", self.b),
        ];
        for (name, value) in fields {
            if !(value.is_finite() && value > 0.0) {
                return Err(PlantError::InvalidParam { name, value });
            }
        }
        Ok(())
    }
}

/// Geometry and steering actuator of a car-like vehicle (thesis (4.2),
/// docs/control-laws.md §2.5).
///
/// The state is `[x, y, theta, phi]`: rear-axle point, heading, steering angle. The
/// input is a unicycle command `(v, w)`, as the formation laws produce it; the vehicle's
/// own steering controller turns `w` into a desired steering angle
/// (see [`steering_command`]) that a first-order lag with time constant `steer_lag`,
/// rate-limited to `phi_rate_max`, follows:
/// `phi' = clamp((phi_des - phi) / steer_lag, -phi_rate_max, phi_rate_max)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CarParams {
    /// Wheelbase `l` (m): rear axle to front axle.
    pub wheelbase: f64,
    /// Steering limit `|phi| <= phi_max < pi/2` (rad).
    pub phi_max: f64,
    /// Steering rate limit `|phi'| <= phi_rate_max` (rad/s).
    pub phi_rate_max: f64,
    /// Time constant of the steering lag (s).
    pub steer_lag: f64,
}

impl CarParams {
    /// Checks `l, phi_rate_max, steer_lag > 0` and `0 < phi_max < pi/2`, all finite.
    pub fn validate(&self) -> Result<(), PlantError> {
        let fields = [
            ("wheelbase", self.wheelbase),
            ("phi_max", self.phi_max),
            ("phi_rate_max", self.phi_rate_max),
            ("steer_lag", self.steer_lag),
        ];
        for (name, value) in fields {
            if !(value.is_finite() && value > 0.0) {
                return Err(PlantError::InvalidParam { name, value });
            }
        }
        if self.phi_max >= std::f64::consts::FRAC_PI_2 {
            return Err(PlantError::InvalidParam {
                name: "phi_max",
                value: self.phi_max,
            });
        }
        Ok(())
    }

    /// Smallest turning radius `l / tan(phi_max)` (m) of the rear-axle point.
    pub fn min_turning_radius(&self) -> f64 {
        self.wheelbase / self.phi_max.tan()
    }
}

/// Below this speed (m/s) the steering command is faded out, see [`steering_command`].
pub const STEER_FADE_SPEED: f64 = 0.01;

/// The steering angle a car's own controller asks for to realise the unicycle command
/// `(v, w)`: `phi_des = atan(w l v / (v^2 + v_f^2))`, clamped to `[-phi_max, phi_max]`,
/// with the fade speed `v_f` = [`STEER_FADE_SPEED`].
///
/// For `|v| >> v_f` this is `atan(w l / v)`, and `theta' = v tan(phi) / l` equals `w`
/// whenever the clamp does not bite, forwards and in reverse (`v < 0` flips the sign of
/// `phi_des` so that `theta'` keeps the sign of `w`). The plain `atan(w l / v)` is
/// singular at `v = 0`: a command whose `v` dithers about 0 would throw the wheel from
/// `+phi_max` to `-phi_max` every tick, faster than any actuator. The fade makes
/// `phi_des` continuous through `v = 0` (it is 0 there: the car cannot turn on the spot,
/// and the yaw rate it achieves, `w v^2 / (v^2 + v_f^2)` before the clamp, falls short of
/// `w` at low speed).
pub fn steering_command(v: f64, w: f64, p: &CarParams) -> f64 {
    let f2 = STEER_FADE_SPEED * STEER_FADE_SPEED;
    // phi_max is checked finite and positive: clamp cannot panic.
    (w * p.wheelbase * v / (v * v + f2))
        .atan()
        .clamp(-p.phi_max, p.phi_max)
}

/// One vehicle's plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Model {
    /// `ds/dt = u` (Example 3.1).
    SingleIntegrator,
    /// `dsigma/dt = d`, `dd/dt = u` (Example 3.2).
    DoubleIntegrator,
    /// Kinematic unicycle (4.1), input `(v, w)`.
    Unicycle,
    /// Unicycle with wheel-torque dynamics (5.1)-(5.5), input `(tau1, tau2)`.
    DynamicUnicycle(DynamicParams),
    /// Car-like vehicle (4.2) with a steering actuator, input the unicycle `(v, w)`.
    CarLike(CarParams),
}

impl Model {
    /// Right-hand side `dx/dt = f(x, u)`; padding slots get derivative 0 so they stay put.
    ///
    /// * single integrator: `ds = u` (Example 3.1);
    /// * double integrator: `dsigma = d`, `dd = u` (Example 3.2);
    /// * unicycle (4.1): `dx = v cos th`, `dy = v sin th`, `dth = w`;
    /// * dynamic unicycle: (4.1) driven by its own `(v, w)` states, and (5.5) with half
    ///   axle `b`: `m dv = tau1/R1 + tau2/R2`, `I dw = b (tau1/R1 - tau2/R2)`;
    /// * car-like (4.2): `dx = v cos th`, `dy = v sin th`, `dth = v tan(phi) / l`, and
    ///   the steering actuator of [`CarParams`] towards [`steering_command`].
    ///
    /// The heading is never wrapped. Parameters are not checked here (see
    /// [`Model::validate`]).
    pub fn derivative(&self, x: &State, u: &Input) -> State {
        match self {
            Model::SingleIntegrator => [u[0], 0.0, 0.0, 0.0, 0.0],
            Model::DoubleIntegrator => [x[1], u[0], 0.0, 0.0, 0.0],
            Model::Unicycle => {
                let (v, w, th) = (u[0], u[1], x[2]);
                [v * th.cos(), v * th.sin(), w, 0.0, 0.0]
            }
            Model::DynamicUnicycle(p) => {
                let (th, v, w) = (x[2], x[3], x[4]);
                // Wheel forces tau_i / R_i; the constraint force has dropped out (5.3)-(5.5).
                let f1 = u[0] / p.r1;
                let f2 = u[1] / p.r2;
                let dv = (f1 + f2) / p.m;
                let dw = p.b * (f1 - f2) / p.inertia;
                [v * th.cos(), v * th.sin(), w, dv, dw]
            }
            Model::CarLike(p) => {
                let (v, w, th, phi) = (u[0], u[1], x[2], x[3]);
                let phi_des = steering_command(v, w, p);
                // Constant, ordered bounds (phi_rate_max > 0): clamp cannot panic.
                let dphi = ((phi_des - phi) / p.steer_lag).clamp(-p.phi_rate_max, p.phi_rate_max);
                [
                    v * th.cos(),
                    v * th.sin(),
                    v * phi.tan() / p.wheelbase,
                    dphi,
                    0.0,
                ]
            }
        }
    }

    /// Number of meaningful state slots: 1, 2, 3, 4 or 5.
    pub fn dim(&self) -> usize {
        self.state_names().len()
    }

    /// Number of meaningful input slots: 1 or 2.
    pub fn input_dim(&self) -> usize {
        self.input_names().len()
    }

    /// Stable snake-case name, e.g. for logs and CSV headers.
    pub fn name(&self) -> &'static str {
        match self {
            Model::SingleIntegrator => "single_integrator",
            Model::DoubleIntegrator => "double_integrator",
            Model::Unicycle => "unicycle",
            Model::DynamicUnicycle(_) => "dynamic_unicycle",
            Model::CarLike(_) => "car_like",
        }
    }

    /// Names of the meaningful state slots, in [`State`] order.
    pub fn state_names(&self) -> &'static [&'static str] {
        match self {
            Model::SingleIntegrator => &["s"],
            Model::DoubleIntegrator => &["sigma", "d"],
            Model::Unicycle => &["x", "y", "theta"],
            Model::DynamicUnicycle(_) => &["x", "y", "theta", "v", "w"],
            Model::CarLike(_) => &["x", "y", "theta", "phi"],
        }
    }

    /// Names of the meaningful input slots, in [`Input`] order.
    pub fn input_names(&self) -> &'static [&'static str] {
        match self {
            Model::SingleIntegrator | Model::DoubleIntegrator => &["u"],
            Model::Unicycle | Model::CarLike(_) => &["v", "w"],
            Model::DynamicUnicycle(_) => &["tau1", "tau2"],
        }
    }

    /// True for the planar vehicles (state starts with a pose `[x, y, th]`).
    pub fn is_vehicle(&self) -> bool {
        matches!(
            self,
            Model::Unicycle | Model::DynamicUnicycle(_) | Model::CarLike(_)
        )
    }

    /// True when the input is the velocity pair `(v, w)`, the models a [`SpeedLimit`]
    /// applies to.
    pub fn takes_velocities(&self) -> bool {
        matches!(self, Model::Unicycle | Model::CarLike(_))
    }

    /// Checks the model's parameters (the dynamic unicycle and the car have some).
    pub fn validate(&self) -> Result<(), PlantError> {
        match self {
            Model::DynamicUnicycle(p) => p.validate(),
            Model::CarLike(p) => p.validate(),
            _ => Ok(()),
        }
    }
}

/// Symmetric actuator limit `|tau_i| <= max_abs`, applied per component.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TorqueLimit {
    /// Largest admissible magnitude of each input component.
    pub max_abs: f64,
}

impl TorqueLimit {
    /// Checks that `max_abs` is finite and strictly positive.
    pub fn validate(&self) -> Result<(), PlantError> {
        if self.max_abs.is_finite() && self.max_abs > 0.0 {
            Ok(())
        } else {
            Err(PlantError::InvalidTorqueLimit(self.max_abs))
        }
    }
}

/// Clamps each input component to `[-max_abs, max_abs]`; the flag is true when the limit
/// bit (some component was changed), so the plant can count saturated steps.
/// A NaN component passes through unchanged and does not count as a bite.
pub fn saturate(input: &Input, limit: &TorqueLimit) -> (Input, bool) {
    clamp_each(input, [limit.max_abs, limit.max_abs])
}

/// Plant-side speed limit of a vehicle driven by `(v, w)` (kinematic unicycle, car):
/// `|v| <= v_max`, `|w| <= w_max`, as a lab robot's motor controller enforces it.
/// `f64::INFINITY` leaves that component free.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpeedLimit {
    /// Largest `|v|` (m/s).
    pub v_max: f64,
    /// Largest `|w|` (rad/s).
    pub w_max: f64,
}

impl SpeedLimit {
    /// Checks that both limits are `> 0` (`INFINITY` allowed: no limit).
    pub fn validate(&self) -> Result<(), PlantError> {
        for (name, value) in [("v_max", self.v_max), ("w_max", self.w_max)] {
            if value.is_nan() || value <= 0.0 {
                return Err(PlantError::InvalidParam { name, value });
            }
        }
        Ok(())
    }
}

/// Clips `(v, w)` to the [`SpeedLimit`]; the flag says whether it bit (as [`saturate`]).
pub fn clip_speed(input: &Input, limit: &SpeedLimit) -> (Input, bool) {
    clamp_each(input, [limit.v_max, limit.w_max])
}

/// Clamps component `i` to `[-max[i], max[i]]`, reporting whether any changed; NaN
/// passes through and does not count.
fn clamp_each(input: &Input, max: [f64; 2]) -> (Input, bool) {
    let mut out = *input;
    let mut bit = false;
    for (c, m) in out.iter_mut().zip(max) {
        if c.abs() > m {
            *c = m.copysign(*c);
            bit = true;
        }
    }
    (out, bit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn params() -> DynamicParams {
        DynamicParams {
            m: 2.0,
            inertia: 0.5,
            r1: 0.1,
            r2: 0.2,
            b: 0.3,
        }
    }

    #[test]
    fn derivatives_on_numbers() {
        let u = [2.0, 3.0];
        assert_eq!(
            Model::SingleIntegrator.derivative(&[1.0, 0.0, 0.0, 0.0, 0.0], &u),
            [2.0, 0.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(
            Model::DoubleIntegrator.derivative(&[1.0, -4.0, 0.0, 0.0, 0.0], &u),
            [-4.0, 2.0, 0.0, 0.0, 0.0]
        );

        let th = 0.3_f64;
        let d = Model::Unicycle.derivative(&[5.0, 6.0, th, 0.0, 0.0], &u);
        assert_relative_eq!(d[0], 2.0 * th.cos());
        assert_relative_eq!(d[1], 2.0 * th.sin());
        assert_eq!(d[2], 3.0);

        // v = 1.5, w = -0.7; tau = (2, 3): f1 = 20, f2 = 15.
        let d = Model::DynamicUnicycle(params()).derivative(&[0.0, 0.0, th, 1.5, -0.7], &u);
        assert_relative_eq!(d[0], 1.5 * th.cos());
        assert_relative_eq!(d[1], 1.5 * th.sin());
        assert_eq!(d[2], -0.7);
        assert_relative_eq!(d[3], 35.0 / 2.0, epsilon = 1e-12);
        assert_relative_eq!(d[4], 0.3 * 5.0 / 0.5, epsilon = 1e-12);
    }

    #[test]
    fn names_and_dims() {
        let models = [
            Model::SingleIntegrator,
            Model::DoubleIntegrator,
            Model::Unicycle,
            Model::DynamicUnicycle(params()),
        ];
        let dims: Vec<usize> = models.iter().map(Model::dim).collect();
        assert_eq!(dims, [1, 2, 3, 5]);
        let idims: Vec<usize> = models.iter().map(Model::input_dim).collect();
        assert_eq!(idims, [1, 1, 2, 2]);
        assert_eq!(models[3].state_names(), ["x", "y", "theta", "v", "w"]);
        assert_eq!(models[3].input_names(), ["tau1", "tau2"]);
        assert_eq!(models[2].input_names(), ["v", "w"]);
        assert_eq!(models[0].input_names(), ["u"]);
        assert_eq!(models[3].name(), "dynamic_unicycle");
        assert!(models[2].is_vehicle() && !models[1].is_vehicle());
    }

    #[test]
    fn validate_rejects_bad_params() {
        assert!(params().validate().is_ok());
        assert!(Model::Unicycle.validate().is_ok());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let p = DynamicParams { b: bad, ..params() };
            match Model::DynamicUnicycle(p).validate() {
                Err(PlantError::InvalidParam { name, .. }) => assert_eq!(name, "b"),
                other => panic!("expected InvalidParam, got {other:?}"),
            }
            let p = DynamicParams {
                inertia: bad,
                ..params()
            };
            assert!(matches!(
                p.validate(),
                Err(PlantError::InvalidParam {
                    name: "inertia",
                    ..
                })
            ));
        }
        assert!(TorqueLimit { max_abs: 1.0 }.validate().is_ok());
        assert!(TorqueLimit { max_abs: 0.0 }.validate().is_err());
        assert!(TorqueLimit { max_abs: f64::NAN }.validate().is_err());
    }

    #[test]
    fn saturation_clamps_and_reports() {
        let lim = TorqueLimit { max_abs: 2.0 };
        assert_eq!(saturate(&[1.0, -2.0], &lim), ([1.0, -2.0], false));
        assert_eq!(saturate(&[3.0, -1.0], &lim), ([2.0, -1.0], true));
        assert_eq!(saturate(&[0.5, -7.0], &lim), ([0.5, -2.0], true));
        assert_eq!(saturate(&[9.0, -9.0], &lim), ([2.0, -2.0], true));
    }

    fn car() -> CarParams {
        CarParams {
            wheelbase: 0.3,
            phi_max: 0.6,
            phi_rate_max: 10.0,
            steer_lag: 0.01,
        }
    }

    #[test]
    fn car_derivative_on_numbers() {
        let p = car();
        let m = Model::CarLike(p);
        assert!(m.validate().is_ok() && m.is_vehicle() && m.takes_velocities());
        assert_eq!((m.dim(), m.input_names()), (4, &["v", "w"][..]));
        let (th, phi) = (0.3_f64, 0.2_f64);
        // v = 1, w = 0.5: phi_des = atan(0.15 / (1 + 1e-4)), within the limit.
        let d = m.derivative(&[1.0, 2.0, th, phi, 0.0], &[1.0, 0.5]);
        assert_relative_eq!(d[0], th.cos());
        assert_relative_eq!(d[1], th.sin());
        assert_relative_eq!(d[2], phi.tan() / 0.3);
        let phi_des = (0.15_f64 / (1.0 + 1e-4)).atan();
        // (phi_des - phi) / lag = -5.1 rad/s: inside the 10 rad/s rate limit.
        assert_relative_eq!(d[3], (phi_des - phi) / 0.01, epsilon = 1e-12);
        assert_eq!(d[4], 0.0);
        // A far target: the rate limit bites.
        let d = m.derivative(&[0.0, 0.0, 0.0, -0.5, 0.0], &[1.0, 3.0]);
        assert_eq!(d[3], 10.0);
    }

    #[test]
    fn steering_command_realises_w_forwards_and_in_reverse() {
        let p = car();
        for (v, w) in [(1.0, 0.5), (-1.0, 0.5), (2.0, -1.0), (-0.5, -0.2)] {
            let phi = steering_command(v, w, &p);
            let yaw = v * phi.tan() / p.wheelbase;
            // Exact up to the fade factor v^2 / (v^2 + v_f^2).
            let fade = v * v / (v * v + STEER_FADE_SPEED * STEER_FADE_SPEED);
            assert_relative_eq!(yaw, w * fade, epsilon = 1e-12);
            assert!(yaw.signum() == w.signum());
        }
        // Near v = 0 the clamp bites: a yaw-rate deficit, never a flip past phi_max.
        let phi = steering_command(0.05, 1.0, &p);
        assert_eq!(phi, 0.6);
        assert!(0.05 * phi.tan() / p.wheelbase < 1.0);
        // Through v = 0 the command is continuous and 0 at 0 (no turning on the spot).
        assert_eq!(steering_command(0.0, 1.0, &p), 0.0);
        let (a, b) = (
            steering_command(1e-6, 1.0, &p),
            steering_command(-1e-6, 1.0, &p),
        );
        assert!(a.abs() < 1e-2 && b.abs() < 1e-2 && a == -b);
        // Smallest turning radius l / tan(phi_max).
        assert_relative_eq!(p.min_turning_radius(), 0.3 / 0.6_f64.tan());
    }

    #[test]
    fn car_params_are_checked() {
        for (name, bad) in [
            (
                "phi_max",
                CarParams {
                    phi_max: 1.6,
                    ..car()
                },
            ),
            (
                "steer_lag",
                CarParams {
                    steer_lag: 0.0,
                    ..car()
                },
            ),
            (
                "wheelbase",
                CarParams {
                    wheelbase: f64::NAN,
                    ..car()
                },
            ),
        ] {
            match Model::CarLike(bad).validate() {
                Err(PlantError::InvalidParam { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn speed_limit_clips_each_component_and_reports() {
        let lim = SpeedLimit {
            v_max: 1.5,
            w_max: f64::INFINITY,
        };
        assert!(lim.validate().is_ok());
        assert_eq!(clip_speed(&[1.0, -40.0], &lim), ([1.0, -40.0], false));
        assert_eq!(clip_speed(&[-27.0, 3.0], &lim), ([-1.5, 3.0], true));
        let lim = SpeedLimit {
            v_max: 2.0,
            w_max: 1.0,
        };
        assert_eq!(clip_speed(&[0.5, -1.25], &lim), ([0.5, -1.0], true));
        let (nan, bit) = clip_speed(&[f64::NAN, 0.0], &lim);
        assert!(nan[0].is_nan() && !bit);
        for bad in [0.0, -1.0, f64::NAN] {
            assert!(
                SpeedLimit {
                    v_max: bad,
                    w_max: 1.0
                }
                .validate()
                .is_err()
            );
        }
    }
}
