//! The decentralised collision-avoidance filter (docs/control-laws.md, "Safety filter"):
//! a sampled-data control barrier function on a look-ahead point, after Wang, Ames and
//! Egerstedt, "Safety barrier certificates for collisions-free multirobot systems" (IEEE
//! T-RO 2017), made safe for inputs held over a tick.
//!
//! Each agent `i` minimally changes its nominal unicycle command `(v, w)` so that for every
//! vehicle `j` it senses, `h_ij = |p_i - p_j|^2 - Ds^2` stays non-negative, where `p` is
//! the look-ahead point `l` ahead of the axle (a car's rear axle) and `Ds = D + 2 l` (then
//! the axles stay at least `D` apart). The discrete-time barrier condition
//! `h(k+1) >= (1 - gamma dt) h(k)` is split in halves between the two agents of a pair
//! (each knows only its own command): since
//! `h(k+1) = |Delta + d_i - d_j|^2 - Ds^2 >= h(k) + 2 Delta.d_i - 2 Delta.d_j`
//! (`Delta = p_i - p_j`, `d` the look-ahead point's displacement over the tick), it holds
//! if each agent keeps `Delta_ij . d_i >= -(gamma dt / 4) h_ij`. Agent `i` checks its half
//! on the *exact* one-step prediction of its held command (the plant's own RK4 step), not on
//! the continuous-time derivative: at these speeds the look-ahead point turns a good deal
//! within a tick and the continuous condition lets vehicles into the unsafe set.
//!
//! The command is the Euclidean projection of the nominal `(v, w)` (m/s and rad/s weighed
//! alike) onto the half-planes `Delta . p'(v, w) >= -(gamma / 4) h + c`, with the
//! look-ahead point's velocity `p'` linearised in `(v, w)` ([`Vehicle::point_velocity_along`]).
//! For the unicycle (4.1) `p' = v e_th + l w e_perp`. Weighing
//! `(v, w)` and not `p'` (Wang et al.'s choice) makes the filter brake rather than turn:
//! a turn costs `1 / l^2` times less in `p'` and would swing the heading past the chained
//! form's `|theta - theta_0| < pi/2`, where the formation laws break down. Solved exactly by enumerating the candidates of a
//! 2-D projection onto a convex polygon (no iterative solver: the result is the same bits
//! on every engine). A half-plane whose exact check fails gets a margin `c` and the
//! projection is repeated; if no candidate passes after [`MAX_ROUNDS`], the vehicle stops
//! (`(v, w) = (0, 0)`: its look-ahead point does not move, which satisfies every half
//! while `h >= 0`). With `gamma dt <= 1` and `h(0) >= 0`, `h` stays non-negative at every
//! tick for every pair that senses each other.
//!
//! The car-like vehicle (4.2) turns at `theta' = v tan(phi) / L` (`L` the wheelbase) with
//! the steering angle `phi` a state behind a rate-limited lag: within a tick `w` only moves
//! the wheel's target `phi_des` ([`cohort_plant::steering_command`]), and the point's
//! velocity `p' = v (e_th + (l tan(phi) / L) e_perp)` does not depend on `w` to first
//! order. Its half-planes have no `w` component, so the projection changes `v` alone (a
//! car brakes or backs off; it cannot swerve faster than its wheel turns), and the exact
//! check runs the car's own step, steering lag and rate limit included. Its fallback is
//! the same `(0, 0)`: at `v = 0` a car's pose, and so its point, stays where it is
//! whatever its wheel does.

use cohort_plant::{CarParams, Input, Model, SpeedLimit, State, clip_speed, rk4_step};

/// How many vehicles a sensor reports at most (the nearest ones).
pub const MAX_SENSED: usize = 16;

/// Projection rounds with growing margins before the vehicle stops.
pub const MAX_ROUNDS: usize = 8;

/// The filter's parameters (`[safety]` in a scenario).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetySpec {
    /// `D` (m): the smallest axle-to-axle distance the filter keeps.
    pub distance: f64,
    /// `gamma` (1/s) of the barrier condition; `gamma dt <= 1`.
    pub gain: f64,
    /// Sensing radius (m) around the look-ahead point.
    pub radius: f64,
    /// `l` (m): how far ahead of the axle the look-ahead point is.
    pub lookahead: f64,
    /// The plant the filter predicts.
    pub vehicle: Vehicle,
}

/// What differs between the plants the filter protects: the one-step prediction of a
/// held command and the look-ahead point's velocity as a linear function of `(v, w)`.
/// Both take the unicycle command `(v, w)`; the projection and the exact check around
/// them are shared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Vehicle {
    /// The kinematic unicycle (4.1).
    Unicycle,
    /// The car-like vehicle (4.2) with its steering actuator.
    Car(CarParams),
}

impl Vehicle {
    /// The filter's vehicle for a plant model; `None` for a model it cannot protect
    /// (the scalar integrators, the dynamic unicycle whose input is torques).
    pub fn of(model: &Model) -> Option<Vehicle> {
        match model {
            Model::Unicycle => Some(Vehicle::Unicycle),
            Model::CarLike(p) => Some(Vehicle::Car(*p)),
            _ => None,
        }
    }

    /// The plant model it predicts with.
    pub fn model(&self) -> Model {
        match self {
            Vehicle::Unicycle => Model::Unicycle,
            Vehicle::Car(p) => Model::CarLike(*p),
        }
    }

    /// The state after holding `u` for `dt`, as the plant computes it: the speed limit
    /// clips the command, then one RK4 step of (4.1) or (4.2) (the car's steering through
    /// `steering_command`, its lag and rate limit, are part of (4.2)'s right-hand side).
    pub fn predict(&self, own: &State, u: &Input, dt: f64, limit: Option<&SpeedLimit>) -> State {
        let applied = limit.map_or(*u, |limit| clip_speed(u, limit).0);
        rk4_step(&self.model(), own, &applied, dt)
    }

    /// `(Delta . dp'/dv, Delta . dp'/dw)` at `own` for the point `l` ahead of the axle,
    /// so that `Delta . p' = v a[0] + w a[1]`: `dp'/dv, dp'/dw = e_th, l e_perp` for the
    /// unicycle (4.1) and `e_th + (l tan(phi) / L) e_perp, 0` for the car (4.2), whose `w`
    /// reaches the heading only through the steering lag. The unicycle's is evaluated as
    /// `l (Delta . e_perp)`, the order every engine and the Python package use.
    pub fn point_velocity_along(&self, own: &State, l: f64, delta: [f64; 2]) -> [f64; 2] {
        let (s, c) = own[2].sin_cos();
        match self {
            Vehicle::Unicycle => [dot(delta, [c, s]), l * dot(delta, [-s, c])],
            Vehicle::Car(p) => {
                let k = l * own[3].tan() / p.wheelbase;
                [dot(delta, [c - k * s, s + k * c]), 0.0]
            }
        }
    }
}

impl SafetySpec {
    /// `Ds = D + 2 l`, the distance kept between look-ahead points.
    pub fn lookahead_distance(&self) -> f64 {
        self.distance + 2.0 * self.lookahead
    }
}

/// One vehicle a sensor sees: its id and its look-ahead point relative to the sensing
/// vehicle's, in the world frame (`p_j - p_i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensed {
    pub vehicle: usize,
    pub rel: [f64; 2],
}

/// The look-ahead point `l` ahead of a unicycle's axle.
pub fn lookahead_point(x: &State, l: f64) -> [f64; 2] {
    [x[0] + l * x[2].cos(), x[1] + l * x[2].sin()]
}

/// What vehicle `j` (1-based) senses among `states`: every other vehicle whose look-ahead
/// point is within `spec.radius` of its own, nearest first (ties by id), at most
/// [`MAX_SENSED`]. The plant computes it (a real robot's range sensor); the pair sees
/// each other symmetrically, with exactly opposite `rel`.
pub fn sense(states: &[State], j: usize, spec: &SafetySpec, out: &mut Vec<Sensed>) {
    out.clear();
    let l = spec.lookahead;
    let own = lookahead_point(&states[j - 1], l);
    let r2 = spec.radius * spec.radius;
    let mut near: Vec<(f64, Sensed)> = states
        .iter()
        .enumerate()
        .filter(|&(i, _)| i + 1 != j)
        .filter_map(|(i, x)| {
            let p = lookahead_point(x, l);
            let rel = [p[0] - own[0], p[1] - own[1]];
            let d2 = rel[0] * rel[0] + rel[1] * rel[1];
            (d2 <= r2).then_some((
                d2,
                Sensed {
                    vehicle: i + 1,
                    rel,
                },
            ))
        })
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.vehicle.cmp(&b.1.vehicle)));
    out.extend(near.into_iter().take(MAX_SENSED).map(|(_, s)| s));
}

/// What the filter did at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    /// The command to apply.
    pub input: Input,
    /// Whether it differs from the nominal one.
    pub active: bool,
    /// Whether no projection passed and the vehicle was stopped.
    pub stopped: bool,
}

/// A half-plane `a . u >= b` in look-ahead velocity space.
#[derive(Debug, Clone, Copy)]
struct Half {
    a: [f64; 2],
    b: f64,
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The Euclidean projection of `u0` onto the intersection of `halves`, or `None` if it is
/// empty. Exact for a 2-D convex polygon: the projection is `u0` itself, the projection
/// onto one edge's line, or a vertex (two lines' intersection); every candidate is
/// enumerated in a fixed order and the nearest feasible one wins (the first on a tie).
fn project(u0: [f64; 2], halves: &[Half]) -> Option<[f64; 2]> {
    let feasible = |u: [f64; 2]| {
        halves
            .iter()
            .all(|h| dot(h.a, u) >= h.b - 1e-12 * (1.0 + h.b.abs()))
    };
    let mut best: Option<([f64; 2], f64)> = None;
    let mut consider = |u: [f64; 2]| {
        let d = (u[0] - u0[0]).powi(2) + (u[1] - u0[1]).powi(2);
        if d.is_finite() && best.is_none_or(|(_, bd)| d < bd) && feasible(u) {
            best = Some((u, d));
        }
    };
    consider(u0);
    for h in halves {
        let n2 = dot(h.a, h.a);
        if n2 > 0.0 {
            let s = (h.b - dot(h.a, u0)) / n2;
            consider([u0[0] + s * h.a[0], u0[1] + s * h.a[1]]);
        }
    }
    for (m, g) in halves.iter().enumerate() {
        for h in &halves[m + 1..] {
            let det = g.a[0] * h.a[1] - g.a[1] * h.a[0];
            if det != 0.0 {
                let x = (g.b * h.a[1] - h.b * g.a[1]) / det;
                let y = (g.a[0] * h.b - h.a[0] * g.b) / det;
                consider([x, y]);
            }
        }
    }
    best.map(|(u, _)| u)
}

/// The filter of agent `i` for its vehicle (`spec.vehicle`) at state `own`: `nominal` if its
/// exact one-step prediction keeps every half-condition, else the nearest command (in
/// look-ahead velocity) that does (see the module doc). `sensed` holds the relative
/// look-ahead points `p_j - p_i` at this tick; `dt` is how long the command is held (the
/// plant's tick in lockstep, the control period in realtime); `limit` is the plant's
/// speed limit, which the prediction applies as the plant will.
///
/// `gamma dt` is capped at 1: the scenario check keeps `gamma timing.dt <= 1`, but a
/// realtime agent holds its command for a longer control period, and beyond 1 the
/// condition `h(k+1) >= (1 - gamma dt) h(k)` would let `h` change sign.
pub fn filter(
    spec: &SafetySpec,
    own: &State,
    nominal: Input,
    sensed: &[Sensed],
    dt: f64,
    limit: Option<&SpeedLimit>,
) -> Filtered {
    let gamma_dt = (spec.gain * dt).min(1.0);
    let l = spec.lookahead;
    let ds2 = spec.lookahead_distance().powi(2);
    let p0 = lookahead_point(own, l);
    // Per sensed vehicle: Delta = p_i - p_j and the required lower bound of Delta . d_i.
    let pairs: Vec<([f64; 2], f64)> = sensed
        .iter()
        .map(|s| {
            let delta = [-s.rel[0], -s.rel[1]];
            let h = dot(delta, delta) - ds2;
            (delta, -gamma_dt / 4.0 * h)
        })
        .collect();
    // Per pair: how far the exact displacement falls short of its half (<= 0: kept).
    let shortfall = |u: Input| -> Vec<f64> {
        let next = spec.vehicle.predict(own, &u, dt, limit);
        let p1 = lookahead_point(&next, l);
        let d = [p1[0] - p0[0], p1[1] - p0[1]];
        pairs
            .iter()
            .map(|&(delta, need)| need - dot(delta, d))
            .collect()
    };
    let keeps = |s: &[f64]| s.iter().all(|&x| x <= 0.0);
    if keeps(&shortfall(nominal)) {
        return Filtered {
            input: nominal,
            active: false,
            stopped: false,
        };
    }
    // p' = v dp'/dv + w dp'/dw: Delta . p' is linear in (v, w).
    let mut halves: Vec<Half> = pairs
        .iter()
        .map(|&(delta, need)| Half {
            a: spec.vehicle.point_velocity_along(own, l, delta),
            b: need / dt,
        })
        .collect();
    for _ in 0..MAX_ROUNDS {
        let Some(input) = project(nominal, &halves) else {
            break;
        };
        let short = shortfall(input);
        if keeps(&short) {
            return Filtered {
                input,
                active: true,
                stopped: false,
            };
        }
        // The linear model was too optimistic where the point turns: tighten those
        // half-planes by twice the miss (in velocity units) and project again.
        for (h, s) in halves.iter_mut().zip(short) {
            if s > 0.0 {
                h.b += 2.0 * s / dt + 1e-12;
            }
        }
    }
    Filtered {
        input: [0.0, 0.0],
        active: true,
        stopped: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: SafetySpec = SafetySpec {
        distance: 0.2,
        gain: 500.0,
        radius: 1.0,
        lookahead: 0.05,
        vehicle: Vehicle::Unicycle,
    };
    const DT: f64 = 1e-3;

    fn sensed_from(own: &State, other: &State) -> Vec<Sensed> {
        sensed_with(&SPEC, own, other)
    }

    fn h(a: &State, b: &State) -> f64 {
        h_with(&SPEC, a, b)
    }

    /// What `own` senses of `other` under `spec`.
    pub(super) fn sensed_with(spec: &SafetySpec, own: &State, other: &State) -> Vec<Sensed> {
        let mut out = Vec::new();
        sense(&[*own, *other], 1, spec, &mut out);
        out
    }

    /// `h` of the pair under `spec`.
    pub(super) fn h_with(spec: &SafetySpec, a: &State, b: &State) -> f64 {
        let (p, q) = (
            lookahead_point(a, spec.lookahead),
            lookahead_point(b, spec.lookahead),
        );
        (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) - spec.lookahead_distance().powi(2)
    }

    /// A seeded xorshift source of uniform numbers in `[lo, hi)`.
    pub(super) fn uniform_from(mut seed: u64) -> impl FnMut(f64, f64) -> f64 {
        move |lo, hi| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            lo + (hi - lo) * (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// A vehicle at heading `th` (steering `phi`) whose look-ahead point is `r` from the
    /// origin's (a vehicle parked at the origin, heading 0) at `bearing`.
    pub(super) fn near(r: f64, bearing: f64, th: f64, phi: f64, l: f64) -> State {
        [
            r * bearing.cos() + l - l * th.cos(),
            r * bearing.sin() - l * th.sin(),
            th,
            phi,
            0.0,
        ]
    }

    /// Two vehicles of `spec.vehicle` driven head-on at each other with `nominal` for
    /// `ticks`, filtered or not: the smallest `h` over the run, the agent-ticks the filter
    /// was active, and the final states. `check` sees every filtered command.
    pub(super) fn head_on(
        spec: &SafetySpec,
        nominal: Input,
        ticks: usize,
        with_filter: bool,
        mut check: impl FnMut(&Filtered),
    ) -> (f64, u32, State, State) {
        let model = spec.vehicle.model();
        let mut a: State = [-1.0, 0.001, 0.0, 0.0, 0.0];
        let mut b: State = [1.0, -0.001, std::f64::consts::PI, 0.0, 0.0];
        let mut min_h = f64::INFINITY;
        let mut active = 0;
        for _ in 0..ticks {
            let (ua, ub) = if with_filter {
                let fa = filter(spec, &a, nominal, &sensed_with(spec, &a, &b), DT, None);
                let fb = filter(spec, &b, nominal, &sensed_with(spec, &b, &a), DT, None);
                for f in [&fa, &fb] {
                    active += u32::from(f.active);
                    check(f);
                }
                (fa.input, fb.input)
            } else {
                (nominal, nominal)
            };
            a = rk4_step(&model, &a, &ua, DT);
            b = rk4_step(&model, &b, &ub, DT);
            min_h = min_h.min(h_with(spec, &a, &b));
        }
        (min_h, active, a, b)
    }

    /// The head-on run with and without the filter: `h >= 0` at every tick and the axles
    /// `D` apart with it, `h < 0` without (the negative control).
    pub(super) fn assert_head_on(
        spec: &SafetySpec,
        nominal: Input,
        ticks: usize,
        check: impl FnMut(&Filtered),
    ) {
        let (min_h, active, a, b) = head_on(spec, nominal, ticks, true, check);
        assert!(min_h >= 0.0, "h fell to {min_h}");
        assert!(active > 0);
        let axle = (a[0] - b[0]).hypot(a[1] - b[1]);
        assert!(axle >= spec.distance, "{axle}");
        let (min_h, ..) = head_on(spec, nominal, ticks, false, |_| {});
        assert!(min_h < 0.0, "the negative control did not collide: {min_h}");
    }

    #[test]
    fn far_apart_the_nominal_command_passes_unchanged() {
        let own = [0.0, 0.0, 0.0, 0.0, 0.0];
        let other = [0.8, 0.0, std::f64::consts::PI, 0.0, 0.0];
        let s = sensed_from(&own, &other);
        assert_eq!(s.len(), 1);
        let f = filter(&SPEC, &own, [1.0, 0.3], &s, DT, None);
        assert_eq!(
            f,
            Filtered {
                input: [1.0, 0.3],
                active: false,
                stopped: false
            }
        );
        // Out of range: not sensed at all.
        let far = [3.0, 0.0, 0.0, 0.0, 0.0];
        assert!(sensed_from(&own, &far).is_empty());
    }

    #[test]
    fn sensing_is_symmetric_nearest_first_and_capped() {
        let states: Vec<State> = (0..20)
            .map(|i| [0.01 * i as f64, 0.0, 0.0, 0.0, 0.0])
            .collect();
        let mut out = Vec::new();
        sense(&states, 5, &SPEC, &mut out);
        assert_eq!(out.len(), MAX_SENSED);
        assert_eq!(out[0].vehicle, 4);
        assert_eq!(out[1].vehicle, 6);
        let mut back = Vec::new();
        sense(&states, 4, &SPEC, &mut back);
        let me = back.iter().find(|s| s.vehicle == 5).expect("5 sensed by 4");
        assert_eq!(me.rel, [-out[0].rel[0], -out[0].rel[1]]);
    }

    #[test]
    fn projection_is_exact_on_one_and_two_constraints() {
        // One half-plane x >= 1 from (0, 0): (1, 0).
        let one = [Half {
            a: [1.0, 0.0],
            b: 1.0,
        }];
        assert_eq!(project([0.0, 0.0], &one), Some([1.0, 0.0]));
        // Corner x >= 1, y >= 2 from (0, 0): the vertex.
        let two = [
            one[0],
            Half {
                a: [0.0, 1.0],
                b: 2.0,
            },
        ];
        assert_eq!(project([0.0, 0.0], &two), Some([1.0, 2.0]));
        // x >= 1 and -x >= 0: empty.
        let empty = [
            one[0],
            Half {
                a: [-1.0, 0.0],
                b: 0.0,
            },
        ];
        assert_eq!(project([0.0, 0.0], &empty), None);
    }

    /// Two vehicles driven head-on at each other at 2 m/s with the filter keep `h >= 0`
    /// at every tick; the same without it (the negative control) collide.
    #[test]
    fn head_on_pair_keeps_the_distance_at_every_tick_and_collides_without() {
        assert_head_on(&SPEC, [2.0, 0.0], 2000, |_| {});
    }

    /// Under a plant-side speed limit the filter predicts the clipped command, as the plant
    /// applies it. Vehicles placed just outside the unsafe set of a parked one, with
    /// random headings and nominal commands far beyond the limit: what the plant applies
    /// never takes `h` below 0. The negative control: the same filter blind to the limit
    /// passes commands whose clipped version enters the unsafe set.
    #[test]
    fn a_speed_limit_is_part_of_the_prediction() {
        let limit = SpeedLimit {
            v_max: 1.0,
            w_max: 1.0,
        };
        let b: State = [0.0, 0.0, 0.0, 0.0, 0.0];
        let ds = SPEC.lookahead_distance();
        let mut uniform = uniform_from(0x2545_f491_4f6c_dd1d);
        let (mut aware, mut blind) = (0, 0);
        for _ in 0..20_000 {
            let (bearing, r, th) = (
                uniform(-3.2, 3.2),
                ds + uniform(0.0, 0.002),
                uniform(-3.2, 3.2),
            );
            let a = near(r, bearing, th, 0.0, SPEC.lookahead);
            let nominal = [uniform(-20.0, 20.0), uniform(-60.0, 60.0)];
            let sensed = sensed_from(&a, &b);
            for (known, count) in [(Some(&limit), &mut aware), (None, &mut blind)] {
                let f = filter(&SPEC, &a, nominal, &sensed, DT, known);
                let applied = clip_speed(&f.input, &limit).0;
                let next = rk4_step(&Model::Unicycle, &a, &applied, DT);
                *count += usize::from(h(&next, &b) < 0.0);
            }
        }
        assert_eq!(
            aware, 0,
            "the limit-aware filter let {aware} cases into the unsafe set"
        );
        assert!(
            blind > 0,
            "the negative control never entered the unsafe set"
        );
    }

    /// A realtime agent holds its command for a control period longer than the plant's
    /// tick; `gamma dt` is capped at 1 there, so the sampled condition still keeps `h >= 0`.
    #[test]
    fn a_long_hold_caps_gamma_dt() {
        let hold = 0.01;
        assert!(SPEC.gain * hold > 1.0);
        let mut a: State = [-1.0, 0.001, 0.0, 0.0, 0.0];
        let mut b: State = [1.0, -0.001, std::f64::consts::PI, 0.0, 0.0];
        let mut min_h = f64::INFINITY;
        for _ in 0..200 {
            let fa = filter(&SPEC, &a, [2.0, 0.0], &sensed_from(&a, &b), hold, None);
            let fb = filter(&SPEC, &b, [2.0, 0.0], &sensed_from(&b, &a), hold, None);
            a = rk4_step(&Model::Unicycle, &a, &fa.input, hold);
            b = rk4_step(&Model::Unicycle, &b, &fb.input, hold);
            min_h = min_h.min(h(&a, &b));
        }
        assert!(min_h >= 0.0, "h fell to {min_h}");
    }

    /// The continuous-time condition on the nominal derivative is not enough with a fast
    /// turning command held for a tick; the exact-prediction check is: a spinning vehicle
    /// next to the boundary never enters the unsafe set.
    /// The negative control of the sampled-data condition: the continuous-time filter
    /// (`Delta . p' >= -(gamma / 4) h` on the linear model, no exact check) with the
    /// gain that settles Sim. II in continuous time (`gamma = 1e4`, `gamma dt = 10`) lets
    /// the same fast-turning vehicle into the unsafe set.
    #[test]
    fn the_linear_model_alone_enters_the_unsafe_set() {
        let other: State = [0.0, 0.0, 0.0, 0.0, 0.0];
        let mut own: State = [0.41, 0.0, std::f64::consts::PI, 0.0, 0.0];
        let mut min_h = f64::INFINITY;
        for k in 0..3000 {
            let w = if k % 2 == 0 { 300.0 } else { -300.0 };
            let nominal = [30.0, w];
            let sensed = sensed_from(&own, &other);
            let (s, c) = own[2].sin_cos();
            let halves: Vec<Half> = sensed
                .iter()
                .map(|x| {
                    let delta = [-x.rel[0], -x.rel[1]];
                    let h = dot(delta, delta) - SPEC.lookahead_distance().powi(2);
                    Half {
                        a: [dot(delta, [c, s]), SPEC.lookahead * dot(delta, [-s, c])],
                        b: -1e4 / 4.0 * h,
                    }
                })
                .collect();
            let u = project(nominal, &halves).unwrap_or([0.0, 0.0]);
            own = rk4_step(&Model::Unicycle, &own, &u, DT);
            min_h = min_h.min(h(&own, &other));
        }
        assert!(min_h < 0.0, "the linear filter kept h >= 0: {min_h}");
    }

    #[test]
    fn fast_turning_commands_are_checked_on_the_exact_step() {
        let other: State = [0.0, 0.0, 0.0, 0.0, 0.0];
        let mut own: State = [0.41, 0.0, std::f64::consts::PI, 0.0, 0.0];
        for k in 0..3000 {
            let w = if k % 2 == 0 { 300.0 } else { -300.0 };
            let nominal = [30.0, w];
            let f = filter(&SPEC, &own, nominal, &sensed_from(&own, &other), DT, None);
            own = rk4_step(&Model::Unicycle, &own, &f.input, DT);
            assert!(h(&own, &other) >= 0.0, "tick {k}: h = {}", h(&own, &other));
        }
    }
}

#[cfg(test)]
mod car_tests {
    use super::tests::{assert_head_on, h_with, near, sensed_with, uniform_from};
    use super::*;

    /// Simulation II's cars (`scenarios/sim2-car.toml`).
    const CAR: CarParams = CarParams {
        wheelbase: 0.3,
        phi_max: 0.6,
        phi_rate_max: 3.0,
        steer_lag: 0.05,
    };
    const SPEC: SafetySpec = SafetySpec {
        distance: 0.3,
        gain: 500.0,
        radius: 1.0,
        lookahead: 0.05,
        vehicle: Vehicle::Car(CAR),
    };
    const DT: f64 = 1e-3;

    fn h(a: &State, b: &State) -> f64 {
        h_with(&SPEC, a, b)
    }

    fn car_step(x: &State, u: &Input) -> State {
        rk4_step(&Model::CarLike(CAR), x, u, DT)
    }

    #[test]
    fn the_vehicle_follows_the_model() {
        assert_eq!(Vehicle::of(&Model::Unicycle), Some(Vehicle::Unicycle));
        assert_eq!(Vehicle::of(&Model::CarLike(CAR)), Some(Vehicle::Car(CAR)));
        assert_eq!(Vehicle::of(&Model::SingleIntegrator), None);
        // The car's point velocity: straight wheel, heading 0: p' = v (1, 0), none from w.
        let car = Vehicle::Car(CAR);
        let along = |x: &State, delta| car.point_velocity_along(x, 0.05, delta);
        assert_eq!(along(&[0.0; 5], [1.0, 0.0]), [1.0, 0.0]);
        assert_eq!(along(&[0.0; 5], [0.0, 1.0]), [0.0, 0.0]);
        // Full lock: the point also moves sideways at l tan(phi) / L per m/s.
        let sideways = along(&[0.0, 0.0, 0.0, 0.6, 0.0], [0.0, 1.0])[0];
        assert!(
            (sideways - 0.05 * 0.6f64.tan() / 0.3).abs() < 1e-15,
            "{sideways}"
        );
        // The unicycle's: l (Delta . e_perp), the grouping the thesis scenarios' bits need.
        let th: f64 = 0.7;
        let (s, c) = th.sin_cos();
        let delta = [0.3, -0.2];
        let u = Vehicle::Unicycle.point_velocity_along(&[0.0, 0.0, th, 0.0, 0.0], 0.05, delta);
        assert_eq!(u[1], 0.05 * dot(delta, [-s, c]));
    }

    /// Two cars driven head-on at 1 m/s with the filter keep `h >= 0` at every tick (the
    /// filter brakes them: `w` passes unchanged unless the car is stopped); the same
    /// without it (the negative control) collide.
    #[test]
    fn head_on_cars_keep_the_distance_at_every_tick_and_collide_without() {
        let nominal = [1.0, 0.2];
        assert_head_on(&SPEC, nominal, 2500, |f| {
            if !f.stopped {
                assert_eq!(f.input[1], nominal[1], "a car's filter only brakes");
            }
        });
    }

    /// Cars placed just outside the unsafe set of a parked one, with random headings,
    /// steering angles, speed limit and nominal commands: what the car's plant does with
    /// the filtered command never takes `h` below 0. The negative control: the unicycle's
    /// filter on the same cars (it predicts (4.1) and believes `w` turns the point away)
    /// lets some into the unsafe set.
    #[test]
    fn the_car_filter_predicts_the_cars_own_step() {
        let limit = SpeedLimit {
            v_max: 1.5,
            w_max: 1.5,
        };
        let b: State = [0.0, 0.0, 0.0, 0.0, 0.0];
        let ds = SPEC.lookahead_distance();
        let mut uniform = uniform_from(0x9e37_79b9_7f4a_7c15);
        let blind_spec = SafetySpec {
            vehicle: Vehicle::Unicycle,
            ..SPEC
        };
        let (mut aware, mut blind, mut stopped) = (0, 0, 0);
        for _ in 0..20_000 {
            let (bearing, r, th, phi) = (
                uniform(-3.2, 3.2),
                ds + uniform(0.0, 0.002),
                uniform(-3.2, 3.2),
                uniform(-0.6, 0.6),
            );
            let a = near(r, bearing, th, phi, SPEC.lookahead);
            let nominal = [uniform(-3.0, 3.0), uniform(-10.0, 10.0)];
            for (spec, car_aware) in [(&SPEC, true), (&blind_spec, false)] {
                let f = filter(
                    spec,
                    &a,
                    nominal,
                    &sensed_with(spec, &a, &b),
                    DT,
                    Some(&limit),
                );
                let next = car_step(&a, &clip_speed(&f.input, &limit).0);
                let entered = usize::from(h(&next, &b) < 0.0);
                if car_aware {
                    aware += entered;
                    stopped += usize::from(f.stopped);
                } else {
                    blind += entered;
                }
            }
        }
        assert_eq!(
            aware, 0,
            "the car filter let {aware} cases into the unsafe set"
        );
        assert!(
            blind > 0,
            "the negative control never entered the unsafe set"
        );
        // Braking is almost always enough: the fallback is rare.
        assert!(stopped < 1000, "{stopped} stops");
    }
}
