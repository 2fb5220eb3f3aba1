//! This host's share of a run across hosts (`--only`): its `cohort-tunnel`, started
//! before any role and supervised like one, and what the tunnel's status file says about
//! the other hosts.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::bail;
use cohort_ipc::tunnel::{Placement, TunnelStatus};
use cohort_ipc_schema::SCHEMA_VERSION;
use cohort_os::signals;

use super::ProcessArgs;
use super::plan::TUNNEL_BINARY;
use super::procs::{Proc, TERM_GRACE, stop_group};

pub struct Split {
    pub placement: Placement,
    /// The tunnel, when one was asked for (without one, nothing crosses: the negative
    /// control of the test bed).
    pub tunnel: Option<Proc>,
    pub status_path: PathBuf,
    pub status: TunnelStatus,
}

impl Split {
    pub fn refresh(&mut self) {
        if let Some(s) = TunnelStatus::read(&self.status_path) {
            self.status = s;
        }
    }

    /// Who runs role `index`, for error messages.
    pub fn whereabouts(&self, index: usize) -> String {
        if self.placement.contains(index) {
            return "this host".into();
        }
        match self.status.peers.iter().find(|p| p.roles.contains(&index)) {
            Some(peer) => format!("host {}", peer.host),
            None => "no host runs it".into(),
        }
    }
}

/// Spawns this host's `cohort-tunnel` (supervised like a role, logging to
/// `logs/tunnel.log`, reporting to `tunnel.json`).
pub fn start_tunnel(
    bin_dir: &Path,
    out: &Path,
    p: &ProcessArgs,
    run_id: &str,
    vehicles: usize,
    placement: &Placement,
) -> anyhow::Result<Proc> {
    let binary = bin_dir.join(TUNNEL_BINARY);
    if !binary.is_file() {
        bail!(
            "{} is not built: the Zenoh tunnel is a separate workspace that default builds \
             skip; build it with `cd tunnel && cargo build --release` (from tunnel/, so that its .cargo/config.toml puts it next to cohort)",
            binary.display()
        );
    }
    let status = out.join("tunnel.json");
    let _ = std::fs::remove_file(&status);
    let mut args: Vec<String> = vec![
        "--run-id".into(),
        run_id.into(),
        "--vehicles".into(),
        vehicles.to_string(),
        "--only".into(),
        placement.spec(),
        "--period-us".into(),
        p.tunnel_period_us.to_string(),
        "--peers".into(),
        p.peers.to_string(),
        "--status".into(),
        status.display().to_string(),
        "--parent-pid".into(),
        std::process::id().to_string(),
    ];
    if p.mode.is_realtime() {
        args.push("--realtime".into());
    }
    if let Some(h) = &p.shared.host {
        args.extend(["--host".into(), h.clone()]);
    }
    for e in &p.tunnel_listen {
        args.extend(["--listen".into(), e.clone()]);
    }
    for e in &p.tunnel_connect {
        args.extend(["--connect".into(), e.clone()]);
    }
    if let Some(z) = &p.zenoh_config {
        args.extend(["--zenoh-config".into(), z.display().to_string()]);
    }
    let log = out.join(cohort_runfolder::LOGS).join("tunnel.log");
    Proc::spawn("tunnel", usize::MAX, &binary, &args, log)
}

/// Waits until the tunnel reports "up": every service relayed and every expected peer
/// heard both ways (so nothing published from now on is lost for want of a subscriber).
pub fn wait_tunnel_up(split: &mut Split, timeout: f64, quiet: bool) -> anyhow::Result<()> {
    let deadline = Instant::now() + Duration::from_secs_f64(timeout.max(0.1));
    loop {
        split.refresh();
        if split.status.up {
            if !quiet {
                let s = &split.status;
                let peers: Vec<String> = s.peers.iter().map(|p| p.host.clone()).collect();
                eprintln!(
                    "tunnel up: {} services relayed, peer host(s) {}, clock offset {} us (round trip {} us)",
                    s.services,
                    peers.join(", "),
                    s.offset_ns.unwrap_or(0) / 1000,
                    s.rtt_ns.unwrap_or(0) / 1000
                );
            }
            return Ok(());
        }
        if let Some(f) = tunnel_failure(split) {
            bail!("{f} before the run started");
        }
        if signals::stop_requested() {
            bail!(
                "interrupted by signal {} while the tunnel came up",
                signals::stop_signal()
            );
        }
        if Instant::now() > deadline {
            let log = split
                .tunnel
                .as_ref()
                .and_then(|t| std::fs::read_to_string(&t.log).ok())
                .unwrap_or_default();
            bail!("{}", not_up(&split.status, &log, timeout));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What iceoryx2's link logs for a service whose types differ on a peer: no sample of it
/// crosses (0.10.0, `iceoryx2-link-tunnel`'s resolver).
const OTHER_TYPES: &str = " has other types on a peer";

/// Why the tunnel is not up after `timeout` seconds, from its status and its log: the hosts
/// heard, and the likely cause. Hosts of different cohort builds (schema versions) do not
/// hear each other, which otherwise looks like a host that was never started.
pub fn not_up(status: &TunnelStatus, log: &str, timeout: f64) -> String {
    let heard: Vec<String> = status
        .peers
        .iter()
        .map(|p| format!("{} ({} beacons, echoed: {})", p.host, p.beacons, p.echoed))
        .collect();
    let mut msg = format!(
        "the tunnel is not up after {timeout:.1} s: heard from {}",
        if heard.is_empty() {
            "no host".to_string()
        } else {
            heard.join(", ")
        }
    );
    let disputed: BTreeSet<&str> = log
        .lines()
        .filter_map(|l| {
            let (head, _) = l.split_once(OTHER_TYPES)?;
            head.rsplit("Service ").next().map(str::trim)
        })
        .collect();
    if !status.foreign.is_empty() {
        let hosts: Vec<String> = status
            .foreign
            .iter()
            .map(|f| format!("{} (schema version {})", f.host, f.schema_version))
            .collect();
        msg.push_str(&format!(
            "; but heard the tunnel of {}, and this host's cohort speaks schema version \
             {SCHEMA_VERSION}: the hosts run different cohort builds; run the same build on \
             every host",
            hosts.join(", ")
        ));
    } else if !disputed.is_empty() {
        let names: Vec<&str> = disputed.into_iter().collect();
        msg.push_str(&format!(
            "; another host describes {} service(s) with other types (e.g. {}), so iceoryx2 \
             relays none of their samples: the hosts run different cohort builds (schema \
             versions); run the same build on every host",
            names.len(),
            names[0]
        ));
    } else {
        msg.push_str(&format!(
            " (is the other host's `cohort run --only ...` started, with matching endpoints? \
             If it is, the hosts likely run different cohort builds: iceoryx2 relays no \
             sample between hosts whose messages differ, so neither hears the other; this \
             host's cohort speaks schema version {SCHEMA_VERSION}, see `cohort schema`)"
        ));
    }
    msg
}

/// Whether the tunnel process died or gave up, as a failure message.
pub fn tunnel_failure(split: &mut Split) -> Option<String> {
    let t = split.tunnel.as_mut()?;
    let status = t.poll()?;
    split.status = TunnelStatus::read(&split.status_path).unwrap_or_default();
    let why = split.status.error.clone().unwrap_or_default();
    let (tail, _) = t.last_lines(5);
    Some(format!(
        "{}{}{}",
        t.describe(status),
        if why.is_empty() {
            String::new()
        } else {
            format!(": {why}")
        },
        if tail.is_empty() {
            String::new()
        } else {
            format!("\n--- last lines of {} ---\n{tail}", t.log.display())
        }
    ))
}

pub fn stop_tunnel(split: &mut Split) {
    if let Some(t) = split.tunnel.as_mut() {
        stop_group(vec![t], TERM_GRACE);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cohort_ipc::tunnel::{ForeignPeer, PeerStatus};

    fn peer(host: &str) -> PeerStatus {
        PeerStatus {
            host: host.into(),
            instance: 7,
            primary: true,
            done: false,
            roles: vec![],
            echoed: false,
            silent_ms: 0,
            beacons: 3,
        }
    }

    #[test]
    fn a_tunnel_that_hears_nobody_names_a_different_build_as_a_likely_cause() {
        let m = not_up(&TunnelStatus::default(), "", 10.0);
        assert!(m.contains("heard from no host"), "{m}");
        assert!(m.contains("matching endpoints"), "{m}");
        assert!(m.contains("different cohort builds"), "{m}");
        assert!(
            m.contains(&format!("schema version {SCHEMA_VERSION}")),
            "{m}"
        );
    }

    #[test]
    fn a_foreign_schema_version_is_named_plainly() {
        let status = TunnelStatus {
            foreign: vec![ForeignPeer {
                host: "host-a".into(),
                instance: 9,
                schema_version: SCHEMA_VERSION - 1,
            }],
            ..TunnelStatus::default()
        };
        let m = not_up(&status, "", 10.0);
        assert!(
            m.contains(&format!("host-a (schema version {})", SCHEMA_VERSION - 1)),
            "{m}"
        );
        assert!(m.contains("the hosts run different cohort builds"), "{m}");
        assert!(!m.contains("matching endpoints"), "{m}");
    }

    #[test]
    fn services_of_other_types_on_a_peer_are_named_from_the_log() {
        // As iceoryx2's console logger prints it: the origin, then the message.
        let log = "12 [W] Resolver::resolve \n| Service cohort/r1/plant/clock has other types \
                   on a peer, samples cannot be exchanged with it \n";
        let m = not_up(&TunnelStatus::default(), log, 10.0);
        assert!(m.contains("1 service(s) with other types"), "{m}");
        assert!(m.contains("e.g. cohort/r1/plant/clock"), "{m}");
        assert!(m.contains("different cohort builds"), "{m}");
        // The control: a log without that warning and a peer that echoes nothing.
        let status = TunnelStatus {
            peers: vec![peer("host-a")],
            ..TunnelStatus::default()
        };
        let m = not_up(&status, "2 [W] something else\n", 10.0);
        assert!(
            m.contains("heard from host-a (3 beacons, echoed: false)"),
            "{m}"
        );
        assert!(!m.contains("with other types"), "{m}");
    }
}
