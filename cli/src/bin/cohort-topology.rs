//! `cohort-topology`: the topology manager, the single authority over which links are in
//! force at each tick.
//!
//! In lockstep the schedule is a pure function of time (`TopologyRole::at`), so the manager
//! runs up to `LOOKAHEAD` ticks ahead of the plant's clock. For each tick it first
//! publishes that tick's events (switches, faults) on `events/topology`, then the
//! `Topology{k}` message that says how many events preceded it.

use clap::Parser;
use cohort::ipc::process::{CommonArgs, Handshake, header, init_process, run_ahead};
use cohort::ipc::transport::{Kind, RECORDER_BUFFER, send};
use cohort::ipc::{Run, Waiter};
use cohort_engine::TopologyRole;
use cohort_ipc_schema::{EventRecord, RunControl, Topology, names, process_index, source};

#[derive(Parser, Debug)]
#[command(
    name = "cohort-topology",
    version,
    about = "cohort's topology manager process: publishes the links in force",
    long_about = "cohort's topology manager process: publishes, for every tick, the links \
        in force (switching schedule, faults) and the events for events.csv. Normally \
        started by `cohort run --engine processes`."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cohort-topology: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    let c = &args.common;
    init_process(c)?;
    let model = c.load_model()?;
    let m = model.vehicles();
    let run_id = c.run_id.as_str();
    let run = Run::join(run_id, "topology", m)?;
    let handshake = Handshake::new(&run, process_index::TOPOLOGY)?;
    let topo_name = names::topology(run_id);
    let publisher = run.publisher::<Topology>(&topo_name, Kind::Topology)?;
    let events_name = names::events(run_id, "topology");
    let events = run.publisher::<EventRecord>(&events_name, Kind::Events)?;
    let clock_name = names::clock(run_id);
    let clock = run.subscriber::<RunControl>(&clock_name, Kind::Clock, RECORDER_BUFFER)?;
    let mut wakes = Vec::with_capacity(m + 1);
    for j in 1..=m {
        wakes.push(run.wake_of(&format!("vehicle/{j}"))?);
    }
    wakes.push(run.wake_of("plant")?);
    wakes.push(run.wake_of("recorder")?);
    let mut waiter = Waiter::new(&run, "topology", c.wait)?.with_budget(c.budget(m));
    handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    tracing::info!("topology manager started");

    let mut role = TopologyRole::new(&model);
    let end = run_ahead(
        &mut waiter,
        &clock,
        &clock_name,
        model.ticks(),
        |k| {
            let t = model.time(k);
            let (active, happened) = role.at(k);
            for e in &happened {
                let record =
                    EventRecord::new(header(source::TOPOLOGY, e.tick, t), e.kind, &e.detail)?;
                send(&events, record, &events_name)?;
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
            send(&publisher, msg, &topo_name)?;
            Ok(())
        },
        || wakes.iter().for_each(|w| w.notify()),
    )?;
    tracing::info!(?end, stats = ?waiter.stats(), "topology manager done");
    Ok(())
}
