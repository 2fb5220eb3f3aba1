//! `cohort view RUN_DIR`: a finished run folder played back over the Foxglove WebSocket
//! protocol, with the server's `Time` and `PlaybackControl` capabilities, so that
//! Foxglove shows a time slider with play, pause, seek and speed.
//!
//! The messages are those `cohort export mcap` writes for the folder
//! (`cohort_report::mcap::stream`), on the same channels, decimated to `--rate` messages
//! per second of simulated time (at speed 1, `--rate` scenes per wall second): the scene
//! and plot channels at that rate, `/topology` and `/events` every one. They are made
//! once, when the folder is read, and sent in time order as the playback clock passes
//! their log time; a seek moves the clock, and the messages at that time go out at once,
//! playing or paused. Playback starts at the run's first tick, playing at speed 1; at
//! the end it pauses there (state `Ended`) and keeps serving, or stops with
//! `--exit-at-end`.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result};
use cohort_report::foxglove::{Message, nanos};
use cohort_report::mcap::{Channel, Rates, Sink, stream};
use cohort_report::run::Run;
use foxglove::websocket::{
    Capability, PlaybackCommand, PlaybackControlRequest, PlaybackState, PlaybackStatus,
    ServerListener,
};
use foxglove::{Context, PartialMetadata, RawChannel, WebSocketServer};

/// The channels of a run folder and its messages in time order.
struct Collected {
    ctx: Arc<Context>,
    channels: Vec<Arc<RawChannel>>,
    /// `(channel, log time in ns, JSON payload)`, in time order.
    messages: Vec<(usize, u64, String)>,
}

impl Sink for Collected {
    fn channel(&mut self, c: Channel) -> Result<usize> {
        let ch = super::channel(&self.ctx, &c.topic, &c.schema_name, c.schema)?;
        self.channels.push(ch);
        Ok(self.channels.len() - 1)
    }

    fn write(&mut self, id: usize, t: f64, msg: &dyn Message) -> Result<()> {
        self.messages.push((id, nanos(t), msg.to_json()));
        Ok(())
    }
}

/// Reads run folder `dir` and makes its messages at `rate` per second of simulated time.
fn collect(dir: &Path, rate: f64) -> Result<Collected> {
    let run = Run::load(dir).with_context(|| format!("{} is not a run folder", dir.display()))?;
    let mut out = Collected {
        ctx: Context::new(),
        channels: Vec::new(),
        messages: Vec::new(),
    };
    let rates = Rates {
        scene_hz: rate,
        plot_hz: rate,
    };
    stream(&run, rates, &mut out).with_context(|| format!("playing {}", dir.display()))?;
    // Stable: messages of one time keep the order the export writes them in.
    out.messages.sort_by_key(|m| m.1);
    Ok(out)
}

/// The playback state the clients control.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Control {
    playing: bool,
    speed: f32,
    /// A seek not yet carried out, ns.
    seek: Option<u64>,
    /// The playback clock, ns.
    now: u64,
    ended: bool,
}

impl Control {
    fn state(&self, did_seek: bool) -> PlaybackState {
        PlaybackState {
            status: if self.ended {
                PlaybackStatus::Ended
            } else if self.playing {
                PlaybackStatus::Playing
            } else {
                PlaybackStatus::Paused
            },
            current_time: self.seek.unwrap_or(self.now),
            playback_speed: self.speed,
            did_seek,
            request_id: None,
        }
    }
}

struct Listener {
    control: Mutex<Control>,
    range: (u64, u64),
}

impl ServerListener for Listener {
    fn on_playback_control_request(&self, req: PlaybackControlRequest) -> Option<PlaybackState> {
        let mut c = self.control.lock().unwrap_or_else(|p| p.into_inner());
        c.playing = req.playback_command == PlaybackCommand::Play;
        if req.playback_speed.is_finite() && req.playback_speed > 0.0 {
            c.speed = req.playback_speed;
        }
        if let Some(t) = req.seek_time {
            c.seek = Some(t.clamp(self.range.0, self.range.1));
        }
        if c.seek.is_some() || c.playing {
            c.ended = false;
        }
        Some(c.state(req.seek_time.is_some()))
    }
}

/// Serves run folder `dir` as playback until stopped (or, with `exit_at_end`, once its
/// last message has gone out).
pub fn play(dir: &Path, args: &super::ViewArgs, host: &str, port: u16) -> Result<()> {
    let Collected {
        ctx,
        channels,
        messages,
    } = collect(dir, args.rate)?;
    let range = (
        messages.first().map_or(0, |m| m.1),
        messages.last().map_or(0, |m| m.1),
    );
    let listener = Arc::new(Listener {
        control: Mutex::new(Control {
            playing: true,
            speed: 1.0,
            seek: None,
            now: range.0,
            ended: false,
        }),
        range,
    });
    cohort_os::signals::install();
    let server = WebSocketServer::new()
        .name(format!("cohort run folder {}", dir.display()))
        .context(&ctx)
        .capabilities([Capability::Time])
        .playback_time_range(range.0, range.1)
        .listener(listener.clone())
        .bind(host, port)
        .start_blocking()
        .with_context(|| format!("serving on {}", args.listen))?;
    println!(
        "cohort view: run folder {} on ws://{host}:{} (Foxglove: Open connection, Foxglove \
         WebSocket)",
        dir.display(),
        server.port()
    );
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let mut next = 0usize;
    let mut last = Instant::now();
    let mut finished: Option<Instant> = None;
    while !cohort_os::signals::stop_requested() {
        std::thread::sleep(period);
        if finished.is_some_and(|at| at.elapsed() >= super::LINGER) {
            break;
        }
        let wall = last.elapsed();
        last = Instant::now();
        let mut c = listener.control.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(t) = c.seek.take() {
            c.now = t;
            next = messages.partition_point(|m| m.1 < t);
        } else if c.playing {
            let step = wall.as_secs_f64() * f64::from(c.speed) * 1e9;
            c.now = (c.now.saturating_add(step as u64)).min(range.1);
        }
        let now = c.now;
        drop(c);
        while let Some((ch, time, msg)) = messages.get(next).filter(|m| m.1 <= now) {
            channels[*ch].log_with_meta(msg.as_bytes(), PartialMetadata::with_log_time(*time));
            next += 1;
        }
        server.broadcast_time(now);
        let mut c = listener.control.lock().unwrap_or_else(|p| p.into_inner());
        if next == messages.len() && c.seek.is_none() && !c.ended {
            c.ended = true;
            c.playing = false;
            server.broadcast_playback_state(c.state(false));
            if args.exit_at_end {
                finished = Some(Instant::now());
            }
        }
    }
    super::stop(server);
    Ok(())
}
