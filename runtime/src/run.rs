//! The in-process engine's entry points: a run of every task in this process
//! ([`crate::drive::in_process`]), the reference every multi-process run is checked
//! against, with or without a runtime-control hook, options or a replay's script.

use std::path::Path;

use cohort_engine::{Model, Script, Summary, TopologyStep};

use crate::drive::in_process::{self, Drive, Options, RunError};

/// Runs the whole scenario in this process and writes the run folder `dir`.
/// `progress` is called after every tick with the tick number.
pub fn run_in_process(
    m: &Model,
    dir: &Path,
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, RunError> {
    run_in_process_with(m, dir, &mut |_, _| {}, progress)
}

/// [`run_in_process`] with a hook for runtime commands: `control(k, topology)` is
/// called after tick `k`, as the topology manager process would receive a `cohort link` /
/// `cohort vehicle` command while tick `k` is in force; what it sends through
/// [`TopologyStep::command`] or [`TopologyStep::vehicle_lost`] takes effect at tick
/// `k + 1`.
pub fn run_in_process_with(
    m: &Model,
    dir: &Path,
    control: &mut dyn FnMut(u64, &mut TopologyStep),
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, RunError> {
    run_in_process_opts(m, dir, &Options::default(), control, progress)
}

/// [`run_in_process_with`] with [`Options`].
pub fn run_in_process_opts(
    m: &Model,
    dir: &Path,
    options: &Options,
    control: &mut dyn FnMut(u64, &mut TopologyStep),
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, RunError> {
    in_process::run(
        m,
        dir,
        Drive {
            options,
            script: &Script::none(),
            control,
            progress,
        },
    )
}

/// Runs a model with the runtime changes of a live run (`cohort replay`): the commands
/// and losses go to the topology manager one tick before they took effect, and a vehicle
/// whose process died stops at the tick its commands stopped, as in the processes: its
/// last broadcast and command are held (the plant applies `on_disable`), and the run
/// folder logs `vehicle-silent` there.
pub fn run_in_process_script(
    m: &Model,
    dir: &Path,
    options: &Options,
    script: &Script,
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, RunError> {
    in_process::run(
        m,
        dir,
        Drive {
            options,
            script,
            control: &mut |_, _| {},
            progress,
        },
    )
}
