//! What `cohort validate` prints: the overview lines (agents, law, timing, leader,
//! check, faults), the schedule, leader and law in words, and the text report of
//! [`Analysis`].

use std::fmt;

use cohort_agents::{LawSpec, TorqueLaw};
use cohort_leader::Trajectory;
use cohort_topology::{FaultPlan, FaultTarget, GraphReport, OnDisable, OnVehicleLoss, Schedule};

use super::{Analysis, Severity, ids, round_sig};
use crate::resolve::Resolved;
use crate::schema::Expect;

pub(super) fn describe_faults(plan: &FaultPlan, window: f64) -> Option<String> {
    if plan.is_empty() && !plan.can_lose_vehicles() {
        return None;
    }
    let mut parts: Vec<String> = Vec::new();
    for e in &plan.events {
        parts.push(match (e.target, e.duration) {
            (FaultTarget::Link(l), Some(d)) => {
                format!("link {l} down on [{}, {}) s", e.at, e.at + d)
            }
            (FaultTarget::Link(l), None) => format!("link {l} down from {} s", e.at),
            (FaultTarget::Vehicle(j), _) => format!("vehicle {j} disabled from {} s", e.at),
        });
    }
    if let Some(rf) = &plan.random {
        let which = match &rf.links {
            None => "every link".to_owned(),
            Some(l) => {
                let l: Vec<String> = l.iter().map(ToString::to_string).collect();
                format!("links {}", l.join(", "))
            }
        };
        parts.push(format!(
            "random failures of {which}: mean up {} s, mean down {} s (each up {:.1}% of the time)",
            rf.mean_up,
            rf.mean_down,
            100.0 * rf.availability()
        ));
    }
    if !plan.loss.is_lossless() {
        let d = plan.loss.default;
        let mut text = format!("loss: drop {}, delay {} ticks", d.drop, d.delay);
        for (l, x) in &plan.loss.links {
            text.push_str(&format!("; {l}: drop {}, delay {}", x.drop, x.delay));
        }
        parts.push(text);
    }
    let on_disable = match plan.on_disable {
        OnDisable::Hold => "hold",
        OnDisable::Brake => "brake",
    };
    let on_loss = match plan.on_vehicle_loss {
        OnVehicleLoss::Abort => "abort",
        OnVehicleLoss::Continue => "continue",
    };
    parts.push(format!(
        "disabled vehicles {on_disable}, on vehicle loss {on_loss}, connectivity window {window} s"
    ));
    Some(parts.join("; "))
}

pub(super) fn describe_schedule(s: &Schedule, name_of: &dyn Fn(usize) -> String) -> String {
    match s {
        Schedule::Fixed(g) => format!("fixed: {}", name_of(*g)),
        Schedule::RoundRule {
            negative,
            otherwise,
        } => format!(
            "round-rule: {} when t - round(t) < 0, else {} (a switch every 0.5 s)",
            name_of(*negative),
            name_of(*otherwise)
        ),
        Schedule::Periodic { period, sequence } => {
            let names: Vec<String> = sequence.iter().map(|&g| name_of(g)).collect();
            format!(
                "periodic: {} every {period} s, each for {} s",
                names.join(", "),
                period / sequence.len().max(1) as f64
            )
        }
        Schedule::Intervals {
            intervals,
            otherwise,
        } => {
            let parts: Vec<String> = intervals
                .iter()
                .map(|i| format!("{} on [{}, {})", name_of(i.graph), i.from, i.to))
                .collect();
            format!(
                "intervals: {}; otherwise {}",
                parts.join(", "),
                name_of(*otherwise)
            )
        }
    }
}

fn describe_leader(t: &Trajectory) -> String {
    match t {
        Trajectory::Circle {
            center,
            radius,
            omega,
        } => format!(
            "circle: center ({}, {}), radius {radius} m, omega {omega} rad/s",
            center[0], center[1]
        ),
        Trajectory::Line {
            start,
            heading,
            speed,
        } => format!(
            "line: from ({}, {}), heading {heading} rad, speed {speed} m/s",
            start[0], start[1]
        ),
        Trajectory::FigureEight {
            center,
            a,
            b,
            omega,
        } => format!(
            "figure-eight: center ({}, {}), a = {a} m, b = {b} m, omega {omega} rad/s",
            center[0], center[1]
        ),
        Trajectory::Sinusoid {
            start,
            speed,
            amplitude,
            omega,
        } => format!(
            "sinusoid: from ({}, {}), speed {speed} m/s, amplitude {amplitude} m, \
             omega {omega} rad/s",
            start[0], start[1]
        ),
        Trajectory::Harmonic {
            a_sin,
            a_cos,
            omega,
        } => format!("harmonic: s0 = {a_sin} sin({omega} t) + {a_cos} cos({omega} t)"),
    }
}

fn describe_law(law: &LawSpec) -> String {
    let gains = match law {
        LawSpec::FirstOrder { p } => format!("p = {p}"),
        LawSpec::DoubleIntegrator { k1, p } => format!("k1 = {k1}, p = {p}"),
        LawSpec::SingleVehicle { k1, k2, k3 } => format!("k1 = {k1}, k2 = {k2}, k3 = {k3}"),
        LawSpec::Cascade { k2, k3, p1, p2, .. } => {
            format!("k2 = {k2}, k3 = {k3}, p1 = {p1}, p2 = {p2}")
        }
        LawSpec::Novel {
            alpha1,
            ku,
            rho1,
            rho2,
            boundary_layer,
            ..
        } => {
            let layer = if *boundary_layer > 0.0 {
                format!(", boundary layer {boundary_layer}")
            } else {
                String::new()
            };
            format!("alpha1 = {alpha1}, ku = {ku}, rho1 = {rho1}, rho2 = {rho2}{layer}")
        }
        LawSpec::LookAhead {
            distance,
            gain,
            turn_radius,
        } => {
            let floor = if *turn_radius > 0.0 {
                format!(", turning radius {turn_radius:.3} m")
            } else {
                String::new()
            };
            format!("L = {distance} m, gamma = {gain}{floor}")
        }
    };
    let mut out = format!("{} ({gains})", law.name());
    if let Some(t) = law.torque() {
        let kind = match t.law {
            TorqueLaw::Exact => "exact".to_owned(),
            TorqueLaw::Robust {
                beta,
                boundary_layer,
            } => format!(
                "robust, beta = ({}, {}), boundary layer {boundary_layer}",
                beta[0], beta[1]
            ),
            TorqueLaw::Adaptive { gamma, projection } => format!(
                "adaptive, gamma = ({}, {}), projection [{}, {}]",
                gamma[0], gamma[1], projection[0], projection[1]
            ),
        };
        let eta = match t.eta_derivative {
            cohort_agents::EtaDerivative::Analytic => "analytic eta'".to_owned(),
            cohort_agents::EtaDerivative::Filter { wf } => format!("command filter wf = {wf}"),
        };
        out.push_str(&format!(
            " + torque {kind}, k = {}, nominal m = {}, I = {}, {eta}",
            t.k, t.nominal.m, t.nominal.inertia
        ));
    }
    out
}

pub(super) fn overview(r: &Resolved) -> Vec<(String, String)> {
    let mut lines = vec![(
        "scenario".to_owned(),
        if r.description.is_empty() {
            r.name.clone()
        } else {
            format!("{}: {}", r.name, r.description)
        },
    )];
    if let Some(t) = &r.thesis {
        lines.push(("thesis".to_owned(), t.clone()));
    }
    let model = r.model.name().replace('_', "-");
    let mut agents = format!(
        "{} {model}{}",
        r.vehicles,
        if r.vehicles == 1 { "" } else { "s" }
    );
    if let cohort_plant::Model::DynamicUnicycle(p) = &r.model {
        agents.push_str(&format!(
            " (m = {}, I = {}, r1 = {}, r2 = {}, b = {})",
            p.m, p.inertia, p.r1, p.r2, p.b
        ));
    }
    if let cohort_plant::Model::CarLike(c) = &r.model {
        agents.push_str(&format!(
            " (l = {}, |phi| <= {}, |phi'| <= {}, steering lag {} s)",
            c.wheelbase, c.phi_max, c.phi_rate_max, c.steer_lag
        ));
    }
    if let Some(l) = r.torque_limit {
        agents.push_str(&format!(", |tau| <= {l}"));
    }
    if let Some(l) = r.speed_limit {
        for (what, max) in [("v", l.v_max), ("w", l.w_max)] {
            if max.is_finite() {
                agents.push_str(&format!(", |{what}| <= {max}"));
            }
        }
    }
    lines.push(("agents".to_owned(), agents));
    lines.push(("law".to_owned(), describe_law(&r.law)));
    lines.push((
        "timing".to_owned(),
        format!(
            "dt = {} s, duration = {} s ({} ticks), record every {}",
            r.dt,
            r.duration,
            r.ticks,
            if r.record_every == 1 {
                "tick".to_owned()
            } else {
                format!("{} ticks", r.record_every)
            }
        ),
    ));
    lines.push(("leader".to_owned(), describe_leader(&r.trajectory)));
    let mut check = format!("position error {} {} m", comparison(r.expect), r.tolerance);
    if let Some(h) = r.heading_tolerance {
        check.push_str(&format!(", heading error {} {h} rad", comparison(r.expect)));
    }
    match r.settle_time {
        Some(t) if t >= r.duration => check.push_str(&format!(" at t = {t} s")),
        Some(t) => check.push_str(&format!(" from t = {t} s on")),
        None => check.push_str(" (reported, not required)"),
    }
    if r.expect == Expect::NoConvergence {
        check.push_str(" (negative control)");
    }
    lines.push(("check".to_owned(), check));
    if let Some(f) = describe_faults(&r.faults, r.connectivity_window()) {
        lines.push(("faults".to_owned(), f));
    }
    lines
}

fn comparison(e: Expect) -> &'static str {
    match e {
        Expect::Converge => "<",
        Expect::NoConvergence => ">",
    }
}

const LABEL: usize = 10;

fn eig_text(rep: &GraphReport) -> String {
    let eig: Vec<String> = rep
        .eigenvalues
        .iter()
        .map(|z| {
            // Defective eigenvalues come out with imaginary noise; print what is real
            // to the shown precision as real.
            if z.im.abs() < 5e-5 {
                format!("{:.4}", z.re)
            } else {
                format!("{:.4}{:+.4}i", z.re, z.im)
            }
        })
        .collect();
    eig.join(", ")
}

fn tree_text(rep: &GraphReport) -> String {
    if rep.spanning_tree {
        "yes, rooted at the leader".to_owned()
    } else {
        format!("no: unreachable from the leader: {}", ids(&rep.unreachable))
    }
}

fn write_graph(f: &mut fmt::Formatter<'_>, label: &str, rep: &GraphReport) -> fmt::Result {
    let edges: Vec<String> = rep.edges.iter().map(ToString::to_string).collect();
    let rows = [
        ("edges", edges.join(", ")),
        ("eig(H)", eig_text(rep)),
        ("min Re", format!("{:.4}", rep.min_real_eig)),
        ("tree", tree_text(rep)),
    ];
    for (i, (k, v)) in rows.iter().enumerate() {
        let first = if i == 0 { label } else { "" };
        writeln!(f, "{first:<LABEL$} {k:<8} {v}")?;
    }
    Ok(())
}

impl fmt::Display for Analysis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (k, v) in &self.overview {
            writeln!(f, "{k:<LABEL$} {v}")?;
        }
        writeln!(f)?;
        for g in &self.graphs {
            write_graph(f, &format!("graph {}", g.name), &g.report)?;
        }
        writeln!(f, "{:<LABEL$} {}", "schedule", self.schedule.description)?;
        if let Some(u) = &self.schedule.union {
            let label = format!("union of {}", self.schedule.used.join(", "));
            writeln!(f)?;
            writeln!(f, "{label}")?;
            write_graph(f, "", u)?;
        }
        if !self.gains.is_empty() {
            writeln!(f)?;
            let width = self
                .gains
                .iter()
                .map(|g| format!("{} = {}", g.key, g.value).len())
                .max()
                .unwrap_or(0);
            for (i, g) in self.gains.iter().enumerate() {
                let label = if i == 0 { "gains" } else { "" };
                let gain = format!("{} = {}", g.key, g.value);
                let verdict = if g.ok { "ok" } else { "TOO SMALL" };
                writeln!(
                    f,
                    "{label:<LABEL$} {gain:<width$}  vs sup {} = {}  {verdict}",
                    g.why,
                    round_sig(g.demand)
                )?;
            }
        }
        writeln!(f)?;
        if self.warnings.is_empty() {
            writeln!(f, "no warnings")?;
        }
        for w in &self.warnings {
            let sev = match w.severity {
                Severity::Note => "note",
                Severity::Warning => "warning",
            };
            writeln!(f, "{sev:<8} [{}] {}", w.code, w.message)?;
        }
        Ok(())
    }
}
