//! Closed-loop tests of the Ch. 4 laws on kinematic unicycles: Thm 4.4 (single vehicle),
//! the cascade law (Thm 4.5-4.7, Sim. I) and the novel law (Thm 4.8-4.10, Sim. II).

mod common;

use std::f64::consts::FRAC_PI_2;

use cohort_agents::{Agent, LawSpec};
use cohort_plant::Model;
use common::{SIM1_EDGES, Sim, polygon};

fn cascade() -> LawSpec {
    LawSpec::Cascade {
        k2: 3.0,
        k3: 9.0,
        p1: 1.0,
        p2: 1.0,
        torque: None,
    }
}

fn novel(rho1: f64) -> LawSpec {
    novel_layered(rho1, 0.0)
}

fn novel_layered(rho1: f64, boundary_layer: f64) -> LawSpec {
    LawSpec::Novel {
        alpha1: 2.0,
        ku: 4.0,
        rho1,
        rho2: 2.0,
        boundary_layer,
        torque: None,
    }
}

/// Sim. II with the novel law and boundary layer `layer`: the worst position error and
/// the worst tick-to-tick jump of any follower's `v` on [10, 20] s.
fn sim2_steady_state(layer: f64) -> (f64, f64) {
    let mut sim = Sim::vehicles(
        Model::Unicycle,
        &novel_layered(2.0, layer),
        &SIM1_EDGES,
        polygon(5, 0.5, FRAC_PI_2),
    );
    let (mut pos, mut jump) = (0.0f64, 0.0f64);
    let mut last_v: Vec<f64> = Vec::new();
    sim.run(20.0, |s| {
        let v: Vec<f64> = s.last_inputs.iter().map(|u| u[0]).collect();
        if s.t() >= 10.0 {
            pos = pos.max(s.position_error());
            for (a, b) in v.iter().zip(&last_v) {
                jump = jump.max((a - b).abs());
            }
        }
        last_v = v;
    });
    (pos, jump)
}

#[test]
fn sim2_novel_boundary_layer_removes_the_chattering() {
    // The pure sign chatters: v jumps by tens of m/s from one tick to the next.
    let (pos0, jump0) = sim2_steady_state(0.0);
    // With a layer, v is continuous (jumps of O(dt)) and the error stays in a band that
    // shrinks with the layer: ultimate boundedness instead of sliding.
    let (pos1, jump1) = sim2_steady_state(0.01);
    let (pos5, jump5) = sim2_steady_state(0.05);
    eprintln!(
        "sim2 novel on [10, 20] s: layer 0: pos {pos0:e}, |dv| {jump0}; \
         layer 0.01: pos {pos1:e}, |dv| {jump1}; layer 0.05: pos {pos5:e}, |dv| {jump5}"
    );
    assert!(jump0 > 10.0, "{jump0}");
    assert!(jump1 < 0.05 && jump5 < 0.05, "{jump1} {jump5}");
    assert!(pos1 < pos5 && pos5 < 0.15, "{pos1} {pos5}");
}

#[test]
fn thm_4_4_single_vehicle_tracks_the_circle() {
    let spec = LawSpec::SingleVehicle {
        k1: 2.0,
        k2: 3.0,
        k3: 9.0,
    };
    let mut sim = Sim::vehicles(Model::Unicycle, &spec, &[(1, 0)], vec![[0.3, -0.2]]);
    sim.run(20.0, |_| {});
    let (pos, head) = (sim.position_error(), sim.heading_error());
    eprintln!("thm 4.4 at 20 s: pos {pos:e}, heading {head:e}");
    assert!(pos < 1e-4 && head < 1e-6, "{pos} {head}");
}

#[test]
fn sim1_cascade() {
    let mut sim = Sim::vehicles(
        Model::Unicycle,
        &cascade(),
        &SIM1_EDGES,
        polygon(5, 0.5, FRAC_PI_2),
    );
    sim.run(20.0, |_| {});
    let (pos, head) = (sim.position_error(), sim.heading_error());
    eprintln!("sim1-cascade at 20 s: pos {pos:e}, heading {head:e}");
    assert!(pos < 1e-3 && head < 1e-4, "{pos} {head}");
    // The estimators found the leader's u10 = 0.5 and d20 = k3 u10 q30 = 9.
    for a in &sim.agents {
        let d = a.extra_values();
        assert!(
            (d[0] - 0.5).abs() < 1e-3 && (d[1] - 9.0).abs() < 1e-2,
            "{d:?}"
        );
    }
}

#[test]
fn sim1_cascade_negative_control_without_leader_link() {
    // Drop 1<-0: no spanning tree from the leader, nobody can track.
    let edges: Vec<_> = SIM1_EDGES
        .iter()
        .copied()
        .filter(|&(_, s)| s != 0)
        .collect();
    let mut sim = Sim::vehicles(
        Model::Unicycle,
        &cascade(),
        &edges,
        polygon(5, 0.5, FRAC_PI_2),
    );
    sim.run(20.0, |_| {});
    let pos = sim.position_error();
    eprintln!("sim1-cascade without leader: pos {pos}");
    assert!(pos > 0.5, "{pos}");
}

#[test]
fn sim2_novel() {
    let mut sim = Sim::vehicles(
        Model::Unicycle,
        &novel(2.0),
        &SIM1_EDGES,
        polygon(5, 0.5, FRAC_PI_2),
    );
    let mut worst = (0.0f64, 0.0f64);
    sim.run(20.0, |s| {
        if s.t() >= 10.0 {
            worst.0 = worst.0.max(s.position_error());
            worst.1 = worst.1.max(s.heading_error());
        }
    });
    eprintln!(
        "sim2-novel on [10, 20] s: pos {:e}, heading {:e}",
        worst.0, worst.1
    );
    assert!(worst.0 < 0.03 && worst.1 < 0.005, "{worst:?}");
}

#[test]
fn sim2_novel_negative_control_rho1_below_leader_rate() {
    // rho1 = 0.6 < alpha1 u10 = 1: zeta1 cannot follow the ramp zeta10.
    let mut sim = Sim::vehicles(
        Model::Unicycle,
        &novel(0.6),
        &SIM1_EDGES,
        polygon(5, 0.5, FRAC_PI_2),
    );
    let mut worst = 0.0f64;
    sim.run(20.0, |s| {
        if s.t() >= 10.0 {
            worst = worst.max(s.heading_error());
        }
    });
    let last = sim.heading_error();
    eprintln!("sim2-novel rho1 = 0.6: heading max {worst}, final {last}");
    assert!(last > 0.6 && last < 1.0, "{last}");
}

#[test]
fn broadcast_slots() {
    let own = [1.0, -3.0, 0.25, 0.0, 0.0];
    let a = Agent::new(&cascade(), [0.0, 0.0]);
    let q = cohort_plant::chained::to_chained(own[0], own[1], own[2], 0.0, 0.0);
    assert_eq!(a.broadcast(&own), [q[0], 0.0, 0.0, 0.0]);
    assert_eq!(Agent::extra_columns(&cascade()), ["d1", "d2"]);
    let n = Agent::new(&novel(2.0), [0.0, 0.0]);
    // zeta1 = 0: u1 = -alpha1 q1, z2 = q2 + ku u1 q3.
    let z2 = q[1] + 4.0 * (-2.0 * q[0]) * q[2];
    assert_eq!(n.broadcast(&own), [0.0, z2, 0.0, 0.0]);
    assert_eq!(Agent::extra_columns(&novel(2.0)), ["zeta1"]);
    assert_eq!(n.extra_values(), vec![0.0]);
}

#[test]
fn harness_circle_is_the_leader_crates_circle() {
    let circle = cohort_leader::Trajectory::Circle {
        center: [0.0, 0.0],
        radius: 2.0,
        omega: 0.5,
    };
    for i in 0..200 {
        let t = 0.1 * i as f64;
        let (a, b) = (circle.sample(t), common::circle(t));
        let diff = a
            .pose
            .iter()
            .zip(&b.pose)
            .chain(a.vel.iter().zip(&b.vel))
            .chain(a.acc.iter().zip(&b.acc))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-12, "t {t}: {a:?} vs {b:?}");
    }
}

#[test]
fn rate_demands_on_the_leader_crates_figure_eight() {
    // The analytic rates from (pose, vel, acc) against central differences of the
    // leader values along the leader crate's samples.
    let eight = cohort_leader::Trajectory::FigureEight {
        center: [0.5, -0.3],
        a: 3.0,
        b: 1.5,
        omega: 0.3,
    };
    let (k2, k3, alpha1, ku) = (3.0, 9.0, 2.0, 4.0);
    let spec_c = LawSpec::Cascade {
        k2,
        k3,
        p1: 1.0,
        p2: 1.0,
        torque: None,
    };
    let spec_n = LawSpec::Novel {
        alpha1,
        ku,
        rho1: 1.0,
        rho2: 1.0,
        boundary_layer: 0.0,
        torque: None,
    };
    let values = |t: f64| {
        let c = cohort_agents::LeaderChained::from_sample(&eight.sample(t));
        [
            c.u1,
            c.u2 + k2 * c.q[1] + k3 * c.u1 * c.q[2],
            c.u1 + alpha1 * c.q[0],
            c.q[1] + ku * c.u1 * c.q[2],
        ]
    };
    let h = 1e-5;
    for i in 0..60 {
        let t = 0.35 * i as f64;
        let s = eight.sample(t);
        let mut analytic: Vec<f64> = cohort_agents::rate_demands(&spec_c, &s)
            .iter()
            .map(|d| d.demand)
            .collect();
        analytic.extend(
            cohort_agents::rate_demands(&spec_n, &s)
                .iter()
                .map(|d| d.demand),
        );
        let (fwd, bwd) = (values(t + h), values(t - h));
        for k in 0..4 {
            let numeric = ((fwd[k] - bwd[k]) / (2.0 * h)).abs();
            assert!(
                (analytic[k] - numeric).abs() < 1e-5 * (1.0 + numeric),
                "t {t}, demand {k}: {} vs {numeric}",
                analytic[k]
            );
        }
    }
}
