//! A Python agent in a run: `cohort run <scenario> --external agent:J` in the background,
//! the contract it writes, a Python process (the package's venv, [`crate::python`])
//! that takes vehicle `J`'s place with it, and both waited for. The tests that hold a
//! Python law to cohort's own compare the run folder with the in-process engine's.

use crate::SpawnGuarded;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::{run_cmd, scratch, text, wait_output};

/// How long a lockstep run with a Python agent may take before it counts as a hang.
pub const RUN_TIMEOUT: Duration = Duration::from_secs(600);

/// `python <args>` from `/` (so the package comes from the venv, not the checkout), its
/// output piped.
pub fn spawn_python(python: &Path, args: &[&str]) -> Child {
    Command::new(python)
        .current_dir("/")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning the Python agent")
}

/// What a run with a Python agent left: its folder and both processes' output.
pub struct PythonRun {
    pub out: PathBuf,
    pub launcher: Output,
    pub agent: Output,
}

/// Runs `scenario` (lockstep, processes engine) under run id `id` with vehicle `j` left
/// to `python <agent_args...> --contract <the contract the launcher writes>`.
pub fn run_with_python(
    python: &Path,
    scenario: &str,
    j: usize,
    id: &str,
    agent_args: &[&str],
) -> PythonRun {
    let out = scratch("pyrun");
    let external = format!("agent:{j}");
    let mut launcher = run_cmd(
        scenario,
        "processes",
        &out,
        &["--run-id", id, "--external", &external],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn_guarded()
    .expect("spawning cohort run");
    // The launcher writes the contract after spawning its own roles.
    let contract = out.join(format!("external/agent-{j}.json"));
    let deadline = Instant::now() + Duration::from_secs(60);
    while !contract.is_file() {
        if Instant::now() > deadline || launcher.try_wait().ok().flatten().is_some() {
            let _ = launcher.kill();
            let o = launcher.wait_with_output().ok();
            panic!(
                "no {} from the launcher: {}",
                contract.display(),
                o.map(|o| text(&o)).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut args = agent_args.to_vec();
    args.extend(["--contract", contract.to_str().expect("a UTF-8 path")]);
    let agent = spawn_python(python, &args);
    let launcher = wait_output(launcher, RUN_TIMEOUT);
    let agent = wait_output(agent, Duration::from_secs(60));
    PythonRun {
        out,
        launcher,
        agent,
    }
}

/// The in-process run of `scenario`: the reference a run with a Python agent must equal.
pub fn in_process_reference(scenario: &str) -> PathBuf {
    let out = scratch("pyref");
    let o = crate::output_timeout(run_cmd(scenario, "in-process", &out, &[]), RUN_TIMEOUT);
    assert!(o.status.success(), "the in-process run: {}", text(&o));
    out
}
