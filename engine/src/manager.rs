//! The topology manager's role: the single authority over which links exist and which
//! vehicles are alive at each tick (docs/runtime-control.md, "Injecting faults"). It follows
//! the scenario's switching schedule (thesis section 5.5) and fault plan, applies
//! runtime commands one tick after they arrive, and monitors whether the graph in
//! force, and its union over a sliding window, has a spanning tree rooted at the
//! leader (the condition of Thm 5.4).
//!
//! Everything is a function of (scenario, seed, tick, commands received so far): the
//! manager process and the in-process engine compute the same topologies and events.

use std::collections::VecDeque;

use cohort_topology::{
    FaultTimeline, Link, MAX_VEHICLES, OnDisable, OnVehicleLoss, unreachable_in_masks,
};

use crate::{ActiveTopology, Event, Model, all_alive};

/// A runtime command to the topology manager (`cohort link`, `cohort vehicle`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopologyCommand {
    /// Hold the link `receiver <- sender` down (sender 0: the leader) until an
    /// [`TopologyCommand::EnableLink`] for it.
    DisableLink { receiver: usize, sender: usize },
    /// Undo a [`TopologyCommand::DisableLink`]. It cannot add a link the graph in
    /// force does not have, nor lift an outage of the fault plan.
    EnableLink { receiver: usize, sender: usize },
    /// Disable vehicle `j` for the rest of the run (as a `vehicle` fault event).
    DisableVehicle(usize),
}

/// A runtime command the manager refuses (user input: never a panic).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CommandError {
    #[error("vehicle {vehicle} does not exist; followers are 1..={m}")]
    NoSuchVehicle { vehicle: usize, m: usize },
    #[error(
        "link {receiver}<-{sender} is in none of the scenario's graphs (receiver 1..={m}, sender 0..={m}, not itself)"
    )]
    NoSuchLink {
        receiver: usize,
        sender: usize,
        m: usize,
    },
}

/// A change of a live run's topology, by whatever brought it: a runtime command, or the
/// death of a vehicle's process. The topology manager process (live) and `cohort replay`
/// (from `events.csv`) both hand it to [`TopologyStep::apply`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuntimeChange {
    Command(TopologyCommand),
    /// Vehicle `j`'s process died: it counts as disabled (`vehicle-lost`).
    VehicleLost(usize),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Pending {
    Command(TopologyCommand),
    Lost(usize),
}

/// Link masks: row `j-1`, bit `i-1` for `j <- i`, and the leader links.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Masks {
    links: [u64; MAX_VEHICLES],
    leader: u64,
}

impl Masks {
    const EMPTY: Masks = Masks {
        links: [0; MAX_VEHICLES],
        leader: 0,
    };

    fn get(&self, l: Link) -> bool {
        if l.sender == 0 {
            self.leader >> (l.receiver - 1) & 1 == 1
        } else {
            self.links[l.receiver - 1] >> (l.sender - 1) & 1 == 1
        }
    }

    fn set(&mut self, l: Link, on: bool) {
        let (word, bit) = if l.sender == 0 {
            (&mut self.leader, l.receiver - 1)
        } else {
            (&mut self.links[l.receiver - 1], l.sender - 1)
        };
        if on {
            *word |= 1 << bit;
        } else {
            *word &= !(1 << bit);
        }
    }

    fn or(&mut self, o: &Masks) {
        for (a, b) in self.links.iter_mut().zip(&o.links) {
            *a |= b;
        }
        self.leader |= o.leader;
    }

    fn of(t: &ActiveTopology) -> Masks {
        Masks {
            links: t.links,
            leader: t.leader_links,
        }
    }
}

fn ids(mask: u64) -> String {
    let v: Vec<String> = (1..=64)
        .filter(|j| mask >> (j - 1) & 1 == 1)
        .map(|j: usize| j.to_string())
        .collect();
    v.join(",")
}

/// Whether the graph in force, and the union of the graphs in force over the last
/// `width` ticks, have a spanning tree rooted at the leader over the alive vehicles.
#[derive(Debug, Clone)]
struct ConnectivityMonitor {
    width: u64,
    window_s: f64,
    /// `(first tick, masks)` of every distinct topology in the window, oldest first.
    history: VecDeque<(u64, Masks)>,
    union: Masks,
    last: Option<(u64, u64)>,
    /// The alive mask `last` was found for, since the window last changed: the same
    /// masks give the same verdicts, which are then not searched for again every tick.
    checked: Option<u64>,
}

impl ConnectivityMonitor {
    fn new(window_s: f64, dt: f64) -> Self {
        ConnectivityMonitor {
            width: ((window_s / dt).round() as u64).max(1),
            window_s,
            history: VecDeque::new(),
            union: Masks::EMPTY,
            last: None,
            checked: None,
        }
    }

    /// Tick `k`'s topology; the event when either verdict changed (and at the start).
    fn update(&mut self, tick: u64, active: &ActiveTopology) -> Option<Event> {
        let now = Masks::of(active);
        let mut changed = false;
        if self.history.back().is_none_or(|(_, m)| *m != now) {
            self.history.push_back((tick, now));
            changed = true;
        }
        // The window is ticks (tick - width, tick]; an entry has left it once its
        // successor started at or before the window's first tick.
        let first = (tick + 1).saturating_sub(self.width);
        while self.history.len() >= 2 && self.history[1].0 <= first {
            self.history.pop_front();
            changed = true;
        }
        if changed {
            self.union = Masks::EMPTY;
            for (_, m) in &self.history {
                self.union.or(m);
            }
        }
        if !changed && self.checked == Some(active.alive) {
            return None;
        }
        self.checked = Some(active.alive);
        let cut = unreachable_in_masks(&now.links, now.leader, active.alive);
        let union_cut = unreachable_in_masks(&self.union.links, self.union.leader, active.alive);
        if self.last == Some((cut, union_cut)) {
            return None;
        }
        // A change of the cut-off set alone is reported too: which vehicles are
        // cut off is what a reader of events.csv wants to know.
        self.last = Some((cut, union_cut));
        let mut detail = format!(
            "spanning_tree={} union_spanning_tree={} window={}s",
            cut == 0,
            union_cut == 0,
            self.window_s
        );
        if cut != 0 {
            detail.push_str(&format!(" unreachable={}", ids(cut)));
        }
        if union_cut != 0 {
            detail.push_str(&format!(" union_unreachable={}", ids(union_cut)));
        }
        Some(Event {
            tick,
            kind: "connectivity",
            detail,
        })
    }
}

/// The topology manager: the single authority over which links exist at each tick.
#[derive(Debug, Clone)]
pub struct TopologyStep {
    schedule: cohort_topology::Schedule,
    /// Per graph: its full link mask and leader mask.
    masks: Vec<Masks>,
    spanning: Vec<bool>,
    names: Vec<String>,
    m: usize,
    dt: f64,
    all_alive: u64,
    /// The links of the scenario's graphs, the only ones commands may name.
    links: Vec<Link>,
    timeline: FaultTimeline,
    on_disable: OnDisable,
    on_vehicle_loss: OnVehicleLoss,
    /// Runtime commands and vehicle losses, with the tick they take effect.
    pending: Vec<(u64, Pending)>,
    commanded: Masks,
    commanded_vehicles: u64,
    lost_vehicles: u64,
    /// The failed links and disabled vehicles of the previous tick (for the events).
    failed: Masks,
    disabled: u64,
    monitor: ConnectivityMonitor,
    current: Option<ActiveTopology>,
}

impl TopologyStep {
    pub fn new(m: &Model) -> Self {
        let r = &m.r;
        let links = r.links();
        TopologyStep {
            schedule: r.schedule.clone(),
            masks: r.graphs.iter().map(|(_, g)| graph_masks(g)).collect(),
            spanning: r
                .graphs
                .iter()
                .map(|(_, g)| g.has_spanning_tree_from_leader())
                .collect(),
            names: r.graphs.iter().map(|(n, _)| n.clone()).collect(),
            m: r.vehicles,
            dt: r.dt,
            all_alive: all_alive(r.vehicles),
            timeline: FaultTimeline::new(&r.faults, &links, r.seed, r.duration),
            links,
            on_disable: r.faults.on_disable,
            on_vehicle_loss: r.faults.on_vehicle_loss,
            pending: Vec::new(),
            commanded: Masks::EMPTY,
            commanded_vehicles: 0,
            lost_vehicles: 0,
            failed: Masks::EMPTY,
            disabled: 0,
            monitor: ConnectivityMonitor::new(r.connectivity_window(), r.dt),
            current: None,
        }
    }

    /// What the launcher does when a vehicle's process dies.
    pub fn on_vehicle_loss(&self) -> OnVehicleLoss {
        self.on_vehicle_loss
    }

    /// The fault plan laid out in time (random failures drawn from the seed).
    pub fn timeline(&self) -> &FaultTimeline {
        &self.timeline
    }

    /// The one entry point of runtime control, for the live topology manager and for a
    /// replay alike: `change` arrives while tick `tick` is in force (the last tick
    /// already published) and takes effect at `tick + 1`, where it is logged.
    pub fn apply(&mut self, tick: u64, change: RuntimeChange) -> Result<(), CommandError> {
        match change {
            RuntimeChange::Command(c) => self.command(tick, c),
            RuntimeChange::VehicleLost(j) => self.vehicle_lost(tick, j).map(|_| ()),
        }
    }

    /// A runtime command received while tick `tick` is in force: it takes effect at
    /// tick `tick + 1` and is logged (kind `command`) with that tick.
    pub fn command(&mut self, tick: u64, command: TopologyCommand) -> Result<(), CommandError> {
        match command {
            TopologyCommand::DisableLink { receiver, sender }
            | TopologyCommand::EnableLink { receiver, sender } => {
                if !self.links.contains(&Link::new(receiver, sender)) {
                    return Err(CommandError::NoSuchLink {
                        receiver,
                        sender,
                        m: self.m,
                    });
                }
            }
            TopologyCommand::DisableVehicle(j) => self.check_vehicle(j)?,
        }
        self.pending.push((tick + 1, Pending::Command(command)));
        Ok(())
    }

    /// Vehicle `j`'s process died while tick `tick` was in force: from tick `tick + 1`
    /// on it counts as disabled (kind `vehicle-lost` in events.csv). Returns what the
    /// scenario says the launcher should do about it.
    pub fn vehicle_lost(&mut self, tick: u64, j: usize) -> Result<OnVehicleLoss, CommandError> {
        self.check_vehicle(j)?;
        self.pending.push((tick + 1, Pending::Lost(j)));
        Ok(self.on_vehicle_loss)
    }

    fn check_vehicle(&self, j: usize) -> Result<(), CommandError> {
        if j == 0 || j > self.m {
            Err(CommandError::NoSuchVehicle {
                vehicle: j,
                m: self.m,
            })
        } else {
            Ok(())
        }
    }

    /// The topology in force at tick `k`, and what changed since the previous call:
    /// runtime commands (`command`), link faults (`link-down`, `link-up`), vehicles
    /// (`vehicle-disabled`, `vehicle-lost`), graph switches (`switch`) and the verdict
    /// of the connectivity monitor (`connectivity`). Call once per tick, in order.
    pub fn at(&mut self, tick: u64) -> (ActiveTopology, Vec<Event>) {
        let t = tick as f64 * self.dt;
        let mut events = Vec::new();

        // Runtime commands due at this tick, in the order they came.
        if !self.pending.is_empty() {
            let (due, later): (Vec<_>, Vec<_>) =
                self.pending.iter().partition(|&&(at, _)| at <= tick);
            self.pending = later;
            for (_, p) in due {
                match p {
                    Pending::Command(c) => {
                        let detail = match c {
                            TopologyCommand::DisableLink { receiver, sender } => {
                                self.commanded.set(Link::new(receiver, sender), true);
                                format!("disable link={receiver}<-{sender}")
                            }
                            TopologyCommand::EnableLink { receiver, sender } => {
                                self.commanded.set(Link::new(receiver, sender), false);
                                format!("enable link={receiver}<-{sender}")
                            }
                            TopologyCommand::DisableVehicle(j) => {
                                self.commanded_vehicles |= 1 << (j - 1);
                                format!("disable vehicle={j}")
                            }
                        };
                        events.push(Event {
                            tick,
                            kind: "command",
                            detail,
                        });
                    }
                    Pending::Lost(j) => self.lost_vehicles |= 1 << (j - 1),
                }
            }
        }

        // Link faults: the plan's outages and the commanded ones.
        let mut failed = self.commanded;
        for (i, lo) in self.timeline.links().iter().enumerate() {
            if self.timeline.link_down(i, t).any() {
                failed.set(lo.link, true);
            }
        }
        if failed != self.failed {
            for &link in &self.links {
                let (was, is) = (self.failed.get(link), failed.get(link));
                if was == is {
                    continue;
                }
                let detail = if is {
                    let mut causes = Vec::new();
                    if let Some(i) = self.timeline.links().iter().position(|l| l.link == link) {
                        let why = self.timeline.link_down(i, t);
                        if why.event {
                            causes.push("event");
                        }
                        if why.random {
                            causes.push("random");
                        }
                    }
                    if self.commanded.get(link) {
                        causes.push("command");
                    }
                    format!("link={link} cause={}", causes.join("+"))
                } else {
                    format!("link={link}")
                };
                events.push(Event {
                    tick,
                    kind: if is { "link-down" } else { "link-up" },
                    detail,
                });
            }
            self.failed = failed;
        }

        // Vehicles: disabled by the plan or a command, or lost with their process.
        let planned = self.timeline.disabled_at(t);
        let disabled = (planned | self.commanded_vehicles | self.lost_vehicles) & self.all_alive;
        for j in (1..=self.m).filter(|j| (disabled & !self.disabled) >> (j - 1) & 1 == 1) {
            let bit = 1u64 << (j - 1);
            let on_disable = match self.on_disable {
                OnDisable::Hold => "hold",
                OnDisable::Brake => "brake",
            };
            let (kind, detail) = if (planned | self.commanded_vehicles) & bit == 0 {
                let policy = match self.on_vehicle_loss {
                    OnVehicleLoss::Abort => "abort",
                    OnVehicleLoss::Continue => "continue",
                };
                (
                    "vehicle-lost",
                    format!("vehicle={j} on_vehicle_loss={policy} on_disable={on_disable}"),
                )
            } else {
                let cause = if planned & bit != 0 {
                    "event"
                } else {
                    "command"
                };
                (
                    "vehicle-disabled",
                    format!("vehicle={j} cause={cause} on_disable={on_disable}"),
                )
            };
            events.push(Event { tick, kind, detail });
        }
        self.disabled = disabled;

        // The schedule's graph, less the failed links.
        let graph = self.schedule.graph_at(t);
        let g = &self.masks[graph];
        let mut links = [0u64; MAX_VEHICLES];
        for (l, (a, f)) in links.iter_mut().zip(g.links.iter().zip(&failed.links)) {
            *l = a & !f;
        }
        let leader_links = g.leader & !failed.leader;
        let alive = self.all_alive & !disabled;
        let epoch = match self.current {
            Some(c)
                if c.graph == graph as u32
                    && c.links == links
                    && c.leader_links == leader_links
                    && c.alive == alive =>
            {
                c.epoch
            }
            previous => previous.map_or(0, |c| c.epoch + 1),
        };
        if self.current.is_none_or(|c| c.graph != graph as u32) {
            events.push(Event {
                tick,
                kind: "switch",
                detail: format!(
                    "graph={} spanning_tree={}",
                    self.names[graph], self.spanning[graph]
                ),
            });
        }
        let active = ActiveTopology {
            graph: graph as u32,
            epoch,
            links,
            leader_links,
            alive,
        };
        self.current = Some(active);
        events.extend(self.monitor.update(tick, &active));
        (active, events)
    }
}

fn graph_masks(g: &cohort_topology::Graph) -> Masks {
    let mut out = Masks::EMPTY;
    for e in g.edges() {
        out.set(Link::new(e.receiver, e.sender), true);
    }
    out
}
