//! `cohort-leader`: the virtual leader's reference, published tick by tick.
//!
//! The leader is a pure function of time (`LeaderRole::sample`), so in lockstep it runs up
//! to `LOOKAHEAD` ticks ahead of the plant's clock and is never on the critical path.

use clap::Parser;
use cohort::ipc::process::{CommonArgs, Handshake, exit_code, header, init_process, run_ahead};
use cohort::ipc::transport::{Kind, RECORDER_BUFFER, send};
use cohort::ipc::{Run, Waiter};
use cohort_engine::LeaderRole;
use cohort_ipc_schema::{LeaderSample, RunControl, names, process_index, source};

#[derive(Parser, Debug)]
#[command(
    name = "cohort-leader",
    version,
    about = "cohort's leader process: publishes the virtual leader's reference",
    long_about = "cohort's leader process: publishes the virtual leader's reference \
        trajectory for every tick. Normally started by `cohort run --engine processes`."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    exit_code("cohort-leader", run(&args))
}

fn run(args: &Args) -> anyhow::Result<()> {
    let c = &args.common;
    init_process(c)?;
    let model = c.load_model()?;
    if c.realtime {
        return cohort::realtime::roles::leader(c, &model);
    }
    let m = model.vehicles();
    let run_id = c.run_id.as_str();
    let run = Run::join(run_id, "leader", m)?;
    let handshake = Handshake::new(&run, process_index::LEADER)?;
    let leader_name = names::leader(run_id);
    let publisher = run.publisher::<LeaderSample>(&leader_name, Kind::Leader)?;
    let clock_name = names::clock(run_id);
    let clock = run.subscriber::<RunControl>(&clock_name, Kind::Clock, RECORDER_BUFFER)?;
    let mut wakes = Vec::with_capacity(m + 1);
    for j in 1..=m {
        wakes.push(run.wake_of(&format!("vehicle/{j}"))?);
    }
    wakes.push(run.wake_of("recorder")?);
    let mut waiter = Waiter::new(&run, "leader", c.wait)?.with_budget(c.budget(m));
    handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    tracing::info!("leader started");

    let role = LeaderRole::new(&model);
    let end = run_ahead(
        &mut waiter,
        &clock,
        &clock_name,
        model.ticks(),
        |k| {
            let s = role.sample(k);
            let msg = LeaderSample {
                header: header(source::LEADER, k, s.t),
                pose: s.pose,
                vel: s.vel,
                acc: s.acc,
            };
            send(&publisher, msg, &leader_name)?;
            Ok(())
        },
        || wakes.iter().for_each(|w| w.notify()),
    )?;
    tracing::info!(?end, stats = ?waiter.stats(), "leader done");
    Ok(())
}
