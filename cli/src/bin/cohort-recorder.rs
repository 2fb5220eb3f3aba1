//! `cohort-recorder`: writes the run folder from what the other processes publish.
//!
//! It subscribes to every sensor, command, the leader, the topology, the events and the
//! plant's clock, with back-pressure (no safe overflow, publishers wait when its buffers are
//! full), so it never drops a sample. Rows go through the engine's `RunWriter`, which is
//! what makes `trajectory.csv` equal to the in-process engine's byte for byte, in durable
//! mode (flushed after every recorded tick): whichever other process crashes, every tick
//! recorded up to that moment is on disk. Stopped by a signal, it still records every tick
//! that is complete and writes `summary.json` with an aborted outcome.

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use cohort::ipc::process::{CommonArgs, Handshake, exit_code, init_process};
use cohort::ipc::transport::{Kind, RECORDER_BUFFER, Ticked, receive};
use cohort::ipc::{IpcError, Run, Sub, WaitError, Waiter};
use cohort_engine::ActiveTopology;
use cohort_engine::{EXTRA_LEN, Outcome, RunWriter};
use cohort_ipc_schema::{
    Applied, Command, EventRecord, LeaderSample, RunControl, SensorSample, Topology, control,
    names, process_index,
};

#[derive(Parser, Debug)]
#[command(
    name = "cohort-recorder",
    version,
    about = "cohort's recorder process: writes the run folder",
    long_about = "cohort's recorder process: records every tick of a run into the run \
        folder (trajectory.csv, events.csv, summary.json), never dropping a sample. \
        Normally started by `cohort run --engine processes`."
)]
struct Args {
    /// The run folder to write.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    exit_code("cohort-recorder", run(&args))
}

/// A subscriber with a one-sample look-ahead slot.
struct Slot<T: Ticked> {
    sub: Sub<T>,
    name: String,
    next: Option<T>,
}

impl<T: Ticked> Slot<T> {
    fn new(run: &Run, name: String, kind: Kind) -> Result<Self, IpcError> {
        Ok(Slot {
            sub: run.subscriber(&name, kind, RECORDER_BUFFER)?,
            name,
            next: None,
        })
    }

    /// Whether the sample of tick `k` is in the slot (receiving it if needed).
    fn ready(&mut self, k: u64) -> Result<bool, IpcError> {
        if self.next.is_none() {
            self.next = receive(&self.sub, &self.name)?;
        }
        match &self.next {
            None => Ok(false),
            Some(v) if v.tick() == k => Ok(true),
            Some(v) => Err(IpcError::OutOfStep {
                service: self.name.clone(),
                expected: k,
                got: v.tick(),
            }),
        }
    }

    fn take(&mut self) -> Option<T> {
        self.next.take()
    }
}

/// What the plant's clock said about the end of the run.
#[derive(Debug, Clone, Copy, PartialEq)]
enum End {
    Done { saturations: u64 },
    Diverged { tick: u64, saturations: u64 },
}

enum Step {
    Tick,
    Diverged { tick: u64, saturations: u64 },
}

fn run(args: &Args) -> anyhow::Result<()> {
    let c = &args.common;
    init_process(c)?;
    let model = c.load_model()?;
    if c.realtime {
        return cohort::realtime::roles::recorder(c, &model, &args.out);
    }
    let m = model.vehicles();
    let ticks = model.ticks();
    let run_id = c.run_id.as_str();
    let run = Run::join(run_id, "recorder", m)?;
    let handshake = Handshake::new(&run, process_index::RECORDER)?;

    let mut leader = Slot::<LeaderSample>::new(&run, names::leader(run_id), Kind::Leader)?;
    let mut topology = Slot::<Topology>::new(&run, names::topology(run_id), Kind::Topology)?;
    let mut applied = Slot::<Applied>::new(&run, names::applied(run_id), Kind::Applied)?;
    let mut sensors = Vec::with_capacity(m);
    let mut commands = Vec::with_capacity(m);
    for j in 1..=m {
        sensors.push(Slot::<SensorSample>::new(
            &run,
            names::sensor(run_id, j),
            Kind::Sensor,
        )?);
        commands.push(Slot::<Command>::new(
            &run,
            names::command(run_id, j),
            Kind::Command,
        )?);
    }
    let topo_events_name = names::events(run_id, "topology");
    let topo_events =
        run.subscriber::<EventRecord>(&topo_events_name, Kind::Events, RECORDER_BUFFER)?;
    let plant_events_name = names::events(run_id, "plant");
    let plant_events =
        run.subscriber::<EventRecord>(&plant_events_name, Kind::Events, RECORDER_BUFFER)?;
    let clock_name = names::clock(run_id);
    let clock = run.subscriber::<RunControl>(&clock_name, Kind::Clock, RECORDER_BUFFER)?;
    // Vehicles whose process died: their commands may never come (see cohort::control).
    let mut lost = cohort::control::LostWatch::new(&run)?;
    let mut waiter = Waiter::new(&run, "recorder", c.wait)?.with_budget(c.budget(m));

    let mut writer = RunWriter::create(&model, &args.out, "processes", "lockstep")
        .with_context(|| format!("creating the run folder {}", args.out.display()))?;
    writer.set_durable(true);
    handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    tracing::info!(out = %args.out.display(), "recorder started");

    let mut end: Option<End> = None;
    let poll_clock = |end: &mut Option<End>| -> Result<(), IpcError> {
        while let Some(msg) = receive(&clock, &clock_name)? {
            match msg.command {
                control::DONE => {
                    *end = Some(End::Done {
                        saturations: msg.arg,
                    })
                }
                control::DIVERGED => {
                    *end = Some(End::Diverged {
                        tick: msg.header.tick,
                        saturations: msg.arg,
                    })
                }
                _ => {}
            }
        }
        Ok(())
    };

    let mut states = vec![[0.0; 5]; m];
    let mut inputs = vec![[0.0; 2]; m];
    let mut extras = vec![[0.0; EXTRA_LEN]; m];
    let mut dropped = vec![0u64; m];
    let mut pending_events: Vec<EventRecord> = Vec::new();
    let mut outcome = Outcome::Completed;
    let mut recorded = 0u64;
    for k in 0..=ticks {
        let step = waiter.wait(&|| format!("the samples of tick {k}"), || {
            poll_clock(&mut end)?;
            if let Some(End::Diverged { tick, saturations }) = end
                && tick < k
            {
                return Ok(Some(Step::Diverged { tick, saturations }));
            }
            if !topology.ready(k)? {
                return Ok(None);
            }
            let wanted = topology.next.map_or(0, |t| t.events as usize);
            while pending_events.len() < wanted {
                match receive(&topo_events, &topo_events_name)? {
                    Some(e) => pending_events.push(e),
                    None => return Ok(None),
                }
            }
            if !leader.ready(k)? {
                return Ok(None);
            }
            for s in sensors.iter_mut() {
                if !s.ready(k)? {
                    return Ok(None);
                }
            }
            for (j, s) in commands.iter_mut().enumerate() {
                if !s.ready(k)? && lost.poll()? >> j & 1 == 0 {
                    return Ok(None);
                }
            }
            if !applied.ready(k)? {
                return Ok(None);
            }
            Ok(Some(Step::Tick))
        });
        let step = match step {
            Ok(step) => step,
            Err(WaitError::Stopped) => {
                let why = format!(
                    "stopped at tick {k} of {ticks} (signal {}): another process of the run ended",
                    cohort::ipc::signals::stop_signal()
                );
                tracing::warn!("{why}");
                outcome = Outcome::Aborted(why);
                break;
            }
            Err(e) => return Err(e).with_context(|| format!("recorder at tick {k}")),
        };
        match step {
            Step::Diverged { tick, saturations } => {
                let e = wait_event(&mut waiter, &plant_events, &plant_events_name)?;
                let detail = e.detail()?.to_string();
                writer.event(tick, e.kind()?, &detail)?;
                writer.set_saturations(saturations);
                outcome = Outcome::Diverged(detail);
                break;
            }
            Step::Tick => {}
        }
        for e in pending_events.drain(..) {
            writer.event(e.header.tick, e.kind()?, e.detail()?)?;
        }
        let topo = topology.take().context("topology vanished")?;
        let lead = leader.take().context("leader sample vanished")?;
        let plant_step = applied.take().context("applied inputs vanished")?;
        let mut gone = 0u64;
        for j in 0..m {
            let s = sensors[j].take().context("sensor sample vanished")?;
            states[j] = s.state;
            inputs[j] = plant_step.inputs[j];
            match commands[j].take() {
                Some(cmd) => {
                    extras[j] = cmd.extras;
                    dropped[j] = cmd.dropped;
                }
                // Its process is gone (checked above): lost from this tick on.
                None => gone |= 1 << j,
            }
        }
        let sample = cohort_engine::LeaderSample {
            t: lead.header.sim_time,
            pose: lead.pose,
            vel: lead.vel,
            acc: lead.acc,
        };
        let active = ActiveTopology {
            graph: topo.graph,
            epoch: topo.epoch,
            links: topo.links,
            leader_links: topo.leader_links,
            alive: topo.alive & !gone,
        };
        let max_pos = writer.record_with(k, &sample, &states, &inputs, &extras, &active)?;
        recorded = k + 1;
        // The scenario's divergence bound, checked where the errors are known: as in the
        // in-process engine the run ends here, before the plant would advance.
        if let Some(why) = model.divergence(k, max_pos) {
            writer.event(k, "diverged", &why)?;
            writer.set_saturations(plant_step.saturations);
            outcome = Outcome::Diverged(why);
            break;
        }
    }
    if matches!(outcome, Outcome::Completed) {
        // The DONE message follows the last commands; it carries the saturation count.
        let done = waiter.wait(&|| "the plant's DONE".to_string(), || {
            poll_clock(&mut end)?;
            Ok(end)
        });
        match done {
            Ok(End::Done { saturations }) | Ok(End::Diverged { saturations, .. }) => {
                writer.set_saturations(saturations)
            }
            Err(WaitError::Stopped) => {
                outcome = Outcome::Aborted("stopped before the plant's end of run".into())
            }
            Err(e) => return Err(e).context("recorder waiting for the end of the run"),
        }
    }
    writer.add_link_drops(dropped.iter().sum());
    let summary = writer.finish(outcome).context("writing summary.json")?;
    tracing::info!(recorded, outcome = %summary.outcome, stats = ?waiter.stats(), "recorder done");
    Ok(())
}

fn wait_event(
    waiter: &mut Waiter,
    sub: &Sub<EventRecord>,
    name: &str,
) -> anyhow::Result<EventRecord> {
    Ok(waiter.wait(&|| format!("an event on {name}"), || receive(sub, name))?)
}
