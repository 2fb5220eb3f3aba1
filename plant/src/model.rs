//! The plant models (thesis (3.1), (3.19), (4.1), (5.1)-(5.5)) and torque saturation.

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
}

impl Model {
    /// Right-hand side `dx/dt = f(x, u)`; padding slots get derivative 0 so they stay put.
    ///
    /// * single integrator: `ds = u` (Example 3.1);
    /// * double integrator: `dsigma = d`, `dd = u` (Example 3.2);
    /// * unicycle (4.1): `dx = v cos th`, `dy = v sin th`, `dth = w`;
    /// * dynamic unicycle: (4.1) driven by its own `(v, w)` states, and (5.5) with half
    ///   axle `b`: `m dv = tau1/R1 + tau2/R2`, `I dw = b (tau1/R1 - tau2/R2)`.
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
        }
    }

    /// Number of meaningful state slots: 1, 2, 3 or 5.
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
        }
    }

    /// Names of the meaningful state slots, in [`State`] order.
    pub fn state_names(&self) -> &'static [&'static str] {
        match self {
            Model::SingleIntegrator => &["s"],
            Model::DoubleIntegrator => &["sigma", "d"],
            Model::Unicycle => &["x", "y", "theta"],
            Model::DynamicUnicycle(_) => &["x", "y", "theta", "v", "w"],
        }
    }

    /// Names of the meaningful input slots, in [`Input`] order.
    pub fn input_names(&self) -> &'static [&'static str] {
        match self {
            Model::SingleIntegrator | Model::DoubleIntegrator => &["u"],
            Model::Unicycle => &["v", "w"],
            Model::DynamicUnicycle(_) => &["tau1", "tau2"],
        }
    }

    /// True for the planar vehicles (state starts with a pose `[x, y, th]`).
    pub fn is_vehicle(&self) -> bool {
        matches!(self, Model::Unicycle | Model::DynamicUnicycle(_))
    }

    /// Checks the model's parameters (only the dynamic unicycle has any).
    pub fn validate(&self) -> Result<(), PlantError> {
        match self {
            Model::DynamicUnicycle(p) => p.validate(),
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
    let mut out = *input;
    let mut bit = false;
    for c in &mut out {
        if c.abs() > limit.max_abs {
            *c = limit.max_abs.copysign(*c);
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
}
