//! The "cascade" distributed law (Thm 4.5-4.7, docs/control-laws.md §6) and its
//! dynamic extension with the analytic `eta'` (Thm 5.1, 5.2, 5.4).

use cohort_plant::{Input, State, chained};

use crate::consensus::SlidingEstimator;
use crate::reference::LeaderChained;
use crate::spec::TorqueSpec;
use crate::torque::TorqueStage;
use crate::{Broadcast, Inputs};

/// Broadcast slot of `q1`.
pub const SLOT_Q1: usize = 0;
/// Broadcast slot of `d1`.
pub const SLOT_D1: usize = 1;
/// Broadcast slot of `d2`.
pub const SLOT_D2: usize = 2;
/// Broadcast slot of the measured `u1 = w` (dynamic plant; 0 for the kinematic one).
pub const SLOT_U1: usize = 3;

/// Cascade law state: the estimators `d1` (of `u10`) and `d2` (of
/// `d20 = u20 + k2 q20 + k3 u10 q30`), (4.27)-(4.28), plus the torque stage if the
/// plant is dynamic.
#[derive(Debug, Clone, PartialEq)]
pub struct CascadeLaw {
    /// Gain on `q2` (4.30).
    pub k2: f64,
    /// Gain on `u1 q3` (4.30).
    pub k3: f64,
    /// Estimator of `u10`, sign gain `p1`.
    pub d1: SlidingEstimator,
    /// Estimator of `d20`, sign gain `p2`.
    pub d2: SlidingEstimator,
    /// Formation offset `(px, py)`.
    pub offset: [f64; 2],
    /// `Some` for the dynamic unicycle.
    pub torque: Option<TorqueStage>,
}

impl CascadeLaw {
    /// Estimators at 0.
    pub fn new(
        k2: f64,
        k3: f64,
        p1: f64,
        p2: f64,
        torque: Option<&TorqueSpec>,
        offset: [f64; 2],
    ) -> Self {
        Self {
            k2,
            k3,
            d1: SlidingEstimator::new(p1),
            d2: SlidingEstimator::new(p2),
            offset,
            torque: torque.map(|t| TorqueStage::new(t, true)),
        }
    }

    fn chained(&self, own: &State) -> [f64; 3] {
        chained::to_chained(own[0], own[1], own[2], self.offset[0], self.offset[1])
    }

    /// `[q1, d1, d2, u1]`, `u1` the measured `w` for the dynamic plant (neighbours
    /// differentiate `e_j(q1)` with it) and 0 for the kinematic plant, whose commanded
    /// `u1` would depend on the neighbours' data.
    pub fn broadcast(&self, own: &State) -> Broadcast {
        let q = self.chained(own);
        let u1 = if self.torque.is_some() { own[4] } else { 0.0 };
        [q[0], self.d1.value, self.d2.value, u1]
    }

    /// One tick: (4.25)-(4.31) give `u` (kinematic) or the desired `eta` (dynamic,
    /// then the torque law of Ch. 5); then `d1`, `d2` advance by Euler over `dt`.
    pub fn step(&mut self, inputs: &Inputs) -> Input {
        let (k2, k3) = (self.k2, self.k3);
        let q = self.chained(inputs.own);
        let lead = inputs.leader.map(|l| LeaderChained::from_sample(l.sample));
        // (4.25)-(4.26): heading consensus plus the estimate of the leader's turn rate.
        let e_q1 = inputs.e_j(q[0], SLOT_Q1, lead.map(|c| c.q[0]));
        let u1 = -e_q1 + self.d1.value;
        // (4.30)-(4.31); in the dynamic case this u1 is eta1, a function of states only.
        let u2 = -k2 * q[1] - k3 * u1 * q[2] + self.d2.value;
        // (4.27)-(4.28), with "+ p sign" as in (3.8).
        let e_d1 = inputs.e_j(self.d1.value, SLOT_D1, lead.map(|c| c.u1));
        let dd1 = self.d1.rate(e_d1);
        let d20 = lead.map(|c| c.u2 + k2 * c.q[1] + k3 * c.u1 * c.q[2]);
        let e_d2 = inputs.e_j(self.d2.value, SLOT_D2, d20);
        let dd2 = self.d2.rate(e_d2);

        let command = match self.torque.as_mut() {
            None => chained::from_chained_velocity(u1, u2, q[2]),
            Some(stage) => {
                let own = inputs.own;
                let [mu1, mu2] = chained::to_chained_velocity(own[3], own[4], q[2]);
                // Analytic eta' (docs/control-laws.md §8.2): d/dt e_j(q1) = e_j(u1) with
                // the measured u1 of everybody (dq1 = w), the leader's being u10.
                let e_u1 = inputs.e_j(mu1, SLOT_U1, lead.map(|c| c.u1));
                let eta1_dot = -e_u1 + dd1;
                // d/dt of (4.30) with dq2 = u2, dq3 = q2 u1 (measured).
                let eta2_dot = -k2 * mu2 - k3 * (eta1_dot * q[2] + u1 * q[1] * mu1) + dd2;
                stage.command(q, [mu1, mu2], [u1, u2], [eta1_dot, eta2_dot], inputs.dt)
            }
        };
        self.d1.advance(dd1, inputs.dt);
        self.d2.advance(dd2, inputs.dt);
        command
    }
}
