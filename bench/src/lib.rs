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
//! [`sweep`](mod@sweep) (`cohort bench sweep`) measures the runs per second of a small
//! campaign with one and two worker threads, and the parallel efficiency.

mod affinity;
pub mod latency;
pub mod lockstep;
pub mod machine;
pub mod peer;
mod plot;
mod sockets;
pub mod sweep;
pub mod tunnel;
pub mod wire;

pub use latency::{LatencyArgs, LatencyReport, latency};
pub use lockstep::{LockstepArgs, LockstepReport, lockstep};
pub use sweep::{SweepBenchArgs, SweepReport};
