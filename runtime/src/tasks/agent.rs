//! The agent task: one follower's controller, one process per vehicle. It sees only what a
//! distributed agent may see: its own sensor sample, the leader's sample when it has
//! that link, and the broadcasts of the neighbours the topology lets it hear.
//!
//! Each tick: take its own `SensorSample` (its tick `k` is the tick of that state),
//! publish `Broadcast{k}` (a function of the tick-`k` state only), take the leader's
//! sample and the topology in force, gather the broadcasts of the neighbours that topology
//! lets it hear, compute the command with `AgentRole::command` (which applies the link
//! timeout and the loss model) and publish `Command{k}`. In lockstep every gather waits
//! for tick `k`; broadcasts of neighbours it cannot hear this tick are still drained, so
//! their publishers are never held by back-pressure. In realtime it runs at
//! `agent_rate`, broadcasts at its deadline and gathers a fifth of a period later
//! ([`Io::settle`]), with the newest samples.

use anyhow::Context;
use cohort_engine::{AgentRole, Model, Stamped};
use cohort_ipc::Kind;
use cohort_ipc_schema::{Broadcast, Command, LeaderSample, SensorSample, Topology, names};

use crate::control::LostWatch;
use crate::ports::{Depth, Inbox, Outbox, Ports};
use crate::task::{End, Flow, Io, Schedule, Task};
use crate::timing::LinkId;
use crate::wire::{self, CommandOut};

/// Whom agent `j` hears and who hears it: the one description of its ports that the agent
/// task opens and `cohort schema` hands a foreign agent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgentPorts {
    pub j: usize,
    /// Every sender `j` may hear in any of the scenario's graphs, ascending: one
    /// `broadcast` subscriber each.
    pub hears: Vec<usize>,
    /// Whether the leader link may ever be in force for `j`.
    pub hears_leader: bool,
    /// Every agent that may hear `j`, ascending: the wake events its broadcast notifies.
    pub heard_by: Vec<usize>,
}

/// Whom an agent's command wakes.
pub const COMMAND_WAKES: [&str; 1] = ["plant"];

impl AgentPorts {
    pub fn new(model: &Model, j: usize) -> AgentPorts {
        let role = AgentRole::new(model, j);
        AgentPorts {
            j,
            hears: role.listens_to(),
            hears_leader: role.listens_to_leader(),
            heard_by: (1..=model.vehicles())
                .filter(|&i| i != j && AgentRole::new(model, i).listens_to().contains(&j))
                .collect(),
        }
    }

    /// The wake names its broadcast notifies (`vehicle/<i>`).
    pub fn broadcast_wakes(&self) -> Vec<String> {
        self.heard_by
            .iter()
            .map(|i| format!("vehicle/{i}"))
            .collect()
    }
}

/// One neighbour this agent may hear.
struct Neighbour {
    id: usize,
    inbox: Inbox<Broadcast>,
    link: Option<LinkId>,
}

pub struct AgentTask {
    j: usize,
    model: Model,
    role: AgentRole,
    kind: u32,
    sensor: Inbox<SensorSample>,
    leader: Inbox<LeaderSample>,
    topology: Inbox<Topology>,
    neighbours: Vec<Neighbour>,
    broadcast: Outbox<Broadcast>,
    command: Outbox<Command>,
    lost: LostWatch,
    /// Realtime: the links measured (own sensor, leader).
    sensor_link: Option<LinkId>,
    leader_link: Option<LinkId>,
    /// Scratch: what the own range sensor sees this tick (from the sensor sample).
    sensed: Vec<cohort_agents::safety::Sensed>,
}

impl AgentTask {
    pub fn open(model: &Model, ports: &Ports, j: usize) -> anyhow::Result<AgentTask> {
        let m = model.vehicles();
        anyhow::ensure!(
            (1..=m).contains(&j),
            "--vehicle {j} is not a follower of this scenario (1..={m})"
        );
        let run_id = ports.run.run_id();
        let role = AgentRole::new(model, j).with_control_period(match ports.mode {
            crate::args::Mode::Lockstep => model.dt(),
            // The thesis's discrete law has a fixed step: the nominal control period,
            // not the measured one, which would only add noise.
            crate::args::Mode::Realtime => model.r.realtime.control_period(),
        });
        let plan = AgentPorts::new(model, j);
        let mut neighbours = Vec::new();
        for &i in &plan.hears {
            neighbours.push(Neighbour {
                id: i,
                inbox: ports.inbox(names::broadcast(run_id, i), Kind::Broadcast, Depth::Step)?,
                link: None,
            });
        }
        let listeners = plan.broadcast_wakes();
        let broadcast = ports
            .outbox(names::broadcast(run_id, j), Kind::Broadcast)?
            .waking(ports.wakes(listeners.iter().map(String::as_str))?);
        let command = ports
            .outbox(names::command(run_id, j), Kind::Command)?
            .waking(ports.wakes(COMMAND_WAKES)?);
        Ok(AgentTask {
            j,
            kind: wire::command_kind(model),
            sensor: ports.inbox(names::sensor(run_id, j), Kind::Sensor, Depth::Step)?,
            leader: ports.inbox(names::leader(run_id), Kind::Leader, Depth::Ahead)?,
            topology: ports.inbox(names::topology(run_id), Kind::Topology, Depth::Ahead)?,
            neighbours,
            broadcast,
            command,
            lost: LostWatch::new(ports.run)?,
            sensor_link: None,
            leader_link: None,
            sensed: Vec::new(),
            role,
            model: model.clone(),
        })
    }

    /// Realtime: the age of every sample used, and the links left out as too old.
    fn measure(&mut self, k: u64, own: &SensorSample, io: &mut Io, heard: &[usize], leader: bool) {
        let j = self.j;
        if self.sensor_link.is_none() {
            self.sensor_link = Some(io.meter.link(format!("plant -> vehicle/{j}")));
            self.leader_link = Some(io.meter.link(format!("leader -> vehicle/{j}")));
            for n in &mut self.neighbours {
                n.link = Some(io.meter.link(format!("vehicle/{} -> vehicle/{j}", n.id)));
            }
        }
        let now = io.now_ns();
        let freshness = cohort_engine::Freshness::from_seconds(
            self.model.r.realtime.link_timeout,
            self.model.dt(),
        );
        let mut use_sample = |link: Option<LinkId>, sample: Option<(u64, u64)>| {
            let Some(link) = link else { return };
            match sample {
                Some((tick, sent_ns)) => {
                    io.meter.age(link, now.saturating_sub(sent_ns));
                    if !freshness.fresh(tick, k) {
                        io.meter.lost(link);
                    }
                }
                None => io.meter.lost(link),
            }
        };
        use_sample(self.sensor_link, Some((k, own.header.send_time_ns)));
        if leader {
            let l = self
                .leader
                .latest()
                .map(|l| (l.header.tick, l.header.send_time_ns));
            use_sample(self.leader_link, l);
        }
        for n in self.neighbours.iter().filter(|n| heard.contains(&n.id)) {
            let b = n
                .inbox
                .latest()
                .map(|b| (b.header.tick, b.header.send_time_ns));
            use_sample(n.link, b);
        }
    }
}

impl Task for AgentTask {
    fn name(&self) -> String {
        format!("agent-{}", self.j)
    }

    fn schedule(&self) -> Schedule {
        let rt = self.model.r.realtime;
        Schedule::Stepped {
            rate_hz: rt.agent_rate,
            catch_up: false,
            // A little after the plant's tick, so that the sensor sample is fresh.
            phase: 0.25,
        }
    }

    fn process(&mut self, k: u64, io: &mut Io) -> anyhow::Result<Flow> {
        let j = self.j;
        let sensor = &mut self.sensor;
        io.gather(&|| format!("sensor sample {k}"), || sensor.poll(k))
            .with_context(|| format!("agent {j} at tick {k}"))?;
        // Realtime: nothing to control before the plant's first state.
        let Some(own) = self.sensor.latest().copied() else {
            return Ok(Flow::Next);
        };
        let k = own.header.tick;
        let t = own.header.sim_time;
        let values = self.role.broadcast(&own.state);
        self.broadcast
            .send_and_wake(wire::broadcast_msg(j, k, t, values))?;
        if io.settle().is_none() {
            return Ok(Flow::End(End::Stopped));
        }
        let (leader, topology) = (&mut self.leader, &mut self.topology);
        io.gather(
            &|| format!("the leader's sample and the topology of tick {k}"),
            || Ok(leader.poll(k)? & topology.poll(k)?),
        )
        .with_context(|| format!("agent {j} at tick {k}"))?;
        // Realtime: nothing to control before the first topology.
        let Some(active) = self.topology.latest().map(wire::active_topology) else {
            return Ok(Flow::Next);
        };
        let hears = self.role.hears(&active);
        let (neighbours, lost) = (&mut self.neighbours, &mut self.lost);
        io.gather(
            &|| format!("the broadcasts of {hears:?} at tick {k}"),
            || {
                let mut all = true;
                let mut dead = None;
                for n in neighbours.iter_mut() {
                    if !n.inbox.poll(k)? && hears.contains(&n.id) {
                        // Only while waiting; a dead neighbour's last broadcast is used
                        // from then on.
                        let dead = match dead {
                            Some(d) => d,
                            None => *dead.insert(lost.poll()?),
                        };
                        if dead >> (n.id - 1) & 1 == 0 {
                            all = false;
                        }
                    }
                }
                Ok(all)
            },
        )
        .with_context(|| format!("agent {j} at tick {k}"))?;
        if io.meter.is_on() {
            let leader = active.link(j, 0);
            self.measure(k, &own, io, &hears, leader);
        }
        let lead = self
            .leader
            .latest()
            .map(|l| (l.header.tick, wire::leader_sample(l)));
        let leader = lead.as_ref().map(|(tick, s)| Stamped::new(*tick, s));
        let neighbours = &self.neighbours;
        let heard = |i: usize| {
            neighbours
                .iter()
                .find(|n| n.id == i)
                .and_then(|n| n.inbox.latest())
                .map(|b| Stamped::new(b.header.tick, b.values))
        };
        wire::sensed_of(&own, &mut self.sensed);
        let (input, extras) =
            self.role
                .command(k, &own.state, leader, &active, &heard, &self.sensed);
        let out = CommandOut {
            kind: self.kind,
            input,
            extras,
            dropped: self.role.dropped() + self.role.stale(),
            filter: self.role.filtered(),
        };
        self.command
            .send_and_wake(wire::command_msg(j, k, t, &out))?;
        io.meter.count("commands", 1);
        Ok(Flow::Next)
    }

    fn finish(&mut self, io: &mut Io, _end: End) -> anyhow::Result<()> {
        io.meter.count("stale_samples", self.role.stale());
        io.meter.count("dropped_samples", self.role.dropped());
        Ok(())
    }
}
