//! The leader's sample at one instant: pose, velocities and their derivatives.

use serde::{Deserialize, Serialize};

/// The leader at time `t`: pose `[x0, y0, th0]`, velocities `[v0, w0]` and their time
/// derivatives `[dv0, dw0]`.
///
/// A scalar leader (Ch. 3) uses `pose[0] = s0`, `vel[0] = ds0/dt`, `acc[0] = d2 s0/dt2`
/// and zeros elsewhere; read it with [`LeaderSample::s`], [`LeaderSample::ds`],
/// [`LeaderSample::dds`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LeaderSample {
    pub t: f64,
    pub pose: [f64; 3],
    pub vel: [f64; 2],
    pub acc: [f64; 2],
}

impl LeaderSample {
    /// A scalar leader's sample: `s0` and its first two derivatives.
    pub fn scalar(t: f64, s: f64, ds: f64, dds: f64) -> LeaderSample {
        LeaderSample {
            t,
            pose: [s, 0.0, 0.0],
            vel: [ds, 0.0],
            acc: [dds, 0.0],
        }
    }

    /// Scalar leader value `s0` (Ex. 3.1's `s0`, Ex. 3.2's `sigma0`).
    pub fn s(&self) -> f64 {
        self.pose[0]
    }

    /// `ds0/dt` (Ex. 3.2's `d0`).
    pub fn ds(&self) -> f64 {
        self.vel[0]
    }

    /// `d2 s0 / dt2`.
    pub fn dds(&self) -> f64 {
        self.acc[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_accessors() {
        let s = LeaderSample::scalar(1.0, 2.0, 3.0, 4.0);
        assert_eq!((s.t, s.s(), s.ds(), s.dds()), (1.0, 2.0, 3.0, 4.0));
        assert_eq!(s.pose[1..], [0.0, 0.0]);
        assert_eq!((s.vel[1], s.acc[1]), (0.0, 0.0));
        assert_eq!(LeaderSample::default().s(), 0.0);
    }
}
