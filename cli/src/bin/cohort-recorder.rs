//! `cohort-recorder`: writes the run folder from what the other processes publish; the
//! task is `cohort_runtime::tasks::RecorderTask`.

use std::path::PathBuf;

use clap::Parser;
use cohort_runtime::RoleArgs;
use cohort_runtime::drive::{Identity, run_role};
use cohort_runtime::tasks::RecorderTask;

#[derive(Parser, Debug)]
#[command(
    name = "cohort-recorder",
    version,
    about = "cohort's recorder process: writes the run folder",
    long_about = "cohort's recorder process: records every tick of a run into the run \
        folder (trajectory.csv, events.csv, summary.json), never dropping a sample in \
        lockstep. Normally started by `cohort run --engine processes`."
)]
struct Args {
    /// The run folder to write.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    #[command(flatten)]
    role: RoleArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let out = args.out.clone();
    let result = run_role(&args.role, Identity::recorder(), |m, ports| {
        RecorderTask::open(m, ports, &out)
    });
    cohort_ipc::process::exit_code("cohort-recorder", result)
}
