//! `cohort run --engine processes`: one OS process per role, in five steps.
//!
//! 1. [`plan`]: decide everything (run id, this host's roles and their command lines,
//!    the wait strategy, where the binaries are) and refuse bad arguments before anything
//!    exists.
//! 2. Prepare: the realtime bound ([`crate::band`]), the resolved scenario written
//!    atomically into the run folder before any process starts (every role loads that
//!    file), what dead runs left in `/dev/shm` swept, the run id checked free, this host's
//!    tunnel up ([`split`], runs across hosts).
//! 3. Spawn ([`procs`]) and ready: every child writes its pid into its ready word (see
//!    `cohort_ipc::wake_flags`) and notifies the run's `ready` event with its process index
//!    once its ports are up; the launcher polls its children's words, hears the others'
//!    notifications, and acknowledges what it saw; the primary host waits for every role
//!    of the run, wherever it runs, then publishes `START`.
//! 4. Supervise ([`supervise`]): deaths (a child's, a dead node's, another host's), the
//!    run's progress, Ctrl-C.
//! 5. Finish: producers stopped first and the recorder last (it records every tick that
//!    is complete), `STOP` published (the end of every run, for processes the launcher
//!    did not start), shared memory removed, `summary.json` and `latency.json` completed
//!    ([`finish`]).

pub mod external;
pub mod finish;
pub mod plan;
pub mod procs;
pub mod split;
pub mod supervise;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use cohort_engine::{Model, Overrides, Summary};
use cohort_ipc::Run;
use cohort_ipc::transport;
use cohort_ipc::tunnel::{Placement, TunnelStatus};
use cohort_ipc_schema::{Party, Role, Service};
use cohort_ipc_schema::{ProcessExit, RunControl, control, names, source};
use cohort_os::sched::parse_cpus;
use cohort_os::signals;

use crate::args::{Idle, Mode, SharedArgs};
use crate::band::{Band, realtime_band};
pub use plan::{Plan, TUNNEL_BINARY, find_bin_dir, role_binaries};
pub use procs::describe_status;
use procs::{Proc, shutdown};
use split::{Split, start_tunnel, stop_tunnel, tunnel_failure, wait_tunnel_up};
use supervise::{Failure, Supervisor};

/// The flags of `cohort run` that only the process engine uses.
#[derive(clap::Args, Debug, Clone)]
pub struct ProcessArgs {
    #[command(flatten)]
    pub shared: SharedArgs,
    /// (--engine processes) The run id naming the run's services and shared memory
    /// [default: a fresh one].
    #[arg(long, value_name = "ID")]
    pub run_id: Option<String>,
    /// (--engine processes) Seconds to wait for every process of the run to notify
    /// ready, an --external one included [default: 30; 600 with --external].
    #[arg(
        long = "start-timeout",
        alias = "ready-timeout",
        value_name = "SECONDS"
    )]
    pub start_timeout: Option<f64>,
    /// (--engine processes) Leave these roles to processes cohort does not start: your
    /// own controller, in any language (a comma-separated list of agent:J, agent:J-K,
    /// agents, leader). The launcher starts every other role, prints the run id and the
    /// services each outside process must open, writes its contract (`cohort schema`) to
    /// <OUT>/external/<role>.json, waits --start-timeout for its ready, and treats its
    /// death like any other. One that attached before the launcher is accepted
    /// [default: none].
    #[arg(long, value_name = "ROLES", conflicts_with = "only")]
    pub external: Option<String>,
    /// (--engine processes) End the run as failed when it has made no progress for this
    /// many seconds, saying who waits for what [default: never; the watchdog only
    /// reports].
    #[arg(long, value_name = "SECONDS")]
    pub stall_timeout: Option<f64>,
    /// (--engine processes) Folder holding cohort-plant, cohort-agent, ... [default: the
    /// folder of the running executable].
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// Run only these roles on this host, for a run across hosts: a comma-separated list
    /// of plant, leader, topology, recorder, agents, agent:J, agent:J-K. The host running
    /// the plant (and the recorder) is the primary: it starts and stops the run and writes
    /// the run folder. Every host needs the same scenario and --run-id, and a tunnel
    /// (--tunnel-listen / --tunnel-connect / --zenoh-config). To leave a role to a
    /// process of your own on this host, use --external [default: every role, no
    /// tunnel].
    #[arg(long, value_name = "ROLES")]
    pub only: Option<String>,
    /// (--only) Zenoh endpoint this host's tunnel listens on, e.g. tcp/0.0.0.0:7447
    /// (repeatable) [default: none].
    #[arg(long, value_name = "ENDPOINT")]
    pub tunnel_listen: Vec<String>,
    /// (--only) Zenoh endpoint this host's tunnel connects to, e.g. tcp/10.0.0.1:7447
    /// (repeatable) [default: none].
    #[arg(long, value_name = "ENDPOINT")]
    pub tunnel_connect: Vec<String>,
    /// (--only) A Zenoh configuration file (JSON5) for this host's tunnel; the two flags
    /// above apply on top of it [default: Zenoh's defaults].
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// (--only) Longest sleep of the tunnel's relay loop, in microseconds: at worst what a
    /// foreign process's sample waits to leave this host (cohort's publishers wake the
    /// tunnel, and what arrives from another host is relayed at once). 0 = poll.
    #[arg(long, value_name = "US", default_value_t = 500)]
    pub tunnel_period_us: u64,
    /// (--only) How many other hosts' tunnels this host's waits for before it starts
    /// (a run over three hosts: 2 on each).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub peers: usize,
    /// (--mode realtime) How the host's CPUs idle while the run lasts: awake (hold a
    /// zero-latency PM QoS request, as cyclictest does: the cpuidle governor keeps every
    /// CPU in its shallowest state; a kernel without a cpuidle driver, as on many virtual
    /// machines, ignores it), spin (as awake, and a thread per CPU at SCHED_IDLE that spins
    /// whenever nothing else runs, so that no CPU halts: for a machine whose CPUs are its
    /// own; a virtual machine may be throttled by its host for it) or os (leave it to the
    /// OS).
    #[arg(long, value_enum, default_value_t = Idle::Awake)]
    pub idle: Idle,
    /// Lockstep or realtime (set from `cohort run --mode`).
    #[arg(skip)]
    pub mode: Mode,
}

impl Default for ProcessArgs {
    fn default() -> Self {
        ProcessArgs {
            shared: SharedArgs::default(),
            run_id: None,
            start_timeout: None,
            external: None,
            stall_timeout: None,
            bin_dir: None,
            only: None,
            tunnel_listen: Vec::new(),
            tunnel_connect: Vec::new(),
            zenoh_config: None,
            tunnel_period_us: 500,
            peers: 1,
            idle: Idle::Awake,
            mode: Mode::Lockstep,
        }
    }
}

/// Default of `--start-timeout`.
pub const START_TIMEOUT_S: f64 = 30.0;
/// Default of `--start-timeout` with `--external`: a person may have to start the outside
/// process by hand.
pub const EXTERNAL_START_TIMEOUT_S: f64 = 600.0;

impl ProcessArgs {
    /// `--start-timeout`, or its default.
    pub fn start_timeout(&self) -> f64 {
        self.start_timeout.unwrap_or(if self.external.is_some() {
            EXTERNAL_START_TIMEOUT_S
        } else {
            START_TIMEOUT_S
        })
    }
}

/// Runs model `m` as one process per role and writes the run folder `out`.
pub fn launch(m: &Model, out: &Path, p: &ProcessArgs, quiet: bool) -> anyhow::Result<Summary> {
    launch_host(m, out, p, quiet)?.ok_or_else(|| {
        anyhow!("this host runs no plant: the run's summary is written on the primary host")
    })
}

/// [`launch`] for one host of a run across hosts (`--only`): the primary host (the one
/// with the plant) returns the run's summary, a secondary one `None` once its roles ended.
pub fn launch_host(
    m: &Model,
    out: &Path,
    p: &ProcessArgs,
    quiet: bool,
) -> anyhow::Result<Option<Summary>> {
    // Ctrl-C / SIGTERM become a flag for the duration of the run, so the children are
    // stopped in order rather than this process dying under them.
    signals::install();
    let result = launch_inner(m, out, p, quiet);
    signals::restore_default();
    result
}

/// The launcher's own ports in the run.
struct Ports {
    run: Run,
    /// The primary's: START and STOP.
    control_pub: Option<cohort_ipc::Pub<RunControl>>,
    /// A secondary's: the primary's START and STOP.
    control_sub: Option<cohort_ipc::Sub<RunControl>>,
    ready: iceoryx2::port::listener::Listener<transport::Svc>,
    clock: cohort_ipc::Sub<RunControl>,
}

impl Ports {
    fn open(plan: &Plan, vehicles: usize) -> anyhow::Result<Ports> {
        let run = Run::join_mode(&plan.run_id, "launcher", vehicles, plan.mode.is_realtime())?;
        let realtime = plan.mode.is_realtime();
        let control_buffer = Service::Control.buffer_for(Party::Launcher, realtime);
        Ok(Ports {
            control_pub: plan
                .primary
                .then(|| run.publisher::<RunControl>(Service::Control))
                .transpose()?,
            control_sub: (!plan.primary)
                .then(|| run.subscriber::<RunControl>(Service::Control, control_buffer))
                .transpose()?,
            ready: run.listener(&names::ready(&plan.run_id))?,
            clock: run.subscriber(
                Service::Clock,
                Service::Clock.buffer_for(Party::Launcher, realtime),
            )?,
            run,
        })
    }

    /// START or STOP to every process of the run (the primary only).
    fn send(&self, command: u32) -> anyhow::Result<()> {
        if let Some(publisher) = &self.control_pub {
            let msg = RunControl {
                // Its send time is the realtime run's common time origin (plus a lead).
                header: cohort_ipc_schema::Header::new(
                    source::LAUNCHER,
                    0,
                    0.0,
                    cohort_os::clock::monotonic_ns(),
                ),
                command,
                reserved: 0,
                arg: 0,
            };
            transport::send(publisher, msg, &names::control(self.run.run_id()))?;
        }
        Ok(())
    }

    /// Whether the primary has sent STOP (a secondary's view).
    fn stop_seen(&self) -> bool {
        let Some(sub) = &self.control_sub else {
            return false;
        };
        let name = names::control(self.run.run_id());
        let mut seen = false;
        while let Ok(Some(msg)) = transport::receive(sub, &name) {
            seen |= msg.command == control::STOP;
        }
        seen
    }
}

fn launch_inner(
    m: &Model,
    out: &Path,
    p: &ProcessArgs,
    quiet: bool,
) -> anyhow::Result<Option<Summary>> {
    let plan = Plan::new(m, out, p)?;
    let (m, band) = prepare(m, &plan)?;
    let m = &m;
    let vehicles = m.vehicles();
    // From here on every way out, an error's `?` included, tears down in order.
    let mut live = Live {
        procs: Vec::new(),
        split: None,
        ports: None,
        domain: plan.domain.clone(),
        torn_down: false,
    };

    // The tunnel first: it pre-creates the services that cross hosts, which must exist
    // (with room for its relay publisher) before anyone else opens them.
    if plan.split {
        let tunnel = if plan.wants_tunnel {
            Some(start_tunnel(
                &plan.bin_dir,
                &plan.out,
                p,
                &plan.run_id,
                vehicles,
                &plan.placement,
            )?)
        } else {
            tracing::warn!(
                "--only without a tunnel: only the roles in this host's domain can be reached"
            );
            None
        };
        let split = live.split.insert(Split {
            placement: plan.placement.clone(),
            tunnel,
            status_path: plan.out.join("tunnel.json"),
            status: TunnelStatus::default(),
        });
        if split.tunnel.is_some() {
            wait_tunnel_up(split, p.start_timeout(), quiet)?;
        }
    }
    // A secondary host's processes keep the primary's clock.
    let offset = live
        .split
        .as_ref()
        .and_then(|s| s.status.offset_ns)
        .unwrap_or(0);
    cohort_os::clock::set_offset_ns(offset);
    let ports: &Ports = live.ports.insert(Ports::open(&plan, vehicles)?);
    let latency_dir = plan.latency_dir();
    if plan.mode.is_realtime() {
        std::fs::create_dir_all(&latency_dir)
            .with_context(|| format!("creating {}", latency_dir.display()))?;
    }

    // Spawn.
    let base = plan.role_args(m, p, offset);
    for role in &plan.roles {
        ports.run.flags().clear_start(role.index);
        let log = plan.logs().join(format!("{}.log", role.name));
        let argv = plan.argv(role, &base, &latency_dir);
        let proc = Proc::spawn(
            &role.name,
            role.index,
            &plan.bin_dir.join(role.binary),
            &argv,
            log,
        )
        .with_context(|| format!("starting {}", role.name))?;
        live.procs.push(proc);
    }
    let procs = &mut live.procs;
    if !quiet {
        let external = if plan.external.is_empty() {
            String::new()
        } else {
            let names: Vec<String> = plan.external.iter().map(|&i| Role::node_of(i)).collect();
            format!(", external: {}", names.join(", "))
        };
        eprintln!(
            "run {}: {} processes ({} agents{external}), {}, logs in {}",
            plan.run_id,
            procs.len(),
            procs
                .iter()
                .filter(|p| (1..=vehicles).contains(&p.index))
                .count(),
            match plan.mode {
                Mode::Realtime => {
                    let r = &m.r.realtime;
                    format!(
                        "realtime (plant {} Hz, agents {} Hz, speed {})",
                        r.plant_rate, r.agent_rate, r.speed
                    )
                }
                Mode::Lockstep => format!("wait {}", plan.wait.name()),
            },
            plan.logs().display()
        );
    }

    // Before the announcement: a hello sent as soon as the user starts the process finds
    // its subscriber.
    let mut greetings = external::Greeting::open(&ports.run, &plan, vehicles)?;
    external::announce(m, &plan)?;
    let mut failure = await_ready(
        &plan,
        m,
        ports,
        &mut greetings,
        procs,
        live.split.as_mut(),
        p.start_timeout(),
    );
    let started = Instant::now();
    // Realtime: the CPUs kept out of their idle sleep on every host of the run, from
    // before the start to the end.
    let awake = (plan.mode.is_realtime() && failure.is_none() && p.idle != Idle::Os).then(|| {
        let cpus = p.shared.cpus.as_deref().and_then(|c| parse_cpus(c).ok());
        let awake = cohort_os::awake::KeepAwake::start(p.idle == Idle::Spin, cpus.as_deref());
        tracing::info!(granted = ?awake.granted, "keeping the CPUs awake");
        awake
    });
    // Realtime: a bare timer loop at the plant's rate, in a thread of this process, for
    // the whole run: what the host alone does to a periodic loop.
    let host_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut host_thread = None;
    let bar = progress_bar(m.ticks(), quiet);
    let mut sup = Supervisor::new(
        &ports.run,
        vehicles,
        plan.primary,
        m.r.faults.on_vehicle_loss == cohort_topology::OnVehicleLoss::Continue,
        &ports.clock,
        p.shared.watchdog(),
        p.stall_timeout
            .and_then(|s| Duration::try_from_secs_f64(s).ok()),
    );
    if failure.is_none() {
        sup.watch_external(&plan.external);
        let exits = names::exits(&plan.run_id);
        if plan.primary {
            sup.exits_in = Some((
                ports
                    .run
                    .subscriber::<ProcessExit>(Service::Exits, Service::Exits.max_buffer())?,
                exits,
            ));
            if plan.mode.is_realtime() {
                let stop = host_stop.clone();
                let rate = m.r.realtime.plant_rate;
                let origin = cohort_os::clock::monotonic_ns() + crate::host::START_LEAD_NS;
                host_thread = Some(std::thread::spawn(move || {
                    // The plant's scheduling, so the comparison is like for like.
                    let sched = cohort_os::sched::Sched::apply(
                        Some(cohort_os::sched::priority::PLANT),
                        None,
                    );
                    let mut part = cohort_runtime::timing::host_loop(rate, origin, &stop);
                    part.sched = sched;
                    part
                }));
            }
            ports.send(control::START)?;
        } else if plan.split {
            sup.exits_out = Some((ports.run.publisher::<ProcessExit>(Service::Exits)?, exits));
        }
        failure = supervise_run(&plan, ports, &mut sup, procs, live.split.as_mut(), &bar);
    }
    bar.finish_and_clear();
    host_stop.store(true, std::sync::atomic::Ordering::Relaxed);

    // Finish.
    shutdown(procs);
    let host_part = host_thread.and_then(|t| t.join().ok()).map(|mut part| {
        part.awake = awake.as_ref().map(|a| a.granted.clone());
        part
    });
    drop(awake);
    let _ = ports.send(control::STOP);
    external::await_departure(&plan);
    if let Some(s) = live.split.as_mut() {
        // Let STOP cross, and the other hosts' roles end, before the tunnel closes; a
        // secondary whose last role died lets its report of the death cross first.
        let linger = if plan.primary {
            Duration::from_secs(3)
        } else if !sup.survived.is_empty() {
            Duration::from_secs(1)
        } else {
            Duration::ZERO
        };
        let deadline = Instant::now() + linger;
        while s.tunnel.is_some() && Instant::now() < deadline {
            s.refresh();
            if s.status.peers.iter().all(|p| p.done || p.silent_ms > 1000) {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let tick = sup.tick;
    let survived = std::mem::take(&mut sup.survived);
    drop(sup);
    // Every port before the node it belongs to.
    drop(greetings);
    let leftovers = live.tear_down();
    let procs = &mut live.procs;
    if !quiet {
        eprintln!(
            "run {}: processes ended after {:.3} s",
            plan.run_id,
            started.elapsed().as_secs_f64()
        );
    }
    if !leftovers.is_empty() {
        tracing::warn!(
            "run {} left shared memory behind: {}",
            plan.run_id,
            leftovers.join(", ")
        );
    }
    if !plan.primary {
        return match failure {
            Some(f) => Err(refusal_or(&f, failure_message(&plan, &f, procs))),
            None => Ok(None),
        };
    }
    let external: Vec<String> = plan.external.iter().map(|&i| Role::node_of(i)).collect();
    // An external agent writes its timing report where its contract says, if it does.
    let roles: Vec<String> = procs
        .iter()
        .map(|p| p.role.clone())
        .chain(external.iter().filter(|r| r.starts_with("agent-")).cloned())
        .collect();
    let verdict = finish::Verdict {
        external: &external,
        model: m,
        out: &plan.out,
        failure: failure.as_ref(),
        survived: &survived,
        tick,
        realtime: band.map(|b| (b, host_part.unwrap_or_default(), roles.as_slice())),
    };
    let summary = verdict.write();
    if let Some(f) = &failure {
        return Err(refusal_or(f, failure_message(&plan, f, procs)));
    }
    let summary = summary?;
    if plan.mode.is_realtime()
        && !quiet
        && let Ok(text) = std::fs::read_to_string(plan.out.join(cohort_runfolder::LATENCY))
        && let Ok(report) = serde_json::from_str::<cohort_runtime::timing::LatencyReport>(&text)
    {
        eprint!("{}", report.table());
        if let Ok(events) = std::fs::File::open(plan.out.join(cohort_runfolder::EVENTS)) {
            let per_vehicle = cohort_runfolder::command_timeouts(std::io::BufReader::new(events));
            eprintln!("{}", cohort_runfolder::command_timeouts_line(&per_vehicle));
        }
    }
    Ok(Some(summary))
}

/// Step 2: the realtime bound, the resolved scenario in the run folder, a clean run id.
/// Returns the model the roles will load (with the realtime bound written in) and the
/// bound.
fn prepare(m: &Model, plan: &Plan) -> anyhow::Result<(Model, Option<Band>)> {
    let (m, band) = match plan.mode {
        Mode::Realtime if plan.primary => {
            let dir = plan.out.join(".emulated");
            let band = realtime_band(m, &dir).context("emulating the realtime control rate")?;
            let _ = std::fs::remove_dir_all(&dir);
            let m = m.with_overrides(&Overrides {
                realtime_tolerance: Some((band.position, band.heading)),
                ..Overrides::default()
            })?;
            (m, Some(band))
        }
        _ => (m.clone(), None),
    };
    std::fs::create_dir_all(plan.logs())
        .with_context(|| format!("creating {}", plan.logs().display()))?;
    // Every role loads this file; written whole (rename) before any of them starts, and
    // never again (the recorder leaves an equal file alone). `m` is by construction what
    // this text resolves to (`Model::from_loaded` resolves the text it renders).
    cohort_runfolder::write_atomic(&plan.scenario_file, m.resolved_toml.as_bytes())
        .with_context(|| format!("writing {}", plan.scenario_file.display()))?;
    // Another Unix user's run of this id: refused before anything of ours touches its
    // files (once here and at the launcher's join, not on every look-up of the run).
    cohort_ipc::domain::check_shm_owner(&plan.domain)?;
    // Runs whose launcher died (kill -9) left their bookkeeping files: sweep them.
    for id in cohort_ipc::housekeeping::sweep_dead_runs(Duration::from_secs(10)) {
        tracing::info!("removed the leftovers of the dead run {id}");
    }
    // A run id reused after a crash: clear what the dead processes left.
    let (cleaned, _) = cohort_ipc::housekeeping::cleanup_dead_nodes(&plan.domain)?;
    if cleaned > 0 {
        tracing::info!("removed {cleaned} dead node(s) of run {}", plan.run_id);
    }
    // A process of an --external role may attach before the launcher: it is expected; so
    // may an observer waiting for the run (it takes no role's slot).
    let (early, others): (Vec<_>, Vec<_>) = cohort_ipc::housekeeping::nodes(&plan.domain)?
        .into_iter()
        .filter(|n| !n.dead && n.name != cohort_ipc_schema::graph::OBSERVER_NODE)
        .partition(|n| plan.external.iter().any(|&i| n.name == Role::node_of(i)));
    if !others.is_empty() {
        let who: Vec<String> = others
            .iter()
            .map(|n| format!("{} (pid {})", n.name, n.pid))
            .collect();
        bail!(
            "run id {} is in use: {} live process(es) are attached to it: {}{}",
            plan.run_id,
            others.len(),
            who.join(", "),
            if plan.external.is_empty() {
                ""
            } else {
                " (only the --external roles may attach before the launcher)"
            }
        );
    }
    // Stale flags of an earlier run with this id would only cost useless notifications,
    // but start clean; not under a process that already mapped them.
    if early.is_empty() {
        cohort_ipc::wake_flags::WakeFlags::unlink(&plan.domain);
    }
    Ok((m, band))
}

/// Step 3's wait: every expected process ready. The primary waits for every role of the
/// run, wherever it runs (a remote role's notification arrives through the tunnel); a
/// secondary for its own.
fn await_ready(
    plan: &Plan,
    m: &Model,
    ports: &Ports,
    greetings: &mut [external::Greeting],
    procs: &mut [Proc],
    mut split: Option<&mut Split>,
    timeout: f64,
) -> Option<Failure> {
    let vehicles = m.vehicles();
    let expected: BTreeSet<usize> = if plan.primary {
        Placement::all(vehicles).indices().collect()
    } else {
        procs.iter().map(|p| p.index).collect()
    };
    let mut up: BTreeSet<usize> = BTreeSet::new();
    let mut external_seen = std::collections::BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs_f64(timeout.max(0.1));
    // An outside agent counts once its hello fitted the run.
    let counted = |up: &BTreeSet<usize>, greetings: &[external::Greeting]| -> BTreeSet<usize> {
        up.iter()
            .copied()
            .filter(|i| {
                greetings
                    .iter()
                    .find(|g| g.vehicle == *i)
                    .is_none_or(|g| g.accepted)
            })
            .collect()
    };
    // A subset, not equality: through the tunnel a host also hears the others' roles.
    let flags = ports.run.flags();
    while !expected.is_subset(&counted(&up, greetings)) {
        // The notifications (of every process: a foreign one, another host's through the
        // tunnel) and, for this launcher's children, the ready words, which no full event
        // socket can lose.
        let _ = ports.ready.timed_wait(
            |event| {
                up.insert(event.id.as_value());
            },
            Duration::from_millis(20),
        );
        for p in procs.iter() {
            if flags.ready_pid(p.index) == p.pid() {
                up.insert(p.index);
                // The primary is who waits: its children may stop repeating. A secondary's
                // keep notifying, for the primary to hear them through the tunnel.
                if plan.primary {
                    flags.acknowledge(p.index, p.pid());
                }
            }
        }
        // An --external process heard on the event: acknowledged too if it writes a ready
        // word (a cohort binary started by hand), so that it stops repeating; an agent only
        // once its hello is in (a hello sent before our subscriber existed is lost, and
        // only its repetition brings another).
        let greeted = |i: usize| greetings.iter().all(|g| g.vehicle != i || g.accepted);
        for &i in plan
            .external
            .iter()
            .filter(|&&i| up.contains(&i) && greeted(i))
        {
            let pid = flags.ready_pid(i);
            if plan.primary && pid != 0 && flags.acknowledged(i) != pid {
                flags.acknowledge(i, pid);
            }
        }
        for g in greetings.iter_mut() {
            match g.read(m, plan) {
                Ok(Some(why)) => return Some(Failure::Refused(why)),
                Ok(None) => {}
                Err(e) => return Some(Failure::Other(format!("{e:#}"))),
            }
            if g.accepted || !up.contains(&g.vehicle) {
                continue;
            }
            let since = *g.ready_at.get_or_insert_with(Instant::now);
            if since.elapsed() > external::HELLO_GRACE {
                let role = Role::Agent(g.vehicle).node();
                return Some(Failure::Refused(format!(
                    "{role} (external) notified ready but sent no hello on {} within {:.0} s: \
                     the launcher cannot tell which contract it was given (schema version {} \
                     has the hello; see docs/foreign-controllers.md)",
                    names::hello(&plan.run_id, g.vehicle),
                    external::HELLO_GRACE.as_secs_f64(),
                    cohort_ipc_schema::SCHEMA_VERSION
                )));
            }
        }
        if let Some(p) = procs
            .iter_mut()
            .find_map(|p| p.failed().is_some().then_some(p))
            && let Some(status) = p.poll()
        {
            return Some(Failure::Other(format!(
                "{} before the run started",
                p.describe(status)
            )));
        }
        if signals::stop_requested() {
            return Some(Failure::Interrupted(signals::stop_signal()));
        }
        if !plan.external.is_empty()
            && let Some(why) = external::left_before_ready(plan, &up, &mut external_seen)
        {
            return Some(Failure::Other(format!("{why} before the run started")));
        }
        if let Some(s) = split.as_deref_mut()
            && let Some(f) = tunnel_failure(s)
        {
            return Some(Failure::Other(format!("{f} before the run started")));
        }
        if Instant::now() > deadline {
            if let Some(s) = split.as_deref_mut() {
                s.refresh();
            }
            let missing: Vec<String> = expected
                .iter()
                .filter(|i| !up.contains(i))
                .map(|&i| match procs.iter().find(|p| p.index == i) {
                    Some(p) => format!("{} (pid {})", p.role, p.pid()),
                    None if plan.external.contains(&i) => external::whereabouts(plan, i),
                    None => format!(
                        "{} ({})",
                        Role::node_of(i),
                        split
                            .as_deref()
                            .map_or_else(|| "not started".to_string(), |s| s.whereabouts(i))
                    ),
                })
                .collect();
            return Some(Failure::Other(format!(
                "not ready after {timeout:.1} s: {}",
                missing.join(", ")
            )));
        }
    }
    None
}

/// Step 4: until the run is over for this host.
fn supervise_run(
    plan: &Plan,
    ports: &Ports,
    sup: &mut Supervisor,
    procs: &mut [Proc],
    mut split: Option<&mut Split>,
    bar: &indicatif::ProgressBar,
) -> Option<Failure> {
    loop {
        sup.read_clock(bar);
        if let Some(f) = sup.poll(procs) {
            return Some(f);
        }
        if let Some(s) = split.as_deref_mut()
            && let Some(f) = tunnel_failure(s)
        {
            return Some(Failure::Other(f));
        }
        if plan.primary {
            // The recorder has written the summary: the run is over, whatever the others
            // still do (after a divergence they wait for a tick that will not come).
            let recorder_done = procs
                .iter_mut()
                .find(|p| p.role == "recorder")
                .and_then(|p| p.poll())
                .is_some_and(|s| s.success());
            if recorder_done {
                return None;
            }
        } else if ports.stop_seen() {
            // A secondary: the primary has ended the run.
            return None;
        }
        if procs.iter_mut().all(|p| p.poll().is_some()) {
            // The last may have ended since the supervisor looked: it sees them now (a
            // death is then reported to the primary, or ends the run), not never.
            return sup.poll(procs);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The error of failure `f` with `message`: a refused contract is its own error type (the
/// CLI's exit status 2), anything else a plain one.
fn refusal_or(f: &Failure, message: String) -> anyhow::Error {
    match f {
        Failure::Refused(_) => crate::handshake::ContractRefused(message).into(),
        _ => anyhow!(message),
    }
}

/// The error a failed launch reports: the cause, the culprit's last words (kept in
/// memory, so a full disk does not lose them), and where the run folder is.
fn failure_message(plan: &Plan, f: &Failure, procs: &mut [Proc]) -> String {
    let (cause, culprit) = match f {
        Failure::Died(d) => (supervise::text(d), Some(d.role.clone())),
        Failure::Interrupted(s) => (
            format!("interrupted by signal {s} ({})", procs::signal_name(*s)),
            None,
        ),
        Failure::Stalled(why) => (format!("stalled: {why}"), None),
        Failure::Refused(why) => (why.clone(), None),
        Failure::Other(why) => {
            let culprit = procs
                .iter()
                .find(|p| why.starts_with(&format!("{} (", p.role)))
                .map(|p| p.role.clone());
            (why.clone(), culprit)
        }
    };
    let mut message = format!("run {}: {cause}", plan.run_id);
    if let Some(p) = culprit.and_then(|c| procs.iter_mut().find(|p| p.role == c)) {
        let (lines, log_error) = p.last_lines(5);
        if !lines.is_empty() {
            message.push_str(&format!(
                "\n--- last lines of {} ---\n{lines}",
                p.log.display()
            ));
        }
        if let Some(e) = log_error {
            message.push_str(&format!("\n(its log could not be written: {e})"));
        }
    }
    message.push_str(&format!(
        "\nthe run folder {} holds every tick recorded up to then; logs in {}",
        plan.out.display(),
        plan.logs().display()
    ));
    message
}

/// A progress bar over the ticks on a terminal, hidden otherwise.
pub fn progress_bar(ticks: u64, quiet: bool) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(ticks);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} ticks ({per_sec}, eta {eta})",
    ) {
        bar.set_style(style);
    }
    bar
}

/// What a launch holds that must be let go of in order, however the launch ends: the
/// children (producers first, the recorder last), the tunnel (after the children, so STOP
/// and their last samples cross), then the launcher's ports and node and what killed
/// children left in shared memory. Dropping it tears down; [`Live::tear_down`] does it
/// earlier and says what shared memory remained.
struct Live {
    procs: Vec<Proc>,
    split: Option<Split>,
    ports: Option<Ports>,
    domain: String,
    /// [`Live::tear_down`] has run.
    torn_down: bool,
}

impl Live {
    /// Stops what still runs and removes the run's shared memory; returns the run's
    /// shared-memory files that remain (should be none). Doing it twice does nothing more.
    fn tear_down(&mut self) -> Vec<String> {
        shutdown(&mut self.procs);
        if let Some(s) = self.split.as_mut() {
            stop_tunnel(s);
        }
        if std::mem::replace(&mut self.torn_down, true) {
            return Vec::new();
        }
        // Every port before the node it belongs to, or iceoryx2 cannot remove the node.
        if let Some(Ports {
            run,
            control_pub,
            control_sub,
            ready,
            clock,
        }) = self.ports.take()
        {
            drop((control_pub, control_sub, ready, clock));
            drop(run);
        }
        // Also when the launcher's own ports never opened: the children (and the tunnel)
        // may have joined the run before the start failed.
        let _ = cohort_ipc::housekeeping::cleanup_dead_nodes(&self.domain);
        cohort_ipc::housekeeping::remove_domain_counter(&self.domain)
            .unwrap_or_else(|_| cohort_ipc::housekeeping::shm_files(&self.domain))
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        let leftovers = self.tear_down();
        if !leftovers.is_empty() {
            tracing::warn!("shared memory left behind: {}", leftovers.join(", "));
        }
    }
}

/// Reads `summary.json` back into a [`Summary`].
pub fn read_summary(path: &Path) -> anyhow::Result<Summary> {
    Ok(cohort_runfolder::read_summary(path)?)
}
