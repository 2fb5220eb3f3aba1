//! Classic fourth-order Runge-Kutta with the input held over the step (docs/control-laws.md
//! §10), written so that every process computes the same bits.
//!
//! Reproducibility: the in-process engine and the plant process must agree bit for bit.
//! So the step is strictly sequential, every sum is spelled out in a fixed left-to-right
//! order, and no `mul_add` is used (rustc never contracts `a * b + c` into an FMA on its
//! own, so plain `*` and `+` round exactly as written).

use crate::{Input, Model, State};

/// One RK4 step of `dx/dt = f(x)` over `dt`, for any fixed dimension `N`.
///
/// With `h2 = 0.5 * dt` and `h6 = dt / 6.0`, component by component:
///
/// ```text
/// k1 = f(x)
/// k2 = f(x + h2 * k1)
/// k3 = f(x + h2 * k2)
/// k4 = f(x + dt * k3)
/// x' = x + h6 * (((k1 + 2.0 * k2) + 2.0 * k3) + k4)
/// ```
pub fn rk4_step_with<const N: usize, F>(f: F, x: &[f64; N], dt: f64) -> [f64; N]
where
    F: Fn(&[f64; N]) -> [f64; N],
{
    let h2 = 0.5 * dt;
    let h6 = dt / 6.0;

    let k1 = f(x);
    let mut xs = [0.0; N];
    for i in 0..N {
        xs[i] = x[i] + h2 * k1[i];
    }
    let k2 = f(&xs);
    for i in 0..N {
        xs[i] = x[i] + h2 * k2[i];
    }
    let k3 = f(&xs);
    for i in 0..N {
        xs[i] = x[i] + dt * k3[i];
    }
    let k4 = f(&xs);

    let mut out = [0.0; N];
    for i in 0..N {
        // Parenthesised to pin the summation order (Rust evaluates `+` left to right).
        let slope = ((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i];
        out[i] = x[i] + h6 * slope;
    }
    out
}

/// Advances `model` by one RK4 step of length `dt`, the input `u` held constant (ZOH), on
/// the right-hand side of [`Model::derivative`] ((4.1), (5.1)-(5.5)).
pub fn rk4_step(model: &Model, x: &State, u: &Input, dt: f64) -> State {
    rk4_step_with(|s: &State| model.derivative(s, u), x, dt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DynamicParams;

    /// Integrates `f` from `x0` to time `t_end` in `n` equal steps.
    fn integrate<const N: usize>(
        f: impl Fn(&[f64; N]) -> [f64; N] + Copy,
        x0: [f64; N],
        t_end: f64,
        n: usize,
    ) -> [f64; N] {
        let dt = t_end / n as f64;
        (0..n).fold(x0, |x, _| rk4_step_with(f, &x, dt))
    }

    /// Exact pose on the arc of constant `(v, w)`, `w != 0`, from `(x0, y0, th0)` after `t`.
    fn arc(p0: [f64; 3], v: f64, w: f64, t: f64) -> [f64; 3] {
        let th = p0[2] + w * t;
        [
            p0[0] + v / w * (th.sin() - p0[2].sin()),
            p0[1] - v / w * (th.cos() - p0[2].cos()),
            th,
        ]
    }

    #[test]
    fn fourth_order_on_decay() {
        let f = |x: &[f64; 1]| [-x[0]];
        let exact = (-2.0_f64).exp();
        let err = |n| (integrate(f, [1.0], 2.0, n)[0] - exact).abs();
        let (e1, e2, e3) = (err(20), err(40), err(80));
        for ratio in [e1 / e2, e2 / e3] {
            assert!((14.0..=18.0).contains(&ratio), "ratio {ratio}");
        }
    }

    #[test]
    fn fourth_order_on_harmonic_oscillator() {
        // Double integrator with state feedback u = -sigma: sigma'' = -sigma, sigma = cos t.
        let model = Model::DoubleIntegrator;
        let f = |x: &State| model.derivative(x, &[-x[0], 0.0]);
        let t_end = 3.0_f64;
        let err = |n| {
            let x = integrate(f, [1.0, 0.0, 0.0, 0.0, 0.0], t_end, n);
            (x[0] - t_end.cos()).hypot(x[1] + t_end.sin())
        };
        let (e1, e2, e3) = (err(30), err(60), err(120));
        for ratio in [e1 / e2, e2 / e3] {
            assert!((14.0..=18.0).contains(&ratio), "ratio {ratio}");
        }
    }

    #[test]
    fn model_step_matches_generic_step_bitwise() {
        let model = Model::DynamicUnicycle(DynamicParams {
            m: 3.0,
            inertia: 0.7,
            r1: 0.11,
            r2: 0.09,
            b: 0.25,
        });
        let x = [0.3, -1.2, 7.5, 0.8, -0.4];
        let u = [0.2, -0.05];
        let a = rk4_step(&model, &x, &u, 1e-3);
        let b = rk4_step_with(|s: &State| model.derivative(s, &u), &x, 1e-3);
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
    }

    #[test]
    fn double_integrator_exact_for_constant_input() {
        // RK4 is exact for quadratics: sigma = 1 + 2 t + 1.5 t^2 = 11, d = 2 + 3 t = 8 at t = 2.
        let (mut x, dt) = ([1.0, 2.0, 0.0, 0.0, 0.0], 0.25);
        for _ in 0..8 {
            x = rk4_step(&Model::DoubleIntegrator, &x, &[3.0, 0.0], dt);
        }
        assert!((x[0] - 11.0).abs() < 1e-12 && (x[1] - 8.0).abs() < 1e-12);
    }

    #[test]
    fn unicycle_lands_on_circular_arc() {
        let (v, w, dt, n) = (1.3, 0.8, 1e-3, 2000);
        let p0 = [0.5, -2.0, 0.4];
        let mut x = [p0[0], p0[1], p0[2], 0.0, 0.0];
        for _ in 0..n {
            x = rk4_step(&Model::Unicycle, &x, &[v, w], dt);
        }
        let e = arc(p0, v, w, n as f64 * dt);
        for i in 0..3 {
            assert!(
                (x[i] - e[i]).abs() < 1e-10,
                "slot {i}: {} vs {}",
                x[i],
                e[i]
            );
        }
        assert_eq!((x[3], x[4]), (0.0, 0.0));
    }

    #[test]
    fn dynamic_unicycle_coasts_on_arc_and_accelerates() {
        let p = DynamicParams {
            m: 2.0,
            inertia: 0.5,
            r1: 0.1,
            r2: 0.1,
            b: 0.2,
        };
        let model = Model::DynamicUnicycle(p);
        let (v, w, dt, n) = (0.9, -0.6, 1e-3, 1500);
        let p0 = [1.0, 1.0, -0.3];
        let mut x = [p0[0], p0[1], p0[2], v, w];
        for _ in 0..n {
            x = rk4_step(&model, &x, &[0.0, 0.0], dt);
        }
        let e = arc(p0, v, w, n as f64 * dt);
        for i in 0..3 {
            assert!((x[i] - e[i]).abs() < 1e-10, "slot {i}");
        }
        // Equal torques: pure forward acceleration (tau1 + tau2)/(R m) = 1 m/s^2, no turn.
        let mut x = [0.0; 5];
        for _ in 0..1000 {
            x = rk4_step(&model, &x, &[0.1, 0.1], dt);
        }
        assert!((x[3] - 1.0).abs() < 1e-12 && (x[0] - 0.5).abs() < 1e-12);
        assert_eq!((x[1], x[2], x[4]), (0.0, 0.0, 0.0));
    }

    #[test]
    fn heading_is_not_wrapped() {
        let mut x = [0.0; 5];
        for _ in 0..10_000 {
            x = rk4_step(&Model::Unicycle, &x, &[1.0, 1.0], 1e-3);
        }
        assert!((x[2] - 10.0).abs() < 1e-9, "theta = {}", x[2]);
    }
}
