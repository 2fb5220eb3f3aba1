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

mod args;
mod cell;
mod hops;
mod report;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

pub use args::{LatencyArgs, Settings};
use cell::{Cell, Measured};
use cohort_ipc::housekeeping::{cleanup_dead_nodes, remove_domain_counter};
use cohort_ipc_schema::{SensorSample, Topology};
use cohort_os::signals;
use hops::{IoxHop, UdpHop, UdsHop};
pub use report::{CellResult, LatencyReport, Stats};

use super::machine::Machine;
use super::wire::{Blob, Payload, Transport};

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
    let settings = args::settings(args)?;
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
        report.plots = report::write_plot(&report, &dir)?;
    }
    if let Some(path) = &args.json {
        crate::write_json(path, &report)?;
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
            let measured = run(&cell);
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

/// Measures one cell over the hop of its transport and payload.
fn run(cell: &Cell) -> Result<Measured> {
    match (cell.transport, cell.payload) {
        (Transport::IoxPoll | Transport::IoxEvent, Payload::Sensor) => {
            cell.measure(IoxHop::<SensorSample>::connect(cell)?)
        }
        (Transport::IoxPoll | Transport::IoxEvent, Payload::Topology) => {
            cell.measure(IoxHop::<Topology>::connect(cell)?)
        }
        (Transport::IoxPoll | Transport::IoxEvent, Payload::Blob64k) => {
            cell.measure(IoxHop::<Blob>::connect(cell)?)
        }
        (Transport::Uds | Transport::UdsPoll, _) => cell.measure(UdsHop::connect(cell)?),
        (Transport::Udp | Transport::UdpPoll, _) => cell.measure(UdpHop::connect(cell)?),
    }
}
