//! `[leader]`: the virtual leader's trajectory, with the keys its kind takes, and
//! whether it suits the followers (a scalar leader for scalar agents, a planar one for
//! vehicles).

use cohort_leader::Trajectory;
use serde_spanned::Spanned;

use super::check::{Result, err, finite, only_keys_of, pair, required};
use crate::schema::{Leader, LeaderKind, Scenario};

impl Scenario {
    pub(super) fn trajectory(&self) -> Result<Trajectory> {
        let l: &Leader = &self.leader;
        let kind = l.kind.get_ref().as_str();
        let kspan = l.kind.span();
        only_keys_of("leader", kind, &l.present())?;
        let num = |name: &str, v: &Option<Spanned<f64>>| -> Result<f64> {
            finite(
                &format!("leader.{name}"),
                required("leader", name, v, kind, &kspan)?,
            )
        };
        let point = |name: &str, v: &Option<Spanned<[f64; 2]>>| -> Result<[f64; 2]> {
            v.as_ref().map_or(Ok([0.0, 0.0]), |v| {
                pair(&format!("leader.{name}"), v, |_| true, "finite")
            })
        };
        let opt = |name: &str, v: &Option<Spanned<f64>>| -> Result<f64> {
            v.as_ref()
                .map_or(Ok(0.0), |v| finite(&format!("leader.{name}"), v))
        };
        let trajectory = match l.kind.get_ref() {
            LeaderKind::Circle => Trajectory::Circle {
                center: point("center", &l.center)?,
                radius: num("radius", &l.radius)?,
                omega: num("omega", &l.omega)?,
            },
            LeaderKind::Line => Trajectory::Line {
                start: point("start", &l.start)?,
                heading: opt("heading", &l.heading)?,
                speed: num("speed", &l.speed)?,
            },
            LeaderKind::FigureEight => Trajectory::FigureEight {
                center: point("center", &l.center)?,
                a: num("a", &l.a)?,
                b: num("b", &l.b)?,
                omega: num("omega", &l.omega)?,
            },
            LeaderKind::Sinusoid => Trajectory::Sinusoid {
                start: point("start", &l.start)?,
                speed: num("speed", &l.speed)?,
                amplitude: num("amplitude", &l.amplitude)?,
                omega: num("omega", &l.omega)?,
            },
            LeaderKind::Harmonic => Trajectory::Harmonic {
                a_sin: opt("a_sin", &l.a_sin)?,
                a_cos: opt("a_cos", &l.a_cos)?,
                omega: num("omega", &l.omega)?,
            },
        };
        trajectory.validate().map_err(|e| {
            let cohort_leader::TrajectoryError::BadParameter { param, .. } = &e;
            // "center x" -> leader.center
            let name = param.split(' ').next().unwrap_or(param);
            let span = l
                .present()
                .into_iter()
                .find(|(k, _)| *k == name)
                .and_then(|(_, s)| s);
            err(format!("leader.{name}"), span, e.to_string())
        })?;
        Ok(trajectory)
    }

    /// A scalar leader for scalar agents (Ch. 3), a planar one for vehicles.
    pub(super) fn check_leader_fits(&self, trajectory: &Trajectory) -> Result<()> {
        let kind = *self.agents.model.get_ref();
        if trajectory.is_scalar() == kind.is_vehicle() {
            let lk = self.leader.kind.get_ref().as_str();
            let message = if kind.is_vehicle() {
                format!(
                    "a {lk} leader is scalar (Ch. 3); {} vehicles need a planar leader: \
                     circle, line, figure-eight or sinusoid",
                    kind.as_str()
                )
            } else {
                format!(
                    "a {lk} leader is planar; {} agents need the scalar leader `harmonic`",
                    kind.as_str()
                )
            };
            return Err(err("leader.kind", Some(self.leader.kind.span()), message));
        }
        Ok(())
    }
}
