//! The plant task: the physics of every vehicle, and the run's clock.
//!
//! * [`Phase::Sense`] of tick `k`: announce `k` on the clock every `CLOCK_BATCH` ticks (the
//!   leader and the topology manager run from it), then publish every vehicle's
//!   `SensorSample{k}`.
//! * [`Phase::Actuate`] of tick `k`: with the topology in force and every vehicle's command,
//!   publish the inputs it applies (`PlantStep::inputs`: hold or brake for a disabled
//!   vehicle) for the recorder, and integrate to `k+1` with `PlantStep::advance_with` (the
//!   last tick is recorded, not advanced). A divergence is reported as an event and a
//!   `DIVERGED` clock message; the normal end as `DONE`. Both carry the saturation count.
//!
//! A vehicle whose command of tick `k` will not come (its process is gone) gets its
//! `faults.on_disable` input, as a disabled one. With a command timeout (the process
//! engine's, `[realtime] command_timeout`), a command older than it counts as lost, as a
//! motor controller's command timeout would: the vehicle gets its `faults.on_disable`
//! input until a fresh one comes, logged as `command-timeout` and `command-resumed`. When
//! every command is of tick `k` (lockstep) the timeout never fires.

use cohort_engine::{Divergence, Freshness, Input, Model, PlantStep, Series, StepTimes, timed};
use cohort_ipc_schema::graph::CLOCK_BATCH;
use cohort_ipc_schema::{
    Applied, Command, EventRecord, MAX_VEHICLES, Role, RunControl, SensorSample, Service, Topology,
    control, source,
};

use crate::port::{Inbox, Outbox, PortError};
use crate::ports::{Ports, Transport};
use crate::task::{Ctx, End, Flow, Phase, Ready, Schedule, Task};
use crate::wire;

pub struct PlantTask {
    model: Model,
    step: PlantStep,
    sensors: Vec<Outbox<SensorSample>>,
    commands: Vec<Inbox<Command>>,
    topology: Inbox<Topology>,
    clock: Outbox<RunControl>,
    applied: Outbox<Applied>,
    events: Outbox<EventRecord>,
    inputs: Vec<Input>,
    /// The command timeout, if the engine applies one.
    timeout: Option<Freshness>,
    /// Bit `j-1`: vehicle `j`'s command is too old (since the `command-timeout` event).
    timed_out: u64,
    /// `command-timeout` events so far.
    timeouts: u64,
    /// Bit `j-1`: vehicle `j`'s command of the tick being actuated will not come (found
    /// by [`Task::ready`]).
    gone: u64,
    /// Scratch: what one vehicle's range sensor sees (`[safety]`).
    sensed: Vec<cohort_agents::safety::Sensed>,
    /// Times each vehicle's sensing, if handed ([`PlantTask::time_with`]).
    times: Option<StepTimes>,
}

impl PlantTask {
    /// The plant of `model`; `command_timeout`: whether it applies `[realtime]
    /// command_timeout` (the process engine does; the in-process engine's slow-control
    /// emulation holds every command for as long as it takes).
    pub fn open<X: Transport>(
        model: &Model,
        ports: &Ports<X>,
        command_timeout: bool,
    ) -> Result<PlantTask, PortError> {
        let m = model.vehicles();
        let mut sensors = Vec::with_capacity(m);
        let mut commands = Vec::with_capacity(m);
        for j in 1..=m {
            sensors.push(ports.outbox(Service::Sensor(j))?);
            commands.push(ports.inbox(Service::Command(j))?);
        }
        let rt = model.r.realtime;
        Ok(PlantTask {
            step: PlantStep::new(model),
            sensors,
            commands,
            topology: ports.inbox(Service::Topology)?,
            clock: ports.outbox(Service::Clock)?,
            applied: ports.outbox(Service::Applied)?,
            events: ports.outbox(Service::PlantEvents)?,
            inputs: vec![[0.0; 2]; m],
            timeout: command_timeout
                .then(|| Freshness::from_seconds(rt.command_timeout, model.dt())),
            timed_out: 0,
            timeouts: 0,
            gone: 0,
            sensed: Vec::new(),
            times: None,
            model: model.clone(),
        })
    }

    fn control(&mut self, tick: u64, command: u32, arg: u64) -> Result<(), PortError> {
        let msg = RunControl {
            header: wire::header(source::PLANT, tick, self.model.time(tick)),
            command,
            reserved: 0,
            arg,
        };
        self.clock.send(msg)
    }

    fn event(&mut self, tick: u64, kind: &str, detail: &str) -> anyhow::Result<()> {
        let header = wire::header(source::PLANT, tick, self.model.time(tick));
        self.events.send(EventRecord::new(header, kind, detail)?)?;
        Ok(())
    }

    /// Reports a refused step: a `diverged` event for events.csv and DIVERGED on the
    /// clock, which ends the run.
    fn diverged(&mut self, k: u64, d: &Divergence) -> anyhow::Result<()> {
        let text = d.to_string();
        tracing::warn!("{text}");
        self.event(k, "diverged", &text)?;
        self.control(k, control::DIVERGED, self.step.saturations())?;
        Ok(())
    }

    /// Takes each alive vehicle's command into `inputs`, or, past the command timeout,
    /// takes the vehicle out of `alive` (it gets its `on_disable` input). Logs the
    /// timeouts and the recoveries.
    fn take_commands(&mut self, k: u64, alive: &mut u64) -> anyhow::Result<()> {
        let timeout = self.timeout;
        let fresh = |tick| timeout.is_none_or(|t| t.fresh(tick, k));
        for j in 0..self.commands.len() {
            let bit = 1u64 << j;
            if *alive & bit == 0 {
                continue;
            }
            let latest = self.commands[j].latest().copied();
            match latest {
                Some(cmd) if fresh(cmd.header.tick) => {
                    self.commands[j].used(k);
                    self.inputs[j] = cmd.input;
                    if self.timed_out & bit != 0 {
                        self.timed_out &= !bit;
                        self.event(
                            k,
                            "command-resumed",
                            &format!("vehicle={} command_tick={}", j + 1, cmd.header.tick),
                        )?;
                    }
                }
                // Too old, or none yet: lost once the timeout has passed since the last
                // one (or since the start).
                other => {
                    let since = other.map_or(0, |c| c.header.tick);
                    if !fresh(since) {
                        if self.timed_out & bit == 0 {
                            self.timed_out |= bit;
                            self.timeouts += 1;
                            let last = other
                                .map_or_else(|| "none".to_string(), |c| c.header.tick.to_string());
                            let timeout = timeout.map_or(0, |t| t.max_age_ticks);
                            self.event(
                                k,
                                "command-timeout",
                                &format!(
                                    "vehicle={} command_tick={last} timeout_ticks={timeout}",
                                    j + 1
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

    /// Times every vehicle's range sensing into `times` (`cohort bench safety`).
    pub fn time_with(&mut self, times: StepTimes) {
        self.times = Some(times);
    }

    fn sense(&mut self, k: u64) -> anyhow::Result<()> {
        if k.is_multiple_of(CLOCK_BATCH) {
            self.control(k, control::TICK, 0)?;
        }
        let t = self.model.time(k);
        let states = self.step.states();
        for (j, (out, x)) in self.sensors.iter_mut().zip(states).enumerate() {
            let sensed = &mut self.sensed;
            timed(
                self.times.as_ref(),
                || cohort_engine::sense_for(&self.model, states, j + 1, sensed),
                |_| Series::Sense,
            );
            out.send(wire::sensor_msg(j + 1, k, t, x, &self.sensed))?;
        }
        Ok(())
    }

    fn actuate(&mut self, k: u64) -> anyhow::Result<Flow> {
        let t = self.model.time(k);
        // A vehicle without a command gets its on_disable input, as a disabled one.
        let mut alive = self.topology.latest().map_or(u64::MAX, |t| t.alive) & !self.gone;
        self.take_commands(k, &mut alive)?;
        let mut msg = Applied {
            header: wire::header(source::PLANT, k, t),
            vehicles: self.inputs.len() as u32,
            reserved: 0,
            saturations: self.step.saturations(),
            inputs: [[0.0; 2]; MAX_VEHICLES],
        };
        for (slot, u) in msg
            .inputs
            .iter_mut()
            .zip(self.step.inputs(&self.inputs, alive))
        {
            *slot = u;
        }
        self.applied.send(msg)?;
        if k < self.model.ticks()
            && let Err(d) = self.step.advance_with(&self.inputs, alive)
        {
            self.diverged(k, &d)?;
            return Ok(Flow::End(End::Diverged(k)));
        }
        Ok(Flow::Next)
    }
}

impl Task for PlantTask {
    fn role(&self) -> Role {
        Role::Plant
    }

    fn schedule(&self) -> Schedule {
        Schedule::EveryTick {
            rate_hz: self.model.r.realtime.plant_rate,
            phase: 0.0,
        }
    }

    fn phases(&self) -> &'static [Phase] {
        &[Phase::Sense, Phase::Actuate]
    }

    fn ready(&mut self, phase: Phase, k: u64, ctx: &Ctx) -> Result<Ready, PortError> {
        if phase != Phase::Actuate {
            return Ok(Ready::Yes);
        }
        // Every agent computes a command every tick (a disabled one sends zeros): all of
        // them, and the topology in force. A vehicle whose command will not come: its
        // process is gone.
        let mut all = self.topology.poll(k)?;
        self.gone = 0;
        for (j, c) in self.commands.iter_mut().enumerate() {
            if !c.poll(k)? {
                if ctx.is_lost(j + 1) {
                    self.gone |= 1 << j;
                } else {
                    all = false;
                }
            }
        }
        Ok(Ready::when(all))
    }

    fn awaits(&self, phase: Phase, k: u64) -> String {
        match phase {
            Phase::Actuate => format!("the topology and the commands of tick {k}"),
            _ => format!("nothing at tick {k}"),
        }
    }

    fn process(&mut self, phase: Phase, k: u64, _ctx: &mut Ctx) -> anyhow::Result<Flow> {
        match phase {
            Phase::Sense => self.sense(k).map(|()| Flow::Next),
            Phase::Actuate => self.actuate(k),
            _ => Ok(Flow::Next),
        }
    }

    fn finish(&mut self, ctx: &mut Ctx, end: End) -> anyhow::Result<()> {
        if end == End::Done {
            let ticks = self.model.ticks();
            self.control(ticks, control::DONE, self.step.saturations())?;
        }
        ctx.count("command_timeouts", self.timeouts);
        Ok(())
    }
}
