//! The whole life of a role process around its task: join the run, open the task's ports
//! over iceoryx2 ([`crate::iox`]), the start-up [`Handshake`] with the launcher, drive the
//! task by the run's mode (`cohort_runtime::drive`), report.
//!
//! Handshake: a process creates all its ports first (so no sample can be published before
//! its subscribers exist), then notifies the run's `ready` event with its process index,
//! then waits for `START` on the `control` service. The launcher sends `START` once every
//! process of the run is ready, and `STOP` at the end of every run.
//!
//! An agent started by hand (no `--parent-pid`: an `--external` role) also says which
//! contract it holds, on `vehicle/<j>/hello` with each ready notification, and leaves if
//! the launcher's welcome says the run is another one ([`crate::handshake`]).

use std::rc::Rc;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use cohort_engine::{Freshness, Model};
use cohort_ipc::transport::receive;
use cohort_ipc::wait::WaitStrategy;
use cohort_ipc::{Run, Sub, Waiter};
use cohort_ipc_schema::graph::STEP_BUFFER;
use cohort_ipc_schema::{Hello, Priority, Role, RunCommand, RunControl, Service, names};
use cohort_os::sched::{Sched, parse_cpus, priority};
use cohort_os::signals;
use cohort_runtime::drive::{Clocked, Links, lockstep, realtime};
use cohort_runtime::timing::{Meter, Part};
use cohort_runtime::{Ctx, End, Policies, Ports, Schedule, Task, Wiring};

use crate::args::{Mode, RoleArgs};
use crate::iox::{IoxTransport, IoxWait};

/// Delay between the launcher's `START` and the common time origin `t = 0` of a
/// realtime run, so that every process has seen `START` before its first deadline.
pub const START_LEAD_NS: u64 = 50_000_000;

/// The control subscriber and the ready notifier of a process.
pub struct Handshake {
    control: Sub<RunControl>,
    control_name: String,
    ready: cohort_ipc::Wake,
    flags: std::sync::Arc<cohort_ipc::wake_flags::WakeFlags>,
    index: usize,
    greeting: Option<Greeting>,
}

/// An outside agent's end of the contract handshake.
struct Greeting {
    hello: cohort_ipc::Pub<Hello>,
    hello_name: String,
    welcome: Sub<Hello>,
    welcome_name: String,
    said: Hello,
}

/// First pause before a ready notification is repeated, doubled each time up to
/// [`RENOTIFY_MAX`]: a launcher that polls the ready words acknowledges at once, so only
/// a process whose launcher does not (a run across hosts, where the primary hears it
/// through the tunnel; a launcher started after the process) repeats, and 68 processes no
/// longer flood one event socket every 500 ms.
const RENOTIFY_FIRST: Duration = Duration::from_millis(500);
const RENOTIFY_MAX: Duration = Duration::from_secs(4);
/// How often a process waiting for START looks for it: START's lead (50 ms in realtime)
/// leaves room, and 68 processes polling every 200 us kept the cores busy while the last
/// of them were still starting.
const START_POLL: Duration = Duration::from_millis(2);

impl Handshake {
    /// Opens the control and ready services. Create it before the other ports, and call
    /// [`Handshake::ready_and_wait_start`] after them.
    pub fn new(run: &Run, role: Role) -> anyhow::Result<Handshake> {
        let control = run.subscriber(Service::Control, STEP_BUFFER)?;
        let ready = run.notifier(&names::ready(run.run_id()))?;
        Ok(Handshake {
            control,
            control_name: Service::Control.name(run.run_id()),
            ready,
            flags: run.flags().clone(),
            index: role.index(),
            greeting: None,
        })
    }

    /// Agent `j` started by hand: sends `said` (its contract's hello) with every ready
    /// notification and checks the launcher's welcome. Open it with the other ports.
    pub fn greeting(mut self, run: &Run, j: usize, said: Hello) -> anyhow::Result<Handshake> {
        let welcome = Service::Welcome(j);
        self.greeting = Some(Greeting {
            hello: run.publisher(Service::Hello(j))?,
            hello_name: Service::Hello(j).name(run.run_id()),
            welcome: run.subscriber(welcome, STEP_BUFFER)?,
            welcome_name: welcome.name(run.run_id()),
            said,
        });
        Ok(self)
    }

    /// The hello first (the launcher counts the ready only with it), then the ready.
    fn notify(&self) -> anyhow::Result<()> {
        if let Some(g) = &self.greeting {
            cohort_ipc::transport::send(&g.hello, g.said, &g.hello_name)?;
        }
        self.ready.notify_id(self.index);
        Ok(())
    }

    /// A welcome that says the run is another one than this process's contract: why.
    fn refused(&self) -> anyhow::Result<Option<String>> {
        let Some(g) = &self.greeting else {
            return Ok(None);
        };
        while let Some(ours) = receive(&g.welcome, &g.welcome_name)? {
            let theirs = crate::handshake::decode(&g.said);
            if let Some(what) =
                crate::handshake::differences(&theirs, &crate::handshake::decode(&ours))
            {
                return Ok(Some(what));
            }
        }
        Ok(None)
    }

    /// Tells the launcher this process is ready and waits for `START`, which it returns
    /// (its send time is the realtime mode's common time origin).
    pub fn ready_and_wait_start(&self, timeout: Duration) -> anyhow::Result<RunControl> {
        let pid = std::process::id();
        self.flags.set_ready(self.index, pid);
        self.notify()?;
        let start = Instant::now();
        let mut last_notify = Instant::now();
        let mut pause = RENOTIFY_FIRST;
        loop {
            if let Some(what) = self.refused()? {
                bail!("the launcher refused this process's contract: {what}");
            }
            while let Some(msg) = receive(&self.control, &self.control_name)? {
                match RunCommand::of(&msg) {
                    Some(RunCommand::Start) => return Ok(msg),
                    Some(RunCommand::Stop) => bail!("stopped by the launcher before the start"),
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
            // Unacknowledged, the notification (and the hello) may have been lost (a
            // full socket), or the launcher may have created its listeners after it (a
            // process started by hand before `cohort run`): repeat, less and less often.
            if self.flags.acknowledged(self.index) != pid && last_notify.elapsed() > pause {
                self.notify()?;
                last_notify = Instant::now();
                pause = (pause * 2).min(RENOTIFY_MAX);
            }
            // Start-up is not time critical: a short sleep, not a busy wait.
            std::thread::sleep(START_POLL);
        }
    }

    /// Whether the launcher has sent `STOP` (the run is over).
    pub fn stop_sent(&self) -> anyhow::Result<bool> {
        while let Some(msg) = receive(&self.control, &self.control_name)? {
            if RunCommand::of(&msg) == Some(RunCommand::Stop) {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// The `SCHED_FIFO` priority of a role in realtime runs (`None`: the normal scheduler).
fn fifo_priority(role: Role) -> Option<i32> {
    match role.priority() {
        Priority::Plant => Some(priority::PLANT),
        Priority::Agent => Some(priority::AGENT),
        Priority::Other => Some(priority::OTHER),
        Priority::Normal => None,
    }
}

/// What a role's task is opened with.
pub struct Opening<'a> {
    pub model: &'a Model,
    pub ports: &'a Ports<'a, IoxTransport<'a>>,
    pub mode: Mode,
}

impl Opening<'_> {
    /// The control period of an agent's estimators: the tick in lockstep; in realtime the
    /// nominal control period (the thesis's discrete law has a fixed step; the measured
    /// one would only add noise).
    pub fn control_period(&self) -> f64 {
        match self.mode {
            Mode::Lockstep => self.model.dt(),
            Mode::Realtime => self.model.r.realtime.control_period(),
        }
    }
}

/// The whole life of a role process: set up, join the run as `role`, open its task with
/// `open`, hand-shake, drive the task in the run's mode, report.
pub fn run_role<T: Task>(
    args: &RoleArgs,
    role: Role,
    open: impl FnOnce(&Opening) -> anyhow::Result<T>,
) -> anyhow::Result<()> {
    let node = role.node();
    cohort_ipc::process::init_supervised(args.parent_pid, args.shared.host.as_deref())?;
    cohort_os::clock::set_offset_ns(args.clock_offset_ns);
    cohort_ipc::watchdog::set_watchdog(&node, args.shared.watchdog());
    let model = args.load_model()?;
    let mode = args.mode;
    let m = model.vehicles();
    if let Role::Agent(j) = role {
        anyhow::ensure!(
            (1..=m).contains(&j),
            "--vehicle {j} is not a follower of this scenario (1..={m})"
        );
    }
    let run = Run::join_mode(&args.run_id, &node, m, mode.is_realtime())?;
    let mut handshake = Handshake::new(&run, role)?;
    if let Role::Agent(j) = role
        && args.parent_pid.is_none()
    {
        // Not the launcher's child: an outside agent, whose contract is the scenario it
        // was given (by hand, a run id is always given).
        let said = crate::handshake::hello_of(&model, j, mode, Some(&args.run_id), j as u32);
        handshake = handshake.greeting(&run, j, said)?;
    }
    let handshake = Rc::new(handshake);
    let transport = IoxTransport::new(&run)?;
    let wiring = Wiring::of(&model);
    let meter = Meter::shared(mode.is_realtime());
    let ports = Ports {
        transport: &transport,
        role,
        run_id: &args.run_id,
        wiring: &wiring,
        policies: match mode {
            Mode::Lockstep => Policies::Lockstep,
            Mode::Realtime => Policies::realtime(model.r.realtime.trigger),
        },
        meter: mode.is_realtime().then(|| {
            let timeout = Freshness::from_seconds(model.r.realtime.link_timeout, model.dt());
            (meter.clone(), timeout)
        }),
    };
    let mut task = open(&Opening {
        model: &model,
        ports: &ports,
        mode,
    })?;
    let stop = handshake.clone();
    let mut links = Links {
        clock: match task.schedule() {
            Schedule::Ahead { .. } => Some(ports.inbox(Service::Clock)?),
            _ => None,
        },
        lost: if Service::Lost.is_subscriber(cohort_ipc_schema::Party::Role(role), m) {
            Some(ports.inbox(Service::Lost)?)
        } else {
            None
        },
        stop: Some(Box::new(move || stop.stop_sent())),
    };
    // A realtime task woken by its samples sleeps on its wake event (`--wait` is
    // lockstep's), so that its producers notify it.
    let strategy = match (mode, task.schedule()) {
        (Mode::Realtime, Schedule::Triggered { .. }) => WaitStrategy::Block,
        _ => args.shared.wait,
    };
    let waiter = Waiter::new(&run, role, strategy)?.with_budget(args.shared.budget(m));
    let mut wait = IoxWait(waiter);
    let mut ctx = Ctx::new(meter);
    let cpus = args.shared.cpus.as_deref().map(parse_cpus).transpose()?;
    let granted = match mode {
        Mode::Realtime => Sched::apply(fifo_priority(role), cpus.as_deref()),
        Mode::Lockstep => Sched::default(),
    };
    let start =
        handshake.ready_and_wait_start(Duration::from_secs_f64(args.start_timeout.max(0.0)))?;
    tracing::info!(role = %node, mode = mode.name(), ?granted, "started");
    let ticks = model.ticks();
    let started = Instant::now();
    let (end, report) = match mode {
        Mode::Lockstep => (
            lockstep(&mut task, &mut ctx, &mut links, &mut wait, ticks)?,
            None,
        ),
        Mode::Realtime => {
            let clock = Clocked {
                origin_ns: start.header.send_time_ns + START_LEAD_NS,
                plant_rate: model.r.realtime.plant_rate,
            };
            let (end, pacer, rate) =
                realtime(&mut task, &mut ctx, &mut links, &mut wait, ticks, clock)?;
            (end, Some((pacer, rate)))
        }
    };
    task.finish(&mut ctx, end)?;
    if let Some((pacer, rate)) = report {
        // Consumers take samples at their own pace: keep the ports up until the launcher
        // says the run is over.
        if end != End::Stopped && task.lingers() {
            while !signals::stop_requested() && !handshake.stop_sent()? {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        let mut part: Part = pacer.report(&node, rate, &granted);
        ctx.meter().borrow().fill(&mut part);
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
        stats = ?wait.0.stats(),
        "{node} done",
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
