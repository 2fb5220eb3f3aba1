//! `cohort-agent`: one follower's controller, one process per vehicle; the task is
//! `cohort_runtime::tasks::AgentTask`.

use clap::Parser;
use cohort_ipc_schema::Role;
use cohort_launcher::RoleArgs;
use cohort_launcher::host::run_role;
use cohort_runtime::tasks::AgentTask;

#[derive(Parser, Debug)]
#[command(
    name = "cohort-agent",
    version,
    about = "cohort's agent process: the controller of one follower vehicle",
    long_about = "cohort's agent process: the distributed controller of one follower \
        vehicle. Normally started by `cohort run --engine processes`."
)]
struct Args {
    /// The follower this process controls, 1..=m.
    #[arg(long, value_name = "J")]
    vehicle: usize,
    #[command(flatten)]
    role: RoleArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let j = args.vehicle;
    let result = run_role(&args.role, Role::Agent(j), |o| {
        Ok(AgentTask::open(o.model, o.ports, j, o.control_period())?)
    });
    cohort_ipc::process::exit_code(&format!("cohort-agent {j}"), result)
}
