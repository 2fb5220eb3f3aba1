//! Consensus primitives of Ch. 2-3: the sign function, the local disagreement
//! `e_j(s)` and the sliding-mode estimator (3.8) that every distributed law builds on.

/// The sign function with `sign(0) = 0` (and `sign(NaN) = 0`).
///
/// `f64::signum` returns 1 at 0, which would keep a converged estimator chattering
/// even when its disagreement is exactly zero; the thesis's `sgn` is 0 there.
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Boundary-layer approximation of [`sign`] used by the robust torque law (Thm 5.2):
/// `clamp(x / phi, -1, 1)`; `phi <= 0` (or non-finite) means the pure sign.
pub fn saturate(x: f64, phi: f64) -> f64 {
    if phi > 0.0 && phi.is_finite() {
        // Constant, ordered bounds: clamp cannot panic here.
        (x / phi).clamp(-1.0, 1.0)
    } else {
        sign(x)
    }
}

/// Local disagreement of follower `j`, docs/control-laws.md §1 (Ch. 2):
/// `e_j(s) = sum_i a_ji (s_j - s_i) + b_j (s_j - s0)`.
///
/// `neighbours` yields `(a_ji, s_i)` and must be in ascending sender id; the leader term
/// `(b_j, s0)` is added last. The summation order is fixed on purpose: floating-point
/// addition is not associative, and the multi-process run must reproduce the in-process
/// run bit for bit.
pub fn disagreement(
    own: f64,
    neighbours: impl Iterator<Item = (f64, f64)>,
    leader: Option<(f64, f64)>,
) -> f64 {
    let mut e = 0.0;
    for (weight, value) in neighbours {
        e += weight * (own - value);
    }
    if let Some((weight, value)) = leader {
        e += weight * (own - value);
    }
    e
}

/// Scalar sliding-mode estimator (3.8): `ds/dt = -e(s) - p sign(e(s))`, advanced by
/// forward Euler over the control period (docs/control-laws.md §10).
///
/// Used for the cascade law's `d1`, `d2` (4.27)-(4.28) and the novel law's `zeta1`
/// (4.55). It starts at 0 (docs/scenarios.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingEstimator {
    /// Current estimate.
    pub value: f64,
    /// Sign gain `p`; must exceed the leader value's rate (see `rate_demands`).
    pub p: f64,
}

impl SlidingEstimator {
    /// An estimator at 0 with sign gain `p`.
    pub fn new(p: f64) -> Self {
        Self { value: 0.0, p }
    }

    /// Right-hand side of (3.8) for the disagreement `e` of this estimator.
    pub fn rate(&self, e: f64) -> f64 {
        -e - self.p * sign(e)
    }

    /// (3.8) with the sign replaced by [`saturate`]`(e, layer)`: the boundary-layer
    /// variant (docs/control-laws.md §7.1). `layer = 0` is [`Self::rate`] bit for bit.
    pub fn rate_layered(&self, e: f64, layer: f64) -> f64 {
        -e - self.p * saturate(e, layer)
    }

    /// Forward-Euler step of (3.8) with a rate computed by [`Self::rate`].
    pub fn advance(&mut self, rate: f64, dt: f64) {
        self.value += dt * rate;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sign_is_zero_at_zero() {
        assert_eq!(sign(0.0), 0.0);
        assert_eq!(sign(-0.0), 0.0);
        assert_eq!(sign(1e-300), 1.0);
        assert_eq!(sign(-3.0), -1.0);
        assert_eq!(sign(f64::NAN), 0.0);
    }

    #[test]
    fn saturate_is_sign_without_layer() {
        assert_eq!(saturate(0.01, 0.0), 1.0);
        assert_eq!(saturate(0.0, 0.0), 0.0);
        assert_eq!(saturate(0.25, 0.5), 0.5);
        assert_eq!(saturate(-5.0, 0.1), -1.0);
    }

    #[test]
    fn disagreement_on_numbers() {
        // a = (1, 0.5) from values (2, -1), b = 2 with s0 = 0.5; own 1.
        let e = disagreement(1.0, [(1.0, 2.0), (0.5, -1.0)].into_iter(), Some((2.0, 0.5)));
        assert_eq!(e, -1.0 + 1.0 + 1.0);
        assert_eq!(disagreement(3.0, std::iter::empty(), None), 0.0);
    }

    #[test]
    fn disagreement_sums_neighbours_in_order_then_leader() {
        // Terms 1e16, 1, -1e16: left to right (1e16 + 1) rounds to 1e16, so the sum is
        // 0; any other grouping gives 1. The leader term must come last.
        let e = disagreement(
            0.0,
            [(1.0, -1e16), (1.0, -1.0)].into_iter(),
            Some((1.0, 1e16)),
        );
        assert_eq!(e, 0.0);
        // Neighbour order is the caller's (ascending sender id), not re-sorted.
        let e = disagreement(
            0.0,
            [(1.0, -1e16), (1.0, 1e16), (1.0, -1.0)].into_iter(),
            None,
        );
        assert_eq!(e, 1.0);
        let e = disagreement(
            0.0,
            [(1.0, -1e16), (1.0, -1.0), (1.0, 1e16)].into_iter(),
            None,
        );
        assert_eq!(e, 0.0);
    }

    #[test]
    fn estimator_euler_step() {
        let mut d = SlidingEstimator::new(2.0);
        let r = d.rate(0.5);
        assert_eq!(r, -2.5);
        d.advance(r, 0.1);
        assert_eq!(d.value, -0.25);
        assert_eq!(d.rate(0.0), 0.0);
    }

    #[test]
    fn layered_rate_is_linear_inside_the_layer_and_sign_outside() {
        let d = SlidingEstimator::new(2.0);
        for e in [-3.0, -0.2, 0.0, 1e-9, 0.7] {
            assert_eq!(d.rate_layered(e, 0.0).to_bits(), d.rate(e).to_bits());
        }
        // Inside |e| < 0.5: -e - p e / 0.5 = -5 e.
        assert_eq!(d.rate_layered(0.25, 0.5), -0.25 - 1.0);
        assert_eq!(d.rate_layered(-0.1, 0.5), 0.1 + 0.4);
        // Outside: the pure sign.
        assert_eq!(d.rate_layered(3.0, 0.5), d.rate(3.0));
    }
}
