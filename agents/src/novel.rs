//! The "novel" distributed law (Thm 4.8-4.10, docs/control-laws.md §7) and its
//! dynamic extension behind the command filter (Thm 5.3).
//!
//! `boundary_layer > 0` replaces both sign terms (the `zeta1` estimator's and the `z2`
//! consensus's) by `sat(s / boundary_layer)`: a continuous law that a steering actuator
//! can follow, at the price of ultimate boundedness instead of finite-time sliding
//! (docs/control-laws.md §7.1). `0` is the thesis's pure sign, bit for bit.

use cohort_plant::{Input, State, chained};

use crate::consensus::{SlidingEstimator, saturate};
use crate::reference::LeaderChained;
use crate::spec::TorqueSpec;
use crate::torque::TorqueStage;
use crate::{Broadcast, Inputs};

/// Broadcast slot of `zeta1`.
pub const SLOT_ZETA1: usize = 0;
/// Broadcast slot of `z2`.
pub const SLOT_Z2: usize = 1;

/// Novel law state: the estimator `zeta1` of `zeta10 = u10 + alpha1 z10` (4.55), plus
/// the torque stage if the plant is dynamic.
#[derive(Debug, Clone, PartialEq)]
pub struct NovelLaw {
    /// Heading gain (4.53).
    pub alpha1: f64,
    /// Change-of-variables gain (4.42).
    pub ku: f64,
    /// Estimator of `zeta10`, sign gain `rho1`.
    pub zeta1: SlidingEstimator,
    /// Sign gain of the `z2` consensus (4.56).
    pub rho2: f64,
    /// Width of the boundary layer on both sign terms; 0 = the pure sign.
    pub boundary_layer: f64,
    /// Formation offset `(px, py)`.
    pub offset: [f64; 2],
    /// `Some` for the dynamic unicycle.
    pub torque: Option<TorqueStage>,
}

impl NovelLaw {
    /// `zeta1` at 0; `gains` = `[alpha1, ku, rho1, rho2, boundary_layer]`.
    pub fn new(gains: [f64; 5], torque: Option<&TorqueSpec>, offset: [f64; 2]) -> Self {
        let [alpha1, ku, rho1, rho2, boundary_layer] = gains;
        Self {
            alpha1,
            ku,
            zeta1: SlidingEstimator::new(rho1),
            rho2,
            boundary_layer,
            offset,
            torque: torque.map(|t| TorqueStage::new(t, false)),
        }
    }

    /// Chained state and the own `u1` (= `eta1` on the dynamic plant) and `z2`:
    /// `u1 = -alpha1 z1 + zeta1` (4.53-4.54), `z2 = q2 + ku u1 z3` (4.42). Functions of
    /// the own states only, so they can be broadcast.
    fn own_values(&self, own: &State) -> ([f64; 3], f64, f64) {
        let q = chained::to_chained(own[0], own[1], own[2], self.offset[0], self.offset[1]);
        let u1 = -self.alpha1 * q[0] + self.zeta1.value;
        let z2 = q[1] + self.ku * u1 * q[2];
        (q, u1, z2)
    }

    /// `[zeta1, z2, 0, 0]`.
    pub fn broadcast(&self, own: &State) -> Broadcast {
        let (_, _, z2) = self.own_values(own);
        [self.zeta1.value, z2, 0.0, 0.0]
    }

    /// One tick: (4.53)-(4.57) give `u` (kinematic) or the desired `eta` (dynamic, then
    /// the command filter and the torque law); then `zeta1` advances by Euler.
    pub fn step(&mut self, inputs: &Inputs) -> Input {
        let (alpha1, ku) = (self.alpha1, self.ku);
        let (q, u1, z2) = self.own_values(inputs.own);
        let z3 = q[2];
        let lead = inputs.leader.map(|l| LeaderChained::from_sample(l.sample));
        // (4.55): zeta10 = u10 + alpha1 z10.
        let e_zeta = inputs.e_j(
            self.zeta1.value,
            SLOT_ZETA1,
            lead.map(|c| c.u1 + alpha1 * c.q[0]),
        );
        let layer = self.boundary_layer;
        let dzeta1 = self.zeta1.rate_layered(e_zeta, layer);
        // du1 = -alpha1 dz1 + dzeta1 with dz1 = u1 (the own u1, eta1 when dynamic), and
        // dz3 = q2 u1 written in z: these cancel the drift of z2 in (4.56).
        let du1 = -alpha1 * u1 + dzeta1;
        let dz3 = -ku * u1 * u1 * z3 + u1 * z2;
        // (4.56)-(4.57): z20 = q20 + ku u10 z30; the last term is ku (du1 z3 + u1 dz3)
        // (the OCR lost the dots).
        let e_z2 = inputs.e_j(z2, SLOT_Z2, lead.map(|c| c.q[1] + ku * c.u1 * c.q[2]));
        let u2 = -e_z2 - self.rho2 * saturate(e_z2, layer) - ku * (du1 * z3 + u1 * dz3);

        let command = match self.torque.as_mut() {
            None => chained::from_chained_velocity(u1, u2, z3),
            Some(stage) => {
                let own = inputs.own;
                let measured = chained::to_chained_velocity(own[3], own[4], z3);
                // eta' has impulses (sign terms): the stage always filters, the
                // analytic argument is unused.
                stage.command(q, measured, [u1, u2], [0.0, 0.0], inputs.dt)
            }
        };
        self.zeta1.advance(dzeta1, inputs.dt);
        command
    }
}
