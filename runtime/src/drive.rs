//! The drivers that schedule a [`Task`]: [`lockstep`] and [`realtime`], and
//! [`run_role`], the whole life of a role process around them (join the run, open the
//! ports, the start-up handshake with the launcher, drive, report).
//!
//! Handshake: a process creates all its ports first (so no sample can be published before
//! its subscribers exist), then notifies the run's `ready` event with its process index,
//! then waits for `START` on the `control` service. The launcher sends `START` once every
//! process of the run is ready, and `STOP` at the end of every run.

use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use cohort_engine::Model;
use cohort_ipc::sched::{Sched, parse_cpus, priority};
use cohort_ipc::transport::{LOCKSTEP_BUFFER, LOOKAHEAD, RECORDER_BUFFER, receive};
use cohort_ipc::{Kind, Run, Sub, WaitError, Waiter, signals};
use cohort_ipc_schema::{RunControl, control, names, process_index};

use crate::args::{Mode, RoleArgs};
use crate::ports::Ports;
use crate::task::{End, Flow, Io, Schedule, Task};
use crate::timing::{Pacer, Part};

/// Delay between the launcher's `START` and the common time origin `t = 0` of a
/// realtime run, so that every process has seen `START` before its first deadline.
pub const START_LEAD_NS: u64 = 50_000_000;

/// Who a role process is: its node name, process index, wake event and realtime
/// priority.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// The iceoryx2 node name and the name in every report: `plant`, `agent-3`, ...
    pub node: String,
    /// Its index on the `ready` event (see `cohort_ipc_schema::process_index`).
    pub index: usize,
    /// The wake event it sleeps on: `plant`, `vehicle/3`, ...
    pub wake: String,
    /// Its `SCHED_FIFO` priority in realtime runs (`None`: the normal scheduler).
    pub priority: Option<i32>,
}

impl Identity {
    pub fn plant() -> Identity {
        Self::named("plant", process_index::PLANT, Some(priority::PLANT))
    }

    pub fn leader() -> Identity {
        Self::named("leader", process_index::LEADER, Some(priority::OTHER))
    }

    pub fn topology() -> Identity {
        Self::named("topology", process_index::TOPOLOGY, Some(priority::OTHER))
    }

    pub fn recorder() -> Identity {
        // The recorder writes files: on the normal scheduler, below every loop.
        Self::named("recorder", process_index::RECORDER, None)
    }

    pub fn agent(j: usize) -> Identity {
        Identity {
            node: format!("agent-{j}"),
            index: j,
            wake: format!("vehicle/{j}"),
            priority: Some(priority::AGENT),
        }
    }

    fn named(name: &str, index: usize, priority: Option<i32>) -> Identity {
        Identity {
            node: name.into(),
            index,
            wake: name.into(),
            priority,
        }
    }
}

/// The control subscriber and the ready notifier of a process.
pub struct Handshake {
    control: Sub<RunControl>,
    control_name: String,
    ready: cohort_ipc::Wake,
    index: usize,
}

impl Handshake {
    /// Opens the control and ready services. Create it before the other ports, and call
    /// [`Handshake::ready_and_wait_start`] after them.
    pub fn new(run: &Run, index: usize) -> anyhow::Result<Handshake> {
        let control_name = names::control(run.run_id());
        let control = run.subscriber(&control_name, Kind::Control, LOCKSTEP_BUFFER)?;
        let ready = run.notifier(&names::ready(run.run_id()))?;
        Ok(Handshake {
            control,
            control_name,
            ready,
            index,
        })
    }

    /// Tells the launcher this process is ready and waits for `START`, which it returns
    /// (its send time is the realtime mode's common time origin).
    pub fn ready_and_wait_start(&self, timeout: Duration) -> anyhow::Result<RunControl> {
        self.ready.notify_id(self.index);
        let start = Instant::now();
        let mut last_notify = Instant::now();
        loop {
            while let Some(msg) = receive(&self.control, &self.control_name)? {
                match msg.command {
                    control::START => return Ok(msg),
                    control::STOP => bail!("stopped by the launcher before the start"),
                    _ => {}
                }
            }
            if signals::stop_requested() {
                bail!(
                    "stopped by signal {} before the start",
                    signals::stop_signal()
                );
            }
            if start.elapsed() > timeout {
                bail!("no START from the launcher within {timeout:?}");
            }
            // The launcher may have created its ready listener after our first notify
            // (a process started by hand before `cohort run`): repeat now and then.
            if last_notify.elapsed() > Duration::from_millis(500) {
                self.ready.notify_id(self.index);
                last_notify = Instant::now();
            }
            // Start-up is not time critical: a short sleep, not a busy wait.
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Whether the launcher has sent `STOP` (the run is over).
    pub fn stop_sent(&self) -> anyhow::Result<bool> {
        while let Some(msg) = receive(&self.control, &self.control_name)? {
            if msg.command == control::STOP {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// The plant's clock as a producer of an [`Schedule::Ahead`] task sees it.
enum Clock {
    Tick(u64),
    End(End),
}

fn clock_message(msg: &RunControl) -> Option<Clock> {
    match msg.command {
        control::TICK => Some(Clock::Tick(msg.header.tick)),
        control::DONE => Some(Clock::End(End::Done)),
        control::DIVERGED => Some(Clock::End(End::Diverged(msg.header.tick))),
        _ => None,
    }
}

/// Whether `e` is a wait cut short by a stop request.
fn stopped(e: &anyhow::Error) -> bool {
    e.chain()
        .any(|c| matches!(c.downcast_ref::<WaitError>(), Some(WaitError::Stopped)))
}

/// Runs `task` in lockstep over ticks `0..=ticks`.
pub fn lockstep<T: Task>(
    task: &mut T,
    io: &mut Io,
    clock: Option<&(Sub<RunControl>, String)>,
    ticks: u64,
) -> anyhow::Result<End> {
    let result = match task.schedule() {
        Schedule::Stepped { .. } => (|| {
            for k in 0..=ticks {
                if let Flow::End(e) = task.process(k, io)? {
                    return Ok(e);
                }
            }
            Ok(End::Done)
        })(),
        Schedule::Ahead { .. } => {
            let (sub, name) = clock.context("a run-ahead task needs the plant's clock")?;
            run_ahead(task, io, sub, name, ticks)
        }
    };
    match result {
        Err(e) if stopped(&e) => Ok(End::Stopped),
        other => other,
    }
}

/// Publishes ticks `0..LOOKAHEAD` at once, then, whenever the plant announces tick `c` on
/// its clock, up to `c + LOOKAHEAD - 1`; after the last tick it waits for the plant's
/// `DONE`, so that no subscriber sees its publisher vanish early. The task idles (serves
/// requests) while it waits.
fn run_ahead<T: Task>(
    task: &mut T,
    io: &mut Io,
    clock: &Sub<RunControl>,
    clock_name: &str,
    ticks: u64,
) -> anyhow::Result<End> {
    let mut next = 0u64;
    let mut plant_tick = 0u64;
    let advance = |task: &mut T, io: &mut Io, target: u64, next: &mut u64| {
        let target = target.min(ticks + 1);
        while *next < target {
            if let Flow::End(e) = task.process(*next, io)? {
                return Ok(Some(e));
            }
            *next += 1;
        }
        task.flush();
        anyhow::Ok(None)
    };
    if let Some(e) = advance(task, io, LOOKAHEAD, &mut next)? {
        return Ok(e);
    }
    loop {
        let mut served = Ok(());
        let msg = io.waiter().wait(&|| "the plant's clock".to_string(), || {
            if served.is_ok() {
                served = task.idle(plant_tick);
            }
            if served.is_err() {
                // Hand the error out below.
                return Ok(Some(None));
            }
            Ok(receive(clock, clock_name)?
                .and_then(|m| clock_message(&m))
                .map(Some))
        })?;
        served?;
        match msg {
            Some(Clock::Tick(t)) => {
                plant_tick = t;
                if let Some(e) = advance(task, io, t + LOOKAHEAD, &mut next)? {
                    return Ok(e);
                }
            }
            Some(Clock::End(e)) => return Ok(e),
            None => {}
        }
    }
}

/// Runs `task` on its realtime timer from the run's time origin `origin_ns` (the plant's
/// rate `plant_rate` sets the ticks) until it ends, the plant's clock says the run is
/// over (run-ahead tasks), or the launcher stops it. Returns how it ended and the loop's
/// timing.
#[allow(clippy::too_many_arguments)]
pub fn realtime<T: Task>(
    task: &mut T,
    io: &mut Io,
    handshake: &Handshake,
    clock: Option<&(Sub<RunControl>, String)>,
    ticks: u64,
    origin_ns: u64,
    plant_rate: f64,
) -> anyhow::Result<(End, Pacer, f64)> {
    io.set_clock(origin_ns, plant_rate);
    let plant_period = 1e9 / plant_rate;
    let (rate, catch_up, phase) = match task.schedule() {
        Schedule::Stepped {
            rate_hz,
            catch_up,
            phase,
        } => (rate_hz, catch_up, phase),
        Schedule::Ahead { rate_hz } => (rate_hz, false, 0.0),
    };
    let ahead = matches!(task.schedule(), Schedule::Ahead { .. });
    let mut pacer = Pacer::new(rate, origin_ns + (phase * plant_period) as u64, catch_up);
    let mut next = 0u64;
    let mut plant_tick = 0u64;
    let end = loop {
        let Some(n) = pacer.wait() else {
            break End::Stopped;
        };
        io.set_period(pacer.deadline(n), pacer.period_ns());
        let mut clock_end = None;
        if let Some((sub, name)) = clock {
            while let Some(msg) = receive(sub, name)? {
                match clock_message(&msg) {
                    Some(Clock::Tick(t)) => plant_tick = t,
                    Some(Clock::End(e)) => clock_end = Some(e),
                    None => {}
                }
            }
        }
        task.idle(plant_tick)?;
        let flow = if ahead {
            let now = io.now_tick().min(ticks);
            let mut flow = Flow::Next;
            while next <= now && flow == Flow::Next {
                flow = task.process(next, io)?;
                next += 1;
            }
            task.flush();
            flow
        } else if catch_up {
            if n > ticks {
                Flow::End(End::Done)
            } else {
                task.process(n, io)?
            }
        } else {
            task.process(io.now_tick().min(ticks), io)?
        };
        if let Flow::End(e) = flow {
            break e;
        }
        if let Some(e) = clock_end {
            break e;
        }
        if handshake.stop_sent()? {
            break End::Done;
        }
    };
    Ok((end, pacer, rate))
}

/// The whole life of a role process: set up, join the run as `id`, open the task's ports
/// with `open`, hand-shake, drive the task in the run's mode, report.
pub fn run_role<T: Task>(
    args: &RoleArgs,
    id: Identity,
    open: impl FnOnce(&Model, &Ports) -> anyhow::Result<T>,
) -> anyhow::Result<()> {
    cohort_ipc::process::init_supervised(args.parent_pid, args.shared.host.as_deref())?;
    cohort_ipc::clock::set_offset_ns(args.clock_offset_ns);
    cohort_ipc::wait::set_watchdog(&id.node, args.shared.watchdog());
    let model = args.load_model()?;
    let mode = args.mode;
    let m = model.vehicles();
    let run = Run::join_mode(&args.run_id, &id.node, m, mode.is_realtime())?;
    let handshake = Handshake::new(&run, id.index)?;
    let ports = Ports { run: &run, mode };
    let mut task = open(&model, &ports)?;
    let clock = match task.schedule() {
        Schedule::Ahead { .. } => {
            let name = names::clock(&args.run_id);
            Some((
                run.subscriber::<RunControl>(&name, Kind::Clock, RECORDER_BUFFER)?,
                name,
            ))
        }
        Schedule::Stepped { .. } => None,
    };
    let waiter = Waiter::new(&run, &id.wake, args.shared.wait)?.with_budget(args.shared.budget(m));
    let mut io = Io::new(mode, waiter);
    let cpus = args.shared.cpus.as_deref().map(parse_cpus).transpose()?;
    let granted = match mode {
        Mode::Realtime => Sched::apply(id.priority, cpus.as_deref()),
        Mode::Lockstep => Sched::default(),
    };
    let start =
        handshake.ready_and_wait_start(Duration::from_secs_f64(args.start_timeout.max(0.0)))?;
    tracing::info!(role = %id.node, mode = mode.name(), ?granted, "started");
    let ticks = model.ticks();
    let started = Instant::now();
    let (end, report) = match mode {
        Mode::Lockstep => (lockstep(&mut task, &mut io, clock.as_ref(), ticks)?, None),
        Mode::Realtime => {
            let origin = start.header.send_time_ns + START_LEAD_NS;
            let (end, pacer, rate) = realtime(
                &mut task,
                &mut io,
                &handshake,
                clock.as_ref(),
                ticks,
                origin,
                model.r.realtime.plant_rate,
            )?;
            (end, Some((pacer, rate)))
        }
    };
    task.finish(&mut io, end)?;
    if let Some((pacer, rate)) = report {
        // Consumers take samples at their own pace: keep the ports up until the launcher
        // says the run is over.
        if end != End::Stopped && task.lingers() {
            while !signals::stop_requested() && !handshake.stop_sent()? {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        let mut part: Part = pacer.report(&task.name(), rate, &granted);
        io.meter.fill(&mut part);
        part.write(args.latency_out.as_deref())
            .with_context(|| "writing the timing report")?;
    }
    // `cohort bench lockstep` reads the plant's loop rate from this line.
    let wall = started.elapsed().as_secs_f64();
    tracing::info!(
        ticks = ticks + 1,
        wall_s = wall,
        ticks_per_s = (ticks + 1) as f64 / wall.max(1e-9),
        ?end,
        stats = ?io.waiter().stats(),
        "{} done",
        id.node
    );
    match end {
        // In lockstep a stop mid-run is a failure the launcher must see (unless it asked
        // for it, which it knows); in realtime it is how most roles end.
        End::Stopped if mode == Mode::Lockstep => Err(anyhow!(
            "stopped by signal {} before the end of the run",
            signals::stop_signal()
        )),
        _ => Ok(()),
    }
}
