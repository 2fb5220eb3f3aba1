//! The reverse direction, for the run folder: [`Scenario::normalized`] and
//! [`Scenario::to_toml`] write every default out, so that the written `scenario.toml`
//! repeats the run exactly; and the setters of the command line's overrides.

use super::check::Result;
use super::faults;
use super::law::DEFAULT_PROJECTION;
use crate::error::ScenarioError;
use crate::schema::{
    EtaKind, Formation, LawKind, LeaderKind, Nominal, OutputFormat, OutputPrecision, Scenario,
    ScheduleKind, ScheduleSection, TorqueKind, Trigger, unplaced,
};

impl Scenario {
    /// A copy with every default written out: leader parameters, padded start states,
    /// formation offsets, torque options, a fixed schedule for a single named graph.
    /// Loading the normalised scenario resolves to the same [`Resolved`].
    pub fn normalized(&self) -> Scenario {
        let mut s = self.clone();
        let zero = || Some(unplaced([0.0, 0.0]));
        let l = &mut s.leader;
        match l.kind.get_ref() {
            LeaderKind::Circle | LeaderKind::FigureEight => {
                l.center = l.center.take().or_else(zero);
            }
            LeaderKind::Line => {
                l.start = l.start.take().or_else(zero);
                l.heading = l.heading.take().or(Some(unplaced(0.0)));
            }
            LeaderKind::Sinusoid => l.start = l.start.take().or_else(zero),
            LeaderKind::Harmonic => {
                l.a_sin = l.a_sin.take().or(Some(unplaced(0.0)));
                l.a_cos = l.a_cos.take().or(Some(unplaced(0.0)));
            }
        }
        let model = *s.agents.model.get_ref();
        let dim = model.state_names().len();
        for state in s.agents.initial.get_mut() {
            let v = state.get_mut();
            if v.len() < dim {
                v.resize(dim, 0.0);
            }
        }
        if model.is_vehicle() && s.agents.formation.is_none() {
            let n = s.agents.initial.get_ref().len();
            s.agents.formation = Some(Formation::Offsets(unplaced(vec![unplaced([0.0, 0.0]); n])));
        }
        let law = *s.law.kind.get_ref();
        let truth = self.plant_truth();
        if let Some(t) = &mut s.law.torque {
            let analytic = law == LawKind::Cascade;
            if t.eta_derivative.is_none() {
                t.eta_derivative = Some(unplaced(if analytic {
                    EtaKind::Analytic
                } else {
                    EtaKind::Filter
                }));
            }
            match t.kind.get_ref() {
                TorqueKind::Exact => {
                    if let (None, Some(p)) = (&t.nominal, truth) {
                        t.nominal = Some(Nominal {
                            m: unplaced(p.m),
                            inertia: unplaced(p.inertia),
                        });
                    }
                }
                TorqueKind::Robust => {
                    t.boundary_layer = t.boundary_layer.take().or(Some(unplaced(0.0)));
                }
                TorqueKind::Adaptive => {
                    t.projection = t.projection.take().or(Some(unplaced(DEFAULT_PROJECTION)));
                }
            }
        }
        if let Some(f) = &s.faults {
            s.faults = Some(faults::normalized(f));
        }
        if let (Some(named), None) = (&s.graphs, &s.schedule)
            && let [(name, _)] = named.0.as_slice()
        {
            s.schedule = Some(ScheduleSection {
                kind: unplaced(ScheduleKind::Fixed),
                graph: Some(unplaced(name.clone())),
                negative: None,
                otherwise: None,
                period: None,
                sequence: None,
                intervals: None,
            });
        }
        s
    }

    /// The `scenario.toml` of a run folder: the normalised scenario (every default
    /// filled in) as TOML, under a comment header. Loading it gives the same
    /// [`Resolved`].
    ///
    /// Resolves first and returns its error if the scenario is invalid: the written
    /// text would otherwise re-report the problem at its own line numbers, not at the
    /// original file's.
    pub fn to_toml(&self) -> Result<String> {
        self.resolve()?;
        let body = toml::to_string(&self.normalized())
            .map_err(|e| ScenarioError::write(format!("cannot write the scenario as TOML: {e}")))?;
        let mut out = String::from(
            "# Resolved scenario: every default written out, so that running this file\n\
             # repeats the run exactly.\n",
        );
        if let Some(s) = &self.source.0 {
            out.push_str(&format!("# Source: {}\n", s.0));
        }
        out.push('\n');
        for line in body.lines() {
            out.push_str(&wrap_long_array(line));
            out.push('\n');
        }
        Ok(out)
    }

    /// Overrides the simulated time (the CLI's `--duration`).
    pub fn set_duration(&mut self, seconds: f64) {
        self.timing.duration = unplaced(seconds);
    }

    /// Overrides the seed (the CLI's `--seed`).
    pub fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
    }

    /// Overrides the trajectory's format (the CLI's `--format`).
    pub fn set_output_format(&mut self, format: OutputFormat) {
        self.output.get_or_insert_with(Default::default).format = Some(unplaced(format));
    }

    /// Overrides how a Parquet trajectory stores its data columns (the CLI's `--precision`).
    pub fn set_output_precision(&mut self, precision: OutputPrecision) {
        self.output.get_or_insert_with(Default::default).precision = Some(unplaced(precision));
    }

    /// Overrides how often ticks are recorded (the CLI's `--record-every`).
    pub fn set_record_every(&mut self, every: u64) {
        self.timing.record_every = unplaced(every);
    }

    /// Overrides what starts an agent's control step in realtime (the CLI's `--trigger`).
    pub fn set_trigger(&mut self, trigger: Trigger) {
        self.realtime.get_or_insert_with(Default::default).trigger = Some(unplaced(trigger));
    }

    /// Sets the bound a realtime run is judged against (`[realtime] tolerance` and
    /// `heading_tolerance`): the launcher writes the band it computed for a run into the
    /// run folder's scenario, so that every process, and a later reader, uses the same.
    pub fn set_realtime_tolerance(&mut self, position: f64, heading: Option<f64>) {
        let section = self.realtime.get_or_insert_with(Default::default);
        section.tolerance = Some(unplaced(position));
        section.heading_tolerance = heading.map(unplaced);
    }
}

/// `key = [a, b, ...]` longer than a line: one element per line, as a person would
/// write `initial` or `edges` (toml's pretty printer breaks every nested number too).
fn wrap_long_array(line: &str) -> String {
    const WIDTH: usize = 88;
    let Some((key, value)) = line.split_once(" = [") else {
        return line.to_owned();
    };
    if line.len() <= WIDTH || !value.ends_with(']') || key.contains('"') {
        return line.to_owned();
    }
    let inner = &value[..value.len() - 1];
    let mut elements = Vec::new();
    let (mut depth, mut in_string, mut start) = (0i32, false, 0);
    let bytes = inner.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'\\' if in_string => i += 1,
            b'"' => in_string = !in_string,
            b'[' | b'{' if !in_string => depth += 1,
            b']' | b'}' if !in_string => depth -= 1,
            b',' if !in_string && depth == 0 => {
                elements.push(inner[start..i].trim());
                start = i + 1;
            }
            _ => {}
        }
        i += 1;
    }
    elements.push(inner[start..].trim());
    if depth != 0 || in_string || elements.len() < 2 {
        return line.to_owned();
    }
    let mut out = format!("{key} = [\n");
    for e in elements.iter().filter(|e| !e.is_empty()) {
        out.push_str(&format!("    {e},\n"));
    }
    out.push(']');
    out
}
