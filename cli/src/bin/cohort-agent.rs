//! `cohort-agent`: one follower's controller, one process per vehicle.
//!
//! Each tick `k`: wait for its own `SensorSample{k}`, publish `Broadcast{k}` (a function
//! of the tick-`k` state only), take the leader's and the topology's tick-`k` samples, wait
//! for the tick-`k` broadcasts of the neighbours that topology lets it hear, compute the
//! command with `AgentRole::command`, publish `Command{k}`. Broadcasts of neighbours it
//! cannot hear this tick are still drained, so their publishers are never held by
//! back-pressure.

use anyhow::{Context, bail};
use clap::Parser;
use cohort::ipc::process::{CommonArgs, Handshake, exit_code, header, init_process};
use cohort::ipc::transport::{AHEAD_BUFFER, Kind, LOCKSTEP_BUFFER, next_at, receive, send};
use cohort::ipc::{IpcError, Run, Waiter, Wake};
use cohort_engine::{ActiveTopology, AgentRole, Model};
use cohort_ipc_schema::{
    Broadcast, Command, LeaderSample, SensorSample, Topology, command_kind, names,
};

#[derive(Parser, Debug)]
#[command(
    name = "cohort-agent",
    version,
    about = "cohort's agent process: the controller of one follower vehicle",
    long_about = "cohort's agent process: the distributed controller of one follower \
        vehicle. Normally started by `cohort run --engine processes`."
)]
struct Args {
    /// The follower this process controls, 1..=m.
    #[arg(long, value_name = "J")]
    vehicle: usize,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let who = format!("cohort-agent {}", args.vehicle);
    exit_code(&who, run(&args))
}

/// One neighbour's broadcast service and the newest sample received from it.
struct Neighbour {
    id: usize,
    subscriber: cohort::ipc::Sub<Broadcast>,
    service: String,
    latest: Option<Broadcast>,
}

impl Neighbour {
    /// Receives what is there, up to tick `k`. Returns whether tick `k` is in.
    fn drain(&mut self, k: u64) -> Result<bool, IpcError> {
        loop {
            if let Some(b) = &self.latest
                && b.header.tick >= k
            {
                return Ok(b.header.tick == k);
            }
            match receive(&self.subscriber, &self.service)? {
                Some(b) => self.latest = Some(b),
                None => return Ok(false),
            }
        }
    }
}

fn kind_of(model: &Model) -> u32 {
    match model.r.model {
        cohort_plant::Model::SingleIntegrator | cohort_plant::Model::DoubleIntegrator => {
            command_kind::SCALAR
        }
        cohort_plant::Model::Unicycle => command_kind::VELOCITIES,
        cohort_plant::Model::DynamicUnicycle(_) => command_kind::TORQUES,
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    let c = &args.common;
    init_process(c)?;
    let model = c.load_model()?;
    let m = model.vehicles();
    let j = args.vehicle;
    if j == 0 || j > m {
        bail!("--vehicle {j} is not a follower of this scenario (1..={m})");
    }
    if c.realtime {
        return cohort::realtime::roles::agent(c, &model, j, kind_of(&model));
    }
    let ticks = model.ticks();
    let run_id = c.run_id.as_str();
    let run = Run::join(run_id, &format!("agent-{j}"), m)?;
    let handshake = Handshake::new(&run, j)?;

    let mut agent = AgentRole::new(&model, j);
    let sensor_name = names::sensor(run_id, j);
    let sensor = run.subscriber::<SensorSample>(&sensor_name, Kind::Sensor, LOCKSTEP_BUFFER)?;
    let leader_name = names::leader(run_id);
    let leader = run.subscriber::<LeaderSample>(&leader_name, Kind::Leader, AHEAD_BUFFER)?;
    let topo_name = names::topology(run_id);
    let topology = run.subscriber::<Topology>(&topo_name, Kind::Topology, AHEAD_BUFFER)?;
    let mut neighbours = Vec::new();
    for i in agent.listens_to() {
        let service = names::broadcast(run_id, i);
        neighbours.push(Neighbour {
            id: i,
            subscriber: run.subscriber(&service, Kind::Broadcast, LOCKSTEP_BUFFER)?,
            service,
            latest: None,
        });
    }
    let broadcast_name = names::broadcast(run_id, j);
    let broadcast = run.publisher::<Broadcast>(&broadcast_name, Kind::Broadcast)?;
    let command_name = names::command(run_id, j);
    let command = run.publisher::<Command>(&command_name, Kind::Command)?;
    // Wake exactly the agents that listen to this one, and the plant.
    let mut listener_wakes: Vec<Wake> = Vec::new();
    for i in (1..=m).filter(|&i| i != j) {
        if AgentRole::new(&model, i).listens_to().contains(&j) {
            listener_wakes.push(run.wake_of(&format!("vehicle/{i}"))?);
        }
    }
    let plant_wake = run.wake_of("plant")?;
    // Neighbours whose process died: their broadcasts may never come (see cohort::control).
    let mut lost = cohort::control::LostWatch::new(&run)?;
    let mut waiter = Waiter::new(&run, &format!("vehicle/{j}"), c.wait)?.with_budget(c.budget(m));
    handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    tracing::info!(vehicle = j, listens_to = ?agent.listens_to(), "agent started");

    let kind = kind_of(&model);
    for k in 0..=ticks {
        let own = waiter
            .wait(&|| format!("sensor sample {k}"), || {
                next_at(&sensor, &sensor_name, k)
            })
            .with_context(|| format!("agent {j} at tick {k}"))?;
        let t = own.header.sim_time;
        let values = agent.broadcast(&own.state);
        let msg = Broadcast {
            header: header(j as u32, k, t),
            vehicle: j as u32,
            reserved: 0,
            values,
        };
        send(&broadcast, msg, &broadcast_name)?;
        listener_wakes.iter().for_each(Wake::notify);

        let lead = waiter
            .wait(&|| format!("leader sample {k}"), || {
                next_at(&leader, &leader_name, k)
            })
            .with_context(|| format!("agent {j} at tick {k}"))?;
        let topo = waiter
            .wait(&|| format!("topology {k}"), || {
                next_at(&topology, &topo_name, k)
            })
            .with_context(|| format!("agent {j} at tick {k}"))?;
        let active = ActiveTopology {
            graph: topo.graph,
            epoch: topo.epoch,
            links: topo.links,
            leader_links: topo.leader_links,
            alive: topo.alive,
        };
        let hears = agent.hears(&active);
        waiter
            .wait(
                &|| format!("the broadcasts of {hears:?} at tick {k}"),
                || {
                    let mut all = true;
                    let mut dead = 0u64;
                    for n in neighbours.iter_mut() {
                        let have = n.drain(k)?;
                        if !have && hears.contains(&n.id) {
                            if all {
                                // Only while waiting; a dead neighbour's last broadcast
                                // is used from then on.
                                dead = lost.poll()?;
                            }
                            if dead >> (n.id - 1) & 1 == 0 {
                                all = false;
                            }
                        }
                    }
                    Ok(all.then_some(()))
                },
            )
            .with_context(|| format!("agent {j} at tick {k}"))?;
        let leader_sample = cohort_engine::LeaderSample {
            t: lead.header.sim_time,
            pose: lead.pose,
            vel: lead.vel,
            acc: lead.acc,
        };
        let lookup = |i: usize| {
            neighbours
                .iter()
                .find(|n| n.id == i)
                .and_then(|n| n.latest.as_ref())
                .map(|b| b.values)
                // `hears` only names senders we waited for, so this is never reached.
                .unwrap_or([f64::NAN; cohort_ipc_schema::BROADCAST_LEN])
        };
        let (input, extras) = agent.command(&own.state, &leader_sample, &active, &lookup);
        let msg = Command {
            header: header(j as u32, k, t),
            vehicle: j as u32,
            kind,
            input,
            extras,
            dropped: agent.dropped(),
        };
        send(&command, msg, &command_name)?;
        plant_wake.notify();
    }
    tracing::info!(vehicle = j, stats = ?waiter.stats(), "agent done");
    Ok(())
}
