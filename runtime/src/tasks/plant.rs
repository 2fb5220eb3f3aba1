//! The plant task: the physics of every vehicle, and the run's clock.
//!
//! Each tick `k`: announce `k` on the clock every `CLOCK_BATCH` ticks (the leader and the
//! topology manager run from it), publish every vehicle's `SensorSample{k}`, gather the
//! topology in force and every vehicle's command, publish the inputs it applies
//! (`PlantRole::inputs`: hold or brake for a disabled vehicle) for the recorder, and
//! integrate to `k+1` with `PlantRole::advance_with` (the last tick is not advanced, as in
//! the in-process engine). A divergence is reported as an event and a `DIVERGED` clock
//! message; the normal end as `DONE`. Both carry the torque saturation count.
//!
//! In lockstep the gather waits for the commands of tick `k` (a vehicle whose process
//! died, announced on `vehicle-lost`, is left out). In realtime it takes the newest
//! command of each vehicle and holds it; a command older than `[realtime]
//! command_timeout` counts as lost, as a motor controller's command timeout would: the
//! vehicle gets its `faults.on_disable` input until a fresh one comes, logged as
//! `command-timeout` and `command-resumed` in `events.csv`. In lockstep every command is
//! of tick `k`, so the timeout never fires.

use anyhow::Context;
use cohort_engine::{Divergence, Freshness, Input, Model, PlantRole};
use cohort_ipc::transport::CLOCK_BATCH;
use cohort_ipc::{Kind, Wake};
use cohort_ipc_schema::{
    Applied, Command, EventRecord, MAX_VEHICLES, RunControl, SensorSample, Topology, control,
    names, source,
};

use crate::control::LostWatch;
use crate::ports::{Depth, Inbox, Outbox, Ports};
use crate::task::{End, Flow, Io, Schedule, Task};
use crate::timing::LinkId;
use crate::wire;

/// How many ticks back the plant remembers when it published each sensor sample, for the
/// end-to-end time of the commands computed from them.
const SENT_RING: usize = 4096;

pub struct PlantTask {
    model: Model,
    role: PlantRole,
    sensors: Vec<Outbox<SensorSample>>,
    commands: Vec<Inbox<Command>>,
    topology: Inbox<Topology>,
    clock: Outbox<RunControl>,
    applied: Outbox<Applied>,
    events: Outbox<EventRecord>,
    /// Who runs from the clock: the leader, the topology manager, the recorder.
    clock_wakes: Vec<Wake>,
    lost: LostWatch,
    inputs: Vec<Input>,
    /// The command timeout.
    freshness: Freshness,
    /// Bit `j-1`: vehicle `j`'s command is too old (since the `command-timeout` event).
    timed_out: u64,
    /// `command-timeout` events so far.
    timeouts: u64,
    /// `(tick, ns)`: when the sensor samples of a recent tick were published.
    sent: Vec<(u64, u64)>,
    /// Per vehicle: the tick of the last command whose end-to-end time was measured.
    measured: Vec<Option<u64>>,
    links: Vec<LinkId>,
    /// Scratch: what one vehicle's range sensor sees (`[safety]`).
    sensed: Vec<cohort_agents::safety::Sensed>,
}

impl PlantTask {
    pub fn open(model: &Model, ports: &Ports) -> anyhow::Result<PlantTask> {
        let m = model.vehicles();
        let run_id = ports.run.run_id();
        let mut sensors = Vec::with_capacity(m);
        let mut commands = Vec::with_capacity(m);
        for j in 1..=m {
            let wake = ports.wakes([format!("vehicle/{j}").as_str()])?;
            sensors.push(
                ports
                    .outbox(names::sensor(run_id, j), Kind::Sensor)?
                    .waking(wake),
            );
            commands.push(ports.inbox(names::command(run_id, j), Kind::Command, Depth::Step)?);
        }
        let topology = ports.inbox(names::topology(run_id), Kind::Topology, Depth::Ahead)?;
        let rt = model.r.realtime;
        Ok(PlantTask {
            role: PlantRole::new(model),
            sensors,
            commands,
            topology,
            clock: ports.outbox(names::clock(run_id), Kind::Clock)?,
            applied: ports.outbox(names::applied(run_id), Kind::Applied)?,
            events: ports.outbox(names::events(run_id, "plant"), Kind::Events)?,
            clock_wakes: ports.wakes(["leader", "topology", "recorder"])?,
            lost: LostWatch::new(ports.run)?,
            inputs: vec![[0.0; 2]; m],
            freshness: Freshness::from_seconds(rt.command_timeout, model.dt()),
            timed_out: 0,
            timeouts: 0,
            sent: vec![(u64::MAX, 0); SENT_RING],
            measured: vec![None; m],
            links: Vec::new(),
            sensed: Vec::new(),
            model: model.clone(),
        })
    }

    fn control(&self, tick: u64, command: u32, arg: u64) -> anyhow::Result<()> {
        let msg = RunControl {
            header: wire::header(source::PLANT, tick, self.model.time(tick)),
            command,
            reserved: 0,
            arg,
        };
        self.clock.send(msg)?;
        self.clock_wakes.iter().for_each(Wake::notify);
        Ok(())
    }

    fn event(&self, tick: u64, kind: &str, detail: &str) -> anyhow::Result<()> {
        let header = wire::header(source::PLANT, tick, self.model.time(tick));
        self.events.send(EventRecord::new(header, kind, detail)?)?;
        Ok(())
    }

    /// Reports a refused step: a `diverged` event for events.csv and DIVERGED on the
    /// clock, which ends the run.
    fn diverged(&self, k: u64, d: &Divergence) -> anyhow::Result<()> {
        let text = d.to_string();
        tracing::warn!("{text}");
        self.event(k, "diverged", &text)?;
        self.control(k, control::DIVERGED, self.role.saturations())
    }

    /// Takes each alive vehicle's command into `inputs`, or, past the command timeout,
    /// takes the vehicle out of `alive` (it gets its `on_disable` input). Logs the
    /// timeouts and the recoveries, and measures ages in realtime.
    fn take_commands(&mut self, k: u64, alive: &mut u64, io: &mut Io) -> anyhow::Result<()> {
        if io.meter.is_on() && self.links.is_empty() {
            for j in 1..=self.commands.len() {
                self.links
                    .push(io.meter.link(format!("vehicle/{j} -> plant")));
            }
        }
        let now = io.now_ns();
        for j in 0..self.commands.len() {
            let bit = 1u64 << j;
            if *alive & bit == 0 {
                continue;
            }
            let latest = self.commands[j].latest().copied();
            match latest {
                Some(cmd) if self.freshness.fresh(cmd.header.tick, k) => {
                    self.inputs[j] = cmd.input;
                    if self.timed_out & bit != 0 {
                        self.timed_out &= !bit;
                        self.event(
                            k,
                            "command-resumed",
                            &format!("vehicle={} command_tick={}", j + 1, cmd.header.tick),
                        )?;
                    }
                    if io.meter.is_on() {
                        io.meter
                            .age(self.links[j], now.saturating_sub(cmd.header.send_time_ns));
                        let tick = cmd.header.tick;
                        let (sent_tick, sent_ns) = self.sent[tick as usize % SENT_RING];
                        if self.measured[j] != Some(tick) && sent_tick == tick {
                            io.meter.end_to_end(now.saturating_sub(sent_ns));
                            self.measured[j] = Some(tick);
                        }
                    }
                }
                // Too old, or none yet: lost once the timeout has passed since the last
                // one (or since the start).
                other => {
                    let since = other.map_or(0, |c| c.header.tick);
                    if !self.freshness.fresh(since, k) {
                        if self.timed_out & bit == 0 {
                            self.timed_out |= bit;
                            self.timeouts += 1;
                            let last = other
                                .map_or_else(|| "none".to_string(), |c| c.header.tick.to_string());
                            self.event(
                                k,
                                "command-timeout",
                                &format!(
                                    "vehicle={} command_tick={last} timeout_ticks={}",
                                    j + 1,
                                    self.freshness.max_age_ticks
                                ),
                            )?;
                        }
                        *alive &= !bit;
                    }
                }
            }
        }
        Ok(())
    }
}

impl Task for PlantTask {
    fn name(&self) -> String {
        "plant".into()
    }

    fn schedule(&self) -> Schedule {
        Schedule::Stepped {
            rate_hz: self.model.r.realtime.plant_rate,
            catch_up: true,
            phase: 0.0,
        }
    }

    fn process(&mut self, k: u64, io: &mut Io) -> anyhow::Result<Flow> {
        let t = self.model.time(k);
        if k.is_multiple_of(CLOCK_BATCH) {
            self.control(k, control::TICK, 0)?;
        }
        self.sent[k as usize % SENT_RING] = (k, io.now_ns());
        let states = self.role.states();
        for (j, (out, x)) in self.sensors.iter().zip(states).enumerate() {
            cohort_engine::sense_for(&self.model, states, j + 1, &mut self.sensed);
            out.send_and_wake(wire::sensor_msg(j + 1, k, t, x, &self.sensed))?;
        }
        // Every agent computes a command every tick (as in the in-process engine; a
        // disabled one sends zeros), so gather all of them, and the topology in force.
        // Vehicles whose command of tick k will not come: their process is gone.
        let mut gone = 0u64;
        let (topology, commands, lost) = (&mut self.topology, &mut self.commands, &mut self.lost);
        io.gather(
            &|| format!("the topology and the commands of tick {k}"),
            || {
                let mut all = topology.poll(k)?;
                let mut dead = None;
                for (j, c) in commands.iter_mut().enumerate() {
                    if gone >> j & 1 == 0 && !c.poll(k)? {
                        // Only while waiting: a dead agent's command is what we wait for.
                        let dead = match dead {
                            Some(d) => d,
                            None => *dead.insert(lost.poll()?),
                        };
                        if dead >> j & 1 == 1 {
                            gone |= 1 << j;
                        } else {
                            all = false;
                        }
                    }
                }
                Ok(all)
            },
        )
        .with_context(|| format!("plant at tick {k}"))?;
        // A vehicle without a command gets its on_disable input, as a disabled one.
        let mut alive = self.topology.latest().map_or(u64::MAX, |t| t.alive) & !gone;
        self.take_commands(k, &mut alive, io)?;
        let mut msg = Applied {
            header: wire::header(source::PLANT, k, t),
            vehicles: self.inputs.len() as u32,
            reserved: 0,
            saturations: self.role.saturations(),
            inputs: [[0.0; 2]; MAX_VEHICLES],
        };
        for (slot, u) in msg
            .inputs
            .iter_mut()
            .zip(self.role.inputs(&self.inputs, alive))
        {
            *slot = u;
        }
        self.applied.send(msg)?;
        if k < self.model.ticks()
            && let Err(d) = self.role.advance_with(&self.inputs, alive)
        {
            self.diverged(k, &d)?;
            return Ok(Flow::End(End::Diverged(k)));
        }
        Ok(Flow::Next)
    }

    fn finish(&mut self, io: &mut Io, end: End) -> anyhow::Result<()> {
        if end == End::Done {
            let ticks = self.model.ticks();
            self.control(ticks, control::DONE, self.role.saturations())?;
        }
        io.meter.count("command_timeouts", self.timeouts);
        Ok(())
    }
}
