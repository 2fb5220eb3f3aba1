//! The in-process driver: every task of a run in one loop over in-memory mailboxes, its
//! phases in the order of one lockstep tick (docs/design.md, "One tick in lockstep"):
//! topology and leader publish tick `k`, the plant senses, every agent broadcasts, every
//! agent commands, the plant actuates, the recorder records. Each phase must be ready when
//! its turn comes: the loop is the lockstep protocol with nobody to wait for.
//!
//! Its options are what a process cannot do: run the agents only every
//! `control_every`-th tick (a slower controller, the plant holding each command), play a
//! replay's [`Script`] (its logged runtime changes handed to the topology manager the
//! tick before they took effect, a vehicle whose process died silenced from the tick its
//! commands stopped), a hook that acts on the topology manager between ticks, and a stop
//! request.

use std::path::Path;

use cohort_engine::{Model, Outcome, Script, StepTimes, Summary, TopologyStep, WriterTuning};
use cohort_ipc_schema::Role;

use crate::mem::Bus;
use crate::ports::{Policies, Ports, Wiring};
use crate::task::{Ctx, End, Flow, Phase, Ready, Task};
use crate::tasks::{AgentTask, LeaderTask, PlantTask, RecorderSetup, RecorderTask, TopologyTask};

/// How the in-process engine runs a model.
#[derive(Debug, Clone)]
pub struct Options {
    /// The agents compute a command every `control_every`-th tick, with `control_every *
    /// dt` as the Euler step of their estimators, and the plant holds it in between: a
    /// controller that many times slower than the plant, without delay or jitter (what
    /// the realtime mode's control rate alone does to the error). 1: every tick, the
    /// lockstep reference.
    pub control_every: u64,
    /// Asked after every tick: a reason ends the run there, as `Outcome::Interrupted` (a
    /// Ctrl-C).
    pub stop: fn() -> Option<String>,
    /// Write `trajectory.csv` (true: the default). Without it the summary and the events
    /// are the same, and a run costs a fraction (a campaign of many runs, `cohort sweep`).
    pub trajectory: bool,
    /// How the trajectory is formatted and on which thread it is written (the same bytes
    /// either way; `cohort bench record` compares their speed).
    pub writer: WriterTuning,
    /// Time every call of the agents' laws and safety filters and of the plant's sensing
    /// into these (`cohort bench safety`; none: the default, nothing looks at the clock).
    pub step_times: Option<StepTimes>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            control_every: 1,
            stop: || None,
            trajectory: true,
            writer: WriterTuning::default(),
            step_times: None,
        }
    }
}

/// Why an in-process run could not be run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Engine(#[from] cohort_engine::EngineError),
    #[error("a scripted change was refused: {0}")]
    Script(String),
    #[error(transparent)]
    Task(#[from] anyhow::Error),
}

/// What the in-process driver runs besides the model.
pub struct Drive<'a> {
    pub options: &'a Options,
    pub script: &'a Script,
    /// Called after tick `k`, as the topology manager process would receive a `cohort
    /// link` / `cohort vehicle` command while tick `k` is in force; what it sends through
    /// [`TopologyStep::command`] or [`TopologyStep::vehicle_lost`] takes effect at `k + 1`.
    pub control: &'a mut dyn FnMut(u64, &mut TopologyStep),
    /// Called after every tick with the tick number.
    pub progress: &'a mut dyn FnMut(u64),
}

/// Every task of one run.
struct Tasks {
    topology: TopologyTask,
    leader: LeaderTask,
    plant: PlantTask,
    agents: Vec<AgentTask>,
    recorder: RecorderTask,
}

/// Runs `m` in this process and writes the run folder `dir`.
pub fn run(m: &Model, dir: &Path, drive: Drive) -> Result<Summary, RunError> {
    drive
        .script
        .check(m)
        .map_err(cohort_engine::EngineError::Script)?;
    let every = drive.options.control_every.max(1);
    let bus = Bus::new();
    let wiring = Wiring::of(m);
    let policies = if every == 1 {
        Policies::Lockstep
    } else {
        Policies::HeldCommands
    };
    let ports = |role| Ports {
        transport: &bus,
        role,
        run_id: "in-process",
        wiring: &wiring,
        policies,
        meter: None,
    };
    let setup = RecorderSetup {
        engine: "in-process",
        mode: if every == 1 {
            "lockstep"
        } else {
            "emulated-slow-control"
        },
        trajectory: drive.options.trajectory,
        writer: drive.options.writer,
        durable: false,
    };
    let period = m.dt() * every as f64;
    // Every port before the first sample: a mailbox gets what is published after it
    // exists.
    let mut tasks = Tasks {
        topology: TopologyTask::open(m, &ports(Role::Topology)).map_err(anyhow::Error::from)?,
        leader: LeaderTask::open(m, &ports(Role::Leader)).map_err(anyhow::Error::from)?,
        plant: PlantTask::open(m, &ports(Role::Plant), false).map_err(anyhow::Error::from)?,
        agents: (1..=m.vehicles())
            .map(|j| AgentTask::open(m, &ports(Role::Agent(j)), j, period))
            .collect::<Result<_, _>>()
            .map_err(anyhow::Error::from)?,
        recorder: RecorderTask::open(m, &ports(Role::Recorder), dir, setup)?,
    };
    if let Some(times) = &drive.options.step_times {
        tasks.plant.time_with(times.clone());
        for agent in &mut tasks.agents {
            agent.time_with(times.clone());
        }
    }
    let mut ctx = Ctx::unmetered();
    match ticks(m, &mut tasks, &mut ctx, every, drive) {
        Ok(outcome) => {
            // A recorder that ended the run (a divergence) has its own outcome.
            let outcome = tasks.recorder.take_outcome().unwrap_or(outcome);
            Ok(tasks.recorder.close(&mut ctx, outcome)?)
        }
        Err(e) => {
            // The run folder could not be written (or a task failed): say so in the
            // summary if the disk takes it, and hand the first error out.
            tasks.recorder.fail(&e);
            Err(e.into())
        }
    }
}

/// The tick loop; the outcome of the run.
fn ticks(
    m: &Model,
    tasks: &mut Tasks,
    ctx: &mut Ctx,
    every: u64,
    drive: Drive,
) -> anyhow::Result<Outcome> {
    let mut plant_ended = false;
    for k in 0..=m.ticks() {
        // Vehicles whose process died: no broadcast, no command from here on.
        ctx.lost = drive.script.silent_at(k);
        step(&mut tasks.topology, Phase::Publish, k, ctx)?;
        step(&mut tasks.leader, Phase::Publish, k, ctx)?;
        if !plant_ended {
            step(&mut tasks.plant, Phase::Sense, k, ctx)?;
        }
        if k % every == 0 && !plant_ended {
            for phase in [Phase::Broadcast, Phase::Command] {
                for agent in &mut tasks.agents {
                    if ctx.is_lost(agent.vehicle()) {
                        // Its inboxes are read and left, as a dead process's would be.
                        agent.ready(phase, k, ctx)?;
                    } else {
                        step(agent, phase, k, ctx)?;
                    }
                }
            }
        }
        if !plant_ended && step(&mut tasks.plant, Phase::Actuate, k, ctx)?.is_some() {
            plant_ended = true;
        }
        if let Some(end) = step(&mut tasks.recorder, Phase::Record, k, ctx)? {
            // The recorder's own outcome says why.
            return Ok(Outcome::Diverged(format!(
                "the run ended at tick {k}: {end:?}"
            )));
        }
        for change in drive.script.due(k) {
            if let Err(e) = tasks.topology.change(change)? {
                // Not reached: `check` made every change once before the run.
                return Ok(Outcome::Failed(format!(
                    "a scripted change was refused: {e}"
                )));
            }
        }
        (drive.control)(k, tasks.topology.step_mut());
        tasks.topology.serve(ctx)?;
        (drive.progress)(k);
        if let Some(why) = (drive.options.stop)() {
            return Ok(Outcome::Interrupted(why));
        }
    }
    if !plant_ended {
        tasks.plant.finish(ctx, End::Done)?;
    }
    if tasks.recorder.ready_to_finish(ctx)? != Ready::Yes {
        anyhow::bail!("in-process run: the plant's end of run did not reach the recorder");
    }
    Ok(Outcome::Completed)
}

/// Runs `phase` of tick `k`, which must be ready; the end it reports, if any.
fn step<T: Task>(task: &mut T, phase: Phase, k: u64, ctx: &mut Ctx) -> anyhow::Result<Option<End>> {
    match task.ready(phase, k, ctx)? {
        Ready::Yes => {}
        Ready::NotYet | Ready::Never => anyhow::bail!(
            "in-process run: {} is not ready for {phase:?} at tick {k}: it waits for {}",
            task.role(),
            task.awaits(phase, k)
        ),
    }
    Ok(match task.process(phase, k, ctx)? {
        Flow::Next => None,
        Flow::End(e) => Some(e),
    })
}
