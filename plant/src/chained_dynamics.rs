//! The dynamic unicycle in chained velocities, thesis (5.6)-(5.7) as repaired in
//! docs/control-laws.md §2.5: `M(q3) u' + C(q, u1) u = Bt(q3) tau`, and the regressor
//! `Y` with `M eta' + C eta = Y a`, `a = (m, I)`.

use nalgebra::{Matrix2, Vector2};

use crate::State;
use crate::chained::{to_chained, to_chained_velocity};

/// Inertia matrix of (5.7): `M = [[m q3^2 + I, m q3], [m q3, m]]` (symmetric, positive
/// definite for `m, I > 0`: `det = m I`).
pub fn mass_matrix(q3: f64, m: f64, inertia: f64) -> Matrix2<f64> {
    Matrix2::new(m * q3 * q3 + inertia, m * q3, m * q3, m)
}

/// Coriolis-like matrix of (5.7): `C = [[m q3 q2 u1, 0], [m q2 u1, 0]]`, chosen so that
/// `dM/dt - 2C` is skew-symmetric (with `dq3/dt = q2 u1`).
pub fn coriolis_matrix(q2: f64, q3: f64, u1: f64, m: f64) -> Matrix2<f64> {
    let mq2u1 = m * q2 * u1;
    Matrix2::new(q3 * mq2u1, 0.0, mq2u1, 0.0)
}

/// Input matrix of (5.7): `Bt = [[(q3 + b)/R1, (q3 - b)/R2], [1/R1, 1/R2]]`.
/// `det Bt = 2b / (R1 R2)`, so it is never singular for valid parameters.
pub fn input_matrix(q3: f64, r1: f64, r2: f64, b: f64) -> Matrix2<f64> {
    Matrix2::new((q3 + b) / r1, (q3 - b) / r2, 1.0 / r1, 1.0 / r2)
}

/// Closed-form inverse of [`input_matrix`] (5.7), for the torque laws `tau = Bt^-1 (...)`:
/// `Bt^-1 = [[R1/(2b), -R1 (q3 - b)/(2b)], [-R2/(2b), R2 (q3 + b)/(2b)]]`.
pub fn input_matrix_inverse(q3: f64, r1: f64, r2: f64, b: f64) -> Matrix2<f64> {
    let k = 0.5 / b;
    Matrix2::new(r1 * k, -(r1 * (q3 - b) * k), -(r2 * k), r2 * (q3 + b) * k)
}

/// Regressor of (5.7), linear in `a = (m, I)`: `Y a = M eta' + C eta` with
///
/// ```text
/// Y = [[q3^2 e1' + q3 e2' + q3 q2 u1 e1, e1'],
///      [q3 e1' + e2' + q2 u1 e1,          0  ]]
/// ```
pub fn regressor(eta_dot: [f64; 2], eta: [f64; 2], u1: f64, q2: f64, q3: f64) -> Matrix2<f64> {
    let [e1d, e2d] = eta_dot;
    let e1 = eta[0];
    // Row 2 times q3 is the m-part of row 1.
    let y21 = q3 * e1d + e2d + q2 * u1 * e1;
    Matrix2::new(q3 * y21, e1d, y21, 0.0)
}

/// Chained coordinates `[q1, q2, q3]` ((4.12)-(4.13)) and measured chained velocities
/// `[u1, u2] = [w, v - q3 w]` ((4.14), (5.6)) of a dynamic-unicycle state
/// `[x, y, th, v, w]` with formation offset `(px, py)`.
pub fn chained_state_of(state: &State, px: f64, py: f64) -> ([f64; 3], [f64; 2]) {
    let q = to_chained(state[0], state[1], state[2], px, py);
    let u = to_chained_velocity(state[3], state[4], q[2]);
    (q, u)
}

/// `[a1, a2]` as an nalgebra column, e.g. the parameter vector `a = (m, I)`.
pub fn vec2(a: [f64; 2]) -> Vector2<f64> {
    Vector2::new(a[0], a[1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DynamicParams, Model};
    use approx::assert_relative_eq;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_params(rng: &mut ChaCha8Rng) -> DynamicParams {
        DynamicParams {
            m: rng.random_range(0.5..10.0),
            inertia: rng.random_range(0.05..3.0),
            r1: rng.random_range(0.03..0.3),
            r2: rng.random_range(0.03..0.3),
            b: rng.random_range(0.1..1.0),
        }
    }

    fn random_state(rng: &mut ChaCha8Rng) -> State {
        [
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
            rng.random_range(-20.0..20.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        ]
    }

    #[test]
    fn matrices_on_numbers() {
        assert_eq!(
            mass_matrix(2.0, 3.0, 0.5),
            Matrix2::new(12.5, 6.0, 6.0, 3.0)
        );
        assert_eq!(
            coriolis_matrix(1.5, 2.0, 0.4, 3.0),
            Matrix2::new(3.6, 0.0, 1.8, 0.0)
        );
        assert_eq!(
            input_matrix(2.0, 0.5, 0.25, 1.0),
            Matrix2::new(6.0, 4.0, 2.0, 4.0)
        );
        let y = regressor([1.0, 2.0], [3.0, 4.0], 0.5, 2.0, 3.0);
        // y21 = 3 + 2 + 2*0.5*3 = 8.
        assert_eq!(y, Matrix2::new(24.0, 1.0, 8.0, 0.0));
        let s = [1.0, 2.0, 0.0, 3.0, 0.5];
        assert_eq!(
            chained_state_of(&s, 0.0, 0.0),
            ([0.0, 1.0, -2.0], [0.5, 4.0])
        );
    }

    #[test]
    fn input_matrix_inverse_and_determinant() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            let p = random_params(&mut rng);
            let q3 = rng.random_range(-20.0..20.0);
            let bt = input_matrix(q3, p.r1, p.r2, p.b);
            assert_relative_eq!(
                bt.determinant(),
                2.0 * p.b / (p.r1 * p.r2),
                max_relative = 1e-9
            );
            let id = bt * input_matrix_inverse(q3, p.r1, p.r2, p.b);
            assert_relative_eq!(id, Matrix2::identity(), epsilon = 1e-9);
        }
    }

    #[test]
    fn plant_accelerations_satisfy_chained_dynamics() {
        // M u' + C u = Bt tau, with u' taken from the plant's own (5.5) accelerations.
        let mut rng = ChaCha8Rng::seed_from_u64(2014);
        for _ in 0..500 {
            let p = random_params(&mut rng);
            let x = random_state(&mut rng);
            let (px, py) = (rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
            let tau = [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)];

            let dx = Model::DynamicUnicycle(p).derivative(&x, &tau);
            let (dv, dw) = (dx[3], dx[4]);
            let ([_, q2, q3], [u1, u2]) = chained_state_of(&x, px, py);
            let w = x[4];
            // u1 = w, u2 = v - q3 w; q3' = q2 u1 from the chained kinematics.
            let dq3 = q2 * u1;
            let du = Vector2::new(dw, dv - dq3 * w - q3 * dw);

            let lhs = mass_matrix(q3, p.m, p.inertia) * du
                + coriolis_matrix(q2, q3, u1, p.m) * Vector2::new(u1, u2);
            let rhs = input_matrix(q3, p.r1, p.r2, p.b) * vec2(tau);
            let scale = 1.0 + rhs.amax();
            assert!((lhs - rhs).amax() <= 1e-9 * scale, "{lhs} vs {rhs}");
        }
    }

    #[test]
    fn mass_derivative_minus_two_c_is_skew() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..500 {
            let p = random_params(&mut rng);
            let x = random_state(&mut rng);
            let ([_, q2, q3], [u1, _]) = chained_state_of(&x, 0.7, -1.1);
            let dq3 = q2 * u1;
            // dM/dt by the chain rule: dM/dq3 * dq3/dt.
            let dm = Matrix2::new(2.0 * p.m * q3 * dq3, p.m * dq3, p.m * dq3, 0.0);
            let s = dm - 2.0 * coriolis_matrix(q2, q3, u1, p.m);
            let scale = 1.0 + s.amax();
            assert!((s + s.transpose()).amax() <= 1e-12 * scale, "{s}");
        }
    }

    #[test]
    fn regressor_is_linear_parametrisation() {
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        for _ in 0..500 {
            let p = random_params(&mut rng);
            let (q2, q3) = (rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0));
            let u1 = rng.random_range(-3.0..3.0);
            let eta = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
            let eta_dot = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];

            let ya = regressor(eta_dot, eta, u1, q2, q3) * vec2([p.m, p.inertia]);
            let direct = mass_matrix(q3, p.m, p.inertia) * vec2(eta_dot)
                + coriolis_matrix(q2, q3, u1, p.m) * vec2(eta);
            let scale = 1.0 + direct.amax();
            assert!((ya - direct).amax() <= 1e-9 * scale, "{ya} vs {direct}");
        }
    }
}
