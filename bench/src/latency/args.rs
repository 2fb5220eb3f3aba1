//! The options of `cohort bench latency` and the settings they resolve to (after
//! `--quick`, with the peer binary found and the run id of this invocation chosen).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};

use super::{DEFAULT_SAMPLES, DEFAULT_SAMPLES_LARGE, DEFAULT_WARMUP, PEER_BIN, QUICK};
use crate::wire::{Payload, PollMode, Transport};

/// `cohort bench latency`: one-hop latency of cohort's messages between two processes.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "One-hop latency of cohort's messages between two processes: iceoryx2 (polled \
             and event wake-up) against a Unix domain socket and UDP",
    long_about = "Ping-pong between this process and a peer process (cohort-bench-peer): \
        this side sends a message, the peer sends the same bytes back, this side times the \
        round trip. One-way latency = RTT/2. For the sensor sample (408 B), the topology \
        message (576 B) and a 64 KiB payload, over iceoryx2 with polling and with event \
        wake-up (through cohort's own ports and wait strategies), a Unix domain socket and \
        UDP on 127.0.0.1. Prints a table (percentiles from an HDR histogram), and with \
        --json writes every figure, the machine facts and a CDF plot."
)]
pub struct LatencyArgs {
    /// Round trips measured per transport for the sensor sample and the topology message.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_SAMPLES)]
    pub samples: u64,
    /// Round trips measured per transport for the 64 KiB payload.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_SAMPLES_LARGE)]
    pub samples_large: u64,
    /// Round trips run and discarded before measuring, per transport and payload.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_WARMUP)]
    pub warmup: u64,
    /// A smoke run: 200 round trips (50 for 64 KiB) after 20 of warm-up; overrides
    /// --samples, --samples-large and --warmup.
    #[arg(long)]
    pub quick: bool,
    /// Transports to measure, comma separated: iox-poll, iox-event, uds, udp, and the
    /// polled sockets uds-poll, udp-poll.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_values_t = [Transport::IoxPoll, Transport::IoxEvent, Transport::Uds, Transport::Udp]
    )]
    pub transports: Vec<Transport>,
    /// Payloads to measure, comma separated: sensor, topology, 64k.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_values_t = [Payload::Sensor, Payload::Topology, Payload::Blob64k]
    )]
    pub payloads: Vec<Payload>,
    /// How the polling rows wait between polls: yield (leave the core to others, cohort's
    /// --wait yield) or spin (a CPU spin hint; only fair with a core per process).
    #[arg(long, value_enum, default_value_t = PollMode::Yield)]
    pub poll: PollMode,
    /// Pin this process to CPU A and the peer to CPU B, e.g. 0,1 (cross-core wake-ups) or
    /// 0,0 (one core) [default: not pinned: the scheduler places both, as in a run].
    #[arg(long, value_name = "A,B", value_delimiter = ',')]
    pub cpus: Vec<usize>,
    /// Write every figure and the machine facts to this JSON file [default: none].
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write the CDF plot (latency-cdf.png and .svg) to this folder [default: the folder
    /// of --json; no plot without either].
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// The peer binary [default: cohort-bench-peer next to this executable, or in its
    /// parent folder].
    #[arg(long, value_name = "PATH")]
    pub peer: Option<PathBuf>,
    /// Also measure one hop through iceoryx2's Zenoh tunnel: two domains on this machine
    /// joined by two cohort-tunnel processes over loopback (needs `cd tunnel && cargo
    /// build --release`).
    #[arg(long)]
    pub tunnel: bool,
    /// (--tunnel) Seconds of beacon exchange (one round trip every 2 ms).
    #[arg(long, value_name = "SECONDS", default_value_t = 10.0)]
    pub tunnel_seconds: f64,
    /// (--tunnel) Relay loop period of the tunnels, microseconds (cohort run's default).
    #[arg(long, value_name = "US", default_value_t = 500)]
    pub tunnel_period_us: u64,
}

/// The settings a benchmark ran with (after `--quick`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Settings {
    pub samples: u64,
    pub samples_large: u64,
    pub warmup: u64,
    pub quick: bool,
    pub poll: PollMode,
    pub transports: Vec<Transport>,
    pub payloads: Vec<Payload>,
    pub peer: PathBuf,
    /// `--cpus`: (this process, the peer), if pinned.
    pub cpus: Option<(usize, usize)>,
    /// The run-id stem of this invocation (each cell appends its index).
    pub run_id: String,
}

pub(super) fn settings(args: &LatencyArgs) -> Result<Settings> {
    let (samples, samples_large, warmup) = if args.quick {
        QUICK
    } else {
        (args.samples, args.samples_large, args.warmup)
    };
    if samples == 0 || samples_large == 0 {
        bail!("--samples and --samples-large must be at least 1");
    }
    let mut transports = Vec::new();
    for t in &args.transports {
        if !transports.contains(t) {
            transports.push(*t);
        }
    }
    let mut payloads = Vec::new();
    for p in &args.payloads {
        if !payloads.contains(p) {
            payloads.push(*p);
        }
    }
    if transports.is_empty() || payloads.is_empty() {
        bail!("nothing to measure: --transports and --payloads need at least one value each");
    }
    let cpus = match args.cpus.as_slice() {
        [] => None,
        [a, b] => Some((*a, *b)),
        _ => bail!("--cpus takes two CPUs: this process's and the peer's"),
    };
    let peer = find_peer(args.peer.as_deref())?;
    // One stem per invocation (pid, time, a counter for calls within one process): two
    // benchmarks at once never share a domain, a service or a socket path. The pid comes
    // first and in decimal, so `sweep_stale_runs` can tell whether the benchmark that
    // made a file is still alive.
    static CALLS: AtomicU64 = AtomicU64::new(0);
    let micros = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64);
    let run_id = format!(
        "bench-{}-{:x}-{}",
        std::process::id(),
        micros % (1 << 32),
        CALLS.fetch_add(1, Ordering::Relaxed)
    );
    Ok(Settings {
        samples,
        samples_large,
        warmup,
        quick: args.quick,
        poll: args.poll,
        transports,
        payloads,
        peer,
        cpus,
        run_id,
    })
}

/// `--peer`, else `cohort-bench-peer` next to this executable or in its parent folder (a
/// test binary runs from `target/<profile>/deps`).
fn find_peer(explicit: Option<&Path>) -> Result<PathBuf> {
    if let Some(path) = explicit {
        if path.is_file() {
            return Ok(path.to_path_buf());
        }
        bail!("--peer {} is not a file", path.display());
    }
    let exe = std::env::current_exe().context("locating the running executable")?;
    let dir = exe
        .parent()
        .context("the running executable has no folder")?;
    let candidates = [Some(dir), dir.parent()];
    for candidate in candidates.into_iter().flatten() {
        let path = candidate.join(PEER_BIN);
        if path.is_file() {
            return Ok(path);
        }
    }
    bail!(
        "cannot find {PEER_BIN} next to {}; build it (`cargo build -p cohort`) or pass --peer",
        exe.display()
    )
}
