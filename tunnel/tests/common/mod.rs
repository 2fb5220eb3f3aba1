//! What the tests across hosts share: the binaries, one host's share of a run (`cohort run
//! --host TAG --only ...`), a run over several hosts and its end, the formation's band across hosts, runtime control
//! from a host, and the check that no shared memory is left behind. Each test file uses
//! part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cohort_tests::{COHORT, percentile, scratch, summary as json_summary, unique, wait_output};

/// The whole scenario: the band is measured over its last 10 s (5 vehicles, 50 000 rows).
pub const DURATION: f64 = 20.0;

pub fn cohort() -> &'static Path {
    &COHORT
}

/// Waits for `child` (ours, output piped), killing it after `timeout`; its status and
/// output.
pub fn finish(child: Child, timeout: Duration) -> (std::process::ExitStatus, String) {
    let out = wait_output(child, timeout);
    (out.status, cohort_tests::text(&out))
}

/// A loopback TCP port nobody listens on right now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// What the primary host of a split run runs: every role but the agents.
pub const PRIMARY: &str = "plant,leader,topology,recorder";

/// The host tags, in order: the first is the primary.
pub const TAGS: [&str; 3] = ["a", "b", "c"];

/// The shares of one run on `N` hosts of this machine (tagged [`TAGS`]): a's tunnel
/// listens, the others' connect to it, and every host waits for its `N - 1` peers.
pub struct Hosts<const N: usize> {
    pub run_id: String,
    pub outs: [PathBuf; N],
    pub children: [Child; N],
}

impl<const N: usize> Hosts<N> {
    /// Spawns the launches, host `i` by `spawn(run id, host tag, --only, out, tunnel
    /// flags)` with `only[i]`.
    pub fn start(
        tag: &str,
        only: [&str; N],
        spawn: impl Fn(&str, &str, &str, &Path, &[&str]) -> Child,
    ) -> Hosts<N> {
        let run_id = unique(tag);
        let outs = std::array::from_fn(|i| scratch(TAGS[i]));
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let peers = (N - 1).to_string();
        let children = std::array::from_fn(|i| {
            let flag = if i == 0 {
                "--tunnel-listen"
            } else {
                "--tunnel-connect"
            };
            let tunnel = [flag, &endpoint, "--peers", &peers];
            spawn(&run_id, TAGS[i], only[i], &outs[i], &tunnel)
        });
        Hosts {
            run_id,
            outs,
            children,
        }
    }

    /// A lockstep run ([`LOCKSTEP_RUN`]), its processes waiting by `wait`.
    pub fn lockstep(tag: &str, only: [&str; N], wait: &str) -> Hosts<N> {
        Hosts::start(tag, only, |run_id, host, only, out, tunnel| {
            lockstep_host(run_id, host, only, out, tunnel, wait)
        })
    }

    /// A realtime run of `scenario` for `duration` s, host `i` with the environment
    /// variables `env[i]` (a clock skew).
    pub fn realtime(
        tag: &str,
        scenario: &str,
        duration: f64,
        only: [&str; N],
        env: [&[(&str, String)]; N],
    ) -> Hosts<N> {
        let host_of = |tag: &str| TAGS.iter().position(|t| *t == tag).unwrap_or(0);
        Hosts::start(tag, only, |run_id, host, only, out, tunnel| {
            let tunnel: Vec<String> = tunnel.iter().map(|s| s.to_string()).collect();
            let env = env[host_of(host)];
            host_with(scenario, duration, run_id, host, only, out, &tunnel, env)
        })
    }

    /// The primary's run folder.
    pub fn out_a(&self) -> PathBuf {
        self.outs[0].clone()
    }

    /// Waits for every host to end, the primary first (none is left running when one
    /// fails); each must succeed. Their outputs.
    pub fn finish(self) -> [String; N] {
        let ends: Vec<_> = self
            .children
            .into_iter()
            .enumerate()
            .map(|(i, child)| finish(child, Duration::from_secs(if i == 0 { 300 } else { 60 })))
            .collect();
        // A secondary's failure first: it is usually why the primary failed.
        for i in (1..N).chain([0]) {
            let (status, text) = &ends[i];
            assert!(
                status.success(),
                "host {} failed ({status}):\n{text}",
                TAGS[i]
            );
        }
        std::array::from_fn(|i| ends[i].1.clone())
    }
}

/// One host's `cohort run --only ...` of sim2-novel.
pub fn host(run_id: &str, tag: &str, only: &str, out: &Path, extra: &[String]) -> Child {
    host_with("sim2-novel", DURATION, run_id, tag, only, out, extra, &[])
}

/// One host's `cohort run <scenario> --mode realtime --only ...`, with environment
/// variables (a clock skew).
#[allow(clippy::too_many_arguments)]
pub fn host_with(
    scenario: &str,
    duration: f64,
    run_id: &str,
    tag: &str,
    only: &str,
    out: &Path,
    extra: &[String],
    env: &[(&str, String)],
) -> Child {
    Command::new(cohort())
        .args(["run", scenario, "--mode", "realtime", "--quiet"])
        .args(["--duration", &duration.to_string()])
        .args(["--run-id", run_id, "--host", tag, "--only", only])
        .arg("--out")
        .arg(out)
        .args(extra)
        .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning cohort run")
}

/// How many of `pids` map a file of domain `own` and how many one of domain `other`.
pub fn mappings(pids: &[u32], own: &str, other: &str) -> (usize, Vec<String>) {
    let (mut own_n, mut foreign) = (0, Vec::new());
    for pid in pids {
        let Ok(maps) = std::fs::read_to_string(format!("/proc/{pid}/maps")) else {
            continue;
        };
        if maps.contains(own) {
            own_n += 1;
        }
        for line in maps.lines().filter(|l| l.contains(other)) {
            foreign.push(format!("pid {pid}: {line}"));
        }
    }
    (own_n, foreign)
}

pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The 90th percentile of the followers' position and heading errors from t = 10 s
/// outside the recovery windows of the stalls the run measured (the host's and its own
/// loops'), and the median position error of the last 2 s.
///
/// Not the 99th: on this 2-vCPU VM a process now and then stalls for tens of ms beyond
/// what the launcher's bare timer loop sees, and the sliding-mode estimators of the novel
/// law then take up to 1.2 s to settle again; one such stall is 2 % of the window. A
/// tunnel that delivered late or lost samples would lift the whole distribution, which
/// the 90th percentile sees; and the formation must have recovered by the end: the
/// median of the last 2 s is within the bound.
pub fn band(out: &Path, secondaries: &[&Path]) -> (f64, f64, f64) {
    let recovery = cohort_launcher::band::RECOVERY_S;
    let mut windows = cohort_tests::stall_windows(out, recovery);
    for secondary in secondaries {
        windows.extend(cohort_tests::loop_stall_windows(secondary, recovery));
    }
    let (rows, left_out) = cohort_tests::errors_after(out, 10.0, &windows);
    // The stalls must not take the measurement away: at least a fifth of the 50 000 rows
    // (2 s of every follower) stay. Not more: on a CI machine the stalls of both hosts'
    // processes once covered 16 900 of 37 900 rows, and a percentile of the 21 000 left
    // still judges the tunnel (a tunnel that delivered late would
    // lift every row, not the rows near a stall).
    assert!(
        rows.len() > 10_000,
        "{} rows after the settle time, {left_out} in the windows of {} stalls",
        rows.len(),
        windows.len()
    );
    eprintln!(
        "{} rows after the settle time, {left_out} in the windows of {} stalls left out",
        rows.len(),
        windows.len()
    );
    let mut pos: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let mut head: Vec<f64> = rows.iter().map(|r| r.2).collect();
    // The last 2 s that were measured: a host stall at the very end can leave the run's
    // own last 2 s wholly inside a stall window (seen once in CI: no values).
    let last = rows.iter().map(|r| r.0).fold(f64::MIN, f64::max);
    let mut end: Vec<f64> = rows
        .iter()
        .filter(|r| r.0 >= last - 2.0)
        .map(|r| r.1)
        .collect();
    (
        percentile(&mut pos, 90),
        percentile(&mut head, 90),
        percentile(&mut end, 50),
    )
}
/// The agents' commands reached the plant through the tunnel, and the formation converged
/// to the run's own realtime bound (three times the band of the same control timing
/// emulated without jitter; at least 0.15 m / 0.03 rad, as tests/tests/realtime.rs).
pub fn converged(out_a: &Path, secondaries: &[&Path], note: &str) {
    let lat = json(&out_a.join("latency.json"));
    assert!(
        lat["end_to_end"]["count"].as_u64().unwrap_or(0) > 1000,
        "{}",
        lat["end_to_end"]
    );
    let s = json_summary(out_a);
    let pos_tol = s["tolerance"].as_f64().unwrap_or(f64::NAN).max(0.15);
    let head_band = s["realtime"]["emulated_band"][1]
        .as_f64()
        .unwrap_or(f64::NAN);
    let head_tol = (3.0 * head_band).max(0.03);
    let (pos90, head90, end50) = band(out_a, secondaries);
    eprintln!(
        "across the tunnel: position p90 {pos90:.4} m (tolerance {pos_tol:.4}), median of the last 2 s {end50:.4} m; heading p90 {head90:.4} rad (tolerance {head_tol:.4}); end to end {}; {note}",
        lat["end_to_end"]
    );
    assert!(
        pos90 < pos_tol,
        "position error p90 after settle {pos90} m >= {pos_tol} m"
    );
    assert!(
        head90 < head_tol,
        "heading error p90 after settle {head90} rad >= {head_tol} rad"
    );
    assert!(
        end50 < pos_tol,
        "the formation did not recover: median error of the last 2 s {end50} m"
    );
}

pub fn no_leftovers(run_id: &str) {
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.contains(&format!("cohort_{run_id}.")))
        .collect();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}
/// `cohort <args> --host <tag>`: whether it succeeded, and what it printed.
pub fn on_host(tag: &str, args: &[&str]) -> (bool, String) {
    let o = Command::new(cohort())
        .args(args)
        .args(["--host", tag, "--timeout", "10"])
        .output()
        .expect("running cohort");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.success(), text)
}

/// `cohort status <run>` answers on every host of `tags`: on all but a, the tunnels carry
/// the request to the topology manager on a and its answer back.
pub fn status_on_hosts(run_id: &str, tags: &[&str]) {
    for &tag in tags {
        let (ok, text) = on_host(tag, &["status", run_id]);
        assert!(
            ok && text.contains("spanning tree") && text.contains("links in force"),
            "cohort status on {tag}: {text}"
        );
    }
}

/// `cohort link <run> <action> <receiver> <sender>` issued on host `tag`: the tick the
/// manager says it takes effect at.
pub fn link_from(tag: &str, run_id: &str, action: &str, receiver: &str, sender: &str) -> u64 {
    let (ok, text) = on_host(tag, &["link", run_id, action, receiver, sender]);
    assert!(ok, "cohort link on host {tag}: {text}");
    let at = text
        .find("from tick ")
        .unwrap_or_else(|| panic!("no effective tick in {text:?}"));
    text[at + "from tick ".len()..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no effective tick in {text:?}"))
}

/// The `command` rows of a run folder's events.csv: (tick, detail).
pub fn commands(out: &Path) -> Vec<(u64, String)> {
    let text = std::fs::read_to_string(out.join("events.csv")).expect("events.csv");
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let cells: Vec<&str> = line.split(',').collect();
            (cells.get(2) == Some(&"command")).then(|| {
                (
                    cells[0].parse().expect("a tick"),
                    cells[3..].join(",").trim_matches('"').to_string(),
                )
            })
        })
        .collect()
}

/// Waits until host a's tunnel reports itself up, then `settle` more.
pub fn tunnel_up(out_a: &Path, settle: Duration) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(out_a.join("tunnel.json"))
        .is_ok_and(|t| t.contains("\"up\": true"))
    {
        assert!(Instant::now() < deadline, "host a's tunnel did not come up");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(settle);
}

/// One host's share of a lockstep run ([`LOCKSTEP_RUN`]), its processes waiting by `wait`.
pub fn lockstep_host(
    run_id: &str,
    tag: &str,
    only: &str,
    out: &Path,
    tunnel: &[&str],
    wait: &str,
) -> Child {
    Command::new(cohort())
        .args(LOCKSTEP_RUN)
        .args([
            "--run-id", run_id, "--host", tag, "--only", only, "--wait", wait,
        ])
        .args(tunnel)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning cohort run")
}

/// Two seconds of sim2-novel in lockstep: 2 000 ticks, each two tunnel hops (sensor out,
/// command back).
pub const LOCKSTEP_RUN: [&str; 5] = ["run", "sim2-novel", "--quiet", "--duration", "2"];

/// The in-process engine's run of [`LOCKSTEP_RUN`] into `out`.
pub fn in_process(out: &Path) {
    let o = Command::new(cohort())
        .args(LOCKSTEP_RUN)
        .args(["--engine", "in-process", "--out"])
        .arg(out)
        .output()
        .expect("running the in-process engine");
    assert!(o.status.success(), "{o:?}");
}

/// A run folder's file.
pub fn file(out: &Path, name: &str) -> Vec<u8> {
    std::fs::read(out.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The split lockstep run in `out` is byte for byte the in-process engine's.
pub fn same_as_in_process(out: &Path) {
    let reference = scratch("ref");
    in_process(&reference);
    for name in ["trajectory.csv", "events.csv", "scenario.toml"] {
        assert!(
            file(out, name) == file(&reference, name),
            "{name} differs from the in-process engine's"
        );
    }
}

/// The split lockstep run in `out`, steered at runtime, is byte for byte its replay (the
/// in-process engine applying the logged changes at their ticks), and differs from the
/// run without them (the negative control: the change had an effect).
pub fn replays_and_differs_from_the_plain_run(out: &Path) {
    let (replayed, plain) = (scratch("replay"), scratch("plain"));
    let replay = Command::new(cohort())
        .arg("replay")
        .arg(out)
        .arg("--out")
        .arg(&replayed)
        .arg("--quiet")
        .output()
        .expect("running cohort replay");
    assert!(replay.status.success(), "{replay:?}");
    in_process(&plain);
    for name in ["trajectory.csv", "events.csv"] {
        assert!(
            file(out, name) == file(&replayed, name),
            "{name} differs from its replay's"
        );
        assert!(
            file(out, name) != file(&plain, name),
            "{name} is that of the run without the runtime change"
        );
    }
}
