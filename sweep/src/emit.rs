//! `--emit slurm` and `--emit parallel`: the command lines that run a campaign's shards
//! on a cluster or on many cores with an existing scheduler (cohort writes no scheduler
//! of its own). Each shard is `cohort sweep ... --shard I/N --out DIR/shard-I`, and
//! `cohort sweep collect DIR/shard-* --out DIR` merges them into the result of the
//! unsharded sweep. A shard whose folder exists resumes (Slurm requeues, parallel
//! retries), so either may run a task twice.

use crate::campaign::Campaign;

/// Quotes `word` for a POSIX shell when it needs it.
pub fn shell_quote(word: &str) -> String {
    let plain = !word.is_empty()
        && word
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+@%".contains(&b));
    if plain {
        word.to_owned()
    } else {
        format!("'{}'", word.replace('\'', "'\\''"))
    }
}

/// The arguments of `cohort sweep` that define `campaign` (without `--out`, `--shard`,
/// `--jobs`). A scenario file is given by its absolute path, so that any node finds it
/// on a shared file system.
pub fn campaign_args(campaign: &Campaign) -> Vec<String> {
    let scenario = if campaign.origin.starts_with("builtin:") {
        campaign.scenario.clone()
    } else {
        std::path::absolute(&campaign.scenario)
            .map(|p| p.display().to_string())
            .unwrap_or_else(|_| campaign.scenario.clone())
    };
    let mut args = vec![scenario];
    if let Some(s) = &campaign.seeds_text {
        args.push("--seeds".into());
        args.push(s.clone());
    }
    for s in &campaign.set {
        args.push("--set".into());
        args.push(format!("{}={}", s.key, s.values.join(",")));
    }
    args.push("--engine".into());
    args.push(campaign.engine.name().into());
    args.push("--keep".into());
    args.push(
        match campaign.keep {
            crate::campaign::Keep::Summaries => "summaries",
            crate::campaign::Keep::Runs => "runs",
        }
        .into(),
    );
    args
}

fn join(args: &[String]) -> String {
    args.iter()
        .map(|a| shell_quote(a))
        .collect::<Vec<_>>()
        .join(" ")
}

/// A Slurm job-array script: one array task per shard, each with `--cpus-per-task`
/// worker threads; collect once every task is done.
pub fn slurm(campaign: &Campaign, out: &str, shards: usize, cpus: usize, cohort: &str) -> String {
    let out_q = shell_quote(out);
    let name = campaign.scenario.rsplit('/').next().unwrap_or("sweep");
    let name: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!(
        "#!/bin/bash\n\
         # A cohort campaign as a Slurm job array: one shard of the grid per array task.\n\
         # Submit:   sbatch THIS_FILE\n\
         # Then:     {cohort} sweep collect {out_q}/shard-* --out {out_q}\n\
         #           (or submit a collect job with --dependency=afterok:<this job id>)\n\
         # A requeued or re-run task resumes its shard: finished runs are not run again.\n\
         #SBATCH --job-name=cohort-{name}\n\
         #SBATCH --array=1-{shards}\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --output={out}/logs/shard-%a.log\n\
         set -euo pipefail\n\
         mkdir -p {out_q}/logs\n\
         COHORT=${{COHORT:-{cohort}}}\n\
         \"$COHORT\" sweep {args} \\\n    --jobs \"${{SLURM_CPUS_PER_TASK:-1}}\" --quiet \\\n    \
         --shard \"$SLURM_ARRAY_TASK_ID/{shards}\" --out {out_q}/shard-\"$SLURM_ARRAY_TASK_ID\"\n",
        args = join(&campaign_args(campaign)),
    )
}

/// A GNU parallel command line (after a `mkdir` of the folder its job log goes to): one
/// shard per job slot (`-q`: parallel quotes the
/// arguments again for the shell it runs them in), then the collect.
pub fn parallel(campaign: &Campaign, out: &str, shards: usize, cohort: &str) -> String {
    let out_q = shell_quote(out);
    format!(
        "mkdir -p {out_q} && parallel -q --halt never --joblog {out_q}/parallel.log {cohort} sweep {args} \
         --jobs 1 --quiet --shard {{}}/{shards} --out {out_q}/shard-{{}} ::: $(seq 1 {shards}) \
         && {cohort} sweep collect {out_q}/shard-* --out {out_q}\n",
        args = join(&campaign_args(campaign)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::{Engine, Keep, SCHEMA, SetSpec};

    fn campaign() -> Campaign {
        Campaign {
            schema: SCHEMA.into(),
            scenario: "faults-random-links".into(),
            origin: "builtin:faults-random-links".into(),
            source: String::new(),
            seeds: (0..50).collect(),
            seeds_text: Some("0..50".into()),
            set: vec![SetSpec {
                key: "faults.loss.drop".into(),
                values: vec!["0".into(), "0.25".into(), "0.5".into()],
            }],
            engine: Engine::InProcess,
            keep: Keep::Summaries,
            shard: None,
        }
    }

    #[test]
    fn words_are_quoted_only_when_needed() {
        assert_eq!(shell_quote("law.k2=1,2"), "law.k2=1,2");
        assert_eq!(
            shell_quote("leader.center=[0.0, 1.0]"),
            "'leader.center=[0.0, 1.0]'"
        );
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        assert_eq!(shell_quote(""), "''");
    }

    #[test]
    fn the_slurm_script_runs_one_shard_per_array_task() {
        let s = slurm(&campaign(), "camp", 8, 2, "cohort");
        assert!(s.starts_with("#!/bin/bash\n"));
        assert!(s.contains("#SBATCH --array=1-8\n"), "{s}");
        assert!(s.contains("--shard \"$SLURM_ARRAY_TASK_ID/8\""), "{s}");
        assert!(
            s.contains("sweep faults-random-links --seeds 0..50 --set faults.loss.drop=0,0.25,0.5"),
            "{s}"
        );
        assert!(s.contains("sweep collect camp/shard-* --out camp"), "{s}");
    }

    #[test]
    fn the_parallel_line_runs_every_shard_then_collects() {
        let p = parallel(&campaign(), "camp", 4, "cohort");
        assert!(p.starts_with("mkdir -p camp && parallel -q "), "{p}");
        assert!(
            p.contains("--shard {}/4 --out camp/shard-{} ::: $(seq 1 4)"),
            "{p}"
        );
        assert!(
            p.trim_end()
                .ends_with("&& cohort sweep collect camp/shard-* --out camp"),
            "{p}"
        );
    }
}
