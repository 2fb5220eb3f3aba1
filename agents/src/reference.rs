//! The leader's chained-form values (docs/control-laws.md §3, (4.12)-(4.14)) and
//! their time derivatives, shared by the vehicle laws and by [`crate::rate_demands`].

use cohort_leader::LeaderSample;
use cohort_plant::chained;

/// The leader in chained coordinates: `q0 = chained(x0, y0, th0)` with zero offset,
/// `u10 = w0`, `u20 = v0 - q30 w0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderChained {
    /// `(q10, q20, q30)`.
    pub q: [f64; 3],
    /// `u10 = w0`.
    pub u1: f64,
    /// `u20 = v0 - q30 w0`.
    pub u2: f64,
}

/// Time derivatives of the leader's chained values, from pose, velocity and acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderChainedRates {
    /// `(dq10, dq20, dq30) = (u10, u20, q20 u10)`.
    pub dq: [f64; 3],
    /// `(du10, du20) = (dw0, dv0 - q20 w0^2 - q30 dw0)`.
    pub du: [f64; 2],
}

impl LeaderChained {
    /// Transform a leader sample, (4.12)-(4.14) with offset `(0, 0)`.
    pub fn from_sample(sample: &LeaderSample) -> Self {
        let [x0, y0, th0] = sample.pose;
        let [v0, w0] = sample.vel;
        let q = chained::to_chained(x0, y0, th0, 0.0, 0.0);
        let [u1, u2] = chained::to_chained_velocity(v0, w0, q[2]);
        Self { q, u1, u2 }
    }

    /// The derivatives of the chained values: the chained kinematics `dq1 = u1`,
    /// `dq2 = u2`, `dq3 = q2 u1`, and `u20 = v0 - q30 w0` differentiated with
    /// `dq30 = q20 w0`.
    pub fn rates(&self, sample: &LeaderSample) -> LeaderChainedRates {
        let [dv0, dw0] = sample.acc;
        let w0 = self.u1;
        let [_, q20, q30] = self.q;
        LeaderChainedRates {
            dq: [self.u1, self.u2, q20 * self.u1],
            du: [dw0, dv0 - q20 * w0 * w0 - q30 * dw0],
        }
    }
}
