//! Keeping the CPUs out of their idle sleep while a realtime run lasts ([`KeepAwake`]).
//!
//! A CPU with nothing to run goes idle, and waking it costs time that shows in the tail of
//! every hand-over between the plant and its controllers. Two means, as realtime rigs use
//! them:
//!
//! * a PM QoS request for zero wake-up latency (`/dev/cpu_dma_latency`, held open for the
//!   run, as `cyclictest` does): the kernel's cpuidle governor then keeps every CPU in its
//!   shallowest state. Harmless, and what `cohort run --idle awake` (the default) asks for;
//!   a kernel without a cpuidle driver (its idle is a plain halt, as on many virtual
//!   machines) ignores it.
//! * one spinning thread per CPU at `SCHED_IDLE` (`--idle spin`), which runs only while
//!   nothing else does and so takes no time from any process of the run, but keeps a
//!   virtual CPU from halting. Measured on this project's 2-CPU virtual machine: the
//!   triggered controllers' response p99 fell by about a quarter, and after some tens of
//!   seconds of spinning the host throttled the whole machine for 100 ms at a time (a CPU
//!   quota used up); spinning only around the control deadlines did not help. For a
//!   machine whose CPUs are its own.
//!
//! Neither is an error when refused: [`Awake`] records what was granted.

use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use serde::{Deserialize, Serialize};

use crate::sched::{allowed_cpus, set_affinity};

/// What keeping the CPUs awake was granted, for the run's `latency.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Awake {
    /// Whether the zero-latency PM QoS request is held.
    pub latency_request: bool,
    /// Why it is not (no permission on `/dev/cpu_dma_latency`, say).
    #[serde(default)]
    pub latency_error: Option<String>,
    /// The kernel's cpuidle driver (`none`: idle is a plain halt that ignores the request).
    #[serde(default)]
    pub cpuidle_driver: Option<String>,
    /// The CPUs an idle-class spinner runs on (`--idle spin`).
    #[serde(default)]
    pub spinning_cpus: Vec<usize>,
}

/// Holds the CPUs awake until dropped.
pub struct KeepAwake {
    pub granted: Awake,
    /// Held open: the request lasts as long as the descriptor.
    _request: Option<std::fs::File>,
    stop: Arc<AtomicBool>,
    spinners: Vec<JoinHandle<()>>,
}

impl KeepAwake {
    /// Holds the zero-latency request and, with `spin`, spins on `cpus` (`None`: every
    /// CPU this process may run on).
    pub fn start(spin: bool, cpus: Option<&[usize]>) -> KeepAwake {
        let mut granted = Awake::default();
        let request = match std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|()| f))
        {
            Ok(f) => {
                granted.latency_request = true;
                Some(f)
            }
            Err(e) => {
                granted.latency_error = Some(e.to_string());
                None
            }
        };
        granted.cpuidle_driver =
            std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver")
                .ok()
                .map(|s| s.trim().to_string());
        let stop = Arc::new(AtomicBool::new(false));
        let mut spinners = Vec::new();
        if spin {
            let cpus = cpus.map_or_else(|| allowed_cpus().unwrap_or_default(), <[usize]>::to_vec);
            for cpu in cpus {
                let stop = stop.clone();
                let (confined, told) = std::sync::mpsc::channel();
                let spinner = std::thread::Builder::new()
                    .name(format!("awake-{cpu}"))
                    .spawn(move || {
                        let ok = idle_class_on(cpu);
                        let _ = confined.send(ok);
                        while ok && !stop.load(Ordering::Relaxed) {
                            std::hint::spin_loop();
                        }
                    });
                if let Ok(handle) = spinner {
                    if told.recv() == Ok(true) {
                        granted.spinning_cpus.push(cpu);
                    }
                    spinners.push(handle);
                }
            }
        }
        KeepAwake {
            granted,
            _request: request,
            stop,
            spinners,
        }
    }
}

impl Drop for KeepAwake {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for s in self.spinners.drain(..) {
            let _ = s.join();
        }
    }
}

/// Puts the calling thread on `cpu` alone at `SCHED_IDLE`; whether both were granted (a
/// spinner that could not be confined would take time from the run, so it does not spin).
fn idle_class_on(cpu: usize) -> bool {
    if cpu >= 8 * size_of::<libc::cpu_set_t>() || set_affinity(&[cpu]).is_err() {
        return false;
    }
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: a plain system call on the calling thread (pid 0) with a valid parameter.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) == 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_request_is_held_or_its_refusal_named() {
        let awake = KeepAwake::start(false, None);
        let g = &awake.granted;
        assert!(g.latency_request != g.latency_error.is_some(), "{g:?}");
        assert!(g.spinning_cpus.is_empty());
    }

    #[test]
    fn a_spinner_runs_at_idle_class_on_its_cpu_and_stops_when_dropped() {
        let cpu = allowed_cpus().expect("the affinity mask")[0];
        let awake = KeepAwake::start(true, Some(&[cpu]));
        // SCHED_IDLE and one's own affinity need no privilege.
        assert_eq!(awake.granted.spinning_cpus, vec![cpu]);
        assert_eq!(threads(|name| name == format!("awake-{cpu}")), 1);
        drop(awake);
        let left = threads(|name| name.starts_with("awake-"));
        assert_eq!(left, 0, "a spinner outlived its KeepAwake");
    }

    /// How many of this process's threads have a name `keep` accepts.
    fn threads(keep: impl Fn(&str) -> bool) -> usize {
        std::fs::read_dir("/proc/self/task")
            .map(|d| {
                d.filter_map(Result::ok)
                    .filter(|t| {
                        std::fs::read_to_string(t.path().join("comm")).is_ok_and(|c| keep(c.trim()))
                    })
                    .count()
            })
            .unwrap_or(0)
    }

    #[test]
    fn this_process_may_run_somewhere() {
        assert!(!allowed_cpus().expect("the affinity mask").is_empty());
    }
}
