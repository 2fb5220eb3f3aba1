//! The in-process engine: every role in one loop, in the order of one lockstep tick
//! (docs/design.md, section "One lockstep tick"). This is the reference every multi-process
//! run is checked against.
//!
//! With a fault plan the same loop applies it through the same role functions: the
//! topology manager's [`TopologyRole::at`] (schedule, faults, alive mask), the agents'
//! loss model inside [`AgentRole::command`], and the plant's
//! [`PlantRole::advance_with`] (hold or brake for disabled vehicles).

use std::path::Path;

use crate::script::{Script, silent_event};
use crate::{
    AgentRole, EXTRA_LEN, EngineError, LeaderRole, Model, Outcome, PlantRole, RunWriter, Stamped,
    Summary, TopologyRole, WriteError, WriterTuning,
};

/// How the in-process engine runs a model.
#[derive(Debug, Clone, Copy)]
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
}

impl Default for Options {
    fn default() -> Self {
        Options {
            control_every: 1,
            stop: || None,
            trajectory: true,
            writer: WriterTuning::default(),
        }
    }
}

/// Runs the whole scenario in this process and writes the run folder `dir`.
/// `progress` is called after every tick with the tick number.
pub fn run_in_process(
    m: &Model,
    dir: &Path,
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, EngineError> {
    run_in_process_with(m, dir, &mut |_, _| {}, progress)
}

/// [`run_in_process`] with a hook for runtime commands: `control(k, topology)` is
/// called after tick `k`'s commands are computed, as the topology manager process
/// would receive a `cohort link` / `cohort vehicle` command while tick `k` is in
/// force; what it sends through [`TopologyRole::command`] or
/// [`TopologyRole::vehicle_lost`] takes effect at tick `k + 1`.
pub fn run_in_process_with(
    m: &Model,
    dir: &Path,
    control: &mut dyn FnMut(u64, &mut TopologyRole),
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, EngineError> {
    run_in_process_opts(m, dir, &Options::default(), control, progress)
}

/// [`run_in_process_with`] with [`Options`].
pub fn run_in_process_opts(
    m: &Model,
    dir: &Path,
    options: &Options,
    control: &mut dyn FnMut(u64, &mut TopologyRole),
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, EngineError> {
    run_loop(m, dir, options, &Script::none(), control, progress)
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
) -> Result<Summary, EngineError> {
    run_loop(m, dir, options, script, &mut |_, _| {}, progress)
}

fn run_loop(
    m: &Model,
    dir: &Path,
    options: &Options,
    script: &Script,
    control: &mut dyn FnMut(u64, &mut TopologyRole),
    progress: &mut dyn FnMut(u64),
) -> Result<Summary, EngineError> {
    script.check(m).map_err(EngineError::Script)?;
    let n = m.vehicles();
    let every = options.control_every.max(1);
    let mut plant = PlantRole::new(m);
    let leader = LeaderRole::new(m);
    let mut topology = TopologyRole::new(m);
    let period = m.dt() * every as f64;
    let mut agents: Vec<AgentRole> = (1..=n)
        .map(|j| AgentRole::new(m, j).with_control_period(period))
        .collect();
    let mode = if every == 1 {
        "lockstep"
    } else {
        "emulated-slow-control"
    };
    let mut writer = RunWriter::create_formatted(
        m,
        dir,
        "in-process",
        mode,
        options.trajectory,
        options.writer,
    )?;

    let mut broadcasts = vec![[0.0; cohort_agents::BROADCAST_LEN]; n];
    // The tick each broadcast was computed at (held for a vehicle that went silent).
    let mut sent = vec![0u64; n];
    let mut silent = 0u64;
    let mut commands = vec![[0.0; 2]; n];
    let mut extras = vec![[0.0; EXTRA_LEN]; n];
    let mut sensed = Vec::new();
    let mut filtered = vec![crate::FILTER_IDLE; n];
    let mut run = || -> Result<Outcome, WriteError> {
        for k in 0..=m.ticks() {
            // 1-2. topology, leader, and the plant's tick-k states
            let (active, events) = topology.at(k);
            for e in &events {
                writer.event(e.tick, e.kind, &e.detail)?;
            }
            // Vehicles whose process died: no broadcast, no command from here on.
            let now_silent = script.silent_at(k);
            for j in (1..=n).filter(|j| (now_silent & !silent) >> (j - 1) & 1 == 1) {
                let e = silent_event(k, j);
                writer.event(e.tick, e.kind, &e.detail)?;
            }
            silent = now_silent;
            let speaks = |j: usize| silent >> j & 1 == 0;
            let sample = leader.sample(k);
            let states = plant.states();
            // 3. every agent broadcasts from its own tick-k state, then computes its command
            // (a slow controller only every `every`-th tick; the plant holds the last one)
            if k % every == 0 {
                for (j, agent) in agents.iter().enumerate().filter(|(j, _)| speaks(*j)) {
                    broadcasts[j] = agent.broadcast(&states[j]);
                    sent[j] = k;
                }
                let lead = Stamped::new(k, &sample);
                for (j, agent) in agents.iter_mut().enumerate() {
                    if !speaks(j) {
                        continue;
                    }
                    crate::sense_for(m, states, j + 1, &mut sensed);
                    let (u, e) = agent.command(
                        k,
                        &states[j],
                        Some(lead),
                        &active,
                        &|i| Some(Stamped::new(sent[i - 1], broadcasts[i - 1])),
                        &sensed,
                    );
                    commands[j] = u;
                    extras[j] = e;
                    filtered[j] = agent.filtered();
                }
            }
            // 5. the recorder, with the inputs the plant applies (hold or brake for a
            // disabled vehicle, or one whose commands stopped)
            let mut applies = active;
            applies.alive &= !silent;
            let applied = plant.inputs(&commands, applies.alive);
            writer.safety(k, &filtered)?;
            let max_pos = writer.record_with(k, &sample, states, &applied, &extras, &applies)?;
            if let Err(e) = script.apply(k, &mut topology) {
                // Not reached: `check` made every change once before the run.
                return Ok(Outcome::Failed(format!(
                    "a scripted change was refused: {e}"
                )));
            }
            control(k, &mut topology);
            progress(k);
            if let Some(why) = (options.stop)() {
                return Ok(Outcome::Interrupted(why));
            }
            if let Some(why) = m.divergence(k, max_pos) {
                writer.event(k, "diverged", &why)?;
                return Ok(Outcome::Diverged(why));
            }
            // 4. the plant integrates to k+1 (the last tick is recorded, not advanced)
            if k < m.ticks()
                && let Err(d) = plant.advance_with(&commands, applies.alive)
            {
                writer.event(k, "diverged", &d.to_string())?;
                return Ok(Outcome::Diverged(d.to_string()));
            }
        }
        Ok(Outcome::Completed)
    };
    let outcome = run();
    writer.set_saturations(plant.saturations());
    // As the recorder counts them from the agents' commands: dropped by the loss model,
    // or left out as older than the link timeout (never in a run without deaths).
    writer.add_link_drops(agents.iter().map(|a| a.dropped() + a.stale()).sum());
    match outcome {
        Ok(outcome) => Ok(writer.finish(outcome)?),
        // The run folder could not be written: say so in the summary if the disk takes
        // it, and hand the first error out.
        Err(e) => {
            let _ = writer.finish(Outcome::Failed(format!("{e}: {}", e.source)));
            Err(e.into())
        }
    }
}
