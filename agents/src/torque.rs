//! The torque stage of the dynamic vehicle (Ch. 5, docs/control-laws.md §8): the
//! kinematic law supplies the desired chained velocity `eta`, this stage turns it into
//! wheel torques with the exact (Thm 5.1), robust (Thm 5.2) or adaptive (Thm 5.3) law,
//! optionally behind the command filter that supplies `(f, f')` for `(eta, eta')`.

use cohort_plant::chained_dynamics::{
    coriolis_matrix, input_matrix_inverse, mass_matrix, regressor,
};
use cohort_plant::{DynamicParams, Input};
use nalgebra::Vector2;

use crate::consensus::saturate;
use crate::spec::{DEFAULT_FILTER_WF, EtaDerivative, TorqueLaw, TorqueSpec};

/// Critically damped second-order command filter per component,
/// `f'' = wf^2 (eta - f) - 2 wf f'`, advanced by forward Euler.
///
/// It starts at its first input (`f = eta`, `f' = 0`), so the first torque does not see
/// a step in the filtered command.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandFilter {
    /// Bandwidth `wf` (rad/s).
    pub wf: f64,
    /// Filter output `f`.
    pub f: [f64; 2],
    /// Its derivative `f'` (the stand-in for `eta'`).
    pub df: [f64; 2],
    started: bool,
}

impl CommandFilter {
    /// A filter that has not seen an input yet.
    pub fn new(wf: f64) -> Self {
        Self {
            wf,
            f: [0.0; 2],
            df: [0.0; 2],
            started: false,
        }
    }

    /// The filter's output `(f, f')` at this tick; the first call initialises it at
    /// `eta`.
    pub fn output(&mut self, eta: [f64; 2]) -> ([f64; 2], [f64; 2]) {
        if !self.started {
            self.f = eta;
            self.df = [0.0; 2];
            self.started = true;
        }
        (self.f, self.df)
    }

    /// One forward-Euler step towards `eta` (both states from their tick-k values).
    pub fn advance(&mut self, eta: [f64; 2], dt: f64) {
        let wf2 = self.wf * self.wf;
        for ((f, df), target) in self.f.iter_mut().zip(self.df.iter_mut()).zip(eta) {
            let ddf = wf2 * (target - *f) - 2.0 * self.wf * *df;
            *f += dt * *df;
            *df += dt * ddf;
        }
    }
}

/// What the torque stage used and produced at the last tick, for tests and plots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// The vehicle's chained state `q` at this tick.
    pub q: [f64; 3],
    /// The kinematic law's desired chained velocity `eta` (unfiltered).
    pub eta: [f64; 2],
    /// The `(eta, eta')` pair fed to the torque law: `eta` and the analytic `eta'`, or
    /// the filter's `(f, f')`.
    pub eta_used: [f64; 2],
    /// The `eta'` fed to the torque law.
    pub eta_dot_used: [f64; 2],
    /// Measured chained velocity `u = (w, v - q3 w)`.
    pub u: [f64; 2],
    /// Tracking error `ut = u - eta_used`.
    pub ut: [f64; 2],
    /// Wheel torques.
    pub tau: [f64; 2],
}

/// The torque law with its adaptive state `a_hat = (m_hat, I_hat)`.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueController {
    /// Which law.
    pub law: TorqueLaw,
    /// Damping gain `k`.
    pub k: f64,
    /// The controller's belief about the vehicle.
    pub nominal: DynamicParams,
    /// `a_hat = (m_hat, I_hat)`: the nominal values for the exact and robust laws, the
    /// adaptive estimate (starting at the nominal) for Thm 5.3.
    pub a_hat: [f64; 2],
}

impl TorqueController {
    /// The controller of `spec`, `a_hat` at the nominal parameters.
    pub fn new(spec: &TorqueSpec) -> Self {
        Self {
            law: spec.law.clone(),
            k: spec.k,
            nominal: spec.nominal,
            a_hat: [spec.nominal.m, spec.nominal.inertia],
        }
    }

    /// Wheel torques for chained state `q`, measured chained velocity `u` and the
    /// reference `(eta, eta')`; afterwards the adaptive law's `a_hat` advances by one
    /// projected Euler step. Returns `(tau, ut)`.
    pub fn command(
        &mut self,
        q: [f64; 3],
        u: [f64; 2],
        eta: [f64; 2],
        eta_dot: [f64; 2],
        dt: f64,
    ) -> (Input, [f64; 2]) {
        let [_, q2, q3] = q;
        let u1 = u[0];
        let ut = Vector2::new(u[0] - eta[0], u[1] - eta[1]);
        let eta_v = Vector2::new(eta[0], eta[1]);
        let eta_dot_v = Vector2::new(eta_dot[0], eta_dot[1]);
        let [m_hat, i_hat] = self.a_hat;
        // C is evaluated with the measured u1: that is the C of the plant (5.7), and the
        // one for which dM/dt - 2C is skew, so V = 1/2 ut' M ut decreases.
        let y = regressor(eta_dot, eta, u1, q2, q3);
        let rhs = match self.law {
            // Thm 5.1 (5.10): M eta' + C eta - k ut, so that M ut' + C ut = -k ut.
            TorqueLaw::Exact => {
                mass_matrix(q3, m_hat, i_hat) * eta_dot_v
                    + coriolis_matrix(q2, q3, u1, m_hat) * eta_v
                    - self.k * ut
            }
            // Thm 5.2: the nominal model plus a switching term that dominates the
            // model error Y (a_hat - a) when beta_i >= |a_hat_i - a_i|.
            TorqueLaw::Robust {
                beta,
                boundary_layer,
            } => {
                let s = y.transpose() * ut;
                let switching = Vector2::new(
                    beta[0] * saturate(s[0], boundary_layer),
                    beta[1] * saturate(s[1], boundary_layer),
                );
                mass_matrix(q3, m_hat, i_hat) * eta_dot_v
                    + coriolis_matrix(q2, q3, u1, m_hat) * eta_v
                    - self.k * ut
                    - y * switching
            }
            // Thm 5.3: certainty equivalence Y a_hat = M_hat eta' + C_hat eta.
            TorqueLaw::Adaptive { .. } => y * Vector2::new(m_hat, i_hat) - self.k * ut,
        };
        // Bt^-1 in closed form (det Bt = 2b / (R1 R2), never singular for b > 0).
        let n = &self.nominal;
        let tau_v = input_matrix_inverse(q3, n.r1, n.r2, n.b) * rhs;
        let tau = [tau_v[0], tau_v[1]];
        if let TorqueLaw::Adaptive { gamma, projection } = self.law {
            // a_hat' = -Gamma Y^T ut, then projection onto [a_min, a_max]: without it the
            // estimate can drift negative and the loop blows up (docs/control-laws.md
            // §8.5).
            let g = y.transpose() * ut;
            let [lo, hi] = projection;
            for i in 0..2 {
                let next = self.a_hat[i] - dt * gamma[i] * g[i];
                self.a_hat[i] = next.max(lo).min(hi);
            }
        }
        (tau, [ut[0], ut[1]])
    }
}

/// The complete torque stage of one vehicle: where `eta'` comes from plus the torque
/// law.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueStage {
    /// The torque law.
    pub controller: TorqueController,
    /// `Some` when `(f, f')` replaces `(eta, eta')`.
    pub filter: Option<CommandFilter>,
    /// What the last tick used.
    pub last: Option<Diagnostics>,
}

impl TorqueStage {
    /// Build the stage. `analytic_available` is false for the novel law, whose `eta'`
    /// has impulses: it always gets a filter (with [`DEFAULT_FILTER_WF`] if the spec
    /// asked for `Analytic`, which [`crate::LawSpec::validate`] rejects).
    pub fn new(spec: &TorqueSpec, analytic_available: bool) -> Self {
        let filter = match spec.eta_derivative {
            EtaDerivative::Filter { wf } => Some(CommandFilter::new(wf)),
            EtaDerivative::Analytic if analytic_available => None,
            EtaDerivative::Analytic => Some(CommandFilter::new(DEFAULT_FILTER_WF)),
        };
        Self {
            controller: TorqueController::new(spec),
            filter,
            last: None,
        }
    }

    /// Torques for desired `eta` with analytic derivative `eta_dot` (ignored when
    /// filtered); advances the filter and the adaptive estimate.
    pub fn command(
        &mut self,
        q: [f64; 3],
        u: [f64; 2],
        eta: [f64; 2],
        eta_dot: [f64; 2],
        dt: f64,
    ) -> Input {
        let (eta_used, eta_dot_used) = match self.filter.as_mut() {
            Some(filter) => filter.output(eta),
            None => (eta, eta_dot),
        };
        let (tau, ut) = self.controller.command(q, u, eta_used, eta_dot_used, dt);
        if let Some(filter) = self.filter.as_mut() {
            filter.advance(eta, dt);
        }
        self.last = Some(Diagnostics {
            q,
            eta,
            eta_used,
            eta_dot_used,
            u,
            ut,
            tau,
        });
        tau
    }

    /// True for the adaptive law (it records `m_hat`, `I_hat`).
    pub fn is_adaptive(&self) -> bool {
        matches!(self.controller.law, TorqueLaw::Adaptive { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_plant::chained::to_chained_velocity;
    use cohort_plant::chained_dynamics::input_matrix;
    use cohort_plant::{Model, State, chained};
    use nalgebra::Matrix2;

    const TRUTH: DynamicParams = DynamicParams {
        m: 1.0,
        inertia: 1.0,
        r1: 0.1,
        r2: 0.1,
        b: 0.25,
    };

    fn spec(law: TorqueLaw, nominal: DynamicParams) -> TorqueSpec {
        TorqueSpec {
            law,
            k: 20.0,
            nominal,
            eta_derivative: EtaDerivative::Analytic,
        }
    }

    /// State, offset, eta, eta'.
    type Point = (State, [f64; 2], [f64; 2], [f64; 2]);

    /// A few deterministic test points.
    fn points() -> Vec<Point> {
        (0..40)
            .map(|i| {
                let s = i as f64;
                (
                    [
                        3.0 * (0.7 * s).sin(),
                        -2.0 + 0.3 * s.cos(),
                        0.4 * s - 5.0,
                        (1.3 * s).cos(),
                        0.8 * (0.9 * s).sin(),
                    ],
                    [0.5 * (0.2 * s).cos(), 0.5 * (0.2 * s).sin()],
                    [0.5 + 0.1 * s.sin(), -0.3 * s.cos()],
                    [2.0 * (1.7 * s).cos(), -1.5 * (0.3 * s).sin()],
                )
            })
            .collect()
    }

    /// `M u' + C u` of the true plant under `tau`, and the true `M`, `C`.
    fn plant_side(
        x: &State,
        off: [f64; 2],
        tau: Input,
    ) -> (Vector2<f64>, Matrix2<f64>, Matrix2<f64>) {
        let dx = Model::DynamicUnicycle(TRUTH).derivative(x, &tau);
        let [_, q2, q3] = chained::to_chained(x[0], x[1], x[2], off[0], off[1]);
        let [u1, u2] = to_chained_velocity(x[3], x[4], q3);
        let du = Vector2::new(dx[4], dx[3] - q2 * u1 * x[4] - q3 * dx[4]);
        let m = mass_matrix(q3, TRUTH.m, TRUTH.inertia);
        let c = coriolis_matrix(q2, q3, u1, TRUTH.m);
        (m * du + c * Vector2::new(u1, u2), m, c)
    }

    #[test]
    fn exact_law_closes_the_error_loop() {
        // Thm 5.1: with the true parameters, M ut' + C ut = -k ut.
        let mut ctl = TorqueController::new(&spec(TorqueLaw::Exact, TRUTH));
        for (x, off, eta, eta_dot) in points() {
            let q = chained::to_chained(x[0], x[1], x[2], off[0], off[1]);
            let u = to_chained_velocity(x[3], x[4], q[2]);
            let (tau, ut) = ctl.command(q, u, eta, eta_dot, 1e-3);
            let (lhs, m, c) = plant_side(&x, off, tau);
            let ut = Vector2::new(ut[0], ut[1]);
            let rhs = m * Vector2::new(eta_dot[0], eta_dot[1]) + c * Vector2::new(eta[0], eta[1])
                - 20.0 * ut;
            assert!(
                (lhs - rhs).amax() < 1e-9 * (1.0 + rhs.amax()),
                "{lhs} vs {rhs}"
            );
        }
    }

    #[test]
    fn robust_law_dominates_the_model_error() {
        // Thm 5.2: ut' (M ut' + C ut) <= -k |ut|^2 when beta_i >= |a_hat_i - a_i|.
        for phi in [0.0, 1e-9] {
            let law = TorqueLaw::Robust {
                beta: [0.3, 0.3],
                boundary_layer: phi,
            };
            let nominal = DynamicParams {
                m: 0.8,
                inertia: 0.8,
                ..TRUTH
            };
            let mut ctl = TorqueController::new(&spec(law, nominal));
            for (x, off, eta, eta_dot) in points() {
                let q = chained::to_chained(x[0], x[1], x[2], off[0], off[1]);
                let u = to_chained_velocity(x[3], x[4], q[2]);
                let (tau, ut) = ctl.command(q, u, eta, eta_dot, 1e-3);
                let (lhs, m, c) = plant_side(&x, off, tau);
                let ut = Vector2::new(ut[0], ut[1]);
                let err = lhs
                    - m * Vector2::new(eta_dot[0], eta_dot[1])
                    - c * Vector2::new(eta[0], eta[1]);
                let v_dot = ut.dot(&err);
                assert!(v_dot <= -20.0 * ut.norm_squared() + 1e-6, "{v_dot}");
            }
        }
    }

    #[test]
    fn adaptive_law_updates_and_projects() {
        let law = TorqueLaw::Adaptive {
            gamma: [1.0, 2.0],
            projection: [0.1, 10.0],
        };
        let nominal = DynamicParams {
            m: 0.8,
            inertia: 0.8,
            ..TRUTH
        };
        let mut ctl = TorqueController::new(&spec(law, nominal));
        assert_eq!(ctl.a_hat, [0.8, 0.8]);
        let (q, u, eta, eta_dot) = ([0.0, 0.5, 2.0], [0.7, 0.1], [0.5, 0.0], [1.0, -1.0]);
        let y = regressor(eta_dot, eta, u[0], q[1], q[2]);
        let ut = Vector2::new(u[0] - eta[0], u[1] - eta[1]);
        let g = y.transpose() * ut;
        let dt = 1e-3;
        let (tau, _) = ctl.command(q, u, eta, eta_dot, dt);
        // tau used the a_hat of this tick.
        let rhs = y * Vector2::new(0.8, 0.8) - 20.0 * ut;
        let expect = input_matrix_inverse(q[2], TRUTH.r1, TRUTH.r2, TRUTH.b) * rhs;
        assert_eq!(tau, [expect[0], expect[1]]);
        assert!(
            (input_matrix(q[2], TRUTH.r1, TRUTH.r2, TRUTH.b) * Vector2::new(tau[0], tau[1]) - rhs)
                .amax()
                < 1e-12
        );
        assert_eq!(ctl.a_hat, [0.8 - dt * g[0], 0.8 - dt * 2.0 * g[1]]);
        // A huge step is clamped to the projection box.
        ctl.command(q, u, eta, eta_dot, 1e6);
        for (a, gi) in ctl.a_hat.iter().zip([g[0], g[1]]) {
            assert_eq!(*a, if gi > 0.0 { 0.1 } else { 10.0 });
        }
    }

    #[test]
    fn command_filter_starts_at_its_input_and_settles_without_overshoot() {
        let mut f = CommandFilter::new(30.0);
        assert_eq!(f.output([1.0, -2.0]), ([1.0, -2.0], [0.0, 0.0]));
        f.advance([1.0, -2.0], 1e-3);
        assert_eq!(f.output([1.0, -2.0]), ([1.0, -2.0], [0.0, 0.0]));
        // Step to (2, -3): critically damped, monotone approach.
        let mut last = [1.0, -2.0];
        for _ in 0..1000 {
            let (v, _) = f.output([2.0, -3.0]);
            assert!(v[0] >= last[0] && v[0] <= 2.0 && v[1] <= last[1] && v[1] >= -3.0);
            last = v;
            f.advance([2.0, -3.0], 1e-3);
        }
        assert!(
            (last[0] - 2.0).abs() < 1e-9 && (last[1] + 3.0).abs() < 1e-9,
            "{last:?}"
        );
    }
}
