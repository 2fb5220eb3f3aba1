//! `cohort bench safety`: what the collision-avoidance filter costs per agent per tick.
//!
//! Runs a `[safety]` scenario through the engine's roles in this process (the plant,
//! leader, topology and agent step functions, as the in-process engine calls them), with
//! the agents' own filter off so that each tick's nominal commands can be filtered here,
//! one timed call per agent: the sensing (`sense_for`, the plant's side) and the filter
//! (`agents::safety::filter`, the agent's side) separately, next to the control law itself
//! (`AgentStep::command` without the filter). The filtered commands drive the plant, so
//! the run is the scenario's own. Per-call times include one `Instant::now` pair (about
//! 20-40 ns on Linux).

use std::time::Instant;

use anyhow::Context;
use cohort_engine::{
    AgentStep, LeaderStep, Model, Overrides, PlantStep, Stamped, TopologyStep, sense_for,
};

#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "The safety filter's cost per agent per tick: sensing, the filter when it lets the \
             command pass and when it changes it, next to the control law. Default: \
             sim2-novel-safe (5 unicycles), its first 10 s (the filter is active in the first 7.5)."
)]
pub struct SafetyBenchArgs {
    /// A scenario with `[safety]` on (path or built-in name).
    #[arg(long, default_value = "sim2-novel-safe")]
    pub scenario: String,
    /// Simulated seconds to run [default: 10].
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Write the figures to this JSON file [default: none].
    #[arg(long, value_name = "FILE")]
    pub json: Option<std::path::PathBuf>,
}

/// Per-call times of one kind of call, ns.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Timing {
    pub calls: u64,
    pub mean_ns: f64,
    pub p50_ns: f64,
    pub p99_ns: f64,
    pub max_ns: f64,
}

impl Timing {
    fn of(mut ns: Vec<f64>) -> Timing {
        ns.sort_by(f64::total_cmp);
        let at = |q: f64| {
            ns.get(((ns.len() as f64 - 1.0) * q).round() as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        Timing {
            calls: ns.len() as u64,
            mean_ns: ns.iter().sum::<f64>() / ns.len().max(1) as f64,
            p50_ns: at(0.5),
            p99_ns: at(0.99),
            max_ns: ns.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// What `cohort bench safety` measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SafetyReport {
    pub scenario: String,
    pub vehicles: usize,
    pub ticks: u64,
    /// The law's command per agent per tick, without the filter.
    pub law: Timing,
    /// What one agent's sensor sees (the plant computes it).
    pub sense: Timing,
    /// The filter, when the nominal command passed its check unchanged.
    pub filter_idle: Timing,
    /// The filter, when it projected (changed the command or stopped the vehicle).
    pub filter_active: Timing,
}

impl SafetyReport {
    pub fn table(&self) -> String {
        let mut out = format!(
            "scenario: {} ({} vehicles, {} ticks, in-process, per agent per tick)\n",
            self.scenario, self.vehicles, self.ticks
        );
        out.push_str(
            "call                    calls   mean [ns]   p50 [ns]   p99 [ns]   max [ns]\n",
        );
        for (name, t) in [
            ("control law", &self.law),
            ("sensing", &self.sense),
            ("filter, passes", &self.filter_idle),
            ("filter, projects", &self.filter_active),
        ] {
            out.push_str(&format!(
                "{name:<20} {:>8} {:>11.0} {:>10.0} {:>10.0} {:>10.0}\n",
                t.calls, t.mean_ns, t.p50_ns, t.p99_ns, t.max_ns
            ));
        }
        out
    }
}

fn ns_since(t0: Instant) -> f64 {
    t0.elapsed().as_nanos() as f64
}

/// Runs the measurement (see the module doc) and prints nothing.
pub fn safety(args: &SafetyBenchArgs) -> anyhow::Result<SafetyReport> {
    let overrides = Overrides {
        duration: Some(args.duration),
        ..Overrides::default()
    };
    let m = Model::load_with(&args.scenario, &overrides)
        .with_context(|| format!("loading {}", args.scenario))?;
    let spec =
        m.r.safety
            .filter
            .with_context(|| format!("{} has no [safety] filter on", args.scenario))?;
    // The agents compute the nominal command; the filter is called here.
    let mut nominal = m.clone();
    nominal.r.safety.filter = None;
    let n = m.vehicles();
    let mut plant = PlantStep::new(&m);
    let leader = LeaderStep::new(&m);
    let mut topology = TopologyStep::new(&m);
    let mut agents: Vec<AgentStep> = (1..=n).map(|j| AgentStep::new(&nominal, j)).collect();
    let (mut law, mut sense, mut idle, mut active) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut broadcasts = vec![[0.0; cohort_agents::BROADCAST_LEN]; n];
    let mut commands = vec![[0.0; 2]; n];
    let mut sensed = Vec::new();
    let dt = m.dt();
    for k in 0..m.ticks() {
        let (topo, _) = topology.at(k);
        let sample = leader.sample(k);
        let states = plant.states().to_vec();
        for (b, (a, x)) in broadcasts.iter_mut().zip(agents.iter().zip(&states)) {
            *b = a.broadcast(x);
        }
        let lead = Stamped::new(k, &sample);
        for (j, a) in agents.iter_mut().enumerate() {
            let t0 = Instant::now();
            let (u, _) = a.command(
                k,
                &states[j],
                Some(lead),
                &topo,
                &|i| Some(Stamped::new(k, broadcasts[i - 1])),
                &[],
            );
            law.push(ns_since(t0));
            let t0 = Instant::now();
            sense_for(&m, &states, j + 1, &mut sensed);
            sense.push(ns_since(t0));
            let t0 = Instant::now();
            let f = cohort_agents::safety::filter(
                &spec,
                &states[j],
                u,
                &sensed,
                dt,
                m.r.speed_limit.as_ref(),
            );
            let took = ns_since(t0);
            if f.active { &mut active } else { &mut idle }.push(took);
            commands[j] = f.input;
        }
        plant
            .advance_with(&commands, topo.alive)
            .map_err(|d| anyhow::anyhow!("{d}"))?;
    }
    let report = SafetyReport {
        scenario: m.r.name.clone(),
        vehicles: n,
        ticks: m.ticks(),
        law: Timing::of(law),
        sense: Timing::of(sense),
        filter_idle: Timing::of(idle),
        filter_active: Timing::of(active),
    };
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(report)
}
