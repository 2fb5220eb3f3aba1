//! What a hostile probe of cohort found broken, each fixed and kept so: a race on the
//! run folder's scenario, absurd scenario files, a lockstep run that hangs silently, a
//! stray subscriber, a full disk, a second Unix user.

use cohort_tests::SpawnGuarded;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cohort_ipc::{IpcError, Run};
use cohort_tests::{
    COHORT, assert_no_shm, cohort, find_child, run_cmd, scratch, signal, start_run, summary, text,
    unique, wait_output,
};

const TIMEOUT: Duration = Duration::from_secs(120);

#[test]
fn forty_short_runs_in_a_row_all_start() {
    // The launcher wrote scenario.toml and the recorder rewrote it while the other roles
    // read it: about 2% of runs failed with "missing field 'name'".
    let base = scratch("forty");
    for i in 0..40 {
        let out = base.join(i.to_string());
        let o = cohort_tests::output_timeout(
            run_cmd("sim2-novel", "processes", &out, &["--duration", "0.2"]),
            TIMEOUT,
        );
        assert!(o.status.success(), "run {i} failed: {}", text(&o));
    }
    let _ = std::fs::remove_dir_all(&base);
}

/// Runs `cmd` to its end and returns its exit status, wall time and peak resident
/// memory (KiB) from `wait4`.
// The child is reaped by wait4 (which also returns its rusage), not by `Child::wait`.
#[allow(clippy::zombie_processes)]
fn measured(mut cmd: Command) -> (std::process::ExitStatus, Duration, i64, String) {
    use std::os::unix::process::ExitStatusExt;
    let started = Instant::now();
    let child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning");
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: an all-zero rusage is valid; wait4 fills it for our own child `pid`.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `pid` is our child, `status` and `usage` are valid for writing.
    let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(rc, pid, "wait4");
    let mut err = String::new();
    if let Some(mut e) = child.stderr {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    (
        std::process::ExitStatus::from_raw(status),
        started.elapsed(),
        usage.ru_maxrss,
        err,
    )
}

#[test]
fn a_deeply_nested_scenario_is_refused_at_once() {
    let dir = scratch("nested");
    std::fs::create_dir_all(&dir).expect("scratch");
    for (name, text) in [
        (
            "arrays.toml",
            format!(
                "name = \"a\"\nx = {}{}\n",
                "[".repeat(10_000),
                "]".repeat(10_000)
            ),
        ),
        (
            "tables.toml",
            format!(
                "name = \"a\"\nx = {}1{}\n",
                "{a=".repeat(5_000),
                "}".repeat(5_000)
            ),
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("writing the file");
        for command in ["validate", "run"] {
            let mut cmd = Command::new(&*COHORT);
            cmd.arg(command).arg(&path);
            let (status, took, rss_kib, err) = measured(cmd);
            assert_eq!(status.code(), Some(2), "{command} {name}: {err}");
            assert!(
                err.contains("32"),
                "{command} {name}: the message names the limit: {err}"
            );
            assert!(
                took < Duration::from_secs(1),
                "{command} {name}: took {took:?}"
            );
            assert!(rss_kib < 100 * 1024, "{command} {name}: {rss_kib} KiB");
        }
    }
    // A file past the size limit, and an endless one.
    let big = dir.join("big.toml");
    std::fs::write(&big, format!("name = \"a\"\n# {}\n", "x".repeat(2 << 20))).expect("write");
    for path in [big.as_path(), Path::new("/dev/zero")] {
        let o = cohort(&["validate", &path.display().to_string()]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(
            text(&o).contains("MiB"),
            "the message names the limit: {}",
            text(&o)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_absurdly_long_run_is_warned_about() {
    let dir = scratch("long");
    std::fs::create_dir_all(&dir).expect("scratch");
    let text_of = |from: &str, to: &str| -> String {
        let base = cohort_scenario::builtin("sim2-novel")
            .expect("built-in")
            .toml;
        assert!(base.contains(from), "{from}");
        base.replacen(from, to, 1)
    };
    for (name, toml, code) in [
        (
            "ticks.toml",
            text_of("duration = 20.0", "duration = 1e12"),
            "long-run",
        ),
        (
            "size.toml",
            text_of("dt = 0.001", "dt = 1e-9"),
            "large-recording",
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, toml).expect("write");
        let o = cohort(&["validate", &path.display().to_string()]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).contains(code), "{name} warns {code}: {}", text(&o));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stopped_process_in_lockstep_is_reported_and_the_run_ends_on_the_stall_timeout() {
    let out = scratch("stall");
    let id = unique("stall");
    let child = start_run(
        "sim2-novel",
        &out,
        &id,
        &["--watchdog", "1", "--stall-timeout", "4"],
        5,
        300,
    );
    let agent = find_child(child.id(), &["cohort-agent", "--vehicle", "3"]).expect("agent 3");
    let stopped = Instant::now();
    signal(agent, libc::SIGSTOP);
    let o = wait_output(child, TIMEOUT);
    let said = text(&o);
    assert!(!o.status.success(), "a stalled run fails: {said}");
    assert!(
        stopped.elapsed() < Duration::from_secs(30),
        "the stall timeout ended the run"
    );
    // The plant waits for vehicle 3's command: the watchdog says so, then the timeout.
    assert!(
        said.contains("no progress for") && said.contains("plant: waiting"),
        "the watchdog says who waits for what: {said}"
    );
    assert!(said.contains("stalled"), "{said}");
    let s = summary(&out);
    assert!(
        s["outcome"]
            .as_str()
            .unwrap_or("")
            .starts_with("aborted: stalled"),
        "{s}"
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_subscriber_that_does_not_read_is_named_by_the_watchdog() {
    // The recorder stopped: its queues fill, and the plant is held delivering to it.
    let out = scratch("pressure");
    let id = unique("pressure");
    let child = start_run(
        "sim2-novel",
        &out,
        &id,
        &["--watchdog", "1", "--stall-timeout", "5"],
        5,
        300,
    );
    let recorder = find_child(child.id(), &["cohort-recorder"]).expect("the recorder");
    signal(recorder, libc::SIGSTOP);
    let o = wait_output(child, TIMEOUT);
    let said = text(&o);
    assert!(
        said.contains("delivering on")
            && said.contains(&format!("node 'recorder', pid {recorder}")),
        "the watchdog names the subscriber that does not read: {said}"
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_stray_subscriber_cannot_attach_to_a_lockstep_run() {
    let out = scratch("stray");
    let id = unique("stray");
    let child = start_run("sim2-novel", &out, &id, &["--duration", "6"], 5, 200);
    let run = Run::join(&id, "stray", 5).expect("joining the run");
    let got =
        run.subscriber::<cohort_ipc_schema::Command>(cohort_ipc_schema::Service::Command(3), 4);
    assert!(
        matches!(&got, Err(IpcError::Iceoryx { detail, .. }) if detail.contains("ExceedsMaxSupportedSubscribers")),
        "every subscriber slot of a command service is a role's: {:?}",
        got.err()
    );
    drop(got);
    drop(run);
    let o = wait_output(child, TIMEOUT);
    assert!(
        o.status.success(),
        "the run goes on undisturbed: {}",
        text(&o)
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&out);
}

/// A tmpfs of `kib` KiB mounted on a fresh folder, or why not.
fn small_tmpfs(kib: u64) -> Result<std::path::PathBuf, String> {
    let dir = scratch("tmpfs");
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let o = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
        .arg(&dir)
        .output()
        .map_err(|e| format!("mount: {e}"))?;
    if o.status.success() {
        Ok(dir)
    } else {
        Err(String::from_utf8_lossy(&o.stderr).into_owned())
    }
}

fn unmount(dir: &Path) {
    let _ = Command::new("umount").arg(dir).status();
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_full_disk_ends_the_run_naming_the_file_and_tears_no_row() {
    let disk = match small_tmpfs(600) {
        Ok(d) => d,
        Err(why) => {
            cohort_tests::skip("a_full_disk", &format!("cannot mount a tmpfs here: {why}"));
            return;
        }
    };
    for engine in ["processes", "in-process"] {
        let out = disk.join(engine);
        let id = unique("full");
        let o = cohort_tests::output_timeout(
            run_cmd(
                "sim2-novel",
                engine,
                &out,
                &["--run-id", &id, "--duration", "10"],
            ),
            TIMEOUT,
        );
        let said = text(&o);
        assert_eq!(o.status.code(), Some(1), "{engine}: {said}");
        assert!(
            said.contains("trajectory.csv") && said.contains("No space left on device"),
            "{engine}: the message names the file and why: {said}"
        );
        assert!(!said.contains("panicked"), "{engine}: {said}");
        if engine == "in-process" {
            assert_eq!(
                said.matches("No space left on device").count(),
                1,
                "the in-process engine says it once: {said}"
            );
        }
        // Every row that made it is whole.
        let csv = std::fs::read(out.join("trajectory.csv")).expect("trajectory.csv");
        assert_eq!(csv.last(), Some(&b'\n'), "{engine}: the last row is whole");
        let text = String::from_utf8_lossy(&csv);
        let mut rows = text.lines();
        let fields = rows.next().map(|h| h.split(',').count()).unwrap_or(0);
        assert!(
            rows.all(|r| r.split(',').count() == fields),
            "{engine}: a torn row"
        );
        assert_no_shm(&id);
        let _ = std::fs::remove_dir_all(&out);
    }
    unmount(&disk);
}

/// User `nobody`, with copies of cohort's binaries it may run and a folder of its own.
struct Nobody {
    home: std::path::PathBuf,
    bin: std::path::PathBuf,
}

/// `nobody`'s uid and gid.
const NOBODY: u32 = 65534;

impl Nobody {
    /// Sets `nobody` up, or `None` (the test skipped) if this process may not switch user.
    fn new(test: &str) -> Option<Nobody> {
        use std::os::unix::fs::PermissionsExt;
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            cohort_tests::skip(test, "switching user needs root");
            return None;
        }
        let home = scratch("user-nobody");
        std::fs::create_dir_all(&home).expect("scratch");
        std::fs::set_permissions(&home, std::fs::Permissions::from_mode(0o777)).expect("chmod");
        // The binaries must be readable and executable by `nobody`, which a checkout under
        // a private folder (a home folder, `mktemp -d`) is not: copies in a folder it may
        // read.
        let bin = home.join("bin");
        std::fs::create_dir_all(&bin).expect("scratch");
        std::fs::set_permissions(&bin, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        let mut binaries: Vec<&str> = cohort_ipc_schema::Role::all(1)
            .map(|r| r.binary())
            .collect();
        binaries.push("cohort");
        for name in binaries {
            let from = COHORT.with_file_name(name);
            std::fs::copy(&from, bin.join(name))
                .unwrap_or_else(|e| panic!("copying {}: {e}", from.display()));
            std::fs::set_permissions(bin.join(name), std::fs::Permissions::from_mode(0o755))
                .expect("chmod");
        }
        let nobody = Nobody { home, bin };
        let probe = nobody.command().arg("--version").output();
        assert!(
            probe.as_ref().is_ok_and(|o| o.status.success()),
            "user nobody can run the copies in {}: {probe:?}",
            nobody.bin.display()
        );
        Some(nobody)
    }

    /// `cohort`, run as `nobody`, with its own iceoryx2 root.
    fn command(&self) -> Command {
        use std::os::unix::process::CommandExt;
        let mut cmd = Command::new(self.bin.join("cohort"));
        cmd.uid(NOBODY)
            .gid(NOBODY)
            .env("HOME", &self.home)
            .env_remove("COHORT_IOX2_ROOT");
        cmd
    }

    /// `cohort run sim2-novel` as `nobody`, into its run folder `out`.
    fn run(&self, out: &str, id: &str, duration: &str) -> Command {
        let mut cmd = self.command();
        cmd.args([
            "run",
            "sim2-novel",
            "--engine",
            "processes",
            "--quiet",
            "--out",
        ])
        .arg(self.home.join(out))
        .args(["--duration", duration, "--run-id", id]);
        cmd
    }
}

impl Drop for Nobody {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.home);
    }
}

#[test]
fn a_second_unix_user_runs_beside_the_first() {
    let Some(nobody) = Nobody::new("a_second_unix_user") else {
        return;
    };
    // This user first (its records under its own root folder), then `nobody`.
    let mine = scratch("user-root");
    cohort_tests::run_ok(
        "sim2-novel",
        "processes",
        &mine,
        &["--duration", "0.2"],
        TIMEOUT,
    );
    let id = unique("nobody");
    let o = cohort_tests::output_timeout(nobody.run("run", &id, "0.2"), TIMEOUT);
    let said = text(&o);
    assert!(o.status.success(), "a second user's run: {said}");
    assert!(!said.contains("InsufficientPermissions"), "{said}");
    assert!(
        Path::new("/tmp/cohort-65534/iceoryx2").is_dir(),
        "its own root folder"
    );
    assert_no_shm(&id);
    let _ = std::fs::remove_dir_all(&mine);
}

/// Whether `/dev/shm` holds a file of run `id` owned by `uid`.
fn has_shm_of(id: &str, uid: u32) -> bool {
    use std::os::unix::fs::MetadataExt;
    let prefix = cohort_ipc_schema::domain_prefix(id);
    std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .any(|e| {
            e.file_name().to_string_lossy().starts_with(&prefix)
                && e.metadata().is_ok_and(|m| m.uid() == uid)
        })
}

/// Asserts that `o` is the refusal of a run id another user's run holds.
fn assert_refused(o: &std::process::Output, id: &str, owner: u32, who: &str) {
    let said = text(o);
    assert_eq!(o.status.code(), Some(1), "{who}: {said}");
    assert!(
        said.contains("is in use by another Unix user")
            && said.contains(&format!("/dev/shm/cohort_{id}_"))
            && said.contains(&format!("belongs to uid {owner}")),
        "{who}: the refusal says why and which file is in the way: {said}"
    );
    assert!(!said.contains("InternalError"), "{who}: {said}");
}

#[test]
fn two_unix_users_share_a_run_id_in_turn_and_are_refused_at_the_same_time() {
    let Some(nobody) = Nobody::new("two_unix_users_share_a_run_id") else {
        return;
    };
    // In turn: root's run leaves nothing behind, so `nobody` may use the id after it.
    let id = unique("users-turn");
    let mine = scratch("users-turn");
    cohort_tests::run_ok(
        "sim2-novel",
        "processes",
        &mine,
        &["--duration", "0.2", "--run-id", &id],
        TIMEOUT,
    );
    assert_no_shm(&id);
    let o = cohort_tests::output_timeout(nobody.run("turn", &id, "0.2"), TIMEOUT);
    assert!(o.status.success(), "nobody after root: {}", text(&o));
    assert_no_shm(&id);

    // At the same time: root's run holds the id, `nobody` is refused (iceoryx2's files are
    // named by the run id only, and root's are closed to it) and root's run goes on.
    let id = unique("users-live");
    let mine = scratch("users-live");
    let child = start_run("sim2-novel", &mine, &id, &["--duration", "6"], 5, 200);
    let o = cohort_tests::output_timeout(nobody.run("live", &id, "0.2"), TIMEOUT);
    assert_refused(&o, &id, 0, "nobody beside root");
    let o = wait_output(child, TIMEOUT);
    assert!(o.status.success(), "root's run goes on: {}", text(&o));
    assert_no_shm(&id);
    // Control: the same command of nobody's runs once root's run is over.
    let o = cohort_tests::output_timeout(nobody.run("after", &id, "0.2"), TIMEOUT);
    assert!(o.status.success(), "nobody after root's run: {}", text(&o));
    assert_no_shm(&id);

    // The other way round: root, which could open nobody's files, must not join its run.
    let id = unique("users-root-second");
    let child = nobody
        .run("first", &id, "6")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_guarded()
        .expect("spawning nobody's run");
    let started = Instant::now();
    while !has_shm_of(&id, NOBODY) {
        assert!(started.elapsed() < TIMEOUT, "nobody's run did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let root = scratch("users-root-second");
    let o = cohort_tests::output_timeout(
        run_cmd(
            "sim2-novel",
            "processes",
            &root,
            &["--duration", "0.2", "--run-id", &id],
        ),
        TIMEOUT,
    );
    assert_refused(&o, &id, NOBODY, "root beside nobody");
    assert!(!has_shm_of(&id, 0), "root left no file of its own");
    let o = wait_output(child, TIMEOUT);
    assert!(o.status.success(), "nobody's run goes on: {}", text(&o));
    assert_no_shm(&id);
    for dir in [mine, root] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn the_sweep_of_dead_runs_leaves_another_users_files_alone() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        cohort_tests::skip("the_sweep_of_dead_runs", "giving a file away needs root");
        return;
    }
    // A dead run's node counter, an hour old: one of ours, one of nobody's (whose live
    // nodes we cannot see, so its run looks dead to us).
    let counter = |id: &str, uid: u32| {
        let path = Path::new("/dev/shm").join(format!(
            "{}9204dd_node.0_9_3.global_mgmt",
            cohort_ipc_schema::domain_prefix(id)
        ));
        let f = std::fs::File::create(&path).expect("creating the file");
        f.set_modified(std::time::SystemTime::now() - Duration::from_secs(3600))
            .expect("ageing the file");
        std::os::unix::fs::chown(&path, Some(uid), Some(uid)).expect("chown");
        path
    };
    let (mine, theirs) = (unique("sweep-mine"), unique("sweep-theirs"));
    let (my_file, their_file) = (counter(&mine, 0), counter(&theirs, NOBODY));
    let swept = cohort_ipc::housekeeping::sweep_dead_runs(Duration::from_secs(1800));
    // Control: a dead run of ours is swept, so the sweep did look at these files.
    assert!(swept.contains(&mine), "{swept:?}");
    assert!(!my_file.exists(), "our dead run's counter is removed");
    assert!(!swept.contains(&theirs), "{swept:?}");
    assert!(their_file.exists(), "nobody's file is left alone");
    // And a run of ours with that id is refused, naming the file.
    let err = cohort_ipc::domain::run_config(&theirs).expect_err("another user's domain");
    assert!(
        err.to_string().contains(&their_file.display().to_string()),
        "{err}"
    );
    let _ = std::fs::remove_file(&their_file);
    assert!(cohort_ipc::domain::run_config(&theirs).is_ok());
}
