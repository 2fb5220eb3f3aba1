//! The leader rates that the sign gains must exceed (the sliding-mode conditions of
//! (3.8), Thm 4.5-4.10), evaluated at one leader sample; scenario validation maximises
//! them over the horizon.

use cohort_leader::LeaderSample;

use crate::reference::LeaderChained;
use crate::spec::LawSpec;

/// One sliding-mode condition: `value` (the gain) must exceed `demand` (the
/// instantaneous `|d(leader value)/dt|`).
#[derive(Debug, Clone, PartialEq)]
pub struct RateDemand {
    /// Gain name (`"p"`, `"p1"`, `"p2"`, `"rho1"`, `"rho2"`).
    pub gain: &'static str,
    /// The gain's value.
    pub value: f64,
    /// The leader rate it must beat at this sample.
    pub demand: f64,
    /// Which rate.
    pub why: &'static str,
}

/// The rates each sign gain of `spec` must exceed at `leader` (empty for Thm 4.4).
///
/// * FirstOrder (3.8): `p > |ds0/dt|`.
/// * DoubleIntegrator (3.20): `p > |dchi0/dt| = |k1 ds0 + dds0|`.
/// * Cascade (4.27)-(4.28): `p1 > |du10/dt| = |dw0|`, `p2 > |dd20/dt|` with
///   `d20 = u20 + k2 q20 + k3 u10 q30`.
/// * Novel (4.55)-(4.56): `rho1 > |dzeta10/dt| = |dw0 + alpha1 w0|`, `rho2 > |dz20/dt|`
///   with `z20 = q20 + ku u10 q30`.
pub fn rate_demands(spec: &LawSpec, leader: &LeaderSample) -> Vec<RateDemand> {
    match *spec {
        LawSpec::FirstOrder { p } => vec![RateDemand {
            gain: "p",
            value: p,
            demand: leader.vel[0].abs(),
            why: "|ds0/dt| (3.8)",
        }],
        LawSpec::DoubleIntegrator { k1, p } => vec![RateDemand {
            gain: "p",
            value: p,
            demand: (k1 * leader.vel[0] + leader.acc[0]).abs(),
            why: "|dchi0/dt| = |k1 ds0 + dds0| (3.20)",
        }],
        LawSpec::SingleVehicle { .. } | LawSpec::LookAhead { .. } => Vec::new(),
        LawSpec::Cascade { k2, k3, p1, p2, .. } => {
            let c = LeaderChained::from_sample(leader);
            let r = c.rates(leader);
            // d/dt (u20 + k2 q20 + k3 u10 q30)
            let dd20 = r.du[1] + k2 * r.dq[1] + k3 * (r.du[0] * c.q[2] + c.u1 * r.dq[2]);
            vec![
                RateDemand {
                    gain: "p1",
                    value: p1,
                    demand: r.du[0].abs(),
                    why: "|du10/dt| = |dw0/dt| (4.27)",
                },
                RateDemand {
                    gain: "p2",
                    value: p2,
                    demand: dd20.abs(),
                    why: "|dd20/dt|, d20 = u20 + k2 q20 + k3 u10 q30 (4.28)",
                },
            ]
        }
        LawSpec::Novel {
            alpha1,
            ku,
            rho1,
            rho2,
            ..
        } => {
            let c = LeaderChained::from_sample(leader);
            let r = c.rates(leader);
            // d/dt (q20 + ku u10 q30)
            let dz20 = r.dq[1] + ku * (r.du[0] * c.q[2] + c.u1 * r.dq[2]);
            vec![
                RateDemand {
                    gain: "rho1",
                    value: rho1,
                    demand: (r.du[0] + alpha1 * r.dq[0]).abs(),
                    why: "|dzeta10/dt| = |dw0/dt + alpha1 w0| (4.55)",
                },
                RateDemand {
                    gain: "rho2",
                    value: rho2,
                    demand: dz20.abs(),
                    why: "|dz20/dt|, z20 = q20 + ku u10 q30 (4.56)",
                },
            ]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A leader on a circle of radius `r` about `(cx, cy)` with a varying turn rate
    /// `phi = 0.5 t + 0.3 sin t`: `v = r phi'`, `w = phi'`, both with derivatives.
    fn wobbly(t: f64) -> LeaderSample {
        let (r, cx, cy) = (2.0, 0.7, -0.4);
        let phi = 0.5 * t + 0.3 * t.sin();
        let w = 0.5 + 0.3 * t.cos();
        let dw = -0.3 * t.sin();
        LeaderSample {
            t,
            pose: [cx + r * phi.sin(), cy - r * phi.cos(), phi],
            vel: [r * w, w],
            acc: [r * dw, dw],
        }
    }

    fn cascade(k2: f64, k3: f64) -> LawSpec {
        LawSpec::Cascade {
            k2,
            k3,
            p1: 1.0,
            p2: 2.0,
            torque: None,
        }
    }

    fn novel(alpha1: f64, ku: f64) -> LawSpec {
        LawSpec::Novel {
            alpha1,
            ku,
            rho1: 1.0,
            rho2: 2.0,
            boundary_layer: 0.0,
            torque: None,
        }
    }

    #[test]
    fn circle_demands() {
        // Circle: q20 = 0, q30 = 2, u20 = 0, everything constant but zeta10 (a ramp).
        let s = LeaderSample {
            t: 1.0,
            pose: [2.0 * 0.5f64.sin(), -2.0 * 0.5f64.cos(), 0.5],
            vel: [1.0, 0.5],
            acc: [0.0, 0.0],
        };
        let c = rate_demands(&cascade(3.0, 9.0), &s);
        assert_eq!((c[0].gain, c[1].gain), ("p1", "p2"));
        assert!(
            c[0].demand.abs() < 1e-15 && c[1].demand.abs() < 1e-12,
            "{c:?}"
        );
        assert_eq!(c[1].value, 2.0);
        let n = rate_demands(&novel(2.0, 4.0), &s);
        assert!(
            (n[0].demand - 1.0).abs() < 1e-15 && n[1].demand < 1e-12,
            "{n:?}"
        );
        assert!(
            rate_demands(
                &LawSpec::SingleVehicle {
                    k1: 1.0,
                    k2: 1.0,
                    k3: 1.0
                },
                &s
            )
            .is_empty()
        );
    }

    #[test]
    fn scalar_demands() {
        let s = LeaderSample {
            t: 0.0,
            pose: [1.0, 0.0, 0.0],
            vel: [-0.5, 0.0],
            acc: [-1.0, 0.0],
        };
        assert_eq!(
            rate_demands(&LawSpec::FirstOrder { p: 1.5 }, &s)[0].demand,
            0.5
        );
        let d = rate_demands(&LawSpec::DoubleIntegrator { k1: 2.0, p: 2.0 }, &s);
        assert_eq!(d[0].demand, 2.0);
    }

    #[test]
    fn chained_demands_match_finite_differences() {
        let (k2, k3, alpha1, ku) = (3.0, 9.0, 2.0, 4.0);
        let d20 = |t: f64| {
            let c = LeaderChained::from_sample(&wobbly(t));
            c.u2 + k2 * c.q[1] + k3 * c.u1 * c.q[2]
        };
        let zeta10 = |t: f64| {
            let c = LeaderChained::from_sample(&wobbly(t));
            c.u1 + alpha1 * c.q[0]
        };
        let z20 = |t: f64| {
            let c = LeaderChained::from_sample(&wobbly(t));
            c.q[1] + ku * c.u1 * c.q[2]
        };
        let u10 = |t: f64| LeaderChained::from_sample(&wobbly(t)).u1;
        let h = 1e-5;
        let fd = |f: &dyn Fn(f64) -> f64, t: f64| ((f(t + h) - f(t - h)) / (2.0 * h)).abs();
        for i in 0..50 {
            let t = 0.37 * i as f64;
            let c = rate_demands(&cascade(k2, k3), &wobbly(t));
            let n = rate_demands(&novel(alpha1, ku), &wobbly(t));
            let pairs = [
                (c[0].demand, fd(&u10, t)),
                (c[1].demand, fd(&d20, t)),
                (n[0].demand, fd(&zeta10, t)),
                (n[1].demand, fd(&z20, t)),
            ];
            for (k, (analytic, numeric)) in pairs.into_iter().enumerate() {
                assert!(
                    (analytic - numeric).abs() < 1e-6 * (1.0 + numeric),
                    "t {t}, demand {k}: {analytic} vs {numeric}"
                );
            }
        }
    }
}
