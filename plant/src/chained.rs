//! Chained-form transform of the unicycle with a formation offset, thesis (4.12)-(4.14)
//! as repaired in docs/control-laws.md §3.
//!
//! With `q = (q1, q2, q3)` and chained velocities `(u1, u2)` the unicycle (4.1) becomes
//! `dq1 = u1`, `dq2 = u2`, `dq3 = q2 u1`. The leader uses offset `(0, 0)`.

/// `(x, y, th)` with offset `(px, py)` to `(q1, q2, q3)`, (4.12)-(4.13):
/// `q1 = th`, `q2 = (x - px) cos th + (y - py) sin th`,
/// `q3 = (x - px) sin th - (y - py) cos th`.
///
/// The thesis prints `y - p_jx` in `q3`; that is a typo for `y - p_jy`.
pub fn to_chained(x: f64, y: f64, th: f64, px: f64, py: f64) -> [f64; 3] {
    let (s, c) = th.sin_cos();
    let (dx, dy) = (x - px, y - py);
    [th, dx * c + dy * s, dx * s - dy * c]
}

/// Inverse of [`to_chained`] ((4.12)-(4.13) solved for the pose):
/// `x = px + q2 cos q1 + q3 sin q1`, `y = py + q2 sin q1 - q3 cos q1`, `th = q1`.
pub fn from_chained(q: [f64; 3], px: f64, py: f64) -> [f64; 3] {
    let [q1, q2, q3] = q;
    let (s, c) = q1.sin_cos();
    [px + (q2 * c + q3 * s), py + (q2 * s - q3 * c), q1]
}

/// Unicycle velocities to chained velocities, (4.14): `u1 = w`, `u2 = v - q3 w`.
pub fn to_chained_velocity(v: f64, w: f64, q3: f64) -> [f64; 2] {
    [w, v - q3 * w]
}

/// Chained velocities to unicycle velocities, (4.14): `v = q3 u1 + u2`, `w = u1`.
pub fn from_chained_velocity(u1: f64, u2: f64, q3: f64) -> [f64; 2] {
    [q3 * u1 + u2, u1]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Model, rk4_step};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn on_numbers() {
        // th = 0: q2 = x - px, q3 = -(y - py).
        assert_eq!(to_chained(3.0, 5.0, 0.0, 1.0, 1.0), [0.0, 2.0, -4.0]);
        // th = pi/2: q2 = y - py, q3 = x - px.
        let q = to_chained(3.0, 5.0, std::f64::consts::FRAC_PI_2, 1.0, 1.0);
        assert!((q[1] - 4.0).abs() < 1e-15 && (q[2] - 2.0).abs() < 1e-15);
        assert_eq!(to_chained_velocity(2.0, 0.5, 3.0), [0.5, 0.5]);
        assert_eq!(from_chained_velocity(0.5, 0.5, 3.0), [2.0, 0.5]);
    }

    #[test]
    fn round_trip_random() {
        let mut rng = ChaCha8Rng::seed_from_u64(412);
        for _ in 0..1000 {
            let (x, y) = (rng.random_range(-20.0..20.0), rng.random_range(-20.0..20.0));
            let th = rng.random_range(-30.0..30.0);
            let (px, py) = (rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
            let p = from_chained(to_chained(x, y, th, px, py), px, py);
            assert!(
                (p[0] - x).abs() < 1e-12 && (p[1] - y).abs() < 1e-12,
                "{p:?}"
            );
            assert_eq!(p[2], th);

            let (v, w) = (rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
            let q3 = rng.random_range(-20.0..20.0);
            let [u1, u2] = to_chained_velocity(v, w, q3);
            let [v2, w2] = from_chained_velocity(u1, u2, q3);
            assert!((v2 - v).abs() < 1e-12 && w2 == w);
        }
    }

    #[test]
    fn chained_kinematics_by_finite_difference() {
        // Central difference of q along the true unicycle motion vs (u1, u2, q2 u1).
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let h = 1e-4;
        for _ in 0..200 {
            let x = [
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-10.0..10.0),
                0.0,
                0.0,
            ];
            let (px, py) = (rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
            let u = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            let fwd = rk4_step(&Model::Unicycle, &x, &u, h);
            let bwd = rk4_step(&Model::Unicycle, &x, &u, -h);
            let qf = to_chained(fwd[0], fwd[1], fwd[2], px, py);
            let qb = to_chained(bwd[0], bwd[1], bwd[2], px, py);
            let q = to_chained(x[0], x[1], x[2], px, py);
            let [u1, u2] = to_chained_velocity(u[0], u[1], q[2]);
            let expect = [u1, u2, q[1] * u1];
            for i in 0..3 {
                let dq = (qf[i] - qb[i]) / (2.0 * h);
                assert!(
                    (dq - expect[i]).abs() < 1e-6,
                    "dq{} {dq} vs {}",
                    i + 1,
                    expect[i]
                );
            }
        }
    }
}
