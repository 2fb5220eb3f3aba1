//! The echo side of `cohort bench latency`, run by the binary `cohort-bench-peer`: it
//! receives each message and sends the same bytes straight back, over the one transport
//! and payload it was started for, until the measuring process says stop.
//!
//! The measuring process starts one peer per transport x payload, passes its own pid
//! (the peer dies with it) and a fresh run id (the peer's iceoryx2 domain and services),
//! and joins it by pid at the end.

use std::io::ErrorKind;
use std::net::UdpSocket;
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use cohort_ipc_schema::{SensorSample, Topology};

use super::sockets::{Pace, read_full, recv_datagrams, send_datagrams, write_full};
use super::wire::{
    Blob, Message, PEER_WAKE, Payload, PollMode, READY, SELF_WAKE, STOP, Transport, bytes_of,
    echo_service, ping_service,
};
use cohort_ipc::wait::WaitError;
use cohort_ipc::{IpcError, Run, WaitStrategy, Waiter};
use cohort_ipc_schema::graph::STEP_BUFFER;
use cohort_os::signals;

/// How often a blocking peer looks at its stop flag while no message comes.
const SLICE: Duration = Duration::from_millis(200);

/// What the peer is to echo, and where. Set by `cohort bench latency`.
#[derive(clap::Args, Debug, Clone)]
pub struct PeerArgs {
    /// The transport to echo on.
    #[arg(long, value_enum)]
    pub transport: Transport,
    /// The payload to echo (fixes the message size).
    #[arg(long, value_enum)]
    pub payload: Payload,
    /// How the polled transports wait between polls.
    #[arg(long, value_enum, default_value_t = PollMode::Yield)]
    pub poll: PollMode,
    /// iceoryx2 rows: the run to join (its domain cohort_<RUN_ID>_ and services under
    /// cohort/<RUN_ID>/).
    #[arg(long, value_name = "RUN_ID")]
    pub run_id: Option<String>,
    /// UDS rows: the socket path the measuring process listens on.
    #[arg(long, value_name = "PATH")]
    pub uds: Option<PathBuf>,
    /// UDP rows: the port on 127.0.0.1 the measuring process listens on.
    #[arg(long, value_name = "PORT")]
    pub udp_port: Option<u16>,
    /// Process id of the measuring process: exit when it dies.
    #[arg(long, value_name = "PID")]
    pub parent_pid: Option<u32>,
    /// Pin this process to this CPU [default: not pinned].
    #[arg(long, value_name = "CPU")]
    pub cpu: Option<usize>,
}

/// Runs the peer until the measuring process sends its stop.
pub fn run(args: &PeerArgs) -> Result<()> {
    signals::install();
    if args.parent_pid.is_some() && !signals::die_with_parent(args.parent_pid) {
        bail!(
            "the measuring process (pid {:?}) is already gone",
            args.parent_pid
        );
    }
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
    if let Some(cpu) = args.cpu {
        super::affinity::set(cpu)?;
    }
    match args.transport {
        Transport::IoxPoll | Transport::IoxEvent => match args.payload {
            Payload::Sensor => echo_iceoryx::<SensorSample>(args),
            Payload::Topology => echo_iceoryx::<Topology>(args),
            Payload::Blob64k => echo_iceoryx::<Blob>(args),
        },
        Transport::Uds | Transport::UdsPoll => echo_uds(args),
        Transport::Udp | Transport::UdpPoll => echo_udp(args),
    }
}

fn strategy(args: &PeerArgs) -> WaitStrategy {
    match args.transport {
        Transport::IoxEvent => WaitStrategy::Block,
        _ => args.poll.strategy(),
    }
}

fn echo_iceoryx<T: Message>(args: &PeerArgs) -> Result<()> {
    let run_id = args
        .run_id
        .as_deref()
        .context("--run-id is required for iceoryx2")?;
    let run = Run::join(run_id, "bench-peer", 1)?;
    let ping_name = ping_service(run_id, args.payload);
    let echo_name = echo_service(run_id);
    let ping = run.subscriber_named::<T>(&ping_name, run.limits(T::LIKE), STEP_BUFFER)?;
    let echo = run.publisher_named::<T>(&echo_name, run.limits(T::LIKE))?;
    let wake = run.wake_of(&SELF_WAKE.wake())?;
    let mut waiter = Waiter::new(&run, PEER_WAKE, strategy(args))?;

    // Every port is up: tell the measuring process, which waits for nothing else.
    let mut ready = T::prototype();
    ready.set_seq(READY);
    echo.send_copy(ready)
        .map_err(|e| anyhow::anyhow!("sending on {echo_name}: {e:?}"))?;
    wake.notify();

    let what = || format!("a message on {ping_name}");
    loop {
        let polled = waiter.wait(&what, || {
            ping.receive().map_err(|e| IpcError::Iceoryx {
                what: "receiving on",
                service: ping_name.clone(),
                detail: format!("{e:?}"),
            })
        });
        let sample = match polled {
            Ok(sample) => sample,
            // SIGTERM (the measuring process died or gave up): leave through the normal
            // exit path, so iceoryx2 removes this process's ports.
            Err(WaitError::Stopped) => return Ok(()),
            Err(e) => return Err(e.into()),
        };
        if sample.seq() == STOP {
            return Ok(());
        }
        // An echo is a new message: copy the bytes into a fresh loan, as any producer
        // writes its message (iceoryx2 cannot re-publish a received sample).
        echo.loan_uninit()
            .map_err(|e| anyhow::anyhow!("loaning on {echo_name}: {e:?}"))?
            .write_payload(*sample)
            .send()
            .map_err(|e| anyhow::anyhow!("sending on {echo_name}: {e:?}"))?;
        wake.notify();
    }
}

fn pace(args: &PeerArgs) -> Pace {
    Pace {
        poll: args.transport.polls_socket().then_some(args.poll),
        patience: None,
    }
}

fn echo_uds(args: &PeerArgs) -> Result<()> {
    let path = args
        .uds
        .as_ref()
        .context("--uds is required for the UDS rows")?;
    let mut stream =
        UnixStream::connect(path).with_context(|| format!("connecting to {}", path.display()))?;
    let pace = pace(args);
    if pace.poll.is_some() {
        stream.set_nonblocking(true)?;
    } else {
        stream.set_read_timeout(Some(SLICE))?;
    }
    let mut buf = vec![0u8; args.payload.bytes()];
    loop {
        match read_full(&mut stream, &mut buf, pace) {
            Ok(true) => {}
            // The measuring process closed the stream: the stop.
            Ok(false) => return Ok(()),
            Err(e) if e.kind() == ErrorKind::Interrupted => return Ok(()),
            Err(e) => return Err(e).context("reading from the UDS"),
        }
        write_full(&mut stream, &buf, pace).context("writing to the UDS")?;
    }
}

fn echo_udp(args: &PeerArgs) -> Result<()> {
    let port = args
        .udp_port
        .context("--udp-port is required for the UDP rows")?;
    let socket = UdpSocket::bind("127.0.0.1:0").context("binding a UDP socket")?;
    socket
        .connect(("127.0.0.1", port))
        .with_context(|| format!("connecting to 127.0.0.1:{port}"))?;
    let pace = pace(args);
    // The hello tells the measuring process our address; sent before the socket is made
    // non-blocking, so it cannot be refused for a full buffer.
    socket.send(&bytes_of(&SensorSample::prototype()))?;
    if pace.poll.is_some() {
        socket.set_nonblocking(true)?;
    } else {
        socket.set_read_timeout(Some(SLICE))?;
    }
    let mut buf = vec![0u8; args.payload.bytes()];
    loop {
        match recv_datagrams(&socket, &mut buf, pace) {
            Ok(true) => {}
            Ok(false) => return Ok(()),
            Err(e) if e.kind() == ErrorKind::Interrupted => return Ok(()),
            Err(e) => return Err(e).context("receiving UDP"),
        }
        send_datagrams(&socket, &buf, pace).context("sending UDP")?;
    }
}
