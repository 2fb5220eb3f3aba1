//! Running a campaign: a pool of `std::thread` workers over the runs still missing, one
//! run per job, each written into `runs/<name>.partial/` and renamed to `runs/<name>/`
//! once its summary is complete. So a folder without `.partial` is a finished run (a
//! crash or a kill -9 leaves only `.partial` folders, which a resume removes and runs
//! again), and a run that fails or diverges is a finished run too: its summary says so
//! and it is a row.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use cohort_engine::{Model, Summary};
use cohort_runtime::Options;

use crate::campaign::{Engine, Keep, Plan, RUNS};
use crate::error::{Result, SweepError};
use crate::grid::RunSpec;
use cohort_os::signals;

/// Runs one model as processes into a folder, for `--engine processes` (the CLI passes
/// `cohort_launcher::launch::launch`; this crate stays free of iceoryx2). The third
/// argument is the run's index, for a unique run id.
pub type ProcessEngine =
    dyn Fn(&Model, &Path, usize) -> std::result::Result<Summary, String> + Sync;

/// How to run the missing runs of a campaign.
pub struct RunOptions<'a> {
    /// Worker threads (in process) or runs at once (processes).
    pub jobs: usize,
    /// No progress bar.
    pub quiet: bool,
    /// The process engine, required for `Engine::Processes`.
    pub processes: Option<&'a ProcessEngine>,
}

/// What a call of [`execute`] did.
#[derive(Debug, Clone, Default)]
pub struct Executed {
    /// Runs of this folder already done before (resumed).
    pub skipped: usize,
    /// Runs done now.
    pub ran: usize,
    /// Runs still missing (interrupted).
    pub missing: usize,
    /// Wall time of this call, s.
    pub wall_s: f64,
    /// Whether a stop was requested.
    pub interrupted: bool,
}

/// The folder of a finished run.
pub fn run_dir(dir: &Path, run: &RunSpec) -> PathBuf {
    dir.join(RUNS).join(&run.name)
}

/// The summary of a finished run, if it is finished: its folder exists (it was renamed
/// from `.partial` after the summary was written) and the summary reads.
pub fn finished(dir: &Path, run: &RunSpec) -> Option<Summary> {
    let summary =
        cohort_runfolder::read_summary(&run_dir(dir, run).join(cohort_runfolder::SUMMARY)).ok()?;
    (!summary.outcome.starts_with("interrupted")).then_some(summary)
}

/// Runs every run of `plan` that `dir` does not hold yet.
pub fn execute(plan: &Plan, dir: &Path, options: &RunOptions) -> Result<Executed> {
    let started = Instant::now();
    let runs_dir = dir.join(RUNS);
    std::fs::create_dir_all(&runs_dir).map_err(|e| SweepError::io(&runs_dir, e))?;
    // What a killed sweep left: folders of runs that never finished.
    if let Ok(entries) = std::fs::read_dir(&runs_dir) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().ends_with(".partial") {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    let all = plan.runs();
    let todo: Vec<RunSpec> = all
        .iter()
        .filter(|r| finished(dir, r).is_none())
        .cloned()
        .collect();
    let skipped = all.len() - todo.len();
    if plan.campaign.engine == Engine::Processes && options.processes.is_none() {
        return Err(SweepError::Usage(
            "--engine processes is not available in this program".into(),
        ));
    }
    let jobs = options.jobs.clamp(1, todo.len().max(1));
    let bar = progress_bar(todo.len() as u64, options.quiet, skipped);
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<Finished>();
    let mut ran = 0;
    let mut failed = 0;
    let mut diverged = 0;
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            let tx = tx.clone();
            let (next, todo) = (&next, &todo);
            scope.spawn(move || {
                loop {
                    if signals::stop_requested() {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(run) = todo.get(i) else { break };
                    let result = run_one(plan, dir, run, options);
                    if tx.send(result).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for done in rx {
            match done {
                Finished::Done(outcome) => {
                    ran += 1;
                    if outcome.starts_with("diverged") {
                        diverged += 1;
                    } else if outcome != "completed" {
                        failed += 1;
                    }
                    bar.inc(1);
                    if failed + diverged > 0 {
                        bar.set_message(format!("{diverged} diverged, {failed} failed"));
                    }
                }
                Finished::Interrupted => {}
            }
        }
    });
    bar.finish_and_clear();
    let interrupted = signals::stop_requested();
    Ok(Executed {
        skipped,
        ran,
        missing: todo.len() - ran,
        wall_s: started.elapsed().as_secs_f64(),
        interrupted,
    })
}

enum Finished {
    /// The run's folder is final; its outcome.
    Done(String),
    /// Stopped by a signal: its folder stays `.partial`.
    Interrupted,
}

fn run_one(plan: &Plan, dir: &Path, run: &RunSpec, options: &RunOptions) -> Finished {
    let target = run_dir(dir, run);
    let partial = target.with_file_name(format!("{}.partial", run.name));
    let _ = std::fs::remove_dir_all(&partial);
    let engine = plan.campaign.engine;
    let keep = plan.campaign.keep;
    // Checked when the plan was made: only a bug fails here; then the run is a row too.
    let model = match plan.model(run) {
        Ok(m) => m,
        Err(e) => return finish_failed(plan, run, None, engine, &e.to_string(), &partial),
    };
    // A panic in a run (a bug) is that run's failure, not the campaign's.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match engine {
        Engine::InProcess => {
            let opts = Options {
                control_every: 1,
                stop: engine_stop,
                trajectory: keep == Keep::Runs,
                ..Options::default()
            };
            cohort_runtime::run_in_process_opts(
                &model,
                &partial,
                &opts,
                &mut |_, _| {},
                &mut |_| {},
            )
            .map_err(|e| e.to_string())
        }
        Engine::Processes => {
            let launch = options.processes.ok_or("no process engine")?;
            let s = launch(&model, &partial, run.index);
            // The launcher installed the handler for the run and restored the default
            // after it: take Ctrl-C back (one it caught is in the same flag).
            signals::install();
            s
        }
    }));
    let summary = match result {
        Ok(Ok(s)) => s,
        Ok(Err(why)) => return finish_failed(plan, run, Some(&model), engine, &why, &partial),
        Err(panic) => {
            let why = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "a panic".into());
            let why = format!("panicked: {why}");
            return finish_failed(plan, run, Some(&model), engine, &why, &partial);
        }
    };
    finish(summary, keep, &partial, &target)
}

/// A run that could not run is a row: its failed summary, then its folder finished.
fn finish_failed(
    plan: &Plan,
    run: &RunSpec,
    model: Option<&Model>,
    engine: Engine,
    why: &str,
    partial: &Path,
) -> Finished {
    match failed_summary(plan, run, model, engine, why, partial) {
        Some(s) => finish(s, plan.campaign.keep, partial, &run_dir_of(partial, run)),
        None => Finished::Interrupted,
    }
}

fn run_dir_of(partial: &Path, run: &RunSpec) -> PathBuf {
    partial.with_file_name(&run.name)
}

/// Renames a run's `.partial` folder to its final name, keeping what `keep` says.
fn finish(summary: Summary, keep: Keep, partial: &Path, target: &Path) -> Finished {
    if summary.outcome.starts_with("interrupted") {
        return Finished::Interrupted;
    }
    if keep == Keep::Summaries {
        // The process engine records every tick; a campaign keeps what its rows need.
        let _ = std::fs::remove_file(partial.join(cohort_runfolder::TRAJECTORY));
        let _ = std::fs::remove_dir_all(partial.join(cohort_runfolder::LOGS));
    }
    let _ = std::fs::remove_dir_all(target);
    if std::fs::rename(partial, target).is_err() {
        return Finished::Interrupted;
    }
    Finished::Done(summary.outcome)
}

/// The summary of a run that could not run (a run folder that cannot be written, a
/// process that did not start): the scenario's skeleton with the reason as outcome, so
/// the run is a row. `None` if even that cannot be written.
fn failed_summary(
    plan: &Plan,
    run: &RunSpec,
    model: Option<&Model>,
    engine: Engine,
    why: &str,
    partial: &Path,
) -> Option<Summary> {
    let model = match model {
        Some(m) => m.clone(),
        None => plan.model(run).ok()?,
    };
    let mut s = cohort_engine::summary_skeleton(&model, engine.name(), "lockstep");
    s.outcome = format!("failed: {why}");
    std::fs::create_dir_all(partial).ok()?;
    let scenario = partial.join(cohort_runfolder::SCENARIO);
    if !scenario.exists() {
        cohort_runfolder::write_atomic(&scenario, model.resolved_toml.as_bytes()).ok()?;
    }
    cohort_runfolder::write_summary(&partial.join(cohort_runfolder::SUMMARY), &s).ok()?;
    Some(s)
}

fn progress_bar(len: u64, quiet: bool, skipped: usize) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    let resumed = if skipped > 0 {
        format!(" (+{skipped} done before)")
    } else {
        String::new()
    };
    if let Ok(style) = indicatif::ProgressStyle::with_template(&format!(
        "{{spinner}} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} runs{resumed} ({{per_sec}}, eta {{eta}}) {{msg}}"
    )) {
        bar.set_style(style);
    }
    bar
}

/// For `cohort_runtime::Options::stop`: an in-process run ends as interrupted once the
/// sweep is asked to stop.
fn engine_stop() -> Option<String> {
    signals::stop_requested().then(|| "the sweep was interrupted".to_string())
}
