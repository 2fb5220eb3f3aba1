//! The IPC layer of the process engine: one run's iceoryx2 node and ports
//! ([`transport`]), the `--wait` strategies ([`wait`]), stop signals ([`signals`]) and time
//! stamps ([`clock`]). The message types and service names are the wire contract in
//! `cohort-ipc-schema`. [`tunnel`] holds the Zenoh-free half of a run across hosts.

pub mod clock;
pub mod plant_ports;
pub mod process;
pub mod signals;
pub mod transport;
pub mod tunnel;
pub mod wait;
pub mod wake_flags;

pub use transport::{IpcError, Kind, Pub, Run, Sub, Wake};
pub use wait::{WaitError, WaitStrategy, Waiter};
