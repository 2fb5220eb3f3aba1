//! The topology manager task, the single authority over which links are in force at each
//! tick (`TopologyRole::at`: the switching schedule, the fault plan, runtime commands and
//! vehicles lost). For each tick it first publishes that tick's events (switches, faults)
//! on `events/topology`, then the `Topology{k}` message that says how many events
//! preceded it. In lockstep it runs up to `LOOKAHEAD` ticks ahead of the plant's clock; in
//! realtime it steps, at `agent_rate`, through every tick the wall clock has passed.
//!
//! Runtime control, in both modes: the manager is the server of `control/topology`
//! (request-response) and answers between its ticks. Since ticks up to `next - 1` are
//! already published, a command takes effect at `next` (`TopologyRole::command(next - 1,
//! ..)`) and the answer says so: within the lookahead in lockstep, within one period in
//! realtime. A `VEHICLE_DIED` request (the launcher, when an agent process dies) marks the
//! vehicle lost from `next` on and publishes a `VEHICLE_LOST` notice, which tells the
//! plant, the agents and the recorder to stop waiting for that vehicle's messages.

use cohort_engine::{
    ActiveTopology, CommandError, Model, RuntimeChange, TopologyCommand, TopologyRole,
};
use cohort_ipc::Kind;
use cohort_ipc::transport::Svc;
use cohort_ipc_schema::{
    ControlRequest, ControlResponse, EventRecord, GRAPH_NAME_LEN, MAX_VEHICLES, RunControl,
    Topology, control, control_op, control_status, names, source, topology_flags,
};
use iceoryx2::port::server::Server;

use crate::ports::{Outbox, Ports};
use crate::task::{Flow, Io, Schedule, Task};
use crate::wire;

type ControlServer = Server<Svc, ControlRequest, (), ControlResponse, ()>;

pub struct TopologyTask {
    model: Model,
    role: TopologyRole,
    /// The first tick not published yet.
    next: u64,
    /// The topology of tick `next - 1`.
    last: Option<ActiveTopology>,
    /// The last tick the plant announced.
    plant_tick: u64,
    publisher: Outbox<Topology>,
    events: Outbox<EventRecord>,
    lost: Outbox<RunControl>,
    server: ControlServer,
    /// Keeps the control service alive.
    _service: cohort_ipc::transport::ControlFactory,
}

impl TopologyTask {
    pub fn open(model: &Model, ports: &Ports) -> anyhow::Result<TopologyTask> {
        let run_id = ports.run.run_id();
        let mut consumers: Vec<String> = (1..=model.vehicles())
            .map(|j| format!("vehicle/{j}"))
            .collect();
        consumers.extend(["plant".into(), "recorder".into()]);
        let wakes = || ports.wakes(consumers.iter().map(String::as_str));
        let service = ports.run.create_topology_control()?;
        let server = service
            .server_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("creating the control server: {e:?}"))?;
        Ok(TopologyTask {
            role: TopologyRole::new(model),
            next: 0,
            last: None,
            plant_tick: 0,
            publisher: ports
                .outbox(names::topology(run_id), Kind::Topology)?
                .waking(wakes()?),
            events: ports.outbox(names::events(run_id, "topology"), Kind::Events)?,
            lost: ports
                .outbox(names::vehicle_lost(run_id), Kind::Lost)?
                .waking(wakes()?),
            server,
            _service: service,
            model: model.clone(),
        })
    }

    /// Answers every pending request.
    fn serve(&mut self) -> anyhow::Result<()> {
        while let Some(request) = self
            .server
            .receive()
            .map_err(|e| anyhow::anyhow!("receiving a control request: {e:?}"))?
        {
            let response = self.handle(request.payload())?;
            // A client that gave up before the answer is no error of the run.
            if let Err(e) = request.send_copy(response) {
                tracing::warn!("could not answer a control request: {e:?}");
            }
        }
        Ok(())
    }

    /// What follows an accepted change: a log line, and for a death the `VEHICLE_LOST`
    /// notice that tells the plant, the agents and the recorder to stop waiting for that
    /// vehicle's messages (published even after the last tick: they still wait for it).
    fn applied(&self, change: RuntimeChange, effective: u64) -> anyhow::Result<()> {
        match change {
            RuntimeChange::Command(command) => {
                tracing::info!(?command, effective, "runtime command");
            }
            RuntimeChange::VehicleLost(vehicle) => {
                let policy = self.role.on_vehicle_loss();
                tracing::warn!(vehicle, effective, ?policy, "vehicle process lost");
                let notice = RunControl {
                    header: wire::header(source::TOPOLOGY, effective, self.model.time(effective)),
                    command: control::VEHICLE_LOST,
                    reserved: 0,
                    arg: vehicle as u64,
                };
                self.lost.send_and_wake(notice)?;
            }
        }
        Ok(())
    }

    fn handle(&mut self, req: &ControlRequest) -> anyhow::Result<ControlResponse> {
        let ticks = self.model.ticks();
        // Ticks up to next - 1 are out: the earliest a change can take effect is `next`.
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
                match self.role.apply(now, change) {
                    Ok(()) => {
                        effective = now + 1;
                        self.applied(change, effective)?;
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
            plant_tick: self.plant_tick,
            graph: 0,
            flags: 0,
            epoch: 0,
            alive: 0,
            leader_links: 0,
            links: [0; MAX_VEHICLES],
            graph_name_len: 0,
            reserved: 0,
            graph_name: [0; GRAPH_NAME_LEN],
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
    fn name(&self) -> String {
        "topology".into()
    }

    fn schedule(&self) -> Schedule {
        Schedule::Ahead {
            rate_hz: self.model.r.realtime.agent_rate,
        }
    }

    fn process(&mut self, k: u64, _io: &mut Io) -> anyhow::Result<Flow> {
        let t = self.model.time(k);
        let (active, happened) = self.role.at(k);
        for e in &happened {
            self.events.send(wire::event_msg(source::TOPOLOGY, e, t)?)?;
        }
        self.publisher
            .send(wire::topology_msg(k, t, &active, happened.len()))?;
        self.last = Some(active);
        self.next = k + 1;
        Ok(Flow::Next)
    }

    fn flush(&mut self) {
        self.publisher.wake();
    }

    fn idle(&mut self, plant_tick: u64) -> anyhow::Result<()> {
        self.plant_tick = plant_tick;
        self.serve()
    }
}
