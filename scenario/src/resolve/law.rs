//! `[law]` and `[law.torque]`: the control law with its gains, which model it suits,
//! and for dynamic vehicles the torque law with what the controller believes (nominal
//! parameters), its eta' source and, for the adaptive law, the projection.

use cohort_agents::{EtaDerivative, LawSpec, TorqueLaw, TorqueSpec};
use cohort_plant::{DynamicParams, Model};
use serde_spanned::Spanned;

use super::check::{Result, err, non_negative, only_keys_of, pair, positive, required};
use crate::schema::{EtaKind, LawKind, ModelKind, Nominal, Scenario, Torque, TorqueKind};

/// Default projection interval of the adaptive law's estimates (docs/control-laws.md
/// §8.5: projection must be on by default).
pub const DEFAULT_PROJECTION: [f64; 2] = [0.1, 10.0];

impl Scenario {
    /// The law, checked against `agents.model`; sign gains may be 0 (negative controls).
    pub(super) fn law_spec(&self) -> Result<LawSpec> {
        let l = &self.law;
        let model = *self.agents.model.get_ref();
        let kind = *l.kind.get_ref();
        let kname = kind.as_str();
        let kspan = l.kind.span();
        let fits = match kind {
            LawKind::FirstOrder => model == ModelKind::SingleIntegrator,
            LawKind::DoubleIntegrator => model == ModelKind::DoubleIntegrator,
            LawKind::SingleVehicle => model == ModelKind::Unicycle,
            LawKind::Cascade | LawKind::Novel => model.is_vehicle(),
            LawKind::LookAhead => matches!(model, ModelKind::Unicycle | ModelKind::CarLike),
        };
        if !fits {
            let right = match model {
                ModelKind::SingleIntegrator => "first-order",
                ModelKind::DoubleIntegrator => "double-integrator",
                ModelKind::Unicycle => "single-vehicle, cascade, novel or look-ahead",
                ModelKind::DynamicUnicycle => "cascade or novel (with [law.torque])",
                ModelKind::CarLike => "cascade, novel or look-ahead",
            };
            let why = match kind {
                LawKind::FirstOrder => "drives single integrators (Ex. 3.1)",
                LawKind::DoubleIntegrator => "drives double integrators (Ex. 3.2)",
                LawKind::SingleVehicle => {
                    "steers one kinematic unicycle (Thm 4.4), not a torque-driven one"
                }
                LawKind::Cascade | LawKind::Novel => {
                    "steers planar vehicles in chained form (Ch. 4)"
                }
                LawKind::LookAhead => "commands (v, w) of kinematic vehicles, not wheel torques",
            };
            return Err(err(
                "law.kind",
                Some(kspan),
                format!(
                    "the {kname} law {why}; {} agents need the {right} law",
                    model.as_str()
                ),
            ));
        }
        match (model, &l.torque) {
            (ModelKind::DynamicUnicycle, None) => {
                return Err(err(
                    "law.torque",
                    Some(kspan),
                    "dynamic-unicycle vehicles are driven by wheel torques: add a [law.torque] \
                     section (kind = \"exact\" | \"robust\" | \"adaptive\")",
                ));
            }
            (ModelKind::Unicycle | ModelKind::CarLike, Some(t)) => {
                return Err(err(
                    "law.torque",
                    Some(t.kind.span()),
                    format!(
                        "{} take (v, w) directly; a torque section needs \
                         agents.model = \"dynamic-unicycle\" and a [plant]",
                        if model == ModelKind::CarLike {
                            "car-like vehicles"
                        } else {
                            "kinematic unicycles"
                        }
                    ),
                ));
            }
            _ => {}
        }
        only_keys_of("law", kname, &l.present())?;
        let gain = |name: &str, v: &Option<Spanned<f64>>| -> Result<f64> {
            positive(
                &format!("law.{name}"),
                required("law", name, v, kname, &kspan)?,
            )
        };
        // Sign gains may be 0 or too small on purpose (negative controls); validate()
        // explains what that does.
        let sign_gain = |name: &str, v: &Option<Spanned<f64>>| -> Result<f64> {
            non_negative(
                &format!("law.{name}"),
                required("law", name, v, kname, &kspan)?,
            )
        };
        let torque = match &l.torque {
            Some(t) => Some(self.torque_spec(t, kind)?),
            None => None,
        };
        let spec = match kind {
            LawKind::FirstOrder => LawSpec::FirstOrder {
                p: sign_gain("p", &l.p)?,
            },
            LawKind::DoubleIntegrator => LawSpec::DoubleIntegrator {
                k1: gain("k1", &l.k1)?,
                p: sign_gain("p", &l.p)?,
            },
            LawKind::SingleVehicle => LawSpec::SingleVehicle {
                k1: gain("k1", &l.k1)?,
                k2: gain("k2", &l.k2)?,
                k3: gain("k3", &l.k3)?,
            },
            LawKind::Cascade => LawSpec::Cascade {
                k2: gain("k2", &l.k2)?,
                k3: gain("k3", &l.k3)?,
                p1: sign_gain("p1", &l.p1)?,
                p2: sign_gain("p2", &l.p2)?,
                torque,
            },
            LawKind::Novel => LawSpec::Novel {
                alpha1: gain("alpha1", &l.alpha1)?,
                ku: gain("ku", &l.ku)?,
                rho1: sign_gain("rho1", &l.rho1)?,
                rho2: sign_gain("rho2", &l.rho2)?,
                boundary_layer: l
                    .boundary_layer
                    .as_ref()
                    .map_or(Ok(0.0), |v| non_negative("law.boundary_layer", v))?,
                torque,
            },
            // A car cannot turn tighter than l / tan(phi_max): the law keeps its speed
            // up to what the asked-for turn needs (docs/control-laws.md §14).
            LawKind::LookAhead => LawSpec::LookAhead {
                distance: gain("distance", &l.distance)?,
                gain: gain("gain", &l.gain)?,
                turn_radius: match self.model()?.0 {
                    Model::CarLike(c) => c.wheelbase / c.phi_max.tan(),
                    _ => 0.0,
                },
            },
        };
        // The agents crate has the last word on its own domains; the checks above
        // should make this unreachable, but a message beats a panic in the engine.
        spec.validate()
            .map_err(|e| err("law", Some(kspan), e.to_string()))?;
        Ok(spec)
    }

    fn torque_spec(&self, t: &Torque, law: LawKind) -> Result<TorqueSpec> {
        let kind = *t.kind.get_ref();
        let kname = kind.as_str();
        let kspan = t.kind.span();
        only_keys_of("law.torque", kname, &t.present())?;
        let plant = self.plant_truth().ok_or_else(|| {
            err(
                "plant",
                Some(kspan.clone()),
                "a torque law needs the vehicle geometry r1, r2, b from [plant]",
            )
        })?;
        let k = positive("law.torque.k", &t.k)?;
        let nominal = match (&t.nominal, kind) {
            (Some(n), _) => nominal(n)?,
            (None, TorqueKind::Exact) => (plant.m, plant.inertia),
            (None, _) => {
                return Err(err(
                    "law.torque.nominal",
                    Some(kspan),
                    format!(
                        "the {kname} law needs what the controller believes: \
                         nominal = {{ m = ..., inertia = ... }} (the truth is in [plant])"
                    ),
                ));
            }
        };
        let eta_kind = t.eta_derivative.as_ref().map_or(
            if law == LawKind::Cascade {
                EtaKind::Analytic
            } else {
                EtaKind::Filter
            },
            |e| *e.get_ref(),
        );
        let eta_span = t.eta_derivative.as_ref().map(Spanned::span);
        let eta_derivative = match eta_kind {
            EtaKind::Analytic => {
                if law == LawKind::Novel {
                    return Err(err(
                        "law.torque.eta_derivative",
                        eta_span,
                        "the novel law has sign terms, so eta' has impulses and no analytic \
                         form: use \"filter\" with filter_wf (docs/control-laws.md §8.2)",
                    ));
                }
                if let Some(wf) = &t.filter_wf {
                    return Err(err(
                        "law.torque.filter_wf",
                        Some(wf.span()),
                        "only used with eta_derivative = \"filter\" (here: analytic)",
                    ));
                }
                EtaDerivative::Analytic
            }
            EtaKind::Filter => {
                let wf = t.filter_wf.as_ref().ok_or_else(|| {
                    err(
                        "law.torque.filter_wf",
                        eta_span.clone().or(Some(kspan.clone())),
                        "the command filter needs its bandwidth filter_wf (rad/s), e.g. 30",
                    )
                })?;
                EtaDerivative::Filter {
                    wf: positive("law.torque.filter_wf", wf)?,
                }
            }
        };
        let law = match kind {
            TorqueKind::Exact => TorqueLaw::Exact,
            TorqueKind::Robust => TorqueLaw::Robust {
                beta: pair(
                    "law.torque.beta",
                    required("law.torque", "beta", &t.beta, kname, &kspan)?,
                    |x| x >= 0.0,
                    ">= 0 and finite",
                )?,
                boundary_layer: t
                    .boundary_layer
                    .as_ref()
                    .map_or(Ok(0.0), |v| non_negative("law.torque.boundary_layer", v))?,
            },
            TorqueKind::Adaptive => {
                let projection = match &t.projection {
                    Some(v) => {
                        let [lo, hi] = pair("law.torque.projection", v, |x| x > 0.0, "> 0")?;
                        if lo > hi {
                            return Err(err(
                                "law.torque.projection",
                                Some(v.span()),
                                format!("[{lo}, {hi}]: write [min, max] with min <= max"),
                            ));
                        }
                        [lo, hi]
                    }
                    None => DEFAULT_PROJECTION,
                };
                let [lo, hi] = projection;
                let inside = |x: f64| (lo..=hi).contains(&x);
                if !(inside(nominal.0) && inside(nominal.1)) {
                    return Err(err(
                        "law.torque.nominal",
                        t.nominal.as_ref().map(|n| n.m.span()),
                        format!(
                            "the initial estimate (m, inertia) = ({}, {}) must lie inside the \
                             projection [{lo}, {hi}]",
                            nominal.0, nominal.1
                        ),
                    ));
                }
                TorqueLaw::Adaptive {
                    gamma: pair(
                        "law.torque.gamma",
                        required("law.torque", "gamma", &t.gamma, kname, &kspan)?,
                        |x| x > 0.0,
                        "> 0 and finite",
                    )?,
                    projection,
                }
            }
        };
        Ok(TorqueSpec {
            law,
            k,
            nominal: DynamicParams {
                m: nominal.0,
                inertia: nominal.1,
                ..plant
            },
            eta_derivative,
        })
    }
}

fn nominal(n: &Nominal) -> Result<(f64, f64)> {
    Ok((
        positive("law.torque.nominal.m", &n.m)?,
        positive("law.torque.nominal.inertia", &n.inertia)?,
    ))
}
