//! `[agents]` and the plant sections: the vehicle count, start states, formation
//! offsets, the model with its `[car]` or `[plant]` parameters, and the plant-side speed
//! limit.

use std::f64::consts::TAU;

use cohort_plant::{CarParams, DynamicParams, Model, SpeedLimit, State};
use cohort_topology::MAX_VEHICLES;
use serde_spanned::Spanned;

use super::check::{Result, err, finite, non_negative, pair, positive};
use crate::schema::{Agents, Formation, ModelKind, Scenario};

/// `polygon(n, r, phase)` of docs/scenarios.md: `r (cos(phase + 2 pi k/n), sin(phase + 2 pi
/// k/n))` for `k = 0..n-1`, vehicle `k + 1` at index `k`.
pub fn polygon(n: usize, radius: f64, phase: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|k| {
            let a = phase + TAU * k as f64 / n as f64;
            [radius * a.cos(), radius * a.sin()]
        })
        .collect()
}

impl Scenario {
    /// The plant model and, for dynamic vehicles, the wheel-torque limit.
    pub(super) fn model(&self) -> Result<(Model, Option<f64>)> {
        let kind = *self.agents.model.get_ref();
        match (kind, &self.car) {
            (ModelKind::CarLike, None) => {
                return Err(err(
                    "car",
                    Some(self.agents.model.span()),
                    "car-like vehicles need a [car] section with wheelbase, phi_max, \
                     phi_rate_max, steer_lag",
                ));
            }
            (ModelKind::CarLike, Some(c)) => {
                if self.plant.is_some() {
                    return Err(err(
                        "plant",
                        None,
                        "car-like vehicles take (v, w) commands; [plant] is for \
                         dynamic-unicycle vehicles",
                    ));
                }
                let params = CarParams {
                    wheelbase: positive("car.wheelbase", &c.wheelbase)?,
                    phi_max: positive("car.phi_max", &c.phi_max)?,
                    phi_rate_max: positive("car.phi_rate_max", &c.phi_rate_max)?,
                    steer_lag: positive("car.steer_lag", &c.steer_lag)?,
                };
                if params.phi_max >= std::f64::consts::FRAC_PI_2 {
                    return Err(err(
                        "car.phi_max",
                        Some(c.phi_max.span()),
                        format!(
                            "{} must be below pi/2: tan(phi) is unbounded there",
                            params.phi_max
                        ),
                    ));
                }
                return Ok((Model::CarLike(params), None));
            }
            (_, Some(_)) => {
                return Err(err(
                    "car",
                    None,
                    format!(
                        "only car-like vehicles take a [car] section (agents.model = \"{}\")",
                        kind.as_str()
                    ),
                ));
            }
            (_, None) => {}
        }
        match (kind, &self.plant) {
            (ModelKind::DynamicUnicycle, None) => Err(err(
                "plant",
                Some(self.agents.model.span()),
                "dynamic-unicycle vehicles need a [plant] section with m, inertia, r1, r2, b",
            )),
            (ModelKind::DynamicUnicycle, Some(p)) => {
                let params = DynamicParams {
                    m: positive("plant.m", &p.m)?,
                    inertia: positive("plant.inertia", &p.inertia)?,
                    r1: positive("plant.r1", &p.r1)?,
                    r2: positive("plant.r2", &p.r2)?,
                    b: positive("plant.b", &p.b)?,
                };
                let limit = p
                    .torque_limit
                    .as_ref()
                    .map(|v| positive("plant.torque_limit", v))
                    .transpose()?;
                Ok((Model::DynamicUnicycle(params), limit))
            }
            (_, Some(_)) => Err(err(
                "plant",
                None,
                format!(
                    "only dynamic-unicycle vehicles take a [plant] section \
                     (agents.model = \"{}\")",
                    kind.as_str()
                ),
            )),
            (ModelKind::SingleIntegrator, None) => Ok((Model::SingleIntegrator, None)),
            (ModelKind::DoubleIntegrator, None) => Ok((Model::DoubleIntegrator, None)),
            (ModelKind::Unicycle, None) => Ok((Model::Unicycle, None)),
            // Answered with [car] above; kept total rather than panicking.
            (ModelKind::CarLike, None) => Err(err("car", None, "car-like vehicles need [car]")),
        }
    }

    /// `agents.v_max`, `agents.w_max`: clipped by the plant, only where the input is
    /// `(v, w)`; a dynamic unicycle's `v, w` are states, limited through its torques.
    pub(super) fn speed_limit(&self, model: &Model) -> Result<Option<SpeedLimit>> {
        let a = &self.agents;
        let (v, w) = (a.v_max.as_ref(), a.w_max.as_ref());
        let Some(first) = v.or(w) else {
            return Ok(None);
        };
        if !model.takes_velocities() {
            let key = if v.is_some() {
                "agents.v_max"
            } else {
                "agents.w_max"
            };
            return Err(err(
                key,
                Some(first.span()),
                format!(
                    "a speed limit clips the (v, w) command of unicycles and cars; \
                     {} vehicles take {} (use plant.torque_limit for a dynamic unicycle)",
                    self.agents.model.get_ref().as_str(),
                    model.input_names().join(", ")
                ),
            ));
        }
        let limit =
            |key, x: Option<&Spanned<f64>>| x.map_or(Ok(f64::INFINITY), |x| positive(key, x));
        Ok(Some(SpeedLimit {
            v_max: limit("agents.v_max", v)?,
            w_max: limit("agents.w_max", w)?,
        }))
    }

    /// The plant's parameters as written (unchecked beyond what `model()` did).
    pub(super) fn plant_truth(&self) -> Option<DynamicParams> {
        self.plant.as_ref().map(|p| DynamicParams {
            m: *p.m.get_ref(),
            inertia: *p.inertia.get_ref(),
            r1: *p.r1.get_ref(),
            r2: *p.r2.get_ref(),
            b: *p.b.get_ref(),
        })
    }

    /// A car's start steering angles lie within `car.phi_max`.
    pub(super) fn check_steering(&self, model: &Model, initial: &[State]) -> Result<()> {
        if let Model::CarLike(car) = model
            && let Some(j) = initial.iter().position(|x| x[3].abs() > car.phi_max)
        {
            return Err(err(
                "agents.initial",
                Some(self.agents.initial.span()),
                format!(
                    "vehicle {}'s steering angle phi = {} is outside car.phi_max = {}",
                    j + 1,
                    initial[j][3],
                    car.phi_max
                ),
            ));
        }
        Ok(())
    }
}

pub(super) fn vehicle_count(a: &Agents) -> Result<usize> {
    let count = *a.count.get_ref();
    let span = Some(a.count.span());
    if count == 0 {
        return Err(err("agents.count", span, "needs at least one vehicle"));
    }
    if count > MAX_VEHICLES {
        return Err(err(
            "agents.count",
            span,
            format!(
                "{count} vehicles is more than the {MAX_VEHICLES} supported (the IPC \
                 messages have room for {MAX_VEHICLES})"
            ),
        ));
    }
    let n = a.initial.get_ref().len();
    if n != count {
        return Err(err(
            "agents.initial",
            Some(a.initial.span()),
            format!("{n} start states for agents.count = {count}: give one per vehicle"),
        ));
    }
    Ok(count)
}

pub(super) fn initial_states(a: &Agents, count: usize) -> Result<Vec<State>> {
    let kind = *a.model.get_ref();
    let names = kind.state_names();
    let mut out = Vec::with_capacity(count);
    for (i, v) in a.initial.get_ref().iter().enumerate() {
        let key = format!("agents.initial[{i}]");
        let values = v.get_ref();
        if values.len() > names.len() {
            return Err(err(
                key,
                Some(v.span()),
                format!(
                    "{} values, but a {} state has {} ([{}])",
                    values.len(),
                    kind.as_str(),
                    names.len(),
                    names.join(", ")
                ),
            ));
        }
        let mut state: State = [0.0; 5];
        for (j, x) in values.iter().enumerate() {
            if !x.is_finite() {
                return Err(err(
                    key,
                    Some(v.span()),
                    format!("{} = {x} is not a finite number", names[j]),
                ));
            }
            state[j] = *x;
        }
        out.push(state);
    }
    Ok(out)
}

pub(super) fn offsets(a: &Agents, count: usize) -> Result<Vec<[f64; 2]>> {
    let kind = *a.model.get_ref();
    match &a.formation {
        None => Ok(vec![[0.0, 0.0]; count]),
        Some(_) if !kind.is_vehicle() => Err(err(
            "agents.formation",
            None,
            format!(
                "{} agents take no formation (offsets are for planar vehicles)",
                kind.as_str()
            ),
        )),
        Some(Formation::Polygon(p)) => {
            let radius = non_negative("agents.formation.polygon.radius", &p.radius)?;
            let phase = finite("agents.formation.polygon.phase", &p.phase)?;
            Ok(polygon(count, radius, phase))
        }
        Some(Formation::Offsets(list)) => {
            let n = list.get_ref().len();
            if n != count {
                return Err(err(
                    "agents.formation.offsets",
                    Some(list.span()),
                    format!("{n} offsets for agents.count = {count}: give one per vehicle"),
                ));
            }
            list.get_ref()
                .iter()
                .enumerate()
                .map(|(i, o)| {
                    pair(
                        &format!("agents.formation.offsets[{i}]"),
                        o,
                        |_| true,
                        "finite",
                    )
                })
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn polygon_matches_the_definition() {
        let p = polygon(4, 0.5, FRAC_PI_2 / 2.0);
        let h = 0.5 * std::f64::consts::FRAC_1_SQRT_2;
        for (got, want) in p.iter().zip([[h, h], [-h, h], [-h, -h], [h, -h]]) {
            assert!((got[0] - want[0]).abs() < 1e-15 && (got[1] - want[1]).abs() < 1e-15);
        }
        let p = polygon(5, 0.5, FRAC_PI_2);
        assert!(p[0][0].abs() < 1e-15 && (p[0][1] - 0.5).abs() < 1e-15);
    }
}
