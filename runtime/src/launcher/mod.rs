//! `cohort run --engine processes`: spawns one OS process per role, starts them in
//! lockstep once all are up, supervises them, and shuts them down in order.
//!
//! * A fresh run id per run (unless `--run-id`); the run's iceoryx2 domain is cleaned of
//!   dead nodes before the start and after the end, so a `kill -9` leaves nothing behind.
//! * The binaries are found next to the running executable (or `--bin-dir`).
//! * Readiness: every child notifies the run's `ready` event with its process index once
//!   its ports are up; the launcher waits for all of them (with a timeout naming who did
//!   not come up), then publishes `START` on `control`.
//! * Supervision: a child that exits with an error or is killed ends the run with a
//!   message naming it and its exit status; the recorder has every complete tick on disk.
//!   Except an agent when the scenario says `on_vehicle_loss = "continue"`: the launcher
//!   frees what the dead process held and tells the topology manager (`crate::control`),
//!   and the run goes on without that vehicle.
//! * Ctrl-C / SIGTERM: the producers (plant, agents, leader, topology manager) are
//!   stopped first, the recorder last, so it records every tick that is complete.
//! * Only the pids this launcher spawned are ever signalled.
//! * Every child's stdout and stderr go to `<out>/logs/<role>.log`.

use std::collections::BTreeSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use cohort_engine::{Model, Summary};
use cohort_ipc_schema::{RunControl, control, names, process_index, source};
use cohort_runfolder::{LATENCY, LOGS, SCENARIO, SUMMARY};

use crate::ipc::process::send_control;
use crate::ipc::transport::{self, Kind};
use crate::ipc::tunnel::{Placement, TunnelStatus, role_name};
use crate::ipc::{Run, WaitStrategy, signals};

/// The flags of `cohort run` that only the process engine uses.
#[derive(clap::Args, Debug, Clone)]
pub struct ProcessArgs {
    /// (--engine processes) How the processes wait for samples: block (sleep on an
    /// iceoryx2 event), yield (poll and yield the CPU), spin (poll in a tight loop),
    /// adaptive (poll with yield for --poll-budget-us, then block). With --only in
    /// lockstep, adaptive becomes yield and block is refused (nothing wakes a process
    /// from another host).
    #[arg(long, value_enum, default_value_t = WaitStrategy::Adaptive)]
    pub wait: WaitStrategy,
    /// (--engine processes) Polling budget of --wait adaptive, in microseconds [default:
    /// 30 per process of the run, at least 200].
    #[arg(long, value_name = "US")]
    pub poll_budget_us: Option<u64>,
    /// (--engine processes) The run id naming the run's services and shared memory
    /// [default: a fresh one].
    #[arg(long, value_name = "ID")]
    pub run_id: Option<String>,
    /// (--engine processes) Seconds to wait for every process to come up.
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0)]
    pub ready_timeout: f64,
    /// (--engine processes) Folder holding cohort-plant, cohort-agent, ... [default: the
    /// folder of the running executable].
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// (--mode realtime) Pin every process to these CPUs, e.g. `0,1` or `1` [default:
    /// unpinned].
    #[arg(long, value_name = "LIST")]
    pub cpus: Option<String>,
    /// Run only these roles on this host, for a run across hosts: a comma-separated list
    /// of plant, leader, topology, recorder, agents, agent:J, agent:J-K. The host running
    /// the plant (and the recorder) is the primary: it starts and stops the run and writes
    /// the run folder. Every host needs the same scenario and --run-id, and a tunnel
    /// (--tunnel-listen / --tunnel-connect / --zenoh-config) [default: every role, no
    /// tunnel].
    #[arg(long, value_name = "ROLES")]
    pub only: Option<String>,
    /// This host's tag: its iceoryx2 domain becomes cohort_<RUN_ID>.<TAG>_. Needed only when
    /// several "hosts" share one machine (a test bed) [default: untagged].
    #[arg(long, value_name = "TAG")]
    pub host: Option<String>,
    /// (--only) Zenoh endpoint this host's tunnel listens on, e.g. tcp/0.0.0.0:7447
    /// (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub tunnel_listen: Vec<String>,
    /// (--only) Zenoh endpoint this host's tunnel connects to, e.g. tcp/10.0.0.1:7447
    /// (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub tunnel_connect: Vec<String>,
    /// (--only) A Zenoh configuration file (JSON5) for this host's tunnel; the two flags
    /// above apply on top of it.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// (--only) Period of the tunnel's relay loop, in microseconds (at worst the latency
    /// a sample gains per hop).
    #[arg(long, value_name = "US", default_value_t = 500)]
    pub tunnel_period_us: u64,
    /// (--only) How many other hosts' tunnels this host's waits for before it starts
    /// (a run over three hosts: 2 on each).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub peers: usize,
    /// Run in realtime mode (set from `cohort run --mode realtime`).
    #[arg(skip)]
    pub realtime: bool,
}

impl Default for ProcessArgs {
    fn default() -> Self {
        ProcessArgs {
            wait: WaitStrategy::Adaptive,
            poll_budget_us: None,
            run_id: None,
            ready_timeout: 30.0,
            bin_dir: None,
            cpus: None,
            only: None,
            host: None,
            tunnel_listen: Vec::new(),
            tunnel_connect: Vec::new(),
            zenoh_config: None,
            tunnel_period_us: 500,
            peers: 1,
            realtime: false,
        }
    }
}

/// The binary of the Zenoh tunnel (built from the separate `tunnel/` workspace).
pub const TUNNEL_BINARY: &str = "cohort-tunnel";

/// The binaries of the roles.
pub const ROLE_BINARIES: [&str; 5] = [
    "cohort-plant",
    "cohort-leader",
    "cohort-topology",
    "cohort-recorder",
    "cohort-agent",
];

/// How long a stopped child may take before it is killed.
const TERM_GRACE: Duration = Duration::from_secs(3);
/// The recorder gets longer: it drains and flushes what it has.
const RECORDER_GRACE: Duration = Duration::from_secs(10);

/// One spawned child.
struct Proc {
    role: String,
    index: usize,
    child: Child,
    log: PathBuf,
    status: Option<ExitStatus>,
    /// We asked it to stop; its exit status is then not a failure.
    stopped: bool,
    /// An agent whose death the run survives (`on_vehicle_loss = "continue"`).
    lost: bool,
}

impl Proc {
    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Polls the child; returns its status once it has exited.
    fn poll(&mut self) -> Option<ExitStatus> {
        if self.status.is_none()
            && let Ok(Some(status)) = self.child.try_wait()
        {
            self.status = Some(status);
        }
        self.status
    }

    fn terminate(&mut self) {
        if self.poll().is_none() {
            self.stopped = true;
            // SAFETY: kill(2) on the pid of a child we spawned and have not reaped yet, so
            // the pid cannot have been reused by another process.
            unsafe {
                libc::kill(self.pid() as libc::pid_t, libc::SIGTERM);
            }
        }
    }

    fn kill(&mut self) {
        if self.poll().is_none() {
            self.stopped = true;
            let _ = self.child.kill();
            if let Ok(status) = self.child.wait() {
                self.status = Some(status);
            }
        }
    }

    fn describe(&self, status: ExitStatus) -> String {
        format!(
            "{} (pid {}) {}",
            self.role,
            self.pid(),
            describe_status(status)
        )
    }
}

/// "exited with status 1", "was killed by signal 9 (SIGKILL)".
pub fn describe_status(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    if let Some(code) = status.code() {
        format!("exited with status {code}")
    } else if let Some(signal) = status.signal() {
        format!("was killed by signal {signal} ({})", signal_name(signal))
    } else {
        format!("ended ({status})")
    }
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGHUP => "SIGHUP",
        libc::SIGPIPE => "SIGPIPE",
        _ => "signal",
    }
}

/// Finds the folder holding the role binaries: `--bin-dir`, else the running executable's
/// folder, else its parent (a test binary runs from `target/<profile>/deps`).
pub fn find_bin_dir(explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
    let has_all = |dir: &Path| ROLE_BINARIES.iter().all(|b| dir.join(b).is_file());
    if let Some(dir) = explicit {
        if has_all(dir) {
            return Ok(dir.to_path_buf());
        }
        bail!(
            "--bin-dir {} does not hold all of {}",
            dir.display(),
            ROLE_BINARIES.join(", ")
        );
    }
    let exe = std::env::current_exe().context("locating the running executable")?;
    let mut candidates = Vec::new();
    if let Some(dir) = exe.parent() {
        candidates.push(dir.to_path_buf());
        if let Some(parent) = dir.parent() {
            candidates.push(parent.to_path_buf());
        }
    }
    for dir in &candidates {
        if has_all(dir) {
            return Ok(dir.clone());
        }
    }
    bail!(
        "cannot find the process binaries ({}) next to {}; build them (`cargo build -p \
         cohort`) or pass --bin-dir",
        ROLE_BINARIES.join(", "),
        exe.display()
    )
}

fn tail(path: &Path, lines: usize) -> String {
    let Ok(text) = std::fs::read_to_string(path) else {
        return String::new();
    };
    let all: Vec<&str> = text.lines().collect();
    let from = all.len().saturating_sub(lines);
    all[from..].join("\n")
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

/// This host's share of a run across hosts.
struct Split {
    placement: Placement,
    /// The tunnel, when one was asked for (without one, nothing crosses: the negative
    /// control of the test bed).
    tunnel: Option<Proc>,
    status_path: PathBuf,
    status: TunnelStatus,
}

impl Split {
    fn refresh(&mut self) {
        if let Some(s) = TunnelStatus::read(&self.status_path) {
            self.status = s;
        }
    }

    /// Who runs role `index`, for error messages.
    fn whereabouts(&self, index: usize) -> String {
        if self.placement.contains(index) {
            return "this host".into();
        }
        match self.status.peers.iter().find(|p| p.roles.contains(&index)) {
            Some(peer) => format!("host {}", peer.host),
            None => "no host runs it".into(),
        }
    }
}

fn launch_inner(
    m: &Model,
    out: &Path,
    p: &ProcessArgs,
    quiet: bool,
) -> anyhow::Result<Option<Summary>> {
    let vehicles = m.vehicles();
    let placement = match &p.only {
        Some(spec) => Placement::parse(spec, vehicles)?,
        None => Placement::all(vehicles),
    };
    let split = p.only.is_some();
    let run_id = match (&p.run_id, split) {
        (Some(id), _) => id.clone(),
        (None, false) => transport::fresh_run_id(),
        (None, true) => {
            bail!("--only needs --run-id: every host of a run must be given the same run id")
        }
    };
    cohort_ipc_schema::check_run_id(&run_id)?;
    // Lockstep across hosts polls: a wake flag is host-local, so a producer never wakes a
    // consumer on another host, and a sleeping one would sleep out its whole time slice.
    let wait = match (split && !p.realtime, p.wait) {
        (true, WaitStrategy::Block) => bail!(
            "--only in lockstep needs a polling wait (--wait yield or spin): a process \
             sleeping on an event is never woken from another host"
        ),
        (true, WaitStrategy::Adaptive) => WaitStrategy::Yield,
        (_, w) => w,
    };
    let wants_tunnel =
        !p.tunnel_listen.is_empty() || !p.tunnel_connect.is_empty() || p.zenoh_config.is_some();
    if wants_tunnel && !split {
        bail!("--tunnel-listen, --tunnel-connect and --zenoh-config need --only");
    }
    transport::set_host(p.host.as_deref())?;
    let domain = transport::domain_of(&run_id);
    let primary = placement.is_primary();
    let bin_dir = find_bin_dir(p.bin_dir.as_deref())?;
    if vehicles > cohort_ipc_schema::MAX_VEHICLES {
        bail!(
            "{} vehicles: the process engine carries at most {}",
            vehicles,
            cohort_ipc_schema::MAX_VEHICLES
        );
    }

    std::fs::create_dir_all(out.join(LOGS))
        .with_context(|| format!("creating {}", out.join(LOGS).display()))?;
    let out = std::fs::canonicalize(out).with_context(|| format!("resolving {}", out.display()))?;
    // Every child loads the resolved scenario the launcher was given (overrides applied);
    // check it resolves to the very same model, or the runs could not be equal.
    let scenario = out.join(SCENARIO);
    std::fs::write(&scenario, &m.resolved_toml)
        .with_context(|| format!("writing {}", scenario.display()))?;
    let scenario_arg = scenario
        .to_str()
        .ok_or_else(|| anyhow!("the run folder path {} is not UTF-8", out.display()))?
        .to_string();
    let again = Model::load(&scenario_arg).context("re-loading the resolved scenario")?;
    if format!("{:?}", again.r) != format!("{:?}", m.r) {
        bail!(
            "the resolved scenario does not load back to the same model; cannot run it as processes"
        );
    }

    // Runs whose launcher died (kill -9) left their bookkeeping files: sweep them.
    for id in transport::sweep_dead_runs(Duration::from_secs(10)) {
        tracing::info!("removed the leftovers of the dead run {id}");
    }
    // A run id reused after a crash: clear what the dead processes left.
    let (cleaned, _) = transport::cleanup_dead_nodes(&domain)?;
    if cleaned > 0 {
        tracing::info!("removed {cleaned} dead node(s) of run {run_id}");
    }
    let live = transport::live_nodes(&domain)?;
    if live > 0 {
        bail!("run id {run_id} is in use: {live} live process(es) are attached to it");
    }
    // Stale flags of an earlier run with this id would only cost useless notifications,
    // but start clean.
    crate::ipc::wake_flags::WakeFlags::unlink(&domain);
    if let Some(cpus) = &p.cpus {
        crate::realtime::parse_cpus(cpus)?;
    }
    // The tunnel first: it pre-creates the services that cross hosts, which must exist
    // (with room for its relay publisher) before anyone else opens them.
    let mut split = if split {
        let tunnel = if wants_tunnel {
            Some(start_tunnel(
                &bin_dir, &out, p, &run_id, vehicles, &placement,
            )?)
        } else {
            tracing::warn!(
                "--only without a tunnel: only the roles in this host's domain can be reached"
            );
            None
        };
        let mut split = Split {
            placement: placement.clone(),
            tunnel,
            status_path: out.join("tunnel.json"),
            status: TunnelStatus::default(),
        };
        if split.tunnel.is_some()
            && let Err(e) = wait_tunnel_up(&mut split, p.ready_timeout, quiet)
        {
            stop_tunnel(&mut split);
            return Err(e);
        }
        Some(split)
    } else {
        None
    };
    // A secondary host's processes keep the primary's clock.
    let offset = split.as_ref().and_then(|s| s.status.offset_ns).unwrap_or(0);
    crate::ipc::clock::set_offset_ns(offset);
    let run = match Run::join_mode(&run_id, "launcher", vehicles, p.realtime) {
        Ok(run) => run,
        Err(e) => {
            if let Some(s) = split.as_mut() {
                stop_tunnel(s);
            }
            return Err(e.into());
        }
    };
    let latency_dir = out.join("latency");
    if p.realtime {
        std::fs::create_dir_all(&latency_dir)
            .with_context(|| format!("creating {}", latency_dir.display()))?;
    }
    let control_name = names::control(&run_id);
    // Only the primary host's launcher starts and stops the run; a secondary one listens.
    let control_pub = if primary {
        Some(run.publisher::<RunControl>(&control_name, Kind::Control)?)
    } else {
        None
    };
    let control_sub = if primary {
        None
    } else {
        Some(run.subscriber::<RunControl>(
            &control_name,
            Kind::Control,
            transport::LOCKSTEP_BUFFER,
        )?)
    };
    let ready = run.listener(&names::ready(&run_id))?;
    // The plant's clock, for the progress bar.
    let clock_name = names::clock(&run_id);
    let clock =
        run.subscriber::<RunControl>(&clock_name, Kind::Clock, transport::RECORDER_BUFFER)?;

    let common = |wait: WaitStrategy| -> Vec<String> {
        let mut args: Vec<String> = vec![
            "--scenario".into(),
            scenario_arg.clone(),
            "--origin".into(),
            m.origin.clone(),
            "--run-id".into(),
            run_id.clone(),
            "--wait".into(),
            wait.name().into(),
            "--parent-pid".into(),
            std::process::id().to_string(),
        ];
        if let Some(us) = p.poll_budget_us {
            args.extend(["--poll-budget-us".into(), us.to_string()]);
        }
        if p.realtime {
            args.push("--realtime".into());
            if let Some(cpus) = &p.cpus {
                args.extend(["--cpus".into(), cpus.clone()]);
            }
        }
        if let Some(host) = &p.host {
            args.extend(["--host".into(), host.clone()]);
        }
        if offset != 0 {
            args.extend(["--clock-offset-ns".into(), offset.to_string()]);
        }
        args
    };
    let mut plan: Vec<(String, usize, &str, Vec<String>)> = Vec::new();
    let out_arg = out.display().to_string();
    plan.push((
        "recorder".into(),
        process_index::RECORDER,
        "cohort-recorder",
        vec!["--out".into(), out_arg],
    ));
    plan.push(("plant".into(), process_index::PLANT, "cohort-plant", vec![]));
    plan.push((
        "leader".into(),
        process_index::LEADER,
        "cohort-leader",
        vec![],
    ));
    plan.push((
        "topology".into(),
        process_index::TOPOLOGY,
        "cohort-topology",
        vec![],
    ));
    for j in 1..=vehicles {
        plan.push((
            format!("agent-{j}"),
            j,
            "cohort-agent",
            vec!["--vehicle".into(), j.to_string()],
        ));
    }

    plan.retain(|(_, index, _, _)| placement.contains(*index));
    let mut procs: Vec<Proc> = Vec::with_capacity(plan.len());
    for (role, index, binary, extra) in plan {
        let log = out.join(LOGS).join(format!("{role}.log"));
        let mut extra = extra;
        if p.realtime {
            let part = latency_dir.join(format!("{role}.json"));
            extra.extend(["--latency-out".into(), part.display().to_string()]);
        }
        let spawned = spawn(&bin_dir.join(binary), &extra, &common(wait), &log);
        match spawned {
            Ok(child) => procs.push(Proc {
                role,
                index,
                child,
                log,
                status: None,
                stopped: false,
                lost: false,
            }),
            Err(e) => {
                shutdown(&mut procs);
                finish_ipc(run, &domain);
                if let Some(s) = split.as_mut() {
                    stop_tunnel(s);
                }
                return Err(e.context(format!("starting {role}")));
            }
        }
    }
    if !quiet {
        eprintln!(
            "run {run_id}: {} processes ({} agents), {}, logs in {}",
            procs.len(),
            vehicles,
            if p.realtime {
                let r = &m.r.realtime;
                format!(
                    "realtime (plant {} Hz, agents {} Hz, speed {})",
                    r.plant_rate, r.agent_rate, r.speed
                )
            } else {
                format!("wait {}", wait.name())
            },
            out.join(LOGS).display()
        );
    }

    // Readiness. The primary waits for every role of the run, wherever it runs (a remote
    // role's notification arrives through the tunnel); a secondary for its own.
    let expected: BTreeSet<usize> = if primary {
        Placement::all(vehicles).indices().collect()
    } else {
        procs.iter().map(|p| p.index).collect()
    };
    let mut up: BTreeSet<usize> = BTreeSet::new();
    let deadline = Instant::now() + Duration::from_secs_f64(p.ready_timeout.max(0.1));
    let mut failure: Option<String> = None;
    // A subset, not equality: through the tunnel a host also hears the others' roles.
    while !expected.is_subset(&up) {
        let _ = ready.timed_wait_all(
            |id| {
                up.insert(id.as_value());
            },
            Duration::from_millis(20),
        );
        if let Some(f) = first_failure(&mut procs) {
            failure = Some(format!("{f} before the run started"));
            break;
        }
        if signals::stop_requested() {
            failure = Some(format!(
                "interrupted by signal {} before the run started",
                signals::stop_signal()
            ));
            break;
        }
        if let Some(s) = split.as_mut()
            && let Some(f) = tunnel_failure(s)
        {
            failure = Some(format!("{f} before the run started"));
            break;
        }
        if Instant::now() > deadline {
            if let Some(s) = split.as_mut() {
                s.refresh();
            }
            let missing: Vec<String> = expected
                .iter()
                .filter(|i| !up.contains(i))
                .map(|&i| match procs.iter().find(|p| p.index == i) {
                    Some(p) => format!("{} (pid {})", p.role, p.pid()),
                    None => format!(
                        "{} ({})",
                        role_name(i),
                        split
                            .as_ref()
                            .map_or_else(String::new, |s| s.whereabouts(i))
                    ),
                })
                .collect();
            failure = Some(format!(
                "not ready after {:.1} s: {}",
                p.ready_timeout,
                missing.join(", ")
            ));
            break;
        }
    }

    let started = Instant::now();
    // Realtime: a bare timer loop at the plant's rate, in a thread of this process, for
    // the whole run: what the host alone does to a periodic loop.
    let host_stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut host_thread = None;
    if failure.is_none() && !primary {
        // A secondary host: its roles run until the primary's STOP (which they see
        // themselves), the tunnel fails, or they end.
        let bar = progress_bar(m.ticks(), quiet);
        let mut stopped = false;
        failure = supervise(
            &mut procs,
            &mut || {
                while let Ok(Some(msg)) = transport::receive(&clock, &clock_name) {
                    bar.set_position(msg.header.tick);
                }
                if let Some(c) = &control_sub {
                    while let Ok(Some(msg)) = transport::receive(c, &control_name) {
                        stopped |= msg.command == control::STOP;
                    }
                }
                stopped
            },
            &mut |_| false,
        );
        if failure.is_none()
            && let Some(s) = split.as_mut()
        {
            failure = tunnel_failure(s);
        }
        bar.finish_and_clear();
    } else if failure.is_none() {
        if p.realtime {
            let stop = host_stop.clone();
            let rate = m.r.realtime.plant_rate;
            let origin = crate::ipc::clock::monotonic_ns() + crate::realtime::START_LEAD_NS;
            host_thread = Some(std::thread::spawn(move || {
                // The plant's scheduling, so the comparison is like for like.
                let sched = crate::realtime::Sched::apply(Some(60), None);
                let mut part = crate::realtime::host_loop(rate, origin, &stop);
                part.sched = sched;
                part
            }));
        }
        if let Some(control_pub) = &control_pub {
            send_control(
                control_pub,
                &control_name,
                source::LAUNCHER,
                0,
                0.0,
                control::START,
                0,
            )?;
        }
        let bar = progress_bar(m.ticks(), quiet);
        let survive = m.r.faults.on_vehicle_loss == cohort_topology::OnVehicleLoss::Continue;
        let mut lose = |p: &Proc| -> bool {
            survive && p.role.starts_with("agent-") && vehicle_lost(&run, p, quiet)
        };
        let mut tunnel_down = None;
        failure = supervise(
            &mut procs,
            &mut || {
                while let Ok(Some(msg)) = transport::receive(&clock, &clock_name) {
                    bar.set_position(msg.header.tick);
                }
                if let Some(s) = split.as_mut()
                    && tunnel_down.is_none()
                {
                    tunnel_down = tunnel_failure(s);
                }
                tunnel_down.is_some()
            },
            &mut lose,
        );
        if failure.is_none() {
            failure = tunnel_down;
        }
        bar.finish_and_clear();
    }
    host_stop.store(true, std::sync::atomic::Ordering::Relaxed);
    shutdown(&mut procs);
    let host_part = host_thread.and_then(|t| t.join().ok());
    if let Some(control_pub) = &control_pub {
        let _ = send_control(
            control_pub,
            &control_name,
            source::LAUNCHER,
            0,
            0.0,
            control::STOP,
            0,
        );
    }
    if let Some(s) = split.as_mut() {
        // Let STOP cross, and the other hosts' roles end, before the tunnel closes.
        let deadline = Instant::now() + Duration::from_secs(if primary { 3 } else { 0 });
        while s.tunnel.is_some() && Instant::now() < deadline {
            s.refresh();
            if s.status.peers.iter().all(|p| p.done || p.silent_ms > 1000) {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    drop(control_pub);
    drop(control_sub);
    drop(ready);
    drop(clock);
    if let Some(s) = split.as_mut() {
        stop_tunnel(s);
    }
    let leftovers = finish_ipc(run, &domain);
    if !quiet {
        eprintln!(
            "run {run_id}: processes ended after {:.3} s",
            started.elapsed().as_secs_f64()
        );
    }
    if !leftovers.is_empty() {
        tracing::warn!(
            "run {run_id} left shared memory behind: {}",
            leftovers.join(", ")
        );
    }

    if let Some(f) = failure {
        let culprit_log = procs
            .iter()
            .find(|p| f.starts_with(&format!("{} (", p.role)))
            .map(|p| (p.log.clone(), tail(&p.log, 5)));
        let mut message = format!("run {run_id}: {f}");
        if let Some((log, text)) = culprit_log
            && !text.is_empty()
        {
            message.push_str(&format!(
                "\n--- last lines of {} ---\n{text}",
                log.display()
            ));
        }
        message.push_str(&format!(
            "\nthe run folder {} holds every tick recorded up to then; logs in {}",
            out.display(),
            out.join(LOGS).display()
        ));
        bail!(message);
    }
    if !primary {
        return Ok(None);
    }
    if p.realtime {
        let roles: Vec<String> = procs.iter().map(|p| p.role.clone()).collect();
        let host = host_part.unwrap_or_default();
        let report = crate::realtime::LatencyReport::merge(&latency_dir, &roles, host);
        write_latency(&out, &report)?;
        if !quiet {
            eprint!("{}", report.table());
        }
    }
    read_summary(&out.join(SUMMARY)).map(Some)
}

/// Spawns this host's `cohort-tunnel` (supervised like a role, logging to
/// `logs/tunnel.log`, reporting to `tunnel.json`).
fn start_tunnel(
    bin_dir: &Path,
    out: &Path,
    p: &ProcessArgs,
    run_id: &str,
    vehicles: usize,
    placement: &Placement,
) -> anyhow::Result<Proc> {
    let binary = bin_dir.join(TUNNEL_BINARY);
    if !binary.is_file() {
        bail!(
            "{} is not built: the Zenoh tunnel is a separate workspace that default builds \
             skip; build it with `cd tunnel && cargo build --release` (from tunnel/, so that its .cargo/config.toml puts it next to cohort)",
            binary.display()
        );
    }
    let status = out.join("tunnel.json");
    let _ = std::fs::remove_file(&status);
    let mut args: Vec<String> = vec![
        "--run-id".into(),
        run_id.into(),
        "--vehicles".into(),
        vehicles.to_string(),
        "--only".into(),
        placement.spec(),
        "--period-us".into(),
        p.tunnel_period_us.to_string(),
        "--peers".into(),
        p.peers.to_string(),
        "--status".into(),
        status.display().to_string(),
        "--parent-pid".into(),
        std::process::id().to_string(),
    ];
    if p.realtime {
        args.push("--realtime".into());
    }
    if let Some(h) = &p.host {
        args.extend(["--host".into(), h.clone()]);
    }
    for e in &p.tunnel_listen {
        args.extend(["--listen".into(), e.clone()]);
    }
    for e in &p.tunnel_connect {
        args.extend(["--connect".into(), e.clone()]);
    }
    if let Some(z) = &p.zenoh_config {
        args.extend(["--zenoh-config".into(), z.display().to_string()]);
    }
    let log = out.join(LOGS).join("tunnel.log");
    let child = spawn(&binary, &args, &[], &log)?;
    Ok(Proc {
        role: "tunnel".into(),
        index: usize::MAX,
        child,
        log,
        status: None,
        stopped: false,
        lost: false,
    })
}

/// Waits until the tunnel reports "up": every service relayed and every expected peer
/// heard both ways (so nothing published from now on is lost for want of a subscriber).
fn wait_tunnel_up(split: &mut Split, timeout: f64, quiet: bool) -> anyhow::Result<()> {
    let deadline = Instant::now() + Duration::from_secs_f64(timeout.max(0.1));
    loop {
        split.refresh();
        if split.status.up {
            if !quiet {
                let s = &split.status;
                let peers: Vec<String> = s.peers.iter().map(|p| p.host.clone()).collect();
                eprintln!(
                    "tunnel up: {} services relayed, peer host(s) {}, clock offset {} us (round trip {} us)",
                    s.services,
                    peers.join(", "),
                    s.offset_ns.unwrap_or(0) / 1000,
                    s.rtt_ns.unwrap_or(0) / 1000
                );
            }
            return Ok(());
        }
        if let Some(f) = tunnel_failure(split) {
            bail!("{f} before the run started");
        }
        if signals::stop_requested() {
            bail!(
                "interrupted by signal {} while the tunnel came up",
                signals::stop_signal()
            );
        }
        if Instant::now() > deadline {
            let heard: Vec<String> = split
                .status
                .peers
                .iter()
                .map(|p| format!("{} ({} beacons, echoed: {})", p.host, p.beacons, p.echoed))
                .collect();
            bail!(
                "the tunnel is not up after {timeout:.1} s: heard from {} (is the other host's \
                 `cohort run --only ...` started, with matching endpoints?)",
                if heard.is_empty() {
                    "no host".to_string()
                } else {
                    heard.join(", ")
                }
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Whether the tunnel process died or gave up, as a failure message.
fn tunnel_failure(split: &mut Split) -> Option<String> {
    let t = split.tunnel.as_mut()?;
    let status = t.poll()?;
    split.status = TunnelStatus::read(&split.status_path).unwrap_or_default();
    let why = split.status.error.clone().unwrap_or_default();
    let tail = tail(&t.log, 5);
    Some(format!(
        "{}{}{}",
        t.describe(status),
        if why.is_empty() {
            String::new()
        } else {
            format!(": {why}")
        },
        if tail.is_empty() {
            String::new()
        } else {
            format!("\n--- last lines of {} ---\n{tail}", t.log.display())
        }
    ))
}

fn stop_tunnel(split: &mut Split) {
    if let Some(t) = split.tunnel.as_mut() {
        stop_group(vec![t], TERM_GRACE);
    }
}

/// Writes `latency.json` and adds what the OS granted each process (and its deadline
/// misses) to `summary.json` under `realtime`.
fn write_latency(out: &Path, report: &crate::realtime::LatencyReport) -> anyhow::Result<()> {
    let path = out.join(LATENCY);
    std::fs::write(&path, serde_json::to_string_pretty(report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    let summary_path = out.join(SUMMARY);
    // As JSON, every field kept: the typed Summary would drop what it does not know.
    let mut summary = cohort_runfolder::read_summary_json(&summary_path)?;
    let granted: serde_json::Map<String, serde_json::Value> = report
        .processes
        .iter()
        .map(|(role, p)| {
            (
                role.clone(),
                serde_json::json!({
                    "sched_fifo": p.sched.fifo,
                    "priority": p.sched.priority,
                    "sched_error": p.sched.fifo_error,
                    "cpus": p.sched.cpus_requested,
                    "cpus_granted": p.sched.cpus_granted,
                    "deadline_misses": p.deadline_misses,
                }),
            )
        })
        .collect();
    summary.insert(
        "realtime".into(),
        serde_json::json!({
            "granted": granted,
            "missing_reports": report.missing,
            "latency": LATENCY,
        }),
    );
    // Atomically, as the recorder wrote it: a reader never sees half a summary.
    cohort_runfolder::write_atomic(
        &summary_path,
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )
    .with_context(|| format!("writing {}", summary_path.display()))?;
    Ok(())
}

fn spawn(binary: &Path, extra: &[String], common: &[String], log: &Path) -> anyhow::Result<Child> {
    use std::os::unix::process::CommandExt;
    let file = File::create(log).with_context(|| format!("creating {}", log.display()))?;
    let err = file.try_clone()?;
    Command::new(binary)
        .args(extra)
        .args(common)
        .stdin(Stdio::null())
        .stdout(file)
        .stderr(err)
        // Its own process group: a Ctrl-C in the terminal reaches the launcher only,
        // which then stops the children in order.
        .process_group(0)
        .spawn()
        .with_context(|| format!("spawning {}", binary.display()))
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

/// An agent process died and the scenario says the run goes on: frees what it held (its
/// full queues would hold the publishers feeding it) and tells the topology manager, which
/// marks it lost from its next tick and tells the others to stop waiting for it. Whether
/// that worked: if not, the death ends the run as with "abort".
fn vehicle_lost(run: &Run, p: &Proc, quiet: bool) -> bool {
    let status = p.status.map(describe_status).unwrap_or_default();
    let _ = transport::cleanup_dead_nodes(run.domain());
    match crate::control::vehicle_died(run, p.index, Duration::from_secs(5)) {
        Ok(tick) => {
            let text = format!(
                "{} (pid {}) {status}: vehicle {} lost from tick {tick}, the run goes on (on_vehicle_loss = \"continue\")",
                p.role,
                p.pid(),
                p.index
            );
            tracing::warn!("{text}");
            if !quiet {
                eprintln!("run {}: {text}", run.run_id());
            }
            true
        }
        Err(e) => {
            tracing::warn!("could not report the loss of {}: {e}", p.role);
            false
        }
    }
}

/// The first child that ended badly, if any.
fn first_failure(procs: &mut [Proc]) -> Option<String> {
    for p in procs.iter_mut() {
        if let Some(status) = p.poll()
            && !status.success()
            && !p.stopped
            && !p.lost
        {
            return Some(p.describe(status));
        }
    }
    None
}

/// Waits for the run to end. Returns the reason if it failed.
/// `lose(p)`: agent `p` ended badly; whether the run survives it.
fn supervise(
    procs: &mut [Proc],
    progress: &mut dyn FnMut() -> bool,
    lose: &mut dyn FnMut(&Proc) -> bool,
) -> Option<String> {
    loop {
        // The run is over for this host (a secondary saw STOP, or the tunnel failed).
        if progress() {
            return None;
        }
        for p in procs.iter_mut() {
            if !p.lost && !p.stopped && p.poll().is_some_and(|s| !s.success()) && lose(p) {
                p.lost = true;
            }
        }
        if let Some(f) = first_failure(procs) {
            return Some(f);
        }
        if signals::stop_requested() {
            return Some(format!("interrupted by signal {}", signals::stop_signal()));
        }
        let done = |role: &str, procs: &mut [Proc]| {
            procs
                .iter_mut()
                .find(|p| p.role == role)
                .and_then(|p| p.poll())
                .is_some_and(|s| s.success())
        };
        // The recorder has written the summary: the run is over, whatever the others
        // still do (after a divergence they wait for a tick that will not come).
        if done("recorder", procs) {
            return None;
        }
        if procs.iter_mut().all(|p| p.poll().is_some()) {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Stops whatever still runs: the producers first, then the recorder, which records every
/// tick that is complete before it writes the summary.
fn shutdown(procs: &mut [Proc]) {
    let (recorder, producers): (Vec<&mut Proc>, Vec<&mut Proc>) =
        procs.iter_mut().partition(|p| p.role == "recorder");
    stop_group(producers, TERM_GRACE);
    stop_group(recorder, RECORDER_GRACE);
}

fn stop_group(mut group: Vec<&mut Proc>, grace: Duration) {
    for p in group.iter_mut() {
        p.terminate();
    }
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline && group.iter_mut().any(|p| p.poll().is_none()) {
        std::thread::sleep(Duration::from_millis(5));
    }
    for p in group.iter_mut() {
        if p.poll().is_none() {
            tracing::warn!(
                "{} (pid {}) did not stop in {grace:?}: killing it",
                p.role,
                p.pid()
            );
            p.kill();
        }
    }
}

/// Drops the launcher's node, removes what killed children left, and returns the
/// run's shared-memory files that remain (should be none).
fn finish_ipc(run: Run, domain: &str) -> Vec<String> {
    drop(run);
    let _ = transport::cleanup_dead_nodes(domain);
    transport::remove_domain_counter(domain).unwrap_or_else(|_| transport::shm_files(domain))
}

/// Reads `summary.json` back into a [`Summary`] (a `null` error is NaN again).
pub fn read_summary(path: &Path) -> anyhow::Result<Summary> {
    Ok(cohort_runfolder::read_summary(path)?)
}
