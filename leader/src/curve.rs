//! Unicycle kinematics of a planar curve given by its time derivatives: (4.1) read
//! backwards, so that a leader drawn as `(x(t), y(t))` becomes `(x, y, th, v, w)`.

use crate::LeaderSample;

/// Position and its first three time derivatives, `[x, y]` each.
pub(crate) struct Derivatives {
    pub p: [f64; 2],
    pub d1: [f64; 2],
    pub d2: [f64; 2],
    pub d3: [f64; 2],
}

/// The sample of a curve that never stops (`|p'| > 0`), with the continuous heading
/// `heading` chosen by the caller (its tangent direction, lifted).
///
/// From (4.1), `dx = v cos th`, `dy = v sin th`, `dth = w`:
/// `v = |p'|`, `w = (x' y'' - y' x'') / |p'|^2`, and by differentiating those,
/// `dv = (x' x'' + y' y'') / v`, `dw = (N' D - N D') / D^2` with `N = x' y'' - y' x''`,
/// `N' = x' y''' - y' x'''`, `D = |p'|^2`, `D' = 2 (x' x'' + y' y'')`.
pub(crate) fn sample(t: f64, d: &Derivatives, heading: f64) -> LeaderSample {
    let [dx, dy] = d.d1;
    let [ddx, ddy] = d.d2;
    let [dddx, dddy] = d.d3;
    let speed_sq = dx * dx + dy * dy;
    let v = speed_sq.sqrt();
    let dot = dx * ddx + dy * ddy;
    let n = dx * ddy - dy * ddx;
    let dn = dx * dddy - dy * dddx;
    let w = n / speed_sq;
    let dw = (dn * speed_sq - n * 2.0 * dot) / (speed_sq * speed_sq);
    LeaderSample {
        t,
        pose: [d.p[0], d.p[1], heading],
        vel: [v, w],
        acc: [dot / v, dw],
    }
}
