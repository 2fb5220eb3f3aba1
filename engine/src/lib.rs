//! The pure simulation engine of cohort: the read-only [`Model`] built from a scenario,
//! the step functions of each role ([`PlantStep`], [`LeaderStep`], [`TopologyStep`],
//! [`AgentStep`]) with the scenario's fault plan applied, the run-folder writer
//! ([`RunWriter`]) and the runtime changes a replay plays ([`Script`]).
//!
//! `cohort-runtime`'s tasks are the only callers of the step functions: every engine (the
//! processes in lockstep or realtime, the in-process one) drives the same tasks, which is
//! why their `trajectory.csv` files are equal byte for byte.

mod csvfile;
mod error;
mod freshness;
mod manager;
mod model;
pub mod numfmt;
mod record;
mod script;
mod step_times;
mod steps;
mod trajectory;

pub use csvfile::WriteError;
pub use error::{Divergence, EngineError};
pub use freshness::{Freshness, Stamped};
pub use manager::{CommandError, RuntimeChange, TopologyCommand, TopologyStep};
pub use model::{Model, Overrides};
pub use record::{Outcome, RunWriter, law_name, summary_skeleton};
// The summary moved to `cohort-runfolder` (shared with the readers); re-exported so that
// `cohort_engine::Summary` and friends keep working.
pub use cohort_runfolder::{FAULT_KINDS, FaultEntry, FinalErrors, Summary, VehicleFinal};
pub use script::{Logged, SILENT, Script, ScriptCheck, ScriptError, quoted, silent_event};
pub use step_times::{Series, StepTimes, Timings, timed};
pub use steps::{
    ActiveTopology, AgentStep, BRAKE_TIME, EXTRA_LEN, Event, FILTER_ACTIVE, FILTER_IDLE,
    FILTER_STOPPED, LeaderStep, PlantStep, all_alive, disabled_input, sense_for,
};
pub use trajectory::{CsvFormatter, WriterTuning};

pub use cohort_agents::Broadcast;
pub use cohort_leader::LeaderSample;
pub use cohort_plant::{Input, State};
