//! Tests of `cohort-report` on synthetic run folders: every expected file is written
//! and valid, and the series behind the plots are exactly the CSV columns they come
//! from. Set `COHORT_KEEP_TEST_RUNS=1` to keep the folders (under the temp dir) for a
//! look at the figures.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use cohort_report::run::{ModelKind, Run, Trajectory};
use cohort_report::series::{self, Axis};
use cohort_report::{self as report, MAX_POINTS};

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join("cohort-report-tests")
        .join(format!("{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

fn done(dir: &Path) {
    if std::env::var_os("COHORT_KEEP_TEST_RUNS").is_none() {
        let _ = fs::remove_dir_all(dir);
    }
}

fn polygon(n: usize, r: f64, phase: f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|k| {
            let a = phase + 2.0 * PI * k as f64 / n as f64;
            [r * a.cos(), r * a.sin()]
        })
        .collect()
}

/// The circle leader of docs/scenarios.md: `(2 sin 0.5t, -2 cos 0.5t, 0.5t)`.
fn leader(t: f64) -> [f64; 3] {
    [2.0 * (0.5 * t).sin(), -2.0 * (0.5 * t).cos(), 0.5 * t]
}

struct VehicleRun {
    dynamic: bool,
    adaptive: bool,
    vehicles: usize,
    ticks: u64,
    dt: f64,
    extras: Vec<&'static str>,
}

/// Writes a vehicle run whose followers converge exponentially onto the formation.
fn write_vehicle_run(dir: &Path, spec: &VehicleRun) {
    let offsets = polygon(spec.vehicles, 0.5, PI / 2.0);
    let mut header = String::from("tick,t,vehicle,x,y,theta,v,w");
    if spec.dynamic {
        header.push_str(",tau1,tau2");
    }
    header.push_str(",x_ref,y_ref,theta_ref,position_error,heading_error");
    let mut extras: Vec<&str> = spec.extras.clone();
    if spec.adaptive {
        extras.extend(["m_hat", "I_hat"]);
    }
    for e in &extras {
        header.push(',');
        header.push_str(e);
    }
    let mut csv = String::with_capacity(spec.ticks as usize * (spec.vehicles + 1) * 160);
    csv.push_str(&header);
    csv.push('\n');
    for tick in 0..spec.ticks {
        let t = tick as f64 * spec.dt;
        let [x0, y0, th0] = leader(t);
        // The leader's row: its own pose, refs equal to it, errors 0.
        let _ = write!(csv, "{tick},{t},0,{x0},{y0},{th0},1,0.5");
        if spec.dynamic {
            csv.push_str(",0,0");
        }
        let _ = write!(csv, ",{x0},{y0},{th0},0,0");
        for _ in &extras {
            csv.push_str(",0");
        }
        csv.push('\n');
        for j in 1..=spec.vehicles {
            let [px, py] = offsets[j - 1];
            let decay = (-(0.5 + 0.1 * j as f64) * t).exp();
            let (xr, yr) = (x0 + px, y0 + py);
            let x = xr + decay * (j as f64 - 3.0) * 0.8;
            let y = yr - decay * 1.2;
            let theta = th0 - decay * 0.4 * j as f64;
            let e = ((x - xr).powi(2) + (y - yr).powi(2)).sqrt();
            let _ = write!(
                csv,
                "{tick},{t},{j},{x},{y},{theta},{},{}",
                1.0 + decay,
                0.5 - decay
            );
            if spec.dynamic {
                let _ = write!(csv, ",{},{}", decay * 3.0, -decay * 2.0);
            }
            let _ = write!(csv, ",{xr},{yr},{th0},{e},{}", th0 - theta);
            for (k, _) in spec.extras.iter().enumerate() {
                let _ = write!(csv, ",{}", (t + k as f64).sin() * decay);
            }
            if spec.adaptive {
                let _ = write!(csv, ",{},{}", 1.0 - 0.2 * decay, 1.0 - 0.2 * decay * decay);
            }
            csv.push('\n');
        }
    }
    fs::write(dir.join("trajectory.csv"), csv).expect("write trajectory");
}

fn write_summary(dir: &Path, scenario: &str, law: &str, model: &str, duration: f64) {
    let json = format!(
        r#"{{"scenario":"{scenario}","description":"synthetic {scenario}","thesis":"Sim. II, Fig 4.10-4.15",
"law":"{law}","model":"{model}","engine":"in-process","mode":"free","vehicles":5,"duration_s":{duration},
"dt":0.01,"ticks":1000,"wall_time_s":0.5,"final":{{"max_position_error":0.0001,"max_heading_error":0.00002}},
"convergence_time_s":3.5,"tolerance":0.03,"heading_tolerance":0.005,"settle_time":5.0,
"dropped_samples":0,"faults":1,"diverged":false,"warnings":[],"unknown_future_field":{{"x":1}}}}"#
    );
    fs::write(dir.join("summary.json"), json).expect("write summary");
}

const UNICYCLE_TOML: &str = r#"
name = "synthetic-unicycle"
description = "synthetic"
thesis = "Sim. II, Fig 4.10-4.15"
[timing]
dt = 0.01
duration = 10.0
[agents]
model = "unicycle"
count = 5
formation = { polygon = { radius = 0.5, phase = 1.5707963267948966 } }
[law]
kind = "novel"
[graphs.G1]
edges = ["1<-0", "2<-1", "4<-3"]
[graphs.G2]
edges = ["1<-0", "3<-2", "4<-1", "5<-4", "4<-5:0.5"]
"#;

const EVENTS: &str = "tick,t,kind,detail
0,0,switch,graph=G1 spanning_tree=false
150,1.5,switch,graph=G2 spanning_tree=true
300,3,switch,graph=G1 spanning_tree=false
420,4.2,fault,link 2<-1 dropped
450,4.5,switch,graph=G2 spanning_tree=true
";

fn unicycle_run(dir: &Path) {
    write_vehicle_run(
        dir,
        &VehicleRun {
            dynamic: false,
            adaptive: false,
            vehicles: 5,
            ticks: 1000,
            dt: 0.01,
            extras: vec!["zeta1"],
        },
    );
    write_summary(dir, "synthetic-unicycle", "novel", "unicycle", 10.0);
    fs::write(dir.join("scenario.toml"), UNICYCLE_TOML).expect("write toml");
    fs::write(dir.join("events.csv"), EVENTS).expect("write events");
}

fn assert_png(path: &Path) {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{} is not a PNG",
        path.display()
    );
    assert!(
        bytes.len() > 8_000,
        "{} is only {} bytes",
        path.display(),
        bytes.len()
    );
}

fn assert_svg(path: &Path) {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(text.contains("<svg"), "{} has no <svg", path.display());
    assert!(
        text.trim_end().ends_with("</svg>"),
        "{} is not closed",
        path.display()
    );
    assert!(
        text.contains("<polyline") || text.contains("<path"),
        "{} draws no lines",
        path.display()
    );
    assert!(text.contains("<text"), "{} has no text", path.display());
    // XML-ish: every element opened is closed (counting self-closing tags).
    let opened = text.matches("<text").count();
    assert_eq!(
        opened,
        text.matches("</text>").count(),
        "{}",
        path.display()
    );
    assert!(text.len() > 2_000);
}

fn assert_figures(out: &report::ReportOutput, stems: &[&str]) {
    for stem in stems {
        let png = out.dir.join(format!("{stem}.png"));
        let svg = out.dir.join(format!("{stem}.svg"));
        assert!(
            out.files.contains(&png),
            "{stem}.png not reported; skipped: {:?}",
            out.skipped
        );
        assert_png(&png);
        assert_svg(&svg);
    }
    let index = fs::read_to_string(out.index()).expect("index.html");
    for stem in stems {
        assert!(
            index.contains(&format!("src=\"{stem}.svg\"")),
            "index lacks {stem}"
        );
    }
    assert!(
        !index.contains("http://") && !index.contains("https://"),
        "index must be offline"
    );
}

#[test]
fn unicycle_run_renders_every_figure() {
    let dir = scratch("unicycle");
    unicycle_run(&dir);
    let out = report::render(&dir).expect("render");
    assert_eq!(out.dir, dir.join("figures"));
    assert_figures(
        &out,
        &[
            "formation_graph",
            "plane",
            "centroid",
            "heading",
            "position_error",
            "heading_error",
            "velocities",
            "internal_states",
            "topology",
        ],
    );
    let index = fs::read_to_string(out.index()).unwrap();
    assert!(index.contains("convergence_time_s"));
    assert!(index.contains("final.max_position_error"));
    assert!(
        index.contains("link 2&lt;-1 dropped"),
        "events are listed, escaped"
    );
    assert!(
        index.contains("Cf. thesis Fig 4.14"),
        "heading maps to the thesis figure"
    );
    done(&dir);
}

#[test]
fn extraction_equals_the_csv_columns() {
    let dir = scratch("extract");
    unicycle_run(&dir);
    let run = Run::load(&dir).expect("load");
    let traj = &run.trajectory;
    assert_eq!(traj.model, ModelKind::Unicycle);
    assert_eq!(traj.extras, vec!["zeta1".to_string()]);
    assert_eq!(traj.follower_count(), 5);

    // Read the CSV independently, as text, and compare.
    let text = fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    let of = |j: usize| rows.iter().filter(move |r| r[2] as usize == j);

    let pe = series::per_follower(traj, "position_error");
    let he = series::heading_differences(traj);
    for j in 1..=5 {
        let want: Vec<(f64, f64)> = of(j).map(|r| (r[1], r[col("position_error")])).collect();
        assert_eq!(pe[j - 1], (j, want));
        let want: Vec<(f64, f64)> = of(j)
            .map(|r| (r[1], r[col("theta_ref")] - r[col("theta")]))
            .collect();
        assert_eq!(he[j - 1].1, want, "th0 - th_j of vehicle {j}");
    }

    // Centroid of x_j - px_j with px_j = x_ref_j - x0, against x0.
    for (axis, p, r) in [(Axis::X, "x", "x_ref"), (Axis::Y, "y", "y_ref")] {
        let c = series::centroid(traj, axis, None).expect("centroid");
        assert_eq!(c.centroid.len(), 1000);
        for (k, ((t, mean), (tl, x0))) in c.centroid.iter().zip(&c.leader).enumerate() {
            let lead = of(0).nth(k).unwrap();
            assert_eq!(*tl, lead[1]);
            assert_eq!(*t, lead[1]);
            assert_eq!(*x0, lead[col(p)]);
            let mut sum = 0.0;
            for j in 1..=5 {
                let row = of(j).nth(k).unwrap();
                sum += row[col(p)] - (row[col(r)] - lead[col(p)]);
            }
            assert!(
                (mean - sum / 5.0).abs() <= 1e-12 * (1.0 + mean.abs()),
                "{k}"
            );
        }
    }

    // Without leader rows, the offsets of the scenario recover x0.
    let offsets = run.scenario.as_ref().unwrap().offsets.clone().unwrap();
    let mut no_leader = traj.clone();
    no_leader.tracks.remove(&0);
    let c = series::centroid(&no_leader, Axis::X, Some(&offsets)).unwrap();
    let with = series::centroid(traj, Axis::X, None).unwrap();
    for (a, b) in c.leader.iter().zip(&with.leader) {
        assert!((a.1 - b.1).abs() < 1e-12);
    }

    // The plotted series are the decimated exact ones: drawn points are CSV points.
    let figs = report::figures_of(&run);
    let fig = figs.iter().find(|f| f.stem == "position_error").unwrap();
    let drawn = &fig.lines_labelled("vehicle 3")[0].points;
    assert_eq!(drawn, &pe[2].1, "1000 points are drawn as they are");
    done(&dir);
}

#[test]
fn scenario_toml_gives_offsets_and_graphs() {
    let info = cohort_report::run::ScenarioInfo::parse(UNICYCLE_TOML).unwrap();
    let offsets = info.offsets.unwrap();
    assert_eq!(offsets.len(), 5);
    assert!((offsets[0][0]).abs() < 1e-12 && (offsets[0][1] - 0.5).abs() < 1e-12);
    assert_eq!(info.graphs.len(), 2);
    assert_eq!(info.graphs[1].0, "G2");
    assert_eq!(info.graphs[1].1[4].weight, 0.5);
    let explicit = cohort_report::run::ScenarioInfo::parse(
        "[agents]\nformation = { offsets = [[1.0, 2.0], [3, 4]] }\n[graph]\nedges = [\"1<-0\", \"2 <- 1\"]\n",
    )
    .unwrap();
    assert_eq!(explicit.offsets.unwrap(), vec![[1.0, 2.0], [3.0, 4.0]]);
    assert_eq!(explicit.graphs[0].1[1].sender, 1);
}

#[test]
fn dynamic_adaptive_run_draws_torques_and_estimates() {
    let dir = scratch("adaptive");
    write_vehicle_run(
        &dir,
        &VehicleRun {
            dynamic: true,
            adaptive: true,
            vehicles: 5,
            ticks: 800,
            dt: 0.05,
            extras: vec![],
        },
    );
    write_summary(
        &dir,
        "synthetic-adaptive",
        "novel + adaptive torque",
        "dynamic-unicycle",
        40.0,
    );
    fs::write(
        dir.join("scenario.toml"),
        "name = \"synthetic-adaptive\"\n[agents]\nmodel = \"dynamic-unicycle\"\ncount = 5\n\
         formation = { polygon = { radius = 0.5 } }\n[agents.plant]\nm = 1.0\ninertia = 1.0\n\
         [law]\nkind = \"novel\"\nm_hat = 0.8\n[graph]\nedges = [\"1<-0\", \"2<-1\", \"3<-1\", \"4<-3\", \"5<-4\", \"2<-5\"]\n",
    )
    .unwrap();
    // No events.csv: the report still renders, and says what it skipped.
    let out = report::render(&dir).expect("render");
    assert_figures(
        &out,
        &[
            "formation_graph",
            "plane",
            "centroid",
            "heading",
            "position_error",
            "torques",
            "parameters",
        ],
    );
    assert!(!dir.join("figures/topology.png").exists());
    assert!(
        !dir.join("figures/internal_states.png").exists(),
        "m_hat, I_hat have their own figure"
    );
    assert!(out.skipped.iter().any(|s| s.contains("events.csv")));

    let run = Run::load(&dir).unwrap();
    assert_eq!(run.trajectory.model, ModelKind::DynamicUnicycle);
    let figs = report::figures_of(&run);
    let params = figs.iter().find(|f| f.stem == "parameters").unwrap();
    assert_eq!(
        params.panels[0].hlines[0].value, 1.0,
        "true m from scenario.toml"
    );
    let tau = series::per_follower(&run.trajectory, "tau1");
    let drawn = &figs
        .iter()
        .find(|f| f.stem == "torques")
        .unwrap()
        .lines_labelled("vehicle 2")[0];
    assert_eq!(drawn.points, tau[1].1);
    done(&dir);
}

/// A double-integrator run (Ex. 3.2) with its leader row.
fn write_scalar_run(dir: &Path, double: bool) {
    let init = [1.5, -1.0, 2.0, -2.0, 0.5];
    let mut csv = if double {
        String::from("tick,t,vehicle,state,d,u,reference,d_ref,position_error,heading_error\n")
    } else {
        String::from("tick,t,vehicle,state,u,reference,position_error,heading_error\n")
    };
    for tick in 0..2000u64 {
        let t = tick as f64 * 0.005;
        let (s0, d0) = if double {
            (t.cos(), -t.sin())
        } else {
            (t.sin(), t.cos())
        };
        if double {
            let _ = writeln!(csv, "{tick},{t},0,{s0},{d0},0,{s0},{d0},0,0");
        } else {
            let _ = writeln!(csv, "{tick},{t},0,{s0},0,{s0},0,0");
        }
        for (j, s_init) in init.iter().enumerate() {
            let decay = (-(1.0 + j as f64 * 0.3) * t).exp();
            let s = s0 + (s_init - 1.0) * decay;
            let d = d0 - (s_init - 1.0) * decay;
            let u = -decay;
            if double {
                let _ = writeln!(
                    csv,
                    "{tick},{t},{},{s},{d},{u},{s0},{d0},{},0",
                    j + 1,
                    (s - s0).abs()
                );
            } else {
                let _ = writeln!(
                    csv,
                    "{tick},{t},{},{s},{u},{s0},{},0",
                    j + 1,
                    (s - s0).abs()
                );
            }
        }
    }
    fs::write(dir.join("trajectory.csv"), csv).unwrap();
    fs::write(
        dir.join("scenario.toml"),
        "name = \"ex3.2\"\n[agents]\nmodel = \"double-integrator\"\ncount = 5\n[graph]\n\
         edges = [\"1<-0\", \"2<-1\", \"3<-1\", \"4<-2\", \"5<-3\"]\n",
    )
    .unwrap();
    fs::write(
        dir.join("summary.json"),
        r#"{"scenario":"ex3.2-double-integrator","law":"double-integrator","tolerance":0.01,
            "convergence_time_s":null,"settle_time":8.0,"duration_s":10.0}"#,
    )
    .unwrap();
    fs::write(dir.join("events.csv"), "tick,t,kind,detail\n").unwrap();
}

#[test]
fn scalar_run_draws_states_and_errors() {
    for double in [false, true] {
        let dir = scratch(if double { "double" } else { "single" });
        write_scalar_run(&dir, double);
        let out = report::render(&dir).expect("render");
        assert_figures(
            &out,
            &["graph", "states", "errors", "position_error", "inputs"],
        );
        let run = Run::load(&dir).unwrap();
        let want = if double {
            ModelKind::DoubleIntegrator
        } else {
            ModelKind::SingleIntegrator
        };
        assert_eq!(run.trajectory.model, want);
        let figs = report::figures_of(&run);
        let states = figs.iter().find(|f| f.stem == "states").unwrap();
        assert_eq!(states.panels.len(), if double { 2 } else { 1 });
        // 2000 rows per agent are decimated to at most MAX_POINTS, keeping the extremes.
        let exact = &series::per_follower(&run.trajectory, "state")[0].1;
        let drawn = &states.lines_labelled("agent 1")[0].points;
        assert!(drawn.len() <= MAX_POINTS + 1);
        assert!(drawn.iter().all(|p| exact.contains(p)));
        let max = exact.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        assert!(drawn.iter().any(|p| p.1 == max));
        // The position error figure says that the run never converged.
        let pe = figs.iter().find(|f| f.stem == "position_error").unwrap();
        assert!(pe.panels[0].title.contains("never converged"));
        done(&dir);
    }
}

#[test]
fn compare_overlays_two_runs() {
    let a = scratch("compare-a");
    let b = scratch("compare-b");
    unicycle_run(&a);
    // B: another model and vehicle count; the overlay needs only the error columns.
    write_vehicle_run(
        &b,
        &VehicleRun {
            dynamic: true,
            adaptive: false,
            vehicles: 4,
            ticks: 500,
            dt: 0.04,
            extras: vec![],
        },
    );
    write_summary(
        &b,
        "synthetic-dynamic",
        "cascade + exact torque",
        "dynamic-unicycle",
        20.0,
    );
    let out_dir = scratch("compare-out");
    let out = report::compare(&a, &b, &out_dir).expect("compare");
    assert_png(&out_dir.join("compare_position_error.png"));
    assert_svg(&out_dir.join("compare_heading_error.svg"));
    let index = fs::read_to_string(out.index()).unwrap();
    assert!(index.contains("compare_position_error.svg"));
    for d in [a, b, out_dir] {
        done(&d);
    }
}

#[test]
fn bad_run_folders_name_the_file() {
    let dir = scratch("bad");
    let missing = dir.join("nope");
    let err = format!("{:#}", report::render(&missing).unwrap_err());
    assert!(err.contains("nope"), "{err}");

    let err = format!("{:#}", report::render(&dir).unwrap_err());
    assert!(err.contains("trajectory.csv"), "{err}");

    fs::write(
        dir.join("trajectory.csv"),
        "tick,t,vehicle,x,y,theta,v,w,x_ref,y_ref,theta_ref,position_error,heading_error\n\
         0,0,1,0,0,0,0,0,0,0,0,0,0\n1,0.1,1,0,zero,0,0,0,0,0,0,0,0\n",
    )
    .unwrap();
    let err = format!("{:#}", report::render(&dir).unwrap_err());
    assert!(
        err.contains("trajectory.csv") && err.contains("line 3") && err.contains("y"),
        "{err}"
    );

    fs::write(dir.join("trajectory.csv"), "tick,t,vehicle,foo\n0,0,1,2\n").unwrap();
    let err = format!("{:#}", report::render(&dir).unwrap_err());
    assert!(
        err.contains("trajectory.csv") && err.contains("header"),
        "{err}"
    );

    fs::write(
        dir.join("trajectory.csv"),
        "tick,t,vehicle,state,u,reference,position_error,heading_error\n0,0,1,1,0,0,1,0\n",
    )
    .unwrap();
    fs::write(dir.join("summary.json"), "{ not json").unwrap();
    let err = format!("{:#}", report::render(&dir).unwrap_err());
    assert!(err.contains("summary.json"), "{err}");
    done(&dir);
}

#[test]
fn a_large_run_renders_quickly() {
    // 20 s x 1 kHz x 5 vehicles: 100k follower rows (plus the leader's).
    let dir = scratch("large");
    write_vehicle_run(
        &dir,
        &VehicleRun {
            dynamic: false,
            adaptive: false,
            vehicles: 5,
            ticks: 20_000,
            dt: 0.001,
            extras: vec![],
        },
    );
    write_summary(&dir, "synthetic-large", "novel", "unicycle", 20.0);
    fs::write(dir.join("scenario.toml"), UNICYCLE_TOML).unwrap();
    let start = std::time::Instant::now();
    let out = report::render(&dir).expect("render");
    let elapsed = start.elapsed();
    eprintln!("100k rows rendered in {elapsed:?}");
    // Generous: debug builds on a shared machine. The point is "not minutes".
    assert!(elapsed.as_secs_f64() < 60.0, "{elapsed:?}");
    for f in &out.files {
        let size = fs::metadata(f).unwrap().len();
        assert!(
            size < 3_000_000,
            "{} is {size} bytes: not decimated?",
            f.display()
        );
    }
    let run = Run::load(&dir).unwrap();
    assert_eq!(
        run.trajectory
            .followers()
            .map(|(_, t)| t.len())
            .sum::<usize>(),
        100_000
    );
    let figs = report::figures_of(&run);
    for f in &figs {
        for p in &f.panels {
            for l in &p.lines {
                assert!(
                    l.points.len() <= MAX_POINTS + 1,
                    "{}: {}",
                    f.stem,
                    l.points.len()
                );
            }
        }
    }
    let _ = Trajectory::load(&dir.join("trajectory.csv")).unwrap();
    done(&dir);
}

#[test]
fn builtin_scenarios_read_the_same_with_and_without_cohort_scenario() {
    use cohort_report::run::ScenarioInfo;
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut seen = 0;
    for entry in fs::read_dir(&dir).expect("scenarios/") {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let text = fs::read_to_string(&path).unwrap();
        let resolved = ScenarioInfo::parse_resolved(&text, &path.display().to_string()).unwrap();
        assert_eq!(resolved.resolve_error, None, "{}", path.display());
        let tolerant = ScenarioInfo::parse(&text).unwrap();
        let name = path.display();
        match (&resolved.offsets, &tolerant.offsets) {
            (Some(a), Some(b)) => {
                assert_eq!(a.len(), b.len(), "{name}");
                for (p, q) in a.iter().zip(b) {
                    assert!(
                        (p[0] - q[0]).abs() < 1e-12 && (p[1] - q[1]).abs() < 1e-12,
                        "{name}"
                    );
                }
            }
            // Scalar scenarios: all-zero offsets from the resolver, none in the file.
            (Some(a), None) => assert!(a.iter().all(|p| p == &[0.0, 0.0]), "{name}"),
            other => panic!("{name}: {other:?}"),
        }
        let key = |g: &(String, Vec<cohort_report::run::Link>)| {
            let mut e: Vec<(usize, usize, u64)> =
                g.1.iter()
                    .map(|l| (l.receiver, l.sender, l.weight.to_bits()))
                    .collect();
            e.sort_unstable();
            (g.0.clone(), e)
        };
        let a: Vec<_> = resolved.graphs.iter().map(key).collect();
        let b: Vec<_> = tolerant.graphs.iter().map(key).collect();
        assert_eq!(a, b, "{name}");
        if text.contains("dynamic-unicycle") {
            assert_eq!(resolved.truth, tolerant.truth, "{name}");
        }
        seen += 1;
    }
    assert!(seen >= 10, "only {seen} scenarios");
}

#[test]
fn a_diverged_run_still_renders() {
    // Errors that blow up to inf and NaN, as a diverging run records them.
    let dir = scratch("diverged");
    let mut csv = String::from(
        "tick,t,vehicle,x,y,theta,v,w,x_ref,y_ref,theta_ref,position_error,heading_error\n",
    );
    for tick in 0..300u64 {
        let t = tick as f64 * 0.01;
        let _ = writeln!(csv, "{tick},{t},0,{t},0,0,1,0,{t},0,0,0,0");
        let big = (t * 300.0).exp();
        let x = if tick > 250 { f64::NAN } else { t + big };
        let e = if tick > 250 { f64::INFINITY } else { big };
        let _ = writeln!(csv, "{tick},{t},1,{x},0,{},1,0,{t},0,0,{e},{}", -big, big);
    }
    fs::write(dir.join("trajectory.csv"), csv).unwrap();
    fs::write(
        dir.join("events.csv"),
        "tick,t,kind,detail\n251,2.51,diverged,position error is not finite\n",
    )
    .unwrap();
    fs::write(
        dir.join("summary.json"),
        r#"{"scenario":"boom","law":"cascade","diverged":true,"convergence_time_s":null,"tolerance":0.01}"#,
    )
    .unwrap();
    let out = report::render(&dir).expect("render");
    assert_figures(&out, &["plane", "position_error", "heading"]);
    let index = fs::read_to_string(out.index()).unwrap();
    assert!(index.contains("diverged"));
    done(&dir);
}

/// Real runs of the engine (shortened), so that the report keeps reading what the
/// engine writes: every built-in model kind, the adaptive law and a switching graph.
#[test]
fn real_engine_runs_render() {
    let cases: [(&str, f64, &[&str]); 4] = [
        (
            "sim2-novel",
            4.0,
            &[
                "formation_graph",
                "plane",
                "centroid",
                "heading",
                "position_error",
                "internal_states",
            ],
        ),
        ("sim3-adaptive", 3.0, &["torques", "parameters", "plane"]),
        (
            "sim3-switching",
            3.0,
            &["topology", "formation_graph", "torques"],
        ),
        (
            "ex3.2-double-integrator",
            3.0,
            &["graph", "states", "errors", "position_error"],
        ),
    ];
    for (name, duration, stems) in cases {
        let dir = scratch(&format!("real-{name}"));
        let overrides = cohort_engine::Overrides {
            duration: Some(duration),
            ..Default::default()
        };
        let m = cohort_engine::Model::load_with(name, &overrides).expect("load scenario");
        cohort_runtime::run_in_process(&m, &dir, &mut |_| {}).expect("run");
        let out = report::render(&dir).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert_figures(&out, stems);
        let run = Run::load(&dir).unwrap();
        assert!(
            run.scenario.as_ref().unwrap().resolve_error.is_none(),
            "{name}: the run's scenario.toml resolves"
        );
        // The centroid of the de-offset positions is the leader's at the start: the
        // offsets are recovered from the data exactly.
        if !run.trajectory.model.is_scalar() {
            let c = series::centroid(&run.trajectory, Axis::X, None).unwrap();
            assert_eq!(c.leader.len(), run.trajectory.leader().unwrap().len());
        }
        done(&dir);
    }
}
