//! Closed-loop tests of the Ch. 3 laws: Example 3.1 ((3.8), first-order agents),
//! Example 3.2 ((3.20), double integrators) and the sampled band of the estimator.

mod common;

use cohort_agents::{Agent, LawSpec};
use cohort_plant::Model;
use common::{DT, EX3_EDGES, Sim, scalar};

const S0: [f64; 5] = [1.5, -1.0, 2.0, -2.0, 0.5];

fn ex31(p: f64) -> Sim {
    let states = S0.iter().map(|&s| [s, 0.0, 0.0, 0.0, 0.0]).collect();
    Sim::new(
        Model::SingleIntegrator,
        &LawSpec::FirstOrder { p },
        &EX3_EDGES,
        vec![[0.0; 2]; 5],
        states,
        |t| scalar(t, t.sin(), t.cos(), -t.sin()),
    )
}

fn ex32(k1: f64, p: f64) -> Sim {
    let states = S0.iter().map(|&s| [s, 0.0, 0.0, 0.0, 0.0]).collect();
    Sim::new(
        Model::DoubleIntegrator,
        &LawSpec::DoubleIntegrator { k1, p },
        &EX3_EDGES,
        vec![[0.0; 2]; 5],
        states,
        |t| scalar(t, t.cos(), -t.sin(), -t.cos()),
    )
}

#[test]
fn ex3_1_first_order_tracks_sin_t() {
    let err = ex31(1.5).max_error_from(2.0, 20.0, Sim::scalar_error);
    eprintln!("ex3.1 max |s - s0| on [2, 20] s: {err:e}");
    assert!(err < 0.01, "{err}");
}

#[test]
fn ex3_1_negative_control_p_below_leader_rate() {
    // p = 0.5 < sup |ds0/dt| = 1: the sliding mode is lost whenever |cos t| > p.
    let err = ex31(0.5).max_error_from(2.0, 20.0, Sim::scalar_error);
    eprintln!("ex3.1 p = 0.5: max error {err}");
    assert!(err > 0.05, "{err}");
}

#[test]
fn ex3_2_double_integrator_tracks_cos_t() {
    let err = ex32(1.0, 2.0).max_error_from(8.0, 20.0, Sim::scalar_error);
    eprintln!("ex3.2 max |sigma - sigma0| on [8, 20] s: {err:e}");
    assert!(err < 0.01, "{err}");
}

#[test]
fn ex3_2_negative_control_p_below_leader_rate() {
    // sup |dchi0/dt| = sup |sin t + cos t| = sqrt 2 > p = 0.5.
    let err = ex32(1.0, 0.5).max_error_from(8.0, 20.0, Sim::scalar_error);
    eprintln!("ex3.2 p = 0.5: max error {err}");
    assert!(err > 0.05, "{err}");
}

/// (3.8) in sampled time: the error settles in a band O(p dt), not at 0.
fn estimator_band(rate: f64) -> f64 {
    let p = 1.5;
    let states = S0.iter().map(|&s| [s, 0.0, 0.0, 0.0, 0.0]).collect();
    let mut sim = Sim::new(
        Model::SingleIntegrator,
        &LawSpec::FirstOrder { p },
        &EX3_EDGES,
        vec![[0.0; 2]; 5],
        states,
        move |t| scalar(t, 0.7 + rate * t, rate, 0.0),
    );
    let err = sim.max_error_from(10.0, 20.0, Sim::scalar_error);
    eprintln!(
        "estimator band, leader rate {rate}: {err:e} = {} p dt",
        err / (p * DT)
    );
    err / (p * DT)
}

#[test]
fn sampled_estimator_band_constant_leader() {
    let band = estimator_band(0.0);
    assert!(band <= 4.0, "{band} p dt");
}

#[test]
fn sampled_estimator_band_ramp_leader() {
    let band = estimator_band(0.8);
    assert!(band <= 4.0, "{band} p dt");
}

#[test]
fn scalar_broadcasts_and_no_extra_columns() {
    let a = Agent::new(&LawSpec::DoubleIntegrator { k1: 2.0, p: 1.0 }, [0.0; 2]);
    assert_eq!(
        a.broadcast(&[1.5, -0.5, 0.0, 0.0, 0.0]),
        [2.5, 0.0, 0.0, 0.0]
    );
    assert!(Agent::extra_columns(&LawSpec::FirstOrder { p: 1.0 }).is_empty());
    assert!(a.extra_values().is_empty());
}
