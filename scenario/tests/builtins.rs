//! Every built-in scenario loads, resolves to docs/scenarios.md's parameters, validates
//! with exactly the expected findings, and round-trips through `to_toml`.

use cohort_agents::{EtaDerivative, LawSpec, TorqueLaw};
use cohort_leader::Trajectory;
use cohort_plant::Model;
use cohort_scenario::{Expect, Severity, builtins, load, parse, validate};
use cohort_topology::Schedule;

#[test]
fn every_builtin_loads_resolves_and_validates_as_expected() {
    assert_eq!(builtins().len(), 22);
    for b in builtins() {
        let loaded = load(b.name).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(loaded.origin, format!("builtin:{}", b.name));
        let r = loaded.resolve().unwrap_or_else(|e| panic!("{e}"));
        let a = validate(&r);
        let codes: Vec<&str> = a.warnings.iter().map(|w| w.code).collect();
        match b.name {
            "sim3-switching-g1-only" => assert_eq!(codes, ["no-spanning-tree"], "{a}"),
            "sim2-car-tight-steering" => assert_eq!(codes, ["turn-below-car-radius"], "{a}"),
            "sim3-switching" => {
                assert_eq!(codes, ["union-spanning-tree-only"], "{a}");
                assert_eq!(a.warnings[0].severity, Severity::Note);
                assert_eq!(a.serious().count(), 0);
            }
            "crossing-car" => {
                assert_eq!(codes, ["safety-car-body"], "{a}");
                assert_eq!(a.serious().count(), 0);
            }
            _ => assert!(codes.is_empty(), "{}: {a}", b.name),
        }
        // The report prints.
        let text = a.to_string();
        assert!(text.contains(&format!("scenario   {}", b.name)), "{text}");
    }
}

#[test]
fn builtin_table_matches_the_files() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .expect("scenarios dir")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .map(|n| n.trim_end_matches(".toml").to_owned())
        .collect();
    files.sort();
    let mut names: Vec<String> = builtins().iter().map(|b| b.name.to_owned()).collect();
    names.sort();
    assert_eq!(
        files, names,
        "every scenarios/*.toml is a built-in and vice versa"
    );
    for b in builtins() {
        let s = load(b.name).expect("loads").scenario;
        assert_eq!(s.name, b.name);
        assert_eq!(s.description, b.description, "{}", b.name);
        assert_eq!(s.thesis.as_deref(), Some(b.thesis), "{}", b.name);
        assert!(b.toml.starts_with("# "), "{}: comment header", b.name);
        // A path loads too, and gives the same scenario.
        let path = dir.join(format!("{}.toml", b.name));
        let from_file = load(path.to_str().expect("utf-8")).expect("file loads");
        assert_eq!(from_file.scenario, s);
    }
}

#[test]
fn to_toml_round_trips_every_builtin() {
    for b in builtins() {
        let first = load(b.name).expect("loads");
        let r1 = first.resolve().expect("resolves");
        let text = first.scenario.to_toml().expect("writes");
        let second = parse(&text, "scenario.toml").unwrap_or_else(|e| panic!("{e}\n{text}"));
        let r2 = second.resolve().unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(r1, r2, "{}", b.name);
        // Normalising is idempotent: the written file is a fixed point.
        let again = second.scenario.to_toml().expect("writes");
        let strip = |t: &str| {
            t.lines()
                .filter(|l| !l.starts_with('#'))
                .collect::<Vec<_>>()
                .join("\n")
        };
        assert_eq!(strip(&text), strip(&again), "{}", b.name);
    }
}

#[test]
fn resolved_parameters_are_those_of_scenarios_md() {
    let r = load("sim2-novel").unwrap().resolve().unwrap();
    assert_eq!(
        (r.dt, r.duration, r.ticks, r.record_every),
        (0.001, 20.0, 20000, 1)
    );
    assert_eq!(
        (r.tolerance, r.heading_tolerance, r.settle_time),
        (0.03, Some(0.005), Some(10.0))
    );
    assert_eq!(
        r.trajectory,
        Trajectory::Circle {
            center: [0.0, 0.0],
            radius: 2.0,
            omega: 0.5
        }
    );
    assert_eq!(r.model, Model::Unicycle);
    assert_eq!(r.vehicles, 5);
    assert_eq!(r.initial[1], [-1.5, -1.0, 0.5, 0.0, 0.0]);
    assert!((r.offsets[0][0]).abs() < 1e-15 && (r.offsets[0][1] - 0.5).abs() < 1e-15);
    let a = std::f64::consts::FRAC_PI_2 + std::f64::consts::TAU / 5.0;
    assert!((r.offsets[1][0] - 0.5 * a.cos()).abs() < 1e-15);
    assert!(matches!(
        r.law,
        LawSpec::Novel {
            alpha1: 2.0,
            ku: 4.0,
            rho1: 2.0,
            rho2: 2.0,
            boundary_layer: 0.0,
            torque: None
        }
    ));
    assert_eq!(r.graphs.len(), 1);
    assert_eq!(r.graphs[0].0, "G");
    assert_eq!(r.schedule, Schedule::Fixed(0));
    assert_eq!(r.expect, Expect::Converge);

    let r = load("sim3-exact").unwrap().resolve().unwrap();
    let Model::DynamicUnicycle(p) = r.model else {
        panic!("dynamic")
    };
    assert_eq!(
        (p.m, p.inertia, p.r1, p.r2, p.b),
        (1.0, 1.0, 0.1, 0.1, 0.25)
    );
    assert_eq!(r.initial[3], [-2.0, -3.0, 1.0, 0.0, 0.0]);
    let t = r.law.torque().expect("torque");
    assert_eq!(t.law, TorqueLaw::Exact);
    assert_eq!(t.k, 20.0);
    assert_eq!(t.nominal, p);
    assert_eq!(t.eta_derivative, EtaDerivative::Analytic);
    let h = 0.5 * std::f64::consts::FRAC_1_SQRT_2;
    assert!((r.offsets[0][0] - h).abs() < 1e-15 && (r.offsets[0][1] - h).abs() < 1e-15);

    let r = load("sim3-adaptive").unwrap().resolve().unwrap();
    let t = r.law.torque().expect("torque");
    assert_eq!(
        t.law,
        TorqueLaw::Adaptive {
            gamma: [1.0, 1.0],
            projection: [0.1, 10.0]
        }
    );
    assert_eq!(
        (t.nominal.m, t.nominal.inertia, t.nominal.b),
        (0.8, 0.8, 0.25)
    );
    assert_eq!(t.eta_derivative, EtaDerivative::Filter { wf: 30.0 });
    assert_eq!(r.ticks, 40000);

    let r = load("sim3-switching").unwrap().resolve().unwrap();
    let names: Vec<&str> = r.graphs.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["G1", "G2"]);
    assert_eq!(
        r.schedule,
        Schedule::RoundRule {
            negative: 0,
            otherwise: 1
        }
    );
    assert!(matches!(
        r.law.torque().unwrap().law,
        TorqueLaw::Robust {
            beta: [0.3, 0.3],
            boundary_layer: 0.0
        }
    ));

    let r = load("sim3-switching-g1-only").unwrap().resolve().unwrap();
    assert_eq!(r.expect, Expect::NoConvergence);
    assert_eq!(r.tolerance, 1.0);

    let r = load("ex3.2-double-integrator").unwrap().resolve().unwrap();
    assert_eq!(
        r.trajectory,
        Trajectory::Harmonic {
            a_sin: 0.0,
            a_cos: 1.0,
            omega: 1.0
        }
    );
    assert_eq!(r.offsets, vec![[0.0, 0.0]; 5]);
    assert_eq!(r.initial[2], [2.0, 0.0, 0.0, 0.0, 0.0]);

    let r = load("single-vehicle").unwrap().resolve().unwrap();
    assert_eq!(r.vehicles, 1);
    assert!(matches!(
        r.law,
        LawSpec::SingleVehicle {
            k1: 1.0,
            k2: 3.0,
            k3: 9.0
        }
    ));
}

#[test]
fn the_schema_example_in_the_readme_resolves() {
    let readme = include_str!("../../scenarios/README.md");
    let start = readme.find("```toml\n").expect("toml block") + 8;
    let len = readme[start..].find("```").expect("end of block");
    let loaded =
        parse(&readme[start..start + len], "scenarios/README.md").unwrap_or_else(|e| panic!("{e}"));
    let r = loaded.resolve().unwrap_or_else(|e| panic!("{e}"));
    assert!(validate(&r).has("union-spanning-tree-only"));
    assert_eq!(r.faults.events.len(), 2);
    assert!(r.faults.random.is_some() && !r.faults.loss.is_lossless());
}
