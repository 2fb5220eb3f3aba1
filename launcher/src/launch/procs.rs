//! The launcher's children: spawning one, reading its output, stopping it.
//!
//! A child's stdout and stderr go to a pipe that a thread of the launcher reads line by
//! line into `logs/<role>.log`, keeping the last lines in memory. So a child never
//! writes to the disk itself (a full disk cannot make it fail or lose its last words),
//! the launcher can always show what a failed child said, and it sees the watchdog's
//! reports (`cohort-wait:` lines) the moment they are written. Only the pids this
//! launcher spawned are ever signalled.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use cohort_ipc::watchdog::WAIT_REPORT;

/// How many lines of a child's output the launcher keeps in memory.
const TAIL_LINES: usize = 40;

/// What the launcher remembers of a child's output.
#[derive(Debug, Default)]
pub struct Tail {
    pub lines: VecDeque<String>,
    /// The child's latest watchdog report, until it reports it resumed.
    pub waiting: Option<String>,
    /// The first failure to write its log file.
    pub log_error: Option<String>,
}

/// One spawned child.
pub struct Proc {
    pub role: String,
    pub index: usize,
    child: Child,
    pub log: PathBuf,
    tail: Arc<Mutex<Tail>>,
    pump: Option<JoinHandle<()>>,
    pub status: Option<ExitStatus>,
    /// We asked it to stop; its exit status is then not a failure.
    pub stopped: bool,
    /// Its death was handled (an agent the run survives, or a death already reported).
    pub lost: bool,
}

impl Proc {
    /// Spawns `binary` with `args` as `role`, its output read into `log`.
    pub fn spawn(
        role: &str,
        index: usize,
        binary: &Path,
        args: &[String],
        log: PathBuf,
    ) -> anyhow::Result<Proc> {
        use std::os::unix::process::CommandExt;
        let (reader, writer) = std::io::pipe().context("creating a pipe for a child's output")?;
        let err = writer.try_clone()?;
        let child = Command::new(binary)
            .args(args)
            .stdin(Stdio::null())
            .stdout(writer)
            .stderr(err)
            // Its own process group: a Ctrl-C in the terminal reaches the launcher only,
            // which then stops the children in order.
            .process_group(0)
            .spawn()
            .with_context(|| format!("spawning {}", binary.display()))?;
        let tail = Arc::new(Mutex::new(Tail::default()));
        let pump = {
            let tail = tail.clone();
            let log = log.clone();
            std::thread::Builder::new()
                .name(format!("log-{role}"))
                .spawn(move || pump(reader, &log, &tail))
                .context("starting a log thread")?
        };
        Ok(Proc {
            role: role.to_string(),
            index,
            child,
            log,
            tail,
            pump: Some(pump),
            status: None,
            stopped: false,
            lost: false,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Polls the child; returns its status once it has exited.
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.status.is_none()
            && let Ok(Some(status)) = self.child.try_wait()
        {
            self.status = Some(status);
        }
        self.status
    }

    /// Whether it ended without being asked to, and not well.
    pub fn failed(&mut self) -> Option<ExitStatus> {
        self.poll()
            .filter(|s| !s.success() && !self.stopped && !self.lost)
    }

    pub fn terminate(&mut self) {
        if self.poll().is_none() {
            self.stopped = true;
            // SAFETY: kill(2) on the pid of a child we spawned and have not reaped yet, so
            // the pid cannot have been reused by another process.
            unsafe {
                libc::kill(self.pid() as libc::pid_t, libc::SIGTERM);
            }
        }
    }

    pub fn kill(&mut self) {
        if self.poll().is_none() {
            self.stopped = true;
            let _ = self.child.kill();
            if let Ok(status) = self.child.wait() {
                self.status = Some(status);
            }
        }
    }

    /// `agent-2 (pid 1234) was killed by signal 9 (SIGKILL)`.
    pub fn describe(&self, status: ExitStatus) -> String {
        format!(
            "{} (pid {}) {}",
            self.role,
            self.pid(),
            describe_status(status)
        )
    }

    /// The child's latest watchdog report, if it waits.
    pub fn waiting(&self) -> Option<String> {
        self.tail.lock().ok().and_then(|t| t.waiting.clone())
    }

    /// The last `n` lines it wrote, and whether its log file could not be written.
    pub fn last_lines(&mut self, n: usize) -> (String, Option<String>) {
        // Its output is complete once it has exited and the pipe is drained.
        if self.poll().is_some()
            && let Some(pump) = self.pump.take()
        {
            let _ = pump.join();
        }
        let Ok(t) = self.tail.lock() else {
            return (String::new(), None);
        };
        let from = t.lines.len().saturating_sub(n);
        let lines: Vec<&str> = t.lines.iter().skip(from).map(String::as_str).collect();
        (lines.join("\n"), t.log_error.clone())
    }
}

/// Copies a child's output into its log file and the in-memory tail, to its end.
fn pump(reader: std::io::PipeReader, log: &Path, tail: &Mutex<Tail>) {
    let mut file = match File::create(log) {
        Ok(f) => Some(f),
        Err(e) => {
            if let Ok(mut t) = tail.lock() {
                t.log_error = Some(format!("{}: {e}", log.display()));
            }
            None
        }
    };
    let mut lines = BufReader::new(reader);
    let mut line = Vec::new();
    loop {
        line.clear();
        match lines.read_until(b'\n', &mut line) {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
        if let Some(f) = &mut file
            && let Err(e) = f.write_all(&line)
        {
            if let Ok(mut t) = tail.lock() {
                t.log_error = Some(format!("{}: {e}", log.display()));
            }
            // Keep reading, so the child never blocks on a full pipe.
            file = None;
        }
        let text = String::from_utf8_lossy(&line).trim_end().to_string();
        let Ok(mut t) = tail.lock() else { return };
        if let Some(report) = text.strip_prefix(WAIT_REPORT) {
            let report = report.trim().to_string();
            t.waiting = (!report.contains(": resumed after ")).then_some(report);
        }
        if t.lines.len() == TAIL_LINES {
            t.lines.pop_front();
        }
        t.lines.push_back(text);
    }
}

/// "exited with status 1", "was killed by signal 9 (SIGKILL)".
pub fn describe_status(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    if let Some(code) = status.code() {
        format!("exited with status {code}")
    } else if let Some(signal) = status.signal() {
        format!("was killed by signal {signal} ({})", signal_name(signal))
    } else {
        format!("ended ({status})")
    }
}

/// The name of a signal, `SIGKILL`, or `signal` for one without a common name.
pub fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGHUP => "SIGHUP",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGSTOP => "SIGSTOP",
        _ => "signal",
    }
}

/// How long a stopped child may take before it is killed.
pub const TERM_GRACE: Duration = Duration::from_secs(3);
/// The recorder gets longer: it drains and flushes what it has.
pub const RECORDER_GRACE: Duration = Duration::from_secs(10);

/// Stops whatever still runs: the producers first, then the recorder, which records every
/// tick that is complete before it writes the summary.
pub fn shutdown(procs: &mut [Proc]) {
    let (recorder, producers): (Vec<&mut Proc>, Vec<&mut Proc>) =
        procs.iter_mut().partition(|p| p.role == "recorder");
    stop_group(producers, TERM_GRACE);
    stop_group(recorder, RECORDER_GRACE);
}

/// Asks every process of `group` to stop, and kills those that have not after `grace`.
pub fn stop_group(mut group: Vec<&mut Proc>, grace: Duration) {
    for p in group.iter_mut() {
        p.terminate();
    }
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline && group.iter_mut().any(|p| p.poll().is_none()) {
        std::thread::sleep(Duration::from_millis(5));
    }
    for p in group.iter_mut() {
        if p.poll().is_none() {
            tracing::warn!(
                "{} (pid {}) did not stop in {grace:?}: killing it",
                p.role,
                p.pid()
            );
            p.kill();
        }
    }
}
