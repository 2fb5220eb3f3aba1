//! `cohort-plant`: the physics of every vehicle (RK4, input held) and the run's clock;
//! the task is `cohort_runtime::tasks::PlantTask`.

use clap::Parser;
use cohort_ipc_schema::Role;
use cohort_launcher::RoleArgs;
use cohort_launcher::host::run_role;
use cohort_runtime::tasks::PlantTask;

#[derive(Parser, Debug)]
#[command(
    name = "cohort-plant",
    version,
    about = "cohort's plant process: integrates every vehicle and clocks the run",
    long_about = "cohort's plant process: integrates every vehicle (RK4, input held) and is \
        the clock of a run. Normally started by `cohort run --engine processes`."
)]
struct Args {
    #[command(flatten)]
    role: RoleArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let result = run_role(&args.role, Role::Plant, |o| {
        // Realtime: a command older than the link timeout is not applied.
        Ok(PlantTask::open(o.model, o.ports, o.mode.is_realtime())?)
    });
    cohort_ipc::process::exit_code("cohort-plant", result)
}
