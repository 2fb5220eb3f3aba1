//! `cohort bench`: measurements of cohort's transport on the machine at hand.
//!
//! [`latency`] (`cohort bench latency`) measures the one-hop latency of cohort's real wire
//! messages between two processes, over iceoryx2 (polled and with event wake-up) and, in
//! the same run, over a Unix domain socket and UDP on 127.0.0.1. The echoing process is the
//! binary `cohort-bench-peer` (see [`peer`]); [`wire`] is what both sides agree on, and
//! `plot` draws the CDF figure. [`tunnel`] adds one hop through the Zenoh tunnel.
//!
//! [`lockstep`] (`cohort bench lockstep`) measures the ticks per second of whole lockstep
//! runs as processes, per fleet size and wait strategy, next to the in-process engine.
//!
//! [`realtime`](mod@realtime) (`cohort bench realtime`) measures how fast a realtime run's
//! controllers answer the plant (response and end to end) per `[realtime] trigger`.
//!
//! [`sweep`](mod@sweep) (`cohort bench sweep`) measures the runs per second of a small
//! campaign with one and two worker threads, and the parallel efficiency.
//!
//! [`record`](mod@record) (`cohort bench record`) measures the trajectory writer's rows/s
//! and MB/s per format, next to the CSV writer before its fast formatter.
//! [`safety`](mod@safety) (`cohort bench safety`) measures the collision-avoidance filter's
//! cost per agent per tick.

mod affinity;
pub mod latency;
pub mod lockstep;
pub mod machine;
pub mod peer;
mod plot;
pub mod realtime;
pub mod record;
pub mod safety;
mod sockets;
pub mod sweep;
mod table;
pub mod tunnel;
pub mod viewers;
pub mod wire;

pub use latency::{LatencyArgs, LatencyReport, latency};
pub use lockstep::{LockstepArgs, LockstepReport, lockstep};
pub use realtime::{RealtimeBenchArgs, RealtimeReport};
pub use record::{RecordBenchArgs, RecordReport};
pub use safety::{SafetyBenchArgs, SafetyReport};
pub use sweep::{SweepBenchArgs, SweepReport};

/// Writes `report` as pretty JSON (and a final newline) to `path`, creating its folder.
pub(crate) fn write_json(
    path: &std::path::Path,
    report: &impl serde::Serialize,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    let text = serde_json::to_string_pretty(report)?;
    std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}
