//! The test kit of cohort's end-to-end tests (this package's `tests/`, and the tunnel's):
//! the real binaries found next to the test executable, unique run ids and scratch
//! folders (so test binaries running at once never collide), `cohort run` with a timeout,
//! the children of a process from `/proc`, output text for assertion messages, and a
//! Python agent taking a vehicle's place in a run ([`python_agent`]), and a Foxglove
//! WebSocket client for `cohort view` ([`foxglove_client`]). Tests signal only
//! their own children, by pid, and spawn them guarded ([`guard`]): a failing test's
//! children die with it.

#[cfg(feature = "foxglove-client")]
pub mod foxglove_client;
pub mod guard;
pub mod python_agent;

pub use guard::SpawnGuarded;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::LazyLock;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// The binaries the end-to-end tests run, all built from the `cohort` package.
pub const BINARIES: [&str; 7] = [
    "cohort",
    "cohort-plant",
    "cohort-leader",
    "cohort-topology",
    "cohort-recorder",
    "cohort-agent",
    "cohort-bench-peer",
];

/// The folder of the binaries: the profile folder of the target directory the test
/// executable runs from (`target/<profile>/deps/<test>` -> `target/<profile>`), which is
/// where cargo puts the `cohort` package's binaries. `cargo test --workspace` builds them
/// before any test runs (the `cohort` package has tests of its own); a test run alone,
/// without them, builds them first with the cargo that runs it.
pub fn bin_dir() -> &'static Path {
    static DIR: LazyLock<PathBuf> = LazyLock::new(|| {
        let exe = std::env::current_exe().expect("the test executable's path");
        let profile = exe
            .parent()
            .and_then(Path::parent)
            .expect("a test executable lives in target/<profile>/deps")
            .to_path_buf();
        let complete = |dir: &Path| BINARIES.iter().all(|b| dir.join(b).is_file());
        if !complete(&profile) {
            build_binaries(&profile);
        }
        assert!(
            complete(&profile),
            "the binaries {BINARIES:?} are not in {}: build them with `cargo build --workspace`",
            profile.display()
        );
        profile
    });
    &DIR
}

/// Builds the `cohort` package's binaries into the profile folder `profile` with the
/// cargo that runs the tests (`$CARGO`).
fn build_binaries(profile: &Path) {
    let Some(cargo) = std::env::var_os("CARGO") else {
        return;
    };
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "-p", "cohort", "--bins", "--manifest-path"])
        .arg(&manifest);
    if profile.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    if let Some(target) = profile.parent() {
        cmd.arg("--target-dir").arg(target);
    }
    let _ = cmd.status();
}

/// The path of binary `name` (one of [`BINARIES`], or `cohort-tunnel` when built).
pub fn bin(name: &str) -> PathBuf {
    bin_dir().join(name)
}

/// The `cohort` binary.
pub static COHORT: LazyLock<PathBuf> = LazyLock::new(|| bin("cohort"));

/// A run id / name unique across test binaries (their pid) and within one (a counter).
pub fn unique(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "t{}-{tag}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    )
}

/// An empty scratch folder path under the temp dir (not created). The test binary
/// removes it when it exits, unless one of its tests failed (then the folders stay for a
/// look, and the binary lists them) or `COHORT_KEEP_SCRATCH` is set.
pub fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cohort-test-{}", unique(tag)));
    let _ = std::fs::remove_dir_all(&dir);
    scratch::track(&dir);
    dir
}

/// The scratch folders of this test binary, removed at its exit.
mod scratch {
    use std::path::{Path, PathBuf};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Mutex, Once};

    static MADE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
    /// A test panicked (a failed assertion, or a negative control's expected panic: then
    /// the folders stay too, which costs only disk).
    static PANICKED: AtomicBool = AtomicBool::new(false);

    pub(super) fn track(dir: &Path) {
        static HOOKS: Once = Once::new();
        HOOKS.call_once(|| {
            let before = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| {
                PANICKED.store(true, Ordering::SeqCst);
                before(info);
            }));
            // SAFETY: registers a plain `extern "C" fn` without arguments; the test
            // harness's exit (normal or `process::exit`) runs it once.
            unsafe { libc::atexit(remove_at_exit) };
        });
        MADE.lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(dir.to_path_buf());
    }

    extern "C" fn remove_at_exit() {
        let made = std::mem::take(&mut *MADE.lock().unwrap_or_else(|e| e.into_inner()));
        let kept: Vec<_> = made.into_iter().filter(|d| d.exists()).collect();
        if kept.is_empty() {
            return;
        }
        if PANICKED.load(Ordering::SeqCst) || std::env::var_os("COHORT_KEEP_SCRATCH").is_some() {
            eprintln!("scratch folders kept ({}):", kept.len());
            for d in &kept {
                eprintln!("  {}", d.display());
            }
            return;
        }
        for d in kept {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// `cohort run <scenario> --engine <engine> --quiet --out <out> <extra...>`.
pub fn run_cmd(scenario: &str, engine: &str, out: &Path, extra: &[&str]) -> Command {
    let mut cmd = loud_run_cmd(scenario, engine, out, extra);
    cmd.arg("--quiet");
    cmd
}

/// [`run_cmd`] without `--quiet`: the run prints its end-of-run tables.
pub fn loud_run_cmd(scenario: &str, engine: &str, out: &Path, extra: &[&str]) -> Command {
    let mut cmd = Command::new(&*COHORT);
    cmd.args(["run", scenario, "--engine", engine, "--out"])
        .arg(out)
        .args(extra);
    cmd
}

/// Runs `cmd` to its end and collects its output, killing it (our own child, by pid)
/// if it hangs past `timeout`.
pub fn output_timeout(mut cmd: Command, timeout: Duration) -> Output {
    let child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning");
    wait_output(child, timeout)
}

/// Waits for `child` (spawned with piped output) and collects its output, killing it
/// (our own child, by pid) if it hangs past `timeout`.
pub fn wait_output(child: Child, timeout: Duration) -> Output {
    let pid = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(timeout) {
        Ok(out) => {
            guard::unguard(pid);
            out.expect("collecting output")
        }
        Err(_) => {
            signal(pid, libc::SIGKILL);
            panic!("process {pid} did not end within {timeout:?}");
        }
    }
}

/// Sends `sig` to `pid`: one of our own children, or a child of one.
pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) has no memory-safety preconditions; the callers pass pids of
    // processes they started (or found as children of those just now).
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

/// `cohort <args>` to its end (at most two minutes).
pub fn cohort(args: &[&str]) -> Output {
    let mut cmd = Command::new(&*COHORT);
    cmd.args(args);
    output_timeout(cmd, Duration::from_secs(120))
}

/// `cohort replay <run_dir> --out <out> --quiet` to its end.
pub fn replay(run_dir: &Path, out: &Path) -> Output {
    cohort(&[
        "replay",
        &run_dir.to_string_lossy(),
        "--out",
        &out.to_string_lossy(),
        "--quiet",
    ])
}

/// Newlines in `path` (0 if it is not there yet).
pub fn lines(path: &Path) -> usize {
    std::fs::read(path)
        .map(|b| b.iter().filter(|&&c| c == b'\n').count())
        .unwrap_or(0)
}

/// The simulated time (`t`) of the last whole row of a run folder's `trajectory.csv`, if
/// it has one: how far a run has come, also when its recorder could not keep every tick
/// (a realtime recorder starved by the processes of several hosts on two cores).
pub fn recorded_time(out: &Path) -> Option<f64> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let mut file = std::fs::File::open(out.join("trajectory.csv")).ok()?;
    let len = file.metadata().ok()?.len();
    file.seek(SeekFrom::Start(len.saturating_sub(8192))).ok()?;
    let mut tail = Vec::new();
    file.read_to_end(&mut tail).ok()?;
    let whole = &tail[..tail.iter().rposition(|&c| c == b'\n')?];
    let last = whole.rsplit(|&c| c == b'\n').next()?;
    let t = std::str::from_utf8(last).ok()?.split(',').nth(1)?;
    t.parse().ok()
}

/// Waits until a run folder's trajectory reaches simulated time `t` (see
/// [`recorded_time`]); panics naming `what` after `timeout`.
pub fn wait_recorded(out: &Path, t: f64, timeout: Duration, what: &str) {
    let deadline = Instant::now() + timeout;
    while recorded_time(out).is_none_or(|at| at < t) {
        assert!(
            Instant::now() < deadline,
            "{what}: its trajectory did not reach t = {t} s within {timeout:?} (last row at {:?})",
            recorded_time(out)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A file's bytes.
pub fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// The run folder's `summary.json`.
pub fn summary(out: &Path) -> serde_json::Value {
    let bytes = read(&out.join("summary.json"));
    serde_json::from_slice(&bytes).expect("summary.json parses")
}

/// The run's shared-memory files are gone.
pub fn assert_no_shm(run_id: &str) {
    let prefix = format!("cohort_{run_id}_");
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.starts_with(&prefix))
        .collect();
    assert!(
        left.is_empty(),
        "run {run_id} left /dev/shm files: {left:?}"
    );
}

/// Starts `cohort run <scenario> --engine processes --run-id <id> <extra>` in the
/// background (output piped) and waits until it has recorded `ticks` ticks of its `m`
/// followers.
pub fn start_run(
    scenario: &str,
    out: &Path,
    id: &str,
    extra: &[&str],
    m: usize,
    ticks: usize,
) -> Child {
    let mut cmd = run_cmd(scenario, "processes", out, &["--run-id", id]);
    cmd.args(extra);
    start(cmd, out, id, m, ticks)
}

/// [`start_run`] of the command `cmd` (`cohort run ...`, see [`run_cmd`]).
pub fn start(mut cmd: Command, out: &Path, id: &str, m: usize, ticks: usize) -> Child {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning cohort run");
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while lines(&out.join("trajectory.csv")) < 1 + (m + 1) * ticks {
        if std::time::Instant::now() > deadline || child.try_wait().ok().flatten().is_some() {
            let _ = child.kill();
            let o = child.wait_with_output().ok();
            panic!(
                "the run {id} did not get going: {}",
                o.map(|o| text(&o)).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child
}

/// stdout and stderr of a finished command, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `cohort run` that must succeed within `timeout`.
pub fn run_ok(scenario: &str, engine: &str, out: &Path, extra: &[&str], timeout: Duration) {
    let o = output_timeout(run_cmd(scenario, engine, out, extra), timeout);
    assert!(
        o.status.success(),
        "cohort run {scenario} --engine {engine} failed ({}):\n{}",
        o.status,
        text(&o)
    );
}

/// Pids of all children of `parent` (from `/proc`).
pub fn children_of(parent: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // The fields after the command name (which is in parentheses): state, ppid, ...
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(parent) {
            out.push(pid);
        }
    }
    out
}

/// The child of `parent` whose program path ends with `words[0]` and whose arguments
/// hold `words[1..]` consecutively, e.g. `["cohort-agent", "--vehicle", "2"]`.
pub fn find_child(parent: u32, words: &[&str]) -> Option<u32> {
    children_of(parent).into_iter().find(|pid| {
        let Ok(cmdline) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
            return false;
        };
        let args: Vec<String> = cmdline
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let program = args.first().is_some_and(|a| a.ends_with(words[0]));
        program && (words.len() == 1 || args.windows(words.len() - 1).any(|w| w == &words[1..]))
    })
}

/// `pid` and all its descendants (from `/proc`).
pub fn tree(pid: u32) -> Vec<u32> {
    let mut all = vec![pid];
    let mut i = 0;
    while i < all.len() {
        for child in children_of(all[i]) {
            if !all.contains(&child) {
                all.push(child);
            }
        }
        i += 1;
    }
    all
}

/// The recovery windows after the stalls a realtime run measured, as `[from, to]` in
/// seconds of the run: the host's (its summary's `realtime.host_stalls`, from the
/// launcher's bare timer loop) and those of the loops of its plant, leader, topology
/// manager and agents (`latency.json`: a loop that did not wake for tens of ms, the CPU
/// taken by others). A stall holds a process for its length and the error takes up to
/// `cohort_runtime`'s `RECOVERY_S` to settle again. The run's own verdict leaves the
/// host's out; the tests leave out every one the run measured, since a shared machine
/// (another test suite running beside this one) stalls processes the host loop does not
/// see, and a stall says nothing about what the links delivered.
pub fn stall_windows(out: &Path, recovery_s: f64) -> Vec<(f64, f64)> {
    let mut windows: Vec<(f64, f64)> = summary(out)["realtime"]["host_stalls"]
        .as_array()
        .map(|s| s.iter().map(|s| stall_window(s, recovery_s)).collect())
        .unwrap_or_default();
    windows.extend(loop_stall_windows(out, recovery_s));
    windows
}

/// The recovery windows of the stalls of the loops whose timing reports a run folder's
/// `latency/` holds (every realtime process of that host but the recorder; a secondary
/// host of a split run has its own folder).
pub fn loop_stall_windows(out: &Path, recovery_s: f64) -> Vec<(f64, f64)> {
    let mut windows = Vec::new();
    for entry in std::fs::read_dir(out.join("latency"))
        .into_iter()
        .flatten()
        .flatten()
    {
        let path = entry.path();
        if path.file_stem().is_some_and(|s| s == "recorder") {
            continue;
        }
        let Ok(bytes) = std::fs::read(&path) else {
            continue;
        };
        if let Ok(part) = serde_json::from_slice::<serde_json::Value>(&bytes)
            && let Some(stalls) = part["stalls"].as_array()
        {
            windows.extend(stalls.iter().map(|s| stall_window(s, recovery_s)));
        }
    }
    windows
}

fn stall_window(stall: &serde_json::Value, recovery_s: f64) -> (f64, f64) {
    let t = stall["t"].as_f64().unwrap_or(0.0);
    let len = stall["length_ms"].as_f64().unwrap_or(0.0) * 1e-3;
    (t - 0.005, t + len + recovery_s)
}

/// The followers' errors of a run folder's `trajectory.csv` from time `from` on, outside
/// `windows`: `(t, position error, |heading error|)` per row, and how many rows the
/// windows left out.
pub fn errors_after(
    out: &Path,
    from: f64,
    windows: &[(f64, f64)],
) -> (Vec<(f64, f64, f64)>, usize) {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    let mut rows = text.lines();
    let head: Vec<&str> = rows.next().expect("header").split(',').collect();
    let col = |name: &str| head.iter().position(|c| *c == name).expect(name);
    let (c_t, c_v, c_p, c_h) = (
        col("t"),
        col("vehicle"),
        col("position_error"),
        col("heading_error"),
    );
    let (mut kept, mut left_out) = (Vec::new(), 0);
    for r in rows {
        let f: Vec<&str> = r.split(',').collect();
        let num = |c: usize| f[c].parse::<f64>().unwrap_or(f64::NAN);
        let t = num(c_t);
        if f[c_v] == "0" || t < from {
            continue;
        }
        if windows.iter().any(|&(a, b)| (a..=b).contains(&t)) {
            left_out += 1;
            continue;
        }
        kept.push((t, num(c_p), num(c_h).abs()));
    }
    (kept, left_out)
}

/// Asserts that a realtime run folder stays within the band the realtime tests hold every
/// run to: the run's own tolerance (three times the band of the same control timing
/// emulated in process without jitter, written into summary.json by the launcher), at
/// least 0.15 m and 0.03 rad, as the 99th percentile of the errors from `settle` s on,
/// outside the recovery windows (`recovery_s`) of every stall the run measured; never
/// beyond 2 m (the leader's circle: the formation has lost it); and a verdict that agrees.
pub fn assert_in_realtime_band(out: &Path, settle: f64, recovery_s: f64) {
    let summary = summary(out);
    // The tolerance: the run's own, three times the band of the same control timing
    // emulated in process without jitter (at least 0.15 m and 0.03 rad, as always).
    let rt = &summary["realtime"];
    assert_eq!(rt["tolerance_source"], "emulated", "{rt}");
    let band = rt["emulated_band"].as_array().expect("the emulated band");
    let (band_pos, band_head) = (
        band[0].as_f64().unwrap_or(f64::NAN),
        band[1].as_f64().unwrap_or(f64::NAN),
    );
    let tolerance = summary["tolerance"].as_f64().unwrap_or(f64::NAN);
    assert!(
        (tolerance - (3.0 * band_pos).max(0.03)).abs() < 1e-12,
        "tolerance {tolerance} is 3x the emulated band {band_pos}"
    );
    let pos_tol = tolerance.max(0.15);
    let head_tol = (3.0 * band_head).max(0.03);
    // Stalls (the host's, seen by the launcher's bare timer loop, and those of the run's
    // own loops) hold processes for their length, and the error takes up to RECOVERY_S
    // to settle again: the band is measured outside those windows.
    let stalls = stall_windows(out, recovery_s);
    let (rows, excused) = errors_after(out, settle, &stalls);
    assert!(
        rows.len() > 1000,
        "too few rows after the settle time outside host stalls"
    );
    let mut pos: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let mut head: Vec<f64> = rows.iter().map(|r| r.2).collect();
    let (pos99, head99) = (percentile(&mut pos, 99), percentile(&mut head, 99));
    let pos_max = pos.last().copied().unwrap_or(f64::NAN);
    eprintln!(
        "realtime: position p99 {pos99:.4} m, max {pos_max:.4} m (tolerance {pos_tol:.4}, 3x the emulated band); heading p99 {head99:.4} rad (tolerance {head_tol:.4}); {} stalls, {excused} rows in their windows left out",
        stalls.len()
    );
    assert!(
        pos99 < pos_tol,
        "position error p99 after settle {pos99} m >= {pos_tol} m"
    );
    assert!(
        head99 < head_tol,
        "heading error p99 after settle {head99} rad >= {head_tol} rad"
    );
    // Not a convergence bound but a "did not lose the leader" one; 2 m is the leader's
    // circle radius, beyond which the formation has lost it.
    assert!(
        pos_max < 2.0,
        "position error after settle reached {pos_max} m outside host stalls"
    );
    // The run's verdict agrees: met, unless an excursion did not follow a host stall.
    let excursions = summary["excursions"].as_array().expect("excursions");
    let unexplained = excursions
        .iter()
        .filter(|e| e["after_host_stall"].is_null())
        .count();
    assert_eq!(
        summary["bound_met"].as_bool(),
        Some(
            unexplained == 0
                && summary["excursion_count"].as_u64() == Some(excursions.len() as u64)
        ),
        "{summary}"
    );
}

/// The `p`-th percentile (0..=100) of `values` (sorted here).
pub fn percentile(values: &mut [f64], p: usize) -> f64 {
    assert!(!values.is_empty(), "no values");
    values.sort_by(f64::total_cmp);
    values[(values.len() - 1) * p / 100]
}

/// The file where [`skip`] lists the tests that could not run here: `.ci/run` fails when
/// it is not empty, so a skipped test is never taken for a passed one in CI.
pub fn skipped_list() -> PathBuf {
    bin_dir().join("cohort-skipped-tests.txt")
}

/// Records that the calling test could not run on this machine, and why (it then
/// returns without asserting anything). Printed, and listed in [`skipped_list`].
pub fn skip(test: &str, why: &str) {
    use std::io::Write as _;
    eprintln!("SKIPPED {test}: {why}");
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(skipped_list())
    {
        let _ = writeln!(f, "{test}: {why}");
    }
}

/// The Python interpreter of a virtual environment holding this checkout's cohort package
/// (`python/`) and its pinned dependencies, as `python/setup-venv.sh` makes it (what
/// `.ci/run` does before the tests): `$COHORT_PYTHON` if set, else
/// `<target>/python-venv/bin/python`, made on first use, and remade when the installed
/// package differs from the checkout's. `Err` says why there is none (no `python3`, no
/// package registry): the caller [`skip`]s.
pub fn python() -> Result<PathBuf, String> {
    static PYTHON: LazyLock<Result<PathBuf, String>> = LazyLock::new(make_python);
    PYTHON.clone()
}

/// The checkout's Python package folder.
pub fn python_package() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../python")
}

fn make_python() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("COHORT_PYTHON") {
        return Ok(PathBuf::from(p));
    }
    let target = bin_dir()
        .parent()
        .ok_or("the target directory")?
        .to_path_buf();
    let venv = target.join("python-venv");
    let python = venv.join("bin/python");
    // One maker at a time across test binaries (an advisory lock next to the venv).
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(target.join("python-venv.lock"))
        .map_err(|e| format!("the venv lock: {e}"))?;
    // SAFETY: flock on an open descriptor we own; released when `lock` is closed.
    unsafe {
        libc::flock(std::os::fd::AsRawFd::as_raw_fd(&lock), libc::LOCK_EX);
    }
    if python.is_file() && installed_is_current(&python) {
        return Ok(python);
    }
    let setup = python_package().join("setup-venv.sh");
    let o = Command::new("bash")
        .arg(&setup)
        .arg(&venv)
        .output()
        .map_err(|e| format!("running {}: {e}", setup.display()))?;
    if !o.status.success() || !python.is_file() {
        return Err(format!(
            "{} failed: {}",
            setup.display(),
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    Ok(python)
}

/// Whether the package installed in the venv of `python` is file for file the checkout's.
fn installed_is_current(python: &Path) -> bool {
    let o = Command::new(python)
        .current_dir("/")
        .args([
            "-c",
            // pyarrow: requirements-test.txt (a venv made before it is remade).
            "import cohort, os, pyarrow; print(os.path.dirname(cohort.__file__))",
        ])
        .output();
    let Ok(o) = o else { return false };
    if !o.status.success() {
        return false;
    }
    let installed = PathBuf::from(String::from_utf8_lossy(&o.stdout).trim());
    let source = python_package().join("cohort");
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(source.join(&rel)) else {
            return false;
        };
        for e in entries.flatten() {
            let name = e.file_name();
            let rel = rel.join(&name);
            if e.path().is_dir() {
                if name != "__pycache__" {
                    stack.push(rel);
                }
            } else if std::fs::read(source.join(&rel)).ok()
                != std::fs::read(installed.join(&rel)).ok()
            {
                return false;
            }
        }
    }
    true
}
