//! Communication graphs of cohort: edges, the matrices `L`, `B`, `H` of thesis Ch. 2,
//! spanning-tree checks, the switching schedules of thesis section 5.5, and fault plans
//! (link outages, vehicle loss, random failures, lossy links).
//!
//! Pure math, no IPC. Followers are numbered `1..=m`, the virtual leader is `0`, and an
//! edge `j <- i` with weight `a_ji` means follower `j` receives from `i`
//! (`docs/control-laws.md` §1).

mod connectivity;
mod edge;
mod error;
mod faults;
mod graph;
mod report;
mod schedule;

pub use connectivity::{
    ConnectivityError, MAX_SAMPLES, WindowFailure, first_window_without_spanning_tree,
    union_has_spanning_tree,
};
pub use edge::{Edge, parse_edge};
pub use error::GraphError;
pub use faults::{
    FaultError, FaultPlan, FaultTarget, FaultTimeline, Link, LinkDown, LinkLoss, LinkOutages,
    LossModel, LossyLink, MAX_DELAY_TICKS, OnDisable, OnVehicleLoss, Outage, RandomFailures,
    TimedFault, dropped, exponential, loss_uniform, parse_link, random_outages,
    unreachable_in_masks,
};
pub use graph::Graph;
pub use nalgebra::{Complex, DMatrix};
pub use report::GraphReport;
pub use schedule::{Interval, Schedule, ScheduleError};

/// Largest number of followers a graph may have (the fixed size of the IPC messages).
pub const MAX_VEHICLES: usize = 64;
