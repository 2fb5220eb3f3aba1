//! Scheduled runtime changes: what happened to a live run from outside, by the tick it
//! took effect, as `events.csv` logs it. The in-process engine plays a [`Script`]
//! (`run_in_process_script`) to replay a run of the processes engine exactly:
//!
//! * `command` (`cohort link` / `cohort vehicle`) and `vehicle-lost` (the launcher saw a
//!   vehicle's process die) are handed to [`TopologyStep::apply`] one tick before they
//!   took effect, the very call the live topology manager made;
//! * `vehicle-silent` (the recorder's event: the first tick without a command from a
//!   vehicle whose process died) marks the vehicle as gone for the plant and the recorder
//!   from that tick on, as the processes saw it: its controller stops (its last command
//!   and broadcast are held, the plant applies `on_disable`), possibly some ticks before
//!   the topology manager heard of the death.

use crate::{Event, Model, RuntimeChange, TopologyCommand, TopologyStep};

/// The `events.csv` kind of a vehicle whose commands stopped (its process died).
pub const SILENT: &str = "vehicle-silent";

/// The event the recorder (live) and the in-process engine (replay) write at the first
/// tick vehicle `j` sent no command.
pub fn silent_event(tick: u64, j: usize) -> Event {
    Event {
        tick,
        kind: SILENT,
        detail: format!("vehicle={j} last_command_tick={}", tick.saturating_sub(1)),
    }
}

/// A line of `events.csv` a script cannot take. The Display cuts the kind and detail
/// to a readable length ([`cohort_scenario::shorten`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("event {} at tick {tick}: cannot read {} ({why})", quoted(.kind), quoted(.detail))]
pub struct ScriptError {
    pub tick: u64,
    pub kind: String,
    pub detail: String,
    pub why: &'static str,
}

/// `text` in double quotes, cut to a readable length: what a message echoes of a file.
pub fn quoted(text: &str) -> String {
    format!("\"{}\"", cohort_scenario::shorten(text))
}

/// One runtime event of `events.csv`, as [`Script::add_event`] reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Logged {
    /// A change handed to the topology manager, by the tick it took effect.
    Change(u64, RuntimeChange),
    /// `(first tick without a command, vehicle)`.
    Silent(u64, usize),
}

/// Checks runtime changes against a model one at a time, in the order they were logged:
/// each change made once on a fresh topology manager (which refuses a vehicle or link
/// the scenario does not have), within the run's ticks, every silent vehicle a follower.
/// [`Script::check`] checks a whole script so; `cohort replay` checks each line of
/// `events.csv` as it reads it, to name the line.
pub struct ScriptCheck {
    topology: TopologyStep,
    ticks: u64,
    vehicles: usize,
}

impl ScriptCheck {
    pub fn new(m: &Model) -> ScriptCheck {
        ScriptCheck {
            topology: TopologyStep::new(m),
            ticks: m.ticks(),
            vehicles: m.vehicles(),
        }
    }

    /// Whether `logged` fits the model, given the changes checked before it.
    pub fn check(&mut self, logged: Logged) -> Result<(), String> {
        let ticks = self.ticks;
        match logged {
            Logged::Change(at, change) => {
                if !(1..=ticks).contains(&at) {
                    return Err(format!(
                        "at tick {at}: the run has ticks 0..={ticks}, and a change takes \
                         effect at one of ticks 1..={ticks}"
                    ));
                }
                self.topology
                    .apply(at - 1, change)
                    .map_err(|e| format!("at tick {at}: {e}"))
            }
            Logged::Silent(at, j) => {
                if at > ticks {
                    Err(format!(
                        "at tick {at}: the run has ticks 0..={ticks}, and a vehicle falls \
                         silent at one of them"
                    ))
                } else if j == 0 || j > self.vehicles {
                    Err(format!(
                        "at tick {at}: vehicle {j} does not exist; followers are 1..={}",
                        self.vehicles
                    ))
                } else {
                    Ok(())
                }
            }
        }
    }
}

/// Runtime changes by the tick they took effect.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Script {
    /// `(effective tick, change)`, in the order they were logged.
    changes: Vec<(u64, RuntimeChange)>,
    /// `(first tick without a command, vehicle)`.
    silent: Vec<(u64, usize)>,
}

fn number(detail: &str, key: &str) -> Option<usize> {
    detail
        .split_whitespace()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
        .and_then(|v| v.parse().ok())
}

fn link(detail: &str) -> Option<(usize, usize)> {
    let text = detail
        .split_whitespace()
        .find_map(|w| w.strip_prefix("link="))?;
    let (r, s) = text.split_once("<-")?;
    Some((r.parse().ok()?, s.parse().ok()?))
}

impl Script {
    /// Nothing changes at runtime.
    pub fn none() -> Script {
        Script::default()
    }

    pub fn is_empty(&self) -> bool {
        self.changes.is_empty() && self.silent.is_empty()
    }

    /// Change `change` took effect at tick `tick` (at least 1: a change arrives while a
    /// tick is in force).
    pub fn push(&mut self, tick: u64, change: RuntimeChange) {
        self.changes.push((tick, change));
    }

    /// Vehicle `j` sent no command from tick `tick` on.
    pub fn push_silent(&mut self, tick: u64, j: usize) {
        self.silent.push((tick, j));
    }

    /// Takes the runtime events of `events.csv` (`command`, `vehicle-lost`,
    /// `vehicle-silent`), in file order; every other kind is the run's own doing and is
    /// computed again.
    pub fn add_event(&mut self, tick: u64, kind: &str, detail: &str) -> Result<(), ScriptError> {
        if let Some(logged) = Script::read_event(tick, kind, detail)? {
            self.add(logged);
        }
        Ok(())
    }

    pub fn add(&mut self, logged: Logged) {
        match logged {
            Logged::Change(at, change) => self.push(at, change),
            Logged::Silent(at, j) => self.push_silent(at, j),
        }
    }

    /// What [`Script::add_event`] takes of one event, if anything.
    pub fn read_event(tick: u64, kind: &str, detail: &str) -> Result<Option<Logged>, ScriptError> {
        let fail = |why| ScriptError {
            tick,
            kind: kind.to_string(),
            detail: detail.to_string(),
            why,
        };
        let logged = match kind {
            "command" => {
                let command = match detail.split_whitespace().next() {
                    Some("disable") if detail.contains("vehicle=") => {
                        TopologyCommand::DisableVehicle(
                            number(detail, "vehicle").ok_or(fail("no vehicle=J"))?,
                        )
                    }
                    Some(action @ ("disable" | "enable")) => {
                        let (receiver, sender) = link(detail).ok_or(fail("no link=R<-S"))?;
                        if action == "disable" {
                            TopologyCommand::DisableLink { receiver, sender }
                        } else {
                            TopologyCommand::EnableLink { receiver, sender }
                        }
                    }
                    _ => return Err(fail("not enable or disable")),
                };
                if tick == 0 {
                    return Err(fail("a command takes effect at tick 1 at the earliest"));
                }
                Logged::Change(tick, RuntimeChange::Command(command))
            }
            "vehicle-lost" => {
                let j = number(detail, "vehicle").ok_or(fail("no vehicle=J"))?;
                if tick == 0 {
                    return Err(fail("a loss takes effect at tick 1 at the earliest"));
                }
                Logged::Change(tick, RuntimeChange::VehicleLost(j))
            }
            SILENT => Logged::Silent(tick, number(detail, "vehicle").ok_or(fail("no vehicle=J"))?),
            _ => return Ok(None),
        };
        Ok(Some(logged))
    }

    /// The changes that take effect at `tick + 1`: the topology manager received them
    /// while `tick` was in force.
    pub fn due(&self, tick: u64) -> impl Iterator<Item = RuntimeChange> + '_ {
        self.changes
            .iter()
            .filter(move |(at, _)| *at == tick + 1)
            .map(|&(_, change)| change)
    }

    /// Hands the changes that take effect at `tick + 1` to the topology manager, as the
    /// live one received them while `tick` was in force.
    pub fn apply(&self, tick: u64, topology: &mut TopologyStep) -> Result<(), crate::CommandError> {
        for change in self.due(tick) {
            topology.apply(tick, change)?;
        }
        Ok(())
    }

    /// Bit `j-1`: vehicle `j` has sent no command since some tick at or before `tick`.
    pub fn silent_at(&self, tick: u64) -> u64 {
        self.silent
            .iter()
            .filter(|(from, j)| *from <= tick && (1..=64).contains(j))
            .fold(0, |mask, (_, j)| mask | 1 << (j - 1))
    }

    /// The deaths whose one unlogged detail could matter: `(tick, j, hearers)` for a
    /// vehicle `j` that went silent at `tick` while the topology let `hearers` hear it.
    /// Whether `j`'s agent had sent its broadcast of that tick before it died is not
    /// logged; the replay takes it that it had not, and differs from the live run from
    /// that tick on if it had.
    pub fn heard_when_silenced(&self, m: &Model) -> Vec<(u64, usize, Vec<usize>)> {
        let mut out = Vec::new();
        let Some(last) = self.silent.iter().map(|&(t, _)| t).max() else {
            return out;
        };
        let mut topology = TopologyStep::new(m);
        for k in 0..=last.min(m.ticks()) {
            let (active, _) = topology.at(k);
            for &(_, j) in self.silent.iter().filter(|(t, _)| *t == k) {
                let hearers: Vec<usize> = (1..=m.vehicles())
                    .filter(|&i| i != j && active.is_alive(i) && active.link(i, j))
                    .collect();
                if active.is_alive(j) && !hearers.is_empty() {
                    out.push((k, j, hearers));
                }
            }
            // A change that does not fit is refused by `check`, before any run.
            let _ = self.apply(k, &mut topology);
        }
        out
    }

    /// Whether every change fits the model ([`ScriptCheck`]).
    pub fn check(&self, m: &Model) -> Result<(), String> {
        let mut check = ScriptCheck::new(m);
        let changes = self.changes.iter().map(|&(at, c)| Logged::Change(at, c));
        let silent = self.silent.iter().map(|&(at, j)| Logged::Silent(at, j));
        changes.chain(silent).try_for_each(|l| check.check(l))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_runtime_events_make_a_script() {
        let mut s = Script::none();
        s.add_event(4180, "command", "disable link=1<-0").unwrap();
        s.add_event(4200, "link-down", "link=1<-0 cause=command")
            .unwrap();
        s.add_event(5000, "command", "enable link=3<-1").unwrap();
        s.add_event(6000, "command", "disable vehicle=4").unwrap();
        s.add_event(7000, SILENT, &silent_event(7000, 2).detail)
            .unwrap();
        s.add_event(
            7010,
            "vehicle-lost",
            "vehicle=2 on_vehicle_loss=continue on_disable=brake",
        )
        .unwrap();
        assert_eq!(
            s.changes,
            vec![
                (
                    4180,
                    RuntimeChange::Command(TopologyCommand::DisableLink {
                        receiver: 1,
                        sender: 0
                    })
                ),
                (
                    5000,
                    RuntimeChange::Command(TopologyCommand::EnableLink {
                        receiver: 3,
                        sender: 1
                    })
                ),
                (
                    6000,
                    RuntimeChange::Command(TopologyCommand::DisableVehicle(4))
                ),
                (7010, RuntimeChange::VehicleLost(2)),
            ]
        );
        assert_eq!(s.silent_at(6999), 0);
        assert_eq!(s.silent_at(7000), 0b10);
        assert!(s.add_event(1, "command", "disable link=1-0").is_err());
        assert!(s.add_event(0, "vehicle-lost", "vehicle=2").is_err());
        assert!(s.add_event(9, "command", "toggle link=1<-0").is_err());
    }

    /// faults-vehicle-loss: 1<-0, 2<-1, 3<-1, 4<-3, 5<-4, 2<-5; nobody hears 2.
    #[test]
    fn a_death_is_flagged_when_someone_heard_the_vehicle() {
        let m = Model::load("faults-vehicle-loss").unwrap();
        let mut s = Script::none();
        s.push_silent(100, 2);
        assert_eq!(s.heard_when_silenced(&m), vec![]);
        s.push_silent(200, 1);
        assert_eq!(s.heard_when_silenced(&m), vec![(200, 1, vec![2, 3])]);
        // With 3<-1 commanded down before, only 2 heard it.
        s.push(
            150,
            RuntimeChange::Command(TopologyCommand::DisableLink {
                receiver: 3,
                sender: 1,
            }),
        );
        assert_eq!(s.heard_when_silenced(&m), vec![(200, 1, vec![2])]);
    }
}
