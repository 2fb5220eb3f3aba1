//! The pure simulation engine of cohort: the read-only [`Model`] built from a scenario,
//! the role step functions that every process binary wraps ([`PlantRole`],
//! [`LeaderRole`], [`TopologyRole`], [`AgentRole`]), the run-folder writer
//! ([`RunWriter`]) and the in-process engine ([`run_in_process`]).
//!
//! The in-process engine and the multi-process lockstep runtime call exactly these
//! functions in exactly the same order (see [`run_in_process`]), which is why their
//! `trajectory.csv` files are equal byte for byte.

mod error;
mod model;
mod record;
mod roles;
mod run;

pub use error::{Divergence, EngineError};
pub use model::{Model, Overrides};
pub use record::{FinalErrors, Outcome, RunWriter, Summary, VehicleFinal};
pub use roles::{ActiveTopology, AgentRole, Event, LeaderRole, PlantRole, TopologyRole, EXTRA_LEN};
pub use run::run_in_process;

pub use cohort_agents::Broadcast;
pub use cohort_leader::LeaderSample;
pub use cohort_plant::{Input, State};
