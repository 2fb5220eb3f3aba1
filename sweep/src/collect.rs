//! `cohort sweep collect DIR... --out DIR`: merges the folders of a campaign's shards
//! into one campaign folder, which is then exactly the folder the unsharded sweep writes
//! (its campaign, every run folder, and result files derived from those alone).

use std::path::{Path, PathBuf};

use crate::campaign::{Campaign, Plan, RUNS};
use crate::error::{Result, SweepError};
use crate::results::{self, Results};
use crate::runner::{finished, run_dir};

/// Merges `dirs` (shards of one campaign, or folders holding some of its runs) into
/// `out`. Every run of the campaign must be finished in one of them.
pub fn collect(dirs: &[PathBuf], out: &Path) -> Result<(Plan, Results)> {
    let Some(first) = dirs.first() else {
        return Err(SweepError::Usage("collect: give the shard folders".into()));
    };
    let campaign = Campaign::load(first)?.whole();
    for d in &dirs[1..] {
        if Campaign::load(d)?.whole() != campaign {
            return Err(SweepError::Campaign(format!(
                "{} and {} are not shards of the same campaign (their campaign.json differ \
                 in more than the shard)",
                first.display(),
                d.display()
            )));
        }
    }
    let out_abs = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    for d in dirs {
        if std::path::absolute(d).unwrap_or_else(|_| d.clone()) == out_abs {
            return Err(SweepError::Usage(format!(
                "collect: --out {} is one of the shard folders: give another",
                out.display()
            )));
        }
    }
    let plan = Plan::new(campaign.clone()).map_err(|e| match e {
        SweepError::Io { .. } => e,
        other => SweepError::Campaign(format!("{}: {other}", first.display())),
    })?;
    if out.join(crate::campaign::CAMPAIGN).exists() && Campaign::load(out)?.whole() != campaign {
        return Err(SweepError::Campaign(format!(
            "{} holds another campaign",
            out.display()
        )));
    }
    // Where each run is: the first folder that has it finished.
    let mut sources = Vec::new();
    let mut missing = Vec::new();
    for run in plan.grid.runs() {
        if finished(out, &run).is_some() {
            continue;
        }
        match dirs.iter().find(|d| finished(d, &run).is_some()) {
            Some(d) => sources.push((run_dir(d, &run), run)),
            None => missing.push(run.name),
        }
    }
    if !missing.is_empty() {
        let shown: Vec<&str> = missing.iter().take(5).map(String::as_str).collect();
        return Err(SweepError::Campaign(format!(
            "{} run(s) of the campaign are in none of the folders (e.g. {}): run or resume \
             the shards that hold them (`cohort sweep --resume SHARD_DIR`) first",
            missing.len(),
            shown.join(", ")
        )));
    }
    let runs = out.join(RUNS);
    std::fs::create_dir_all(&runs).map_err(|e| SweepError::io(&runs, e))?;
    // Held until the results are written: a sweep or another collect on `out` meanwhile
    // is refused rather than mixing its runs with these.
    let _lock = cohort_runfolder::RunLock::acquire(out, "cohort sweep collect")
        .map_err(cohort_runfolder::ClaimError::from)?;
    campaign.save(out)?;
    for (from, run) in &sources {
        let target = run_dir(out, run);
        let partial = target.with_file_name(format!("{}.partial", run.name));
        let _ = std::fs::remove_dir_all(&partial);
        copy_dir(from, &partial)?;
        let _ = std::fs::remove_dir_all(&target);
        std::fs::rename(&partial, &target).map_err(|e| SweepError::io(&target, e))?;
    }
    let results = results::write(&plan, out)?;
    Ok((plan, results))
}

fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).map_err(|e| SweepError::io(to, e))?;
    let entries = std::fs::read_dir(from).map_err(|e| SweepError::io(from, e))?;
    for e in entries {
        let e = e.map_err(|e| SweepError::io(from, e))?;
        let path = e.path();
        let dest = to.join(e.file_name());
        if path.is_dir() {
            copy_dir(&path, &dest)?;
        } else {
            std::fs::copy(&path, &dest).map_err(|err| SweepError::io(&path, err))?;
        }
    }
    Ok(())
}
