//! cohort's process engine: every role a process over iceoryx2, written once.
//!
//! * [`task`]: a role as a [`task::Task`] with a lifecycle; [`tasks`]: the five roles.
//! * [`drive`]: the lockstep and the realtime driver that schedule a task, and
//!   [`drive::run_role`], the whole life of a role process.
//! * [`ports`]: a task's inboxes and outboxes, whose reading policy is the one thing the
//!   modes differ in; [`wire`]: the conversions between the engine's values and the
//!   wire's messages.
//! * [`timing`]: realtime loops on absolute deadlines and what they measure.
//! * [`launcher`]: `cohort run --engine processes` as plan, spawn, ready, supervise.
//! * [`control`]: the client of a live run's topology manager (`cohort link`, `cohort
//!   vehicle`, `cohort status`).
//! * [`args`]: the flags of a run's processes, declared once.
//! * [`schema`]: `cohort schema`, the wire contract as one document.

pub mod args;
pub mod band;
pub mod control;
pub mod drive;
pub mod launcher;
pub mod ports;
pub mod schema;
pub mod task;
pub mod tasks;
pub mod timing;
pub mod wire;

pub use args::{Mode, RoleArgs, SharedArgs};
