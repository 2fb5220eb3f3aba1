//! `cohort-agents`: the control laws of Chen (2014) as pure state machines.
//!
//! Every law of `docs/control-laws.md` is a state struct with a `broadcast` (from the own
//! tick-`k` state only) and a `step` (the command; then forward-Euler updates of the
//! estimator, filter and adaptive states), wrapped by [`Agent`]:
//!
//! * Ch. 3: [`FirstOrderLaw`] (Ex 3.1, (3.8)), [`DoubleIntegratorLaw`] (Ex 3.2, (3.20));
//! * Ch. 4: [`SingleVehicleLaw`] (Thm 4.4), [`CascadeLaw`] (Thm 4.5-4.7),
//!   [`NovelLaw`] (Thm 4.8-4.10);
//! * Ch. 5: the [`TorqueStage`] behind the vehicle laws: exact (Thm 5.1), robust
//!   (Thm 5.2), adaptive (Thm 5.3) torque, with the analytic `eta'` or the
//!   [`CommandFilter`].
//!
//! * beyond the thesis: [`LookAheadLaw`], first-order consensus tracking of a point
//!   ahead of the axle (docs/control-laws.md §14), smooth enough for a car's steering;
//! * Collision avoidance: the decentralised sampled-data barrier filter of [`safety`].
//!
//! No IPC, no I/O, no randomness: the engine and the agent processes call the same
//! functions in the same order, which makes their runs equal bit for bit.

mod agent;
mod cascade;
mod consensus;
mod lookahead;
mod novel;
mod rates;
mod reference;
pub mod safety;
mod scalar;
mod single;
mod spec;
mod torque;

use cohort_leader::LeaderSample;
use cohort_plant::State;

pub use agent::{Agent, Law};
pub use cascade::CascadeLaw;
pub use consensus::{SlidingEstimator, disagreement, saturate, sign};
pub use lookahead::LookAheadLaw;
pub use novel::NovelLaw;
pub use rates::{RateDemand, rate_demands};
pub use reference::{LeaderChained, LeaderChainedRates};
pub use scalar::{DoubleIntegratorLaw, FirstOrderLaw};
pub use single::SingleVehicleLaw;
pub use spec::{DEFAULT_FILTER_WF, EtaDerivative, LawSpec, SpecError, TorqueLaw, TorqueSpec};
pub use torque::{CommandFilter, Diagnostics, TorqueController, TorqueStage};

/// Number of values every agent broadcasts per tick.
pub const BROADCAST_LEN: usize = 4;

/// One agent's broadcast (slot meanings: [`Agent::broadcast`]).
pub type Broadcast = [f64; BROADCAST_LEN];

/// A link in force: follower `j` receives neighbour `i`'s broadcast with weight `a_ji`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// `a_ji > 0`.
    pub weight: f64,
    /// `i`'s broadcast of this tick.
    pub values: Broadcast,
}

/// The leader link in force: weight `b_j > 0` and the leader's sample at `t_k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderLink<'a> {
    /// `b_j > 0`.
    pub weight: f64,
    /// The leader at `t_k`.
    pub sample: &'a LeaderSample,
}

/// Everything an agent sees at tick `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs<'a> {
    /// This vehicle's measured state at `t_k`.
    pub own: &'a State,
    /// `Some` iff `b_j > 0` in the topology in force.
    pub leader: Option<LeaderLink<'a>>,
    /// Links in force, ascending sender id.
    pub neighbours: &'a [Neighbour],
    /// Control period.
    pub dt: f64,
}

impl Inputs<'_> {
    /// `e_j` of the quantity in broadcast slot `slot` (see [`disagreement`]); the leader
    /// term is present iff the link is and `leader_value` (the leader's value of the
    /// quantity, computed from the link's sample) is given.
    pub(crate) fn e_j(&self, own: f64, slot: usize, leader_value: Option<f64>) -> f64 {
        let leader = self.leader.zip(leader_value).map(|(l, v)| (l.weight, v));
        disagreement(
            own,
            self.neighbours.iter().map(|n| (n.weight, n.values[slot])),
            leader,
        )
    }
}
