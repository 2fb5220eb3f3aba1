//! cohort's runtime: every role of a run as a task of tick phases, written once, and the
//! drivers that run the tasks, with no transport of its own (no iceoryx2 in its
//! dependency tree).
//!
//! * [`task`]: a role as a [`task::Task`] of phases; [`tasks`]: the five roles.
//! * [`port`]: a task's inboxes and outboxes, whose reading policy is the one thing the
//!   drivers differ in; [`ports`]: the transport trait, the run's wiring and the opener
//!   that follows the run graph; [`mem`]: the in-memory transport.
//! * [`drive`]: the lockstep and realtime drivers of one task in a process, and the
//!   in-process driver of every task in one loop; [`run`]: the in-process engine's entry
//!   points; [`replay`]: `cohort replay`.
//! * [`wire`]: the conversions between the engine's values and the wire's messages.
//! * [`timing`]: realtime loops on absolute deadlines and what a driver measures (the
//!   run clock, stop signals and scheduling are `cohort-os`'s).
//! * [`testing`]: a task driven alone from scripted inputs, for unit tests.

pub mod drive;
pub mod mem;
pub mod port;
pub mod ports;
pub mod replay;
pub mod run;
pub mod task;
pub mod tasks;
pub mod testing;
pub mod timing;
pub mod wire;

pub use drive::in_process::{Options, RunError};
pub use ports::{Policies, Ports, Transport, Wiring};
pub use run::{run_in_process, run_in_process_opts, run_in_process_script, run_in_process_with};
pub use task::{Ctx, End, Flow, Phase, Ready, Schedule, Task};
