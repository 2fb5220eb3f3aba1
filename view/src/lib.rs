//! `cohort view RUN_ID`: a live run of this host served over the Foxglove WebSocket
//! protocol (the official `foxglove` crate's server), so that Foxglove shows it as it
//! runs. The viewer is an observer of the run (the recorder's `observe/*` services, see
//! `ipc-schema/README.md`): it takes the newest frame at its own rate, never holds the
//! run, and may come and go while it runs. The messages are the JSON ones `cohort export
//! mcap` writes (`cohort_report::foxglove`), on the same topics, so one layout serves a
//! live run and a recorded one:
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/scene` | `foxglove.SceneUpdate` | vehicles, leader, formation references, links in force |
//! | `/errors` | `cohort.Errors` | the largest position and heading errors over the live vehicles |
//! | `/vehicle/J/error` | `cohort.Error` | vehicle J's position and heading errors |
//! | `/events` | `cohort.Event` | every row written to `events.csv` |
//! | `/status` | `cohort.Status` | tick, last tick, graph in force, vehicles alive, connectivity, whether the run ended |
//!
//! Message times are the run's simulated time, as in the MCAP file. After the run's last
//! tick the viewer says so and keeps serving the last state until it is stopped.
//!
//! With `--allow-control` it also offers Foxglove services that steer the run as
//! `cohort link` and `cohort vehicle` do (see [`control`]).

pub mod control;

use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};
use cohort_ipc::observe::Observer;
use cohort_ipc_schema::Frame;
use cohort_report::foxglove::{
    EVENT_SCHEMA, SceneVehicle, event, nanos, numbers_schema, scene, scene_schema,
};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use serde_json::{Value, json};

/// How long `--exit-at-end` keeps serving the run's end before it stops, and how long
/// it then waits for the clients to be told.
const EXIT_GRACE: Duration = Duration::from_secs(1);

/// `cohort view <RUN_ID>`.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewArgs {
    /// The run id `cohort run` printed (or gave with --run-id).
    pub run_id: String,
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
    /// Stop once the run has ended (a second after its last state went out) instead of
    /// serving its last state until stopped.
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

/// The channels of the view, each a JSON channel with its JSON Schema.
struct Channels {
    ctx: std::sync::Arc<Context>,
    scene: std::sync::Arc<RawChannel>,
    errors: std::sync::Arc<RawChannel>,
    events: std::sync::Arc<RawChannel>,
    status: std::sync::Arc<RawChannel>,
    /// Per vehicle.
    vehicles: Vec<std::sync::Arc<RawChannel>>,
}

fn channel(
    ctx: &std::sync::Arc<Context>,
    topic: &str,
    schema: &str,
    data: Vec<u8>,
) -> Result<std::sync::Arc<RawChannel>> {
    ChannelBuilder::new(topic)
        .context(ctx)
        .message_encoding("json")
        .schema(Schema::new(schema, "jsonschema", data))
        .build_raw()
        .with_context(|| format!("making the Foxglove channel {topic}"))
}

/// The JSON Schema of `cohort.Status`.
fn status_schema() -> Vec<u8> {
    json!({"title": "cohort.Status", "type": "object", "properties": {
        "t": {"type": "number"}, "tick": {"type": "integer"},
        "last_tick": {"type": "integer"}, "graph": {"type": "integer"},
        "vehicles": {"type": "integer"}, "alive": {"type": "integer"},
        "connected": {"type": "boolean"}, "ended": {"type": "boolean"}}})
    .to_string()
    .into_bytes()
}

impl Channels {
    /// The channels of a run of `m` vehicles.
    fn new(m: usize) -> Result<Channels> {
        let ctx = Context::new();
        let names = ["max_position_error".to_string(), "max_heading_error".into()];
        let error = ["position_error".to_string(), "heading_error".into()];
        let vehicles = (1..=m)
            .map(|j| {
                channel(
                    &ctx,
                    &format!("/vehicle/{j}/error"),
                    "cohort.Error",
                    numbers_schema("cohort.Error", &error),
                )
            })
            .collect::<Result<_>>()?;
        Ok(Channels {
            scene: channel(&ctx, "/scene", "foxglove.SceneUpdate", scene_schema())?,
            errors: channel(
                &ctx,
                "/errors",
                "cohort.Errors",
                numbers_schema("cohort.Errors", &names),
            )?,
            events: channel(&ctx, "/events", "cohort.Event", EVENT_SCHEMA.to_vec())?,
            status: channel(&ctx, "/status", "cohort.Status", status_schema())?,
            vehicles,
            ctx,
        })
    }

    fn log(channel: &RawChannel, t: f64, msg: &Value) {
        channel.log_with_meta(
            msg.to_string().as_bytes(),
            PartialMetadata::with_log_time(nanos(t)),
        );
    }

    /// Sends what `f` shows: the scene, the errors, the status.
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
        let mut links = Vec::new();
        for j in 0..m {
            if f.leader_links >> j & 1 == 1 {
                links.push((0, j + 1));
            }
            for i in 0..m {
                if f.links[j] >> i & 1 == 1 {
                    links.push((i + 1, j + 1));
                }
            }
        }
        Self::log(&self.scene, t, &scene(t, &vehicles, leader, &links));
        let (mut max_pos, mut max_head) = (0.0f64, 0.0f64);
        for j in (0..m).filter(|&j| alive(j)) {
            max_pos = max_pos.max(f.errors[j][0]);
            max_head = max_head.max(f.errors[j][1].abs());
        }
        Self::log(
            &self.errors,
            t,
            &json!({"t": t, "max_position_error": max_pos, "max_heading_error": max_head}),
        );
        for (j, ch) in self.vehicles.iter().enumerate().take(m) {
            Self::log(
                ch,
                t,
                &json!({"t": t, "position_error": f.errors[j][0],
                        "heading_error": f.errors[j][1]}),
            );
        }
        Self::log(
            &self.status,
            t,
            &json!({"t": t, "tick": f.header.tick, "last_tick": f.last_tick,
                    "graph": f.graph, "vehicles": m, "alive": f.alive.count_ones(),
                    "connected": f.connected == 1, "ended": ended}),
        );
    }
}

/// Serves run `args.run_id` until it is stopped (or, with `--exit-at-end`, until the
/// run's last tick has been sent).
pub fn view(args: &ViewArgs) -> Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!(
            "--rate {}: must be a positive number of frames per second",
            args.rate
        );
    }
    let (host, port) = args
        .listen
        .rsplit_once(':')
        .and_then(|(h, p)| Some((h.trim_matches(['[', ']']), p.parse::<u16>().ok()?)))
        .with_context(|| {
            format!(
                "--listen {}: give ADDR:PORT, e.g. 127.0.0.1:8765",
                args.listen
            )
        })?;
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
    let channels = Channels::new(first.vehicles as usize)?;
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
    let mut ended = first.header.tick >= first.last_tick;
    let mut ended_at = Instant::now();
    channels.frame(&first, ended);
    while !cohort_os::signals::stop_requested() {
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        next += period;
        while let Some(e) = observer.next_event()? {
            Channels::log(
                &channels.events,
                e.t,
                &event(e.t, e.tick, &e.kind, &e.detail),
            );
        }
        if ended {
            // The server drops what a client has not been sent yet when it stops: a
            // client a little behind gets the run's end first.
            if args.exit_at_end && ended_at.elapsed() > EXIT_GRACE {
                break;
            }
            continue;
        }
        if let Some(f) = observer.newest_frame()? {
            ended = f.header.tick >= f.last_tick;
            ended_at = Instant::now();
            channels.frame(&f, ended);
            if ended {
                println!(
                    "cohort view: run {} ended at tick {}",
                    args.run_id, f.header.tick
                );
            }
        }
    }
    // A client that stopped reading holds the server's goodbye (and its wait) for as long
    // as it stays: wait a little, then leave it to the end of the process.
    let stopping = server.stop();
    let (done, stopped) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        stopping.wait_blocking();
        let _ = done.send(());
    });
    let _ = stopped.recv_timeout(EXIT_GRACE);
    Ok(())
}
