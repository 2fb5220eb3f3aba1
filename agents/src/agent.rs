//! [`Agent`]: one follower's controller, a dispatch over the laws of this crate with
//! the uniform interface the engine and the agent process call.

use cohort_plant::{Input, State};

use crate::cascade::CascadeLaw;
use crate::lookahead::LookAheadLaw;
use crate::novel::NovelLaw;
use crate::scalar::{DoubleIntegratorLaw, FirstOrderLaw};
use crate::single::SingleVehicleLaw;
use crate::spec::{LawSpec, TorqueLaw};
use crate::torque::Diagnostics;
use crate::{Broadcast, Inputs};

/// The law and its internal states.
#[derive(Debug, Clone, PartialEq)]
pub enum Law {
    /// Ex 3.1.
    FirstOrder(FirstOrderLaw),
    /// Ex 3.2.
    DoubleIntegrator(DoubleIntegratorLaw),
    /// Thm 4.4.
    SingleVehicle(SingleVehicleLaw),
    /// Thm 4.5-4.7 (+ Ch. 5).
    Cascade(CascadeLaw),
    /// Thm 4.8-4.10 (+ Ch. 5).
    Novel(NovelLaw),
    /// Look-ahead point, beyond the thesis (docs/control-laws.md §14).
    LookAhead(LookAheadLaw),
}

/// One follower's controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    /// The law with its state (public for tests and plots; the engine only needs the
    /// methods).
    pub law: Law,
}

const NO_COLUMNS: &[&str] = &[];
const CASCADE_COLUMNS: &[&str] = &["d1", "d2"];
const CASCADE_ADAPTIVE_COLUMNS: &[&str] = &["d1", "d2", "m_hat", "I_hat"];
const NOVEL_COLUMNS: &[&str] = &["zeta1"];
const NOVEL_ADAPTIVE_COLUMNS: &[&str] = &["zeta1", "m_hat", "I_hat"];

fn is_adaptive(spec: &LawSpec) -> bool {
    spec.torque()
        .is_some_and(|t| matches!(t.law, TorqueLaw::Adaptive { .. }))
}

impl Agent {
    /// A controller for `spec` with formation offset `offset = (px, py)` (ignored by
    /// the scalar laws). Estimator and filter states start at 0 / at the first input.
    pub fn new(spec: &LawSpec, offset: [f64; 2]) -> Agent {
        let law = match *spec {
            LawSpec::FirstOrder { p } => Law::FirstOrder(FirstOrderLaw { p }),
            LawSpec::DoubleIntegrator { k1, p } => {
                Law::DoubleIntegrator(DoubleIntegratorLaw { k1, p })
            }
            LawSpec::SingleVehicle { k1, k2, k3 } => {
                Law::SingleVehicle(SingleVehicleLaw { k1, k2, k3, offset })
            }
            LawSpec::Cascade {
                k2,
                k3,
                p1,
                p2,
                ref torque,
            } => Law::Cascade(CascadeLaw::new(k2, k3, p1, p2, torque.as_ref(), offset)),
            LawSpec::Novel {
                alpha1,
                ku,
                rho1,
                rho2,
                boundary_layer,
                ref torque,
            } => Law::Novel(NovelLaw::new(
                [alpha1, ku, rho1, rho2, boundary_layer],
                torque.as_ref(),
                offset,
            )),
            LawSpec::LookAhead {
                distance,
                gain,
                turn_radius,
            } => Law::LookAhead(LookAheadLaw::new(distance, gain, turn_radius, offset)),
        };
        Agent { law }
    }

    /// What this agent sends at tick `k`: a function of its tick-`k` plant state and its
    /// own internal states, never of neighbour data (so there is no algebraic loop).
    ///
    /// Slots: FirstOrder `[s, 0, 0, 0]`; DoubleIntegrator `[chi, 0, 0, 0]`;
    /// SingleVehicle `[q1, q2, q3, 0]`; Cascade `[q1, d1, d2, u1]` (`u1` = measured `w`
    /// on the dynamic plant, 0 on the kinematic one); Novel `[zeta1, z2, 0, 0]`;
    /// LookAhead `[xi_x, xi_y, u_x, u_y]` (the point and the velocity it asked for at
    /// tick `k - 1`).
    pub fn broadcast(&self, own: &State) -> Broadcast {
        match &self.law {
            Law::FirstOrder(l) => l.broadcast(own),
            Law::DoubleIntegrator(l) => l.broadcast(own),
            Law::SingleVehicle(l) => l.broadcast(own),
            Law::Cascade(l) => l.broadcast(own),
            Law::Novel(l) => l.broadcast(own),
            Law::LookAhead(l) => l.broadcast(own),
        }
    }

    /// The command for this tick, from the own state, the leader link and the
    /// neighbours' tick-`k` broadcasts; afterwards the estimator, filter and adaptive
    /// states advance by forward Euler over `inputs.dt`.
    pub fn step(&mut self, inputs: &Inputs) -> Input {
        match &mut self.law {
            Law::FirstOrder(l) => l.step(inputs),
            Law::DoubleIntegrator(l) => l.step(inputs),
            Law::SingleVehicle(l) => l.step(inputs),
            Law::Cascade(l) => l.step(inputs),
            Law::Novel(l) => l.step(inputs),
            Law::LookAhead(l) => l.step(inputs),
        }
    }

    /// What each [`Agent::broadcast`] slot holds under `spec`, as the slot table above
    /// (`"0"`: always 0). A foreign agent must fill them the same way: its neighbours'
    /// laws read them by position.
    pub fn broadcast_slots(spec: &LawSpec) -> [&'static str; crate::BROADCAST_LEN] {
        match spec {
            LawSpec::FirstOrder { .. } => ["s", "0", "0", "0"],
            LawSpec::DoubleIntegrator { .. } => ["chi", "0", "0", "0"],
            LawSpec::SingleVehicle { .. } => ["q1", "q2", "q3", "0"],
            LawSpec::Cascade { .. } => ["q1", "d1", "d2", "u1"],
            LawSpec::Novel { .. } => ["zeta1", "z2", "0", "0"],
            LawSpec::LookAhead { .. } => ["xi_x", "xi_y", "u_x", "u_y"],
        }
    }

    /// Names of the recorder columns beyond the plant state: `[]` for the Ch. 3 laws and
    /// Thm 4.4, `["d1", "d2"]` for the cascade law, `["zeta1"]` for the novel law, each
    /// followed by `"m_hat", "I_hat"` with the adaptive torque law.
    pub fn extra_columns(spec: &LawSpec) -> &'static [&'static str] {
        match (spec, is_adaptive(spec)) {
            (LawSpec::Cascade { .. }, false) => CASCADE_COLUMNS,
            (LawSpec::Cascade { .. }, true) => CASCADE_ADAPTIVE_COLUMNS,
            (LawSpec::Novel { .. }, false) => NOVEL_COLUMNS,
            (LawSpec::Novel { .. }, true) => NOVEL_ADAPTIVE_COLUMNS,
            _ => NO_COLUMNS,
        }
    }

    /// The values of [`Agent::extra_columns`], current (i.e. after the last step).
    pub fn extra_values(&self) -> Vec<f64> {
        let mut values = Vec::with_capacity(4);
        let stage = match &self.law {
            Law::Cascade(l) => {
                values.extend([l.d1.value, l.d2.value]);
                l.torque.as_ref()
            }
            Law::Novel(l) => {
                values.push(l.zeta1.value);
                l.torque.as_ref()
            }
            _ => None,
        };
        if let Some(stage) = stage.filter(|s| s.is_adaptive()) {
            values.extend(stage.controller.a_hat);
        }
        values
    }

    /// The torque stage's view of the last tick (dynamic laws only).
    pub fn diagnostics(&self) -> Option<Diagnostics> {
        match &self.law {
            Law::Cascade(l) => l.torque.as_ref().and_then(|s| s.last),
            Law::Novel(l) => l.torque.as_ref().and_then(|s| s.last),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{EtaDerivative, TorqueSpec};
    use crate::{LeaderLink, Neighbour};
    use cohort_leader::LeaderSample;
    use cohort_plant::DynamicParams;

    const TRUTH: DynamicParams = DynamicParams {
        m: 1.0,
        inertia: 1.0,
        r1: 0.1,
        r2: 0.1,
        b: 0.25,
    };

    fn torques() -> Vec<Option<TorqueSpec>> {
        let laws = [
            TorqueLaw::Exact,
            TorqueLaw::Robust {
                beta: [0.3, 0.3],
                boundary_layer: 0.0,
            },
            TorqueLaw::Adaptive {
                gamma: [1.0, 1.0],
                projection: [0.1, 10.0],
            },
        ];
        let mut out = vec![None];
        for law in laws {
            for eta_derivative in [EtaDerivative::Analytic, EtaDerivative::Filter { wf: 30.0 }] {
                out.push(Some(TorqueSpec {
                    law: law.clone(),
                    k: 20.0,
                    nominal: TRUTH,
                    eta_derivative,
                }));
            }
        }
        out
    }

    fn all_specs() -> Vec<LawSpec> {
        let mut specs = vec![
            LawSpec::FirstOrder { p: 1.5 },
            LawSpec::DoubleIntegrator { k1: 1.0, p: 2.0 },
            LawSpec::SingleVehicle {
                k1: 1.0,
                k2: 3.0,
                k3: 9.0,
            },
            LawSpec::LookAhead {
                distance: 1.0,
                gain: 1.0,
                turn_radius: 0.44,
            },
        ];
        for torque in torques() {
            specs.push(LawSpec::Cascade {
                k2: 3.0,
                k3: 9.0,
                p1: 1.0,
                p2: 1.0,
                torque: torque.clone(),
            });
            specs.push(LawSpec::Novel {
                alpha1: 1.0,
                ku: 1.0,
                rho1: 1.0,
                rho2: 0.5,
                boundary_layer: 0.0,
                torque,
            });
        }
        specs
    }

    #[test]
    fn extra_values_match_columns_and_steps_are_finite() {
        let sample = LeaderSample {
            t: 0.0,
            pose: [0.0, -2.0, 0.0],
            vel: [1.0, 0.5],
            acc: [0.0, 0.0],
        };
        let own = [1.0, -3.0, 0.2, 0.1, 0.05];
        let neighbours = [Neighbour {
            weight: 1.0,
            values: [0.1, 0.2, 0.3, 0.4],
        }];
        for spec in all_specs() {
            let mut a = Agent::new(&spec, [0.5, 0.0]);
            assert_eq!(
                a.extra_values().len(),
                Agent::extra_columns(&spec).len(),
                "{spec:?}"
            );
            for leader in [
                None,
                Some(LeaderLink {
                    weight: 1.0,
                    sample: &sample,
                }),
            ] {
                let u = a.step(&Inputs {
                    own: &own,
                    leader,
                    neighbours: &neighbours,
                    dt: 1e-3,
                });
                assert!(u.iter().all(|v| v.is_finite()), "{spec:?}: {u:?}");
                assert!(a.broadcast(&own).iter().all(|v| v.is_finite()));
                assert_eq!(a.diagnostics().is_some(), spec.torque().is_some());
            }
            assert_eq!(a.extra_values().len(), Agent::extra_columns(&spec).len());
            // Only the novel law with an analytic eta' is out of the domain.
            let analytic_novel = matches!(
                &spec,
                LawSpec::Novel { torque: Some(t), .. } if t.eta_derivative == EtaDerivative::Analytic
            );
            assert_eq!(spec.validate().is_err(), analytic_novel, "{spec:?}");
        }
    }

    #[test]
    fn broadcast_slots_name_what_broadcast_fills() {
        let own = [1.0, -3.0, 0.2, 0.1, 0.05];
        for spec in all_specs() {
            let slots = Agent::broadcast_slots(&spec);
            let values = Agent::new(&spec, [0.5, 0.0]).broadcast(&own);
            for (name, v) in slots.iter().zip(values) {
                if *name == "0" {
                    assert_eq!(v, 0.0, "{spec:?}: slot {name}");
                }
            }
            assert_ne!(slots[0], "0", "{spec:?}");
        }
    }

    #[test]
    fn validate_rejects_bad_gains() {
        assert!(LawSpec::FirstOrder { p: -1.0 }.validate().is_err());
        assert!(LawSpec::FirstOrder { p: 0.0 }.validate().is_ok());
        assert!(
            LawSpec::Cascade {
                k2: 0.0,
                k3: 9.0,
                p1: 1.0,
                p2: 1.0,
                torque: None
            }
            .validate()
            .is_err()
        );
        let bad_box = LawSpec::Novel {
            alpha1: 1.0,
            ku: 1.0,
            rho1: 1.0,
            rho2: 0.5,
            boundary_layer: 0.0,
            torque: Some(TorqueSpec {
                law: TorqueLaw::Adaptive {
                    gamma: [1.0, 1.0],
                    projection: [2.0, 10.0],
                },
                k: 20.0,
                nominal: TRUTH,
                eta_derivative: EtaDerivative::Filter { wf: 30.0 },
            }),
        };
        let err = bad_box.validate().unwrap_err();
        assert_eq!(err.law, "novel");
        let look = |distance, gain, turn_radius| LawSpec::LookAhead {
            distance,
            gain,
            turn_radius,
        };
        assert!(look(1.0, 1.0, 0.0).validate().is_ok());
        assert!(look(0.0, 1.0, 0.0).validate().is_err());
        assert!(look(1.0, 0.0, 0.0).validate().is_err());
        assert!(look(1.0, 1.0, -0.1).validate().is_err());
        assert_eq!(
            look(1.0, 1.0, f64::NAN).validate().unwrap_err().law,
            "look-ahead"
        );
    }
}
