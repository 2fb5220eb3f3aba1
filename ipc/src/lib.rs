//! The iceoryx2 transport of cohort's process engine, with no simulation in it: one run's
//! node and typed ports ([`transport`]), the services' settings derived from the run
//! graph ([`contract`]), where a run lives ([`domain`]) and what its processes leave
//! behind ([`housekeeping`]), an observer of a live run ([`observe`]), the `--wait` strategies ([`wait`]), their watchdog
//! ([`watchdog`]) and the shared-memory sleep flags behind them ([`wake_flags`]), the
//! set-up every supervised process shares ([`process`]) and the Zenoh-free half of a run across hosts ([`tunnel`]). The message
//! types and the run graph are the wire contract in `cohort-ipc-schema`; what the
//! processes do with them is `cohort-runtime`'s and `cohort-launcher`'s.

pub mod contract;
pub mod domain;
pub mod error;
pub mod housekeeping;
pub mod observe;
pub mod process;
pub mod transport;
pub mod tunnel;
pub mod wait;
pub mod wake_flags;
pub mod watchdog;

pub use error::IpcError;
pub use transport::{Pub, Run, Sub, Wake};
pub use wait::{WaitStrategy, Waiter};
