//! The realtime mode's control timing, emulated in one process without a clock: the plant
//! steps every `dt`, each agent computes a command only every `every`-th plant tick (with
//! the control period `every * dt` as its Euler step) and the plant holds it in between.
//! No jitter, no sample age beyond the hold: it isolates what the slower control rate
//! alone does to the error (the sign-chattering band of the sliding-mode estimators grows
//! with the control period), which sets the realtime test's tolerance.

use std::path::Path;

use cohort_engine::{AgentRole, EXTRA_LEN, LeaderRole, Model, Outcome, PlantRole, RunWriter};
use cohort_engine::{Summary, TopologyRole};

/// Runs `m` with the agents at `1 / (every * dt)` and writes the run folder `dir`.
pub fn run_slow_control(m: &Model, dir: &Path, every: u64) -> anyhow::Result<Summary> {
    let every = every.max(1);
    let n = m.vehicles();
    let mut plant = PlantRole::new(m);
    let leader = LeaderRole::new(m);
    let mut topology = TopologyRole::new(m);
    let period = m.dt() * every as f64;
    let mut agents: Vec<AgentRole> = (1..=n)
        .map(|j| AgentRole::new(m, j).with_control_period(period))
        .collect();
    let mut writer = RunWriter::create(m, dir, "in-process", "emulated-slow-control")?;
    let mut broadcasts = vec![[0.0; cohort_agents::BROADCAST_LEN]; n];
    let mut commands = vec![[0.0; 2]; n];
    let mut extras = vec![[0.0; EXTRA_LEN]; n];
    let mut outcome = Outcome::Completed;
    for k in 0..=m.ticks() {
        let (active, events) = topology.at(k);
        for e in &events {
            writer.event(e.tick, e.kind, &e.detail)?;
        }
        let sample = leader.sample(k);
        let states = plant.states().to_vec();
        if k % every == 0 {
            for (b, (agent, x)) in broadcasts.iter_mut().zip(agents.iter().zip(&states)) {
                *b = agent.broadcast(x);
            }
            for (j, agent) in agents.iter_mut().enumerate() {
                let (u, e) = agent.command(&states[j], &sample, &active, &|i| broadcasts[i - 1]);
                commands[j] = u;
                extras[j] = e;
            }
        }
        let applied = plant.inputs(&commands, active.alive);
        writer.record_with(k, &sample, &states, &applied, &extras, &active)?;
        if k < m.ticks()
            && let Err(d) = plant.advance_with(&commands, active.alive)
        {
            outcome = Outcome::Diverged(d.to_string());
            break;
        }
    }
    writer.set_saturations(plant.saturations());
    Ok(writer.finish(outcome)?)
}

/// The tolerance the realtime tests hold a run of `m` to: three times the band of the same
/// control timing emulated without jitter (about what a 67 Hz controller gives without
/// delay), at least 0.15 m and 0.03 rad. Returns (position, heading); `dir` takes the
/// emulated run's folder.
pub fn realtime_tolerance(m: &Model, dir: &Path) -> anyhow::Result<(f64, f64)> {
    let every = (m.r.realtime.plant_rate / m.r.realtime.agent_rate)
        .round()
        .max(1.0) as u64;
    let emulated = run_slow_control(m, dir, every)?;
    Ok((
        (3.0 * emulated.max_position_error_after_settle).max(0.15),
        (3.0 * emulated.max_heading_error_after_settle).max(0.03),
    ))
}
