//! `cohort-topology`: the topology manager, the single authority over which links are in
//! force at each tick.
//!
//! In lockstep the schedule is a pure function of time (`TopologyRole::at`), so the manager
//! runs up to `LOOKAHEAD` ticks ahead of the plant's clock. For each tick it first
//! publishes that tick's events (switches, faults) on `events/topology`, then the
//! `Topology{k}` message that says how many events preceded it.
//!
//! Runtime control: the manager is the server of `control/topology` (request-response). It
//! polls it whenever it waits for the plant's clock, which is most of its time, so serving
//! costs the lockstep loop nothing. Since ticks up to `next - 1` are already published, a
//! command takes effect at `next` (`TopologyRole::command(next - 1, ..)`) and the response
//! says so. A `VEHICLE_DIED` request (the launcher, when an agent process dies) marks the
//! vehicle lost from `next` on and publishes a `VEHICLE_LOST` notice, which tells the plant,
//! the agents and the recorder to stop waiting for that vehicle's messages.

use anyhow::Context;
use clap::Parser;
use cohort::ipc::process::{ClockEnd, CommonArgs, Handshake, exit_code, header, init_process};
use cohort::ipc::transport::{Kind, LOOKAHEAD, RECORDER_BUFFER, Svc, receive, send};
use cohort::ipc::{Pub, Run, Waiter, Wake};
use cohort_engine::{ActiveTopology, CommandError, Model, TopologyCommand, TopologyRole};
use cohort_ipc_schema::{
    ControlRequest, ControlResponse, EventRecord, GRAPH_NAME_LEN, MAX_VEHICLES, RunControl,
    Topology, control, control_op, control_status, names, process_index, source, topology_flags,
};
use iceoryx2::port::server::Server;

#[derive(Parser, Debug)]
#[command(
    name = "cohort-topology",
    version,
    about = "cohort's topology manager process: publishes the links in force",
    long_about = "cohort's topology manager process: publishes, for every tick, the links \
        in force (switching schedule, faults, runtime commands) and the events for \
        events.csv. Normally started by `cohort run --engine processes`."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    exit_code("cohort-topology", run(&args))
}

type ControlServer = Server<Svc, ControlRequest, (), ControlResponse, ()>;

/// The manager's state between ticks.
struct Manager<'a> {
    model: &'a Model,
    role: TopologyRole,
    /// The first tick not published yet.
    next: u64,
    /// The topology of tick `next - 1`.
    last: Option<ActiveTopology>,
    /// The last tick the plant announced.
    plant_tick: u64,
    publisher: Pub<Topology>,
    topo_name: String,
    events: Pub<EventRecord>,
    events_name: String,
    lost: Pub<RunControl>,
    lost_name: String,
    wakes: Vec<Wake>,
}

impl Manager<'_> {
    fn publish(&mut self, k: u64) -> anyhow::Result<()> {
        let t = self.model.time(k);
        let (active, happened) = self.role.at(k);
        for e in &happened {
            let record = EventRecord::new(header(source::TOPOLOGY, e.tick, t), e.kind, &e.detail)?;
            send(&self.events, record, &self.events_name)?;
        }
        let msg = Topology {
            header: header(source::TOPOLOGY, k, t),
            graph: active.graph,
            events: happened.len() as u32,
            epoch: active.epoch,
            links: active.links,
            leader_links: active.leader_links,
            alive: active.alive,
        };
        send(&self.publisher, msg, &self.topo_name)?;
        self.last = Some(active);
        self.next = k + 1;
        Ok(())
    }

    fn advance_to(&mut self, target: u64) -> anyhow::Result<()> {
        let target = target.min(self.model.ticks() + 1);
        while self.next < target {
            self.publish(self.next)?;
        }
        Ok(())
    }

    fn flush(&self) {
        self.wakes.iter().for_each(Wake::notify);
    }

    /// Answers every pending request.
    fn serve(&mut self, server: &ControlServer) -> anyhow::Result<()> {
        while let Some(request) = server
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
            control_op::DISABLE_LINK | control_op::ENABLE_LINK | control_op::DISABLE_VEHICLE => {
                let command = match req.op {
                    control_op::DISABLE_LINK => TopologyCommand::DisableLink { receiver, sender },
                    control_op::ENABLE_LINK => TopologyCommand::EnableLink { receiver, sender },
                    _ => TopologyCommand::DisableVehicle(vehicle),
                };
                match self.role.command(now, command) {
                    Ok(()) => {
                        effective = now + 1;
                        tracing::info!(?command, effective, "runtime command");
                        control_status::OK
                    }
                    Err(CommandError::NoSuchLink { .. }) => control_status::NO_SUCH_LINK,
                    Err(CommandError::NoSuchVehicle { .. }) => control_status::NO_SUCH_VEHICLE,
                }
            }
            control_op::VEHICLE_DIED => match self.role.vehicle_lost(now, vehicle) {
                Ok(policy) => {
                    effective = now + 1;
                    tracing::warn!(vehicle, effective, ?policy, "vehicle process lost");
                    // Published even after the last tick: the consumers still wait for it.
                    let notice = RunControl {
                        header: header(source::TOPOLOGY, effective, self.model.time(effective)),
                        command: control::VEHICLE_LOST,
                        reserved: 0,
                        arg: vehicle as u64,
                    };
                    send(&self.lost, notice, &self.lost_name)?;
                    self.flush();
                    control_status::OK
                }
                Err(_) => control_status::NO_SUCH_VEHICLE,
            },
            _ => control_status::BAD_REQUEST,
        };
        let mut response = ControlResponse {
            header: header(source::TOPOLOGY, now, self.model.time(now)),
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

fn run(args: &Args) -> anyhow::Result<()> {
    let c = &args.common;
    init_process(c)?;
    let model = c.load_model()?;
    if c.realtime {
        return cohort::realtime::roles::topology(c, &model);
    }
    let m = model.vehicles();
    let run_id = c.run_id.as_str();
    let run = Run::join(run_id, "topology", m)?;
    let handshake = Handshake::new(&run, process_index::TOPOLOGY)?;
    let topo_name = names::topology(run_id);
    let publisher = run.publisher::<Topology>(&topo_name, Kind::Topology)?;
    let events_name = names::events(run_id, "topology");
    let events = run.publisher::<EventRecord>(&events_name, Kind::Events)?;
    let lost_name = names::vehicle_lost(run_id);
    let lost = run.publisher::<RunControl>(&lost_name, Kind::Lost)?;
    let clock_name = names::clock(run_id);
    let clock = run.subscriber::<RunControl>(&clock_name, Kind::Clock, RECORDER_BUFFER)?;
    let server = run
        .create_topology_control()?
        .server_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("creating the control server: {e:?}"))?;
    let mut wakes = Vec::with_capacity(m + 2);
    for j in 1..=m {
        wakes.push(run.wake_of(&format!("vehicle/{j}"))?);
    }
    wakes.push(run.wake_of("plant")?);
    wakes.push(run.wake_of("recorder")?);
    let mut waiter = Waiter::new(&run, "topology", c.wait)?.with_budget(c.budget(m));
    handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    tracing::info!("topology manager started");

    let mut mgr = Manager {
        model: &model,
        role: TopologyRole::new(&model),
        next: 0,
        last: None,
        plant_tick: 0,
        publisher,
        topo_name,
        events,
        events_name,
        lost,
        lost_name,
        wakes,
    };
    // The run-ahead loop of `run_ahead`, with the control server polled while waiting.
    mgr.advance_to(LOOKAHEAD)?;
    mgr.flush();
    let end = loop {
        let mut served: anyhow::Result<()> = Ok(());
        let msg = waiter
            .wait(&|| "the plant's clock".to_string(), || {
                if served.is_ok() {
                    served = mgr.serve(&server);
                }
                if served.is_err() {
                    // Hand the error out below.
                    return Ok(Some(None));
                }
                Ok(receive(&clock, &clock_name)?.map(Some))
            })
            .context("topology manager")?;
        served?;
        let Some(msg) = msg else { continue };
        match msg.command {
            control::TICK => {
                mgr.plant_tick = msg.header.tick;
                mgr.advance_to(msg.header.tick + LOOKAHEAD)?;
                mgr.flush();
            }
            control::DONE => break ClockEnd::Done,
            control::DIVERGED => break ClockEnd::Diverged(msg.header.tick),
            _ => {}
        }
    };
    tracing::info!(?end, stats = ?waiter.stats(), "topology manager done");
    Ok(())
}
