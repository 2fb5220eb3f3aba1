//! The recorder task: writes the run folder from what the other tasks publish, through the
//! engine's `RunWriter`: a row per tick, the events, the divergence bound, the summary.
//! Every engine records through it, which is what makes their `trajectory.csv` equal byte
//! for byte.
//!
//! [`Phase::Record`] of tick `k` needs the topology of tick `k` and the events it counts,
//! the leader's sample, every vehicle's sensor sample, every command (or the knowledge that
//! its vehicle's process is gone) and the inputs the plant applied. Before the row it
//! writes the topology's events of the tick (and any older ones left over), the plant's
//! events of earlier ticks, and `vehicle-silent` for a vehicle whose commands stopped
//! (which a replay needs). When the plant diverged, the next tick is the plant's
//! `diverged` event and the end.
//!
//! After each tick's row it publishes the tick as a `Frame` on `observe/frame`, and each
//! `events.csv` row on `observe/events`, for whoever observes the run (only when someone
//! does: a frame nobody reads is not made).
//!
//! How the samples come in is the driver's: in lockstep every tick in order, waiting; in
//! realtime the services overwrite their oldest sample so that a slow recorder never holds
//! a producer's timer, and the driver hands in each tick that came in completely, skipping
//! (and the recorder counting) those an overflow broke; the commands are the newest each
//! vehicle sent.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use cohort_engine::{EXTRA_LEN, Input, Model, Outcome, RunWriter, State, Summary, WriterTuning};
use cohort_ipc_schema::{
    Applied, Command, EventRecord, Frame, LeaderSample, Role, RunCommand, RunControl, SensorSample,
    Service, Topology, source,
};

use crate::port::{Inbox, Outbox, PortError};
use crate::ports::{Ports, Transport};
use crate::task::{Ctx, End, Flow, Phase, Ready, Schedule, Task};
use crate::wire;

/// How the recorder writes its folder: what `summary.json` says of the engine and the
/// mode, and how the trajectory is written.
#[derive(Debug, Clone, Copy)]
pub struct RecorderSetup {
    /// `summary.json`'s `engine`.
    pub engine: &'static str,
    /// `summary.json`'s `mode`.
    pub mode: &'static str,
    /// Write the trajectory (a campaign keeps only the summary and the events).
    pub trajectory: bool,
    /// How the trajectory is written (a durable recorder writes on its own thread, not on
    /// a writer thread, whatever this says).
    pub writer: WriterTuning,
    /// Flush after every tick, so that whichever other process crashes every tick
    /// recorded up to then is on disk (the lockstep processes).
    pub durable: bool,
}

pub struct RecorderTask {
    model: Model,
    out: PathBuf,
    writer: Option<RunWriter>,
    topology: Inbox<Topology>,
    leader: Inbox<LeaderSample>,
    applied: Inbox<Applied>,
    sensors: Vec<Inbox<SensorSample>>,
    commands: Vec<Inbox<Command>>,
    topology_events: Inbox<EventRecord>,
    plant_events: Inbox<EventRecord>,
    clock: Inbox<RunControl>,
    /// What observers read: a frame per tick, the events as written.
    frames: Outbox<Frame>,
    observed_events: Outbox<EventRecord>,
    /// Scratch of one tick's frame (6 kB, on the heap).
    frame: Box<Frame>,
    errors: Vec<[f64; 2]>,
    references: Vec<[f64; 2]>,
    /// Rows written to `events.csv` so far.
    logged: u64,
    /// The plant's DONE or DIVERGED.
    end: Option<RunCommand>,
    /// Bit `j-1`: vehicle `j`'s command of the tick being recorded will not come (found by
    /// [`Task::ready`]).
    gone: u64,
    /// The vehicles logged as `vehicle-silent` so far.
    silent: u64,
    /// Scratch of one tick's row.
    states: Vec<State>,
    inputs: Vec<Input>,
    extras: Vec<[f64; EXTRA_LEN]>,
    filter: Vec<u32>,
    /// Per vehicle: the last `Command::dropped` (samples dropped at that agent so far).
    dropped: Vec<u64>,
    outcome: Option<Outcome>,
    /// The next tick to record.
    next: u64,
    /// Ticks that never came in completely.
    skipped: u64,
}

impl RecorderTask {
    pub fn open<X: Transport>(
        model: &Model,
        ports: &Ports<X>,
        out: &Path,
        setup: RecorderSetup,
    ) -> anyhow::Result<RecorderTask> {
        let m = model.vehicles();
        let mut sensors = Vec::with_capacity(m);
        let mut commands = Vec::with_capacity(m);
        for j in 1..=m {
            sensors.push(ports.inbox(Service::Sensor(j))?);
            commands.push(ports.inbox(Service::Command(j))?);
        }
        // A durable tick waits for the writer thread to have written it: a thread of its
        // own would then only add two thread wake-ups per tick to the lockstep.
        let tuning = WriterTuning {
            pipelined: setup.writer.pipelined && !setup.durable,
            ..setup.writer
        };
        let mut writer = RunWriter::create_formatted(
            model,
            out,
            setup.engine,
            setup.mode,
            setup.trajectory,
            tuning,
        )
        .with_context(|| format!("creating the run folder {}", out.display()))?;
        writer.set_durable(setup.durable);
        Ok(RecorderTask {
            writer: Some(writer),
            topology: ports.inbox(Service::Topology)?,
            leader: ports.inbox(Service::Leader)?,
            applied: ports.inbox(Service::Applied)?,
            sensors,
            commands,
            topology_events: ports.inbox(Service::TopologyEvents)?,
            plant_events: ports.inbox(Service::PlantEvents)?,
            clock: ports.inbox(Service::Clock)?,
            frames: ports.outbox(Service::Frame)?,
            observed_events: ports.outbox(Service::ObservedEvents)?,
            frame: Box::new(wire::frame_msg(m, model.ticks())),
            errors: vec![[0.0; 2]; m],
            references: vec![[0.0; 2]; m],
            logged: 0,
            end: None,
            gone: 0,
            silent: 0,
            states: vec![[0.0; 5]; m],
            inputs: vec![[0.0; 2]; m],
            extras: vec![[0.0; EXTRA_LEN]; m],
            filter: vec![cohort_engine::FILTER_IDLE; m],
            dropped: vec![0; m],
            outcome: None,
            next: 0,
            skipped: 0,
            out: out.to_path_buf(),
            model: model.clone(),
        })
    }

    fn writer(&mut self) -> anyhow::Result<&mut RunWriter> {
        self.writer
            .as_mut()
            .ok_or_else(|| anyhow!("the run folder {} is closed", self.out.display()))
    }

    /// Writes a row of `events.csv`, and hands it to the observers.
    fn log(&mut self, tick: u64, kind: &str, detail: &str) -> anyhow::Result<()> {
        self.writer()?.event(tick, kind, detail)?;
        self.logged += 1;
        if self.observed_events.listened() {
            let header = wire::header(source::RECORDER, tick, tick as f64 * self.model.dt());
            match EventRecord::new(header, kind, detail) {
                Ok(record) => self.observed_events.send(record)?,
                // Written in full to the folder; only an observer misses it.
                Err(e) => tracing::debug!("event of tick {tick} not observed: {e}"),
            }
        }
        Ok(())
    }

    /// Hands tick `k`'s row to the observers, if any.
    fn observe(
        &mut self,
        k: u64,
        leader: &cohort_engine::LeaderSample,
        active: &cohort_engine::ActiveTopology,
    ) -> anyhow::Result<()> {
        if !self.frames.listened() {
            return Ok(());
        }
        let writer = self.writer.as_ref().context("the run folder is closed")?;
        for (j, x) in self.states.iter().enumerate() {
            let (pos, head) = writer.errors(j, x, leader);
            self.errors[j] = [pos, head];
            self.references[j] = writer.reference(j, leader);
        }
        let row = wire::FrameRow {
            tick: k,
            leader,
            states: &self.states,
            inputs: &self.inputs,
            errors: &self.errors,
            references: &self.references,
            topology: active,
            filter: &self.filter,
            connected: writer.connected(),
            events: self.logged,
        };
        wire::fill_frame(&mut self.frame, &row);
        self.frames.send(*self.frame)?;
        Ok(())
    }

    /// Takes the plant's end-of-run messages off the clock.
    fn read_clock(&mut self) -> Result<(), PortError> {
        self.clock.drain()?;
        while let Some(msg) = self.clock.take() {
            let command = RunCommand::of(&msg);
            if let Some(RunCommand::Done { .. } | RunCommand::Diverged { .. }) = command {
                self.end = command;
            }
        }
        Ok(())
    }

    /// The plant's divergence, if it happened before tick `k`: its tick and saturations.
    fn diverged_before(&self, k: u64) -> Option<(u64, u64)> {
        match self.end {
            Some(RunCommand::Diverged { tick, saturations }) if tick < k => {
                Some((tick, saturations))
            }
            _ => None,
        }
    }

    /// Writes the queued events of `inbox` whose tick is below `before`.
    fn write_events(&mut self, plant: bool, before: u64) -> anyhow::Result<()> {
        loop {
            let inbox = if plant {
                &mut self.plant_events
            } else {
                &mut self.topology_events
            };
            if inbox.latest().is_none_or(|e| e.header.tick >= before) {
                return Ok(());
            }
            let Some(e) = inbox.take() else {
                return Ok(());
            };
            self.log(e.header.tick, e.kind()?, e.detail()?)?;
        }
    }

    /// The topology events of tick `k` are all in (the topology counts them).
    fn events_in(&self, k: u64) -> bool {
        let wanted = self.topology.latest().map_or(0, |t| t.events as usize);
        self.topology_events
            .queue()
            .filter(|e| e.header.tick == k)
            .count()
            >= wanted
    }

    /// The divergence the plant reported: its event, and the end.
    fn record_divergence(&mut self, tick: u64, saturations: u64) -> anyhow::Result<Flow> {
        self.write_events(false, tick + 1)?;
        let mut detail = None;
        while let Some(e) = self.plant_events.take() {
            if e.kind()? == "diverged" && detail.is_none() {
                detail = Some(e.detail()?.to_string());
            }
            self.log(e.header.tick, e.kind()?, e.detail()?)?;
        }
        let detail = detail.unwrap_or_else(|| format!("the plant diverged at tick {tick}"));
        self.writer()?.set_saturations(saturations);
        self.outcome = Some(Outcome::Diverged(detail));
        Ok(Flow::End(End::Diverged(tick)))
    }

    fn record(&mut self, k: u64) -> anyhow::Result<Flow> {
        if let Some((tick, saturations)) = self.diverged_before(k) {
            return self.record_divergence(tick, saturations);
        }
        // Ticks the driver skipped (an overflow broke them) are counted, not invented.
        self.skipped += k.saturating_sub(self.next);
        self.next = k + 1;
        self.write_events(false, k + 1)?;
        self.write_events(true, k)?;
        let newly = self.gone & !self.silent;
        self.silent |= newly;
        for j in (1..=self.model.vehicles()).filter(|j| newly >> (j - 1) & 1 == 1) {
            let e = cohort_engine::silent_event(k, j);
            self.log(e.tick, e.kind, &e.detail)?;
        }
        let mut active = self
            .topology
            .take_with(wire::active_topology)
            .context("the topology vanished")?;
        let leader = self
            .leader
            .take_with(wire::leader_sample)
            .context("the leader vanished")?;
        let inputs = &mut self.inputs;
        let saturations = self
            .applied
            .take_with(|a| {
                let n = inputs.len();
                inputs.copy_from_slice(&a.inputs[..n]);
                a.saturations
            })
            .context("the applied inputs vanished")?;
        for j in 0..self.states.len() {
            self.states[j] = self.sensors[j]
                .take_with(|s| s.state)
                .context("a sensor sample vanished")?;
            match self.commands[j].latest() {
                Some(cmd) if self.gone >> j & 1 == 0 => {
                    self.extras[j] = cmd.extras;
                    self.dropped[j] = cmd.dropped;
                    self.filter[j] = cmd.filter;
                }
                // Its process is gone: lost from this tick on.
                _ => self.filter[j] = cohort_engine::FILTER_IDLE,
            }
        }
        active.alive &= !self.gone;
        let writer = self.writer.as_mut().context("the run folder is closed")?;
        writer.safety(k, &self.filter)?;
        let max_pos = writer.record_with(
            k,
            &leader,
            &self.states,
            &self.inputs,
            &self.extras,
            &active,
        )?;
        writer.set_saturations(saturations);
        self.observe(k, &leader, &active)?;
        // The scenario's divergence bound, checked where the errors are known: the run
        // ends here, before the plant would advance.
        if let Some(why) = self.model.divergence(k, max_pos) {
            self.log(k, "diverged", &why)?;
            self.outcome = Some(Outcome::Diverged(why));
            return Ok(Flow::End(End::Diverged(k)));
        }
        Ok(Flow::Next)
    }

    /// The outcome the recorder itself decided (a divergence), if any.
    pub fn take_outcome(&mut self) -> Option<Outcome> {
        self.outcome.take()
    }

    /// Writes `summary.json` with `outcome` and closes the folder.
    pub fn close(&mut self, ctx: &mut Ctx, outcome: Outcome) -> anyhow::Result<Summary> {
        // Whatever came after the last recorded tick.
        self.write_events(false, u64::MAX)?;
        self.write_events(true, u64::MAX)?;
        let skipped = self.skipped;
        let recorded = self.next.saturating_sub(skipped);
        let mut writer = self.writer.take().context("the run folder is closed")?;
        writer.add_dropped(skipped);
        writer.add_link_drops(self.dropped.iter().sum());
        ctx.count("rows", recorded);
        ctx.count("skipped_ticks", skipped);
        let summary = writer.finish(outcome).context("writing summary.json")?;
        tracing::info!(recorded, outcome = %summary.outcome, "recorder done");
        Ok(summary)
    }

    /// The run folder could not be written: says so in the summary if the disk takes it.
    pub fn fail(&mut self, why: &anyhow::Error) {
        if let Some(writer) = self.writer.take() {
            let _ = writer.finish(Outcome::Failed(format!("{why:#}")));
        }
    }
}

impl Task for RecorderTask {
    fn role(&self) -> Role {
        Role::Recorder
    }

    fn schedule(&self) -> Schedule {
        Schedule::Drain {
            // A quarter of the plant's rate: every wake records what came (the buffers
            // hold a few hundred ticks).
            rate_hz: self.model.r.realtime.plant_rate / 4.0,
            phase: 0.5,
        }
    }

    fn phases(&self) -> &'static [Phase] {
        &[Phase::Record]
    }

    fn lingers(&self) -> bool {
        false
    }

    fn ready(&mut self, _phase: Phase, k: u64, ctx: &Ctx) -> Result<Ready, PortError> {
        self.read_clock()?;
        self.plant_events.drain()?;
        self.topology_events.drain()?;
        if self.diverged_before(k).is_some() {
            // The plant publishes its `diverged` event before DIVERGED.
            let event = self
                .plant_events
                .queue()
                .any(|e| e.kind().is_ok_and(|kind| kind == "diverged"));
            return Ok(Ready::when(event));
        }
        let topology = self.topology.poll(k)?;
        let leader = self.leader.poll(k)?;
        let applied = self.applied.poll(k)?;
        let mut all = topology && leader && applied && self.events_in(k);
        for s in &mut self.sensors {
            all &= s.poll(k)?;
        }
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
        let missed = self.topology.missed(k)
            || (!self.events_in(k) && self.topology_events.missed(k))
            || self.leader.missed(k)
            || self.applied.missed(k)
            || self.sensors.iter().any(|s| s.missed(k));
        Ok(if all {
            Ready::Yes
        } else if missed {
            Ready::Never
        } else {
            Ready::NotYet
        })
    }

    fn awaits(&self, _phase: Phase, k: u64) -> String {
        format!("the samples of tick {k}")
    }

    fn process(&mut self, _phase: Phase, k: u64, _ctx: &mut Ctx) -> anyhow::Result<Flow> {
        self.record(k)
    }

    fn serve(&mut self, _ctx: &Ctx) -> anyhow::Result<()> {
        // The plant's DONE may come after the last tick is recorded (realtime), when no
        // phase reads the clock any more: read it between ticks too.
        self.read_clock()?;
        Ok(())
    }

    fn over(&self) -> bool {
        // The plant's DONE (it carries the saturation count) follows its last tick: over
        // once nothing it sent is left to record.
        matches!(self.end, Some(RunCommand::Done { .. }))
            && (self.applied.queued() == 0 || self.next > self.model.ticks())
    }

    fn ready_to_finish(&mut self, _ctx: &Ctx) -> Result<Ready, PortError> {
        // The DONE message follows the last commands; it carries the saturation count.
        self.read_clock()?;
        Ok(Ready::when(self.end.is_some()))
    }

    fn finish(&mut self, ctx: &mut Ctx, end: End) -> anyhow::Result<()> {
        let ticks = self.model.ticks();
        let outcome = match (self.outcome.take(), end) {
            (Some(o), _) => o,
            (None, End::Done) => match self.end {
                Some(
                    RunCommand::Done { saturations, .. } | RunCommand::Diverged { saturations, .. },
                ) => {
                    self.writer()?.set_saturations(saturations);
                    Outcome::Completed
                }
                _ => Outcome::Aborted("stopped before the plant's end of run".into()),
            },
            (None, End::Diverged(tick)) => {
                Outcome::Diverged(format!("the plant diverged at tick {tick}"))
            }
            (None, End::Stopped) => Outcome::Aborted(format!(
                "stopped at tick {} of {ticks} (signal {})",
                self.next,
                cohort_os::signals::stop_signal()
            )),
        };
        self.close(ctx, outcome).map(|_| ())
    }
}
