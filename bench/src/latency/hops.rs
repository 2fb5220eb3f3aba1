//! The transports' ends of the ping-pong, each a [`Hop`]: iceoryx2 through cohort's own
//! ports and wait strategies, a Unix domain socket, and UDP on 127.0.0.1. Each connects
//! to its peer first (the peer's READY, its connection, its hello), so that the timed
//! round trips measure the transport alone.

use std::net::UdpSocket;
use std::os::unix::net::{UnixListener, UnixStream};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use cohort_ipc::{IpcError, Pub, Run, Sub, Waiter, Wake};
use cohort_ipc_schema::graph::STEP_BUFFER;
use cohort_launcher::launch::describe_status;
use cohort_os::signals;

use super::PATIENCE;
use super::cell::{Cell, Hop, PeerProcess};
use crate::sockets::{Pace, read_full, recv_datagrams, send_datagrams, write_full};
use crate::wire::{
    Message, PEER_WAKE, READY, SELF_WAKE, STOP, echo_service, ping_service, seq_of_bytes,
    set_seq_bytes,
};

fn iox(what: &'static str, service: &str, e: &dyn std::fmt::Debug) -> IpcError {
    IpcError::Iceoryx {
        what,
        service: service.to_string(),
        detail: format!("{e:?}"),
    }
}

/// Whether the peer echoed message `seq`.
fn echoed(got: u64, seq: u64) -> Result<()> {
    if got != seq {
        bail!("the peer echoed sequence number {got} for {seq}");
    }
    Ok(())
}

/// iceoryx2: this side publishes the ping and subscribes to the echo; the receiver reads
/// the message in place (zero copy).
pub(super) struct IoxHop<T: Message> {
    // Dropped in this order: the waiter and the ports before their run.
    waiter: Waiter,
    wake: Wake,
    echo: Sub<T>,
    ping: Pub<T>,
    _run: Run,
    msg: T,
    ping_name: String,
    echo_name: String,
}

impl<T: Message> IoxHop<T> {
    /// Creates the ports, starts the peer and waits for its READY.
    pub(super) fn connect(cell: &Cell) -> Result<(Self, PeerProcess)> {
        let run_id = cell.run_id.as_str();
        let ping_name = ping_service(run_id, cell.payload);
        let echo_name = echo_service(run_id);
        // Ports before the peer: its publisher then connects to our subscriber at once.
        let run = Run::join(run_id, "bench", 1)?;
        let ping = run.publisher_named::<T>(&ping_name, run.limits(T::LIKE))?;
        let echo = run.subscriber_named::<T>(&echo_name, run.limits(T::LIKE), STEP_BUFFER)?;
        let wake = run.wake_of(&PEER_WAKE.wake())?;
        let mut waiter = Waiter::new(&run, SELF_WAKE, cell.strategy())?.with_patience(PATIENCE);
        let mut peer = cell.spawn_peer(&["--run-id".into(), run_id.into()])?;

        // The peer's READY: its subscriber exists, so our first message reaches it.
        let what = || format!("the peer on {echo_name}");
        let ready = waiter.wait(&what, || {
            if let Some(status) = peer.exited() {
                return Ok(Some(Err(status)));
            }
            match echo.receive() {
                Ok(Some(sample)) => Ok(Some(Ok(sample.seq()))),
                Ok(None) => Ok(None),
                Err(e) => Err(iox("receiving on", &echo_name, &e)),
            }
        });
        match ready? {
            Ok(READY) => {}
            Ok(seq) => bail!("the peer's first message has sequence number {seq}, not READY"),
            Err(status) => bail!("the peer {} before it was ready", describe_status(status)),
        }
        let hop = IoxHop {
            waiter,
            wake,
            echo,
            ping,
            _run: run,
            msg: T::prototype(),
            ping_name,
            echo_name,
        };
        Ok((hop, peer))
    }
}

impl<T: Message> Hop for IoxHop<T> {
    fn round_trip(&mut self, seq: u64) -> Result<()> {
        self.msg.set_seq(seq);
        self.ping
            .send_copy(self.msg)
            .map_err(|e| iox("sending on", &self.ping_name, &e))?;
        self.wake.notify();
        let echo_name = &self.echo_name;
        let what = || format!("the peer on {echo_name}");
        let echo = &self.echo;
        let sample = self.waiter.wait(&what, || {
            echo.receive()
                .map_err(|e| iox("receiving on", echo_name, &e))
        })?;
        // Read in place: zero copy.
        echoed(sample.seq(), seq)
    }

    /// A message with sequence number [`STOP`].
    fn stop(&mut self) -> Result<()> {
        self.msg.set_seq(STOP);
        self.ping
            .send_copy(self.msg)
            .map_err(|e| iox("sending on", &self.ping_name, &e))?;
        self.wake.notify();
        Ok(())
    }
}

/// A Unix domain socket: the bytes go into and out of the kernel on each hop.
pub(super) struct UdsHop {
    /// `None` once closed: closing the stream is the stop.
    stream: Option<UnixStream>,
    pace: Pace,
    out: Vec<u8>,
    back: Vec<u8>,
}

impl UdsHop {
    /// Listens in the cell's scratch folder, starts the peer and accepts its connection.
    pub(super) fn connect(cell: &Cell) -> Result<(Self, PeerProcess)> {
        let path = cell.scratch.join(format!("{}.sock", cell.run_id));
        let _ = std::fs::remove_file(&path);
        let listener =
            UnixListener::bind(&path).with_context(|| format!("binding {}", path.display()))?;
        // Accept without blocking, so a peer that dies at start-up is noticed.
        listener.set_nonblocking(true)?;
        let mut peer = cell.spawn_peer(&["--uds".into(), path.clone().into()])?;
        let started = Instant::now();
        let accepted = loop {
            match listener.accept() {
                Ok((stream, _)) => break stream,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(e) => return Err(e).context("accepting the peer"),
            }
            if let Some(status) = peer.exited() {
                bail!("the peer {} before it connected", describe_status(status));
            }
            if started.elapsed() > PATIENCE || signals::stop_requested() {
                bail!("the peer did not connect within {PATIENCE:?}");
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        drop(listener);
        let _ = std::fs::remove_file(&path);
        let stream = accepted;
        let pace = cell.socket_pace();
        if pace.poll.is_some() {
            stream.set_nonblocking(true)?;
        } else {
            stream.set_nonblocking(false)?;
            stream.set_read_timeout(Some(PATIENCE))?;
        }
        let out = cell.image();
        let back = vec![0u8; out.len()];
        let hop = UdsHop {
            stream: Some(stream),
            pace,
            out,
            back,
        };
        Ok((hop, peer))
    }
}

impl Hop for UdsHop {
    fn round_trip(&mut self, seq: u64) -> Result<()> {
        let Some(stream) = self.stream.as_mut() else {
            bail!("the UDS is closed");
        };
        set_seq_bytes(&mut self.out, seq);
        write_full(stream, &self.out, self.pace).context("writing to the UDS")?;
        if !read_full(stream, &mut self.back, self.pace).context("reading from the UDS")? {
            bail!("the peer closed the UDS");
        }
        echoed(seq_of_bytes(&self.back), seq)
    }

    /// Closing the stream is the stop.
    fn stop(&mut self) -> Result<()> {
        drop(self.stream.take());
        Ok(())
    }
}

/// UDP on 127.0.0.1: a message larger than a datagram goes as several.
pub(super) struct UdpHop {
    socket: UdpSocket,
    pace: Pace,
    out: Vec<u8>,
    back: Vec<u8>,
}

impl UdpHop {
    /// Binds a port, starts the peer and connects to the address of its hello.
    pub(super) fn connect(cell: &Cell) -> Result<(Self, PeerProcess)> {
        let socket = UdpSocket::bind("127.0.0.1:0").context("binding a UDP socket")?;
        let port = socket.local_addr()?.port();
        let mut peer = cell.spawn_peer(&["--udp-port".into(), port.to_string().into()])?;
        // The peer's hello gives its address.
        socket.set_read_timeout(Some(Duration::from_millis(10)))?;
        let started = Instant::now();
        let mut hello = [0u8; 128];
        let from = loop {
            match socket.recv_from(&mut hello) {
                Ok((_, from)) => break from,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(e).context("waiting for the peer's hello"),
            }
            if let Some(status) = peer.exited() {
                bail!("the peer {} before it said hello", describe_status(status));
            }
            if started.elapsed() > PATIENCE || signals::stop_requested() {
                bail!("no hello from the peer within {PATIENCE:?}");
            }
        };
        socket.connect(from).context("connecting to the peer")?;
        let pace = cell.socket_pace();
        if pace.poll.is_some() {
            socket.set_nonblocking(true)?;
        } else {
            socket.set_read_timeout(Some(PATIENCE))?;
        }
        let out = cell.image();
        let back = vec![0u8; out.len()];
        let hop = UdpHop {
            socket,
            pace,
            out,
            back,
        };
        Ok((hop, peer))
    }
}

impl Hop for UdpHop {
    fn round_trip(&mut self, seq: u64) -> Result<()> {
        set_seq_bytes(&mut self.out, seq);
        send_datagrams(&self.socket, &self.out, self.pace).context("sending UDP")?;
        if !recv_datagrams(&self.socket, &mut self.back, self.pace).context("receiving UDP")? {
            bail!("the peer sent an empty datagram");
        }
        echoed(seq_of_bytes(&self.back), seq)
    }

    /// An empty datagram is the stop.
    fn stop(&mut self) -> Result<()> {
        self.socket.send(&[]).context("sending the stop")?;
        Ok(())
    }
}
