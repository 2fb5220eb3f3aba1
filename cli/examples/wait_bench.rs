//! Measures the process engine's lockstep rate for each `--wait` strategy.
//!
//! `cargo build --release -p cohort --bins --examples && target/release/examples/wait_bench
//! [SCENARIO] [--duration S] [--wait a,b,..] [--repeat N]` runs the scenario (default
//! sim2-novel) once per strategy as processes and prints ticks per second (the recorder's
//! wall time, i.e. from its start to its summary).

use std::path::PathBuf;

use anyhow::Context;
use cohort::ipc::WaitStrategy;
use cohort::launcher::{ProcessArgs, launch};
use cohort_engine::{Model, Overrides};

fn main() -> anyhow::Result<()> {
    let mut scenario = "sim2-novel".to_string();
    let mut duration = None;
    let mut repeat = 1;
    let mut budget = None;
    let mut check = false;
    let mut waits = vec![
        WaitStrategy::Block,
        WaitStrategy::Yield,
        WaitStrategy::Spin,
        WaitStrategy::Adaptive,
    ];
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--duration" => duration = Some(args.next().context("--duration S")?.parse()?),
            "--check" => check = true,
            "--repeat" => repeat = args.next().context("--repeat N")?.parse()?,
            "--poll-budget-us" => {
                budget = Some(args.next().context("--poll-budget-us US")?.parse()?)
            }
            "--wait" => {
                let list = args.next().context("--wait a,b")?;
                waits = list
                    .split(',')
                    .map(|w| {
                        <WaitStrategy as clap::ValueEnum>::from_str(w, true)
                            .map_err(|e| anyhow::anyhow!(e))
                    })
                    .collect::<anyhow::Result<_>>()?;
            }
            other => scenario = other.to_string(),
        }
    }
    let overrides = Overrides {
        duration,
        ..Overrides::default()
    };
    let model = Model::load_with(&scenario, &overrides)?;
    let base = std::env::temp_dir().join(format!("cohort-wait-bench-{}", std::process::id()));
    for wait in waits {
        for i in 0..repeat {
            let out: PathBuf = base.join(format!("{}-{i}", wait.name()));
            let mut p = ProcessArgs {
                wait,
                ..ProcessArgs::default()
            };
            if let Some(b) = budget {
                p.poll_budget_us = Some(b);
            }
            let s = launch(&model, &out, &p, true)?;
            // The plant's own loop rate (from START to its last tick), without the
            // processes' start-up that the summary's wall time includes.
            let plant_log = std::fs::read_to_string(out.join("logs/plant.log")).unwrap_or_default();
            let loop_rate = plant_log
                .split_whitespace()
                .find_map(|w| w.strip_prefix("ticks_per_s="))
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(f64::NAN);
            println!(
                "{scenario} wait={:<8} ticks={} wall={:.3}s ticks/s={:.0} (plant loop {:.0} ticks/s)",
                wait.name(),
                s.ticks + 1,
                s.wall_time_s,
                s.ticks_per_second,
                loop_rate
            );
        }
    }
    if check {
        let reference = base.join("in-process");
        let s = cohort_engine::run_in_process(&model, &reference, &mut |_| {})?;
        println!("{scenario} in-process ticks/s={:.0}", s.ticks_per_second);
        let want = std::fs::read(reference.join("trajectory.csv"))?;
        for entry in std::fs::read_dir(&base)? {
            let dir = entry?.path();
            if dir == reference {
                continue;
            }
            let got = std::fs::read(dir.join("trajectory.csv"))?;
            println!(
                "{}: trajectory.csv {} ({} bytes)",
                dir.display(),
                if got == want { "EQUAL" } else { "DIFFERS" },
                got.len()
            );
        }
    }
    if std::env::var_os("KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&base);
    } else {
        println!("kept {}", base.display());
    }
    Ok(())
}
