//! `cohort bench latency`: the one-hop latency of cohort's real wire messages between two
//! processes, over iceoryx2 and, side by side in the same run, over a Unix domain socket
//! and UDP on 127.0.0.1.
//!
//! Method: ping-pong. This process sends a message, the peer process (`cohort-bench-peer`,
//! one per transport x payload) sends the same bytes back, and this process times the
//! round trip with `Instant`; one-way latency is reported as RTT/2 (the two directions do
//! the same work, and two processes have no common clock finer than the round trip).
//! Each cell runs a warm-up first, then records every round trip in an `hdrhistogram`
//! (ns, 3 significant digits).
//!
//! The iceoryx2 rows go through cohort's own ports and wait strategies (see `wire`), so
//! they are what a run pays; the receiver reads the message in place (zero copy) and the
//! echo copies it into a fresh sample, as a producer writes its message. The socket rows
//! copy the bytes into and out of the kernel on each hop, and wake the reader through the
//! kernel (blocking) or poll it (`uds-poll`, `udp-poll`).
//!
//! Event pitfall (BENCHMARKS.md, "Why lockstep processes poll"): a polling row creates
//! no listener at all, and a blocking row notifies only a peer that announced its sleep
//! (cohort's wake flags), so no notification is ever sent that nobody consumes.

use std::ffi::OsString;
use std::net::UdpSocket;
use std::os::unix::net::UnixListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use cohort_ipc_schema::{SensorSample, Topology, domain_prefix};
use hdrhistogram::Histogram;

use super::machine::Machine;
use super::plot;
use super::sockets::{Pace, read_full, recv_datagrams, send_datagrams, write_full};
use super::wire::{
    Blob, Message, PEER_WAKE, Payload, PollMode, READY, SELF_WAKE, STOP, Transport, bytes_of,
    echo_service, ping_service, seq_of_bytes, set_seq_bytes,
};
use cohort_ipc::domain::run_config;
use cohort_ipc::housekeeping::{cleanup_dead_nodes, remove_domain_counter};
use cohort_ipc::{IpcError, Run, WaitStrategy, Waiter};
use cohort_ipc_schema::graph::STEP_BUFFER;
use cohort_launcher::launch::describe_status;
use cohort_os::signals;

/// Default round trips per cell for the sensor sample and the topology message.
pub const DEFAULT_SAMPLES: u64 = 20_000;
/// Default round trips per cell for the 64 KiB payload.
pub const DEFAULT_SAMPLES_LARGE: u64 = 2_000;
/// Default warm-up round trips per cell.
pub const DEFAULT_WARMUP: u64 = 1_000;
/// `--quick`: (samples, samples for 64 KiB, warm-up).
pub const QUICK: (u64, u64, u64) = (200, 50, 20);
/// File name of the peer binary, looked for next to the running executable.
pub const PEER_BIN: &str = "cohort-bench-peer";
/// File stem of the CDF figure.
pub const PLOT_STEM: &str = "latency-cdf";
/// Version of the JSON layout.
pub const JSON_SCHEMA: &str = "cohort.bench.latency/1";

/// A round trip (or the peer's start-up) that takes longer than this means a lost peer.
const PATIENCE: Duration = Duration::from_secs(10);
/// How long the peer may take to exit after the stop before it is killed.
const PEER_EXIT: Duration = Duration::from_secs(5);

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

/// Latency figures of one distribution, in ns.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    pub min: f64,
    pub mean: f64,
    pub stdev: f64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

impl Stats {
    fn of(h: &Histogram<u64>, scale: f64) -> Stats {
        let q = |q: f64| h.value_at_quantile(q) as f64 * scale;
        Stats {
            min: h.min() as f64 * scale,
            mean: h.mean() * scale,
            stdev: h.stdev() * scale,
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p999: q(0.999),
            max: h.max() as f64 * scale,
        }
    }
}

/// The figures of one transport x payload.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CellResult {
    pub transport: Transport,
    /// The table's name of the transport.
    pub label: String,
    pub payload: Payload,
    /// Bytes of the message, each way.
    pub bytes: usize,
    /// Round trips recorded.
    pub samples: u64,
    /// Round trips run before recording.
    pub warmup: u64,
    /// Round-trip times, ns.
    pub rtt_ns: Stats,
    /// One-way latency = RTT/2, ns.
    pub one_way_ns: Stats,
    /// This median over iceoryx2-poll's median for the same payload (None if that row was
    /// not measured).
    pub ratio_p50_to_iox_poll: Option<f64>,
    /// The one-way CDF: `[latency ns, fraction of round trips at most that]`.
    pub cdf_one_way_ns: Vec<[f64; 2]>,
    /// Wall time of the cell (start-up, warm-up, measurement, shut-down), s.
    pub wall_s: f64,
    /// How the peer process ended.
    pub peer_exit: String,
    /// The CPU this process ran on at the end of the measurement.
    pub cpu: Option<usize>,
    /// The CPU the peer last ran on at the end of the measurement.
    pub peer_cpu: Option<usize>,
    /// Anything particular about how the bytes travelled.
    pub note: Option<String>,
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

/// Everything `cohort bench latency` measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LatencyReport {
    /// [`JSON_SCHEMA`].
    pub schema: String,
    pub machine: Machine,
    pub settings: Settings,
    /// How the figures were obtained, in a sentence.
    pub method: String,
    /// One per transport x payload, grouped by payload.
    pub results: Vec<CellResult>,
    /// iceoryx2 files of this benchmark still present after it ended (should be none).
    pub leftover_files: Vec<String>,
    /// The JSON written, if any.
    pub json: Option<PathBuf>,
    /// The plot files written.
    pub plots: Vec<PathBuf>,
    /// One hop through the Zenoh tunnel (`--tunnel`).
    pub tunnel: Option<super::tunnel::TunnelHop>,
}

impl LatencyReport {
    /// The figures of one cell.
    pub fn get(&self, transport: Transport, payload: Payload) -> Option<&CellResult> {
        self.results
            .iter()
            .find(|r| r.transport == transport && r.payload == payload)
    }

    /// The aligned table printed on stdout.
    pub fn table(&self) -> String {
        let us = |ns: f64| format!("{:.2}", ns / 1000.0);
        let header = [
            "transport",
            "payload",
            "bytes",
            "n",
            "p50",
            "p90",
            "p99",
            "p99.9",
            "max",
            "mean",
            "p50/poll",
            "cpus",
        ];
        let mut rows: Vec<Vec<String>> = vec![header.iter().map(|s| s.to_string()).collect()];
        for r in &self.results {
            let o = &r.one_way_ns;
            rows.push(vec![
                r.label.clone(),
                r.payload.name().to_string(),
                r.bytes.to_string(),
                r.samples.to_string(),
                us(o.p50),
                us(o.p90),
                us(o.p99),
                us(o.p999),
                us(o.max),
                us(o.mean),
                r.ratio_p50_to_iox_poll
                    .map_or_else(|| "-".to_string(), |x| format!("{x:.2}x")),
                // Same CPU or not decides what a wake-up costs.
                match (r.cpu, r.peer_cpu) {
                    (Some(a), Some(b)) => format!("{a},{b}"),
                    _ => "?".to_string(),
                },
            ]);
        }
        let columns = header.len();
        let widths: Vec<usize> = (0..columns)
            .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
            .collect();
        let m = &self.machine;
        let mut out = format!(
            "one-way latency = RTT/2, in us (ping-pong, {} warm-up round trips per row; cpus: \
             where this process and the peer ran); {} CPUs, {}, {} build\n",
            self.settings.warmup, m.nproc, m.kernel, m.build
        );
        for (i, row) in rows.iter().enumerate() {
            let cells: Vec<String> = row
                .iter()
                .enumerate()
                .map(|(c, text)| {
                    // Names left, figures right.
                    if c < 2 {
                        format!("{text:<w$}", w = widths[c])
                    } else {
                        format!("{text:>w$}", w = widths[c])
                    }
                })
                .collect();
            out.push_str(cells.join("  ").trim_end());
            out.push('\n');
            if i == 0 {
                let total = widths.iter().sum::<usize>() + 2 * (columns - 1);
                out.push_str(&"-".repeat(total));
                out.push('\n');
            }
        }
        for r in &self.results {
            if let Some(note) = &r.note {
                out.push_str(&format!("note: {} {}: {note}\n", r.label, r.payload.name()));
            }
        }
        out
    }
}

/// Runs the benchmark: prints the table on stdout (progress on stderr), writes `--json`
/// and the plot, and returns every figure.
pub fn latency(args: &LatencyArgs) -> Result<LatencyReport> {
    // For the benchmark's duration a Ctrl-C ends the waits through their error path, so
    // the peer is joined and the shared memory removed (as the launcher does for a run).
    signals::install();
    let result = run_benchmark(args);
    signals::restore_default();
    result
}

fn run_benchmark(args: &LatencyArgs) -> Result<LatencyReport> {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
    let settings = settings(args)?;
    let machine = Machine::probe();
    if machine.build == "debug" {
        eprintln!("cohort bench latency: note: a debug build; its figures are not meaningful");
    }
    let swept = sweep_stale_runs();
    if swept > 0 {
        eprintln!("cohort bench latency: removed the files of {swept} killed benchmark run(s)");
    }
    let scratch = std::env::temp_dir().join(format!("cohort-{}", settings.run_id));
    std::fs::create_dir_all(&scratch)
        .with_context(|| format!("cannot create {}", scratch.display()))?;
    let mut results = Vec::new();
    let mut leftover_files = Vec::new();
    let measured = measure_all(&settings, &scratch, &mut results, &mut leftover_files);
    let _ = std::fs::remove_dir_all(&scratch);
    measured?;
    set_ratios(&mut results);

    let mut report = LatencyReport {
        schema: JSON_SCHEMA.to_string(),
        machine,
        settings,
        method: "ping-pong between two processes; one-way latency = RTT/2; percentiles from \
                 an HDR histogram of the round trips (ns, 3 significant digits)"
            .to_string(),
        results,
        leftover_files,
        json: args.json.clone(),
        plots: Vec::new(),
        tunnel: None,
    };
    if args.tunnel {
        let bin_dir = cohort_launcher::launch::find_bin_dir(None)?;
        let id = format!("{}-tun", report.settings.run_id);
        report.tunnel = Some(super::tunnel::measure(
            &bin_dir,
            &id,
            args.tunnel_period_us,
            args.tunnel_seconds.max(0.1),
        )?);
    }
    let plot_dir = args.plot.clone().or_else(|| {
        args.json.as_ref().map(|j| match j.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        })
    });
    if let Some(dir) = plot_dir {
        report.plots = write_plot(&report, &dir)?;
    }
    if let Some(path) = &args.json {
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
        }
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    print!("{}", report.table());
    if let Some(hop) = &report.tunnel {
        let shm = report
            .get(Transport::IoxPoll, Payload::Sensor)
            .map(|c| c.one_way_ns.p50);
        print!("{}", super::tunnel::table(hop, shm));
    }
    for file in &report.leftover_files {
        eprintln!("cohort bench latency: warning: left behind {file}");
    }
    Ok(report)
}

fn settings(args: &LatencyArgs) -> Result<Settings> {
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

fn measure_all(
    settings: &Settings,
    scratch: &Path,
    results: &mut Vec<CellResult>,
    leftovers: &mut Vec<String>,
) -> Result<()> {
    // Pinned for the measurement only; the caller's mask comes back when this returns.
    let _pinned = match settings.cpus {
        Some((cpu, _)) => Some(super::affinity::pin(cpu).context("--cpus")?),
        None => None,
    };
    let mut index = 0;
    for &payload in &settings.payloads {
        for &transport in &settings.transports {
            let samples = if payload.is_large() {
                settings.samples_large
            } else {
                settings.samples
            };
            let cell = Cell {
                transport,
                payload,
                samples,
                warmup: settings.warmup,
                poll: settings.poll,
                peer: &settings.peer,
                peer_cpu: settings.cpus.map(|c| c.1),
                run_id: format!("{}-{index}", settings.run_id),
                scratch,
            };
            index += 1;
            eprintln!(
                "cohort bench latency: {} / {} ({} B): {} round trips after {} of warm-up",
                transport.label(settings.poll),
                payload.name(),
                payload.bytes(),
                samples,
                settings.warmup
            );
            let start = Instant::now();
            let measured = cell.run();
            if transport.is_iceoryx() {
                leftovers.extend(cell.cleanup());
            }
            let measured = measured
                .with_context(|| format!("measuring {} / {}", transport.name(), payload.name()))?;
            results.push(cell.result(measured, start.elapsed()));
        }
    }
    Ok(())
}

/// Sets every cell's median ratio to iceoryx2-poll's.
fn set_ratios(results: &mut [CellResult]) {
    let base: Vec<(Payload, f64)> = results
        .iter()
        .filter(|r| r.transport == Transport::IoxPoll)
        .map(|r| (r.payload, r.one_way_ns.p50))
        .collect();
    for r in results.iter_mut() {
        r.ratio_p50_to_iox_poll = base
            .iter()
            .find(|(p, _)| *p == r.payload)
            .filter(|(_, b)| *b > 0.0)
            .map(|(_, b)| r.one_way_ns.p50 / b);
    }
}

/// What one cell measured.
struct Measured {
    rtt: Histogram<u64>,
    peer_exit: String,
    /// (this process, the peer): the CPUs they last ran on, read right after the last
    /// round trip.
    cpus: (Option<usize>, Option<usize>),
}

/// One transport x payload.
struct Cell<'a> {
    transport: Transport,
    payload: Payload,
    samples: u64,
    warmup: u64,
    poll: PollMode,
    peer: &'a Path,
    /// `--cpus`: where the peer is pinned.
    peer_cpu: Option<usize>,
    /// This cell's own iceoryx2 run (domain `cohort_<run_id>_`).
    run_id: String,
    /// Folder for the Unix socket.
    scratch: &'a Path,
}

impl Cell<'_> {
    fn run(&self) -> Result<Measured> {
        match (self.transport, self.payload) {
            (Transport::IoxPoll | Transport::IoxEvent, Payload::Sensor) => {
                self.iceoryx::<SensorSample>()
            }
            (Transport::IoxPoll | Transport::IoxEvent, Payload::Topology) => {
                self.iceoryx::<Topology>()
            }
            (Transport::IoxPoll | Transport::IoxEvent, Payload::Blob64k) => self.iceoryx::<Blob>(),
            (Transport::Uds | Transport::UdsPoll, _) => self.uds(),
            (Transport::Udp | Transport::UdpPoll, _) => self.udp(),
        }
    }

    fn result(&self, m: Measured, wall: Duration) -> CellResult {
        CellResult {
            transport: self.transport,
            label: self.transport.label(self.poll),
            payload: self.payload,
            bytes: self.payload.bytes(),
            samples: m.rtt.len(),
            warmup: self.warmup,
            rtt_ns: Stats::of(&m.rtt, 1.0),
            one_way_ns: Stats::of(&m.rtt, 0.5),
            ratio_p50_to_iox_poll: None,
            cdf_one_way_ns: cdf(&m.rtt),
            wall_s: wall.as_secs_f64(),
            peer_exit: m.peer_exit,
            cpu: m.cpus.0,
            peer_cpu: m.cpus.1,
            note: self.note(),
        }
    }

    fn note(&self) -> Option<String> {
        let bytes = self.payload.bytes();
        match self.transport {
            Transport::Udp | Transport::UdpPoll if bytes > super::wire::UDP_CHUNK => Some(format!(
                "{} datagrams of at most {} B each way (a UDP datagram holds at most 65507 B)",
                bytes.div_ceil(super::wire::UDP_CHUNK),
                super::wire::UDP_CHUNK
            )),
            _ => None,
        }
    }

    fn strategy(&self) -> WaitStrategy {
        match self.transport {
            Transport::IoxEvent => WaitStrategy::Block,
            _ => self.poll.strategy(),
        }
    }

    /// Starts the peer for this cell with the transport's own flags.
    fn spawn_peer(&self, extra: &[OsString]) -> Result<PeerProcess> {
        let mut cmd = Command::new(self.peer);
        cmd.arg("--transport")
            .arg(self.transport.name())
            .arg("--payload")
            .arg(self.payload.name())
            .arg("--poll")
            .arg(self.poll.name())
            .arg("--parent-pid")
            .arg(std::process::id().to_string())
            .args(extra);
        if let Some(cpu) = self.peer_cpu {
            cmd.arg("--cpu").arg(cpu.to_string());
        }
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", self.peer.display()))?;
        Ok(PeerProcess { child: Some(child) })
    }

    /// Warm-up, then `samples` timed round trips of `round(seq)`.
    fn ping_pong(&self, mut round: impl FnMut(u64) -> Result<()>) -> Result<Histogram<u64>> {
        // 1 ns to 60 s: a round trip past a minute is a hung peer, caught by the patience.
        let mut rtt = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
            .context("creating the histogram")?;
        for seq in 0..self.warmup + self.samples {
            let t0 = Instant::now();
            round(seq)?;
            let ns = t0.elapsed().as_nanos();
            if seq >= self.warmup {
                rtt.saturating_record(u64::try_from(ns).unwrap_or(u64::MAX).max(1));
            }
        }
        Ok(rtt)
    }

    fn iceoryx<T: Message>(&self) -> Result<Measured> {
        let run_id = self.run_id.as_str();
        let ping_name = ping_service(run_id, self.payload);
        let echo_name = echo_service(run_id);
        let iox = |what: &'static str, service: &str, e: &dyn std::fmt::Debug| IpcError::Iceoryx {
            what,
            service: service.to_string(),
            detail: format!("{e:?}"),
        };
        // Ports before the peer: its publisher then connects to our subscriber at once.
        let run = Run::join(run_id, "bench", 1)?;
        let ping = run.publisher_named::<T>(&ping_name, run.limits(T::LIKE))?;
        let echo = run.subscriber_named::<T>(&echo_name, run.limits(T::LIKE), STEP_BUFFER)?;
        let wake = run.wake_of(&PEER_WAKE.wake())?;
        let mut waiter = Waiter::new(&run, SELF_WAKE, self.strategy())?.with_patience(PATIENCE);
        let mut peer = self.spawn_peer(&["--run-id".into(), run_id.into()])?;

        // The peer's READY: its subscriber exists, so our first message reaches it.
        let what = || format!("the peer on {echo_name}");
        let ready = waiter.wait(&what, || {
            if let Some(status) = peer.exited() {
                return Ok(Some(Err(status)));
            }
            match echo.receive() {
                Ok(Some(sample)) => Ok(Some(Ok(sample.seq()))),
                Ok(None) => Ok(None),
                Err(e) => Err(iox("receiving on", &echo_name, &e)),
            }
        });
        match ready? {
            Ok(READY) => {}
            Ok(seq) => bail!("the peer's first message has sequence number {seq}, not READY"),
            Err(status) => bail!("the peer {} before it was ready", describe_status(status)),
        }

        let mut msg = T::prototype();
        let rtt = self.ping_pong(|seq| {
            msg.set_seq(seq);
            ping.send_copy(msg)
                .map_err(|e| iox("sending on", &ping_name, &e))?;
            wake.notify();
            let sample = waiter.wait(&what, || {
                echo.receive()
                    .map_err(|e| iox("receiving on", &echo_name, &e))
            })?;
            // Read in place: zero copy.
            let got = sample.seq();
            if got != seq {
                bail!("the peer echoed sequence number {got} for {seq}");
            }
            Ok(())
        })?;

        let cpus = peer.cpus();
        msg.set_seq(STOP);
        ping.send_copy(msg)
            .map_err(|e| iox("sending on", &ping_name, &e))?;
        wake.notify();
        let peer_exit = peer.join();
        Ok(Measured {
            rtt,
            peer_exit,
            cpus,
        })
    }

    /// Removes what the cell's iceoryx2 run left (dead nodes, the domain's node counter,
    /// the wake flags) and returns any of its files still present.
    fn cleanup(&self) -> Vec<String> {
        let _ = cleanup_dead_nodes(&self.run_id);
        let mut left = match remove_domain_counter(&self.run_id) {
            Ok(files) => files.into_iter().map(|f| format!("/dev/shm/{f}")).collect(),
            Err(e) => vec![format!("(cannot check /dev/shm: {e})")],
        };
        // iceoryx2 also keeps service and node records under its root path.
        if let Ok(config) = run_config(&self.run_id) {
            let root = PathBuf::from(config.global.root_path().to_string());
            files_with_prefix(&root, &domain_prefix(&self.run_id), 3, &mut left);
        }
        left
    }

    fn uds(&self) -> Result<Measured> {
        let path = self.scratch.join(format!("{}.sock", self.run_id));
        let _ = std::fs::remove_file(&path);
        let listener =
            UnixListener::bind(&path).with_context(|| format!("binding {}", path.display()))?;
        // Accept without blocking, so a peer that dies at start-up is noticed.
        listener.set_nonblocking(true)?;
        let mut peer = self.spawn_peer(&["--uds".into(), path.clone().into()])?;
        let started = Instant::now();
        let accepted = loop {
            match listener.accept() {
                Ok((stream, _)) => break stream,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) => return Err(e).context("accepting the peer"),
            }
            if let Some(status) = peer.exited() {
                bail!("the peer {} before it connected", describe_status(status));
            }
            if started.elapsed() > PATIENCE || signals::stop_requested() {
                bail!("the peer did not connect within {PATIENCE:?}");
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        drop(listener);
        let _ = std::fs::remove_file(&path);
        let mut stream = accepted;
        let pace = self.socket_pace();
        if pace.poll.is_some() {
            stream.set_nonblocking(true)?;
        } else {
            stream.set_nonblocking(false)?;
            stream.set_read_timeout(Some(PATIENCE))?;
        }
        let mut out = self.image();
        let mut back = vec![0u8; out.len()];
        let rtt = self.ping_pong(|seq| {
            set_seq_bytes(&mut out, seq);
            write_full(&mut stream, &out, pace).context("writing to the UDS")?;
            if !read_full(&mut stream, &mut back, pace).context("reading from the UDS")? {
                bail!("the peer closed the UDS");
            }
            let got = seq_of_bytes(&back);
            if got != seq {
                bail!("the peer echoed sequence number {got} for {seq}");
            }
            Ok(())
        })?;
        let cpus = peer.cpus();
        // Closing the stream is the stop.
        drop(stream);
        let peer_exit = peer.join();
        Ok(Measured {
            rtt,
            peer_exit,
            cpus,
        })
    }

    fn udp(&self) -> Result<Measured> {
        let socket = UdpSocket::bind("127.0.0.1:0").context("binding a UDP socket")?;
        let port = socket.local_addr()?.port();
        let mut peer = self.spawn_peer(&["--udp-port".into(), port.to_string().into()])?;
        // The peer's hello gives its address.
        socket.set_read_timeout(Some(Duration::from_millis(10)))?;
        let started = Instant::now();
        let mut hello = [0u8; 128];
        let from = loop {
            match socket.recv_from(&mut hello) {
                Ok((_, from)) => break from,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(e).context("waiting for the peer's hello"),
            }
            if let Some(status) = peer.exited() {
                bail!("the peer {} before it said hello", describe_status(status));
            }
            if started.elapsed() > PATIENCE || signals::stop_requested() {
                bail!("no hello from the peer within {PATIENCE:?}");
            }
        };
        socket.connect(from).context("connecting to the peer")?;
        let pace = self.socket_pace();
        if pace.poll.is_some() {
            socket.set_nonblocking(true)?;
        } else {
            socket.set_read_timeout(Some(PATIENCE))?;
        }
        let mut out = self.image();
        let mut back = vec![0u8; out.len()];
        let rtt = self.ping_pong(|seq| {
            set_seq_bytes(&mut out, seq);
            send_datagrams(&socket, &out, pace).context("sending UDP")?;
            if !recv_datagrams(&socket, &mut back, pace).context("receiving UDP")? {
                bail!("the peer sent an empty datagram");
            }
            let got = seq_of_bytes(&back);
            if got != seq {
                bail!("the peer echoed sequence number {got} for {seq}");
            }
            Ok(())
        })?;
        let cpus = peer.cpus();
        // An empty datagram is the stop.
        socket.send(&[]).context("sending the stop")?;
        let peer_exit = peer.join();
        Ok(Measured {
            rtt,
            peer_exit,
            cpus,
        })
    }

    fn socket_pace(&self) -> Pace {
        Pace {
            poll: self.transport.polls_socket().then_some(self.poll),
            patience: Some(PATIENCE),
        }
    }

    /// The bytes of the payload's prototype message.
    fn image(&self) -> Vec<u8> {
        match self.payload {
            Payload::Sensor => bytes_of(&SensorSample::prototype()),
            Payload::Topology => bytes_of(&Topology::prototype()),
            Payload::Blob64k => bytes_of(&Blob::prototype()),
        }
    }
}

/// Removes what benchmarks killed with SIGKILL left in `/dev/shm` (the domain counter
/// and wake flags of their cells, which only the measuring process removes); a run whose
/// process is alive (another benchmark right now) is left alone. Returns the runs removed.
fn sweep_stale_runs() -> usize {
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    let mut stale: Vec<String> = Vec::new();
    for entry in dir.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        // `cohort_<run id>_...` with run id `bench-<pid>-<time>-<call>-<cell>` (see
        // `settings`); run ids have no `_`.
        let Some(run_id) = name
            .strip_prefix("cohort_")
            .and_then(|rest| rest.split('_').next())
            .filter(|id| id.starts_with("bench-"))
        else {
            continue;
        };
        let pid = run_id.split('-').nth(1).and_then(|p| p.parse::<u32>().ok());
        let Some(pid) = pid else {
            continue;
        };
        let alive = Path::new("/proc").join(pid.to_string()).exists();
        if !alive && !stale.iter().any(|s| s == run_id) {
            stale.push(run_id.to_string());
        }
    }
    for run_id in &stale {
        let _ = cleanup_dead_nodes(run_id);
        let _ = remove_domain_counter(run_id);
    }
    stale.len()
}

/// Files and folders under `dir` (down to `depth` levels) whose name starts with `prefix`.
fn files_with_prefix(dir: &Path, prefix: &str, depth: usize, out: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if entry.file_name().to_string_lossy().starts_with(prefix) {
            out.push(path.display().to_string());
        } else if depth > 1 && path.is_dir() {
            files_with_prefix(&path, prefix, depth - 1, out);
        }
    }
}

/// The one-way CDF at quantiles dense enough for the plot: every percent, then the tail
/// down to one in 10^5, then the maximum.
fn cdf(rtt: &Histogram<u64>) -> Vec<[f64; 2]> {
    let mut quantiles: Vec<f64> = (0..100).map(|i| f64::from(i) / 100.0).collect();
    quantiles.extend((1..=30).map(|i| 1.0 - 10f64.powf(-2.0 - f64::from(i) / 10.0)));
    quantiles.push(1.0);
    let mut points: Vec<[f64; 2]> = Vec::with_capacity(quantiles.len());
    for q in quantiles {
        let v = rtt.value_at_quantile(q) as f64 * 0.5;
        points.push([v, q]);
    }
    points
}

fn write_plot(report: &LatencyReport, dir: &Path) -> Result<Vec<PathBuf>> {
    let panels: Vec<plot::Panel> = report
        .settings
        .payloads
        .iter()
        .map(|&payload| plot::Panel {
            title: format!("{} ({} B)", payload.name(), payload.bytes()),
            curves: report
                .results
                .iter()
                .filter(|r| r.payload == payload)
                .map(|r| plot::Curve {
                    label: r.label.clone(),
                    colour: colour_of(r.transport),
                    points: r
                        .cdf_one_way_ns
                        .iter()
                        .map(|[ns, q]| (ns / 1000.0, *q))
                        .collect(),
                })
                .collect(),
        })
        .collect();
    let m = &report.machine;
    let title = format!(
        "cohort bench latency: one-way latency CDF, ping-pong RTT/2 ({} CPUs, {})",
        m.nproc, m.date_utc
    );
    plot::write(&panels, &title, dir, PLOT_STEM)
}

/// A fixed colour per transport, so the figures of two runs compare at a glance.
fn colour_of(t: Transport) -> (u8, u8, u8) {
    let index = match t {
        Transport::IoxPoll => 1,
        Transport::IoxEvent => 2,
        Transport::Uds => 3,
        Transport::Udp => 4,
        Transport::UdsPoll => 5,
        Transport::UdpPoll => 6,
    };
    cohort_report::figure::vehicle_colour(index)
}

/// The peer process of a cell; killed and reaped by pid if still running when dropped
/// (an error path), so no peer outlives its cell.
struct PeerProcess {
    child: Option<Child>,
}

impl PeerProcess {
    /// The exit status if the peer has already ended.
    fn exited(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// (this process, the peer): the CPUs they run on or last ran on.
    fn cpus(&self) -> (Option<usize>, Option<usize>) {
        let peer = self
            .child
            .as_ref()
            .and_then(|c| super::affinity::last_cpu_of(c.id()));
        (super::affinity::current_cpu(), peer)
    }

    /// Waits for the peer to exit after the stop, kills it after [`PEER_EXIT`], reaps it,
    /// and says how it ended.
    fn join(&mut self) -> String {
        let Some(mut child) = self.child.take() else {
            return "already joined".to_string();
        };
        let started = Instant::now();
        loop {
            match child.try_wait() {
                Ok(Some(status)) => return describe_status(status),
                Ok(None) if started.elapsed() < PEER_EXIT => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Ok(None) | Err(_) => break,
            }
        }
        let _ = child.kill();
        match child.wait() {
            Ok(status) => format!(
                "{} (killed: no exit within {PEER_EXIT:?})",
                describe_status(status)
            ),
            Err(e) => format!("killed, not reaped: {e}"),
        }
    }
}

impl Drop for PeerProcess {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
