//! `cohort bench latency --tunnel`: one hop through iceoryx2's Zenoh tunnel on loopback.
//!
//! Two `cohort-tunnel` processes, each in its own iceoryx2 domain (`cohort_<id>.a_` and
//! `cohort_<id>.b_`), joined over Zenoh on 127.0.0.1, exchange beacons every 2 ms. A beacon
//! is a 96-byte cohort sample that goes publisher -> tunnel -> Zenoh -> tunnel ->
//! subscriber; its echo comes back the same way, and the time the far side held it before
//! echoing is subtracted (the beacon carries it). One hop = round trip / 2, from an HDR
//! histogram of the round trips. The relay loop's period (`--tunnel-period-us`) bounds
//! what a hop waits for the next poll, so it is part of the figure.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use cohort_ipc::housekeeping;
use cohort_ipc::tunnel::{RoundTrips, TunnelStatus};

/// What `--tunnel` measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TunnelHop {
    /// Relay loop period of both tunnels, microseconds.
    pub period_us: u64,
    /// Round trips of host b's beacons through host a.
    pub round_trips: RoundTrips,
}

/// Runs the two tunnels for `seconds` and returns the round trips host b measured.
pub fn measure(bin_dir: &Path, run_id: &str, period_us: u64, seconds: f64) -> Result<TunnelHop> {
    let binary = bin_dir.join(cohort_launcher::launch::TUNNEL_BINARY);
    if !binary.is_file() {
        bail!(
            "--tunnel: {} is not built (`cd tunnel && cargo build --release`)",
            binary.display()
        );
    }
    let scratch = std::env::temp_dir().join(format!("cohort-{run_id}"));
    std::fs::create_dir_all(&scratch)
        .with_context(|| format!("cannot create {}", scratch.display()))?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .context("finding a free loopback port")?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let spawn = |host: &str, only: &str, zenoh: [&str; 2]| -> Result<Child> {
        let log = std::fs::File::create(scratch.join(format!("{host}.log")))?;
        Command::new(&binary)
            .args(["--run-id", run_id, "--host", host, "--vehicles", "1"])
            .args(["--only", only, "--realtime", "--beacon-ms", "2"])
            .args(["--period-us", &period_us.to_string()])
            .args(zenoh)
            .arg("--status")
            .arg(scratch.join(format!("{host}.json")))
            .args(["--parent-pid", &std::process::id().to_string()])
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("spawning {}", binary.display()))
    };
    let mut children = vec![spawn("a", "plant,recorder", ["--listen", &endpoint])?];
    let result = spawn("b", "agents", ["--connect", &endpoint]).and_then(|b| {
        children.push(b);
        let status_b = scratch.join("b.json");
        let deadline = Instant::now() + Duration::from_secs(20);
        while !TunnelStatus::read(&status_b).is_some_and(|s| s.up) {
            if Instant::now() > deadline {
                bail!(
                    "the two tunnels did not come up within 20 s (logs in {})",
                    scratch.display()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_secs_f64(seconds));
        // The status is rewritten every 100 ms: wait for one written after the interval.
        std::thread::sleep(Duration::from_millis(150));
        TunnelStatus::read(&status_b)
            .and_then(|s| s.round_trips)
            .ok_or_else(|| anyhow::anyhow!("host b measured no round trip"))
    });
    for c in children.iter_mut() {
        // SAFETY: kill(2) on the pid of our own child, not yet reaped.
        unsafe {
            libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
        }
    }
    for mut c in children {
        let _ = c.wait();
    }
    for host in ["a", "b"] {
        let domain = cohort_ipc_schema::domain_key(run_id, Some(host));
        let _ = housekeeping::cleanup_dead_nodes(&domain);
        let _ = housekeeping::remove_domain_counter(&domain);
    }
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(TunnelHop {
        period_us,
        round_trips: result?,
    })
}

/// The lines printed under the latency table.
pub fn table(hop: &TunnelHop, shm_p50_ns: Option<f64>) -> String {
    let r = &hop.round_trips;
    let mut text = format!(
        "\niceoryx2 through the Zenoh tunnel (two domains on loopback, relay period {} us), \
         tunnel beacon (96 B), {} round trips:\n  one hop = RTT/2: p50 {:.1} us, p99 {:.1} us, max {:.1} us\n",
        hop.period_us,
        r.count,
        r.p50_us / 2.0,
        r.p99_us / 2.0,
        r.max_us / 2.0
    );
    if let Some(shm) = shm_p50_ns.filter(|v| *v > 0.0) {
        text.push_str(&format!(
            "  p50 {:.0}x the shared-memory hop (iceoryx2 poll, sensor sample: {:.2} us)\n",
            r.p50_us / 2.0 * 1000.0 / shm,
            shm / 1000.0
        ));
    }
    text
}
