//! Moving a whole message over a socket, blocking or polled, with a stop check and an
//! optional patience, for both sides of the socket rows of `cohort bench latency`.
//!
//! A blocking side sets a read timeout on its socket: the measuring side uses its patience
//! (a timeout is then a lost peer), the peer a short slice so that it sees a stop signal.
//! Neither costs anything while messages flow.

use std::io::{self, ErrorKind, Read, Write};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

use super::wire::{PollMode, UDP_CHUNK};
use cohort_os::signals;

/// How a side waits when its socket has nothing (yet).
#[derive(Debug, Clone, Copy)]
pub struct Pace {
    /// `Some`: the socket is non-blocking and polled; `None`: it blocks with a timeout.
    pub poll: Option<PollMode>,
    /// Give up after this long without progress (the measuring side).
    pub patience: Option<Duration>,
}

impl Pace {
    /// Called when a read or write could not proceed: errors out on a stop request or
    /// when patience ran out, else waits per the poll mode.
    fn idle(&self, since: &mut Option<Instant>) -> io::Result<()> {
        if signals::stop_requested() {
            return Err(io::Error::new(
                ErrorKind::Interrupted,
                "stopped by a signal",
            ));
        }
        if let Some(patience) = self.patience {
            // A blocking socket only times out once its read timeout (the patience) passed.
            let waited = match self.poll {
                None => patience,
                Some(_) => since.get_or_insert_with(Instant::now).elapsed(),
            };
            if waited >= patience {
                return Err(io::Error::new(
                    ErrorKind::TimedOut,
                    format!("no answer from the peer within {patience:?}"),
                ));
            }
        }
        if let Some(mode) = self.poll {
            mode.pause();
        }
        Ok(())
    }
}

fn retry(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
    )
}

/// Reads exactly `buf.len()` bytes. `Ok(false)`: the stream ended before the first byte
/// (the other side closed it: the stop).
pub fn read_full(r: &mut impl Read, buf: &mut [u8], pace: Pace) -> io::Result<bool> {
    let mut done = 0;
    let mut since = None;
    while done < buf.len() {
        match r.read(&mut buf[done..]) {
            Ok(0) if done == 0 => return Ok(false),
            Ok(0) => {
                return Err(io::Error::new(
                    ErrorKind::UnexpectedEof,
                    format!("the stream ended after {done} of {} bytes", buf.len()),
                ));
            }
            Ok(n) => done += n,
            Err(e) if retry(&e) => pace.idle(&mut since)?,
            Err(e) => return Err(e),
        }
    }
    Ok(true)
}

/// Writes all of `buf`.
pub fn write_full(w: &mut impl Write, buf: &[u8], pace: Pace) -> io::Result<()> {
    let mut done = 0;
    let mut since = None;
    while done < buf.len() {
        match w.write(&buf[done..]) {
            Ok(0) => {
                return Err(io::Error::new(
                    ErrorKind::WriteZero,
                    "the socket took 0 bytes",
                ));
            }
            Ok(n) => done += n,
            Err(e) if retry(&e) => pace.idle(&mut since)?,
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Sends a message as datagrams of at most [`UDP_CHUNK`] bytes on a connected socket.
pub fn send_datagrams(socket: &UdpSocket, buf: &[u8], pace: Pace) -> io::Result<()> {
    for chunk in buf.chunks(UDP_CHUNK) {
        let mut since = None;
        loop {
            match socket.send(chunk) {
                Ok(n) if n == chunk.len() => break,
                Ok(n) => {
                    return Err(io::Error::other(format!(
                        "sent {n} of {} bytes of a datagram",
                        chunk.len()
                    )));
                }
                Err(e) if retry(&e) => pace.idle(&mut since)?,
                Err(e) => return Err(e),
            }
        }
    }
    Ok(())
}

/// Receives a message sent by [`send_datagrams`]. `Ok(false)`: an empty datagram came
/// first (the stop).
pub fn recv_datagrams(socket: &UdpSocket, buf: &mut [u8], pace: Pace) -> io::Result<bool> {
    let mut done = 0;
    while done < buf.len() {
        let want = UDP_CHUNK.min(buf.len() - done);
        let mut since = None;
        let got = loop {
            // Both sides send fixed-size chunks, so a datagram always fits its slice.
            match socket.recv(&mut buf[done..done + want]) {
                Ok(n) => break n,
                Err(e) if retry(&e) => pace.idle(&mut since)?,
                Err(e) => return Err(e),
            }
        };
        if got == 0 && done == 0 {
            return Ok(false);
        }
        if got != want {
            return Err(io::Error::other(format!(
                "a datagram of {got} bytes where {want} were expected"
            )));
        }
        done += got;
    }
    Ok(true)
}
