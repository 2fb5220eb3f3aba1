//! The topology manager task, the single authority over which links are in force at each
//! tick (`TopologyStep::at`: the switching schedule, the fault plan, runtime commands and
//! vehicles lost). For each tick ([`Phase::Publish`]) it first publishes that tick's events
//! (switches, faults) on `events/topology`, then the `Topology{k}` message that says how
//! many events preceded it. It needs no input, so a driver may run it ahead of the plant.
//!
//! Runtime control, in every engine: between ticks ([`Task::serve`]) the manager answers
//! the pending requests of its control server (from any host of the run). Ticks up to `next - 1` are already
//! published, so a change takes effect at `next` (`TopologyStep::apply(next - 1, ..)`) and
//! the answer says so. A `VEHICLE_DIED` request (the launcher, when an agent process dies)
//! marks the vehicle lost from `next` on and publishes a `VEHICLE_LOST` notice, which tells
//! the drivers of the plant, the agents and the recorder to stop waiting for that
//! vehicle's messages. A replay hands its logged changes to [`TopologyTask::change`], the
//! same path.

use cohort_engine::{
    ActiveTopology, CommandError, Model, RuntimeChange, TopologyCommand, TopologyStep,
};
use cohort_ipc_schema::{
    ControlRequest, ControlResponse, EventRecord, GRAPH_NAME_LEN, MAX_VEHICLES, Role, RunControl,
    Service, Topology, control, control_op, control_status, source, topology_flags,
};

use crate::port::{Outbox, PortError};
use crate::ports::{ControlServer, Ports, Transport};
use crate::task::{Ctx, Flow, Phase, Ready, Schedule, Task};
use crate::wire;

pub struct TopologyTask {
    model: Model,
    step: TopologyStep,
    /// The first tick not published yet.
    next: u64,
    /// The topology of tick `next - 1`.
    last: Option<ActiveTopology>,
    publisher: Outbox<Topology>,
    events: Outbox<EventRecord>,
    lost: Outbox<RunControl>,
    server: ControlServer,
}

impl TopologyTask {
    pub fn open<X: Transport>(model: &Model, ports: &Ports<X>) -> Result<TopologyTask, PortError> {
        Ok(TopologyTask {
            step: TopologyStep::new(model),
            next: 0,
            last: None,
            publisher: ports.outbox(Service::Topology)?,
            events: ports.outbox(Service::TopologyEvents)?,
            lost: ports.outbox(Service::Lost)?,
            server: ports.control_server()?,
            model: model.clone(),
        })
    }

    /// The manager's step function (the in-process engine's control hook acts on it
    /// between ticks).
    pub fn step_mut(&mut self) -> &mut TopologyStep {
        &mut self.step
    }

    /// Applies `change` from the first tick not published yet, as a served request does
    /// (the log line, and for a death the `VEHICLE_LOST` notice). Returns the tick it
    /// takes effect at.
    pub fn change(&mut self, change: RuntimeChange) -> anyhow::Result<Result<u64, CommandError>> {
        // Ticks up to next - 1 are out: the earliest a change can take effect is `next`.
        let now = self.next.saturating_sub(1);
        match self.step.apply(now, change) {
            Ok(()) => {
                let effective = now + 1;
                self.applied(change, effective)?;
                Ok(Ok(effective))
            }
            Err(e) => Ok(Err(e)),
        }
    }

    /// What follows an accepted change: a log line, and for a death the `VEHICLE_LOST`
    /// notice (published even after the last tick: the others still wait for it).
    fn applied(&mut self, change: RuntimeChange, effective: u64) -> anyhow::Result<()> {
        match change {
            RuntimeChange::Command(command) => {
                tracing::info!(?command, effective, "runtime command");
            }
            RuntimeChange::VehicleLost(vehicle) => {
                let policy = self.step.on_vehicle_loss();
                tracing::warn!(vehicle, effective, ?policy, "vehicle process lost");
                let notice = RunControl {
                    header: wire::header(source::TOPOLOGY, effective, self.model.time(effective)),
                    command: control::VEHICLE_LOST,
                    reserved: 0,
                    arg: vehicle as u64,
                };
                self.lost.send(notice)?;
            }
        }
        Ok(())
    }

    fn handle(&mut self, req: &ControlRequest, plant_tick: u64) -> anyhow::Result<ControlResponse> {
        let ticks = self.model.ticks();
        let now = self.next.saturating_sub(1);
        let over = self.next > ticks;
        let (receiver, sender, vehicle) = (
            req.receiver as usize,
            req.sender as usize,
            req.vehicle as usize,
        );
        let mut effective = 0;
        let status = match req.op {
            control_op::STATUS => control_status::OK,
            control_op::DISABLE_LINK | control_op::ENABLE_LINK | control_op::DISABLE_VEHICLE
                if over =>
            {
                control_status::RUN_OVER
            }
            control_op::DISABLE_LINK
            | control_op::ENABLE_LINK
            | control_op::DISABLE_VEHICLE
            | control_op::VEHICLE_DIED => {
                let change = match req.op {
                    control_op::DISABLE_LINK => {
                        RuntimeChange::Command(TopologyCommand::DisableLink { receiver, sender })
                    }
                    control_op::ENABLE_LINK => {
                        RuntimeChange::Command(TopologyCommand::EnableLink { receiver, sender })
                    }
                    control_op::DISABLE_VEHICLE => {
                        RuntimeChange::Command(TopologyCommand::DisableVehicle(vehicle))
                    }
                    _ => RuntimeChange::VehicleLost(vehicle),
                };
                // The same call a replay makes for the change logged in events.csv.
                match self.change(change)? {
                    Ok(tick) => {
                        effective = tick;
                        control_status::OK
                    }
                    Err(CommandError::NoSuchLink { .. }) => control_status::NO_SUCH_LINK,
                    Err(CommandError::NoSuchVehicle { .. }) => control_status::NO_SUCH_VEHICLE,
                }
            }
            _ => control_status::BAD_REQUEST,
        };
        let mut response = ControlResponse {
            header: wire::header(source::TOPOLOGY, now, self.model.time(now)),
            status,
            vehicles: self.model.vehicles() as u32,
            effective_tick: effective,
            ticks,
            plant_tick,
            graph: 0,
            flags: 0,
            epoch: 0,
            alive: 0,
            leader_links: 0,
            links: [0; MAX_VEHICLES],
            graph_name_len: 0,
            reserved: 0,
            graph_name: [0; GRAPH_NAME_LEN],
            // The server stamps the request's.
            client: 0,
            sequence: 0,
        };
        if let Some(a) = &self.last {
            response.graph = a.graph;
            response.flags = if a.has_spanning_tree() {
                topology_flags::SPANNING_TREE
            } else {
                0
            };
            response.epoch = a.epoch;
            response.alive = a.alive;
            response.leader_links = a.leader_links;
            response.links = a.links;
            if let Some((name, _)) = self.model.r.graphs.get(a.graph as usize) {
                response.set_graph_name(name);
            }
        }
        Ok(response)
    }
}

impl Task for TopologyTask {
    fn role(&self) -> Role {
        Role::Topology
    }

    fn schedule(&self) -> Schedule {
        Schedule::Ahead {
            rate_hz: self.model.r.realtime.agent_rate,
        }
    }

    fn phases(&self) -> &'static [Phase] {
        &[Phase::Publish]
    }

    fn ready(&mut self, _phase: Phase, _k: u64, _ctx: &Ctx) -> Result<Ready, PortError> {
        Ok(Ready::Yes)
    }

    fn awaits(&self, _phase: Phase, k: u64) -> String {
        format!("nothing at tick {k}")
    }

    fn process(&mut self, _phase: Phase, k: u64, _ctx: &mut Ctx) -> anyhow::Result<Flow> {
        let t = self.model.time(k);
        let (active, happened) = self.step.at(k);
        for e in &happened {
            self.events.send(wire::event_msg(source::TOPOLOGY, e, t)?)?;
        }
        self.publisher
            .send(wire::topology_msg(k, t, &active, happened.len()))?;
        self.last = Some(active);
        self.next = k + 1;
        Ok(Flow::Next)
    }

    /// Answers every pending request.
    fn serve(&mut self, ctx: &Ctx) -> anyhow::Result<()> {
        while let Some(request) = self.server.take()? {
            let response = self.handle(&request, ctx.plant_tick)?;
            // A client that gave up before the answer is no error of the run.
            if let Err(e) = self.server.answer(response) {
                tracing::warn!("could not answer a control request: {e}");
            }
        }
        Ok(())
    }
}
