//! The fleet across hosts, on one machine: two iceoryx2 domains (`cohort_<run>.a_` and
//! `cohort_<run>.b_`) stand for two hosts, joined only by two `cohort-tunnel`s over Zenoh
//! on loopback. Host A runs the plant, leader, topology manager and recorder, host B the
//! five agents of `sim2-novel`, in realtime mode.
//!
//! Nothing crosses except through the tunnel:
//! * the negative control runs the same two launches without tunnels, and the primary
//!   times out naming the agents it never heard from;
//! * during the run, no process of one host has a mapping of the other's domain (its
//!   `/proc/<pid>/maps`), while each has mappings of its own (so the check can fail).
//!
//! Needs the root workspace's binaries (`cargo build --workspace`, or the root test
//! command, which builds them) next to `cohort-tunnel` in the shared target directory.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use cohort_tests::{
    COHORT, percentile, scratch, summary as json_summary, tree, unique, wait_output,
};

/// The realtime runs share two cores: one test at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// The whole scenario: the band is measured over its last 10 s (5 vehicles, 50 000 rows).
const DURATION: f64 = 20.0;

fn cohort() -> &'static Path {
    &COHORT
}

/// Waits for `child` (ours, output piped), killing it after `timeout`; its status and
/// output.
fn finish(child: Child, timeout: Duration) -> (std::process::ExitStatus, String) {
    let out = wait_output(child, timeout);
    (out.status, cohort_tests::text(&out))
}

/// A loopback TCP port nobody listens on right now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// One host's `cohort run --only ...` of sim2-novel.
fn host(run_id: &str, tag: &str, only: &str, out: &Path, extra: &[String]) -> Child {
    host_with("sim2-novel", DURATION, run_id, tag, only, out, extra, &[])
}

/// One host's `cohort run <scenario> --mode realtime --only ...`, with environment
/// variables (a clock skew).
#[allow(clippy::too_many_arguments)]
fn host_with(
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
fn mappings(pids: &[u32], own: &str, other: &str) -> (usize, Vec<String>) {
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

fn json(path: &Path) -> serde_json::Value {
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
fn band(out: &Path, secondary: &Path) -> (f64, f64, f64) {
    let recovery = cohort_launcher::band::RECOVERY_S;
    let mut windows = cohort_tests::stall_windows(out, recovery);
    windows.extend(cohort_tests::loop_stall_windows(secondary, recovery));
    let (rows, left_out) = cohort_tests::errors_after(out, 10.0, &windows);
    // The stalls must not take the measurement away: most of the 50 000 rows stay.
    assert!(
        rows.len() > 25_000,
        "{} rows after the settle time, {left_out} in stall windows",
        rows.len()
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

/// A realtime run of sim2-novel split over two "hosts": a (plant, leader, topology
/// manager, recorder; its tunnel listens) and b (the agents, with `env_b`).
struct Split {
    run_id: String,
    out_a: PathBuf,
    out_b: PathBuf,
    a: Child,
    b: Child,
}

fn split(tag: &str, env_b: &[(&str, String)]) -> Split {
    let run_id = unique(tag);
    let (out_a, out_b) = (scratch("a"), scratch("b"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let a = host(
        &run_id,
        "a",
        "plant,leader,topology,recorder",
        &out_a,
        &["--tunnel-listen".into(), endpoint.clone()],
    );
    let b = host_with(
        "sim2-novel",
        DURATION,
        &run_id,
        "b",
        "agents",
        &out_b,
        &["--tunnel-connect".into(), endpoint],
        env_b,
    );
    Split {
        run_id,
        out_a,
        out_b,
        a,
        b,
    }
}

#[test]
fn sim2_novel_converges_with_its_agents_behind_the_tunnel() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let Split {
        run_id,
        out_a,
        out_b,
        a,
        b,
    } = split("split", &[]);

    // While it runs: neither host's processes touch the other's domain.
    let (dom_a, dom_b) = (format!("cohort_{run_id}.a_"), format!("cohort_{run_id}.b_"));
    let (pid_a, pid_b) = (a.id(), b.id());
    let t0 = Instant::now();
    let (mut checks, mut own_a_max, mut own_b_max) = (0, 0, 0);
    while t0.elapsed() < Duration::from_secs_f64(DURATION - 2.0) {
        std::thread::sleep(Duration::from_millis(500));
        let (own_a, foreign_a) = mappings(&tree(pid_a), &dom_a, &dom_b);
        let (own_b, foreign_b) = mappings(&tree(pid_b), &dom_b, &dom_a);
        assert!(
            foreign_a.is_empty(),
            "host a maps host b's memory: {foreign_a:?}"
        );
        assert!(
            foreign_b.is_empty(),
            "host b maps host a's memory: {foreign_b:?}"
        );
        own_a_max = own_a_max.max(own_a);
        own_b_max = own_b_max.max(own_b);
        checks += 1;
    }
    let (status_a, text_a) = finish(a, Duration::from_secs(120));
    let (status_b, text_b) = finish(b, Duration::from_secs(60));
    assert!(status_a.success(), "host a failed ({status_a}):\n{text_a}");
    assert!(status_b.success(), "host b failed ({status_b}):\n{text_b}");
    // The launcher and its tunnel, plant, leader, topology manager, recorder map their own
    // domain; on b the launcher, the tunnel and five agents.
    assert!(
        checks > 0 && own_a_max >= 6 && own_b_max >= 7,
        "{own_a_max} {own_b_max}"
    );

    // The run folder is on the primary host only.
    let summary = json(&out_a.join("summary.json"));
    assert_eq!(summary["mode"], "realtime");
    assert_eq!(summary["outcome"], "completed");
    assert_eq!(summary["vehicles"], 5);
    assert!(!out_b.join("summary.json").exists() && !out_b.join("trajectory.csv").exists());
    for (out, peer) in [(&out_a, "b"), (&out_b, "a")] {
        let t = json(&out.join("tunnel.json"));
        assert_eq!(t["up"], true, "{t}");
        assert_eq!(t["peers"][0]["host"], peer, "{t}");
        // 3 per vehicle, leader, topology, control, clock, vehicle-lost, exits, and
        // the ready and beacon services.
        assert_eq!(t["services"], 3 * 5 + 6 + 2, "{t}");
    }
    // On one machine the clocks agree: the estimate's error is at most half the round
    // trip it comes from.
    let tb = json(&out_b.join("tunnel.json"));
    let (offset, rtt) = (
        tb["offset_ns"].as_i64().expect("offset"),
        tb["rtt_ns"].as_i64().expect("rtt"),
    );
    assert!(
        offset.abs() <= rtt / 2 + 100_000,
        "offset {offset} ns, round trip {rtt} ns"
    );

    converged(
        &out_a,
        &out_b,
        &format!("clock offset {offset} ns (round trip {rtt} ns)"),
    );

    // Both hosts cleaned up after themselves.
    no_leftovers(&run_id);
}

/// The agents' commands reached the plant through the tunnel, and the formation converged
/// to the run's own realtime bound (three times the band of the same control timing
/// emulated without jitter; at least 0.15 m / 0.03 rad, as tests/tests/realtime.rs).
fn converged(out_a: &Path, out_b: &Path, note: &str) {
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
    let (pos90, head90, end50) = band(out_a, out_b);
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

fn no_leftovers(run_id: &str) {
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.contains(&format!("cohort_{run_id}.")))
        .collect();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}

#[test]
fn without_the_tunnel_nothing_crosses() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run_id = unique("apart");
    let (out_a, out_b) = (scratch("a"), scratch("b"));
    let timeout = ["--ready-timeout".to_string(), "6".to_string()];
    let b = host(&run_id, "b", "agents", &out_b, &timeout);
    let a = host(
        &run_id,
        "a",
        "plant,leader,topology,recorder",
        &out_a,
        &timeout,
    );
    let (status_a, text_a) = finish(a, Duration::from_secs(60));
    assert!(
        !status_a.success(),
        "the primary started a run it cannot reach:\n{text_a}"
    );
    for j in 1..=5 {
        assert!(
            text_a.contains(&format!("agent-{j} (no host runs it)")),
            "agent-{j} not named:\n{text_a}"
        );
    }
    // Host b's agents are up but never got START: stop its launcher (our child, by pid);
    // it stops them in order.
    let pid_b = b.id();
    let agents_b = tree(pid_b).len();
    cohort_tests::signal(pid_b, libc::SIGTERM);
    let (status_b, text_b) = finish(b, Duration::from_secs(30));
    assert!(agents_b >= 6, "host b ran {agents_b} processes:\n{text_b}");
    assert!(!status_b.success(), "{text_b}");
    assert!(text_b.contains("interrupted by signal"), "{text_b}");
    let log = std::fs::read_to_string(out_b.join("logs").join("agent-1.log")).unwrap_or_default();
    assert!(
        log.contains("before the start"),
        "agent 1 ran without a plant: {log}"
    );
}

#[test]
fn a_secondary_host_on_another_clock_runs_on_the_primary_s() {
    // Host b's CLOCK_MONOTONIC reads 7 s ahead of a's (as two machines' do: each counts
    // from its own boot). Its tunnel must measure that and its agents stamp and schedule
    // on a's clock; uncorrected, every sample a sends would look 7 s old to b (past the
    // 50 ms link timeout) and b's control deadlines would be 7 s off.
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let skew: i64 = 7_000_000_000;
    let Split {
        run_id,
        out_a,
        out_b,
        a,
        b,
    } = split("skew", &[("COHORT_TEST_CLOCK_SKEW_NS", skew.to_string())]);
    let (status_a, text_a) = finish(a, Duration::from_secs(120));
    let (status_b, text_b) = finish(b, Duration::from_secs(60));
    assert!(status_a.success(), "host a failed ({status_a}):\n{text_a}");
    assert!(status_b.success(), "host b failed ({status_b}):\n{text_b}");
    let tb = json(&out_b.join("tunnel.json"));
    let (offset, rtt) = (
        tb["offset_ns"].as_i64().expect("offset"),
        tb["rtt_ns"].as_i64().expect("rtt"),
    );
    assert!(
        (offset + skew).abs() <= rtt / 2 + 100_000,
        "offset {offset} ns for a skew of {skew} ns (round trip {rtt} ns)"
    );
    converged(
        &out_a,
        &out_b,
        &format!("skew {skew} ns, estimated offset {offset} ns"),
    );
    // No sample went unused as too old: the links' ages are on one clock.
    let lat = json(&out_a.join("latency.json"));
    for (link, fig) in lat["processes"]["plant"]["links"]
        .as_object()
        .expect("plant links")
    {
        assert_eq!(fig["lost"], 0, "{link}: {fig}");
    }
    no_leftovers(&run_id);
}

/// `cohort status <run> --host a` answers on the primary; on b it says where to ask:
/// runtime control is request-response, which the tunnel does not relay.
fn status_only_on_the_primary(run_id: &str) {
    let on = |tag: &str| {
        let o = Command::new(cohort())
            .args(["status", run_id, "--host", tag])
            .output()
            .expect("cohort status");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        (o.status.success(), text)
    };
    let ((ok_a, text_a), (ok_b, text_b)) = (on("a"), on("b"));
    assert!(
        ok_a && text_a.contains("spanning tree"),
        "cohort status on a: {text_a}"
    );
    assert!(
        !ok_b && text_b.contains("not the primary"),
        "cohort status on b: {text_b}"
    );
}

/// One host's share of a lockstep run ([`LOCKSTEP_RUN`]), its processes waiting by `wait`.
fn lockstep_host(
    run_id: &str,
    tag: &str,
    only: &str,
    out: &Path,
    tunnel: [&str; 2],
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
const LOCKSTEP_RUN: [&str; 5] = ["run", "sim2-novel", "--quiet", "--duration", "2"];

#[test]
fn lockstep_across_hosts_equals_the_in_process_engine_byte_for_byte() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    lockstep_across_hosts("yield");
}

/// With every process asleep between its samples, what crosses hosts wakes someone twice:
/// a role's publish wakes its host's tunnel, and the far tunnel wakes the sleeping roles of
/// its host after relaying it. Without either wake-up the run would still finish, a
/// sleep slice (20 ms) or a relay period late at every hop: the tunnels' counts tell.
#[test]
fn lockstep_across_hosts_with_sleeping_processes_is_woken_by_the_tunnels() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (out_a, out_b) = lockstep_across_hosts("block");
    for (host, out) in [("a", &out_a), ("b", &out_b)] {
        let path = out.join("logs").join("tunnel.log");
        let log = std::fs::read_to_string(&path).expect("the tunnel's log");
        let count = |key: &str| -> u64 {
            let at = log
                .rfind(&format!("{key}="))
                .unwrap_or_else(|| panic!("host {host}'s tunnel logged no {key}:\n{log}"));
            log[at + key.len() + 1..]
                .split(|c: char| !c.is_ascii_digit())
                .next()
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("host {host}'s {key} is no number:\n{log}"))
        };
        let (publishers, sleepers) = (count("woken_by_publishers"), count("sleepers_woken"));
        eprintln!(
            "host {host}: tunnel woken by its publishers {publishers} times, woke its sleepers {sleepers} times"
        );
        // 2 000 ticks, each a sample out of either host and one into it.
        assert!(
            publishers >= 1000,
            "host {host}'s publishers woke its tunnel {publishers} times"
        );
        assert!(
            sleepers >= 1000,
            "host {host}'s tunnel woke its sleeping roles {sleepers} times"
        );
    }
}

/// A lockstep run split over two hosts (plant side / agents), its processes waiting by
/// `wait`, compared byte for byte with the in-process engine; the two run folders.
fn lockstep_across_hosts(wait: &str) -> (PathBuf, PathBuf) {
    let run_id = unique("lock");
    let (out_a, out_b, out_ref) = (scratch("a"), scratch("b"), scratch("ref"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let t0 = Instant::now();
    let a = lockstep_host(
        &run_id,
        "a",
        "plant,leader,topology,recorder",
        &out_a,
        ["--tunnel-listen", &endpoint],
        wait,
    );
    let b = lockstep_host(
        &run_id,
        "b",
        "agents",
        &out_b,
        ["--tunnel-connect", &endpoint],
        wait,
    );
    // Mid-run (the run takes 5-7 s once the tunnel is up; cohort status only reads).
    let deadline = Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(out_a.join("tunnel.json"))
        .is_ok_and(|t| t.contains("\"up\": true"))
    {
        assert!(Instant::now() < deadline, "host a's tunnel did not come up");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    status_only_on_the_primary(&run_id);
    let (status_a, text_a) = finish(a, Duration::from_secs(300));
    let (status_b, text_b) = finish(b, Duration::from_secs(60));
    let wall = t0.elapsed();
    assert!(status_a.success(), "host a failed ({status_a}):\n{text_a}");
    assert!(status_b.success(), "host b failed ({status_b}):\n{text_b}");
    let reference = Command::new(cohort())
        .args(LOCKSTEP_RUN)
        .args(["--engine", "in-process", "--out"])
        .arg(&out_ref)
        .output()
        .expect("running the in-process engine");
    assert!(reference.status.success(), "{reference:?}");
    for file in ["trajectory.csv", "events.csv", "scenario.toml"] {
        let split = std::fs::read(out_a.join(file)).expect(file);
        let one = std::fs::read(out_ref.join(file)).expect(file);
        assert!(split == one, "{file} differs from the in-process engine's");
    }
    let summary = json(&out_a.join("summary.json"));
    assert_eq!(summary["mode"], "lockstep");
    eprintln!(
        "lockstep across the tunnel (--wait {wait}): {} ticks in {:.1} s with start-up",
        summary["ticks"],
        wall.as_secs_f64()
    );
    no_leftovers(&run_id);
    (out_a, out_b)
}

#[test]
fn a_dead_agent_on_a_secondary_host_is_reported_to_the_primary() {
    // faults-vehicle-loss: nobody hears 2, and the scenario says the run goes on.
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run_id = unique("death");
    let (out_a, out_b) = (scratch("a"), scratch("b"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let scenario = "faults-vehicle-loss";
    let a = host_with(
        scenario,
        14.0,
        &run_id,
        "a",
        "plant,leader,topology,recorder",
        &out_a,
        &["--tunnel-listen".into(), endpoint.clone()],
        &[],
    );
    let b = host_with(
        scenario,
        14.0,
        &run_id,
        "b",
        "agents",
        &out_b,
        &["--tunnel-connect".into(), endpoint],
        &[],
    );
    // Three seconds in, agent 2 (on host b, a child of b's launcher) dies.
    let deadline = Instant::now() + Duration::from_secs(60);
    while cohort_tests::lines(&out_a.join("trajectory.csv")) < 1 + 6 * 3000 {
        assert!(Instant::now() < deadline, "the split run did not get going");
        std::thread::sleep(Duration::from_millis(20));
    }
    let agent = cohort_tests::find_child(b.id(), &["cohort-agent", "--vehicle", "2"])
        .expect("agent 2 on host b");
    cohort_tests::signal(agent, libc::SIGKILL);
    let (status_a, text_a) = finish(a, Duration::from_secs(120));
    let (status_b, text_b) = finish(b, Duration::from_secs(60));
    assert!(status_a.success(), "host a failed ({status_a}):\n{text_a}");
    assert!(status_b.success(), "host b failed ({status_b}):\n{text_b}");
    assert!(
        text_a.contains(&format!("agent-2 (pid {agent}, host b)"))
            && text_a.contains("the run goes on"),
        "the primary names the secondary's dead agent:\n{text_a}"
    );
    assert!(text_b.contains("reported to the primary host"), "{text_b}");
    let s = json_summary(&out_a);
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["lost_vehicles"], serde_json::json!([2, 5]), "{s}");
    assert_eq!(s["process_failure"]["host"], "b", "{s}");
    assert_eq!(s["process_failure"]["survived"], true, "{s}");
    no_leftovers(&run_id);
}
