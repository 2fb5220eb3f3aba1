//! `cohort export mcap`: a run folder as `run.mcap`, for Foxglove (docs/foxglove.md).
//!
//! [`stream`] makes the channels and messages for a [`Sink`]: the MCAP file here, or
//! `cohort view RUN_DIR`'s playback. Written with the `mcap` crate, JSON-encoded messages with JSON Schemas (no
//! protobuf), zstd-compressed chunks; log time = publish time = simulated time.
//! Channels:
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/scene` | `foxglove.SceneUpdate` | the 2-D scene in frame `world`: every vehicle as an arrow (heading as a quaternion about z), the leader as a larger arrow, each vehicle's formation reference as a sphere, the communication links in force as lines (sender to receiver), those of the graph in force that are down, the `[safety]` discs |
//! | `/tf` | `foxglove.FrameTransforms` | `world` to `vehicle_J` and `leader`, at the scene's rate |
//! | `/leader` | `cohort.Leader` | the leader's columns |
//! | `/vehicle/J/state` | `cohort.State` | vehicle J's state columns (and `lost`, the law's extras) |
//! | `/vehicle/J/input` | `cohort.Input` | vehicle J's applied inputs |
//! | `/vehicle/J/error` | `cohort.Error` | vehicle J's position and heading errors |
//! | `/errors` | `cohort.Errors` | the largest position and heading errors over the vehicles |
//! | `/topology` | `cohort.Topology` | the graph in force, its links in force and down, connectivity, at the start and at every change |
//! | `/events` | `cohort.Event` | every row of `events.csv` |
//! | `/status` | `cohort.Status` | tick, last tick, graph index, vehicles alive, connectivity, the end, at the scene's rate |
//!
//! Decimation: the scene at [`Rates::scene_hz`] (default 50 Hz) and the plot channels
//! at [`Rates::plot_hz`] (default 100 Hz) of simulated time, each rounded to a whole
//! number of recorded rows, the last row always included; `/topology` and `/events` are
//! every one. A plot channel's message is one recorded row, so its values are the
//! trajectory's, exactly.
//!
//! Refused ([`InvalidRun`], naming the file and line): a vehicle outside the scenario's
//! `0..=m`, and a state or reference that is not a finite number (the plant never
//! records one: JSON has no NaN, and Foxglove would draw nothing there).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::Value;

use crate::animation::{Epoch, link_epochs};
use crate::foxglove::{
    EVENT_SCHEMA, Message, SceneLinks, SceneVehicle, Status, TOPOLOGY_SCHEMA, errors, event, nanos,
    numbers, numbers_schema, scene, scene_schema, status, status_schema, topology, transforms,
    transforms_schema,
};
use crate::run::{InvalidRun, Run, Track, input_columns, trajectory_path};

/// The file `cohort export mcap` writes by default.
pub const MCAP_FILE: &str = "run.mcap";

/// How often the decimated channels are written, per second of simulated time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rates {
    pub scene_hz: f64,
    pub plot_hz: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Rates {
            scene_hz: 50.0,
            plot_hz: 100.0,
        }
    }
}

/// What [`export`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Exported {
    pub path: PathBuf,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Recorded rows between two scene messages, and between two plot messages.
    pub scene_every: usize,
    pub plot_every: usize,
}

/// Every `n`-th of `len` rows, and the last.
pub fn decimated(len: usize, every: usize) -> Vec<usize> {
    let every = every.max(1);
    let mut rows: Vec<usize> = (0..len).step_by(every).collect();
    if len > 0 && rows.last() != Some(&(len - 1)) {
        rows.push(len - 1);
    }
    rows
}

/// Rows between two messages at `hz`, for rows `row_dt` seconds apart.
fn every_for(hz: f64, row_dt: f64) -> usize {
    if hz <= 0.0 || row_dt <= 0.0 {
        return 1;
    }
    ((1.0 / hz) / row_dt).round().max(1.0) as usize
}

/// A vehicle's position in the scene: `(x, y, theta)`; scalar agents stand on the
/// line `y = j` at `x = state`, heading along x.
struct Columns {
    x: usize,
    y: Option<usize>,
    theta: Option<usize>,
    x_ref: usize,
    y_ref: Option<usize>,
}

impl Columns {
    fn of(run: &Run) -> Result<Columns> {
        let traj = &run.trajectory;
        let col = |n: &str| traj.column(n);
        if traj.model.is_scalar() {
            Ok(Columns {
                x: col("state").context("no state column")?,
                y: None,
                theta: None,
                x_ref: col("reference").context("no reference column")?,
                y_ref: None,
            })
        } else {
            Ok(Columns {
                x: col("x").context("no x column")?,
                y: col("y"),
                theta: col("theta"),
                x_ref: col("x_ref").context("no x_ref column")?,
                y_ref: col("y_ref"),
            })
        }
    }

    fn pose(&self, track: &Track, i: usize, j: usize) -> (f64, f64, f64) {
        let v = |c: Option<usize>, or: f64| c.map_or(or, |c| track.values[c][i]);
        (
            track.values[self.x][i],
            v(self.y, j as f64),
            v(self.theta, 0.0),
        )
    }

    fn reference(&self, track: &Track, i: usize, j: usize) -> (f64, f64) {
        let y = self.y_ref.map_or(j as f64, |c| track.values[c][i]);
        (track.values[self.x_ref][i], y)
    }
}

/// Which columns are a state, an input, an error.
fn split_columns(run: &Run) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let traj = &run.trajectory;
    let inputs = input_columns(traj.model);
    let errors = ["position_error", "heading_error"];
    let mut state = Vec::new();
    let mut input = Vec::new();
    let mut error = Vec::new();
    for (c, name) in traj.columns.iter().enumerate() {
        if errors.contains(&name.as_str()) {
            error.push(c);
        } else if inputs.contains(&name.as_str()) {
            input.push(c);
        } else if !name.ends_with("_ref") && name != "reference" && name != "d_ref" {
            state.push(c);
        }
    }
    (state, input, error)
}

fn object(t: f64, names: &[String], cols: &[usize], track: &Track, i: usize) -> Value {
    numbers(
        t,
        cols.iter()
            .map(|&c| (names[c].as_str(), track.values[c][i])),
    )
}

struct Out {
    writer: mcap::Writer<BufWriter<File>>,
    counts: BTreeMap<String, u64>,
    topics: BTreeMap<u16, String>,
}

impl Out {
    fn channel(&mut self, topic: &str, schema_name: &str, schema: &[u8]) -> Result<u16> {
        let schema = self.writer.add_schema(schema_name, "jsonschema", schema)?;
        let id = self
            .writer
            .add_channel(schema, topic, "json", &BTreeMap::new())?;
        self.topics.insert(id, topic.to_string());
        self.counts.insert(topic.to_string(), 0);
        Ok(id)
    }

    fn write(&mut self, channel: u16, t: f64, msg: &dyn Message) -> Result<()> {
        let topic = &self.topics[&channel];
        let n = self.counts.get_mut(topic).context("unknown channel")?;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: *n as u32,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        *n += 1;
        self.writer
            .write_to_known_channel(&header, msg.to_json().as_bytes())?;
        Ok(())
    }
}

/// Refuses what a run of cohort never records (see the module doc), naming the
/// trajectory file and the line (or, for Parquet, the tick) of the first such row.
pub fn check(run: &Run) -> Result<(), InvalidRun> {
    let traj = &run.trajectory;
    let file = trajectory_path(&run.dir);
    let file = file.display();
    let m = run
        .scenario
        .as_ref()
        .and_then(|s| s.vehicles)
        .or_else(|| run.summary.number("vehicles").map(|n| n as usize));
    if let Some(m) = m
        && let Some((&j, _)) = traj.tracks.range(m + 1..).next()
    {
        return Err(InvalidRun(format!(
            "{file}: {}: vehicle {j} is not one of the scenario's (followers 1..={m}, 0 the \
             leader)",
            traj.row_name(j, 0)
        )));
    }
    // The plant's states and the references: finite in every row the engine writes.
    let inputs = input_columns(traj.model);
    let finite: Vec<(usize, &String)> = traj
        .columns
        .iter()
        .enumerate()
        .filter(|(_, name)| {
            traj.model.base_columns().contains(&name.as_str())
                && !inputs.contains(&name.as_str())
                && !name.ends_with("_error")
        })
        .collect();
    for (&j, track) in &traj.tracks {
        for &(c, name) in &finite {
            if let Some(i) = track.values[c].iter().position(|x| !x.is_finite()) {
                return Err(InvalidRun(format!(
                    "{file}: {}: {name} = {} for vehicle {j} at tick {}: a state or \
                     reference is a finite number in every row cohort records",
                    traj.row_name(j, i),
                    track.values[c][i],
                    track.tick[i]
                )));
            }
        }
    }
    Ok(())
}

/// A channel of the stream: topic, schema name, JSON Schema.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub topic: String,
    pub schema_name: String,
    pub schema: Vec<u8>,
}

/// Where [`stream`] sends a run's channels and messages: the MCAP file, or `cohort view`
/// playing a run folder.
pub trait Sink {
    /// Declares a channel; the id [`Sink::write`] gets for it.
    fn channel(&mut self, channel: Channel) -> Result<usize>;
    /// A message of channel `id` at simulated time `t`.
    fn write(&mut self, id: usize, t: f64, msg: &dyn Message) -> Result<()>;
}

/// Recorded rows between two scene messages, and between two plot messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Every {
    pub scene: usize,
    pub plot: usize,
}

/// Every message of `run` at `rates` into `sink`, once [`check`] passes: the channels
/// first, then `/topology` and `/events` (each change, each row), then the decimated rows
/// in time order (a plot row and a scene row at the same tick both go out).
pub fn stream(run: &Run, rates: Rates, sink: &mut dyn Sink) -> Result<Every> {
    check(run)?;
    let traj = &run.trajectory;
    let (_, reference) = traj
        .tracks
        .iter()
        .next()
        .context("the trajectory has no rows")?;
    let rows = reference.len();
    let row_dt = if rows > 1 {
        (reference.t[rows - 1] - reference.t[0]) / (rows - 1) as f64
    } else {
        0.0
    };
    let every = Every {
        scene: every_for(rates.scene_hz, row_dt),
        plot: every_for(rates.plot_hz, row_dt),
    };
    let mut channel = |topic: &str, name: &str, schema: Vec<u8>| {
        sink.channel(Channel {
            topic: topic.to_string(),
            schema_name: name.to_string(),
            schema,
        })
    };
    let names = &traj.columns;
    let (state_cols, input_cols, error_cols) = split_columns(run);
    let pick = |cols: &[usize]| cols.iter().map(|&c| names[c].clone()).collect::<Vec<_>>();
    let scene_ch = channel("/scene", "foxglove.SceneUpdate", scene_schema())?;
    let tf_ch = channel("/tf", "foxglove.FrameTransforms", transforms_schema())?;
    let leader_ch = match traj.leader() {
        Some(_) => Some(channel(
            "/leader",
            "cohort.Leader",
            numbers_schema("cohort.Leader", &pick(&state_cols)),
        )?),
        None => None,
    };
    let mut per_vehicle = Vec::new();
    for (j, _) in traj.followers() {
        per_vehicle.push((
            j,
            channel(
                &format!("/vehicle/{j}/state"),
                "cohort.State",
                numbers_schema("cohort.State", &pick(&state_cols)),
            )?,
            channel(
                &format!("/vehicle/{j}/input"),
                "cohort.Input",
                numbers_schema("cohort.Input", &pick(&input_cols)),
            )?,
            channel(
                &format!("/vehicle/{j}/error"),
                "cohort.Error",
                numbers_schema("cohort.Error", &pick(&error_cols)),
            )?,
        ));
    }
    let errors_ch = channel(
        "/errors",
        "cohort.Errors",
        numbers_schema(
            "cohort.Errors",
            &["max_position_error".into(), "max_heading_error".into()],
        ),
    )?;
    let topo_ch = channel("/topology", "cohort.Topology", TOPOLOGY_SCHEMA.to_vec())?;
    let events_ch = channel("/events", "cohort.Event", EVENT_SCHEMA.to_vec())?;
    let status_ch = channel("/status", "cohort.Status", status_schema())?;

    // The links in force, and those down, from each change logged in events.csv.
    let (t0, _) = traj.time_span();
    let epochs = link_epochs(run);
    let up_down = |e: &Epoch| SceneLinks {
        up: e.links.iter().map(|&(r, s)| (s, r)).collect(),
        down: e.down.iter().map(|&(r, s)| (s, r)).collect(),
    };
    let links: Vec<SceneLinks> = epochs.iter().map(up_down).collect();
    let connected: Vec<bool> = epochs
        .iter()
        .zip(&links)
        .map(|(e, l)| crate::foxglove::connected(&l.up, &e.live))
        .collect();
    if epochs.is_empty() {
        // No scenario: the graph in force is unknown, so no link is drawn.
        sink.write(
            topo_ch,
            t0,
            &topology(t0, "", 0, &SceneLinks::default(), false),
        )?;
    }
    for ((e, l), &c) in epochs.iter().zip(&links).zip(&connected) {
        let t = e.t.max(t0);
        sink.write(topo_ch, t, &topology(t, &e.graph.0, e.graph.1, l, c))?;
    }
    for e in &run.events {
        sink.write(events_ch, e.t, &event(e.t, e.tick, &e.kind, &e.detail))?;
    }

    let cols = Columns::of(run)?;
    let safety = run.scenario.as_ref().and_then(|s| s.safety_distance);
    let last_tick = reference.tick.last().copied().unwrap_or(0);
    let plot_rows = decimated(rows, every.plot);
    let scene_rows = decimated(rows, every.scene);
    let (mut p, mut s) = (0, 0);
    let pos_col = traj.column("position_error");
    let head_col = traj.column("heading_error");
    let lost_col = traj.column(cohort_runfolder::LOST);
    let no_links = SceneLinks::default();
    while p < plot_rows.len() || s < scene_rows.len() {
        let next_p = plot_rows.get(p).copied().unwrap_or(usize::MAX);
        let next_s = scene_rows.get(s).copied().unwrap_or(usize::MAX);
        let i = next_p.min(next_s);
        let t = reference.t[i];
        if next_p == i {
            p += 1;
            if let (Some(ch), Some(leader)) = (leader_ch, traj.leader()) {
                sink.write(ch, t, &object(t, names, &state_cols, leader, i))?;
            }
            let mut live = Vec::new();
            for &(j, st, inp, err) in &per_vehicle {
                let track = &traj.tracks[&j];
                if i >= track.len() {
                    continue;
                }
                sink.write(st, t, &object(t, names, &state_cols, track, i))?;
                sink.write(inp, t, &object(t, names, &input_cols, track, i))?;
                sink.write(err, t, &object(t, names, &error_cols, track, i))?;
                let lost = lost_col.is_some_and(|c| track.values[c][i] != 0.0);
                if !lost {
                    let e = |c: Option<usize>| c.map_or(0.0, |c| track.values[c][i]);
                    live.push((e(pos_col), e(head_col)));
                }
            }
            sink.write(
                errors_ch,
                t,
                &errors(t, cohort_runfolder::worst_errors(live)),
            )?;
        }
        if next_s == i {
            s += 1;
            let k = epochs.iter().rposition(|e| e.t <= t + 1e-12);
            let (vehicles, leader) = scene_vehicles(run, &cols, i);
            let l = k.map_or(&no_links, |k| &links[k]);
            sink.write(scene_ch, t, &scene(t, &vehicles, leader, l, safety))?;
            sink.write(tf_ch, t, &transforms(t, &vehicles, leader))?;
            let st = Status {
                tick: reference.tick[i],
                last_tick,
                graph: k.map_or(0, |k| epochs[k].graph.1),
                vehicles: per_vehicle.len(),
                alive: vehicles.iter().filter(|v| !v.lost).count(),
                connected: k.is_some_and(|k| connected[k]),
                ended: i + 1 == rows,
            };
            sink.write(status_ch, t, &status(t, &st))?;
        }
    }
    Ok(every)
}

impl Sink for Out {
    fn channel(&mut self, c: Channel) -> Result<usize> {
        Ok(Out::channel(self, &c.topic, &c.schema_name, &c.schema)? as usize)
    }

    fn write(&mut self, id: usize, t: f64, msg: &dyn Message) -> Result<()> {
        Out::write(
            self,
            u16::try_from(id).context("too many channels")?,
            t,
            msg,
        )
    }
}

/// Writes `run`'s folder as MCAP to `path`, once [`check`] passes.
pub fn export(run: &Run, path: &Path, rates: Rates) -> Result<Exported> {
    check(run)?;
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(BufWriter::new(file))?;
    let mut out = Out {
        writer,
        counts: BTreeMap::new(),
        topics: BTreeMap::new(),
    };
    let every = stream(run, rates, &mut out)?;
    out.writer.finish()?;
    Ok(Exported {
        path: path.to_path_buf(),
        messages: out.counts,
        scene_every: every.scene,
        plot_every: every.plot,
    })
}

/// The vehicles of the scene at row `i`, and the leader's pose.
fn scene_vehicles(
    run: &Run,
    cols: &Columns,
    i: usize,
) -> (Vec<SceneVehicle>, Option<(f64, f64, f64)>) {
    let traj = &run.trajectory;
    let lost_col = traj.column(cohort_runfolder::LOST);
    let mut vehicles = Vec::new();
    for (j, track) in traj.followers() {
        if i >= track.len() {
            continue;
        }
        vehicles.push(SceneVehicle {
            vehicle: j,
            pose: cols.pose(track, i, j),
            reference: cols.reference(track, i, j),
            lost: lost_col.is_some_and(|c| track.values[c][i] != 0.0),
        });
    }
    let leader = traj
        .leader()
        .filter(|l| i < l.len())
        .map(|l| cols.pose(l, i, 0));
    (vehicles, leader)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_first_and_last_rows() {
        assert_eq!(decimated(10, 4), vec![0, 4, 8, 9]);
        assert_eq!(decimated(9, 4), vec![0, 4, 8]);
        assert_eq!(decimated(1, 4), vec![0]);
        assert!(decimated(0, 4).is_empty());
        assert_eq!(every_for(50.0, 0.001), 20);
        assert_eq!(every_for(50.0, 0.1), 1);
    }
}
