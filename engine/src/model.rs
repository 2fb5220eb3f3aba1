//! The read-only model of a run: the resolved scenario plus the few derived tables every
//! role needs (graph names, the leader's per-vehicle weights). Built once, shared by all
//! roles; nothing in it changes while the run goes on (MuJoCo's model/data split: the
//! mutable state lives in the roles).

use cohort_scenario::{Loaded, Resolved};

use crate::EngineError;

/// Command-line overrides of a scenario, applied before the run starts and written into
/// the run folder's resolved `scenario.toml`, so that the folder alone reproduces the run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    pub duration: Option<f64>,
    pub seed: Option<u64>,
    pub record_every: Option<u64>,
    /// `[realtime] tolerance` and `heading_tolerance`: the band a realtime run is judged
    /// against, when the launcher computed it.
    pub realtime_tolerance: Option<(f64, Option<f64>)>,
    /// `[output] format` (the CLI's `--format`).
    pub format: Option<cohort_scenario::OutputFormat>,
    /// `[output] precision` (the CLI's `--precision`).
    pub precision: Option<cohort_scenario::OutputPrecision>,
    /// `[realtime] trigger` (the CLI's `--trigger`).
    pub trigger: Option<cohort_scenario::Trigger>,
}

impl Overrides {
    pub fn is_empty(&self) -> bool {
        self == &Self::default()
    }
}

/// The read-only model: what the scenario says, resolved into the pure crates' types.
#[derive(Debug, Clone)]
pub struct Model {
    pub r: Resolved,
    /// Where the scenario came from (`builtin:<name>` or a path).
    pub origin: String,
    /// The resolved scenario as TOML (defaults filled in, overrides applied).
    pub resolved_toml: String,
}

impl Model {
    /// Loads a scenario by path or built-in name.
    pub fn load(spec: &str) -> Result<Model, EngineError> {
        Self::load_with(spec, &Overrides::default())
    }

    /// Loads a file that already is a resolved scenario (a run folder's `scenario.toml`,
    /// as [`Model::from_loaded`] wrote it): parsed and resolved once, its text kept as
    /// written, and `origin` (where the run's scenario first came from) as the run's.
    pub fn load_resolved(path: &str, origin: &str) -> Result<Model, EngineError> {
        let loaded = cohort_scenario::load(path)?;
        Ok(Model {
            r: loaded.resolve()?,
            origin: origin.to_string(),
            resolved_toml: loaded.source,
        })
    }

    /// Loads a scenario and applies command-line overrides.
    pub fn load_with(spec: &str, overrides: &Overrides) -> Result<Model, EngineError> {
        let loaded = cohort_scenario::load(spec)?;
        Self::from_loaded(&loaded, overrides)
    }

    pub fn from_loaded(loaded: &Loaded, overrides: &Overrides) -> Result<Model, EngineError> {
        let mut scenario = loaded.scenario.clone();
        if let Some(d) = overrides.duration {
            scenario.set_duration(d);
        }
        if let Some(seed) = overrides.seed {
            scenario.set_seed(seed);
        }
        if let Some(n) = overrides.record_every {
            scenario.set_record_every(n);
        }
        if let Some(format) = overrides.format {
            scenario.set_output_format(format);
        }
        if let Some(precision) = overrides.precision {
            scenario.set_output_precision(precision);
        }
        if let Some(trigger) = overrides.trigger {
            scenario.set_trigger(trigger);
        }
        if let Some((position, heading)) = overrides.realtime_tolerance {
            scenario.set_realtime_tolerance(position, heading);
        }
        let text = scenario.to_toml()?;
        // Re-parse the written text: the run folder's scenario.toml is then, by
        // construction, a file that reproduces this very run, and an override is
        // checked exactly like a value written in the file.
        let r = cohort_scenario::parse(&text, &loaded.origin)?.resolve()?;
        Ok(Model {
            r,
            origin: loaded.origin.clone(),
            resolved_toml: text,
        })
    }

    /// This model with `overrides` applied, as if they had been given when it was loaded
    /// (its resolved TOML is parsed again, so the result has a scenario.toml that
    /// reproduces it).
    pub fn with_overrides(&self, overrides: &Overrides) -> Result<Model, EngineError> {
        let loaded = cohort_scenario::parse(&self.resolved_toml, &self.origin)?;
        Self::from_loaded(&loaded, overrides)
    }

    pub fn vehicles(&self) -> usize {
        self.r.vehicles
    }

    /// Number of integration steps; ticks `0..=ticks()` are recorded, the last one is
    /// not advanced.
    pub fn ticks(&self) -> u64 {
        self.r.ticks
    }

    pub fn dt(&self) -> f64 {
        self.r.dt
    }

    /// `t_k`, computed the same way everywhere (docs/control-laws.md §10).
    pub fn time(&self, tick: u64) -> f64 {
        tick as f64 * self.r.dt
    }

    /// Whether a tick's largest position error passes the scenario's
    /// `check.divergence_bound`; the message says so for the user.
    pub fn divergence(&self, tick: u64, max_position_error: f64) -> Option<String> {
        let bound = self.r.divergence_bound?;
        (max_position_error > bound || max_position_error.is_nan()).then(|| {
            format!(
                "position error {max_position_error:.3} m passed check.divergence_bound = {bound} m at t = {} s",
                self.time(tick)
            )
        })
    }

    pub fn graph_name(&self, id: usize) -> &str {
        self.r
            .graphs
            .get(id)
            .map(|(n, _)| n.as_str())
            .unwrap_or("?")
    }
}
