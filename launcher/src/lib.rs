//! cohort's process engine: every role of a run an OS process over iceoryx2, the tasks
//! and drivers being `cohort-runtime`'s.
//!
//! * [`iox`]: the iceoryx2 backend of the runtime's ports and waits.
//! * [`host`]: [`host::run_role`], the whole life of a role process around its task.
//! * [`launch`]: `cohort run --engine processes` as plan, spawn, ready, supervise.
//! * [`band`]: the realtime band check against the in-process reference.
//! * [`control`]: the client of a live run's topology manager (`cohort link`, `cohort
//!   vehicle`, `cohort status`).
//! * [`handshake`]: the contract handshake of an outside agent (hello, welcome).
//! * [`args`]: the flags of a run's processes, declared once.
//! * [`schema`]: `cohort schema`, the wire contract as one document.
//! * [`watch`]: `cohort watch`, a live run as an observer sees it.

pub mod args;
pub mod band;
pub mod control;
pub mod handshake;
pub mod host;
pub mod iox;
pub mod launch;
pub mod schema;
pub mod watch;

pub use args::{Idle, Mode, RoleArgs, SharedArgs, TriggerArg};
