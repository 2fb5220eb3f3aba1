//! `cohort view RUN_ID`: a live run of this host served over the Foxglove WebSocket
//! protocol (the official `foxglove` crate's server), so that Foxglove shows it as it
//! runs; `cohort view RUN_DIR`: a finished run folder played back with a time slider
//! ([`playback`]). The viewer of a live run is an observer of the run (the recorder's
//! `observe/*` services, see `ipc-schema/README.md`): it takes the newest frame at its own
//! rate, never holds the run, and may come and go while it runs. The messages are the
//! JSON ones `cohort export mcap` writes (`cohort_report::foxglove`), on the same topics,
//! so one layout serves a live run and a recorded one:
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/scene` | `foxglove.SceneUpdate` | vehicles, leader, formation references, links in force and down, safety discs |
//! | `/tf` | `foxglove.FrameTransforms` | `world` to `vehicle_J` and `leader` |
//! | `/leader` | `cohort.Leader` | the leader's pose and velocity |
//! | `/vehicle/J/state`, `/input`, `/error` | `cohort.State`, `.Input`, `.Error` | vehicle J's state, applied input, errors |
//! | `/errors` | `cohort.Errors` | the largest position and heading errors over the live vehicles |
//! | `/topology` | `cohort.Topology` | graph in force, links in force and down, connectivity, on change |
//! | `/events` | `cohort.Event` | every row written to `events.csv` |
//! | `/status` | `cohort.Status` | tick, last tick, graph in force, vehicles alive, connectivity, whether the run ended |
//!
//! Message times are the run's simulated time, as in the MCAP file. After the run's last
//! tick the viewer says so and keeps serving the last state until it is stopped. What a
//! frame does not carry (the names of the states, the graphs, the safety distance) comes
//! from the run folder's `scenario.toml` (`--run-dir`, [`Known`]).
//!
//! With `--allow-control` it also offers Foxglove services that steer the run as
//! `cohort link` and `cohort vehicle` do (see [`control`]).

pub mod control;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};
use cohort_ipc::observe::Observer;
use cohort_ipc_schema::Frame;
use cohort_report::foxglove::{
    EVENT_SCHEMA, Message, SceneLinks, SceneVehicle, Status, TOPOLOGY_SCHEMA, errors, event, nanos,
    numbers, numbers_schema, scene, scene_schema, status, status_schema, topology, transforms,
    transforms_schema,
};
use cohort_report::run::{ModelKind, ScenarioInfo, input_columns};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};

mod playback;

/// `cohort view <RUN_ID>`.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewArgs {
    /// The run id `cohort run` printed (or gave with --run-id): a live run; or a run
    /// folder (a path to an existing folder): played back, with a time slider.
    #[arg(value_name = "RUN_ID|RUN_DIR")]
    pub run_id: String,
    /// (live run) The run's folder (its `--out`), for what the frames do not carry: the
    /// names of the states and inputs, the scenario's graphs (to draw a link down) and
    /// the safety distance.
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Address and port to serve on. The server answers anyone who can reach it: keep
    /// the default (this machine only) unless the network is yours; port 0 picks a free
    /// one (printed).
    #[arg(long, value_name = "ADDR:PORT", default_value = "127.0.0.1:8765")]
    pub listen: String,
    /// Frames per second sent to Foxglove (the newest frame each time).
    #[arg(long, value_name = "HZ", default_value_t = 30.0)]
    pub rate: f64,
    /// Seconds to wait for the run to start (the viewer may come first).
    #[arg(long, value_name = "SECONDS", default_value_t = 30.0)]
    pub wait: f64,
    /// Stop once the run has ended (a playback: once its last message has gone out),
    /// a second after the last message, instead of serving the last state until stopped.
    #[arg(long)]
    pub exit_at_end: bool,
    /// The host tag the run was started with (`cohort run --host`; only for several hosts
    /// on one machine) [default: untagged].
    #[arg(long, value_name = "TAG")]
    pub host: Option<String>,
    /// Offer the Foxglove services /link and /vehicle, which disable or enable links and
    /// disable vehicles of the run as `cohort link` and `cohort vehicle` do. Off by
    /// default: the server checks no one, so anyone who can reach the port could use them.
    #[arg(long)]
    pub allow_control: bool,
}

/// How long `--exit-at-end` keeps serving after the last message: a client that reads
/// late (its backlog still in the server's queue) gets the end before the server stops.
pub(crate) const LINGER: Duration = Duration::from_secs(1);

/// How often a live run that has ended sends its last state again.
const REPEAT: Duration = Duration::from_secs(1);

/// What the viewer knows of a live run from its folder's `scenario.toml` (`--run-dir`):
/// the model (the names of the states and inputs), the graphs (the links down) and the
/// safety distance. Without it the states are `x, y, theta`, the inputs `u1, u2`, and no
/// link is drawn down.
#[derive(Debug, Clone, Default)]
pub struct Known {
    pub scenario: Option<ScenarioInfo>,
}

impl Known {
    /// Reads `dir/scenario.toml`.
    pub fn of_dir(dir: &Path) -> Result<Known> {
        let path = dir.join(cohort_runfolder::SCENARIO);
        let info = ScenarioInfo::load(&path)?;
        Ok(Known {
            scenario: Some(info),
        })
    }

    fn model(&self) -> Option<ModelKind> {
        self.scenario.as_ref().and_then(|s| s.model)
    }

    /// The names of the states a frame's `states[j]` hold, in order.
    fn state_names(&self) -> Vec<&'static str> {
        match self.model() {
            None => vec!["x", "y", "theta"],
            Some(m) => {
                let inputs = input_columns(m);
                m.base_columns()
                    .iter()
                    .copied()
                    .filter(|c| {
                        !inputs.contains(c)
                            && !c.ends_with("_error")
                            && !c.ends_with("_ref")
                            && *c != "reference"
                    })
                    .collect()
            }
        }
    }

    /// The names of the inputs a frame's `inputs[j]` hold, in order.
    fn input_names(&self) -> Vec<&'static str> {
        self.model()
            .map_or(vec!["u1", "u2"], |m| input_columns(m).to_vec())
    }

    /// The leader's fields from its pose and velocity.
    fn leader_fields(&self, p: [f64; 3], v: [f64; 2]) -> Vec<(&'static str, f64)> {
        match self.model() {
            Some(ModelKind::SingleIntegrator) => vec![("state", p[0]), ("u", v[0])],
            Some(ModelKind::DoubleIntegrator) => vec![("state", p[0]), ("d", v[0])],
            _ => vec![
                ("x", p[0]),
                ("y", p[1]),
                ("theta", p[2]),
                ("v", v[0]),
                ("w", v[1]),
            ],
        }
    }

    /// The graph in force: its name and links `(receiver, sender)` (none if unknown).
    fn graph(&self, index: usize) -> (String, Vec<(usize, usize)>) {
        match self.scenario.as_ref().and_then(|s| s.graphs.get(index)) {
            Some((name, links)) => (
                name.clone(),
                links.iter().map(|l| (l.receiver, l.sender)).collect(),
            ),
            None => (index.to_string(), Vec::new()),
        }
    }

    fn safety(&self) -> Option<f64> {
        self.scenario.as_ref().and_then(|s| s.safety_distance)
    }
}

/// The channels of the view, each a JSON channel with its JSON Schema.
struct Channels {
    ctx: Arc<Context>,
    scene: Arc<RawChannel>,
    tf: Arc<RawChannel>,
    leader: Arc<RawChannel>,
    errors: Arc<RawChannel>,
    topology: Arc<RawChannel>,
    events: Arc<RawChannel>,
    status: Arc<RawChannel>,
    /// Per vehicle: state, input, error.
    vehicles: Vec<[Arc<RawChannel>; 3]>,
    known: Known,
    /// What `/topology` last said: graph, epoch, alive.
    topology_sent: std::cell::Cell<Option<(u32, u64, u64)>>,
}

/// A JSON channel of `ctx` with its JSON Schema.
pub(crate) fn channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema: &str,
    data: Vec<u8>,
) -> Result<Arc<RawChannel>> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(schema, "jsonschema", data))
        .build_raw()
        .with_context(|| format!("making the Foxglove channel {topic}"))
}

/// [`log`] of a message made only when a client subscribes to `channel`: a Foxglove
/// layout subscribes to a few topics, and a fleet has three channels per vehicle.
fn log_if_read<M: Message>(channel: &RawChannel, t: f64, msg: impl FnOnce() -> M) {
    if channel.has_sinks() {
        log(channel, t, &msg());
    }
}

/// Logs `msg` on `channel` at simulated time `t`.
pub(crate) fn log(channel: &RawChannel, t: f64, msg: &dyn Message) {
    channel.log_with_meta(
        msg.to_json().as_bytes(),
        PartialMetadata::with_log_time(nanos(t)),
    );
}

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

impl Channels {
    /// The channels of a run of `m` vehicles.
    fn new(m: usize, known: Known) -> Result<Channels> {
        let ctx = Context::new();
        let error = names(&["position_error", "heading_error"]);
        let state = names(&known.state_names());
        let input = names(&known.input_names());
        let vehicles = (1..=m)
            .map(|j| -> Result<[Arc<RawChannel>; 3]> {
                let ch = |what: &str, name: &str, fields: &[String]| {
                    channel(
                        &ctx,
                        &format!("/vehicle/{j}/{what}"),
                        name,
                        numbers_schema(name, fields),
                    )
                };
                Ok([
                    ch("state", "cohort.State", &state)?,
                    ch("input", "cohort.Input", &input)?,
                    ch("error", "cohort.Error", &error)?,
                ])
            })
            .collect::<Result<_>>()?;
        let leader: Vec<String> = known
            .leader_fields([0.0; 3], [0.0; 2])
            .iter()
            .map(|(n, _)| n.to_string())
            .collect();
        Ok(Channels {
            scene: channel(&ctx, "/scene", "foxglove.SceneUpdate", scene_schema())?,
            tf: channel(&ctx, "/tf", "foxglove.FrameTransforms", transforms_schema())?,
            leader: channel(
                &ctx,
                "/leader",
                "cohort.Leader",
                numbers_schema("cohort.Leader", &leader),
            )?,
            errors: channel(
                &ctx,
                "/errors",
                "cohort.Errors",
                numbers_schema(
                    "cohort.Errors",
                    &names(&["max_position_error", "max_heading_error"]),
                ),
            )?,
            topology: channel(
                &ctx,
                "/topology",
                "cohort.Topology",
                TOPOLOGY_SCHEMA.to_vec(),
            )?,
            events: channel(&ctx, "/events", "cohort.Event", EVENT_SCHEMA.to_vec())?,
            status: channel(&ctx, "/status", "cohort.Status", status_schema())?,
            vehicles,
            known,
            topology_sent: std::cell::Cell::new(None),
            ctx,
        })
    }

    /// Sends what `f` shows: the scene, the transforms, the numbers, the status, and the
    /// topology when it changed.
    fn frame(&self, f: &Frame, ended: bool) {
        let m = (f.vehicles as usize).min(self.vehicles.len());
        let t = f.header.sim_time;
        let alive = |j: usize| f.alive >> j & 1 == 1;
        let vehicles: Vec<SceneVehicle> = (0..m)
            .map(|j| SceneVehicle {
                vehicle: j + 1,
                pose: (f.states[j][0], f.states[j][1], f.states[j][2]),
                reference: (f.references[j][0], f.references[j][1]),
                lost: !alive(j),
            })
            .collect();
        let leader = Some((f.leader_pose[0], f.leader_pose[1], f.leader_pose[2]));
        let mut up = Vec::new();
        for j in 0..m {
            if f.leader_links >> j & 1 == 1 {
                up.push((0, j + 1));
            }
            for i in 0..m {
                if f.links[j] >> i & 1 == 1 {
                    up.push((i + 1, j + 1));
                }
            }
        }
        // Down: of the graph in force, between live vehicles, and not in force.
        let (graph, graph_links) = self.known.graph(f.graph as usize);
        let live = |v: usize| v == 0 || (v <= m && alive(v - 1));
        let down = graph_links
            .iter()
            .map(|&(r, s)| (s, r))
            .filter(|&(s, r)| live(s) && live(r) && !up.contains(&(s, r)))
            .collect();
        let links = SceneLinks { up, down };
        log_if_read(&self.scene, t, || {
            scene(t, &vehicles, leader, &links, self.known.safety())
        });
        log_if_read(&self.tf, t, || transforms(t, &vehicles, leader));
        log_if_read(&self.leader, t, || {
            numbers(t, self.known.leader_fields(f.leader_pose, f.leader_vel))
        });
        let state = self.known.state_names();
        let input = self.known.input_names();
        for (j, [st, inp, err]) in self.vehicles.iter().enumerate().take(m) {
            log_if_read(st, t, || numbers(t, state.iter().copied().zip(f.states[j])));
            log_if_read(inp, t, || {
                numbers(t, input.iter().copied().zip(f.inputs[j]))
            });
            log_if_read(err, t, || {
                numbers(
                    t,
                    [
                        ("position_error", f.errors[j][0]),
                        ("heading_error", f.errors[j][1]),
                    ],
                )
            });
        }
        let live_errors = (0..m).filter(|&j| alive(j));
        let worst =
            cohort_runfolder::worst_errors(live_errors.map(|j| (f.errors[j][0], f.errors[j][1])));
        log_if_read(&self.errors, t, || errors(t, worst));
        let key = (f.graph, f.epoch, f.alive);
        if self.topology_sent.get() != Some(key) {
            self.topology_sent.set(Some(key));
            log_if_read(&self.topology, t, || {
                topology(t, &graph, f.graph as usize, &links, f.connected == 1)
            });
        }
        let st = Status {
            tick: f.header.tick,
            last_tick: f.last_tick,
            graph: f.graph as usize,
            vehicles: m,
            alive: f.alive.count_ones() as usize,
            connected: f.connected == 1,
            ended,
        };
        log_if_read(&self.status, t, || status(t, &st));
    }
}

/// The host and port of a `--listen ADDR:PORT` (an IPv6 host in brackets).
pub fn listen_address(listen: &str) -> Result<(&str, u16)> {
    listen
        .rsplit_once(':')
        .and_then(|(h, p)| Some((h.trim_matches(['[', ']']), p.parse::<u16>().ok()?)))
        .filter(|(h, _)| !h.is_empty())
        .with_context(|| format!("--listen {listen}: give ADDR:PORT, e.g. 127.0.0.1:8765"))
}

/// Serves run `args.run_id` until it is stopped (or, with `--exit-at-end`, until the
/// run's last tick has been sent); a run folder is played back ([`playback`]).
pub fn view(args: &ViewArgs) -> Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!(
            "--rate {}: must be a positive number of frames per second",
            args.rate
        );
    }
    let (host, port) = listen_address(&args.listen)?;
    let folder = Path::new(&args.run_id);
    if folder.is_dir() {
        return playback::play(folder, args, host, port);
    }
    if args.run_id.contains('/') {
        bail!(
            "{}: no such run folder (a run folder is an existing folder; a run id has no '/')",
            args.run_id
        );
    }
    cohort_ipc::domain::set_host(args.host.as_deref())?;
    cohort_os::signals::install();
    let observer = Observer::open(
        &args.run_id,
        16,
        Duration::from_secs_f64(args.wait.max(0.0)),
    )?;
    // The first frame says how many vehicles there are: their channels exist from the
    // start, so that a client sees every topic in the server's first advertisement.
    let waited = Instant::now();
    let first = loop {
        if let Some(f) = observer.newest_frame()? {
            break f;
        }
        if cohort_os::signals::stop_requested() {
            return Ok(());
        }
        if waited.elapsed().as_secs_f64() > args.wait.max(1.0) {
            bail!(
                "run {} sent no frame within {:.0} s",
                args.run_id,
                args.wait
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    // Read once the run has begun: a viewer started with the run (`cohort run --live`)
    // comes before the launcher has written the folder's scenario.toml.
    let known = match &args.run_dir {
        Some(dir) => Known::of_dir(dir).with_context(|| format!("--run-dir {}", dir.display()))?,
        None => Known::default(),
    };
    let channels = Channels::new(first.vehicles as usize, known)?;
    let mut server = WebSocketServer::new()
        .name(format!("cohort run {}", args.run_id))
        .context(&channels.ctx);
    if args.allow_control {
        server = server.services(control::services(&args.run_id));
    }
    let server = server
        .bind(host, port)
        .start_blocking()
        .with_context(|| format!("serving on {}", args.listen))?;
    println!(
        "cohort view: run {} on ws://{host}:{} (Foxglove: Open connection, Foxglove WebSocket)",
        args.run_id,
        server.port()
    );
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let mut next = Instant::now();
    let ended = first.header.tick >= first.last_tick;
    channels.frame(&first, ended);
    let mut ended_at = ended.then(Instant::now);
    let mut last = first;
    // After the end the last state goes out again now and then, for a client that
    // connects (or subscribes) later: a channel keeps no message for it.
    let mut repeated = Instant::now();
    while !cohort_os::signals::stop_requested() {
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        next += period;
        while let Some(e) = observer.next_event()? {
            log(
                &channels.events,
                e.t,
                &event(e.t, e.tick, &e.kind, &e.detail),
            );
        }
        if let Some(at) = ended_at {
            if args.exit_at_end && at.elapsed() >= LINGER {
                break;
            }
            if repeated.elapsed() >= REPEAT {
                channels.topology_sent.set(None);
                channels.frame(&last, true);
                repeated = Instant::now();
            }
            continue;
        }
        if let Some(f) = observer.newest_frame()? {
            let ended = f.header.tick >= f.last_tick;
            channels.frame(&f, ended);
            if ended {
                ended_at = Some(Instant::now());
                repeated = Instant::now();
                println!(
                    "cohort view: run {} ended at tick {}",
                    args.run_id, f.header.tick
                );
            }
            last = f;
        }
    }
    stop(server);
    Ok(())
}

/// Stops `server`, waiting at most [`LINGER`] for its connections to close: the server
/// sends each client a Close frame, which waits forever on a client that stopped
/// reading with its socket full.
pub(crate) fn stop(server: foxglove::WebSocketServerHandle) {
    let handle = server.stop();
    let (done, wait) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        handle.wait_blocking();
        let _ = done.send(());
    });
    let _ = wait.recv_timeout(LINGER);
}
