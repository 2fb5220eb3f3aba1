//! `cohort sweep`: the flags (clap, flattened into the `cohort` binary), what each
//! invocation does (a new campaign, a resume, `--emit`, `collect`) and the summary table
//! printed at the end.

use std::path::{Path, PathBuf};

use cohort_runfolder::RunLock;

use crate::campaign::{Campaign, Engine, Keep, Plan, SCHEMA, SetSpec};
use crate::error::{Result, SweepError};
use crate::grid::{Seeds, SetArg, Shard};
use crate::results::{PointStats, Results};
use crate::runner::{Executed, ProcessEngine, RunOptions};

/// `cohort sweep`: many runs of one scenario over seeds and a grid of its keys.
#[derive(clap::Args, Debug, Clone)]
// The command's about and long help are the `cohort sweep` variant's doc comment
// (cli/src/main.rs), which clap puts first.
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// A path to a TOML file or the name of a built-in scenario (see `cohort scenarios`).
    #[arg(required_unless_present = "resume")]
    pub scenario: Option<String>,
    /// Seeds: A..B (B left out: 0..50 is 50 seeds), A..=B, N, or a list 1,5,9 [default:
    /// the scenario's seed].
    #[arg(long, value_name = "SEEDS")]
    pub seeds: Option<String>,
    /// A scenario key (dotted, as in the file: law.k2, faults.events[0].duration) and
    /// the values it takes, comma separated (a number, true/false, a string, an array
    /// or inline table in TOML syntax). Repeat for a grid: every combination runs.
    #[arg(long = "set", value_name = "KEY=V1,V2,..")]
    pub set: Vec<String>,
    /// Runs at once: worker threads with the in-process engine [default: the number of
    /// cores], runs of 9+ processes each with --engine processes [default: 1].
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// The engine of every run: in-process (the reference, fast) or processes (each run
    /// as one OS process per role, like `cohort run`).
    #[arg(long, value_enum, default_value_t = Engine::InProcess)]
    pub engine: Engine,
    /// The campaign folder: new, empty, or holding this same campaign, which is then
    /// resumed; one sweep's at a time (its .lock: a second sweep on it is refused)
    /// [default: sweeps/<scenario>-<UTC yyyymmdd-hhmmss>-<pid>, with -2, ... should that
    /// exist].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// What each run folder keeps: summaries (summary.json, events.csv, scenario.toml;
    /// nothing recorded) or runs (the whole folder, trajectory.csv included).
    #[arg(long, value_enum, default_value_t = Keep::Summaries)]
    pub keep: Keep,
    /// Run only the I-th of N slices of the grid (run index mod N = I - 1), for a
    /// cluster; merge the slices with `cohort sweep collect` [default: every run].
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Resume the campaign in DIR (after Ctrl-C, a crash or a kill): runs only what is
    /// missing. Takes no scenario or grid flags: the folder has them.
    #[arg(
        long,
        value_name = "DIR",
        conflicts_with_all = ["scenario", "seeds", "set", "engine", "out", "keep", "shard", "emit"]
    )]
    pub resume: Option<PathBuf>,
    /// Print instead a Slurm job-array script (one shard per array task) or a GNU
    /// parallel command line that runs the campaign in --shards slices into
    /// DIR/shard-I and collects them; nothing runs [default: run here].
    #[arg(long, value_enum, value_name = "KIND")]
    pub emit: Option<Emit>,
    /// (--emit) The number of shards.
    #[arg(long, value_name = "N", default_value_t = 4, requires = "emit")]
    pub shards: usize,
    /// Do not show the progress bar (it is hidden anyway when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
}

#[derive(clap::Subcommand, Debug, Clone)]
pub enum SweepCommand {
    /// Merge the folders of a campaign's shards into one campaign folder, identical to
    /// the unsharded sweep's.
    Collect(CollectArgs),
}

#[derive(clap::Args, Debug, Clone)]
pub struct CollectArgs {
    /// The shard folders (`--out` of each `cohort sweep --shard I/N`).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// The merged campaign folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    /// A Slurm job-array script (sbatch it).
    Slurm,
    /// A GNU parallel command line.
    Parallel,
}

/// What the caller provides that this crate does not have: the process engine.
#[derive(Default)]
pub struct Engines<'a> {
    pub processes: Option<&'a ProcessEngine>,
}

/// `cohort sweep ...`.
pub fn command(args: &SweepArgs, engines: &Engines) -> Result<()> {
    if let Some(SweepCommand::Collect(c)) = &args.command {
        let (plan, results) = crate::collect::collect(&c.dirs, &c.out)?;
        print_table(&plan, &results.points);
        println!(
            "collected {} runs from {} folder(s) into {}",
            results.rows.len(),
            c.dirs.len(),
            c.out.display()
        );
        print_files(&c.out, &results);
        return Ok(());
    }
    let (plan, dir) = match &args.resume {
        Some(dir) => (Plan::new(Campaign::load(dir)?)?, Some(dir.clone())),
        None => (Plan::new(define(args)?)?, args.out.clone()),
    };
    let default_name = || cohort_runfolder::claim::default_name(&plan.point_model(0).r.name, &[]);
    if let Some(kind) = args.emit {
        let dir = dir.unwrap_or_else(|| Path::new(SWEEPS).join(default_name()));
        let out = std::path::absolute(&dir).unwrap_or(dir.clone());
        let out = out.display().to_string();
        let cohort = std::env::current_exe()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|_| "cohort".into());
        let shards = args.shards.max(1);
        let text = match kind {
            Emit::Slurm => crate::emit::slurm(
                &plan.campaign,
                &out,
                shards,
                args.jobs.unwrap_or(1),
                &cohort,
            ),
            Emit::Parallel => crate::emit::parallel(&plan.campaign, &out, shards, &cohort),
        };
        print!("{text}");
        return Ok(());
    }
    // Held until the results are written.
    let lock = match dir {
        Some(dir) => prepare(&plan.campaign, &dir, args.resume.is_some())?,
        None => {
            let claimed = cohort_runfolder::claim::fresh(Path::new(SWEEPS), &default_name(), BY)?;
            plan.campaign.save(claimed.path())?;
            claimed.into_lock()
        }
    };
    let dir = lock.dir().to_path_buf();
    let jobs = args.jobs.unwrap_or(match plan.campaign.engine {
        Engine::InProcess => std::thread::available_parallelism().map_or(1, |n| n.get()),
        Engine::Processes => 1,
    });
    // Ctrl-C / SIGTERM as a flag: the workers take no new run, the runs under way end as
    // interrupted (their folders stay `.partial`, so a resume runs them again), and the
    // results of the runs done are written before the command exits.
    cohort_os::signals::install();
    let executed = crate::runner::execute(
        &plan,
        &dir,
        &RunOptions {
            jobs,
            quiet: args.quiet,
            processes: engines.processes,
        },
    )?;
    let results = crate::results::write(&plan, &dir)?;
    print_table(&plan, &results.points);
    print_run_line(&executed, jobs, &plan);
    print_files(&dir, &results);
    if executed.interrupted || !results.missing.is_empty() {
        return Err(SweepError::Interrupted {
            done: results.rows.len(),
            total: plan.runs().len(),
            dir,
        });
    }
    Ok(())
}

/// The campaign the flags define (checked: a bad flag is exit 2).
pub fn define(args: &SweepArgs) -> Result<Campaign> {
    let spec = args
        .scenario
        .as_deref()
        .ok_or_else(|| SweepError::Usage("give a scenario (or --resume DIR)".into()))?;
    let loaded = cohort_scenario::load(spec).map_err(|e| SweepError::Scenario(e.to_string()))?;
    let base = crate::apply::Base::from_loaded(&loaded)?;
    let seeds = match &args.seeds {
        Some(text) => text.parse::<Seeds>()?.0,
        None => vec![base.seed()],
    };
    let mut set = Vec::new();
    for text in &args.set {
        let arg: SetArg = text.parse()?;
        set.push(SetSpec {
            key: arg.key.to_string(),
            values: arg.values,
        });
    }
    let shard = args.shard.as_deref().map(str::parse::<Shard>).transpose()?;
    if args.jobs == Some(0) {
        return Err(SweepError::Usage("--jobs 0: give 1 or more".into()));
    }
    Ok(Campaign {
        schema: SCHEMA.into(),
        scenario: spec.to_owned(),
        origin: loaded.origin.clone(),
        source: loaded.source.clone(),
        seeds,
        seeds_text: args.seeds.clone(),
        set,
        engine: args.engine,
        keep: args.keep,
        shard,
    })
}

/// The folder of default campaign folders.
const SWEEPS: &str = "sweeps";
/// The command named in a campaign folder's lock.
const BY: &str = "cohort sweep";

/// Takes the lock of the campaign folder `dir` the user gave (creating it if missing),
/// then checks that it holds this campaign (resumed) or nothing yet (the campaign is
/// saved). The checks are made under the lock: two sweeps started at once on one folder
/// cannot both find it new, and the second is refused, naming the first.
fn prepare(campaign: &Campaign, dir: &Path, resuming: bool) -> Result<RunLock> {
    cohort_runfolder::claim::refuse_system_folder(dir)?;
    if resuming && !dir.join(crate::campaign::CAMPAIGN).exists() {
        return Err(SweepError::Campaign(format!(
            "{} is not a campaign folder",
            dir.display()
        )));
    }
    // Before the lock file is made: a folder of something else stays untouched.
    if !dir.join(crate::campaign::CAMPAIGN).exists() && !empty(dir)? {
        return Err(SweepError::Campaign(format!(
            "{} exists and is not a campaign folder: give another --out",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| SweepError::io(dir, e))?;
    let lock = RunLock::acquire(dir, BY).map_err(cohort_runfolder::ClaimError::from)?;
    if dir.join(crate::campaign::CAMPAIGN).exists() {
        let there = Campaign::load(dir)?;
        if &there != campaign {
            return Err(SweepError::Campaign(format!(
                "{} holds another campaign (its campaign.json differs): give another --out, \
                 or `cohort sweep --resume {}` to continue that one",
                dir.display(),
                dir.display()
            )));
        }
    } else {
        campaign.save(dir)?;
    }
    Ok(lock)
}

/// Whether `dir` is missing or holds nothing but a lock file (one a dead sweep left).
fn empty(dir: &Path) -> Result<bool> {
    match std::fs::read_dir(dir) {
        Ok(entries) => Ok(entries
            .flatten()
            .all(|e| e.file_name() == cohort_runfolder::LOCK)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(true),
        Err(e) => Err(SweepError::io(dir, e)),
    }
}

/// The per-point table: the key values, then what their seeds gave.
pub fn table(plan: &Plan, points: &[PointStats]) -> String {
    use crate::figures::short;
    let mut header: Vec<String> = plan.grid.axes.iter().map(|a| a.key.to_string()).collect();
    header.extend(
        [
            "runs",
            "bound met",
            "95% Wilson",
            "conv. time median [s]",
            "final error median [m]",
            "diverged",
            "failed",
        ]
        .map(String::from),
    );
    let mut rows = vec![header];
    for p in points {
        let mut r = p.values.clone();
        r.push(p.runs.to_string());
        r.push(format!("{}/{}", p.bound_met, p.runs));
        r.push(format!("{:.2}-{:.2}", p.wilson95.0, p.wilson95.1));
        r.push(match p.convergence_time_s {
            Some(s) if p.never_converged == 0 => short(s.median),
            Some(s) => format!("{} ({} never)", short(s.median), p.never_converged),
            None => "never".into(),
        });
        r.push(
            p.final_max_position_error
                .map_or("-".into(), |s| short(s.median)),
        );
        r.push(p.diverged.to_string());
        r.push(p.failed.to_string());
        rows.push(r);
    }
    let widths: Vec<usize> = (0..rows[0].len())
        .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
        .collect();
    let keys = plan.grid.axes.len();
    let mut out = String::new();
    for r in &rows {
        let cells: Vec<String> = r
            .iter()
            .zip(&widths)
            .enumerate()
            .map(|(c, (v, &w))| {
                // Key values left-aligned, figures right-aligned.
                if c < keys {
                    format!("{v:<w$}")
                } else {
                    format!("{v:>w$}")
                }
            })
            .collect();
        out.push_str(cells.join("  ").trim_end());
        out.push('\n');
    }
    out
}

fn print_table(plan: &Plan, points: &[PointStats]) {
    print!("{}", table(plan, points));
}

fn print_run_line(e: &Executed, jobs: usize, plan: &Plan) {
    let rate = if e.wall_s > 0.0 {
        e.ran as f64 / e.wall_s
    } else {
        0.0
    };
    let mut line = format!(
        "{} run(s) in {:.1} s ({rate:.2} runs/s, {jobs} job(s), {})",
        e.ran,
        e.wall_s,
        plan.campaign.engine.name()
    );
    if e.skipped > 0 {
        line.push_str(&format!("; {} done before", e.skipped));
    }
    if e.missing > 0 {
        line.push_str(&format!("; {} not run", e.missing));
    }
    println!("{line}");
}

fn print_files(dir: &Path, r: &Results) {
    println!(
        "results: {}/sweep.csv, sweep.json, timing.csv, index.html, figures/ ({} files)",
        dir.display(),
        r.files.len().saturating_sub(1)
    );
    for n in &r.notes {
        println!("note: {n}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_runfolder::{ClaimError, LOCK, LockError};

    fn campaign(seed: u64) -> Campaign {
        let loaded = cohort_scenario::load("sim2-novel").expect("builtin");
        Campaign {
            schema: SCHEMA.into(),
            scenario: "sim2-novel".into(),
            origin: loaded.origin.clone(),
            source: loaded.source.clone(),
            seeds: vec![seed],
            seeds_text: None,
            set: Vec::new(),
            engine: Engine::InProcess,
            keep: Keep::Summaries,
            shard: None,
        }
    }

    #[test]
    fn a_campaign_folder_is_one_sweeps_at_a_time() {
        let base = tempfile::tempdir().unwrap();
        let dir = base.path().join("c");
        let first = prepare(&campaign(1), &dir, false).expect("a new folder");
        assert!(dir.join(LOCK).is_file() && dir.join(crate::campaign::CAMPAIGN).is_file());
        // The same campaign, while the first sweep holds it: refused, exit 2.
        let err = prepare(&campaign(1), &dir, true).unwrap_err();
        assert!(
            matches!(
                err,
                SweepError::Folder(ClaimError::Lock(LockError::Held { .. }))
            ),
            "{err}"
        );
        assert_eq!(err.exit_code(), 2);
        assert!(err.to_string().contains("in use by process"), "{err}");
        // Once it is dropped, the same campaign is resumed.
        drop(first);
        let again = prepare(&campaign(1), &dir, true).expect("resumed");
        drop(again);
    }

    #[test]
    fn another_campaign_or_other_files_are_never_overwritten() {
        let base = tempfile::tempdir().unwrap();
        let dir = base.path().join("c");
        drop(prepare(&campaign(1), &dir, false).unwrap());
        let saved = std::fs::read_to_string(dir.join(crate::campaign::CAMPAIGN)).unwrap();
        let err = prepare(&campaign(2), &dir, false).unwrap_err();
        assert!(err.to_string().contains("holds another campaign"), "{err}");
        let now = std::fs::read_to_string(dir.join(crate::campaign::CAMPAIGN)).unwrap();
        assert_eq!(saved, now, "the first campaign is kept");
        // A folder of something else: refused, and given no lock file.
        let other = base.path().join("other");
        std::fs::create_dir(&other).unwrap();
        std::fs::write(other.join("notes.txt"), "mine").unwrap();
        let err = prepare(&campaign(1), &other, false).unwrap_err();
        assert!(
            err.to_string().contains("is not a campaign folder"),
            "{err}"
        );
        assert!(!other.join(LOCK).exists());
        // Resuming a folder that holds no campaign is refused.
        let empty = base.path().join("empty");
        assert!(prepare(&campaign(1), &empty, true).is_err());
        // A system folder is refused before anything is made.
        let err = prepare(&campaign(1), Path::new("/usr"), false).unwrap_err();
        assert!(
            matches!(err, SweepError::Folder(ClaimError::SystemFolder { .. })),
            "{err}"
        );
    }
}
