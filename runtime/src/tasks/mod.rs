//! The five roles as tasks, each written once for every engine: [`plant`], [`agent`],
//! [`leader`], [`topology`] (the topology manager) and [`recorder`]. Each is a struct
//! built from the model and its ports, with [`crate::task::Task`]'s phases.

pub mod agent;
pub mod leader;
pub mod plant;
pub mod recorder;
pub mod topology;

pub use agent::AgentTask;
pub use leader::LeaderTask;
pub use plant::PlantTask;
pub use recorder::{RecorderSetup, RecorderTask};
pub use topology::TopologyTask;
