//! Scenario files of cohort: the TOML schema, loading with precise errors, resolution to
//! the read-only model the engine runs, validation that explains, and the built-in
//! scenarios of `docs/scenarios.md`.
//!
//! Pure: no IPC, no I/O beyond reading the scenario file.
//!
//! ```text
//! load("sim2-novel")            -> Loaded { scenario: Scenario, origin, source }
//! loaded.scenario.resolve()     -> Resolved   (errors: file:line:col: key: message)
//! validate(&resolved)           -> Analysis   (graph reports, gain bounds, warnings)
//! scenario.to_toml()            -> the run folder's scenario.toml (defaults filled in)
//! ```
//!
//! The schema is documented in `scenarios/README.md`, and by example in every built-in
//! file under `scenarios/`.

mod analysis;
mod builtin;
mod error;
mod fleet;
mod limits;
mod locate;
mod resolve;
mod schema;

use std::sync::Arc;

pub use analysis::{
    Analysis, GainReport, LARGE_RECORDING_BYTES, LONG_RUN_TICKS, NamedGraphReport, ScheduleReport,
    Severity, Warning, validate,
};
pub use builtin::{Builtin, builtin, builtins};
pub use error::{ErrorKind, SHOWN_CHARS, ScenarioError, shorten};
pub use fleet::{
    BLOCK, novel_fleet_check, novel_fleet_edges, novel_fleet_initial, novel_fleet_radius,
    novel_fleet_toml,
};
pub use limits::{MAX_KEY_SEGMENTS, MAX_NESTING_DEPTH, MAX_SCENARIO_BYTES, check_limits};
pub use resolve::{DEFAULT_PROJECTION, Realtime, Resolved, Safety, polygon};
pub use schema::{
    Agents, Check, EtaKind, Expect, FaultEvent, Faults, Formation, GraphSection, IntervalSection,
    Law, LawKind, Leader, LeaderKind, LinkLossSection, LossSection, ModelKind, NamedGraphs,
    Nominal, OnDisableKind, OnVehicleLossKind, OutputFormat, OutputPrecision, OutputSection,
    PlantSection, Polygon, RandomSection, RealtimeSection, SafetySection, Scenario, ScheduleKind,
    ScheduleSection, Timing, Torque, TorqueKind, Trigger, keys_for,
};
/// Re-exported so that callers can build or inspect spanned fields.
pub use serde_spanned::Spanned;

/// A parsed scenario and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    /// The file as written (defaults not yet applied: see [`Scenario::normalized`]).
    pub scenario: Scenario,
    /// The file path as given, or `builtin:<name>`.
    pub origin: String,
    /// The TOML text.
    pub source: String,
}

impl Loaded {
    /// Shorthand for `self.scenario.resolve()`.
    pub fn resolve(&self) -> Result<Resolved, ScenarioError> {
        self.scenario.resolve()
    }
}

/// Loads a scenario: `spec` is the name of a built-in scenario (see [`builtins`]) or a
/// path to a TOML file. A built-in name wins; write `./name` for a file of that name.
///
/// Only limits (see [`parse`]), syntax and schema errors (unknown key, wrong type,
/// unknown kind, missing key) are reported here; semantic errors come from
/// [`Scenario::resolve`].
pub fn load(spec: &str) -> Result<Loaded, ScenarioError> {
    if let Some(b) = builtin(spec) {
        return parse(b.toml, &format!("builtin:{}", b.name));
    }
    let path = std::path::Path::new(spec);
    if !path.exists() {
        let names: Vec<&str> = builtins().iter().map(|b| b.name).collect();
        let mut message = format!(
            "no such file, and not a built-in scenario (built-ins: {})",
            names.join(", ")
        );
        if let Some(s) = error::suggest(spec, &names) {
            message.push_str(&format!("; did you mean `{s}`?"));
        }
        return Err(ScenarioError::not_found(spec, message));
    }
    let source = limits::read_file(path, spec)?;
    parse(&source, spec)
}

/// Parses scenario text; `origin` names it in error messages (a path, `builtin:x`, or
/// anything else that helps the user find it). Text larger than [`MAX_SCENARIO_BYTES`],
/// nested deeper than [`MAX_NESTING_DEPTH`] or with a key or table header of more than
/// [`MAX_KEY_SEGMENTS`] segments is refused before the TOML parser sees it
/// ([`check_limits`]).
pub fn parse(source: &str, origin: &str) -> Result<Loaded, ScenarioError> {
    check_limits(source, origin)?;
    // Two passes: a generic parse tells syntax errors from schema errors and gives the
    // error messages the `kind` of each section; the typed pass is the real one.
    let document: toml::Table = toml::from_str(source)
        .map_err(|e| ScenarioError::from_toml(&e, ErrorKind::Syntax, origin, source, None))?;
    let mut scenario: Scenario = toml::from_str(source).map_err(|e| {
        ScenarioError::from_toml(&e, ErrorKind::Schema, origin, source, Some(&document))
    })?;
    scenario.source = schema::SourceRef(Some(Arc::new((origin.to_owned(), source.to_owned()))));
    Ok(Loaded {
        scenario,
        origin: origin.to_owned(),
        source: source.to_owned(),
    })
}
