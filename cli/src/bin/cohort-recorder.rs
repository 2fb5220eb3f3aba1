//! `cohort-recorder`: writes the run folder from what the other processes publish; the
//! task is `cohort_runtime::tasks::RecorderTask`.

use std::path::PathBuf;

use clap::Parser;
use cohort_engine::WriterTuning;
use cohort_ipc_schema::Role;
use cohort_launcher::Mode;
use cohort_launcher::RoleArgs;
use cohort_launcher::host::run_role;
use cohort_runtime::tasks::{RecorderSetup, RecorderTask};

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
    let result = run_role(&args.role, Role::Recorder, |o| {
        let setup = RecorderSetup {
            engine: "processes",
            mode: o.mode.name(),
            trajectory: true,
            // Every tick handed to the writer thread as it ends: a kill -9 of this process
            // costs no more rows than the file's own buffer held.
            writer: WriterTuning {
                gather: false,
                ..WriterTuning::default()
            },
            // Lockstep: flushed after every tick, so a crash elsewhere loses no recorded
            // row; realtime: a flush per row at 1 kHz would cost the host more than it
            // saves.
            durable: o.mode == Mode::Lockstep,
        };
        RecorderTask::open(o.model, o.ports, &out, setup)
    });
    cohort_ipc::process::exit_code("cohort-recorder", result)
}
