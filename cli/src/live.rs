//! `cohort run ... --live [ADDR]`: the run served to Foxglove while it runs. The viewer is
//! `cohort view` in a process of its own, started before the run (an observer may wait
//! for a run that has not begun) and tied to this one: the run never waits for it, its
//! death changes nothing in the run, and once the run is over it keeps serving the last
//! state until Ctrl-C, as `cohort view` does.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{Context as _, Result, bail};

/// The viewer of a run, a child process of `cohort run`.
pub struct Live {
    child: Child,
}

impl Live {
    /// Starts `cohort view RUN_ID --listen ADDR` for a run this host's launcher is about to
    /// start; `wait`: how long the viewer waits for the run's first frame.
    /// `out`: the run's folder, where the viewer finds the scenario (its graphs, to draw a
    /// link that is down, and the safety distance).
    pub fn start(
        run_id: &str,
        out: &Path,
        listen: &str,
        host: Option<&str>,
        wait: Duration,
    ) -> Result<Live> {
        let exe = std::env::current_exe().context("finding the cohort executable")?;
        let mut cmd = Command::new(&exe);
        cmd.args(["view", run_id, "--listen", listen, "--wait"])
            .arg(format!("{}", wait.as_secs_f64()))
            .arg("--run-dir")
            .arg(out)
            .stdin(Stdio::null());
        if let Some(tag) = host {
            cmd.args(["--host", tag]);
        }
        // SAFETY: the closure runs in the child between fork and exec and only makes two
        // system calls (prctl, getppid), both async-signal-safe.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(|| {
                // A `cohort run` killed outright must not leave its viewer serving.
                cohort_os::signals::die_with_parent(None);
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {} view", exe.display()))?;
        Ok(Live { child })
    }

    /// The run is over: lets the viewer serve its last state until Ctrl-C (or until it
    /// ends by itself), then stops it. A viewer that failed is a warning: the run's own
    /// result and exit status stand.
    pub fn serve_until_stopped(self) {
        let pid = self.child.id();
        if let Err(e) = self.serve() {
            eprintln!(
                "warning: the live view (cohort view, pid {pid}) failed: {e:#}; the run itself \
                 is not affected"
            );
        }
    }

    fn serve(mut self) -> Result<()> {
        if self.child.try_wait()?.is_none() {
            println!(
                "cohort view (pid {}) keeps serving the run's last state; Ctrl-C to stop",
                self.child.id()
            );
            cohort_os::signals::install();
            while self.child.try_wait()?.is_none() {
                if cohort_os::signals::stop_requested() {
                    self.stop();
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            cohort_os::signals::restore_default();
        }
        let status = self.child.wait()?;
        // Ended by a signal (the Ctrl-C above, or the terminal's): a normal end of a viewer.
        if !status.success() && std::os::unix::process::ExitStatusExt::signal(&status).is_none() {
            bail!("cohort view ended with {status}");
        }
        Ok(())
    }

    /// Asks the viewer to stop (SIGTERM, by pid) without waiting for it.
    fn stop(&mut self) {
        if let Ok(pid) = i32::try_from(self.child.id()) {
            // SAFETY: a signal to our own child, which has not been reaped yet (so the pid
            // cannot have been reused).
            unsafe {
                libc::kill(pid, libc::SIGTERM);
            }
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        // The run failed before the end: the viewer has nothing more to show.
        if self.child.try_wait().ok().flatten().is_none() {
            self.stop();
            let _ = self.child.wait();
        }
    }
}

/// Refuses `--live` where no viewer could see the run: the in-process engine publishes to
/// nobody outside its process, and a host without the recorder makes no frames; and an
/// address the viewer could not serve on (malformed, or a port already taken), before the
/// run rather than after it has begun.
pub fn check(listen: &str, engine_in_process: bool, only: Option<&str>) -> Result<(), String> {
    let (host, port) = cohort_view::listen_address(listen).map_err(|e| format!("--live {e:#}"))?;
    if port != 0
        && let Err(e) = std::net::TcpListener::bind((host, port))
    {
        return Err(format!(
            "--live {listen}: the viewer could not listen there ({e}); give another port, or \
             port 0 for a free one"
        ));
    }
    if engine_in_process {
        return Err(
            "--live needs --engine processes: an in-process run has no services an observer \
             could read (use `cohort export mcap` on its folder afterwards)"
                .into(),
        );
    }
    if let Some(roles) = only
        && !roles.split(',').any(|r| r.trim() == "recorder")
    {
        return Err(format!(
            "--live with --only {roles}: the viewer reads the recorder's frames, so it runs \
             on the host that runs the recorder (the primary)"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::check;

    #[test]
    fn an_address_the_viewer_could_not_serve_on_is_refused() {
        let held = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
        let taken = held.local_addr().expect("its address").to_string();
        let why = check(&taken, false, None).expect_err("a port in use");
        assert!(why.contains("could not listen there"), "{why}");
        for bad in ["8765", ":8765", "127.0.0.1:port", "127.0.0.1:70000"] {
            let why = check(bad, false, None).expect_err(bad);
            assert!(why.contains("give ADDR:PORT"), "{bad}: {why}");
        }
        // Control: the same port once it is free, and port 0.
        drop(held);
        assert_eq!(check(&taken, false, None), Ok(()));
        assert_eq!(check("127.0.0.1:0", false, None), Ok(()));
        assert!(check("127.0.0.1:0", true, None).is_err(), "in-process");
    }
}
