//! The agent task: one follower's controller. It sees only what a distributed agent may
//! see: its own sensor sample, the leader's sample when it has that link, and the
//! broadcasts of the neighbours the topology lets it hear.
//!
//! * [`Phase::Broadcast`]: from its own `SensorSample` (whose tick `k` is the tick of that
//!   state), publish `Broadcast{k}`, a function of the tick-`k` state only.
//! * [`Phase::Command`]: with the leader's sample, the topology in force and the
//!   broadcasts of the neighbours that topology lets it hear, compute the command with
//!   `AgentStep::command` (which applies the link timeout and the loss model) and publish
//!   `Command{k}`.
//!
//! Broadcasts of neighbours it cannot hear this tick are still received, so their
//! publishers are never held by back-pressure; one whose process is gone is not waited
//! for (its last broadcast ages out by the link timeout).

use cohort_engine::{ActiveTopology, AgentStep, Model, Stamped, StepTimes};
use cohort_ipc_schema::{Broadcast, Command, LeaderSample, Role, SensorSample, Service, Topology};
use cohort_scenario::{Realtime, Trigger};

use crate::port::{Inbox, Outbox, PortError};
use crate::ports::{Ports, Transport};
use crate::task::{Ctx, Flow, Phase, Ready, Schedule, Task};
use crate::wire::{self, CommandOut};

/// One neighbour this agent may hear.
struct Neighbour {
    id: usize,
    inbox: Inbox<Broadcast>,
}

pub struct AgentTask {
    j: usize,
    model: Model,
    step: AgentStep,
    kind: u32,
    sensor: Inbox<SensorSample>,
    leader: Inbox<LeaderSample>,
    topology: Inbox<Topology>,
    neighbours: Vec<Neighbour>,
    broadcast: Outbox<Broadcast>,
    command: Outbox<Command>,
    /// Whether this tick's broadcast went out: the command is computed from the same own
    /// sample (the sensor inbox is read only before the broadcast).
    spoke: bool,
    /// Scratch: what the own range sensor sees this tick (from the sensor sample).
    sensed: Vec<cohort_agents::safety::Sensed>,
    /// The topology of the last `Topology` sample read, and the senders it lets this agent
    /// hear: converted again only when the topology changes, which is rarely.
    active: Option<(ActiveTopology, Vec<usize>)>,
}

impl AgentTask {
    /// Vehicle `j`'s controller, whose law steps by `control_period` (the scenario's `dt`
    /// when it runs every tick; the driver's period when it runs slower than the plant).
    pub fn open<X: Transport>(
        model: &Model,
        ports: &Ports<X>,
        j: usize,
        control_period: f64,
    ) -> Result<AgentTask, PortError> {
        let step = AgentStep::new(model, j).with_control_period(control_period);
        let mut neighbours = Vec::new();
        for &i in ports.wiring.hears(j) {
            neighbours.push(Neighbour {
                id: i,
                inbox: ports.inbox(Service::Broadcast(i))?,
            });
        }
        Ok(AgentTask {
            j,
            kind: wire::command_kind(model),
            sensor: ports.inbox(Service::Sensor(j))?,
            leader: ports.inbox(Service::Leader)?,
            topology: ports.inbox(Service::Topology)?,
            neighbours,
            broadcast: ports.outbox(Service::Broadcast(j))?,
            command: ports.outbox(Service::Command(j))?,
            spoke: false,
            sensed: Vec::new(),
            active: None,
            step,
            model: model.clone(),
        })
    }

    /// Times its law and safety filter into `times` (`cohort bench safety`).
    pub fn time_with(&mut self, times: StepTimes) {
        self.step.time_with(times);
    }

    /// The vehicle it controls.
    pub fn vehicle(&self) -> usize {
        self.j
    }

    /// Converts the topology the topology inbox holds (if it changed), and whom it lets
    /// this agent hear.
    fn topology_in_force(&mut self) {
        let Some(t) = self.topology.latest() else {
            return;
        };
        // The epoch changes with every change of graph or links.
        let same = self.active.as_ref().is_some_and(|(a, _)| {
            (a.graph, a.epoch, a.leader_links, a.alive)
                == (t.graph, t.epoch, t.leader_links, t.alive)
        });
        if !same {
            let active = wire::active_topology(t);
            let hears = self.step.hears(&active);
            self.active = Some((active, hears));
        }
    }

    fn broadcast(&mut self) -> anyhow::Result<Flow> {
        // Nothing to control before the plant's first state (realtime).
        self.spoke = false;
        let Some(own) = self.sensor.latest() else {
            return Ok(Flow::Next);
        };
        let k = own.header.tick;
        let values = self.step.broadcast(&own.state);
        let msg = wire::broadcast_msg(self.j, k, own.header.sim_time, values);
        self.sensor.used(k);
        self.broadcast.send(msg)?;
        self.spoke = true;
        Ok(Flow::Next)
    }

    fn command(&mut self, ctx: &Ctx) -> anyhow::Result<Flow> {
        let own = match self.sensor.latest() {
            Some(own) if self.spoke => own,
            _ => return Ok(Flow::Next),
        };
        // Nothing to control before the first topology (realtime); `ready` converted it.
        let Some((active, _)) = &self.active else {
            return Ok(Flow::Next);
        };
        let (j, k) = (self.j, own.header.tick);
        let leader = if active.link(j, 0) {
            self.leader.used(k)
        } else {
            self.leader.latest()
        };
        let lead = leader.map(|l| (l.header.tick, wire::leader_sample(l)));
        let leader = lead.as_ref().map(|(tick, s)| Stamped::new(*tick, s));
        let neighbours = &self.neighbours;
        // Asked only for the links in force.
        let heard = |i: usize| {
            neighbours
                .iter()
                .find(|n| n.id == i)
                .and_then(|n| n.inbox.used(k))
                .map(|b| Stamped::new(b.header.tick, b.values))
        };
        wire::sensed_of(own, &mut self.sensed);
        let (input, extras) =
            self.step
                .command(k, &own.state, leader, active, &heard, &self.sensed);
        let out = CommandOut {
            kind: self.kind,
            input,
            extras,
            dropped: self.step.dropped() + self.step.stale(),
            filter: self.step.filtered(),
        };
        self.command
            .send(wire::command_msg(j, k, own.header.sim_time, &out))?;
        ctx.count("commands", 1);
        Ok(Flow::Next)
    }
}

impl Task for AgentTask {
    fn role(&self) -> Role {
        Role::Agent(self.j)
    }

    fn schedule(&self) -> Schedule {
        let rt = &self.model.r.realtime;
        match rt.trigger {
            Trigger::Timer => Schedule::NewestTick {
                rate_hz: rt.agent_rate,
                // A little after the plant's tick, so that the sensor sample is fresh.
                phase: 0.25,
            },
            Trigger::Sensor => Schedule::Triggered {
                rate_hz: rt.agent_rate,
                // The scenario's check: agent_rate divides plant_rate.
                stride: Realtime::stride_of(rt.plant_rate, rt.agent_rate).unwrap_or(1),
            },
        }
    }

    fn phases(&self) -> &'static [Phase] {
        &[Phase::Broadcast, Phase::Command]
    }

    fn ready(&mut self, phase: Phase, k: u64, ctx: &Ctx) -> Result<Ready, PortError> {
        match phase {
            Phase::Broadcast => self.sensor.poll(k).map(Ready::when),
            Phase::Command => {
                // Both, so that neither subscriber falls behind.
                let (leader, topology) = (self.leader.poll(k)?, self.topology.poll(k)?);
                if !(leader && topology) {
                    return Ok(Ready::NotYet);
                }
                self.topology_in_force();
                let hears = self.active.as_ref().map_or(&[][..], |(_, h)| h);
                let mut all = true;
                for n in &mut self.neighbours {
                    if !n.inbox.poll(k)? && hears.contains(&n.id) && !ctx.is_lost(n.id) {
                        all = false;
                    }
                }
                Ok(Ready::when(all))
            }
            _ => Ok(Ready::Yes),
        }
    }

    fn awaits(&self, phase: Phase, k: u64) -> String {
        match phase {
            Phase::Broadcast => format!("sensor sample {k}"),
            _ => format!("the leader's sample, the topology and the broadcasts of tick {k}"),
        }
    }

    fn process(&mut self, phase: Phase, _k: u64, ctx: &mut Ctx) -> anyhow::Result<Flow> {
        match phase {
            Phase::Broadcast => self.broadcast(),
            Phase::Command => self.command(ctx),
            _ => Ok(Flow::Next),
        }
    }

    fn finish(&mut self, ctx: &mut Ctx, _end: crate::task::End) -> anyhow::Result<()> {
        ctx.count("stale_samples", self.step.stale());
        ctx.count("dropped_samples", self.step.dropped());
        Ok(())
    }
}
