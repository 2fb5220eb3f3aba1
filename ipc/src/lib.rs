//! The iceoryx2 transport of cohort's process engine, with no simulation in it: one run's
//! node and typed ports ([`transport`]), the `--wait` strategies ([`wait`]) and the
//! shared-memory sleep flags behind them ([`wake_flags`]), stop signals ([`signals`]), the
//! run clock ([`clock`]), realtime scheduling ([`sched`]), the set-up every supervised
//! process shares ([`process`]) and the Zenoh-free half of a run across hosts
//! ([`tunnel`]). The message types and service names are the wire contract in
//! `cohort-ipc-schema`; what the processes do with them is `cohort-runtime`'s.

pub mod clock;
pub mod contract;
pub mod process;
pub mod sched;
pub mod signals;
pub mod transport;
pub mod tunnel;
pub mod wait;
pub mod wake_flags;

pub use transport::{IpcError, Kind, Pub, Run, Sub, Wake};
pub use wait::{WaitError, WaitStrategy, Waiter};
