//! `cohort-tunnel`: iceoryx2's Zenoh tunnel for one cohort run on one host.
//!
//! It joins the run's iceoryx2 domain on this host, pre-creates every service that crosses
//! hosts (`cohort_ipc::tunnel::precreate`), relays them over Zenoh with iceoryx2's link
//! (`iceoryx2-link`: a `Link` over a `Tunnel` over a `ZenohCarrier`), and runs the beacon
//! protocol with the other hosts' tunnels:
//! it reports "up" in its status file once every expected peer has echoed a beacon, and a
//! secondary host's tunnel estimates the offset of its clock from the primary's. Started by
//! `cohort run --only ...` (or by hand through `cohort tunnel`); SIGINT/SIGTERM end it
//! cleanly, and so does its launcher's death.
//!
//! The loop: `propagate()` as soon as something is to be relayed, and at the latest every
//! `--period-us`. Two wake-ups say so: the Zenoh carrier signals what came from another
//! host (the link's wake-up, iceoryx2 0.10's reactive link), and this host's cohort
//! publishers of crossing services notify the tunnel's own wake event (`wake/tunnel`,
//! made before any role starts, with its sleep flag: a publisher notifies only while the
//! tunnel sleeps, once per sleep). A foreign publisher that does not notify is relayed
//! within the period. The tunnel's own beacons go out at once. What came from another
//! host is published here by the relay, which is no cohort publisher: after relaying it the
//! tunnel wakes this host's roles that sleep (their wake flags, as any producer does), so
//! a lockstep process may sleep on a sample from another host too (in realtime the waits
//! have deadlines and recheck within a slice). `discover()` (the
//! local services and the other hosts' offers) every `--discover-ms` until the tunnel is
//! up, never after; a beacon every 100 ms. Discovery stops because it blocks the relay while it lists every service
//! of the domain (up to 55 ms in a debug build): with a discovery every 250 ms the agents'
//! sensor samples arrived up to 110 ms old and Zenoh's per-channel inbox (64 frames)
//! overflowed, and the formation left its band. Nothing needs it once up: the crossing
//! services are pre-created before any role, so their bridges exist from the first
//! discovery, and each bridge's Zenoh channel reaches the peers without it. The link runs on a
//! node of its own (it exports only services that other nodes hold, here the tunnel's
//! run node) and is filtered to the pre-created services plus the beacon, so the set of
//! relayed services is exactly those; the beacon's relay is declared last (its ports are
//! created after the first discovery has bridged the others).
//!
//! Since iceoryx2 0.10 two hosts exchange a service's samples only if they describe it with
//! the same types: hosts of different cohort builds (schema versions) do not hear each
//! other. The link logs "has other types on a peer" for such a service, and the beacons of
//! another schema version are reported in the status (`foreign`) for the launcher to name.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use clap::Parser;
use cohort_ipc::process::{exit_code, init_supervised};
use cohort_ipc::transport::{Run, Wake, receive, send};
use cohort_ipc::tunnel::{Beacons, Placement, TunnelStatus, beacon_ports, precreate};
use cohort_ipc::wait::{Wakeup, sleep_on};
use cohort_ipc::wake_flags::SleepFlag;
use cohort_ipc_schema::{Role, names, process_index};
use cohort_os::clock::host_ns;
use cohort_os::sched::{Sched, priority};
use cohort_os::signals;
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::prelude::{NodeName, SignalHandlingMode};
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;

type Svc = iceoryx2::service::ipc::Service;

#[derive(Parser, Debug)]
#[command(
    name = "cohort-tunnel",
    version,
    about = "Relays one cohort run's services between hosts over Zenoh (iceoryx2's tunnel)",
    long_about = "Relays one cohort run's services between this host's iceoryx2 domain and \
        the other hosts' over Zenoh, with iceoryx2's link (iceoryx2-link, its tunnel and the \
        Zenoh carrier, 0.10.0). One instance per host and run, started before the host's roles. \
        Normally started by `cohort run --only ...`; see docs/multi-host.md."
)]
struct Args {
    /// The run to relay: every host of the run uses the same id.
    #[arg(long, value_name = "ID")]
    run_id: String,
    /// This host's tag: its domain is cohort_<ID>.<TAG>_ (needed only when several hosts
    /// share one machine) [default: untagged, cohort_<ID>_].
    #[arg(long, value_name = "TAG")]
    host: Option<String>,
    /// Followers in the run (the scenario's vehicle count; every host must agree).
    #[arg(long, value_name = "N")]
    vehicles: usize,
    /// The roles this host runs, as `cohort run --only` takes them (announced in the
    /// beacons; the host running the plant is the primary).
    #[arg(long, value_name = "ROLES")]
    only: String,
    /// The run is in realtime mode (services overwrite their oldest sample); lockstep
    /// otherwise.
    #[arg(long)]
    realtime: bool,
    /// A Zenoh configuration file (JSON5); the flags below are applied on top of it
    /// [default: Zenoh's defaults].
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Zenoh endpoints to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Zenoh endpoints to connect to, e.g. tcp/10.0.0.2:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Zenoh mode: peer, client or router [default: the config's, else peer].
    #[arg(long, value_name = "MODE")]
    zenoh_mode: Option<String>,
    /// Keep Zenoh's multicast scouting on (off by default, unless a config file is given:
    /// endpoints are explicit, and two runs on one network must not meet).
    #[arg(long)]
    multicast: bool,
    /// Zenoh namespace prefixing every key [default: cohort/<ID>].
    #[arg(long, value_name = "NS")]
    namespace: Option<String>,
    /// Longest sleep of the relay loop, in microseconds: what a sample of a foreign
    /// publisher (one that does not notify `wake/tunnel`) waits, at worst, to leave this
    /// host; cohort's publishers and the link (a sample from another host) wake the loop.
    /// 0 = poll with yield.
    #[arg(long, value_name = "US", default_value_t = 500)]
    period_us: u64,
    /// Period of the discovery (this host's services and the other hosts' offers), in
    /// milliseconds, until the tunnel is up (it stops then: see the module doc).
    #[arg(long, value_name = "MS", default_value_t = 250)]
    discover_ms: u64,
    /// Other hosts' tunnels to hear from before this one reports "up".
    #[arg(long, value_name = "N", default_value_t = 1)]
    peers: usize,
    /// Period of the beacons, in milliseconds (`cohort bench latency --tunnel` sends them
    /// fast, to measure the round trip).
    #[arg(long, value_name = "MS", default_value_t = 100)]
    beacon_ms: u64,
    /// Write the tunnel's status (JSON) here every beacon period (at most every 100 ms).
    #[arg(long, value_name = "FILE")]
    status: Option<PathBuf>,
    /// Process id of the launcher: exit when it dies (set by the launcher).
    #[arg(long, value_name = "PID")]
    parent_pid: Option<u32>,
}

/// `SCHED_FIFO` priority of the tunnel in realtime runs.
const TUNNEL_PRIORITY: i32 = priority::TUNNEL;
/// Period of the status reports.
const REPORT_EVERY: Duration = Duration::from_millis(100);
/// How long the last beacons (marked done) are sent at the end.
const FAREWELL: Duration = Duration::from_millis(300);

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let who = format!("cohort-tunnel {}", args.host.as_deref().unwrap_or("-"));
    exit_code(&who, run(&args))
}

/// The Zenoh configuration: the file (if any) with the command line on top.
fn zenoh_config(args: &Args) -> anyhow::Result<zenoh::Config> {
    let mut z = match &args.zenoh_config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| anyhow!("{}: {e}", path.display()))
            .context("reading the Zenoh config")?,
        None => zenoh::Config::default(),
    };
    let mut set = |key: &str, value: String| -> anyhow::Result<()> {
        z.insert_json5(key, &value)
            .map_err(|e| anyhow!("Zenoh config {key} = {value}: {e}"))
    };
    if let Some(mode) = &args.zenoh_mode {
        if !["peer", "client", "router"].contains(&mode.as_str()) {
            bail!("--zenoh-mode {mode:?}: expected peer, client or router");
        }
        set("mode", format!("{mode:?}"))?;
    }
    if !args.listen.is_empty() {
        set("listen/endpoints", serde_json::to_string(&args.listen)?)?;
    }
    if !args.connect.is_empty() {
        set("connect/endpoints", serde_json::to_string(&args.connect)?)?;
    }
    if args.zenoh_config.is_none() && !args.multicast {
        set("scouting/multicast/enabled", "false".into())?;
    }
    let namespace = args
        .namespace
        .clone()
        .unwrap_or_else(|| names::root(&args.run_id));
    set("namespace", format!("{namespace:?}"))?;
    // The backend publishes reliably but with Zenoh's default congestion control, which
    // drops a sample when the send queue stays full for a millisecond: block instead.
    set(
        "qos/publication",
        r#"[{ key_exprs: ["**"], config: { congestion_control: "block", express: true } }]"#.into(),
    )?;
    Ok(z)
}

fn run(args: &Args) -> anyhow::Result<()> {
    init_supervised(args.parent_pid, args.host.as_deref())?;
    let placement = Placement::parse(&args.only, args.vehicles)?;
    if args.realtime {
        // Below every realtime role (plant 60, agents 50, leader and topology manager 40),
        // above the normal scheduler: the relay polls (a fifth of a core or more), and
        // above the roles it starved the leader for 74 ms once; at the normal priority it
        // starved itself behind them (samples 190 ms old). Set before Zenoh starts its
        // runtime, so its threads inherit it.
        let sched = Sched::apply(Some(TUNNEL_PRIORITY), None);
        if !sched.fifo {
            tracing::warn!(
                "SCHED_FIFO {TUNNEL_PRIORITY} refused ({}): the relay may starve behind \
                 the realtime roles",
                sched.fifo_error.unwrap_or_default()
            );
        }
    }
    let z = zenoh_config(args)?;
    let status_path = args.status.clone();
    let report = |status: &TunnelStatus| {
        if let Some(path) = &status_path
            && let Err(e) = status.write(path)
        {
            tracing::warn!("writing {}: {e}", path.display());
        }
    };
    let result = relay(args, &placement, z, &report);
    if let Err(e) = &result {
        report(&TunnelStatus {
            error: Some(format!("{e:#}")),
            ..TunnelStatus::default()
        });
    }
    result
}

fn relay(
    args: &Args,
    placement: &Placement,
    z: zenoh::Config,
    report: &dyn Fn(&TunnelStatus),
) -> anyhow::Result<()> {
    let run = Run::join_on(
        &args.run_id,
        args.host.as_deref(),
        "tunnel",
        args.vehicles,
        args.realtime,
    )?;
    let services = precreate(&run).context("pre-creating the run's crossing services")?;
    // Before any role of this host starts: its publishers find the event and wake us.
    let own_wake = run
        .listener(&names::tunnel_wake(&args.run_id))
        .context("creating the tunnel's wake event")?;
    let asleep = SleepFlag::new(run.flags().clone(), process_index::TUNNEL);
    // Lockstep: this host's roles, woken after a relay of what came from elsewhere (each
    // notifies only if its role sleeps). Not in realtime: the relay cannot tell whom an
    // arrival is for, so it would wake every sleeper for each of the 1 kHz arrivals (on 2
    // cores the agents behind the tunnel then stalled); a realtime wait has a deadline
    // and rechecks within `cohort_ipc::wait::UNTIL_SLICE`.
    let sleepers: Vec<Wake> = if args.realtime {
        Vec::new()
    } else {
        placement
            .indices()
            .filter_map(Role::from_index)
            .map(|role| run.wake_of(&role.wake()))
            .collect::<Result<_, _>>()
            .context("opening this host's wake events")?
    };
    let mut arrived = false;
    let mut woke = Woke::default();
    let beacon_name = names::tunnel_beacon(&args.run_id);
    // The link's own node: it exports only what other nodes hold (the run node's
    // pre-created services), and the filter keeps host-local services out.
    let link_node = link_node(&run, &args.run_id)?;
    let admitted: Vec<String> = services
        .names
        .iter()
        .cloned()
        .chain([beacon_name.clone()])
        .collect();
    let carrier = ZenohCarrier::create(z)
        .map_err(|e| anyhow!("starting the Zenoh tunnel: {e} (is the listen endpoint taken?)"))?;
    let tunnel = Tunnel::new(carrier, run.node().config());
    let mut link = Link::new(link_node, tunnel)
        .with_filter(move |name| admitted.iter().any(|a| a.as_str() == name.as_str()));
    // Signalled by the Zenoh carrier whenever a sample or notification arrives from
    // another host (or an offer changes).
    let wake = link
        .listener()
        .map_err(|e| anyhow!("creating the link's wake-up: {e}"))?;
    link.discover()
        .map_err(|e| anyhow!("relaying the run's services: {e}"))?;
    let beacon = beacon_ports(&run)?;
    link.discover()
        .map_err(|e| anyhow!("relaying the beacon: {e}"))?;
    let expected: Vec<ServiceHash> = services
        .hashes
        .iter()
        .copied()
        .chain([beacon.hash])
        .collect();
    let relayed = expected
        .iter()
        .filter(|h| link.bridges().contains(h))
        .count();
    if relayed < expected.len() {
        bail!(
            "the tunnel relays {relayed} of the run's {} crossing services (was a role of \
             this host started before its tunnel?)",
            expected.len()
        );
    }
    let instance = instance_id();
    let mut beacons = Beacons::new(instance, args.host.as_deref(), placement);
    tracing::info!(
        relayed,
        instance,
        host = args.host.as_deref().unwrap_or("-"),
        "tunnel of run {} relaying",
        args.run_id
    );

    let period = Duration::from_micros(args.period_us);
    let discover_every = Duration::from_millis(args.discover_ms.max(10));
    let mut next_discover = Instant::now();
    let mut next_beacon = Instant::now();
    let beacon_every = Duration::from_millis(args.beacon_ms.max(1));
    let mut next_report = Instant::now();
    let mut was_up = false;
    let mut farewell: Option<Instant> = None;
    // The longest propagate and remote discovery, for the log: the relay's own stalls.
    let (mut longest_propagate, mut longest_discover) = (Duration::ZERO, Duration::ZERO);
    loop {
        // Raised before the propagate: what is published while it runs wakes the sleep
        // below (a spurious wake-up at worst), so nothing waits out a period.
        if !period.is_zero() {
            asleep.announce();
        }
        let t = Instant::now();
        link.propagate()
            .map_err(|e| anyhow!("relaying samples: {e}"))?;
        longest_propagate = longest_propagate.max(t.elapsed());
        if std::mem::take(&mut arrived) {
            woke.sleepers += sleepers.iter().filter(|w| w.notify_sleeper()).count() as u64;
        }
        while let Some(b) = receive(&beacon.subscriber, &beacon_name)? {
            beacons.receive(&b, host_ns());
        }
        let now = Instant::now();
        // Until up only (module doc): a discovery blocks the relay for milliseconds.
        if !was_up && now >= next_discover {
            link.discover().map_err(|e| anyhow!("discovery: {e}"))?;
            longest_discover = longest_discover.max(now.elapsed());
            next_discover = now + discover_every;
        }
        let mut sent = false;
        if now >= next_beacon {
            send(&beacon.publisher, beacons.next(host_ns()), &beacon_name)?;
            next_beacon = now + beacon_every;
            sent = true;
        }
        if now >= next_report {
            let status = beacons.status(host_ns(), relayed, args.peers);
            if status.up && !was_up {
                tracing::info!(
                    offset_ns = status.offset_ns,
                    rtt_ns = status.rtt_ns,
                    "tunnel up: {} peer(s)",
                    status.peers.len()
                );
                was_up = true;
            }
            report(&status);
            next_report = now + REPORT_EVERY;
        }
        match farewell {
            None if signals::stop_requested() => {
                beacons.set_done();
                next_beacon = now;
                next_report = now;
                farewell = Some(now + FAREWELL);
            }
            Some(end) if now >= end => break,
            _ => {}
        }
        if period.is_zero() {
            // Polling: the link's wake-up still says whether something arrived.
            arrived = wake.drain();
            std::thread::yield_now();
        } else if !sent {
            // Until another host's sample arrives, one of this host's is published, or the
            // period ends, whichever is first.
            let notified = sleep_on(&[&wake, &own_wake], period);
            asleep.withdraw();
            arrived = notified & 1 != 0;
            woke.by_arrivals += u64::from(arrived);
            woke.by_publishers += u64::from(notified & 2 != 0);
        }
    }
    tracing::info!(
        longest_propagate_us = longest_propagate.as_micros() as u64,
        longest_discover_us = longest_discover.as_micros() as u64,
        woken_by_arrivals = woke.by_arrivals,
        woken_by_publishers = woke.by_publishers,
        sleepers_woken = woke.sleepers,
        "tunnel of run {} closing",
        args.run_id
    );
    drop(link);
    drop(beacon);
    drop(services);
    drop(run);
    Ok(())
}

/// How often the relay loop was woken, and woke others, for its closing log line.
#[derive(Debug, Default)]
struct Woke {
    /// By the link: something came from another host.
    by_arrivals: u64,
    /// By this host's publishers of crossing services (`wake/tunnel`).
    by_publishers: u64,
    /// Notifications to this host's sleeping roles after relaying arrivals.
    sleepers: u64,
}

/// The node the link runs on, in the run's domain on this host.
fn link_node(run: &Run, run_id: &str) -> anyhow::Result<Node<Svc>> {
    let name = NodeName::new("tunnel-link").map_err(|e| anyhow!("node name: {e:?}"))?;
    NodeBuilder::new()
        .name(&name)
        .config(run.node().config())
        // cohort_os::signals handles SIGINT/SIGTERM (see the loop's farewell).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| anyhow!("creating the link's node in run {run_id}'s domain: {e:?}"))
}

/// A random-enough id of this tunnel process (time and pid).
fn instance_id() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    (nanos ^ (u64::from(std::process::id()) << 40)) | 1
}
