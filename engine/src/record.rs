//! Writing the run folder: `scenario.toml`, `trajectory.csv`, `events.csv` and
//! `summary.json` (docs/design.md, section "Outputs"). Both engines write rows through
//! [`RunWriter`], so the multi-process recorder produces the same bytes as the
//! in-process engine. The layout itself (file names, columns, headers, [`Summary`]) is
//! `cohort-runfolder`'s, shared with the readers; this module fills it in.
//!
//! Floats are written as `{}` writes them (Rust's shortest round-trip form, through the
//! faster [`crate::numfmt`]): the CSV holds the run's numbers exactly, and equal runs
//! give equal files. Each row is first a list of numbers ([`RowLayout`]); the
//! [`Sink`] of the trajectory's format writes them.
//!
//! Faults: a scenario whose fault plan can disable vehicles gets a `lost` column (0/1)
//! after `heading_error`; lost vehicles are left out of the error statistics, the
//! convergence time and the bound check (the survivors must meet the bound) and are
//! listed in `lost_vehicles`. [`RunWriter::record_with`] also measures how much of the
//! run the graph in force had a spanning tree rooted at the leader.

use std::path::{Path, PathBuf};
use std::time::Instant;

use cohort_agents::{Agent, LawSpec};
use cohort_leader::LeaderSample;
use cohort_plant::{Input, Model as PlantModel, State};
use cohort_runfolder::{
    Closest, Columns, EVENTS, EVENTS_HEADER, Excursion, FAULT_KINDS, FaultEntry, FinalErrors,
    MAX_EXCURSIONS, ModelKind, SCENARIO, SUMMARY, SafetyActivity, Summary, TRAJECTORY,
    TRAJECTORY_PARQUET, VehicleFinal,
};

use crate::csvfile::{CsvFile, WriteError};
use crate::trajectory::{CsvSink, ParquetSink, PipelinedSink, Sink, WriterTuning};
use crate::{ActiveTopology, EXTRA_LEN, Model};
use cohort_runfolder::parquet::Precision;
use cohort_scenario::{OutputFormat, OutputPrecision};

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    Completed,
    /// States went non-finite or ran away; the message says which vehicle and when.
    Diverged(String),
    /// Stopped early by the user or by a failed process; the message says why.
    Aborted(String),
    /// The run folder could not be written (a full disk); the message names the file.
    Failed(String),
    /// Stopped by the user (Ctrl-C, SIGTERM); the message says how and when.
    Interrupted(String),
}

/// Writes one run folder. Call [`RunWriter::record`] for every tick, in order.
pub struct RunWriter {
    dir: PathBuf,
    /// Which columns the rows hold and how they are filled.
    layout: RowLayout,
    record_every: u64,
    last_tick: u64,
    dt: f64,
    /// `None`: no trajectory (a campaign keeps only the summary and the events).
    trajectory: Option<Box<dyn Sink>>,
    /// The data columns of the row under way.
    fields: Vec<f64>,
    events: CsvFile,
    durable: bool,
    started: Instant,
    summary: Summary,
    settle_time: f64,
    /// Time of the last tick whose max position error was above the tolerance.
    last_violation: Option<f64>,
    /// The excursion after the settle time under way: first tick's time, last tick's
    /// time, peak.
    excursion: Option<Excursion>,
    /// Ticks at or after `settle_time` (0: the bound could not be checked).
    settled_ticks: u64,
    first_t: Option<f64>,
    /// Bit `j-1`: vehicle `j` was not alive at some recorded tick.
    lost: u64,
    /// Connectivity of the recorded topologies: the last masks seen and their verdict,
    /// ticks with a spanning tree, ticks recorded, the current and longest stretch
    /// without one (ticks).
    topo_cache: Option<(ActiveTopology, bool)>,
    connected_ticks: u64,
    topo_ticks: u64,
    disconnected_run: u64,
    longest_disconnected: u64,
    /// The plant's input limit is a speed limit (see [`RunWriter::set_saturations`]).
    speed_limited: bool,
    /// Per vehicle: the tick its safety filter's current active stretch began.
    safety_since: Vec<Option<u64>>,
}

impl RunWriter {
    /// Creates `dir` and writes `scenario.toml` and the CSV headers.
    pub fn create(m: &Model, dir: &Path, engine: &str, mode: &str) -> Result<Self, WriteError> {
        Self::create_with(m, dir, engine, mode, true)
    }

    /// [`RunWriter::create`], with or without `trajectory.csv`. Without it the run
    /// computes the same summary (every statistic is taken from every tick, not from the
    /// written rows) at a fraction of the cost: what a campaign of many runs wants.
    pub fn create_with(
        m: &Model,
        dir: &Path,
        engine: &str,
        mode: &str,
        trajectory: bool,
    ) -> Result<Self, WriteError> {
        // The lockstep recorder makes every tick durable before it acknowledges it: a
        // writer thread would only add two thread wake-ups per tick to the lockstep.
        let tuning = WriterTuning {
            pipelined: mode != "lockstep",
            ..WriterTuning::default()
        };
        Self::create_formatted(m, dir, engine, mode, trajectory, tuning)
    }

    /// [`RunWriter::create_with`] with the CSV formatter to use and whether the trajectory
    /// is written on a thread of its own (`cohort bench record` compares them).
    pub fn create_formatted(
        m: &Model,
        dir: &Path,
        engine: &str,
        mode: &str,
        trajectory: bool,
        tuning: WriterTuning,
    ) -> Result<Self, WriteError> {
        std::fs::create_dir_all(dir).map_err(|e| WriteError::new(dir, e))?;
        // Atomically: the process roles may be loading the scenario.toml the launcher
        // wrote while the recorder writes it again.
        let scenario = dir.join(SCENARIO);
        // Only if it differs: the launcher wrote it before starting any process, and a
        // process may be reading it now (a rename would be safe too, but is not needed).
        if std::fs::read(&scenario).ok().as_deref() != Some(m.resolved_toml.as_bytes()) {
            cohort_runfolder::write_atomic(&scenario, m.resolved_toml.as_bytes())
                .map_err(|e| WriteError::new(&scenario, e))?;
        }
        let model = match m.r.model {
            PlantModel::SingleIntegrator => ModelKind::SingleIntegrator,
            PlantModel::DoubleIntegrator => ModelKind::DoubleIntegrator,
            PlantModel::Unicycle => ModelKind::Unicycle,
            PlantModel::DynamicUnicycle(_) => ModelKind::DynamicUnicycle,
            PlantModel::CarLike(_) => ModelKind::CarLike,
        };
        let extra_names = Agent::extra_columns(&m.r.law);
        let extras = extra_names.len().min(EXTRA_LEN);
        let lost_column = m.r.faults.can_lose_vehicles();
        let columns = Columns::new(
            model,
            lost_column,
            extra_names[..extras]
                .iter()
                .map(|s| s.to_string())
                .collect(),
        );
        let trajectory: Option<Box<dyn Sink>> = match (trajectory, m.r.output_format) {
            (false, _) => None,
            (true, OutputFormat::Csv) => Some(Box::new(CsvSink::create(
                dir.join(TRAJECTORY),
                &columns.header_line(),
                tuning.formatter,
            )?)),
            (true, OutputFormat::Parquet) => Some(Box::new(ParquetSink::create(
                dir.join(TRAJECTORY_PARQUET),
                &columns,
                match m.r.output_precision {
                    OutputPrecision::Float64 => Precision::Float64,
                    OutputPrecision::Float32 => Precision::Float32,
                },
            )?)),
        };
        let trajectory = match trajectory {
            Some(sink) if tuning.pipelined => {
                let file = match m.r.output_format {
                    OutputFormat::Csv => TRAJECTORY,
                    OutputFormat::Parquet => TRAJECTORY_PARQUET,
                };
                Some(
                    Box::new(PipelinedSink::spawn(sink, dir.join(file), tuning.gather)?)
                        as Box<dyn Sink>,
                )
            }
            other => other,
        };
        let events = CsvFile::create(dir.join(EVENTS), EVENTS_HEADER)?;
        let r = &m.r;
        let summary = summary_skeleton(m, engine, mode);
        let warnings = summary.warnings.clone();
        let mut w = RunWriter {
            dir: dir.to_path_buf(),
            layout: RowLayout {
                model,
                offsets: r.offsets.clone(),
                extras,
                lost_column,
            },
            record_every: r.record_every.max(1),
            last_tick: r.ticks,
            dt: r.dt,
            trajectory,
            fields: Vec::with_capacity(columns.field_count()),
            events,
            durable: false,
            started: Instant::now(),
            summary,
            settle_time: r.settle_time.unwrap_or(0.0),
            last_violation: None,
            excursion: None,
            settled_ticks: 0,
            first_t: None,
            lost: 0,
            topo_cache: None,
            connected_ticks: 0,
            topo_ticks: 0,
            disconnected_run: 0,
            longest_disconnected: 0,
            speed_limited: m.r.speed_limit.is_some(),
            safety_since: vec![None; r.vehicles],
        };
        for text in &warnings {
            w.event(0, "warning", text)?;
        }
        Ok(w)
    }

    /// Flush after every recorded tick, so a crash elsewhere loses no recorded row.
    pub fn set_durable(&mut self, durable: bool) {
        self.durable = durable;
    }

    /// Writes what is buffered to disk now (a recorder that has caught up calls this
    /// instead of flushing after every tick).
    pub fn flush(&mut self) -> Result<(), WriteError> {
        if let Some(t) = &mut self.trajectory {
            t.flush()?;
        }
        self.events.flush()
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn add_dropped(&mut self, n: u64) {
        self.summary.dropped_samples += n;
    }

    /// The plant's count of clipped inputs: speed clips if the scenario has a speed
    /// limit (a model has either a torque or a speed limit), torque saturations if not.
    pub fn set_saturations(&mut self, n: u64) {
        if self.speed_limited {
            self.summary.speed_clips = n;
        } else {
            self.summary.torque_saturations = n;
        }
    }

    /// Samples dropped by the links' loss model (the agents' [`crate::AgentStep::dropped`]).
    pub fn add_link_drops(&mut self, n: u64) {
        self.summary.link_drops += n;
    }

    /// Adds a fault to `summary.json` without writing it to `events.csv` (faults that
    /// go through [`RunWriter::event`] are added there).
    pub fn add_fault(&mut self, entry: FaultEntry) {
        self.summary.faults.push(entry);
    }

    /// The safety filter at tick `k` (per vehicle, `AgentStep::filtered`): counted in
    /// `summary.json`'s `safety`, and each active stretch logged as `safety-on` at its
    /// first tick and `safety-off` at the first tick after it (not one row per tick).
    /// Call before [`RunWriter::record_with`] of the same tick; a no-op without
    /// `[safety]`.
    pub fn safety(&mut self, tick: u64, filtered: &[u32]) -> Result<(), WriteError> {
        let Some(mut activity) = self.summary.safety else {
            return Ok(());
        };
        let t = tick as f64 * self.dt;
        for (j, &f) in filtered.iter().enumerate() {
            let on = f != crate::FILTER_IDLE;
            if on {
                activity.active_ticks += 1;
                activity.stopped_ticks += u64::from(f == crate::FILTER_STOPPED);
                activity.first_t.get_or_insert(t);
                activity.last_t = Some(t);
            }
            match (self.safety_since[j], on) {
                (None, true) => {
                    activity.intervals += 1;
                    self.safety_since[j] = Some(tick);
                    self.event(tick, "safety-on", &format!("vehicle={}", j + 1))?;
                }
                (Some(since), false) => {
                    self.safety_since[j] = None;
                    self.event(
                        tick,
                        "safety-off",
                        &format!("vehicle={} active_ticks={}", j + 1, tick - since),
                    )?;
                }
                _ => {}
            }
        }
        self.summary.safety = Some(activity);
        Ok(())
    }

    /// The closest pair of this tick, and whether it is closer than the body size.
    fn closest_pair(&mut self, tick: u64, t: f64, states: &[State]) {
        let planar = matches!(
            self.layout.model,
            ModelKind::Unicycle | ModelKind::DynamicUnicycle | ModelKind::CarLike
        );
        let mut best: Option<(f64, [usize; 2])> = None;
        for (i, a) in states.iter().enumerate() {
            for (j, b) in states.iter().enumerate().skip(i + 1) {
                let d2 = if planar {
                    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
                } else {
                    (a[0] - b[0]).powi(2)
                };
                if best.is_none_or(|(bd, _)| d2 < bd) {
                    best = Some((d2, [i + 1, j + 1]));
                }
            }
        }
        let Some((d2, pair)) = best else { return };
        let distance = d2.sqrt();
        let s = &mut self.summary;
        if distance < s.body_size {
            s.ticks_closer_than_body += 1;
        }
        if s.closest.is_none_or(|c| distance < c.distance) {
            s.closest = Some(Closest {
                distance,
                pair,
                tick,
                t,
            });
        }
    }

    /// Records tick `k` with every vehicle alive and no connectivity statistics: see
    /// [`RunWriter::record_with`].
    pub fn record(
        &mut self,
        tick: u64,
        leader: &LeaderSample,
        states: &[State],
        commands: &[Input],
        extras: &[[f64; EXTRA_LEN]],
    ) -> Result<f64, WriteError> {
        self.record_rows(tick, leader, states, commands, extras, u64::MAX)
    }

    /// Records tick `k`: the leader row (vehicle 0), then every vehicle's row. Error
    /// statistics use every tick; rows are written every `record_every` ticks and at the
    /// last tick. Returns the largest position error of this tick over the vehicles
    /// alive in `topo`.
    ///
    /// `commands` are the inputs the plant applies ([`crate::PlantStep::inputs`]: for a
    /// disabled vehicle, its hold or brake input). `topo` is the topology in force at
    /// `k`: vehicles not alive in it are marked lost and left out of the errors, and
    /// its spanning tree feeds `fraction_connected` and `longest_disconnected_s`.
    pub fn record_with(
        &mut self,
        tick: u64,
        leader: &LeaderSample,
        states: &[State],
        commands: &[Input],
        extras: &[[f64; EXTRA_LEN]],
        topo: &ActiveTopology,
    ) -> Result<f64, WriteError> {
        let connected = match &self.topo_cache {
            Some((c, verdict))
                if c.links == topo.links
                    && c.leader_links == topo.leader_links
                    && c.alive == topo.alive =>
            {
                *verdict
            }
            _ => {
                let verdict = topo.has_spanning_tree();
                self.topo_cache = Some((*topo, verdict));
                verdict
            }
        };
        self.topo_ticks += 1;
        if connected {
            self.connected_ticks += 1;
            self.disconnected_run = 0;
        } else {
            self.disconnected_run += 1;
            self.longest_disconnected = self.longest_disconnected.max(self.disconnected_run);
        }
        self.record_rows(tick, leader, states, commands, extras, topo.alive)
    }

    fn record_rows(
        &mut self,
        tick: u64,
        leader: &LeaderSample,
        states: &[State],
        commands: &[Input],
        extras: &[[f64; EXTRA_LEN]],
        alive: u64,
    ) -> Result<f64, WriteError> {
        let t = tick as f64 * self.dt;
        self.closest_pair(tick, t, states);
        let write = self.trajectory.is_some()
            && (tick.is_multiple_of(self.record_every) || tick == self.last_tick);
        let mut max_pos = 0.0f64;
        let mut max_head = 0.0f64;
        let mut per_vehicle = Vec::new();
        if write && let Some(sink) = &mut self.trajectory {
            self.layout.leader(leader, &mut self.fields);
            sink.row(tick, t, 0, &self.fields);
        }
        for (j, x) in states.iter().enumerate() {
            let (pos, head) = self.errors(j, x, leader);
            let lost = alive >> j & 1 == 0;
            if lost {
                self.lost |= 1 << j;
            } else {
                max_pos = max_pos.max(pos);
                max_head = max_head.max(head.abs());
            }
            if tick == self.last_tick {
                per_vehicle.push(VehicleFinal {
                    vehicle: j + 1,
                    position_error: pos,
                    heading_error: head,
                });
            }
            if write && let Some(sink) = &mut self.trajectory {
                let fields = &mut self.fields;
                self.layout.vehicle(
                    j,
                    x,
                    &commands[j],
                    &extras[j],
                    leader,
                    pos,
                    head,
                    lost,
                    fields,
                );
                sink.row(tick, t, j as u64 + 1, fields);
            }
        }
        if write && let Some(sink) = &mut self.trajectory {
            sink.end_tick(self.durable)?;
        }
        self.first_t.get_or_insert(t);
        if max_pos > self.summary.tolerance {
            self.last_violation = Some(t);
        }
        if t >= self.settle_time {
            self.track_excursion(t, max_pos, max_head);
        }
        if t >= self.settle_time {
            self.settled_ticks += 1;
            let s = &mut self.summary;
            s.max_position_error_after_settle = s.max_position_error_after_settle.max(max_pos);
            s.max_heading_error_after_settle = s.max_heading_error_after_settle.max(max_head);
            s.min_position_error_after_settle = s.min_position_error_after_settle.min(max_pos);
        }
        self.summary.ticks_run = tick;
        self.summary.final_errors = FinalErrors {
            t,
            max_position_error: max_pos,
            max_heading_error: max_head,
            per_vehicle,
        };
        Ok(max_pos)
    }

    /// Follows the stretches after the settle time with an error above its tolerance.
    fn track_excursion(&mut self, t: f64, max_pos: f64, max_head: f64) {
        let s = &self.summary;
        let above = max_pos > s.tolerance
            || max_pos.is_nan()
            || s.heading_tolerance.is_some_and(|h| max_head > h);
        match (&mut self.excursion, above) {
            (Some(e), true) => {
                e.to = t;
                e.peak = e.peak.max(max_pos);
                e.heading_peak = e.heading_peak.max(max_head);
            }
            (None, true) => {
                self.excursion = Some(Excursion {
                    from: t,
                    to: t,
                    peak: max_pos,
                    heading_peak: max_head,
                    after_host_stall: None,
                })
            }
            (Some(_), false) => {
                if let Some(e) = self.excursion.take() {
                    self.push_excursion(e);
                }
            }
            (None, false) => {}
        }
    }

    fn push_excursion(&mut self, e: Excursion) {
        self.summary.excursion_count += 1;
        if self.summary.excursions.len() < MAX_EXCURSIONS {
            self.summary.excursions.push(e);
        }
    }

    /// Whether the topology of the last [`RunWriter::record_with`] gave every live
    /// vehicle a path from the leader.
    pub fn connected(&self) -> bool {
        self.topo_cache
            .as_ref()
            .is_some_and(|(_, verdict)| *verdict)
    }

    /// Vehicle `j`'s (0-based) formation reference `[x_ref, y_ref]` against `leader`, as
    /// its row writes it (a scalar model: `[s0, 0]`).
    pub fn reference(&self, j: usize, leader: &LeaderSample) -> [f64; 2] {
        match self.layout.model {
            ModelKind::SingleIntegrator | ModelKind::DoubleIntegrator => [leader.pose[0], 0.0],
            _ => {
                let [px, py] = self.layout.offsets[j];
                [leader.pose[0] + px, leader.pose[1] + py]
            }
        }
    }

    /// Vehicle `j`'s (0-based) position and heading error against `leader`, as its row
    /// writes them.
    pub fn errors(&self, j: usize, x: &State, leader: &LeaderSample) -> (f64, f64) {
        match self.layout.model {
            ModelKind::SingleIntegrator | ModelKind::DoubleIntegrator => {
                ((x[0] - leader.pose[0]).abs(), 0.0)
            }
            ModelKind::Unicycle | ModelKind::DynamicUnicycle | ModelKind::CarLike => {
                let [px, py] = self.layout.offsets[j];
                let dx = x[0] - (leader.pose[0] + px);
                let dy = x[1] - (leader.pose[1] + py);
                (dx.hypot(dy), wrap_heading(leader.pose[2] - x[2]))
            }
        }
    }

    /// Appends a row to `events.csv` (flushed at once: events are rare and precious).
    /// Faults ([`FAULT_KINDS`]) also go to `summary.json`'s `faults`.
    pub fn event(&mut self, tick: u64, kind: &str, detail: &str) -> Result<(), WriteError> {
        let t = tick as f64 * self.dt;
        if FAULT_KINDS.contains(&kind) {
            self.summary.faults.push(FaultEntry {
                tick,
                t,
                kind: kind.to_owned(),
                detail: detail.to_owned(),
            });
        }
        if kind == "command-timeout" {
            self.summary.command_timeouts += 1;
        }
        let quoted = detail.replace('"', "\"\"");
        self.events
            .write(&format!("{tick},{t},{kind},\"{quoted}\"\n"))?;
        self.events.flush()
    }

    /// Flushes the CSVs and writes `summary.json`.
    pub fn finish(mut self, outcome: Outcome) -> Result<Summary, WriteError> {
        // A file that failed already is cut at its last row; the summary still says so.
        let flushed = match &mut self.trajectory {
            Some(t) => t.finish(),
            None => Ok(()),
        }
        .and(self.events.flush());
        let outcome = match (&flushed, outcome) {
            (Err(e), Outcome::Completed) => Outcome::Failed(format!("{e}: {}", e.source)),
            (_, o) => o,
        };
        if let Some(e) = self.excursion.take() {
            self.push_excursion(e);
        }
        let wall = self.started.elapsed().as_secs_f64();
        let s = &mut self.summary;
        s.wall_time_s = wall;
        s.lost_vehicles = (1..=s.vehicles)
            .filter(|j| self.lost >> (j - 1) & 1 == 1)
            .collect();
        if self.topo_ticks > 0 {
            s.fraction_connected = Some(self.connected_ticks as f64 / self.topo_ticks as f64);
            s.longest_disconnected_s = Some(self.longest_disconnected as f64 * self.dt);
        }
        s.ticks_per_second = if wall > 0.0 {
            s.ticks_run as f64 / wall
        } else {
            0.0
        };
        let final_violates = s.final_errors.max_position_error > s.tolerance;
        s.convergence_time_s = match (self.last_violation, self.first_t) {
            _ if final_violates || !matches!(outcome, Outcome::Completed) => None,
            (None, first) => first,
            (Some(t), _) => Some(t + self.dt),
        };
        s.diverged = matches!(outcome, Outcome::Diverged(_));
        s.outcome = match &outcome {
            Outcome::Completed => "completed".into(),
            Outcome::Diverged(m) => format!("diverged: {m}"),
            Outcome::Aborted(m) => format!("aborted: {m}"),
            Outcome::Failed(m) => format!("failed: {m}"),
            Outcome::Interrupted(m) => format!("interrupted: {m}"),
        };
        let heading_ok = |e: f64| s.heading_tolerance.is_none_or(|h| e <= h);
        let (pos, head) = if s.settle_time.is_some() {
            (
                s.max_position_error_after_settle,
                s.max_heading_error_after_settle,
            )
        } else {
            (
                s.final_errors.max_position_error,
                s.final_errors.max_heading_error,
            )
        };
        s.bound_met = match (s.expect.as_str(), &outcome) {
            (_, Outcome::Aborted(_) | Outcome::Failed(_) | Outcome::Interrupted(_)) => false,
            // The run ended before `settle_time`: the bound was never checked.
            _ if s.settle_time.is_some() && self.settled_ticks == 0 => false,
            // A negative control is met when the formation does not settle: a run that
            // diverges does not settle either.
            ("no-convergence", Outcome::Diverged(_)) => true,
            ("no-convergence", Outcome::Completed) => {
                let floor = if s.settle_time.is_some() {
                    s.min_position_error_after_settle
                } else {
                    s.final_errors.max_position_error
                };
                floor > s.tolerance
            }
            (_, Outcome::Diverged(_)) => false,
            // With every vehicle lost there is nobody left to meet the bound.
            _ if s.lost_vehicles.len() == s.vehicles => false,
            _ => pos <= s.tolerance && heading_ok(head),
        };
        if !s.min_position_error_after_settle.is_finite() {
            s.min_position_error_after_settle = s.final_errors.max_position_error;
        }
        // Atomically: whoever waits for the file (the launcher, a script polling the run
        // folder) sees all of it or none.
        let path = self.dir.join(SUMMARY);
        cohort_runfolder::write_summary(&path, &self.summary)
            .map_err(|e| WriteError::new(&path, e))?;
        flushed?;
        Ok(self.summary)
    }
}

/// The summary of a run of `m` before its first tick: what the scenario says, every
/// result still empty. The launcher starts from it when the recorder died before
/// writing its own.
pub fn summary_skeleton(m: &Model, engine: &str, mode: &str) -> Summary {
    let r = &m.r;
    // A realtime run is judged against the band its control rate can reach: `[realtime]
    // tolerance`, stated in the scenario or computed and written in by the launcher.
    let (tolerance, heading_tolerance) = match (mode, r.realtime.tolerance) {
        ("realtime", Some(t)) => (t, r.realtime.heading_tolerance.or(r.heading_tolerance)),
        _ => (r.tolerance, r.heading_tolerance),
    };
    let analysis = cohort_scenario::validate(r);
    let warnings: Vec<String> = analysis
        .warnings
        .iter()
        .map(|w| format!("{}: {}", w.code, w.message))
        .collect();
    Summary {
        scenario: r.name.clone(),
        description: r.description.clone(),
        thesis: r.thesis.clone(),
        origin: m.origin.clone(),
        law: law_name(&r.law),
        model: r.model.name().to_string(),
        engine: engine.to_string(),
        mode: mode.to_string(),
        vehicles: r.vehicles,
        seed: r.seed,
        dt: r.dt,
        duration_s: r.duration,
        ticks: r.ticks,
        ticks_run: 0,
        wall_time_s: 0.0,
        ticks_per_second: 0.0,
        final_errors: FinalErrors {
            t: 0.0,
            max_position_error: f64::NAN,
            max_heading_error: f64::NAN,
            per_vehicle: Vec::new(),
        },
        convergence_time_s: None,
        tolerance,
        heading_tolerance,
        settle_time: r.settle_time,
        max_position_error_after_settle: 0.0,
        max_heading_error_after_settle: 0.0,
        min_position_error_after_settle: f64::INFINITY,
        expect: match r.expect {
            cohort_scenario::Expect::Converge => "converge".into(),
            cohort_scenario::Expect::NoConvergence => "no-convergence".into(),
        },
        bound_met: false,
        dropped_samples: 0,
        link_drops: 0,
        torque_saturations: 0,
        faults: Vec::new(),
        lost_vehicles: Vec::new(),
        fraction_connected: None,
        longest_disconnected_s: None,
        diverged: false,
        outcome: String::new(),
        warnings,
        body_size: r.safety.body_size,
        safety: r.safety.filter.map(|_| SafetyActivity::default()),
        ..Summary::default()
    }
}

/// `th0 - th_j` taken to `[-pi, pi]`: a vehicle that has turned a full loop more than the
/// leader points the same way. Values already in range keep their bits.
pub fn wrap_heading(d: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if d.abs() <= PI {
        d
    } else {
        d - TAU * (d / TAU).round()
    }
}

/// A short name of the law, e.g. `novel` or `cascade+robust`.
pub fn law_name(law: &LawSpec) -> String {
    use cohort_agents::TorqueLaw;
    let (base, torque) = match law {
        LawSpec::FirstOrder { .. } => ("first-order", None),
        LawSpec::DoubleIntegrator { .. } => ("double-integrator", None),
        LawSpec::SingleVehicle { .. } => ("single-vehicle", None),
        LawSpec::Cascade { torque, .. } => ("cascade", torque.as_ref()),
        LawSpec::Novel { torque, .. } => ("novel", torque.as_ref()),
        LawSpec::LookAhead { .. } => ("look-ahead", None),
    };
    match torque.map(|t| &t.law) {
        None => base.to_string(),
        Some(TorqueLaw::Exact) => format!("{base}+exact"),
        Some(TorqueLaw::Robust { .. }) => format!("{base}+robust"),
        Some(TorqueLaw::Adaptive { .. }) => format!("{base}+adaptive"),
    }
}

/// What the rows of a run hold, in `cohort_runfolder::Columns` order: the model's base
/// columns, `lost` (0/1) if the run can lose vehicles, the law's extra columns.
struct RowLayout {
    model: ModelKind,
    offsets: Vec<[f64; 2]>,
    extras: usize,
    lost_column: bool,
}

impl RowLayout {
    /// The leader's row (vehicle 0): its pose where a vehicle has its state and its
    /// reference, zero errors, inputs, `lost` and extras.
    fn leader(&self, l: &LeaderSample, out: &mut Vec<f64>) {
        let [x, y, th] = l.pose;
        let [v, w] = l.vel;
        out.clear();
        // The fields follow `ModelKind::base_columns` (tests compare with the header).
        match self.model {
            ModelKind::SingleIntegrator => out.extend_from_slice(&[x, v, x, 0.0, 0.0]),
            ModelKind::DoubleIntegrator => out.extend_from_slice(&[x, v, l.acc[0], x, v, 0.0, 0.0]),
            ModelKind::Unicycle => out.extend_from_slice(&[x, y, th, v, w, x, y, th, 0.0, 0.0]),
            ModelKind::DynamicUnicycle => {
                out.extend_from_slice(&[x, y, th, v, w, 0.0, 0.0, x, y, th, 0.0, 0.0])
            }
            // The leader is a point on its path: steering angle 0 in its row.
            ModelKind::CarLike => out.extend_from_slice(&[x, y, th, 0.0, v, w, x, y, th, 0.0, 0.0]),
        }
        let zeros = usize::from(self.lost_column) + self.extras;
        out.resize(out.len() + zeros, 0.0);
    }

    /// Vehicle `j + 1`'s row: state, applied input, reference (the leader's pose plus the
    /// vehicle's offset), errors, `lost`, extras.
    #[allow(clippy::too_many_arguments)]
    fn vehicle(
        &self,
        j: usize,
        x: &State,
        u: &Input,
        extras: &[f64; EXTRA_LEN],
        l: &LeaderSample,
        pos: f64,
        head: f64,
        lost: bool,
        out: &mut Vec<f64>,
    ) {
        let [px, py] = self.offsets[j];
        out.clear();
        match self.model {
            ModelKind::SingleIntegrator => {
                out.extend_from_slice(&[x[0], u[0], l.pose[0], pos, head])
            }
            ModelKind::DoubleIntegrator => {
                out.extend_from_slice(&[x[0], x[1], u[0], l.pose[0], l.vel[0], pos, head])
            }
            // The vehicles: the model's state slots, the command, the reference.
            ModelKind::Unicycle | ModelKind::CarLike | ModelKind::DynamicUnicycle => {
                let slots = match self.model {
                    ModelKind::Unicycle => 3,
                    ModelKind::CarLike => 4,
                    _ => 5,
                };
                out.extend_from_slice(&x[..slots]);
                out.extend_from_slice(u);
                out.extend_from_slice(&[l.pose[0] + px, l.pose[1] + py, l.pose[2], pos, head]);
            }
        }
        if self.lost_column {
            out.push(if lost { 1.0 } else { 0.0 });
        }
        out.extend_from_slice(&extras[..self.extras]);
    }
}

#[cfg(test)]
mod tests {
    use super::wrap_heading;
    use std::f64::consts::{PI, TAU};

    #[test]
    fn heading_errors_are_taken_to_minus_pi_pi() {
        // In range: the very bits, so runs that never loop record what they always did.
        for d in [0.0, -0.0, 1e-17, 0.3, -3.0, PI, -PI] {
            assert_eq!(wrap_heading(d).to_bits(), d.to_bits());
        }
        // A full loop more or less than the leader is no error.
        assert!((wrap_heading(TAU + 0.25) - 0.25).abs() < 1e-15);
        assert!((wrap_heading(-2.0 * TAU - 0.25) + 0.25).abs() < 1e-15);
        assert!((wrap_heading(PI + 0.5) - (0.5 - PI)).abs() < 1e-15);
        assert!(wrap_heading(1e6).abs() <= PI);
    }
}
