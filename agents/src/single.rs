//! Thm 4.4: tracking control of one kinematic vehicle that knows the whole leader
//! reference (no consensus; a baseline for the distributed laws).

use cohort_plant::{Input, State, chained};

use crate::reference::LeaderChained;
use crate::{Broadcast, Inputs};

/// Thm 4.4: `u1 = u10 - k1 (q1 - q10)`,
/// `u2 = u20 - k2 (q2 - q20) - k3 u10 (q3 - q30)`. Stateless.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingleVehicleLaw {
    /// Heading gain.
    pub k1: f64,
    /// `q2` gain.
    pub k2: f64,
    /// `q3` gain (acts through the leader's turn rate `u10`).
    pub k3: f64,
    /// Formation offset `(px, py)`.
    pub offset: [f64; 2],
}

impl SingleVehicleLaw {
    /// The vehicle's chained state (4.12)-(4.14).
    pub fn chained(&self, own: &State) -> [f64; 3] {
        chained::to_chained(own[0], own[1], own[2], self.offset[0], self.offset[1])
    }

    /// `[q1, q2, q3, 0]` (informative only; nobody consumes it).
    pub fn broadcast(&self, own: &State) -> Broadcast {
        let q = self.chained(own);
        [q[0], q[1], q[2], 0.0]
    }

    /// `(v, w)` of Thm 4.4. Without the leader link the law has no reference; it then
    /// commands `u = 0` (stand still) instead of guessing.
    pub fn step(&self, inputs: &Inputs) -> Input {
        let Some(link) = inputs.leader else {
            return [0.0, 0.0];
        };
        let lead = LeaderChained::from_sample(link.sample);
        let q = self.chained(inputs.own);
        let u1 = lead.u1 - self.k1 * (q[0] - lead.q[0]);
        let u2 = lead.u2 - self.k2 * (q[1] - lead.q[1]) - self.k3 * lead.u1 * (q[2] - lead.q[2]);
        chained::from_chained_velocity(u1, u2, q[2])
    }
}
