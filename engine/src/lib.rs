//! The pure simulation engine of cohort: the read-only [`Model`] built from a scenario,
//! the role step functions that every process binary wraps ([`PlantRole`],
//! [`LeaderRole`], [`TopologyRole`], [`AgentRole`]) with the scenario's fault plan
//! applied, the run-folder writer ([`RunWriter`]) and the in-process engine
//! ([`run_in_process`]).
//!
//! The in-process engine and the multi-process lockstep runtime call exactly these
//! functions in exactly the same order (see [`run_in_process`]), which is why their
//! `trajectory.csv` files are equal byte for byte.

mod csvfile;
mod error;
mod freshness;
mod manager;
mod model;
pub mod numfmt;
mod record;
mod replay;
mod roles;
mod run;
mod script;
mod trajectory;

pub use csvfile::WriteError;
pub use error::{Divergence, EngineError};
pub use freshness::{Freshness, Stamped};
pub use manager::{CommandError, RuntimeChange, TopologyCommand, TopologyRole};
pub use model::{Model, Overrides};
pub use record::{Outcome, RunWriter, law_name, summary_skeleton};
// The summary moved to `cohort-runfolder` (shared with the readers); re-exported so that
// `cohort_engine::Summary` and friends keep working.
pub use cohort_runfolder::{FAULT_KINDS, FaultEntry, FinalErrors, Summary, VehicleFinal};
pub use replay::{ReplayError, Replayed, replay};
pub use roles::{
    ActiveTopology, AgentRole, BRAKE_TIME, EXTRA_LEN, Event, FILTER_ACTIVE, FILTER_IDLE,
    FILTER_STOPPED, LeaderRole, PlantRole, all_alive, disabled_input, sense_for,
};
pub use run::{
    Options, run_in_process, run_in_process_opts, run_in_process_script, run_in_process_with,
};
pub use script::{SILENT, Script, ScriptError, silent_event};
pub use trajectory::{CsvFormatter, WriterTuning};

pub use cohort_agents::Broadcast;
pub use cohort_leader::LeaderSample;
pub use cohort_plant::{Input, State};
