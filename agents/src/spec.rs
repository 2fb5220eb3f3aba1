//! The law specifications (`LawSpec` and the torque-law options of Ch. 5) and their
//! parameter checks.

use cohort_plant::DynamicParams;
use thiserror::Error;

/// Which control law an agent runs, with its gains (docs/control-laws.md §4-§8).
#[derive(Debug, Clone, PartialEq)]
pub enum LawSpec {
    /// Ex 3.1: single integrators, `u = -e(s) - p sign(e(s))` (3.8).
    FirstOrder { p: f64 },
    /// Ex 3.2: double integrators, (3.20) on `chi = k1 sigma + d`.
    DoubleIntegrator { k1: f64, p: f64 },
    /// Thm 4.4: one kinematic vehicle with the full leader reference.
    SingleVehicle { k1: f64, k2: f64, k3: f64 },
    /// Thm 4.5-4.7 (kinematic), with `torque` Thm 5.1-5.4 (dynamic plant).
    Cascade {
        k2: f64,
        k3: f64,
        p1: f64,
        p2: f64,
        torque: Option<TorqueSpec>,
    },
    /// Thm 4.8-4.10 (kinematic), with `torque` Thm 5.3 (dynamic plant).
    /// `boundary_layer > 0` replaces both sign terms by `clamp(s / boundary_layer, -1, 1)`
    /// (docs/control-laws.md §7.1); 0 is the thesis's pure sign.
    Novel {
        alpha1: f64,
        ku: f64,
        rho1: f64,
        rho2: f64,
        boundary_layer: f64,
        torque: Option<TorqueSpec>,
    },
    /// Beyond the thesis: the look-ahead point `L` ahead of the axle tracks its slot by
    /// first-order consensus tracking (docs/control-laws.md §14); kinematic vehicles
    /// (unicycle, car) only. `turn_radius > 0` is the smallest turning radius of a car.
    LookAhead {
        distance: f64,
        gain: f64,
        turn_radius: f64,
    },
}

/// The torque stage of a dynamic vehicle (docs/control-laws.md §8).
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueSpec {
    /// Exact, robust or adaptive torque law.
    pub law: TorqueLaw,
    /// Scalar damping gain `k > 0`.
    pub k: f64,
    /// What the controller believes: `m`, `inertia` (the nominal `a_hat`, or the truth
    /// for the exact law) and the geometry `r1`, `r2`, `b` used for `Bt`.
    pub nominal: DynamicParams,
    /// Where `eta'` comes from.
    pub eta_derivative: EtaDerivative,
}

/// Torque laws of Ch. 5.
#[derive(Debug, Clone, PartialEq)]
pub enum TorqueLaw {
    /// Thm 5.1: `tau = Bt^-1 (M eta' + C eta - k ut)`.
    Exact,
    /// Thm 5.2: adds `- Y diag(beta) sign(Y^T ut)`; `boundary_layer = 0` is the pure sign,
    /// `phi > 0` replaces it with `clamp(x / phi, -1, 1)`.
    Robust { beta: [f64; 2], boundary_layer: f64 },
    /// Thm 5.3: `tau = Bt^-1 (Y a_hat - k ut)`, `a_hat' = -Gamma Y^T ut`, projected onto
    /// `[a_min, a_max] = projection` after each Euler step.
    Adaptive {
        gamma: [f64; 2],
        projection: [f64; 2],
    },
}

/// The source of `eta'`.
#[derive(Debug, Clone, PartialEq)]
pub enum EtaDerivative {
    /// The cascade law's exact derivative (docs/control-laws.md §8.2). Not defined for
    /// the novel law (its `eta` contains sign terms); [`LawSpec::validate`] rejects that
    /// combination and the agent then falls back to a filter with
    /// [`DEFAULT_FILTER_WF`].
    Analytic,
    /// Critically damped command filter `f'' = wf^2 (eta - f) - 2 wf f'`.
    Filter { wf: f64 },
}

/// Filter bandwidth used when the novel law is (invalidly) given `Analytic`.
pub const DEFAULT_FILTER_WF: f64 = 30.0;

/// A law parameter outside its domain.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{law}: {what}")]
pub struct SpecError {
    /// The law name (`"cascade"`, ...).
    pub law: &'static str,
    /// What is wrong.
    pub what: String,
}

fn positive(law: &'static str, name: &str, x: f64) -> Result<(), SpecError> {
    if x > 0.0 && x.is_finite() {
        Ok(())
    } else {
        Err(SpecError {
            law,
            what: format!("{name} must be positive and finite, got {x}"),
        })
    }
}

fn non_negative(law: &'static str, name: &str, x: f64) -> Result<(), SpecError> {
    if x >= 0.0 && x.is_finite() {
        Ok(())
    } else {
        Err(SpecError {
            law,
            what: format!("{name} must be >= 0 and finite, got {x}"),
        })
    }
}

impl LawSpec {
    /// Short law name, as used in error messages.
    pub fn name(&self) -> &'static str {
        match self {
            LawSpec::FirstOrder { .. } => "first-order",
            LawSpec::DoubleIntegrator { .. } => "double-integrator",
            LawSpec::SingleVehicle { .. } => "single-vehicle",
            LawSpec::Cascade { .. } => "cascade",
            LawSpec::Novel { .. } => "novel",
            LawSpec::LookAhead { .. } => "look-ahead",
        }
    }

    /// The torque stage, if the law drives a dynamic plant.
    pub fn torque(&self) -> Option<&TorqueSpec> {
        match self {
            LawSpec::Cascade { torque, .. } | LawSpec::Novel { torque, .. } => torque.as_ref(),
            _ => None,
        }
    }

    /// Check the gains against the domains of the theorems (positive where the
    /// theorem needs it, sign gains >= 0 so that negative controls with a too-small
    /// gain stay expressible). Whether a sign gain beats the leader's rate is a
    /// separate question, answered by [`crate::rate_demands`].
    pub fn validate(&self) -> Result<(), SpecError> {
        let law = self.name();
        match *self {
            LawSpec::FirstOrder { p } => non_negative(law, "p", p),
            LawSpec::DoubleIntegrator { k1, p } => {
                positive(law, "k1", k1)?;
                non_negative(law, "p", p)
            }
            LawSpec::SingleVehicle { k1, k2, k3 } => {
                positive(law, "k1", k1)?;
                positive(law, "k2", k2)?;
                positive(law, "k3", k3)
            }
            LawSpec::Cascade {
                k2,
                k3,
                p1,
                p2,
                ref torque,
            } => {
                positive(law, "k2", k2)?;
                positive(law, "k3", k3)?;
                non_negative(law, "p1", p1)?;
                non_negative(law, "p2", p2)?;
                torque.as_ref().map_or(Ok(()), |t| t.validate(law))
            }
            LawSpec::Novel {
                alpha1,
                ku,
                rho1,
                rho2,
                boundary_layer,
                ref torque,
            } => {
                positive(law, "alpha1", alpha1)?;
                positive(law, "ku", ku)?;
                non_negative(law, "rho1", rho1)?;
                non_negative(law, "rho2", rho2)?;
                non_negative(law, "boundary_layer", boundary_layer)?;
                if let Some(t) = torque {
                    if t.eta_derivative == EtaDerivative::Analytic {
                        return Err(SpecError {
                            law,
                            what: "the novel law has no analytic eta' (sign terms); \
                                   use a command filter"
                                .into(),
                        });
                    }
                    t.validate(law)?;
                }
                Ok(())
            }
            LawSpec::LookAhead {
                distance,
                gain,
                turn_radius,
            } => {
                positive(law, "distance", distance)?;
                positive(law, "gain", gain)?;
                non_negative(law, "turn_radius", turn_radius)
            }
        }
    }
}

impl TorqueSpec {
    fn validate(&self, law: &'static str) -> Result<(), SpecError> {
        positive(law, "k", self.k)?;
        let n = &self.nominal;
        positive(law, "nominal m", n.m)?;
        positive(law, "nominal inertia", n.inertia)?;
        positive(law, "r1", n.r1)?;
        positive(law, "r2", n.r2)?;
        positive(law, "b", n.b)?;
        if let EtaDerivative::Filter { wf } = self.eta_derivative {
            positive(law, "wf", wf)?;
        }
        match self.law {
            TorqueLaw::Exact => Ok(()),
            TorqueLaw::Robust {
                beta,
                boundary_layer,
            } => {
                non_negative(law, "beta[0]", beta[0])?;
                non_negative(law, "beta[1]", beta[1])?;
                non_negative(law, "boundary_layer", boundary_layer)
            }
            TorqueLaw::Adaptive { gamma, projection } => {
                positive(law, "gamma[0]", gamma[0])?;
                positive(law, "gamma[1]", gamma[1])?;
                let [lo, hi] = projection;
                if !(lo > 0.0 && lo <= hi && hi.is_finite()) {
                    return Err(SpecError {
                        law,
                        what: format!(
                            "projection must satisfy 0 < a_min <= a_max, got [{lo}, {hi}]"
                        ),
                    });
                }
                if !(lo..=hi).contains(&n.m) || !(lo..=hi).contains(&n.inertia) {
                    return Err(SpecError {
                        law,
                        what: "the nominal (m, inertia) must lie inside the projection".into(),
                    });
                }
                Ok(())
            }
        }
    }
}
