//! The recorder task: writes the run folder from what the other processes publish,
//! through the engine's `RunWriter` (which is what makes `trajectory.csv` equal to the
//! in-process engine's byte for byte): a row per tick, the events, the divergence bound,
//! the summary.
//!
//! What differs between the modes is how ticks come in, one small named piece: an
//! [`Intake`].
//! * [`Durable`] (lockstep): every service with back-pressure and no overflow, so nothing
//!   is ever dropped, waiting for every sample of tick `k` in turn; rows flushed after
//!   every tick, so that whichever other process crashes every tick recorded up to then
//!   is on disk.
//! * [`Newest`] (realtime): the services overwrite their oldest sample, so that a slow
//!   recorder never holds a producer's timer; every period it drains what came and
//!   records each tick that is complete, counting the ticks it missed instead of
//!   inventing them. The leader is evaluated at `t_k` (it is a pure function of time;
//!   the newest published sample would be up to a period old and bias the error).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use cohort_engine::{
    ActiveTopology, EXTRA_LEN, Input, LeaderRole, LeaderSample, Model, Outcome, RunWriter, State,
};
use cohort_ipc::transport::receive;
use cohort_ipc::{IpcError, Kind, Sub, WaitError};
use cohort_ipc_schema::{
    Applied, Command, EventRecord, RunControl, SensorSample, Topology, control, names,
};

use crate::args::Mode;
use crate::control::LostWatch;
use crate::ports::{Depth, Inbox, Ports};
use crate::task::{End, Flow, Io, Schedule, Task};
use crate::wire;

/// One tick as the recorder writes it; the intake fills it in place.
struct Frame {
    leader: LeaderSample,
    states: Vec<State>,
    inputs: Vec<Input>,
    extras: Vec<[f64; EXTRA_LEN]>,
    /// Per vehicle: the last `Command::dropped` (samples dropped at that agent so far).
    dropped: Vec<u64>,
    /// Per vehicle: the last `Command::filter` (what the safety filter did).
    filter: Vec<u32>,
    topology: ActiveTopology,
    /// Bit `j-1`: vehicle `j`'s process is gone and sent no command of this tick (its
    /// first such tick is logged as `vehicle-silent`, which a replay needs).
    silent: u64,
    saturations: u64,
    /// Events to write before the tick's row.
    events: Vec<EventRecord>,
}

/// What an intake has for the recorder.
enum Step {
    /// Tick `k` is in the frame.
    Tick(u64),
    /// The plant diverged: its event (if it came) and saturation count.
    Diverged {
        tick: u64,
        saturations: u64,
        event: Option<Box<EventRecord>>,
    },
}

/// How ticks come in.
trait Intake {
    /// The next complete tick up to `k` (in lockstep: tick `k`, waiting for it) into
    /// `frame`, or `None` when there is none (yet).
    fn next(&mut self, k: u64, io: &mut Io, frame: &mut Frame) -> anyhow::Result<Option<Step>>;

    /// After the last tick: the plant's saturation count from its `DONE` (waiting for it
    /// in lockstep); `None` if the run was stopped first.
    fn done(&mut self, io: &mut Io) -> anyhow::Result<Option<u64>>;

    /// Whether the run is over without a last tick to wait for (realtime: the plant is
    /// done and everything it sent is recorded).
    fn over(&self) -> bool {
        false
    }

    /// Ticks missed, never recorded.
    fn skipped(&self) -> u64 {
        0
    }
}

/// The plant's clock, as the recorder reads it: what it said about the end of the run.
struct ClockWatch {
    sub: Sub<RunControl>,
    name: String,
    /// DONE or DIVERGED, its tick and the saturation count.
    end: Option<(u32, u64, u64)>,
}

impl ClockWatch {
    fn poll(&mut self) -> Result<(), IpcError> {
        while let Some(msg) = receive(&self.sub, &self.name)? {
            if msg.command == control::DONE || msg.command == control::DIVERGED {
                self.end = Some((msg.command, msg.header.tick, msg.arg));
            }
        }
        Ok(())
    }

    fn diverged_before(&self, k: u64) -> Option<(u64, u64)> {
        match self.end {
            Some((control::DIVERGED, tick, saturations)) if tick < k => Some((tick, saturations)),
            _ => None,
        }
    }
}

/// A subscriber and its service name.
type Named<T> = (Sub<T>, String);

fn named<T: cohort_ipc::transport::Ticked>(
    ports: &Ports,
    name: String,
    kind: Kind,
) -> anyhow::Result<Named<T>> {
    Ok((ports.recording(&name, kind)?, name))
}

/// Lockstep: every sample of every tick, waiting for it.
struct Durable {
    topology: Inbox<Topology>,
    leader: Inbox<cohort_ipc_schema::LeaderSample>,
    applied: Inbox<Applied>,
    sensors: Vec<Inbox<SensorSample>>,
    commands: Vec<Inbox<Command>>,
    topo_events: Named<EventRecord>,
    plant_events: Named<EventRecord>,
    clock: ClockWatch,
    lost: LostWatch,
    /// The next tick to record.
    next: u64,
}

impl Intake for Durable {
    fn next(&mut self, k: u64, io: &mut Io, frame: &mut Frame) -> anyhow::Result<Option<Step>> {
        if k < self.next {
            return Ok(None);
        }
        let events = &mut frame.events;
        events.clear();
        io.gather(&|| format!("the samples of tick {k}"), || {
            self.clock.poll()?;
            if self.clock.diverged_before(k).is_some() {
                return Ok(true);
            }
            if !self.topology.poll(k)? {
                return Ok(false);
            }
            let wanted = self.topology.latest().map_or(0, |t| t.events as usize);
            while events.len() < wanted {
                match receive(&self.topo_events.0, &self.topo_events.1)? {
                    Some(e) => events.push(e),
                    None => return Ok(false),
                }
            }
            if !self.leader.poll(k)? {
                return Ok(false);
            }
            for s in self.sensors.iter_mut() {
                if !s.poll(k)? {
                    return Ok(false);
                }
            }
            for (j, c) in self.commands.iter_mut().enumerate() {
                if !c.poll(k)? && self.lost.poll()? >> j & 1 == 0 {
                    return Ok(false);
                }
            }
            self.applied.poll(k)
        })
        .with_context(|| format!("recorder at tick {k}"))?;
        if let Some((tick, saturations)) = self.clock.diverged_before(k) {
            let (sub, name) = &self.plant_events;
            let event = io
                .waiter()
                .wait(&|| format!("an event on {name}"), || receive(sub, name))?;
            return Ok(Some(Step::Diverged {
                tick,
                saturations,
                event: Some(Box::new(event)),
            }));
        }
        self.next = k + 1;
        let topo = self.topology.take().context("topology vanished")?;
        frame.leader = wire::leader_sample(&self.leader.take().context("leader sample vanished")?);
        let applied = self.applied.take().context("applied inputs vanished")?;
        let mut gone = 0u64;
        for j in 0..frame.states.len() {
            frame.states[j] = self.sensors[j]
                .take()
                .context("sensor sample vanished")?
                .state;
            frame.inputs[j] = applied.inputs[j];
            match self.commands[j].latest() {
                Some(cmd) if cmd.header.tick == k => {
                    frame.extras[j] = cmd.extras;
                    frame.dropped[j] = cmd.dropped;
                    frame.filter[j] = cmd.filter;
                }
                // Its process is gone (checked above): lost from this tick on.
                _ => {
                    gone |= 1 << j;
                    frame.filter[j] = cohort_engine::FILTER_IDLE;
                }
            }
        }
        let mut active = wire::active_topology(&topo);
        active.alive &= !gone;
        frame.topology = active;
        frame.silent = gone;
        frame.saturations = applied.saturations;
        Ok(Some(Step::Tick(k)))
    }

    fn done(&mut self, io: &mut Io) -> anyhow::Result<Option<u64>> {
        // The DONE message follows the last commands; it carries the saturation count.
        let clock = &mut self.clock;
        let result = io.gather(&|| "the plant's DONE".to_string(), || {
            clock.poll()?;
            Ok(clock.end.is_some())
        });
        match result {
            Ok(()) => Ok(self.clock.end.map(|(_, _, saturations)| saturations)),
            Err(WaitError::Stopped) => Ok(None),
            Err(e) => Err(e).context("recorder waiting for the end of the run"),
        }
    }
}

/// Realtime: drain what came, record the ticks that are complete.
struct Newest {
    topology: Named<Topology>,
    applied: Named<Applied>,
    sensors: Vec<Named<SensorSample>>,
    commands: Vec<Named<Command>>,
    topo_events: Named<EventRecord>,
    plant_events: Named<EventRecord>,
    clock: ClockWatch,
    leader: LeaderRole,
    queues: Vec<VecDeque<SensorSample>>,
    applied_q: VecDeque<Applied>,
    topologies: VecDeque<Topology>,
    topology_now: Option<Topology>,
    events: Vec<EventRecord>,
    extras: Vec<[f64; EXTRA_LEN]>,
    dropped: Vec<u64>,
    filter: Vec<u32>,
    /// The next tick to record.
    next: u64,
    /// Ticks missed (overwritten before they were read).
    skipped: u64,
    ticks: u64,
}

impl Newest {
    fn drain(&mut self) -> anyhow::Result<()> {
        self.clock.poll()?;
        // Topology first: a tick's topology is published before its samples.
        while let Some(t) = receive(&self.topology.0, &self.topology.1)? {
            self.topologies.push_back(t);
        }
        for (sub, name) in [&self.topo_events, &self.plant_events] {
            while let Some(e) = receive(sub, name)? {
                self.events.push(e);
            }
        }
        for (q, (sub, name)) in self.queues.iter_mut().zip(&self.sensors) {
            while let Some(s) = receive(sub, name)? {
                q.push_back(s);
            }
        }
        for (j, (sub, name)) in self.commands.iter().enumerate() {
            while let Some(cmd) = receive(sub, name)? {
                self.extras[j] = cmd.extras;
                self.dropped[j] = cmd.dropped;
                self.filter[j] = cmd.filter;
            }
        }
        while let Some(a) = receive(&self.applied.0, &self.applied.1)? {
            self.applied_q.push_back(a);
        }
        Ok(())
    }
}

impl Intake for Newest {
    fn next(&mut self, _k: u64, _io: &mut Io, frame: &mut Frame) -> anyhow::Result<Option<Step>> {
        self.drain()?;
        // Events not yet written stay in the frame: they are written after this call
        // whether it yields a tick or not (see `RecorderTask::process`).
        frame.events.append(&mut self.events);
        while let Some(a) = self.applied_q.front().copied() {
            let k = a.header.tick;
            if k < self.next {
                self.applied_q.pop_front();
                continue;
            }
            // Wait for the sensor samples of tick k (published before it), and for the
            // topology in force at k (published each of the manager's periods, up to the
            // wall clock's tick), unless the run is over.
            let topology_in = self
                .topologies
                .back()
                .or(self.topology_now.as_ref())
                .is_some_and(|t| t.header.tick >= k);
            if self
                .queues
                .iter()
                .any(|q| q.back().is_none_or(|s| s.header.tick < k))
                || (!topology_in && self.clock.end.is_none())
            {
                break;
            }
            self.applied_q.pop_front();
            let mut complete = true;
            for (j, q) in self.queues.iter_mut().enumerate() {
                while q.front().is_some_and(|s| s.header.tick < k) {
                    q.pop_front();
                }
                match q.front() {
                    Some(s) if s.header.tick == k => frame.states[j] = s.state,
                    _ => complete = false,
                }
            }
            // Samples the overflow dropped (the recorder fell a buffer behind) leave
            // holes; such ticks are counted, not invented.
            self.skipped += k - self.next;
            self.next = k + 1;
            while self.topologies.front().is_some_and(|t| t.header.tick <= k) {
                self.topology_now = self.topologies.pop_front();
            }
            let Some(t) = self.topology_now.as_ref().filter(|_| complete) else {
                self.skipped += 1;
                continue;
            };
            frame.topology = wire::active_topology(t);
            frame.leader = self.leader.sample(k);
            for (slot, u) in frame.inputs.iter_mut().zip(a.inputs.iter()) {
                *slot = *u;
            }
            frame.extras.copy_from_slice(&self.extras);
            frame.dropped.copy_from_slice(&self.dropped);
            frame.filter.copy_from_slice(&self.filter);
            frame.saturations = a.saturations;
            return Ok(Some(Step::Tick(k)));
        }
        let diverged = match self.clock.end {
            Some((control::DIVERGED, tick, saturations)) if self.applied_q.is_empty() => {
                Some((tick, saturations))
            }
            _ => None,
        };
        Ok(diverged.map(|(tick, saturations)| Step::Diverged {
            tick,
            saturations,
            event: frame
                .events
                .iter()
                .rev()
                .find(|e| e.kind().is_ok_and(|k| k == "diverged"))
                .map(|e| Box::new(*e)),
        }))
    }

    fn done(&mut self, _io: &mut Io) -> anyhow::Result<Option<u64>> {
        Ok(self.clock.end.map(|(_, _, saturations)| saturations))
    }

    fn over(&self) -> bool {
        // The plant's DONE (it carries the saturation count) follows its last tick.
        matches!(self.clock.end, Some((control::DONE, _, _)))
            && (self.applied_q.is_empty() || self.next > self.ticks)
    }

    fn skipped(&self) -> u64 {
        self.skipped
    }
}

pub struct RecorderTask {
    model: Model,
    mode: Mode,
    out: PathBuf,
    writer: Option<RunWriter>,
    intake: Box<dyn Intake>,
    frame: Frame,
    outcome: Option<Outcome>,
    recorded: u64,
    /// The vehicles logged as `vehicle-silent` so far.
    silent: u64,
}

impl RecorderTask {
    pub fn open(model: &Model, ports: &Ports, out: &Path) -> anyhow::Result<RecorderTask> {
        let m = model.vehicles();
        let run_id = ports.run.run_id();
        let clock = ClockWatch {
            sub: ports.recording(&names::clock(run_id), Kind::Clock)?,
            name: names::clock(run_id),
            end: None,
        };
        let topo_events = named(ports, names::events(run_id, "topology"), Kind::Events)?;
        let plant_events = named(ports, names::events(run_id, "plant"), Kind::Events)?;
        let intake: Box<dyn Intake> = match ports.mode {
            Mode::Lockstep => {
                let mut sensors = Vec::with_capacity(m);
                let mut commands = Vec::with_capacity(m);
                for j in 1..=m {
                    sensors.push(ports.inbox(
                        names::sensor(run_id, j),
                        Kind::Sensor,
                        Depth::Record,
                    )?);
                    commands.push(ports.inbox(
                        names::command(run_id, j),
                        Kind::Command,
                        Depth::Record,
                    )?);
                }
                Box::new(Durable {
                    topology: ports.inbox(
                        names::topology(run_id),
                        Kind::Topology,
                        Depth::Record,
                    )?,
                    leader: ports.inbox(names::leader(run_id), Kind::Leader, Depth::Record)?,
                    applied: ports.inbox(names::applied(run_id), Kind::Applied, Depth::Record)?,
                    sensors,
                    commands,
                    topo_events,
                    plant_events,
                    clock,
                    lost: LostWatch::new(ports.run)?,
                    next: 0,
                })
            }
            Mode::Realtime => {
                let mut sensors = Vec::with_capacity(m);
                let mut commands = Vec::with_capacity(m);
                for j in 1..=m {
                    sensors.push(named(ports, names::sensor(run_id, j), Kind::Sensor)?);
                    commands.push(named(ports, names::command(run_id, j), Kind::Command)?);
                }
                Box::new(Newest {
                    topology: named(ports, names::topology(run_id), Kind::Topology)?,
                    applied: named(ports, names::applied(run_id), Kind::Applied)?,
                    sensors,
                    commands,
                    topo_events,
                    plant_events,
                    clock,
                    leader: LeaderRole::new(model),
                    queues: vec![VecDeque::new(); m],
                    applied_q: VecDeque::new(),
                    topologies: VecDeque::new(),
                    topology_now: None,
                    events: Vec::new(),
                    extras: vec![[0.0; EXTRA_LEN]; m],
                    dropped: vec![0; m],
                    filter: vec![0; m],
                    next: 0,
                    skipped: 0,
                    ticks: model.ticks(),
                })
            }
        };
        let mut writer = RunWriter::create(model, out, "processes", ports.mode.name())
            .with_context(|| format!("creating the run folder {}", out.display()))?;
        // Lockstep: flushed after every tick, so a crash elsewhere loses no recorded row.
        // Realtime: not durable: a flush per row at 1 kHz would cost the host more than
        // the run.
        writer.set_durable(ports.mode == Mode::Lockstep);
        Ok(RecorderTask {
            mode: ports.mode,
            out: out.to_path_buf(),
            writer: Some(writer),
            intake,
            frame: Frame {
                leader: LeaderSample {
                    t: 0.0,
                    pose: [0.0; 3],
                    vel: [0.0; 2],
                    acc: [0.0; 2],
                },
                states: vec![[0.0; 5]; m],
                inputs: vec![[0.0; 2]; m],
                extras: vec![[0.0; EXTRA_LEN]; m],
                dropped: vec![0; m],
                filter: vec![0; m],
                topology: ActiveTopology {
                    graph: 0,
                    epoch: 0,
                    links: [0; cohort_ipc_schema::MAX_VEHICLES],
                    leader_links: 0,
                    alive: 0,
                },
                silent: 0,
                saturations: 0,
                events: Vec::new(),
            },
            outcome: None,
            recorded: 0,
            silent: 0,
            model: model.clone(),
        })
    }

    fn writer(&mut self) -> anyhow::Result<&mut RunWriter> {
        self.writer
            .as_mut()
            .ok_or_else(|| anyhow!("the run folder {} is closed", self.out.display()))
    }

    fn write_events(&mut self) -> anyhow::Result<()> {
        let mut events = std::mem::take(&mut self.frame.events);
        for e in &events {
            self.writer()?
                .event(e.header.tick, e.kind()?, e.detail()?)?;
        }
        // Written once: the buffer comes back empty (its capacity kept).
        events.clear();
        self.frame.events = events;
        Ok(())
    }
}

impl Task for RecorderTask {
    fn name(&self) -> String {
        "recorder".into()
    }

    fn schedule(&self) -> Schedule {
        Schedule::Stepped {
            // A quarter of the plant's rate: every wake drains what came (the buffers
            // hold a few hundred ticks).
            rate_hz: self.model.r.realtime.plant_rate / 4.0,
            catch_up: false,
            phase: 0.5,
        }
    }

    fn lingers(&self) -> bool {
        false
    }

    fn process(&mut self, k: u64, io: &mut Io) -> anyhow::Result<Flow> {
        while let Some(step) = self.intake.next(k, io, &mut self.frame)? {
            self.write_events()?;
            match step {
                Step::Tick(k) => {
                    let newly = self.frame.silent & !self.silent;
                    self.silent |= newly;
                    for j in (1..=self.model.vehicles()).filter(|j| newly >> (j - 1) & 1 == 1) {
                        let e = cohort_engine::silent_event(k, j);
                        self.writer()?.event(e.tick, e.kind, &e.detail)?;
                    }
                    let f = &self.frame;
                    let writer = self.writer.as_mut().context("the run folder is closed")?;
                    writer.safety(k, &f.filter)?;
                    let max_pos = writer.record_with(
                        k,
                        &f.leader,
                        &f.states,
                        &f.inputs,
                        &f.extras,
                        &f.topology,
                    )?;
                    writer.set_saturations(f.saturations);
                    self.recorded = k + 1;
                    // The scenario's divergence bound, checked where the errors are
                    // known: as in the in-process engine the run ends here, before the
                    // plant would advance.
                    if let Some(why) = self.model.divergence(k, max_pos) {
                        self.writer()?.event(k, "diverged", &why)?;
                        self.outcome = Some(Outcome::Diverged(why));
                        return Ok(Flow::End(End::Diverged(k)));
                    }
                }
                Step::Diverged {
                    tick,
                    saturations,
                    event,
                } => {
                    let detail = match &event {
                        Some(e) => {
                            let detail = e.detail()?.to_string();
                            if self.mode == Mode::Lockstep {
                                self.writer()?.event(tick, e.kind()?, &detail)?;
                            }
                            detail
                        }
                        None => format!("the plant diverged at tick {tick}"),
                    };
                    self.writer()?.set_saturations(saturations);
                    self.outcome = Some(Outcome::Diverged(detail));
                    return Ok(Flow::End(End::Diverged(tick)));
                }
            }
            if self.mode == Mode::Lockstep {
                break;
            }
        }
        // Realtime: events that came in the last call, which found no complete tick.
        self.write_events()?;
        if self.intake.over() {
            return Ok(Flow::End(End::Done));
        }
        Ok(Flow::Next)
    }

    fn finish(&mut self, io: &mut Io, end: End) -> anyhow::Result<()> {
        let ticks = self.model.ticks();
        let outcome = match (self.outcome.take(), end) {
            (Some(o), _) => o,
            (None, End::Done) => match self.intake.done(io)? {
                Some(saturations) => {
                    self.writer()?.set_saturations(saturations);
                    Outcome::Completed
                }
                None => Outcome::Aborted("stopped before the plant's end of run".into()),
            },
            (None, End::Diverged(tick)) => {
                Outcome::Diverged(format!("the plant diverged at tick {tick}"))
            }
            (None, End::Stopped) => Outcome::Aborted(format!(
                "stopped at tick {} of {ticks} (signal {})",
                self.recorded,
                cohort_ipc::signals::stop_signal()
            )),
        };
        let skipped = self.intake.skipped();
        let mut writer = self.writer.take().context("the run folder is closed")?;
        writer.add_dropped(skipped);
        writer.add_link_drops(self.frame.dropped.iter().sum());
        io.meter
            .count("rows", self.recorded.saturating_sub(skipped));
        io.meter.count("skipped_ticks", skipped);
        let summary = writer.finish(outcome).context("writing summary.json")?;
        tracing::info!(recorded = self.recorded, outcome = %summary.outcome, "recorder done");
        Ok(())
    }
}
