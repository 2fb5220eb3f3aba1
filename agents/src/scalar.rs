//! The scalar consensus laws of Ch. 3: Example 3.1 (first-order agents, (3.8)) and
//! Example 3.2 (double integrators, (3.20)).
//!
//! A scalar leader sample carries `s0` in `pose[0]`, `ds0/dt` in `vel[0]` and
//! `d2 s0/dt2` in `acc[0]`; the plant state is `[s, ..]` or `[sigma, d, ..]`.

use cohort_plant::{Input, State};

use crate::consensus::sign;
use crate::{Broadcast, Inputs};

/// Ex 3.1: `ds_j/dt = u_j` with `u_j = -e_j(s) - p sign(e_j(s))` (3.8).
/// Stateless; broadcasts `[s, 0, 0, 0]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrderLaw {
    /// Sign gain `p`, must exceed `sup |ds0/dt|`.
    pub p: f64,
}

impl FirstOrderLaw {
    /// `[s, 0, 0, 0]`.
    pub fn broadcast(&self, own: &State) -> Broadcast {
        [own[0], 0.0, 0.0, 0.0]
    }

    /// The command of (3.8) (Ex 3.1).
    pub fn step(&self, inputs: &Inputs) -> Input {
        let s = inputs.own[0];
        let e = inputs.e_j(s, 0, inputs.leader.map(|l| l.sample.pose[0]));
        [-e - self.p * sign(e), 0.0]
    }
}

/// Ex 3.2: `dsigma_j = d_j`, `dd_j = u_j`,
/// `u_j = -e_j(chi) - p sign(e_j(chi)) - k1 d_j` with `chi = k1 sigma + d` (3.20).
/// Stateless; broadcasts `[chi, 0, 0, 0]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoubleIntegratorLaw {
    /// `k1 > 0`: the rate at which `sigma` follows once `chi` agrees.
    pub k1: f64,
    /// Sign gain, must exceed `sup |dchi0/dt| = sup |k1 ds0 + dds0|`.
    pub p: f64,
}

impl DoubleIntegratorLaw {
    /// `chi = k1 sigma + d` (3.20).
    pub fn chi(&self, own: &State) -> f64 {
        self.k1 * own[0] + own[1]
    }

    /// `[chi, 0, 0, 0]`.
    pub fn broadcast(&self, own: &State) -> Broadcast {
        [self.chi(own), 0.0, 0.0, 0.0]
    }

    /// The command of (3.20) (Ex 3.2): `dchi/dt = k1 d + u` then obeys (3.8).
    pub fn step(&self, inputs: &Inputs) -> Input {
        let chi = self.chi(inputs.own);
        let chi0 = inputs
            .leader
            .map(|l| self.k1 * l.sample.pose[0] + l.sample.vel[0]);
        let e = inputs.e_j(chi, 0, chi0);
        [-e - self.p * sign(e) - self.k1 * inputs.own[1], 0.0]
    }
}
