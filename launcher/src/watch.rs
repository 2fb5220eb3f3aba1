//! `cohort watch RUN_ID`: a live run as an observer sees it (the recorder's `observe/*`
//! services): a line per period with the newest tick, its simulated time, the largest
//! position and heading errors over the live vehicles, how many are alive, whether the
//! links in force reach every one of them and the graph, and each event as it is
//! written, until the run's last tick. It takes no vehicle's place and never holds the
//! run.

use std::time::{Duration, Instant};

use anyhow::Context;
use cohort_ipc::observe::Observer;
use cohort_ipc_schema::Frame;

/// `cohort watch <RUN_ID>`.
#[derive(clap::Args, Debug, Clone)]
pub struct WatchArgs {
    /// The run id `cohort run` printed (or gave with --run-id).
    pub run_id: String,
    /// Seconds between two lines.
    #[arg(long, value_name = "SECONDS", default_value_t = 1.0)]
    pub period: f64,
    /// Seconds to wait for the run to start (an observer may come first).
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0)]
    pub wait: f64,
    /// The host tag the run was started with (`cohort run --host`; only for several hosts
    /// on one machine) [default: untagged].
    #[arg(long, value_name = "TAG")]
    pub host: Option<String>,
}

/// The columns of a line, and how wide each is.
const COLUMNS: [(&str, usize); 7] = [
    ("tick", 9),
    ("t [s]", 9),
    ("max e_pos [m]", 14),
    ("max |e_theta|", 14),
    ("alive", 6),
    ("connected", 10),
    ("graph", 6),
];

/// The header line of [`line`].
pub fn header() -> String {
    COLUMNS
        .iter()
        .map(|(name, w)| format!("{name:>w$}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// One frame as a line under [`header`].
pub fn line(f: &Frame) -> String {
    let m = f.vehicles as usize;
    let alive: Vec<usize> = (0..m).filter(|j| f.alive >> j & 1 == 1).collect();
    let (worst_pos, worst_head) =
        cohort_runfolder::worst_errors(alive.iter().map(|&j| (f.errors[j][0], f.errors[j][1])));
    let cells = [
        f.header.tick.to_string(),
        format!("{:.3}", f.header.sim_time),
        format!("{worst_pos:.6}"),
        format!("{worst_head:.6}"),
        format!("{}/{m}", alive.len()),
        if f.connected == 1 { "yes" } else { "no" }.to_string(),
        f.graph.to_string(),
    ];
    cells
        .iter()
        .zip(COLUMNS)
        .map(|(c, (_, w))| format!("{c:>w$}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Watches run `args.run_id` until its last tick; the number of frames seen.
pub fn watch(args: &WatchArgs) -> anyhow::Result<u64> {
    cohort_ipc::domain::set_host(args.host.as_deref())?;
    // Ctrl-C ends it between two lines, leaving the run as it found it.
    cohort_os::signals::install();
    let period = Duration::from_secs_f64(args.period.max(0.01));
    let observer = Observer::open(
        &args.run_id,
        16,
        Duration::from_secs_f64(args.wait.max(0.0)),
    )?;
    println!("{}", header());
    let mut seen = 0u64;
    let mut last: Option<Frame> = None;
    let mut next = Instant::now() + period;
    loop {
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        next += period;
        while let Some(e) = observer.next_event().context("reading the run's events")? {
            println!("{:>9} event {}: {}", e.tick, e.kind, e.detail);
        }
        while let Some(f) = observer.next_frame().context("reading the run's frames")? {
            seen += 1;
            last = Some(f);
        }
        let Some(f) = &last else { continue };
        println!("{}", line(f));
        if f.header.tick >= f.last_tick {
            return Ok(seen);
        }
        if cohort_os::signals::stop_requested() {
            return Ok(seen);
        }
    }
}
