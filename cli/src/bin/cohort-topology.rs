//! `cohort-topology`: the topology manager, the single authority over which links are in
//! force at each tick, and the server of runtime control; the task is
//! `cohort_runtime::tasks::TopologyTask`.

use clap::Parser;
use cohort_ipc_schema::Role;
use cohort_launcher::RoleArgs;
use cohort_launcher::host::run_role;
use cohort_runtime::tasks::TopologyTask;

#[derive(Parser, Debug)]
#[command(
    name = "cohort-topology",
    version,
    about = "cohort's topology manager process: publishes the links in force",
    long_about = "cohort's topology manager process: publishes, for every tick, the links \
        in force (switching schedule, faults, runtime commands) and the events for \
        events.csv, and serves `cohort link`, `cohort vehicle` and `cohort status`. \
        Normally started by `cohort run --engine processes`."
)]
struct Args {
    #[command(flatten)]
    role: RoleArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let result = run_role(&args.role, Role::Topology, |o| {
        Ok(TopologyTask::open(o.model, o.ports)?)
    });
    cohort_ipc::process::exit_code("cohort-topology", result)
}
