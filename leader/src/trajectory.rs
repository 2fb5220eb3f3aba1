//! The reference trajectories a virtual leader can follow, all closed-form in `t`.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use serde::{Deserialize, Serialize};

use crate::curve::{self, Derivatives};
use crate::{LeaderSample, TrajectoryError};

/// Turn rates below this (rad/s) count as "not turning" in
/// [`Trajectory::persistently_turning`].
pub const TURN_RATE_EPS: f64 = 1e-9;

/// A virtual leader's trajectory. Planar ones give `(x0, y0, th0, v0, w0)` of a
/// unicycle (4.1) driving forward (`v0 >= 0`); [`Trajectory::Harmonic`] is a scalar
/// leader for Ch. 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Trajectory {
    /// Thesis Sections 4.5 and 4.7: `(cx + r sin wt, cy - r cos wt, wt)`,
    /// `v0 = r w`, `w0 = w` (the thesis uses `r = 2`, `w = 0.5`). Counter-clockwise for
    /// `omega > 0`. For `omega < 0` the leader drives forward clockwise along the same
    /// points: `th0 = wt + pi`, `v0 = r |w|`, `w0 = w`.
    Circle {
        center: [f64; 2],
        radius: f64,
        omega: f64,
    },
    /// Straight line from `start` at constant `heading` and `speed`; `w0 = 0`, so the
    /// chained-form laws cannot steer `q3` (docs/control-laws.md §3).
    Line {
        start: [f64; 2],
        heading: f64,
        speed: f64,
    },
    /// Lemniscate of Gerono (project addition): `x = cx + a sin wt`,
    /// `y = cy + b sin 2wt`, heading along the tangent, kept continuous.
    FigureEight {
        center: [f64; 2],
        a: f64,
        b: f64,
        omega: f64,
    },
    /// Sine wave along x (project addition): `x = xs + speed t`,
    /// `y = ys + amplitude sin wt`, heading `atan(dy/dx)` in `(-pi/2, pi/2)`.
    Sinusoid {
        start: [f64; 2],
        speed: f64,
        amplitude: f64,
        omega: f64,
    },
    /// Scalar leader of Ch. 3: `s0 = a_sin sin wt + a_cos cos wt`. Ex. 3.1 is
    /// `a_sin = 1, w = 1` (`s0 = sin t`); Ex. 3.2 is `a_cos = 1, w = 1`, whose
    /// `(s0, ds0/dt) = (cos t, -sin t)` is `(sigma0, d0)`.
    Harmonic { a_sin: f64, a_cos: f64, omega: f64 },
}

impl Trajectory {
    /// The thesis's circle leader (Sections 4.5, 4.7): radius 2 about the origin at
    /// 0.5 rad/s, so `v0 = 1`, `w0 = 0.5`.
    pub fn thesis_circle() -> Trajectory {
        Trajectory::Circle {
            center: [0.0, 0.0],
            radius: 2.0,
            omega: 0.5,
        }
    }

    /// The name used in messages and scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            Trajectory::Circle { .. } => "circle",
            Trajectory::Line { .. } => "line",
            Trajectory::FigureEight { .. } => "figure_eight",
            Trajectory::Sinusoid { .. } => "sinusoid",
            Trajectory::Harmonic { .. } => "harmonic",
        }
    }

    /// Whether this is a scalar (Ch. 3) leader rather than a planar one.
    pub fn is_scalar(&self) -> bool {
        matches!(self, Trajectory::Harmonic { .. })
    }

    /// The leader at time `t`, in closed form. Parameters that fail
    /// [`Trajectory::validate`] give meaningless (possibly NaN) samples.
    pub fn sample(&self, t: f64) -> LeaderSample {
        match *self {
            Trajectory::Circle {
                center,
                radius,
                omega,
            } => circle(t, center, radius, omega),
            Trajectory::Line {
                start,
                heading,
                speed,
            } => LeaderSample {
                t,
                pose: [
                    start[0] + speed * t * heading.cos(),
                    start[1] + speed * t * heading.sin(),
                    heading,
                ],
                vel: [speed, 0.0],
                acc: [0.0, 0.0],
            },
            Trajectory::FigureEight {
                center,
                a,
                b,
                omega,
            } => figure_eight(t, center, a, b, omega),
            Trajectory::Sinusoid {
                start,
                speed,
                amplitude,
                omega,
            } => sinusoid(t, start, speed, amplitude, omega),
            Trajectory::Harmonic {
                a_sin,
                a_cos,
                omega,
            } => {
                // Ex. 3.1 / 3.2: s0 and its derivatives, d2s0/dt2 = -w^2 s0.
                let (sin, cos) = (omega * t).sin_cos();
                let s = a_sin * sin + a_cos * cos;
                let ds = omega * (a_sin * cos - a_cos * sin);
                LeaderSample::scalar(t, s, ds, -omega * omega * s)
            }
        }
    }

    /// Checks the parameters: all finite; circle `radius > 0`, `omega != 0`; line
    /// `speed >= 0` (0 is a parked leader); figure-eight `a, b, omega != 0`; sinusoid
    /// `speed > 0` (so that the heading is continuous).
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        let name = self.name();
        let finite = |param: &'static str, value: f64| check(name, param, value, "finite", true);
        let positive = |param: &'static str, value: f64| {
            check(
                name,
                param,
                value,
                "positive and finite",
                value.is_finite() && value > 0.0,
            )
        };
        let nonzero = |param: &'static str, value: f64| {
            check(
                name,
                param,
                value,
                "non-zero and finite",
                value.is_finite() && value != 0.0,
            )
        };
        match *self {
            Trajectory::Circle {
                center,
                radius,
                omega,
            } => {
                finite("center x", center[0])?;
                finite("center y", center[1])?;
                positive("radius", radius)?;
                nonzero("omega", omega)
            }
            Trajectory::Line {
                start,
                heading,
                speed,
            } => {
                finite("start x", start[0])?;
                finite("start y", start[1])?;
                finite("heading", heading)?;
                check(
                    name,
                    "speed",
                    speed,
                    "non-negative and finite",
                    speed.is_finite() && speed >= 0.0,
                )
            }
            Trajectory::FigureEight {
                center,
                a,
                b,
                omega,
            } => {
                finite("center x", center[0])?;
                finite("center y", center[1])?;
                nonzero("a", a)?;
                nonzero("b", b)?;
                nonzero("omega", omega)
            }
            Trajectory::Sinusoid {
                start,
                speed,
                amplitude,
                omega,
            } => {
                finite("start x", start[0])?;
                finite("start y", start[1])?;
                positive("speed", speed)?;
                finite("amplitude", amplitude)?;
                finite("omega", omega)
            }
            Trajectory::Harmonic {
                a_sin,
                a_cos,
                omega,
            } => {
                finite("a_sin", a_sin)?;
                finite("a_cos", a_cos)?;
                finite("omega", omega)
            }
        }
    }

    /// The largest `f(sample)` over samples at `t = 0, step, 2 step, ...` up to and
    /// including `horizon`: a sampled bound on a leader rate, e.g. the `sup |ds0/dt|`
    /// that the sliding-mode gain of (3.8) must exceed (docs/control-laws.md §4).
    ///
    /// Only `t = 0` is sampled if `horizon` or `step` is not positive and finite. NaN
    /// values of `f` are ignored. The cost is `horizon / step` samples.
    pub fn sup_over<F: Fn(&LeaderSample) -> f64>(&self, horizon: f64, step: f64, f: F) -> f64 {
        let steps = if horizon.is_finite() && step.is_finite() && horizon > 0.0 && step > 0.0 {
            (horizon / step).ceil() as usize
        } else {
            0
        };
        (0..=steps)
            .map(|k| {
                let t = if k == steps && steps > 0 {
                    horizon
                } else {
                    k as f64 * step
                };
                f(&self.sample(t))
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// `sup |w0|` over `[0, horizon]`, sampled every `dt` (see [`Trajectory::sup_over`]).
    /// Bounds the leader rate `u10 = w0` of the cascade law's `p1` (Thm 4.5).
    pub fn max_turn_rate_abs(&self, horizon: f64, dt: f64) -> f64 {
        self.sup_over(horizon, dt, |s| s.vel[1].abs())
    }

    /// Whether the leader keeps turning, as the chained-form laws need (`u10 = w0`
    /// persistently exciting, docs/control-laws.md §3).
    ///
    /// False for a line and for scalar leaders (not applicable); true for a valid
    /// circle. A figure-eight or sinusoid turns back and forth (`w0` crosses zero at
    /// isolated instants, which is still persistent excitation); it counts as turning
    /// if `sup |w0|` over `[0, horizon]` (1000 samples) exceeds [`TURN_RATE_EPS`], so a
    /// sinusoid with zero amplitude or frequency, or a curve too slow to turn within
    /// the horizon, does not. A horizon that is not positive and finite is replaced by
    /// one period.
    pub fn persistently_turning(&self, horizon: f64) -> bool {
        match *self {
            Trajectory::Line { .. } | Trajectory::Harmonic { .. } => false,
            Trajectory::Circle { radius, omega, .. } => {
                radius > 0.0 && omega != 0.0 && omega.is_finite()
            }
            Trajectory::Sinusoid {
                amplitude, omega, ..
            } if amplitude == 0.0 || omega == 0.0 => false,
            Trajectory::FigureEight { omega, .. } | Trajectory::Sinusoid { omega, .. } => {
                if !(omega.is_finite() && omega != 0.0) {
                    return false;
                }
                let horizon = if horizon.is_finite() && horizon > 0.0 {
                    horizon
                } else {
                    TAU / omega.abs()
                };
                self.max_turn_rate_abs(horizon, horizon / 1000.0) > TURN_RATE_EPS
            }
        }
    }
}

fn check(
    trajectory: &'static str,
    param: &'static str,
    value: f64,
    need: &'static str,
    ok: bool,
) -> Result<(), TrajectoryError> {
    // Every rule includes finiteness.
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(TrajectoryError::BadParameter {
            trajectory,
            param,
            value,
            need,
        })
    }
}

/// Thesis Sections 4.5/4.7 circle, `(cx + r sin wt, cy - r cos wt, wt)`, extended to
/// `w < 0` by driving forward clockwise (`th = wt + pi`, `v = r |w|`).
fn circle(t: f64, center: [f64; 2], radius: f64, omega: f64) -> LeaderSample {
    let (sin, cos) = (omega * t).sin_cos();
    let flip = if omega < 0.0 { PI } else { 0.0 };
    LeaderSample {
        t,
        pose: [
            center[0] + radius * sin,
            center[1] - radius * cos,
            omega * t + flip,
        ],
        vel: [radius * omega.abs(), omega],
        acc: [0.0, 0.0],
    }
}

/// Gerono figure-eight `x = cx + a sin wt`, `y = cy + b sin 2wt`, through (4.1).
fn figure_eight(t: f64, center: [f64; 2], a: f64, b: f64, omega: f64) -> LeaderSample {
    let (s1, c1) = (omega * t).sin_cos();
    let (s2, c2) = (2.0 * omega * t).sin_cos();
    let w2 = omega * omega;
    let w3 = w2 * omega;
    let d = Derivatives {
        p: [center[0] + a * s1, center[1] + b * s2],
        d1: [a * omega * c1, 2.0 * b * omega * c2],
        d2: [-a * w2 * s1, -4.0 * b * w2 * s2],
        d3: [-a * w3 * c1, -8.0 * b * w3 * c2],
    };
    // Where x' = 0, cos wt = 0, so cos 2wt = -1 and y' = -2 b w: the tangent points
    // along -sign(b w) y whenever it is vertical, never along +sign(b w) y. Putting
    // atan2's branch cut on that never-taken direction makes the heading continuous
    // (the curve's net turning is zero, so the lift stays in one 2 pi band).
    let raw = d.d1[1].atan2(d.d1[0]);
    let heading = if b * omega > 0.0 {
        if raw > FRAC_PI_2 { raw - TAU } else { raw }
    } else if raw < -FRAC_PI_2 {
        raw + TAU
    } else {
        raw
    };
    curve::sample(t, &d, heading)
}

/// Sine wave `x = xs + V t`, `y = ys + A sin wt`, through (4.1); `x' = V > 0`, so
/// `atan2(y', x')` stays in `(-pi/2, pi/2)` and is continuous.
fn sinusoid(t: f64, start: [f64; 2], speed: f64, amplitude: f64, omega: f64) -> LeaderSample {
    let (sin, cos) = (omega * t).sin_cos();
    let aw = amplitude * omega;
    let d = Derivatives {
        p: [start[0] + speed * t, start[1] + amplitude * sin],
        d1: [speed, aw * cos],
        d2: [0.0, -aw * omega * sin],
        d3: [0.0, -aw * omega * omega * cos],
    };
    let heading = d.d1[1].atan2(d.d1[0]);
    curve::sample(t, &d, heading)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn planar_cases() -> Vec<Trajectory> {
        vec![
            Trajectory::thesis_circle(),
            Trajectory::Circle {
                center: [1.0, -0.5],
                radius: 1.5,
                omega: -0.8,
            },
            Trajectory::Line {
                start: [1.0, 2.0],
                heading: 0.7,
                speed: 1.3,
            },
            Trajectory::FigureEight {
                center: [0.5, 0.0],
                a: 3.0,
                b: 1.5,
                omega: 0.4,
            },
            Trajectory::FigureEight {
                center: [0.0, 0.0],
                a: -2.0,
                b: 1.0,
                omega: 0.5,
            },
            Trajectory::FigureEight {
                center: [0.0, 0.0],
                a: 2.0,
                b: 1.0,
                omega: -0.5,
            },
            Trajectory::FigureEight {
                center: [0.0, 0.0],
                a: 2.0,
                b: -1.0,
                omega: 0.7,
            },
            Trajectory::Sinusoid {
                start: [-1.0, 0.5],
                speed: 0.8,
                amplitude: 1.2,
                omega: 0.9,
            },
            Trajectory::Sinusoid {
                start: [0.0, 0.0],
                speed: 1.0,
                amplitude: -0.5,
                omega: -2.0,
            },
        ]
    }

    /// Period of the motion (heading changes by a multiple of 2 pi per period).
    fn period(tr: &Trajectory) -> f64 {
        match *tr {
            Trajectory::Circle { omega, .. }
            | Trajectory::FigureEight { omega, .. }
            | Trajectory::Sinusoid { omega, .. }
            | Trajectory::Harmonic { omega, .. } => TAU / omega.abs(),
            Trajectory::Line { .. } => 10.0,
        }
    }

    fn assert_close(what: &str, got: f64, want: f64, tol: f64) {
        assert!(
            (got - want).abs() <= tol * (1.0 + want.abs()),
            "{what}: got {got}, want {want}"
        );
    }

    #[test]
    fn thesis_circle_values() {
        let c = Trajectory::thesis_circle();
        let s0 = c.sample(0.0);
        assert_eq!(s0.t, 0.0);
        assert_eq!(s0.pose, [0.0, -2.0, 0.0]);
        assert_eq!(s0.vel, [1.0, 0.5]);
        assert_eq!(s0.acc, [0.0, 0.0]);
        let s = c.sample(PI);
        assert_close("x", s.pose[0], 2.0, 1e-15);
        assert!(s.pose[1].abs() < 1e-15);
        assert_close("th", s.pose[2], FRAC_PI_2, 1e-15);
        assert_eq!(s.vel, [1.0, 0.5]);
        // Heading is not wrapped: at t = 20 it is 10 rad.
        assert_eq!(c.sample(20.0).pose[2], 10.0);
    }

    #[test]
    fn clockwise_circle_drives_forward() {
        let c = Trajectory::Circle {
            center: [0.0, 0.0],
            radius: 2.0,
            omega: -0.5,
        };
        let s = c.sample(0.0);
        assert_eq!(s.pose, [0.0, -2.0, PI]);
        assert_eq!(s.vel, [1.0, -0.5]);
    }

    #[test]
    fn derivatives_match_central_differences() {
        let h = 1e-5;
        for tr in planar_cases() {
            tr.validate().unwrap();
            let p = period(&tr);
            for k in 0..40 {
                let t = -0.3 * p + k as f64 * 0.041 * p;
                let s = tr.sample(t);
                let (a, b) = (tr.sample(t - h), tr.sample(t + h));
                let diff = |f: fn(&LeaderSample) -> f64| (f(&b) - f(&a)) / (2.0 * h);
                let [_, _, th] = s.pose;
                let [v, w] = s.vel;
                let what = format!("{tr:?} at t = {t}");
                let tol = 1e-7;
                assert_close(
                    &format!("dx {what}"),
                    diff(|s| s.pose[0]),
                    v * th.cos(),
                    tol,
                );
                assert_close(
                    &format!("dy {what}"),
                    diff(|s| s.pose[1]),
                    v * th.sin(),
                    tol,
                );
                assert_close(&format!("dth {what}"), diff(|s| s.pose[2]), w, tol);
                assert_close(&format!("dv {what}"), diff(|s| s.vel[0]), s.acc[0], tol);
                assert_close(&format!("dw {what}"), diff(|s| s.vel[1]), s.acc[1], tol);
                assert!(v >= 0.0, "{what}: v = {v}");
                assert_eq!(s.t, t);
            }
        }
    }

    #[test]
    fn heading_is_continuous_over_three_periods() {
        let dt = 1e-3;
        for tr in planar_cases() {
            let p = period(&tr);
            let w_max = tr.max_turn_rate_abs(3.0 * p, dt);
            let steps = (3.0 * p / dt) as usize;
            let mut prev = tr.sample(0.0).pose[2];
            for k in 1..=steps {
                let th = tr.sample(k as f64 * dt).pose[2];
                // A jump of 2 pi would show as a step far above w_max dt.
                assert!(
                    (th - prev).abs() <= 1.1 * w_max * dt + 1e-12,
                    "{tr:?}: heading jumps from {prev} to {th} at t = {}",
                    k as f64 * dt
                );
                prev = th;
            }
        }
    }

    #[test]
    fn figure_eight_heading_stays_in_its_band() {
        // b w > 0: the cut is at +pi/2, so th stays in (-3 pi/2, pi/2).
        let tr = Trajectory::FigureEight {
            center: [0.0, 0.0],
            a: 2.0,
            b: 1.0,
            omega: 0.5,
        };
        let s = tr.sample(0.0);
        // x' = a w = 1, y' = 2 b w = 1 at t = 0.
        assert_close("th(0)", s.pose[2], PI / 4.0, 1e-15);
        assert_close("v(0)", s.vel[0], 2f64.sqrt(), 1e-15);
        for k in 0..10_000 {
            let th = tr.sample(k as f64 * 0.01).pose[2];
            assert!(th > -1.5 * PI && th < FRAC_PI_2, "{th}");
        }
        // Where x' = 0 (wt = pi/2) the tangent points straight down.
        let s = tr.sample(PI);
        assert_close("th(pi)", s.pose[2], -FRAC_PI_2, 1e-12);
    }

    #[test]
    fn sinusoid_values() {
        let tr = Trajectory::Sinusoid {
            start: [0.0, 0.0],
            speed: 1.0,
            amplitude: 1.0,
            omega: 1.0,
        };
        let s = tr.sample(0.0);
        assert_eq!(s.pose, [0.0, 0.0, PI / 4.0]);
        assert_close("v(0)", s.vel[0], 2f64.sqrt(), 1e-15);
        assert_eq!(s.vel[1], 0.0);
        // At the crest (t = pi/2) dy = 0: v = V, w = -A w^2 / V, the largest |w0|.
        let s = tr.sample(FRAC_PI_2);
        assert_close("v", s.vel[0], 1.0, 1e-12);
        assert_close("w", s.vel[1], -1.0, 1e-12);
        assert_close("sup|w|", tr.max_turn_rate_abs(10.0, 1e-3), 1.0, 1e-6);
    }

    #[test]
    fn harmonic_examples_3_1_and_3_2() {
        let ex31 = Trajectory::Harmonic {
            a_sin: 1.0,
            a_cos: 0.0,
            omega: 1.0,
        };
        let ex32 = Trajectory::Harmonic {
            a_sin: 0.0,
            a_cos: 1.0,
            omega: 1.0,
        };
        assert!(ex31.is_scalar() && ex32.is_scalar());
        assert!(!Trajectory::thesis_circle().is_scalar());
        for k in 0..50 {
            let t = k as f64 * 0.37;
            let s = ex31.sample(t);
            assert_close("sin t", s.s(), t.sin(), 1e-15);
            assert_close("cos t", s.ds(), t.cos(), 1e-15);
            assert_close("-sin t", s.dds(), -t.sin(), 1e-15);
            let s = ex32.sample(t);
            assert_close("sigma0", s.s(), t.cos(), 1e-15);
            assert_close("d0", s.ds(), -t.sin(), 1e-15);
            assert_eq!(s.pose[1..], [0.0, 0.0]);
            assert_eq!((s.vel[1], s.acc[1]), (0.0, 0.0));
        }
        // Derivatives against finite differences for a general harmonic.
        let tr = Trajectory::Harmonic {
            a_sin: 0.7,
            a_cos: -1.3,
            omega: 2.5,
        };
        let h = 1e-5;
        for k in 0..30 {
            let t = k as f64 * 0.21 - 1.0;
            let (a, s, b) = (tr.sample(t - h), tr.sample(t), tr.sample(t + h));
            assert_close("ds", (b.s() - a.s()) / (2.0 * h), s.ds(), 1e-7);
            assert_close("dds", (b.ds() - a.ds()) / (2.0 * h), s.dds(), 1e-7);
        }
        // p = 1.5 must exceed sup |ds0/dt| = 1 for Ex. 3.1.
        assert_close(
            "sup",
            ex31.sup_over(10.0, 1e-3, |s| s.ds().abs()),
            1.0,
            1e-6,
        );
    }

    #[test]
    fn sup_over_sampling() {
        let c = Trajectory::thesis_circle();
        assert_eq!(c.max_turn_rate_abs(20.0, 1e-3), 0.5);
        // The horizon itself is sampled even if it is not a multiple of the step.
        let line = Trajectory::Line {
            start: [0.0, 0.0],
            heading: 0.0,
            speed: 1.0,
        };
        assert_eq!(line.sup_over(2.5, 1.0, |s| s.pose[0]), 2.5);
        assert_eq!(line.sup_over(0.0, 1.0, |s| s.pose[0]), 0.0);
        assert_eq!(line.sup_over(5.0, -1.0, |s| s.pose[0]), 0.0);
        assert_eq!(line.sup_over(f64::NAN, 0.1, |s| s.pose[0]), 0.0);
    }

    #[test]
    fn persistent_turning() {
        let c = Trajectory::thesis_circle();
        assert!(c.persistently_turning(20.0));
        let line = Trajectory::Line {
            start: [0.0, 0.0],
            heading: 1.0,
            speed: 1.0,
        };
        assert!(!line.persistently_turning(20.0));
        let wave = |amplitude: f64, omega: f64| Trajectory::Sinusoid {
            start: [0.0, 0.0],
            speed: 1.0,
            amplitude,
            omega,
        };
        assert!(wave(1.0, 1.0).persistently_turning(20.0));
        assert!(wave(1.0, 1.0).persistently_turning(0.0));
        assert!(!wave(0.0, 1.0).persistently_turning(20.0));
        assert!(!wave(1.0, 0.0).persistently_turning(20.0));
        assert!(!wave(1e-15, 1.0).persistently_turning(20.0));
        let eight = Trajectory::FigureEight {
            center: [0.0, 0.0],
            a: 2.0,
            b: 1.0,
            omega: 0.5,
        };
        assert!(eight.persistently_turning(20.0));
        let scalar = Trajectory::Harmonic {
            a_sin: 1.0,
            a_cos: 0.0,
            omega: 1.0,
        };
        assert!(!scalar.persistently_turning(20.0));
    }

    #[test]
    fn validation() {
        let msg = |tr: Trajectory| tr.validate().unwrap_err().to_string();
        assert_eq!(
            msg(Trajectory::Circle {
                center: [0.0, 0.0],
                radius: 0.0,
                omega: 0.5
            }),
            "circle leader: radius = 0, but it must be positive and finite"
        );
        assert!(
            msg(Trajectory::Circle {
                center: [0.0, f64::NAN],
                radius: 1.0,
                omega: 0.5
            })
            .contains("center y = NaN, but it must be finite")
        );
        assert!(
            msg(Trajectory::Circle {
                center: [0.0, 0.0],
                radius: 1.0,
                omega: 0.0
            })
            .contains("omega = 0, but it must be non-zero")
        );
        assert!(
            msg(Trajectory::Line {
                start: [0.0, 0.0],
                heading: 0.0,
                speed: -1.0
            })
            .contains("line leader: speed = -1")
        );
        assert!(
            Trajectory::Line {
                start: [0.0, 0.0],
                heading: 0.0,
                speed: 0.0
            }
            .validate()
            .is_ok()
        );
        assert!(
            msg(Trajectory::FigureEight {
                center: [0.0, 0.0],
                a: 1.0,
                b: 0.0,
                omega: 1.0
            })
            .contains("figure_eight leader: b = 0")
        );
        assert!(
            msg(Trajectory::Sinusoid {
                start: [0.0, 0.0],
                speed: 0.0,
                amplitude: 1.0,
                omega: 1.0
            })
            .contains("sinusoid leader: speed = 0, but it must be positive")
        );
        assert!(
            msg(Trajectory::Harmonic {
                a_sin: f64::INFINITY,
                a_cos: 0.0,
                omega: 1.0
            })
            .contains("harmonic leader: a_sin = inf")
        );
        for tr in planar_cases() {
            assert!(tr.validate().is_ok(), "{tr:?}");
        }
    }
}
