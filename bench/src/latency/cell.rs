//! One transport x payload of the benchmark: the peer process, the ping-pong that times
//! the round trips over a connected [`Hop`], and the figures of the cell.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use cohort_ipc::WaitStrategy;
use cohort_ipc::domain::run_config;
use cohort_ipc::housekeeping::{cleanup_dead_nodes, remove_domain_counter};
use cohort_ipc_schema::{SensorSample, Topology, domain_prefix};
use cohort_launcher::launch::describe_status;
use hdrhistogram::Histogram;

use super::report::cdf;
use super::{CellResult, PATIENCE, PEER_EXIT, Stats, files_with_prefix};
use crate::sockets::Pace;
use crate::wire::{Blob, Message, Payload, PollMode, Transport, bytes_of};

/// What one cell measured.
pub(super) struct Measured {
    rtt: Histogram<u64>,
    peer_exit: String,
    /// (this process, the peer): the CPUs they last ran on, read right after the last
    /// round trip.
    cpus: (Option<usize>, Option<usize>),
}

/// One transport x payload.
pub(super) struct Cell<'a> {
    pub(super) transport: Transport,
    pub(super) payload: Payload,
    pub(super) samples: u64,
    pub(super) warmup: u64,
    pub(super) poll: PollMode,
    pub(super) peer: &'a Path,
    /// `--cpus`: where the peer is pinned.
    pub(super) peer_cpu: Option<usize>,
    /// This cell's own iceoryx2 run (domain `cohort_<run_id>_`).
    pub(super) run_id: String,
    /// Folder for the Unix socket.
    pub(super) scratch: &'a Path,
}

/// One transport's end of a cell's ping-pong, connected to the cell's peer.
pub(super) trait Hop {
    /// Sends message `seq` to the peer and waits for its echo.
    fn round_trip(&mut self, seq: u64) -> Result<()>;
    /// Tells the peer to stop, after the last round trip.
    fn stop(&mut self) -> Result<()>;
}

impl Cell<'_> {
    /// Times the round trips of a connected hop, then stops the peer and joins it.
    pub(super) fn measure(&self, connected: (impl Hop, PeerProcess)) -> Result<Measured> {
        // The peer is declared last, so on an error it is killed before the hop closes.
        let (mut hop, mut peer) = connected;
        let rtt = self.ping_pong(|seq| hop.round_trip(seq))?;
        let cpus = peer.cpus();
        hop.stop()?;
        let peer_exit = peer.join();
        Ok(Measured {
            rtt,
            peer_exit,
            cpus,
        })
    }

    pub(super) fn result(&self, m: Measured, wall: Duration) -> CellResult {
        CellResult {
            transport: self.transport,
            label: self.transport.label(self.poll),
            payload: self.payload,
            bytes: self.payload.bytes(),
            samples: m.rtt.len(),
            warmup: self.warmup,
            rtt_ns: Stats::of(&m.rtt, 1.0),
            one_way_ns: Stats::of(&m.rtt, 0.5),
            ratio_p50_to_iox_poll: None,
            cdf_one_way_ns: cdf(&m.rtt),
            wall_s: wall.as_secs_f64(),
            peer_exit: m.peer_exit,
            cpu: m.cpus.0,
            peer_cpu: m.cpus.1,
            note: self.note(),
        }
    }

    fn note(&self) -> Option<String> {
        let bytes = self.payload.bytes();
        match self.transport {
            Transport::Udp | Transport::UdpPoll if bytes > crate::wire::UDP_CHUNK => Some(format!(
                "{} datagrams of at most {} B each way (a UDP datagram holds at most 65507 B)",
                bytes.div_ceil(crate::wire::UDP_CHUNK),
                crate::wire::UDP_CHUNK
            )),
            _ => None,
        }
    }

    pub(super) fn strategy(&self) -> WaitStrategy {
        match self.transport {
            Transport::IoxEvent => WaitStrategy::Block,
            _ => self.poll.strategy(),
        }
    }

    /// Starts the peer for this cell with the transport's own flags.
    pub(super) fn spawn_peer(&self, extra: &[OsString]) -> Result<PeerProcess> {
        let mut cmd = Command::new(self.peer);
        cmd.arg("--transport")
            .arg(self.transport.name())
            .arg("--payload")
            .arg(self.payload.name())
            .arg("--poll")
            .arg(self.poll.name())
            .arg("--parent-pid")
            .arg(std::process::id().to_string())
            .args(extra);
        if let Some(cpu) = self.peer_cpu {
            cmd.arg("--cpu").arg(cpu.to_string());
        }
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", self.peer.display()))?;
        Ok(PeerProcess { child: Some(child) })
    }

    /// Warm-up, then `samples` timed round trips of `round(seq)`.
    fn ping_pong(&self, mut round: impl FnMut(u64) -> Result<()>) -> Result<Histogram<u64>> {
        // 1 ns to 60 s: a round trip past a minute is a hung peer, caught by the patience.
        let mut rtt = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
            .context("creating the histogram")?;
        for seq in 0..self.warmup + self.samples {
            let t0 = Instant::now();
            round(seq)?;
            let ns = t0.elapsed().as_nanos();
            if seq >= self.warmup {
                rtt.saturating_record(u64::try_from(ns).unwrap_or(u64::MAX).max(1));
            }
        }
        Ok(rtt)
    }

    /// Removes what the cell's iceoryx2 run left (dead nodes, the domain's node counter,
    /// the wake flags) and returns any of its files still present.
    pub(super) fn cleanup(&self) -> Vec<String> {
        let _ = cleanup_dead_nodes(&self.run_id);
        let mut left = match remove_domain_counter(&self.run_id) {
            Ok(files) => files.into_iter().map(|f| format!("/dev/shm/{f}")).collect(),
            Err(e) => vec![format!("(cannot check /dev/shm: {e})")],
        };
        // iceoryx2 also keeps service and node records under its root path.
        if let Ok(config) = run_config(&self.run_id) {
            let root = PathBuf::from(config.global.root_path().to_string());
            files_with_prefix(&root, &domain_prefix(&self.run_id), 3, &mut left);
        }
        left
    }

    pub(super) fn socket_pace(&self) -> Pace {
        Pace {
            poll: self.transport.polls_socket().then_some(self.poll),
            patience: Some(PATIENCE),
        }
    }

    /// The bytes of the payload's prototype message.
    pub(super) fn image(&self) -> Vec<u8> {
        match self.payload {
            Payload::Sensor => bytes_of(&SensorSample::prototype()),
            Payload::Topology => bytes_of(&Topology::prototype()),
            Payload::Blob64k => bytes_of(&Blob::prototype()),
        }
    }
}
/// The peer process of a cell; killed and reaped by pid if still running when dropped
/// (an error path), so no peer outlives its cell.
pub(super) struct PeerProcess {
    child: Option<Child>,
}

impl PeerProcess {
    /// The exit status if the peer has already ended.
    pub(super) fn exited(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// (this process, the peer): the CPUs they run on or last ran on.
    fn cpus(&self) -> (Option<usize>, Option<usize>) {
        let peer = self
            .child
            .as_ref()
            .and_then(|c| crate::affinity::last_cpu_of(c.id()));
        (crate::affinity::current_cpu(), peer)
    }

    /// Waits for the peer to exit after the stop, kills it after [`PEER_EXIT`], reaps it,
    /// and says how it ended.
    fn join(&mut self) -> String {
        let Some(mut child) = self.child.take() else {
            return "already joined".to_string();
        };
        let started = Instant::now();
        loop {
            match child.try_wait() {
                Ok(Some(status)) => return describe_status(status),
                Ok(None) if started.elapsed() < PEER_EXIT => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Ok(None) | Err(_) => break,
            }
        }
        let _ = child.kill();
        match child.wait() {
            Ok(status) => format!(
                "{} (killed: no exit within {PEER_EXIT:?})",
                describe_status(status)
            ),
            Err(e) => format!("killed, not reaped: {e}"),
        }
    }
}

impl Drop for PeerProcess {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
