//! Resolution of `[faults]`: from the section as written to the topology crate's
//! [`FaultPlan`], with every semantic check naming the key (and, through the spans,
//! the file's `line:column`): links must exist in one of the scenario's graphs,
//! vehicles in `1..=count`, times and probabilities in range.

use cohort_topology::{
    FaultPlan, FaultTarget, Graph, Link, LinkLoss, LossModel, MAX_DELAY_TICKS, OnDisable,
    OnVehicleLoss, RandomFailures, Schedule, TimedFault,
};
use serde_spanned::Spanned;

use super::check::{Result, err};
use crate::schema::{Faults, OnDisableKind, OnVehicleLossKind, unplaced};

/// Every link of the scenario's graphs, sorted by receiver then sender.
pub(super) fn graph_links(graphs: &[(String, Graph)]) -> Vec<Link> {
    let mut links: Vec<Link> = graphs
        .iter()
        .flat_map(|(_, g)| g.edges())
        .map(|e| Link::new(e.receiver, e.sender))
        .collect();
    links.sort_unstable();
    links.dedup();
    links
}

/// The window the connectivity monitor uses when `faults.window` is absent: the
/// schedule's period (Thm 5.4's window for a periodic schedule), else 1 s.
pub(super) fn default_window(schedule: &Schedule) -> f64 {
    schedule.period().unwrap_or(1.0)
}

/// The context the checks need.
pub(super) struct Context<'a> {
    pub vehicles: usize,
    pub graphs: &'a [(String, Graph)],
    pub dt: f64,
}

impl Context<'_> {
    fn link(&self, key: &str, v: &Spanned<String>) -> Result<Link> {
        let text = v.get_ref();
        let link = cohort_topology::parse_link(text)
            .map_err(|e| err(key, Some(v.span()), e.to_string()))?;
        let m = self.vehicles;
        for (role, n) in [("receiver", link.receiver), ("sender", link.sender)] {
            if n > m {
                return Err(err(
                    key,
                    Some(v.span()),
                    format!(
                        "link \"{text}\" names vehicle {n} as {role}, but there are only {m} \
                         (agents.count = {m}; 0 is the leader)"
                    ),
                ));
            }
        }
        if !graph_links(self.graphs).contains(&link) {
            let names: Vec<&str> = self.graphs.iter().map(|(n, _)| n.as_str()).collect();
            return Err(err(
                key,
                Some(v.span()),
                format!(
                    "link \"{text}\" is in none of the scenario's graphs ({}), so it can never \
                     fail",
                    names.join(", ")
                ),
            ));
        }
        Ok(link)
    }
}

fn time(key: &str, v: &Spanned<f64>, positive: bool) -> Result<f64> {
    let x = *v.get_ref();
    let ok = x.is_finite() && if positive { x > 0.0 } else { x >= 0.0 };
    if ok {
        Ok(x)
    } else {
        let need = if positive { "> 0" } else { ">= 0" };
        Err(err(
            key,
            Some(v.span()),
            format!("{x}: must be finite and {need} (s)"),
        ))
    }
}

fn drop_probability(key: &str, v: &Spanned<f64>) -> Result<f64> {
    let p = *v.get_ref();
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(err(
            key,
            Some(v.span()),
            format!("{p}: a drop probability is in [0, 1]"),
        ))
    }
}

fn delay(key: &str, v: &Spanned<u64>) -> Result<u64> {
    let d = *v.get_ref();
    if d <= MAX_DELAY_TICKS {
        Ok(d)
    } else {
        Err(err(
            key,
            Some(v.span()),
            format!(
                "{d} ticks: at most {MAX_DELAY_TICKS} (every agent buffers that many \
                 broadcasts per neighbour)"
            ),
        ))
    }
}

/// Resolves `[faults]`; `None` gives the empty plan.
pub(super) fn fault_plan(f: Option<&Faults>, cx: &Context) -> Result<FaultPlan> {
    let Some(f) = f else {
        return Ok(FaultPlan::default());
    };
    let mut events = Vec::with_capacity(f.events.len());
    for (i, e) in f.events.iter().enumerate() {
        let key = format!("faults.events[{i}]");
        let at = time(&format!("{key}.at"), &e.at, false)?;
        let target = match (&e.link, &e.vehicle) {
            (Some(_), Some(v)) => {
                return Err(err(
                    format!("{key}.vehicle"),
                    Some(v.span()),
                    "an event takes either `link` or `vehicle`: write two events",
                ));
            }
            (None, None) => {
                return Err(err(
                    &key,
                    Some(e.at.span()),
                    "what fails? add `link = \"j<-i\"` (a link outage) or `vehicle = j` \
                     (a vehicle disabled)",
                ));
            }
            (Some(l), None) => FaultTarget::Link(cx.link(&format!("{key}.link"), l)?),
            (None, Some(v)) => {
                let j = *v.get_ref();
                if j == 0 || j > cx.vehicles {
                    return Err(err(
                        format!("{key}.vehicle"),
                        Some(v.span()),
                        format!(
                            "vehicle {j} does not exist: followers are 1..={} (the leader 0 \
                             cannot be disabled)",
                            cx.vehicles
                        ),
                    ));
                }
                FaultTarget::Vehicle(j)
            }
        };
        let duration = match (&e.duration, target) {
            (Some(d), FaultTarget::Vehicle(_)) => {
                return Err(err(
                    format!("{key}.duration"),
                    Some(d.span()),
                    "a disabled vehicle stays disabled: `duration` only applies to a link",
                ));
            }
            (Some(d), FaultTarget::Link(_)) => Some(time(&format!("{key}.duration"), d, true)?),
            (None, _) => None,
        };
        events.push(TimedFault {
            at,
            duration,
            target,
        });
    }

    let random = match &f.random {
        None => None,
        Some(r) => {
            let mean = |name: &str, v: &Spanned<f64>| -> Result<f64> {
                let key = format!("faults.random.{name}");
                let x = time(&key, v, true)?;
                if x < cx.dt {
                    return Err(err(
                        key,
                        Some(v.span()),
                        format!(
                            "{x} s is shorter than one step (dt = {} s): the run could not \
                             see such failures",
                            cx.dt
                        ),
                    ));
                }
                Ok(x)
            };
            let links = match &r.links {
                None => None,
                Some(list) => {
                    let mut out: Vec<Link> = Vec::with_capacity(list.get_ref().len());
                    for (i, v) in list.get_ref().iter().enumerate() {
                        let key = format!("faults.random.links[{i}]");
                        let link = cx.link(&key, v)?;
                        if let Some(j) = out.iter().position(|l| *l == link) {
                            return Err(err(
                                key,
                                Some(v.span()),
                                format!("link {link} repeats faults.random.links[{j}]"),
                            ));
                        }
                        out.push(link);
                    }
                    Some(out)
                }
            };
            Some(RandomFailures {
                mean_up: mean("mean_up", &r.mean_up)?,
                mean_down: mean("mean_down", &r.mean_down)?,
                links,
            })
        }
    };

    let loss = match &f.loss {
        None => LossModel::default(),
        Some(l) => {
            let default = LinkLoss {
                drop: l
                    .drop
                    .as_ref()
                    .map_or(Ok(0.0), |v| drop_probability("faults.loss.drop", v))?,
                delay: l
                    .delay
                    .as_ref()
                    .map_or(Ok(0), |v| delay("faults.loss.delay", v))?,
            };
            let mut links: Vec<(Link, LinkLoss)> = Vec::with_capacity(l.links.len());
            for (i, x) in l.links.iter().enumerate() {
                let key = format!("faults.loss.links[{i}]");
                let link = cx.link(&format!("{key}.link"), &x.link)?;
                if let Some(j) = links.iter().position(|(y, _)| *y == link) {
                    return Err(err(
                        format!("{key}.link"),
                        Some(x.link.span()),
                        format!("link {link} repeats faults.loss.links[{j}]"),
                    ));
                }
                let loss = LinkLoss {
                    drop: x.drop.as_ref().map_or(Ok(default.drop), |v| {
                        drop_probability(&format!("{key}.drop"), v)
                    })?,
                    delay: x
                        .delay
                        .as_ref()
                        .map_or(Ok(default.delay), |v| delay(&format!("{key}.delay"), v))?,
                };
                links.push((link, loss));
            }
            LossModel { default, links }
        }
    };

    let window = f
        .window
        .as_ref()
        .map(|v| time("faults.window", v, true))
        .transpose()?;
    let plan = FaultPlan {
        events,
        random,
        loss,
        on_disable: match f.on_disable.as_ref().map(|v| *v.get_ref()) {
            Some(OnDisableKind::Hold) => OnDisable::Hold,
            Some(OnDisableKind::Brake) | None => OnDisable::Brake,
        },
        on_vehicle_loss: match f.on_vehicle_loss.as_ref().map(|v| *v.get_ref()) {
            Some(OnVehicleLossKind::Continue) => OnVehicleLoss::Continue,
            Some(OnVehicleLossKind::Abort) | None => OnVehicleLoss::Abort,
        },
        window,
    };
    // The checks above should make this unreachable; a message beats a panic.
    plan.validate(cx.vehicles, &graph_links(cx.graphs))
        .map_err(|e| err("faults", None, e.to_string()))?;
    Ok(plan)
}

/// `[faults]` with its defaults written out, for the run folder's `scenario.toml`.
/// The window is left as written: its default is a rule (the schedule's period), and
/// writing the value out would freeze it against an edit of the schedule.
pub(super) fn normalized(f: &Faults) -> Faults {
    let mut f = f.clone();
    f.on_disable = f.on_disable.take().or(Some(unplaced(OnDisableKind::Brake)));
    f.on_vehicle_loss = f
        .on_vehicle_loss
        .take()
        .or(Some(unplaced(OnVehicleLossKind::Abort)));
    if let Some(l) = &mut f.loss {
        l.drop = l.drop.take().or(Some(unplaced(0.0)));
        l.delay = l.delay.take().or(Some(unplaced(0)));
    }
    f
}
