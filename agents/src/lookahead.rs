//! The look-ahead-point law (beyond the thesis, docs/control-laws.md §14): each vehicle
//! steers the point `L` ahead of its axle, a single integrator in the plane after the
//! near-identity diffeomorphism of Lawton, Beard and Young ("A decentralized approach to
//! formation maneuvers", IEEE T-RA 19(6), 2003), by the first-order consensus-tracking
//! law for a time-varying reference of Ren ("Multi-vehicle consensus with a
//! time-varying reference state", Systems & Control Letters 56, 2007).
//!
//! The law is smooth (no sign terms), so a car's steering actuator can follow it; the
//! price is that none of the thesis's theorems covers it (§14 says what holds instead).

use cohort_plant::{Input, State};

use crate::{Broadcast, Inputs};

/// Broadcast slots of the look-ahead point `xi = p + L (cos th, sin th) - delta`.
pub const SLOT_XI: [usize; 2] = [0, 1];
/// Broadcast slots of the point velocity asked for at the previous tick.
pub const SLOT_RATE: [usize; 2] = [2, 3];

/// Look-ahead law state: its gains, the formation offset and the point velocity it
/// asked for at the last tick (what its neighbours feed forward).
#[derive(Debug, Clone, PartialEq)]
pub struct LookAheadLaw {
    /// Look-ahead distance `L > 0` (m).
    pub distance: f64,
    /// Consensus gain `gamma > 0` (1/s).
    pub gain: f64,
    /// Smallest turning radius `r_min >= 0` (m) the vehicle can drive; `0` for a
    /// unicycle. With `r_min > 0` the car drives forwards only, at `v >= r_min |w|` (§14).
    pub turn_radius: f64,
    /// Formation offset `delta = (px, py)`.
    pub offset: [f64; 2],
    /// `u` of the last tick (`[0, 0]` before the first).
    pub rate: [f64; 2],
}

impl LookAheadLaw {
    /// A law that has not asked for any velocity yet.
    pub fn new(distance: f64, gain: f64, turn_radius: f64, offset: [f64; 2]) -> Self {
        Self {
            distance,
            gain,
            turn_radius,
            offset,
            rate: [0.0, 0.0],
        }
    }

    /// `xi = (x, y) + L (cos th, sin th) - delta` (§14, (L.1)).
    pub fn point(&self, own: &State) -> [f64; 2] {
        let (s, c) = own[2].sin_cos();
        let l = self.distance;
        [
            own[0] + l * c - self.offset[0],
            own[1] + l * s - self.offset[1],
        ]
    }

    /// `[xi_x, xi_y, u_x, u_y]`: the own point and the velocity asked for at the last
    /// tick (a function of the own state and the law's own memory only).
    pub fn broadcast(&self, own: &State) -> Broadcast {
        let xi = self.point(own);
        [xi[0], xi[1], self.rate[0], self.rate[1]]
    }

    /// One tick: the consensus-tracking velocity `u` of the point (§14, (L.3)), then
    /// `(v, w)` through the inverse of (L.2), then the turning-radius floor on `v` (L.4).
    pub fn step(&mut self, inputs: &Inputs) -> Input {
        let own = inputs.own;
        let xi = self.point(own);
        let gamma = self.gain;
        let l = self.distance;
        let mut weight = 0.0;
        let mut sum = [0.0, 0.0];
        let mut add = |a: f64, xj: [f64; 2], rate: [f64; 2]| {
            weight += a;
            for k in 0..2 {
                sum[k] += a * (rate[k] - gamma * (xi[k] - xj[k]));
            }
        };
        for n in inputs.neighbours {
            let v = n.values;
            add(
                n.weight,
                [v[SLOT_XI[0]], v[SLOT_XI[1]]],
                [v[SLOT_RATE[0]], v[SLOT_RATE[1]]],
            );
        }
        if let Some(link) = inputs.leader {
            let [x0, y0, th0] = link.sample.pose;
            let [v0, w0] = link.sample.vel;
            let (s0, c0) = th0.sin_cos();
            // xi0 = p0 + L e(th0), dxi0 = v0 e(th0) + L w0 e_perp(th0).
            add(
                link.weight,
                [x0 + l * c0, y0 + l * s0],
                [v0 * c0 - l * w0 * s0, v0 * s0 + l * w0 * c0],
            );
        }
        // No link in force: no reference, stand still (as Thm 4.4's law does).
        let u = if weight > 0.0 {
            [sum[0] / weight, sum[1] / weight]
        } else {
            [0.0, 0.0]
        };
        self.rate = u;
        let (s, c) = own[2].sin_cos();
        let v = c * u[0] + s * u[1];
        let w = (c * u[1] - s * u[0]) / l;
        if self.turn_radius > 0.0 {
            // A car drives forwards at no less than r_min |w|, so the turn asked for stays
            // within its curvature. It never reverses: driven backwards, the point ahead
            // of the axle has unstable internal dynamics, and in our runs a car settled
            // driving the circle backwards, 2 L off its slot (§14).
            [v.max(self.turn_radius * w.abs()), w]
        } else {
            [v, w]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LeaderLink, Neighbour};
    use cohort_leader::LeaderSample;

    fn sample(pose: [f64; 3], vel: [f64; 2]) -> LeaderSample {
        LeaderSample {
            t: 0.0,
            pose,
            vel,
            acc: [0.0, 0.0],
        }
    }

    #[test]
    fn on_the_reference_it_commands_the_leaders_velocity() {
        // On its slot with the leader's heading, the vehicle gets exactly (v0, w0).
        let lead = sample([1.0, 2.0, 0.7], [1.0, 0.5]);
        let offset = [0.3, -0.4];
        let own = [1.3, 1.6, 0.7, 0.0, 0.0];
        for turn_radius in [0.0, 0.44] {
            let mut law = LookAheadLaw::new(0.8, 2.0, turn_radius, offset);
            let u = law.step(&Inputs {
                own: &own,
                leader: Some(LeaderLink {
                    weight: 1.0,
                    sample: &lead,
                }),
                neighbours: &[],
                dt: 1e-3,
            });
            assert!(
                (u[0] - 1.0).abs() < 1e-12 && (u[1] - 0.5).abs() < 1e-12,
                "{u:?}"
            );
        }
    }

    #[test]
    fn the_point_moves_with_u_and_the_floor_keeps_a_car_turnable() {
        // A neighbour straight ahead of the point, standing: u = gamma (xj - xi) points
        // along the heading, so w = 0 and v = gamma |xj - xi|.
        let own = [0.0, 0.0, 0.0, 0.0, 0.0];
        let mut law = LookAheadLaw::new(0.5, 2.0, 0.0, [0.0, 0.0]);
        let ahead = Neighbour {
            weight: 1.0,
            values: [1.5, 0.0, 0.0, 0.0],
        };
        let inputs = |law: &LookAheadLaw, n: &[Neighbour]| -> [f64; 2] {
            law.clone().step(&Inputs {
                own: &own,
                leader: None,
                neighbours: n,
                dt: 1e-3,
            })
        };
        assert_eq!(inputs(&law, &[ahead]), [2.0, 0.0]);
        // Sideways (to the left of the point): v = 0, w = gamma 1 / L = 4.
        let left = Neighbour {
            weight: 1.0,
            values: [0.5, 1.0, 0.0, 0.0],
        };
        assert_eq!(inputs(&law, &[left]), [0.0, 4.0]);
        // A car with r_min = 0.44 drives forward at r_min |w| instead of turning on the
        // spot, and never reverses: behind (u backwards, w = 0) it stands.
        law.turn_radius = 0.44;
        let u = inputs(&law, &[left]);
        assert!((u[0] - 0.44 * 4.0).abs() < 1e-12 && u[1] == 4.0, "{u:?}");
        let behind = Neighbour {
            weight: 1.0,
            values: [-0.5, 0.0, 0.0, 0.0],
        };
        assert_eq!(inputs(&law, &[behind]), [0.0, 0.0]);
        law.turn_radius = 0.0;
        assert_eq!(inputs(&law, &[behind]), [-2.0, 0.0]);
        // No link in force: stand still, and the broadcast rate is 0.
        assert_eq!(inputs(&law, &[]), [0.0, 0.0]);
        let b = law.broadcast(&own);
        assert_eq!(b, [0.5, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn neighbours_feed_their_last_rate_forward() {
        let own = [0.0, 0.0, 0.0, 0.0, 0.0];
        let mut law = LookAheadLaw::new(0.5, 1.0, 0.0, [0.0, 0.0]);
        // Both neighbours sit on the own point: u is the weighted mean of their rates.
        let n = [
            Neighbour {
                weight: 1.0,
                values: [0.5, 0.0, 1.0, 0.0],
            },
            Neighbour {
                weight: 3.0,
                values: [0.5, 0.0, 0.0, 1.0],
            },
        ];
        let u = law.step(&Inputs {
            own: &own,
            leader: None,
            neighbours: &n,
            dt: 1e-3,
        });
        assert_eq!(law.rate, [0.25, 0.75]);
        assert_eq!(u, [0.25, 0.75 / 0.5]);
        assert_eq!(law.broadcast(&own)[2..], [0.25, 0.75]);
    }
}
