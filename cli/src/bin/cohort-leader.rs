//! `cohort-leader`: the virtual leader's reference, published tick by tick; the task is
//! `cohort_runtime::tasks::LeaderTask`.

use clap::Parser;
use cohort_ipc_schema::Role;
use cohort_launcher::RoleArgs;
use cohort_launcher::host::run_role;
use cohort_runtime::tasks::LeaderTask;

#[derive(Parser, Debug)]
#[command(
    name = "cohort-leader",
    version,
    about = "cohort's leader process: publishes the virtual leader's reference",
    long_about = "cohort's leader process: publishes the virtual leader's reference \
        trajectory for every tick. Normally started by `cohort run --engine processes`."
)]
struct Args {
    #[command(flatten)]
    role: RoleArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let result = run_role(&args.role, Role::Leader, |o| {
        Ok(LeaderTask::open(o.model, o.ports)?)
    });
    cohort_ipc::process::exit_code("cohort-leader", result)
}
