//! Closed-loop tests of the Ch. 5 torque laws on dynamic unicycles: exact (Thm 5.1),
//! robust (Thm 5.2) and adaptive (Thm 5.3), the Lyapunov function of Thm 5.1, the
//! analytic cascade `eta'`, and the ill-conditioned negative control.

mod common;

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

use cohort_agents::{Agent, EtaDerivative, LawSpec, TorqueLaw, TorqueSpec};
use cohort_plant::chained_dynamics::mass_matrix;
use cohort_plant::{DynamicParams, Model};
use common::{DT, NOMINAL, SIM1_EDGES, SIM3_EDGES, Sim, TRUTH, polygon};
use nalgebra::Vector2;

fn cascade(p: f64, law: TorqueLaw, k: f64, nominal: DynamicParams) -> LawSpec {
    LawSpec::Cascade {
        k2: 3.0,
        k3: 9.0,
        p1: p,
        p2: p,
        torque: Some(TorqueSpec {
            law,
            k,
            nominal,
            eta_derivative: EtaDerivative::Analytic,
        }),
    }
}

fn sim3(spec: &LawSpec, truth: DynamicParams) -> Sim {
    Sim::vehicles(
        Model::DynamicUnicycle(truth),
        spec,
        &SIM3_EDGES,
        polygon(4, 0.5, FRAC_PI_4),
    )
}

fn adaptive(projection: [f64; 2]) -> LawSpec {
    LawSpec::Novel {
        alpha1: 1.0,
        ku: 1.0,
        rho1: 1.0,
        rho2: 0.5,
        boundary_layer: 0.0,
        torque: Some(TorqueSpec {
            law: TorqueLaw::Adaptive {
                gamma: [1.0, 1.0],
                projection,
            },
            k: 20.0,
            nominal: NOMINAL,
            eta_derivative: EtaDerivative::Filter { wf: 30.0 },
        }),
    }
}

#[test]
fn sim3_exact() {
    let mut sim = sim3(&cascade(1.0, TorqueLaw::Exact, 20.0, TRUTH), TRUTH);
    sim.run(20.0, |_| {});
    let (pos, head) = (sim.position_error(), sim.heading_error());
    eprintln!("sim3-exact at 20 s: pos {pos:e}, heading {head:e}");
    assert!(pos < 1e-3, "{pos}");
}

#[test]
fn sim3_exact_with_command_filter() {
    // The cascade law also accepts the command filter in place of the analytic eta'.
    let mut spec = cascade(1.0, TorqueLaw::Exact, 20.0, TRUTH);
    if let LawSpec::Cascade {
        torque: Some(t), ..
    } = &mut spec
    {
        t.eta_derivative = EtaDerivative::Filter { wf: 30.0 };
    }
    let mut sim = sim3(&spec, TRUTH);
    sim.run(20.0, |_| {});
    let pos = sim.position_error();
    eprintln!("sim3-exact, filtered eta', at 20 s: pos {pos:e}");
    assert!(pos < 1e-3, "{pos}");
}

#[test]
fn sim3_robust() {
    let law = TorqueLaw::Robust {
        beta: [0.3, 0.3],
        boundary_layer: 0.0,
    };
    let mut sim = sim3(&cascade(1.0, law, 20.0, NOMINAL), TRUTH);
    sim.run(20.0, |_| {});
    let (pos, head) = (sim.position_error(), sim.heading_error());
    eprintln!("sim3-robust at 20 s: pos {pos:e}, heading {head:e}");
    assert!(pos < 1e-3, "{pos}");
}

#[test]
fn sim3_robust_with_boundary_layer() {
    let law = TorqueLaw::Robust {
        beta: [0.3, 0.3],
        boundary_layer: 0.05,
    };
    let mut sim = sim3(&cascade(1.0, law, 20.0, NOMINAL), TRUTH);
    sim.run(20.0, |_| {});
    let pos = sim.position_error();
    eprintln!("sim3-robust, boundary layer 0.05, at 20 s: pos {pos:e}");
    assert!(pos < 1e-3, "{pos}");
}

#[test]
fn sim3_adaptive() {
    let spec = adaptive([0.1, 10.0]);
    assert_eq!(Agent::extra_columns(&spec), ["zeta1", "m_hat", "I_hat"]);
    let mut sim = Sim::vehicles(
        Model::DynamicUnicycle(TRUTH),
        &spec,
        &SIM1_EDGES,
        polygon(5, 0.5, FRAC_PI_2),
    );
    let mut worst = 0.0f64;
    sim.run(40.0, |s| {
        if s.t() >= 30.0 {
            worst = worst.max(s.position_error());
        }
    });
    let a_hat: Vec<[f64; 2]> = sim
        .agents
        .iter()
        .map(|a| {
            let v = a.extra_values();
            [v[1], v[2]]
        })
        .collect();
    eprintln!("sim3-adaptive on [30, 40] s: pos {worst:e}; (m_hat, I_hat) {a_hat:?}");
    assert!(worst < 0.05, "{worst}");
    for [m_hat, _] in a_hat {
        assert!((m_hat - 1.0).abs() < 0.05, "m_hat {m_hat}");
    }
}

fn run_adaptive(spec: &LawSpec) -> (Sim, f64, f64) {
    let mut sim = Sim::vehicles(
        Model::DynamicUnicycle(TRUTH),
        spec,
        &SIM1_EDGES,
        polygon(5, 0.5, FRAC_PI_2),
    );
    let (mut worst, mut lowest) = (0.0f64, f64::INFINITY);
    sim.run(40.0, |s| {
        if s.t() >= 30.0 {
            worst = worst.max(s.position_error());
        }
        for a in &s.agents {
            lowest = lowest.min(a.extra_values()[1]);
        }
    });
    (sim, worst, lowest)
}

#[test]
fn sim3_adaptive_negative_control_without_adaptation_or_projection() {
    // Gamma = 0: the estimate stays at the nominal 0.8, so "m_hat -> 1" comes from the
    // adaptation law. (Tracking alone converges anyway on the circle, where Y a -> 0.)
    let frozen = match adaptive([0.1, 10.0]) {
        LawSpec::Novel {
            alpha1,
            ku,
            rho1,
            rho2,
            boundary_layer,
            torque: Some(mut t),
        } => {
            t.law = TorqueLaw::Adaptive {
                gamma: [0.0, 0.0],
                projection: [0.1, 10.0],
            };
            LawSpec::Novel {
                alpha1,
                ku,
                rho1,
                rho2,
                boundary_layer,
                torque: Some(t),
            }
        }
        other => other,
    };
    let (sim, _, _) = run_adaptive(&frozen);
    for a in &sim.agents {
        assert_eq!(a.extra_values()[1..], [0.8, 0.8]);
    }
    // With the projection box the estimate never leaves [0.1, 10]; without it, the
    // transient drives m_hat negative (docs/control-laws.md §8.5).
    let (_, _, boxed) = run_adaptive(&adaptive([0.1, 10.0]));
    let (_, worst, free) = run_adaptive(&adaptive([f64::MIN, f64::MAX]));
    eprintln!("lowest m_hat: projected {boxed}, unprojected {free} (pos on [30, 40] s {worst:e})");
    assert!(boxed >= 0.1, "{boxed}");
    assert!(free < 0.0, "{free}");
}

#[test]
fn ill_conditioned_exact_law_diverges() {
    // m = 10, I = 0.5 (truth = controller) with a scalar k = 5 (docs/control-laws.md
    // §2.5):
    // lambda_min(M) ~ I / (q3^2 + 1) shrinks with the distance from the origin while
    // lambda_max ~ m q3^2 grows, so ut decays at k / lambda_max (slowly) along one
    // direction and the held torque over-corrects (k dt / lambda_min > 2) along the
    // other. The transient is chaotic (1e-14 in a start pose changes the outcome), so
    // "diverges" is tested as: a huge excursion or non-finite states, and no
    // convergence, where the well-conditioned truth converges to 1e-5.
    let heavy = DynamicParams {
        m: 10.0,
        inertia: 0.5,
        ..TRUTH
    };
    let mut sim = sim3(&cascade(1.0, TorqueLaw::Exact, 5.0, heavy), heavy);
    let mut worst = 0.0f64;
    sim.run(20.0, |s| {
        let e = s.position_error();
        worst = if e.is_finite() {
            worst.max(e)
        } else {
            f64::INFINITY
        };
    });
    let last = sim.position_error();
    eprintln!("ill-conditioned: max position error {worst}, at 20 s {last}");
    // Start error 3.5 m; scenario scale (radius 2 m, polygon 0.5 m).
    assert!(worst > 20.0, "{worst}");
    assert!(last.is_nan() || last >= 1.0, "{last}");
}

/// `V = 1/2 ut' M ut` with the true M, per vehicle, along a sim3-exact run.
fn lyapunov_history(spec: &LawSpec, t_end: f64, dt: f64) -> Vec<[f64; 4]> {
    let mut sim = sim3(spec, TRUTH);
    sim.dt = dt;
    let mut history = Vec::new();
    sim.run(t_end, |s| {
        if s.k == 0 {
            return;
        }
        let mut v = [0.0; 4];
        for (vj, a) in v.iter_mut().zip(&s.agents) {
            // The stage stored the q and ut of the tick just taken.
            let d = a.diagnostics().expect("dynamic law");
            let ut = Vector2::new(d.ut[0], d.ut[1]);
            *vj = 0.5 * (ut.transpose() * mass_matrix(d.q[2], TRUTH.m, TRUTH.inertia) * ut)[0];
        }
        history.push(v);
    });
    history
}

/// `Err(i)` if `seq` rises at `i` while above `floor`, or exceeds `floor` again after
/// having reached it.
fn decreases_to_floor(seq: &[f64], floor: f64) -> Result<(), usize> {
    let mut reached = false;
    for (i, w) in seq.windows(2).enumerate() {
        reached |= w[0] <= floor;
        let ok = if reached { w[1] <= floor } else { w[1] < w[0] };
        if !ok {
            return Err(i + 1);
        }
    }
    Ok(())
}

fn series(history: &[[f64; 4]], j: usize) -> Vec<f64> {
    history.iter().map(|v| v[j]).collect()
}

#[test]
fn exact_law_lyapunov_function_decreases_smooth_estimators() {
    // Thm 5.1: dV/dt = -k |ut|^2 (dM/dt - 2C is skew). With p1 = p2 = 0 nothing
    // switches, so V must fall at every tick down to the residual of the zero-order
    // hold (u' = eta' only at the start of each tick, leaving ut ~ dt lambda(M) eta'' /
    // 2k, so V ~ dt^2) and then stay under it. The floor scales as dt^2: the same test
    // at dt/2 passes with a 4x lower floor.
    for (dt, floor) in [(DT, 4e-6), (DT / 2.0, 1e-6)] {
        let history = lyapunov_history(&cascade(0.0, TorqueLaw::Exact, 20.0, TRUTH), 20.0, dt);
        for j in 0..4 {
            let v = series(&history, j);
            let (v0, v_end) = (v[0], v[v.len() - 1]);
            eprintln!(
                "p = 0, dt {dt}, vehicle {}: V(0) {v0:e}, V(20) {v_end:e}",
                j + 1
            );
            assert!(v0 > 1.0, "{v0}");
            assert_eq!(
                decreases_to_floor(&v, floor),
                Ok(()),
                "dt {dt}, vehicle {}",
                j + 1
            );
            assert!(v_end < 1e-15, "{v_end}");
        }
    }
}

#[test]
fn exact_law_lyapunov_function_decreases_sim3_exact() {
    // With p1 = p2 = 1 the estimators chatter once in sliding mode: eta' switches every
    // tick and the hold leaves a ripple on V. V still falls at every tick until it is
    // 1e-3 V(0), and its maximum over each 0.1 s block falls until the ripple floor
    // (1e-7, ten orders below V(0) of the worst vehicle) and stays under it.
    let history = lyapunov_history(&cascade(1.0, TorqueLaw::Exact, 20.0, TRUTH), 20.0, DT);
    for j in 0..4 {
        let v = series(&history, j);
        let blocks: Vec<f64> = v
            .chunks(100)
            .map(|c| c.iter().copied().fold(0.0, f64::max))
            .collect();
        let v0 = v[0];
        eprintln!(
            "p = 1, vehicle {}: V(0) {v0:e}, max over the last second {:e}",
            j + 1,
            blocks[blocks.len() - 10..]
                .iter()
                .copied()
                .fold(0.0, f64::max)
        );
        assert!(v0 > 1.0, "{v0}");
        assert_eq!(
            decreases_to_floor(&v, 1e-3 * v0),
            Ok(()),
            "ticks, vehicle {}",
            j + 1
        );
        assert_eq!(
            decreases_to_floor(&blocks, 1e-7),
            Ok(()),
            "blocks, vehicle {}",
            j + 1
        );
    }
}

#[test]
fn cascade_analytic_eta_dot_matches_finite_difference() {
    // With p1 = p2 = 0 eta is smooth; the analytic eta' of docs/control-laws.md §8.2 must
    // match the difference quotient of eta along the run (trapezoid: O(dt) from the
    // Euler estimators, O(dt^2) from the RK4 plant).
    let mut sim = sim3(&cascade(0.0, TorqueLaw::Exact, 20.0, TRUTH), TRUTH);
    let mut trace: Vec<Vec<([f64; 2], [f64; 2])>> = Vec::new();
    sim.run(10.0, |s| {
        if s.k > 0 {
            trace.push(
                s.agents
                    .iter()
                    .map(|a| {
                        let d = a.diagnostics().expect("dynamic law");
                        (d.eta, d.eta_dot_used)
                    })
                    .collect(),
            );
        }
    });
    let mut worst = 0.0f64;
    let mut scale = 0.0f64;
    for w in trace.windows(2) {
        for (&(e0, d0), &(e1, d1)) in w[0].iter().zip(&w[1]) {
            for i in 0..2 {
                let fd = (e1[i] - e0[i]) / DT;
                let trapezoid = 0.5 * (d0[i] + d1[i]);
                worst = worst.max((fd - trapezoid).abs());
                scale = scale.max(d0[i].abs());
            }
        }
    }
    eprintln!("eta' vs finite difference: worst {worst:e}, max |eta'| {scale:e}");
    // Measured 5e-3 at dt = 1 ms against |eta'| up to 127; dropping any single term of
    // eta2' gives O(1).
    assert!(worst < 1e-4 * scale, "{worst} vs scale {scale}");
}
