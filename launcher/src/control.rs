//! Runtime control of a live run: `cohort link`, `cohort vehicle`, `cohort status`, the
//! launcher's vehicle-death notices, and `cohort view --allow-control`'s services (the
//! latter through [`steer_link`] and [`steer_vehicle`], as the CLI). All of them are
//! requests to the run's topology manager, published on `cohort/<run-id>/control/requests`
//! from any host of the run (the tunnels relay them to the manager's host) and answered on
//! `control/answers` (see ipc-schema/README.md); a request carries its client's random id
//! and a sequence number, and the client takes the answer that repeats both. The manager
//! applies a change at the first tick it has not published yet and answers with that tick.

use std::sync::LazyLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use cohort_ipc_schema::{
    ControlRequest, ControlResponse, Header, Service, control_op, control_status, source,
    topology_flags,
};

use cohort_ipc::IpcError;
use cohort_ipc::transport::{self, Relay, Run, receive, send};
use cohort_os::clock::monotonic_ns;

/// How long a client waits for the manager's answer by default.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(5);

/// Why a control request failed.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    #[error(
        "no live run with id {0:?} on this host: the run ended, the id is wrong, or (several \
         hosts on one machine) it runs under another --host tag; `cohort run` prints the id \
         of each run"
    )]
    NoSuchRun(String),
    #[error("run {run_id}: {message}")]
    Refused { run_id: String, message: String },
    #[error(
        "run {run_id}: no answer from the topology manager within {timeout:?} (from another \
         host than the manager's: is the tunnel up?)"
    )]
    NoAnswer { run_id: String, timeout: Duration },
    #[error("run {run_id}: the topology manager went away before answering")]
    Gone { run_id: String },
    #[error(
        "run {run_id}: its topology manager serves {clients} clients at once and all were \
         taken for {timeout:?}: try again, or pass a longer --timeout"
    )]
    Busy {
        run_id: String,
        clients: usize,
        timeout: Duration,
    },
    #[error("{0} is out of range")]
    OutOfRange(String),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("run {run_id}: {what}: {detail}")]
    Iceoryx {
        run_id: String,
        what: &'static str,
        detail: String,
    },
}

/// `cohort link` actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LinkAction {
    /// Hold the link down from the next tick on.
    Disable,
    /// Undo an earlier `disable` (it cannot add a link the graph in force lacks).
    Enable,
}

/// `cohort vehicle` actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum VehicleAction {
    /// Disable the vehicle for the rest of the run (`faults.on_disable` applies).
    Disable,
}

/// `cohort link <RUN_ID> <enable|disable> <RECEIVER> <SENDER>`.
#[derive(clap::Args, Debug, Clone)]
pub struct LinkArgs {
    /// The run id `cohort run` printed (or gave with --run-id).
    pub run_id: String,
    pub action: LinkAction,
    /// The vehicle that hears the link, 1..=m.
    pub receiver: u32,
    /// The vehicle it hears, 0..=m (0 = the virtual leader).
    pub sender: u32,
    /// Seconds to wait for the topology manager's answer.
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_TIMEOUT.as_secs_f64())]
    pub timeout: f64,
    /// The host tag of the part of the run on this machine (`cohort run --host`; only for
    /// several hosts on one machine) [default: untagged].
    #[arg(long, value_name = "TAG")]
    pub host: Option<String>,
}

/// `cohort vehicle <RUN_ID> disable <J>`.
#[derive(clap::Args, Debug, Clone)]
pub struct VehicleArgs {
    /// The run id `cohort run` printed (or gave with --run-id).
    pub run_id: String,
    pub action: VehicleAction,
    /// The follower, 1..=m.
    pub vehicle: u32,
    /// Seconds to wait for the topology manager's answer.
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_TIMEOUT.as_secs_f64())]
    pub timeout: f64,
    /// The host tag of the part of the run on this machine (`cohort run --host`; only for
    /// several hosts on one machine) [default: untagged].
    #[arg(long, value_name = "TAG")]
    pub host: Option<String>,
}

/// `cohort status <RUN_ID>`.
#[derive(clap::Args, Debug, Clone)]
pub struct StatusArgs {
    /// The run id `cohort run` printed (or gave with --run-id).
    pub run_id: String,
    /// Seconds to wait for the topology manager's answer.
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_TIMEOUT.as_secs_f64())]
    pub timeout: f64,
    /// The host tag of the part of the run on this machine (`cohort run --host`; only for
    /// several hosts on one machine) [default: untagged].
    #[arg(long, value_name = "TAG")]
    pub host: Option<String>,
}

fn timeout_of(seconds: f64) -> Result<Duration, ControlError> {
    Duration::try_from_secs_f64(seconds)
        .map_err(|_| ControlError::OutOfRange(format!("--timeout {seconds}")))
}

fn request(op: u32, receiver: u32, sender: u32, vehicle: u32) -> ControlRequest {
    ControlRequest {
        header: Header::new(source::TOOL, 0, 0.0, monotonic_ns()),
        op,
        receiver,
        sender,
        vehicle,
        // Stamped by `ask_with`.
        client: 0,
        sequence: 0,
    }
}

/// This process's client id: drawn at random once. Every client of a run, on every host,
/// reads every answer, and keeps the one that names it.
fn client_id() -> u64 {
    static ID: LazyLock<u64> = LazyLock::new(|| {
        use std::hash::{BuildHasher, Hasher};
        // std's randomly keyed hasher, over what differs between two processes anyway.
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u32(std::process::id());
        h.write_u64(monotonic_ns());
        h.finish()
    });
    *ID
}

/// How long a client waits for an answer before it sends its request again.
const RESEND: Duration = Duration::from_millis(200);

/// The requests this process has sent.
static SEQUENCE: AtomicU64 = AtomicU64::new(0);

/// Sends `req` to run `run_id`'s topology manager from a node of its own and waits for the
/// answer. Refusals (status not OK) are errors.
pub fn ask(
    run_id: &str,
    req: ControlRequest,
    timeout: Duration,
) -> Result<ControlResponse, ControlError> {
    cohort_ipc_schema::check_run_id(run_id).map_err(IpcError::from)?;
    // Checked before joining: a node in the domain of a run that does not exist would
    // leave iceoryx2's node counter behind in /dev/shm.
    if !transport::control_exists(run_id)? {
        return Err(ControlError::NoSuchRun(run_id.to_string()));
    }
    // A run's manager serves a few clients at once (`CONTROL_CLIENTS`): when they are all
    // taken, try again until the timeout rather than fail with iceoryx2's error.
    let deadline = Instant::now() + timeout;
    loop {
        // Vehicle count 0: a client only opens services, with the limits they were created
        // with.
        let attempt = Run::join(run_id, "control-client", 0)
            .map_err(ControlError::from)
            .and_then(|run| {
                ask_with(
                    &run,
                    req,
                    deadline.saturating_duration_since(Instant::now()),
                )
            });
        match attempt {
            Err(e) if e.is_busy() && Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) if e.is_busy() => {
                return Err(ControlError::Busy {
                    run_id: run_id.to_string(),
                    clients: cohort_ipc::contract::CONTROL_CLIENTS,
                    timeout,
                });
            }
            other => return other,
        }
    }
}

impl ControlError {
    /// Whether the manager's service had no room for another client just now.
    fn is_busy(&self) -> bool {
        let text = match self {
            ControlError::Iceoryx { detail, .. } => detail.as_str(),
            ControlError::Ipc(IpcError::Iceoryx { detail, .. }) => detail.as_str(),
            ControlError::Ipc(IpcError::PublisherTaken { .. }) => return true,
            _ => return false,
        };
        text.contains("ExceedsMax")
    }
}

/// [`ask`] through an existing attachment to the run (the launcher's).
pub fn ask_with(
    run: &Run,
    req: ControlRequest,
    timeout: Duration,
) -> Result<ControlResponse, ControlError> {
    let run_id = run.run_id().to_string();
    let answers_name = Service::Answers.name(&run_id);
    let requests_name = Service::Requests.name(&run_id);
    // The service, to see whether anyone still takes requests.
    let requests_service = run.pubsub::<ControlRequest>(Service::Requests, Relay::No)?;
    // Subscribed before asking: an answer to nobody is dropped.
    let answers =
        run.subscriber::<ControlResponse>(Service::Answers, Service::Answers.max_buffer())?;
    let publisher = run.publisher::<ControlRequest>(Service::Requests)?;
    let req = ControlRequest {
        client: client_id(),
        sequence: SEQUENCE.fetch_add(1, Ordering::Relaxed) + 1,
        ..req
    };
    // Across hosts: the request leaves now rather than at the tunnel's next period.
    let tunnel = run.tunnel_wake().ok().flatten();
    let ask = || -> Result<(), ControlError> {
        send(&publisher, req, &requests_name)?;
        if let Some(tunnel) = &tunnel {
            tunnel.notify();
        }
        Ok(())
    };
    ask()?;
    let mut asked = Instant::now();
    let mine = |r: &ControlResponse| (r.client, r.sequence) == (req.client, req.sequence);
    let answer = || -> Result<Option<ControlResponse>, ControlError> {
        while let Some(r) = receive(&answers, &answers_name)? {
            if mine(&r) {
                return Ok(Some(r));
            }
        }
        Ok(None)
    };
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(r) = answer()? {
            return check(&run_id, &req, r);
        }
        if !takes_requests(&requests_service) {
            // The manager answers and then ends: between the look above and this check it
            // may have done both, so look once more before concluding.
            if let Some(r) = answer()? {
                return check(&run_id, &req, r);
            }
            return Err(ControlError::Gone { run_id });
        }
        if Instant::now() > deadline {
            return Err(ControlError::NoAnswer { run_id, timeout });
        }
        // A request can be lost (sent before the manager subscribed, or dropped by a
        // starved tunnel): ask again; the manager answers a repeat without applying it
        // twice.
        if asked.elapsed() >= RESEND {
            ask()?;
            asked = Instant::now();
        }
        // The manager answers between its ticks (at most a few ms away; a tunnel hop more
        // from another host).
        std::thread::sleep(Duration::from_micros(500));
    }
}

/// Whether anyone reads `control/requests` here: the manager, or on another host the
/// tunnel that relays them to it.
fn takes_requests(service: &transport::PubSubFactory<ControlRequest>) -> bool {
    use iceoryx2::prelude::PortFactory as _;
    service.dynamic_config().number_of_subscribers() > 0
}

fn check(
    run_id: &str,
    req: &ControlRequest,
    r: ControlResponse,
) -> Result<ControlResponse, ControlError> {
    let m = r.vehicles;
    let message = match r.status {
        control_status::OK => return Ok(r),
        control_status::NO_SUCH_LINK => format!(
            "link {}<-{} is in none of the scenario's graphs (receiver 1..={m}, sender \
             0..={m}, not itself; `cohort status` lists the links)",
            req.receiver, req.sender
        ),
        control_status::NO_SUCH_VEHICLE => {
            format!(
                "vehicle {} does not exist; followers are 1..={m}",
                req.vehicle
            )
        }
        control_status::RUN_OVER => format!(
            "too late: the topology manager has already published the last tick ({})",
            r.ticks
        ),
        other => format!("the topology manager refused the request (status {other})"),
    };
    Err(ControlError::Refused {
        run_id: run_id.to_string(),
        message,
    })
}

/// A change of a live run accepted by its topology manager: the manager's answer and the
/// line `cohort link` / `cohort vehicle` prints (and `cohort view --allow-control` answers).
#[derive(Debug, Clone)]
pub struct Steered {
    pub response: ControlResponse,
    /// E.g. `run demo: link 3<-1 disabled from tick 812 (t = 0.812 s)`.
    pub answer: String,
}

/// Disables or enables link `receiver<-sender` of run `run_id` (in the domain set with
/// `cohort_ipc::domain::set_host`), waiting up to `timeout` for the manager's answer.
pub fn steer_link(
    run_id: &str,
    action: LinkAction,
    receiver: u32,
    sender: u32,
    timeout: Duration,
) -> Result<Steered, ControlError> {
    let (op, verb) = match action {
        LinkAction::Disable => (control_op::DISABLE_LINK, "disabled"),
        LinkAction::Enable => (control_op::ENABLE_LINK, "enabled"),
    };
    let r = ask(run_id, request(op, receiver, sender, 0), timeout)?;
    Ok(steered(
        r,
        format!("run {run_id}: link {receiver}<-{sender} {verb}"),
    ))
}

/// Disables vehicle `vehicle` of run `run_id`; as [`steer_link`].
pub fn steer_vehicle(
    run_id: &str,
    action: VehicleAction,
    vehicle: u32,
    timeout: Duration,
) -> Result<Steered, ControlError> {
    let (req, verb) = match action {
        VehicleAction::Disable => (
            request(control_op::DISABLE_VEHICLE, 0, 0, vehicle),
            "disabled",
        ),
    };
    let r = ask(run_id, req, timeout)?;
    Ok(steered(
        r,
        format!("run {run_id}: vehicle {vehicle} {verb}"),
    ))
}

/// `what` completed with the tick (and time) the change takes effect at.
fn steered(response: ControlResponse, what: String) -> Steered {
    let answer = format!(
        "{what} from tick {} (t = {} s)",
        response.effective_tick,
        effective_time(&response)
    );
    Steered { response, answer }
}

/// `cohort link`: disables or enables a link of a live run; prints the tick it takes
/// effect at.
pub fn link(args: &LinkArgs) -> Result<ControlResponse, ControlError> {
    cohort_ipc::domain::set_host(args.host.as_deref())?;
    let s = steer_link(
        &args.run_id,
        args.action,
        args.receiver,
        args.sender,
        timeout_of(args.timeout)?,
    )?;
    println!("{}", s.answer);
    Ok(s.response)
}

/// `cohort vehicle`: disables a vehicle of a live run; prints the tick it takes effect at.
pub fn vehicle(args: &VehicleArgs) -> Result<ControlResponse, ControlError> {
    cohort_ipc::domain::set_host(args.host.as_deref())?;
    let s = steer_vehicle(
        &args.run_id,
        args.action,
        args.vehicle,
        timeout_of(args.timeout)?,
    )?;
    println!("{}", s.answer);
    Ok(s.response)
}

/// The simulated time of the response's effective tick.
fn effective_time(r: &ControlResponse) -> f64 {
    // header.tick is the manager's last published tick, header.sim_time its time.
    if r.header.tick == 0 {
        return 0.0;
    }
    let dt = r.header.sim_time / r.header.tick as f64;
    r.effective_tick as f64 * dt
}

/// `cohort status`: the tick, the graph in force, its spanning tree and the vehicles alive
/// of a live run, as an aligned table.
pub fn status(args: &StatusArgs) -> Result<ControlResponse, ControlError> {
    cohort_ipc::domain::set_host(args.host.as_deref())?;
    let req = request(control_op::STATUS, 0, 0, 0);
    let r = ask(&args.run_id, req, timeout_of(args.timeout)?)?;
    print!("{}", status_table(&args.run_id, &r));
    Ok(r)
}

fn ids(mask: u64, m: u32) -> Vec<String> {
    (1..=m)
        .filter(|j| mask >> (j - 1) & 1 == 1)
        .map(|j| j.to_string())
        .collect()
}

/// The table `cohort status` prints.
pub fn status_table(run_id: &str, r: &ControlResponse) -> String {
    let m = r.vehicles;
    let alive = ids(r.alive, m);
    let mut links = Vec::new();
    for j in 1..=m.min(64) {
        if r.leader_links >> (j - 1) & 1 == 1 {
            links.push(format!("{j}<-0"));
        }
        let row = r.links[(j - 1) as usize];
        for i in 1..=m.min(64) {
            if row >> (i - 1) & 1 == 1 {
                links.push(format!("{j}<-{i}"));
            }
        }
    }
    let spanning = r.flags & topology_flags::SPANNING_TREE != 0;
    let name = r.graph_name().unwrap_or("?");
    let rows = [
        ("run", run_id.to_string()),
        (
            "tick",
            format!(
                "{} of {} (t = {:.3} s; the plant's clock)",
                r.plant_tick,
                r.ticks,
                r.plant_tick as f64 * r.header.sim_time / (r.header.tick.max(1)) as f64
            ),
        ),
        ("topology published to", format!("tick {}", r.header.tick)),
        (
            "graph",
            format!("{name} (index {}, epoch {})", r.graph, r.epoch),
        ),
        (
            "spanning tree",
            if spanning {
                "yes (rooted at the leader)"
            } else {
                "NO"
            }
            .to_string(),
        ),
        (
            "vehicles alive",
            format!("{} of {m}: {}", alive.len(), alive.join(",")),
        ),
        ("links in force", links.join(" ")),
    ];
    let width = rows.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
    rows.iter()
        .map(|(k, v)| format!("{k:width$}  {v}\n"))
        .collect()
}

/// The launcher's notice that vehicle `j`'s process died: the manager marks it lost from
/// the returned tick on and tells the other processes to stop waiting for it.
pub fn vehicle_died(run: &Run, j: usize, timeout: Duration) -> Result<u64, ControlError> {
    let vehicle = u32::try_from(j).map_err(|_| ControlError::OutOfRange(format!("vehicle {j}")))?;
    let req = request(control_op::VEHICLE_DIED, 0, 0, vehicle);
    Ok(ask_with(run, req, timeout)?.effective_tick)
}
