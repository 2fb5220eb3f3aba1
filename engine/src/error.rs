//! Errors of the engine: a scenario that cannot be loaded, an I/O failure while writing
//! the run folder, and divergence of the simulated states.

use std::fmt;

/// A vehicle state that left the finite world: the run stops before writing it.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    pub tick: u64,
    pub vehicle: usize,
    pub state: [f64; 5],
    pub reason: &'static str,
}

impl fmt::Display for Divergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "vehicle {} diverged at tick {}: {} (state {:?})",
            self.vehicle, self.tick, self.reason, self.state
        )
    }
}

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Scenario(#[from] cohort_scenario::ScenarioError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Write(#[from] crate::WriteError),
    #[error("{0}")]
    Diverged(Divergence),
    /// A runtime change to replay that this model refuses (`cohort replay`).
    #[error("a logged runtime change does not fit the scenario: {0}")]
    Script(String),
}
