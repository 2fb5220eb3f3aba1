//! Reading a run folder: `trajectory.csv` (or `trajectory.parquet`), `events.csv`,
//! `summary.json`, `scenario.toml`.
//! Their names, the trajectory columns and the events header come from
//! `cohort-runfolder`, the definition the engine writes with.
//!
//! Only the trajectory is required: a report of a run whose other files are missing
//! still shows the trajectories, and says what it could not draw. A file that exists
//! but cannot be read is an error that names the file and, for CSV, the line.

use std::collections::BTreeMap;
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use cohort_runfolder::{Columns, EVENTS, SCENARIO, SUMMARY, TRAJECTORY, TrajectoryFormat};

/// The plant model of a run, told by the columns of `trajectory.csv` (defined with the
/// column lists in `cohort-runfolder`; re-exported here for the report's users).
pub use cohort_runfolder::ModelKind;

/// The recorded rows of one vehicle (or of the virtual leader, vehicle 0), column-wise.
#[derive(Debug, Clone, Default)]
pub struct Track {
    pub tick: Vec<u64>,
    pub t: Vec<f64>,
    /// `values[c][i]`: column `c` (an index into [`Trajectory::columns`]) at row `i`.
    pub values: Vec<Vec<f64>>,
    /// The line of `trajectory.csv` each row was read from (empty for Parquet, whose
    /// rows have no line): what an error about a row names.
    pub line: Vec<usize>,
}

impl Track {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// The columns of `model` that are the vehicles' inputs (the rest of its base columns
/// are states, references and errors).
pub fn input_columns(model: ModelKind) -> &'static [&'static str] {
    match model {
        ModelKind::SingleIntegrator | ModelKind::DoubleIntegrator => &["u"],
        ModelKind::Unicycle | ModelKind::CarLike => &["v", "w"],
        ModelKind::DynamicUnicycle => &["tau1", "tau2"],
    }
}

/// A run folder whose files contradict each other or what cohort writes (a vehicle the
/// scenario does not have, a state that is not a number): bad input, where a failure to
/// write is not (`cohort export mcap` exits 2 for it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidRun(pub String);

impl std::fmt::Display for InvalidRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InvalidRun {}

/// The trajectory file of run folder `dir`: the CSV if there is one, else the Parquet
/// file (the CSV's name if neither exists, for the error).
pub fn trajectory_path(dir: &Path) -> PathBuf {
    TrajectoryFormat::find(dir).map_or_else(|| dir.join(TRAJECTORY), |(_, p)| p)
}

/// `trajectory.csv`, split by vehicle.
#[derive(Debug, Clone)]
pub struct Trajectory {
    pub model: ModelKind,
    /// The data columns after `tick, t, vehicle`, in header order.
    pub columns: Vec<String>,
    /// The law's columns after the model's base columns and `lost` (estimator states).
    pub extras: Vec<String>,
    /// Whether the run has the `lost` column (its fault plan can disable vehicles).
    pub lost: bool,
    /// Vehicle id -> its rows, in file order. Vehicle 0 is the virtual leader.
    pub tracks: BTreeMap<usize, Track>,
    /// Why the file ends early, if its writer closed it without a clean finish (a
    /// `trajectory.parquet` after a failed write).
    pub incomplete: Option<String>,
}

impl Trajectory {
    /// Reads `trajectory.csv`, or a `.parquet` file (told by the extension).
    pub fn load(path: &Path) -> Result<Trajectory> {
        if path.extension().is_some_and(|e| e == "parquet") {
            return Trajectory::load_parquet(path);
        }
        let file =
            fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
        Trajectory::parse(std::io::BufReader::new(file))
            .with_context(|| format!("cannot read {}", path.display()))
    }

    /// Parses the CSV text; the errors name the line.
    pub fn parse(reader: impl Read) -> Result<Trajectory> {
        // Flexible, so that a short row gets this module's message (with the line).
        let mut csv = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(reader);
        let header: Vec<String> = csv
            .headers()
            .context("no header row")?
            .iter()
            .map(str::to_string)
            .collect();
        // The one definition of the layout, the writer's: the model, `lost` and the
        // extras are told apart by position, and a wrong header is named column by column.
        let Columns {
            model,
            lost,
            extras,
        } = Columns::parse(&header)?;
        let columns: Vec<String> = header[cohort_runfolder::KEY_COLUMNS.len()..].to_vec();
        let mut tracks = Tracks::new(columns.len());
        let mut values = Vec::with_capacity(columns.len());
        let mut record = csv::StringRecord::new();
        loop {
            match csv.read_record(&mut record) {
                Ok(false) => break,
                Ok(true) => {}
                Err(e) => return Err(anyhow!("{e}")),
            }
            let line = record.position().map_or(0, |p| p.line());
            if record.len() != header.len() {
                bail!(
                    "line {line}: {} fields where the header has {}",
                    record.len(),
                    header.len()
                );
            }
            let field = |i: usize| &record[i];
            let tick: u64 = field(0)
                .parse()
                .map_err(|_| anyhow!("line {line}: tick {:?} is not an integer", field(0)))?;
            let t: f64 = field(1)
                .parse()
                .map_err(|_| anyhow!("line {line}: t {:?} is not a number", field(1)))?;
            let vehicle: usize = field(2)
                .parse()
                .map_err(|_| anyhow!("line {line}: vehicle {:?} is not an integer", field(2)))?;
            values.clear();
            for (c, column) in columns.iter().enumerate() {
                let text = field(3 + c);
                let value: f64 = text
                    .parse()
                    .map_err(|_| anyhow!("line {line}: {column} = {text:?} is not a number"))?;
                values.push(value);
            }
            tracks.push(tick, t, vehicle, &values, Some(line as usize));
        }
        tracks.into_trajectory(
            Columns {
                model,
                lost,
                extras,
            },
            columns,
        )
    }

    /// Reads `trajectory.parquet` (the same columns as the CSV).
    pub fn load_parquet(path: &Path) -> Result<Trajectory> {
        let read = cohort_runfolder::parquet::read_parquet(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let key = cohort_runfolder::KEY_COLUMNS.len();
        let columns: Vec<String> = read.names[key..].to_vec();
        let mut tracks = Tracks::new(columns.len());
        let mut values = Vec::with_capacity(columns.len());
        let rows = read.values.first().map_or(0, Vec::len);
        for i in 0..rows {
            values.clear();
            values.extend(read.values[key..].iter().map(|c| c[i]));
            let v = &read.values;
            tracks.push(v[0][i] as u64, v[1][i], v[2][i] as usize, &values, None);
        }
        let mut trajectory = tracks
            .into_trajectory(read.columns, columns)
            .with_context(|| format!("cannot read {}", path.display()))?;
        trajectory.incomplete = read.incomplete;
        Ok(trajectory)
    }

    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// Row `i` of vehicle `j` as an error names it: its CSV line, or (Parquet) its tick.
    pub fn row_name(&self, j: usize, i: usize) -> String {
        let Some(track) = self.tracks.get(&j) else {
            return format!("vehicle {j}");
        };
        match (track.line.get(i), track.tick.get(i)) {
            (Some(line), _) => format!("line {line}"),
            (None, Some(tick)) => format!("the row of tick {tick}, vehicle {j}"),
            (None, None) => format!("vehicle {j}"),
        }
    }

    /// The virtual leader's rows, if the run recorded them.
    pub fn leader(&self) -> Option<&Track> {
        self.tracks.get(&0).filter(|t| !t.is_empty())
    }

    /// The followers `1..=m`, ascending.
    pub fn followers(&self) -> impl Iterator<Item = (usize, &Track)> {
        self.tracks
            .iter()
            .filter(|(v, _)| **v != 0)
            .map(|(v, t)| (*v, t))
    }

    pub fn follower_count(&self) -> usize {
        self.followers().count()
    }

    /// The time span of all rows.
    pub fn time_span(&self) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for track in self.tracks.values() {
            for &t in &track.t {
                lo = lo.min(t);
                hi = hi.max(t);
            }
        }
        if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) }
    }
}

/// The rows of a trajectory being read, split by vehicle.
struct Tracks {
    width: usize,
    tracks: BTreeMap<usize, Track>,
}

impl Tracks {
    fn new(width: usize) -> Tracks {
        Tracks {
            width,
            tracks: BTreeMap::new(),
        }
    }

    fn push(&mut self, tick: u64, t: f64, vehicle: usize, values: &[f64], line: Option<usize>) {
        let width = self.width;
        let track = self.tracks.entry(vehicle).or_insert_with(|| Track {
            values: vec![Vec::new(); width],
            ..Track::default()
        });
        track.tick.push(tick);
        track.t.push(t);
        track.line.extend(line);
        for (column, &v) in track.values.iter_mut().zip(values) {
            column.push(v);
        }
    }

    fn into_trajectory(self, layout: Columns, columns: Vec<String>) -> Result<Trajectory> {
        if self.tracks.keys().all(|&v| v == 0) {
            bail!("no rows of any follower vehicle (vehicle >= 1)");
        }
        Ok(Trajectory {
            model: layout.model,
            columns,
            extras: layout.extras,
            lost: layout.lost,
            tracks: self.tracks,
            incomplete: None,
        })
    }
}

/// One row of `events.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub tick: u64,
    pub t: f64,
    pub kind: String,
    pub detail: String,
}

impl Event {
    /// The `key=value` words of the detail, in order (`graph=G1 spanning_tree=false`).
    pub fn detail_pairs(&self) -> Vec<(&str, &str)> {
        self.detail
            .split_whitespace()
            .filter_map(|word| word.split_once('='))
            .collect()
    }

    pub fn detail_value(&self, key: &str) -> Option<&str> {
        self.detail_pairs()
            .into_iter()
            .find(|(k, _)| *k == key)
            .map(|(_, v)| v)
    }
}

pub fn load_events(path: &Path) -> Result<Vec<Event>> {
    let file = fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    parse_events(std::io::BufReader::new(file))
        .with_context(|| format!("cannot read {}", path.display()))
}

pub fn parse_events(reader: impl Read) -> Result<Vec<Event>> {
    // Flexible: a detail with an unquoted comma must not make the whole report fail;
    // the extra fields are joined back into the detail.
    let mut csv = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_reader(reader);
    let header: Vec<String> = csv
        .headers()
        .context("no header row")?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    cohort_runfolder::check_events_header(&header)?;
    let mut events = Vec::new();
    for record in csv.records() {
        let record = record.map_err(|e| anyhow!("{e}"))?;
        let line = record.position().map_or(0, |p| p.line());
        if record.len() < 3 {
            bail!("line {line}: fewer than 3 fields");
        }
        let tick = record[0]
            .trim()
            .parse()
            .map_err(|_| anyhow!("line {line}: tick {:?} is not an integer", &record[0]))?;
        let t = record[1]
            .trim()
            .parse()
            .map_err(|_| anyhow!("line {line}: t {:?} is not a number", &record[1]))?;
        let detail = record.iter().skip(3).collect::<Vec<_>>().join(",");
        events.push(Event {
            tick,
            t,
            kind: record[2].trim().to_string(),
            detail: detail.trim().to_string(),
        });
    }
    Ok(events)
}

/// `summary.json`, kept as parsed JSON with accessors that tolerate missing fields.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    pub json: serde_json::Value,
}

impl Summary {
    /// Reads the file as JSON, every field kept (the typed `cohort_runfolder::Summary`
    /// would drop what this version does not know, such as the launcher's `realtime`
    /// block, and fill in defaults where the table should say "missing").
    pub fn load(path: &Path) -> Result<Summary> {
        let map = cohort_runfolder::read_summary_json(path)?;
        Ok(Summary {
            json: serde_json::Value::Object(map),
        })
    }

    pub fn text(&self, key: &str) -> Option<String> {
        match self.json.get(key)? {
            serde_json::Value::Null => None,
            serde_json::Value::String(s) => Some(s.clone()),
            other => Some(other.to_string()),
        }
    }

    pub fn number(&self, key: &str) -> Option<f64> {
        self.json.get(key)?.as_f64()
    }

    pub fn scenario(&self) -> Option<String> {
        self.text("scenario")
    }

    pub fn law(&self) -> Option<String> {
        self.text("law")
    }

    pub fn tolerance(&self) -> Option<f64> {
        self.number("tolerance")
    }

    pub fn heading_tolerance(&self) -> Option<f64> {
        self.number("heading_tolerance")
    }

    pub fn convergence_time(&self) -> Option<f64> {
        self.number("convergence_time_s")
    }

    pub fn settle_time(&self) -> Option<f64> {
        self.number("settle_time")
    }

    pub fn duration(&self) -> Option<f64> {
        self.number("duration_s")
    }

    /// `closest`: the closest approach of the run, `(distance m, [i, j], t s)`.
    pub fn closest(&self) -> Option<(f64, [usize; 2], f64)> {
        let c = self.json.get("closest")?;
        let pair = c.get("pair")?.as_array()?;
        let id = |k: usize| pair.get(k)?.as_u64().map(|v| v as usize);
        Some((
            c.get("distance")?.as_f64()?,
            [id(0)?, id(1)?],
            c.get("t")?.as_f64()?,
        ))
    }

    /// `body_size`, m.
    pub fn body_size(&self) -> Option<f64> {
        self.number("body_size")
    }

    /// `key -> value` rows for a table, nested objects flattened as `final.max_...`;
    /// the fields a reader looks for first come first, the rest in name order. Lists
    /// of objects (`final.per_vehicle`) are left to [`Summary::records`].
    pub fn rows(&self) -> Vec<(String, String)> {
        const FIRST: [&str; 22] = [
            "scenario",
            "description",
            "thesis",
            "law",
            "model",
            "engine",
            "mode",
            "vehicles",
            "duration_s",
            "dt",
            "ticks",
            "wall_time_s",
            "final.max_position_error",
            "final.max_heading_error",
            "convergence_time_s",
            "tolerance",
            "heading_tolerance",
            "settle_time",
            "dropped_samples",
            "faults",
            "diverged",
            "warnings",
        ];
        let mut rows = Vec::new();
        flatten("", &self.json, &mut rows);
        let rank = |k: &str| FIRST.iter().position(|f| *f == k).unwrap_or(FIRST.len());
        rows.sort_by(|a, b| rank(&a.0).cmp(&rank(&b.0)).then_with(|| a.0.cmp(&b.0)));
        rows
    }

    /// A list of objects at a dotted path (e.g. `final.per_vehicle`) as a table:
    /// the column names (first-seen order) and one row of texts per object.
    pub fn records(&self, path: &str) -> Option<(Vec<String>, Vec<Vec<String>>)> {
        let mut v = &self.json;
        for part in path.split('.') {
            v = v.get(part)?;
        }
        let list = v.as_array()?;
        let mut columns: Vec<String> = Vec::new();
        for item in list {
            for k in item.as_object()?.keys() {
                if !columns.contains(k) {
                    columns.push(k.clone());
                }
            }
        }
        // The vehicle id first.
        if let Some(i) = columns.iter().position(|c| c == "vehicle") {
            let c = columns.remove(i);
            columns.insert(0, c);
        }
        let rows = list
            .iter()
            .map(|item| {
                columns
                    .iter()
                    .map(|c| match item.get(c) {
                        Some(serde_json::Value::String(s)) => s.clone(),
                        Some(serde_json::Value::Null) | None => "—".to_string(),
                        Some(other) => other.to_string(),
                    })
                    .collect()
            })
            .collect();
        Some((columns, rows))
    }
}

fn is_record_list(value: &serde_json::Value) -> bool {
    value
        .as_array()
        .is_some_and(|a| !a.is_empty() && a.iter().all(|v| v.is_object()))
}

fn flatten(prefix: &str, value: &serde_json::Value, rows: &mut Vec<(String, String)>) {
    if is_record_list(value) {
        return;
    }
    match value {
        serde_json::Value::Object(map) => {
            for (k, v) in map {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, rows);
            }
        }
        serde_json::Value::String(s) => rows.push((prefix.to_string(), s.clone())),
        serde_json::Value::Null => rows.push((prefix.to_string(), "—".to_string())),
        other => rows.push((prefix.to_string(), other.to_string())),
    }
}

/// A directed link `receiver <- sender` (sender 0 is the leader).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub receiver: usize,
    pub sender: usize,
    pub weight: f64,
}

/// Parses `"2<-1"`, `"2 <- 1 : 0.5"`.
pub fn parse_link(text: &str) -> Result<Link> {
    let (receiver, rest) = text
        .split_once("<-")
        .ok_or_else(|| anyhow!("edge {text:?} is not of the form receiver<-sender"))?;
    let (sender, weight) = match rest.split_once(':') {
        Some((s, w)) => (s, Some(w)),
        None => (rest, None),
    };
    let receiver = receiver
        .trim()
        .parse()
        .map_err(|_| anyhow!("edge {text:?}: receiver is not an integer"))?;
    let sender = sender
        .trim()
        .parse()
        .map_err(|_| anyhow!("edge {text:?}: sender is not an integer"))?;
    let weight = match weight {
        Some(w) => w
            .trim()
            .parse()
            .map_err(|_| anyhow!("edge {text:?}: weight is not a number"))?,
        None => 1.0,
    };
    Ok(Link {
        receiver,
        sender,
        weight,
    })
}

/// What the figures need from `scenario.toml`.
#[derive(Debug, Clone, Default)]
pub struct ScenarioInfo {
    pub name: Option<String>,
    pub description: Option<String>,
    pub thesis: Option<String>,
    pub law_kind: Option<String>,
    /// The number of followers `m` (`agents.count`), if the file says.
    pub vehicles: Option<usize>,
    /// Formation offsets `(px_j, py_j)` of followers `1..=m`, if the scenario has them.
    pub offsets: Option<Vec<[f64; 2]>>,
    /// Named graphs, in file order; a single `[graph]` is named `G`.
    pub graphs: Vec<(String, Vec<Link>)>,
    /// True plant mass and inertia of the dynamic vehicles, when the file states them.
    pub truth: Option<(Option<f64>, Option<f64>)>,
    /// Why `cohort-scenario` could not resolve the file (the tolerant reading was used).
    pub resolve_error: Option<String>,
    /// The plant model (resolved files only).
    pub model: Option<ModelKind>,
    /// `[safety]`'s distance `D` (m) when the safety filter is on (resolved files only).
    pub safety_distance: Option<f64>,
}

impl ScenarioInfo {
    pub fn load(path: &Path) -> Result<ScenarioInfo> {
        let text =
            fs::read_to_string(path).with_context(|| format!("cannot open {}", path.display()))?;
        ScenarioInfo::parse_resolved(&text, &path.display().to_string())
            .with_context(|| format!("cannot read {}", path.display()))
    }

    /// Reads the file with `cohort-scenario`, so that offsets, graphs and plant
    /// parameters are exactly what the engine ran; if that fails (a file from another
    /// version, say), falls back to [`ScenarioInfo::parse`] and keeps the reason.
    pub fn parse_resolved(text: &str, origin: &str) -> Result<ScenarioInfo> {
        let mut info = ScenarioInfo::parse(text)?;
        match cohort_scenario::parse(text, origin).and_then(|l| l.resolve()) {
            Ok(r) => {
                info.vehicles = Some(r.vehicles);
                if !r.offsets.is_empty() {
                    info.offsets = Some(r.offsets.clone());
                }
                info.graphs = r
                    .graphs
                    .iter()
                    .map(|(name, g)| {
                        let links = g
                            .edges()
                            .into_iter()
                            .map(|e| Link {
                                receiver: e.receiver,
                                sender: e.sender,
                                weight: e.weight,
                            })
                            .collect();
                        (name.clone(), links)
                    })
                    .collect();
                if let cohort_plant::Model::DynamicUnicycle(p) = r.model {
                    info.truth = Some((Some(p.m), Some(p.inertia)));
                }
                info.model = Some(match r.model {
                    cohort_plant::Model::SingleIntegrator => ModelKind::SingleIntegrator,
                    cohort_plant::Model::DoubleIntegrator => ModelKind::DoubleIntegrator,
                    cohort_plant::Model::Unicycle => ModelKind::Unicycle,
                    cohort_plant::Model::DynamicUnicycle(_) => ModelKind::DynamicUnicycle,
                    cohort_plant::Model::CarLike(_) => ModelKind::CarLike,
                });
                info.safety_distance = r.safety.filter.is_some().then_some(r.safety.body_size);
            }
            Err(e) => info.resolve_error = Some(e.to_string()),
        }
        Ok(info)
    }

    /// Reads the TOML tolerantly, without `cohort-scenario`: keys it does not know are
    /// ignored, and a part it cannot understand is left out rather than failing the
    /// report. Only a file that is not TOML at all is an error.
    pub fn parse(text: &str) -> Result<ScenarioInfo> {
        let doc: toml::Table = text.parse().map_err(|e| anyhow!("not valid TOML: {e}"))?;
        let string = |v: Option<&toml::Value>| v.and_then(|v| v.as_str()).map(str::to_string);
        let agents = doc.get("agents").and_then(|v| v.as_table());
        let count = agents
            .and_then(|a| a.get("count"))
            .and_then(|v| v.as_integer())
            .and_then(|n| usize::try_from(n).ok());
        let offsets = agents
            .and_then(|a| a.get("formation"))
            .and_then(|f| formation_offsets(f, count));
        let law_kind = string(doc.get("law").and_then(|l| l.get("kind")));
        Ok(ScenarioInfo {
            name: string(doc.get("name")),
            description: string(doc.get("description")),
            thesis: string(doc.get("thesis")),
            law_kind,
            vehicles: count,
            offsets,
            graphs: graphs(&doc),
            truth: plant_truth(&doc),
            resolve_error: None,
            model: None,
            safety_distance: None,
        })
    }
}

fn number(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

fn formation_offsets(formation: &toml::Value, count: Option<usize>) -> Option<Vec<[f64; 2]>> {
    if let Some(polygon) = formation.get("polygon") {
        let radius = number(polygon.get("radius")?)?;
        // docs/scenarios.md: the default phase is pi/2.
        let phase = polygon
            .get("phase")
            .and_then(number)
            .unwrap_or(std::f64::consts::FRAC_PI_2);
        let n = polygon
            .get("n")
            .or_else(|| polygon.get("count"))
            .and_then(|v| v.as_integer())
            .and_then(|n| usize::try_from(n).ok())
            .or(count)?;
        return Some(
            (0..n)
                .map(|k| {
                    let a = phase + 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                    [radius * a.cos(), radius * a.sin()]
                })
                .collect(),
        );
    }
    let list = formation.get("offsets")?.as_array()?;
    list.iter()
        .map(|p| {
            let p = p.as_array()?;
            Some([
                number(p.first()?)?,
                p.get(1).and_then(number).unwrap_or(0.0),
            ])
        })
        .collect()
}

fn edges(table: &toml::Value) -> Option<Vec<Link>> {
    table
        .get("edges")?
        .as_array()?
        .iter()
        .map(|e| e.as_str().and_then(|s| parse_link(s).ok()))
        .collect()
}

fn graphs(doc: &toml::Table) -> Vec<(String, Vec<Link>)> {
    let mut out = Vec::new();
    if let Some(graph) = doc.get("graph")
        && let Some(links) = edges(graph)
    {
        let name = graph
            .get("name")
            .and_then(|v| v.as_str())
            .unwrap_or("G")
            .to_string();
        out.push((name, links));
    }
    match doc.get("graphs") {
        Some(toml::Value::Table(named)) => {
            for (name, graph) in named {
                if let Some(links) = edges(graph) {
                    out.push((name.clone(), links));
                }
            }
        }
        Some(toml::Value::Array(list)) => {
            for (k, graph) in list.iter().enumerate() {
                if let Some(links) = edges(graph) {
                    let name = graph
                        .get("name")
                        .and_then(|v| v.as_str())
                        .map_or_else(|| format!("G{}", k + 1), str::to_string);
                    out.push((name, links));
                }
            }
        }
        _ => {}
    }
    out
}

/// Looks for the true `m` and `I` of the plant in any table but `[law]` (whose
/// nominal values are what the controller believes, not the truth).
fn plant_truth(doc: &toml::Table) -> Option<(Option<f64>, Option<f64>)> {
    fn search(table: &toml::Table, depth: usize) -> Option<(Option<f64>, Option<f64>)> {
        let get = |keys: &[&str]| keys.iter().find_map(|k| table.get(*k).and_then(number));
        let m = get(&["m", "mass"]);
        let i = get(&["inertia", "I", "i"]);
        if m.is_some() || i.is_some() {
            return Some((m, i));
        }
        if depth == 0 {
            return None;
        }
        table
            .iter()
            .filter(|(k, _)| k.as_str() != "law")
            .filter_map(|(_, v)| v.as_table())
            .find_map(|t| search(t, depth - 1))
    }
    let mut top = doc.clone();
    top.remove("law");
    search(&top, 3)
}

/// Everything a report reads from one run folder.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    pub trajectory: Trajectory,
    pub events: Vec<Event>,
    pub summary: Summary,
    pub scenario: Option<ScenarioInfo>,
    /// The percentile distributions of a realtime run (`latency.json`).
    pub latency: Option<super::latency::Latency>,
    /// What was missing, for the report page.
    pub notes: Vec<String>,
}

impl Run {
    pub fn load(dir: &Path) -> Result<Run> {
        if !dir.is_dir() {
            bail!("run folder {} does not exist", dir.display());
        }
        // Either format; the CSV if a folder has both.
        let path = trajectory_path(dir);
        let trajectory = Trajectory::load(&path)?;
        let mut notes = Vec::new();
        if let Some(why) = &trajectory.incomplete {
            notes.push(format!("{} is incomplete: {why}", path.display()));
        }
        let events_path = dir.join(EVENTS);
        let events = if events_path.exists() {
            load_events(&events_path)?
        } else {
            notes.push("events.csv is missing: no topology timeline or event marks".into());
            Vec::new()
        };
        let summary_path = dir.join(SUMMARY);
        let summary = if summary_path.exists() {
            Summary::load(&summary_path)?
        } else {
            notes.push("summary.json is missing: no tolerances, convergence time or table".into());
            Summary::default()
        };
        let scenario_path = dir.join(SCENARIO);
        let scenario = if scenario_path.exists() {
            let info = ScenarioInfo::load(&scenario_path)?;
            if let Some(why) = &info.resolve_error {
                notes.push(format!(
                    "scenario.toml did not resolve ({why}); formation and graphs were read \
                     from the TOML directly"
                ));
            }
            Some(info)
        } else {
            notes.push("scenario.toml is missing: no formation or graph figure".into());
            None
        };
        let latency = super::latency::load(dir)?;
        Ok(Run {
            dir: dir.to_path_buf(),
            trajectory,
            events,
            summary,
            scenario,
            latency,
            notes,
        })
    }

    /// The scenario's name, for titles.
    pub fn scenario_name(&self) -> String {
        self.summary
            .scenario()
            .or_else(|| self.scenario.as_ref().and_then(|s| s.name.clone()))
            .or_else(|| {
                self.dir
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
            })
            .unwrap_or_else(|| "run".to_string())
    }

    /// The law, for titles.
    pub fn law_name(&self) -> String {
        self.summary
            .law()
            .or_else(|| self.scenario.as_ref().and_then(|s| s.law_kind.clone()))
            .unwrap_or_else(|| "unknown".to_string())
    }

    pub fn thesis(&self) -> Option<String> {
        self.summary
            .text("thesis")
            .or_else(|| self.scenario.as_ref().and_then(|s| s.thesis.clone()))
    }

    /// The end of the run: the summary's duration, else the last recorded time.
    pub fn end_time(&self) -> f64 {
        let (_, last) = self.trajectory.time_span();
        self.summary
            .duration()
            .filter(|d| d.is_finite() && *d > 0.0)
            .map_or(last, |d| d.max(last))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn models_are_told_by_the_header() {
        let cols = |s: &str| s.split(',').map(str::to_string).collect::<Vec<_>>();
        let uni = "x,y,theta,v,w,x_ref,y_ref,theta_ref,position_error,heading_error,d1";
        assert_eq!(
            ModelKind::from_columns(&cols(uni)).unwrap(),
            ModelKind::Unicycle
        );
        let dynu = "x,y,theta,v,w,tau1,tau2,x_ref,y_ref,theta_ref,position_error,heading_error";
        assert_eq!(
            ModelKind::from_columns(&cols(dynu)).unwrap(),
            ModelKind::DynamicUnicycle
        );
        let si = "state,u,reference,position_error,heading_error";
        assert_eq!(
            ModelKind::from_columns(&cols(si)).unwrap(),
            ModelKind::SingleIntegrator
        );
        let di = "state,d,u,reference,d_ref,position_error,heading_error";
        assert_eq!(
            ModelKind::from_columns(&cols(di)).unwrap(),
            ModelKind::DoubleIntegrator
        );
        let err = ModelKind::from_columns(&cols("x,y,theta,v"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("x_ref"), "{err}");
    }

    #[test]
    fn trajectory_rows_split_by_vehicle_with_extras() {
        let text = "tick,t,vehicle,state,u,reference,position_error,heading_error,zeta1\n\
                    0,0,0,0,0,0,0,0,0\n0,0,1,1.5,-1,0,1.5,0,0.25\n\
                    1,0.001,0,0.001,0,0.001,0,0,0\n1,0.001,1,1.49,-1,0.001,1.489,0,NaN\n";
        let t = Trajectory::parse(text.as_bytes()).unwrap();
        assert_eq!(t.extras, vec!["zeta1"]);
        assert_eq!(t.follower_count(), 1);
        let track = &t.tracks[&1];
        assert_eq!(track.tick, vec![0, 1]);
        assert_eq!(track.values[t.column("state").unwrap()], vec![1.5, 1.49]);
        assert!(track.values[t.column("zeta1").unwrap()][1].is_nan());
        assert!(t.leader().is_some());
    }

    #[test]
    fn malformed_rows_name_the_line() {
        let text = "tick,t,vehicle,state,u,reference,position_error,heading_error\n\
                    0,0,1,1,0,0,1,0\n1,0.1,1,1,0,0\n";
        let err = Trajectory::parse(text.as_bytes()).unwrap_err().to_string();
        assert!(err.contains("line 3"), "{err}");
    }

    #[test]
    fn events_and_links_parse() {
        let e = parse_events(
            "tick,t,kind,detail\n5,0.005,switch,graph=G2 spanning_tree=true\n7,0.007,fault,a,b\n"
                .as_bytes(),
        )
        .unwrap();
        assert_eq!(e[0].detail_value("graph"), Some("G2"));
        assert_eq!(e[0].detail_value("spanning_tree"), Some("true"));
        assert_eq!(e[1].detail, "a,b");
        assert_eq!(
            parse_link(" 2 <- 1 : 0.5").unwrap(),
            Link {
                receiver: 2,
                sender: 1,
                weight: 0.5
            }
        );
        assert!(parse_link("2-1").is_err());
    }

    #[test]
    fn summary_tolerates_missing_and_extra_fields() {
        let s = Summary {
            json: serde_json::json!({"scenario": "x", "convergence_time_s": null,
                                     "final": {"max_position_error": 0.5}, "new": [1, 2]}),
        };
        assert_eq!(s.scenario().as_deref(), Some("x"));
        assert_eq!(s.convergence_time(), None);
        assert_eq!(s.tolerance(), None);
        let rows = s.rows();
        assert!(rows.contains(&("final.max_position_error".into(), "0.5".into())));
        assert!(rows.contains(&("new".into(), "[1,2]".into())));
    }
}
