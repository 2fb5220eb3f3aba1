//! Realtime scheduling: `SCHED_FIFO`, CPU affinity ([`set_affinity`], [`allowed_cpus`]) and
//! locked memory where the OS grants them. A refusal is not an error: an unprivileged user gets the normal scheduler, and
//! [`Sched`] records what was granted for the run's `latency.json`.

use serde::{Deserialize, Serialize};

/// `SCHED_FIFO` priorities of a realtime run: the plant above the controllers above the
/// leader and topology manager, the tunnel below every role. The recorder and the
/// launcher's bookkeeping stay on the normal scheduler.
pub mod priority {
    pub const PLANT: i32 = 60;
    pub const AGENT: i32 = 50;
    pub const OTHER: i32 = 40;
    pub const TUNNEL: i32 = 35;
}

/// A `--cpus` list that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--cpus {text:?}: {why}")]
pub struct BadCpus {
    pub text: String,
    pub why: String,
}

/// Parses a `--cpus` list: `0,1`, `1`, `0-3`.
pub fn parse_cpus(text: &str) -> Result<Vec<usize>, BadCpus> {
    let bad = |why: String| BadCpus {
        text: text.to_string(),
        why,
    };
    let mut out = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let number = |s: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| bad(format!("{item:?} is not a CPU number or range a-b")))
        };
        match item.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if a > b {
                    return Err(bad(format!("{item:?} is an empty range")));
                }
                out.extend(a..=b);
            }
            None => out.push(number(item)?),
        }
    }
    if out.is_empty() {
        return Err(bad("names no CPU".into()));
    }
    Ok(out)
}

/// What the OS granted a process: scheduling class, CPUs and locked memory.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Sched {
    /// Whether `SCHED_FIFO` was granted.
    pub fifo: bool,
    /// Its priority, when granted.
    pub priority: Option<i32>,
    /// Why it was not, e.g. `Operation not permitted`.
    pub fifo_error: Option<String>,
    /// The CPUs asked for (`--cpus`), if any.
    pub cpus_requested: Option<Vec<usize>>,
    /// Whether the affinity was set.
    pub cpus_granted: bool,
    pub cpus_error: Option<String>,
    /// Whether the process's memory is locked (`mlockall`), so that a page fault never
    /// stalls its loop.
    #[serde(default)]
    pub memory_locked: bool,
    #[serde(default)]
    pub memory_lock_error: Option<String>,
}

impl Sched {
    /// Asks for `SCHED_FIFO` at `priority` (when `Some`), pins to `cpus` (when given) and,
    /// with a priority, locks the process's memory; records what was granted.
    pub fn apply(priority: Option<i32>, cpus: Option<&[usize]>) -> Sched {
        let mut s = Sched::default();
        if let Some(p) = priority {
            let param = libc::sched_param { sched_priority: p };
            // SAFETY: pid 0 is the calling process; `param` is a valid sched_param.
            let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
            if rc == 0 {
                s.fifo = true;
                s.priority = Some(p);
            } else {
                s.fifo_error = Some(std::io::Error::last_os_error().to_string());
            }
            // A realtime loop must not wait for the kernel to page its memory in: lock
            // what is mapped now, and what is mapped later where no lock limit can make
            // a later allocation fail (root, or an unlimited RLIMIT_MEMLOCK).
            let flags = if may_lock_future() {
                libc::MCL_CURRENT | libc::MCL_FUTURE
            } else {
                libc::MCL_CURRENT
            };
            // SAFETY: mlockall has no memory-safety preconditions.
            let rc = unsafe { libc::mlockall(flags) };
            if rc == 0 {
                s.memory_locked = true;
            } else {
                s.memory_lock_error = Some(std::io::Error::last_os_error().to_string());
            }
        }
        if let Some(cpus) = cpus {
            s.cpus_requested = Some(cpus.to_vec());
            match set_affinity(cpus) {
                Ok(()) => s.cpus_granted = true,
                Err(e) => s.cpus_error = Some(e.to_string()),
            }
        }
        s
    }
}

/// Confines the calling thread to `cpus` (numbers beyond what a CPU set holds are left
/// out; none left is the kernel's "invalid argument").
pub fn set_affinity(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: an all-zero cpu_set_t is the empty set; CPU_SET is given numbers within the
    // set's size (checked), the size passed is the set's, and pid 0 is the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        let bits = 8 * size_of::<libc::cpu_set_t>();
        for &c in cpus.iter().filter(|&&c| c < bits) {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &set) == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

/// The CPUs the calling thread may run on.
pub fn allowed_cpus() -> std::io::Result<Vec<usize>> {
    // SAFETY: an all-zero cpu_set_t is valid; the size passed is the set's.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok((0..8 * size_of::<libc::cpu_set_t>())
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect())
    }
}

/// Whether `MCL_FUTURE` is safe: with a finite lock limit and no privilege, every later
/// mapping past the limit would fail.
fn may_lock_future() -> bool {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `limit` is a valid, writable rlimit; geteuid has no preconditions.
    unsafe {
        libc::geteuid() == 0
            || (libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) == 0
                && limit.rlim_cur == libc::RLIM_INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse() {
        assert_eq!(parse_cpus("0,1").ok(), Some(vec![0, 1]));
        assert_eq!(parse_cpus("0-2").ok(), Some(vec![0, 1, 2]));
        assert!(parse_cpus("x").is_err());
        assert!(parse_cpus("2-1").is_err());
        assert!(parse_cpus("").is_err());
    }
}
