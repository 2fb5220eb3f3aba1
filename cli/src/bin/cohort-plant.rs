//! `cohort-plant`: the physics of every vehicle, and the lockstep clock.
//!
//! Each tick `k`: announce `k` on the clock every `CLOCK_BATCH` ticks (the leader and the
//! topology manager run ahead of it), publish every vehicle's `SensorSample{k}`, wait for
//! the `Topology{k}` (its alive mask) and every vehicle's `Command{k}`, publish the inputs
//! it applies (`PlantRole::inputs`: hold or brake for a disabled vehicle) for the recorder,
//! and integrate to `k+1` with `PlantRole::advance_with` (the last tick is not advanced, as
//! in the in-process engine). A divergence is reported as an event and a `DIVERGED` clock
//! message; the normal end as `DONE`. Both carry the torque saturation count.

use anyhow::Context;
use clap::Parser;
use cohort::ipc::plant_ports::PlantPorts;
use cohort::ipc::process::{CommonArgs, Handshake, exit_code, header, init_process};
use cohort::ipc::transport::{AHEAD_BUFFER, Kind, LOCKSTEP_BUFFER, next_at, send};
use cohort::ipc::{Run, Waiter};
use cohort_engine::PlantRole;
use cohort_ipc_schema::{Command, SensorSample, Topology, control, names, process_index, source};

#[derive(Parser, Debug)]
#[command(
    name = "cohort-plant",
    version,
    about = "cohort's plant process: integrates every vehicle and clocks the lockstep",
    long_about = "cohort's plant process: integrates every vehicle (RK4, input held) and is \
        the lockstep clock of a run. Normally started by `cohort run --engine processes`."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    exit_code("cohort-plant", run(&args))
}

fn run(args: &Args) -> anyhow::Result<()> {
    let c = &args.common;
    init_process(c)?;
    let model = c.load_model()?;
    if c.realtime {
        return cohort::realtime::roles::plant(c, &model);
    }
    let m = model.vehicles();
    let ticks = model.ticks();
    let run_id = c.run_id.as_str();
    let run = Run::join(run_id, "plant", m)?;
    let handshake = Handshake::new(&run, process_index::PLANT)?;

    let mut sensors = Vec::with_capacity(m);
    let mut commands = Vec::with_capacity(m);
    let mut agent_wakes = Vec::with_capacity(m);
    for j in 1..=m {
        let s = names::sensor(run_id, j);
        sensors.push((run.publisher::<SensorSample>(&s, Kind::Sensor)?, s));
        let s = names::command(run_id, j);
        commands.push((
            run.subscriber::<Command>(&s, Kind::Command, LOCKSTEP_BUFFER)?,
            s,
        ));
        agent_wakes.push(run.wake_of(&format!("vehicle/{j}"))?);
    }
    let topo_name = names::topology(run_id);
    let topology = run.subscriber::<Topology>(&topo_name, Kind::Topology, AHEAD_BUFFER)?;
    let ports = PlantPorts::open(&run)?;
    let clock_wakes = [
        run.wake_of("leader")?,
        run.wake_of("topology")?,
        run.wake_of("recorder")?,
    ];
    // Vehicles whose process died: their commands may never come (on_vehicle_loss =
    // "continue"; see cohort::control).
    let mut lost = cohort::control::LostWatch::new(&run)?;
    let mut waiter = Waiter::new(&run, "plant", c.wait)?.with_budget(c.budget(m));
    handshake.ready_and_wait_start(std::time::Duration::from_secs_f64(c.start_timeout))?;
    tracing::info!(vehicles = m, ticks, wait = c.wait.name(), "plant started");

    let mut plant = PlantRole::new(&model);
    let mut inputs = vec![[0.0; 2]; m];
    let started = std::time::Instant::now();
    for k in 0..=ticks {
        let t = model.time(k);
        if k % cohort::ipc::transport::CLOCK_BATCH == 0 {
            ports.control(k, t, control::TICK, 0)?;
            clock_wakes.iter().for_each(|w| w.notify());
        }
        for (j, ((publisher, service), wake)) in sensors.iter().zip(&agent_wakes).enumerate() {
            let sample = SensorSample {
                header: header(source::PLANT, k, t),
                vehicle: (j + 1) as u32,
                alive: 1,
                state: plant.states()[j],
            };
            send(publisher, sample, service)?;
            wake.notify();
        }
        // Every agent computes a command every tick (as in the in-process engine; a
        // disabled one sends zeros), so wait for all of them, and for the topology in force.
        let mut topo: Option<Topology> = None;
        let mut have = vec![false; m];
        let mut missing = m;
        // Vehicles whose command of tick k will not come: their process is gone.
        let mut gone = 0u64;
        waiter
            .wait(
                &|| format!("the topology and the commands of tick {k}"),
                || {
                    if topo.is_none() {
                        topo = next_at(&topology, &topo_name, k)?;
                    }
                    for (j, (subscriber, service)) in commands.iter().enumerate() {
                        if have[j] {
                            continue;
                        }
                        if let Some(cmd) = next_at(subscriber, service, k)? {
                            inputs[j] = cmd.input;
                            have[j] = true;
                            missing -= 1;
                        }
                    }
                    if missing > 0 {
                        // Only while waiting: a dead agent's command is what we wait for.
                        let dead = lost.poll()?;
                        for (j, have) in have.iter_mut().enumerate() {
                            if !*have && dead >> j & 1 == 1 {
                                *have = true;
                                missing -= 1;
                                gone |= 1 << j;
                            }
                        }
                    }
                    Ok((missing == 0 && topo.is_some()).then_some(()))
                },
            )
            .with_context(|| format!("plant at tick {k}"))?;
        // A vehicle without a command gets its on_disable input, as a disabled one.
        let alive = topo.map_or(u64::MAX, |t| t.alive) & !gone;
        ports.applied(&plant, k, t, &inputs, alive)?;
        if k < ticks
            && let Err(d) = plant.advance_with(&inputs, alive)
        {
            ports.diverged(&plant, k, t, &d)?;
            clock_wakes.iter().for_each(|w| w.notify());
            return Ok(());
        }
    }
    ports.control(ticks, model.time(ticks), control::DONE, plant.saturations())?;
    clock_wakes.iter().for_each(|w| w.notify());
    let wall = started.elapsed().as_secs_f64();
    tracing::info!(
        ticks = ticks + 1,
        wall_s = wall,
        ticks_per_s = (ticks + 1) as f64 / wall,
        stats = ?waiter.stats(),
        "plant done"
    );
    // Let the handshake's subscriber see any late STOP before the ports go away.
    let _ = handshake.stop_sent();
    Ok(())
}
