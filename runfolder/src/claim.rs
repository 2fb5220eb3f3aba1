//! Claiming the folder a command writes, so that a run folder belongs to one run and
//! nothing is overwritten unasked: default names that cannot collide ([`default_name`],
//! [`fresh`]), the checks a folder the user gives must pass ([`given`]: never a system
//! folder or a file, never a folder that holds something else, a finished run only when
//! asked to replace it), and the folder's [`RunLock`] for as long as the claim lives.

use std::path::{Component, Path, PathBuf};
use std::time::SystemTime;

use thiserror::Error;

use crate::lock::{LOCK, LockError, RunLock};
use crate::utc::utc_stamp;
use crate::{EVENTS, LOGS, SCENARIO, SUMMARY, TRAJECTORY, TRAJECTORY_PARQUET};

/// Why a folder cannot be written.
#[derive(Debug, Error)]
pub enum ClaimError {
    #[error(
        "{} is a system folder{}: a run writes a folder of its own; give a new folder, \
         e.g. runs/NAME",
        .path.display(),
        resolved_note(.path, .resolved)
    )]
    SystemFolder { path: PathBuf, resolved: PathBuf },
    #[error("{} exists and is not a folder: give a new or empty folder", .path.display())]
    NotAFolder { path: PathBuf },
    #[error(
        "{} is not empty and holds no run (it has {}): give a new or empty folder",
        .path.display(),
        .entries.join(", ")
    )]
    NotEmpty { path: PathBuf, entries: Vec<String> },
    #[error(
        "{} holds {what}: give --force to replace it (its files are deleted first), or \
         another --out",
        .path.display()
    )]
    HoldsRun { path: PathBuf, what: String },
    #[error(transparent)]
    Lock(#[from] LockError),
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

fn resolved_note(path: &Path, resolved: &Path) -> String {
    if path == resolved {
        String::new()
    } else {
        format!(" ({})", resolved.display())
    }
}

impl ClaimError {
    /// Whether the request was refused (exit status 2: another folder will do), rather
    /// than the file system failing (1).
    pub fn is_refusal(&self) -> bool {
        !matches!(
            self,
            ClaimError::Io { .. } | ClaimError::Lock(LockError::Io { .. })
        )
    }

    fn io(path: &Path, source: std::io::Error) -> ClaimError {
        ClaimError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// A folder claimed for one command: created if it was missing, and locked until this
/// is dropped.
#[derive(Debug)]
pub struct Claimed {
    lock: RunLock,
    created: bool,
}

impl Claimed {
    pub fn path(&self) -> &Path {
        self.lock.dir()
    }

    /// For a command that failed before writing anything: removes the folder if this
    /// claim created it and it still holds nothing but its lock file.
    pub fn discard(self) {
        if self.created {
            self.lock.discard();
        }
    }

    /// The lock, for a caller that checks the folder's contents itself.
    pub fn into_lock(self) -> RunLock {
        self.lock
    }
}

/// The entries of a run folder: what makes a folder one (its remains count, too).
const RUN_ENTRIES: [&str; 7] = [
    LOCK,
    SCENARIO,
    SUMMARY,
    EVENTS,
    TRAJECTORY,
    TRAJECTORY_PARQUET,
    LOGS,
];

/// Claims the folder the user gave (`--out`) for `by` (the command, named in its lock).
/// It must be new, empty (a stale lock file aside), or a run folder; a run folder that
/// holds a run (finished, or the remains of one) is refused unless `replace`, and then
/// emptied first, so that the files of two runs never mix. A live holder is refused
/// whatever `replace` says.
pub fn given(path: &Path, by: &str, replace: bool) -> Result<Claimed, ClaimError> {
    refuse_system_folder(path)?;
    let created = match std::fs::metadata(path) {
        Ok(m) if !m.is_dir() => {
            return Err(ClaimError::NotAFolder {
                path: path.to_path_buf(),
            });
        }
        Ok(_) => {
            // Before the lock file is made: a folder of something else stays untouched.
            let entries = entries(path)?;
            if !entries.is_empty() && !entries.iter().any(|e| RUN_ENTRIES.contains(&e.as_str())) {
                return Err(ClaimError::NotEmpty {
                    path: path.to_path_buf(),
                    entries: shown(&entries),
                });
            }
            false
        }
        Err(_) => {
            std::fs::create_dir_all(path).map_err(|e| ClaimError::io(path, e))?;
            true
        }
    };
    let lock = RunLock::acquire(path, by)?;
    // Under the lock, what is there can no longer change under us.
    let held: Vec<String> = entries(path)?.into_iter().filter(|e| e != LOCK).collect();
    if !held.is_empty() {
        if !replace {
            return Err(ClaimError::HoldsRun {
                path: path.to_path_buf(),
                what: describe_run(path, &held),
            });
        }
        for name in &held {
            let p = path.join(name);
            let removed = if p.is_dir() && !p.is_symlink() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
            removed.map_err(|e| ClaimError::io(&p, e))?;
        }
    }
    Ok(Claimed { lock, created })
}

/// Creates and claims a new folder `parent/name` for `by` (a default `--out`): if that
/// name is taken, `name-2`, `name-3`, ... The folder is made with one `mkdir`, which
/// fails if it exists, so two commands never get the same folder however they race.
pub fn fresh(parent: &Path, name: &str, by: &str) -> Result<Claimed, ClaimError> {
    std::fs::create_dir_all(parent).map_err(|e| ClaimError::io(parent, e))?;
    for n in 1..=10_000u32 {
        let candidate = match n {
            1 => parent.join(name),
            n => parent.join(format!("{name}-{n}")),
        };
        match std::fs::create_dir(&candidate) {
            Ok(()) => {
                return Ok(Claimed {
                    lock: RunLock::acquire(&candidate, by)?,
                    created: true,
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(ClaimError::io(&candidate, e)),
        }
    }
    Err(ClaimError::io(
        &parent.join(name),
        std::io::Error::other("10000 folders of this name exist already"),
    ))
}

/// The default name of a command's folder: `<label>-<tags...>-<yyyymmdd-hhmmss>-<pid>`,
/// UTC. The pid makes it unique among commands started in the same second on this
/// machine, and [`fresh`] adds a suffix should it exist anyway.
///
/// `label` (a scenario's `name`, which a scenario file sets to anything) goes through
/// [`name_part`]: sanitised rather than checked against the run-id rule, because refusing
/// a valid scenario over the name of a folder the user did not ask for would be wrong,
/// and the result only has to be one harmless path component.
pub fn default_name(label: &str, tags: &[&str]) -> String {
    let mut parts = vec![name_part(label)];
    parts.extend(tags.iter().map(|t| name_part(t)));
    parts.push(utc_stamp(SystemTime::now()));
    parts.push(std::process::id().to_string());
    parts.join("-")
}

/// Longest [`name_part`], in bytes.
const NAME_PART_MAX: usize = 64;

/// `text` as one path component that stays where it is put: [`file_safe`] (so no `/`),
/// without leading dots (so never `.`, `..` or a hidden file), at most 64 bytes, and
/// `run` if nothing is left.
pub fn name_part(text: &str) -> String {
    let mut s: String = file_safe(text).trim_start_matches('.').to_string();
    s.truncate(NAME_PART_MAX);
    if s.is_empty() { "run".into() } else { s }
}

/// Keeps letters, digits and `.`, `-`, `_`, `+`; anything else becomes `_`.
pub fn file_safe(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_' | '+') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The folders a command must never write into itself: the system's, `/tmp` and the
/// home folder (a folder *inside* them is fine).
fn is_system_folder(path: &Path) -> bool {
    const SYSTEM: [&str; 20] = [
        "/", "/bin", "/boot", "/dev", "/etc", "/home", "/lib", "/lib32", "/lib64", "/libx32",
        "/opt", "/proc", "/root", "/run", "/sbin", "/srv", "/sys", "/tmp", "/usr", "/var",
    ];
    let home = std::env::var_os("HOME")
        .map(PathBuf::from)
        .filter(|h| h.is_absolute())
        .is_some_and(|h| path == h || std::fs::canonicalize(&h).is_ok_and(|h| path == h));
    SYSTEM.iter().any(|s| path == Path::new(s)) || home
}

/// Refuses a system folder, as written (`/bin`) or as it resolves (`/usr/bin/..`, a
/// symbolic link to `/`).
pub fn refuse_system_folder(path: &Path) -> Result<(), ClaimError> {
    let lexical = lexical(path);
    let resolved = resolve(&lexical);
    if is_system_folder(&lexical) || is_system_folder(&resolved) {
        return Err(ClaimError::SystemFolder {
            path: path.to_path_buf(),
            resolved,
        });
    }
    Ok(())
}

/// `path` made absolute, with `.` and `..` taken out as written (symbolic links kept).
fn lexical(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::from("/");
    for c in abs.components() {
        match c {
            Component::Normal(n) => out.push(n),
            Component::ParentDir => {
                out.pop();
            }
            Component::RootDir | Component::CurDir | Component::Prefix(_) => {}
        }
    }
    out
}

/// An absolute path with its existing part's symbolic links resolved and `..` applied
/// after them, as the kernel will.
fn resolve(abs: &Path) -> PathBuf {
    let mut out = PathBuf::from("/");
    for c in abs.components() {
        match c {
            Component::Normal(n) => {
                out.push(n);
                if let Ok(real) = std::fs::canonicalize(&out) {
                    out = real;
                }
            }
            Component::ParentDir => {
                out.pop();
            }
            Component::RootDir | Component::CurDir | Component::Prefix(_) => {}
        }
    }
    out
}

/// The names in a folder, sorted.
fn entries(path: &Path) -> Result<Vec<String>, ClaimError> {
    let mut names: Vec<String> = std::fs::read_dir(path)
        .map_err(|e| ClaimError::io(path, e))?
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    Ok(names)
}

/// At most a few names, for a message.
fn shown(names: &[String]) -> Vec<String> {
    const SHOWN: usize = 5;
    let mut out: Vec<String> = names.iter().take(SHOWN).cloned().collect();
    if names.len() > SHOWN {
        out.push(format!("... {} entries in all", names.len()));
    }
    out
}

/// What a run folder holds, for the refusal: its summary's scenario, engine and outcome,
/// or the files a run that did not finish left.
fn describe_run(path: &Path, held: &[String]) -> String {
    match crate::read_summary(&path.join(SUMMARY)) {
        Ok(s) => format!(
            "a finished run (scenario {}, engine {}, outcome {}; {})",
            s.scenario,
            s.engine,
            s.outcome,
            shown(held).join(", ")
        ),
        Err(_) => format!(
            "the files of a run that did not finish ({}; no readable {SUMMARY})",
            shown(held).join(", ")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_part_is_one_harmless_component() {
        for (name, want) in [
            ("sim2-novel", "sim2-novel"),
            ("ex3.1-first-order", "ex3.1-first-order"),
            ("../../x", "_.._x"),
            ("/etc/passwd", "_etc_passwd"),
            ("..", "run"),
            ("", "run"),
            (".hidden", "hidden"),
            ("a b\u{e9}", "a_b_"),
        ] {
            assert_eq!(name_part(name), want, "{name:?}");
        }
        assert_eq!(name_part(&"x".repeat(300)).len(), NAME_PART_MAX);
        let n = default_name("../../x", &["in-process"]);
        assert!(
            !n.contains('/') && n.starts_with("_.._x-in-process-"),
            "{n}"
        );
        assert!(n.ends_with(&format!("-{}", std::process::id())), "{n}");
    }

    #[test]
    fn system_folders_are_refused_and_folders_inside_them_are_not() {
        for p in [
            "/",
            "/usr",
            "/bin",
            "/etc/",
            "/lib64",
            "/tmp",
            "/tmp/..",
            "/usr/bin/../..",
        ] {
            assert!(
                matches!(
                    refuse_system_folder(Path::new(p)),
                    Err(ClaimError::SystemFolder { .. })
                ),
                "{p}"
            );
        }
        if let Some(home) = std::env::var_os("HOME").filter(|h| !h.is_empty()) {
            assert!(refuse_system_folder(Path::new(&home)).is_err(), "$HOME");
        }
        for p in [
            "/tmp/cohort-x",
            "/usr/local/share/runs-x",
            "runs/x",
            "/library",
        ] {
            assert!(refuse_system_folder(Path::new(p)).is_ok(), "{p}");
        }
    }

    #[test]
    fn a_given_folder_must_be_new_empty_or_a_run_folder() {
        let base = tempfile::tempdir().unwrap();
        // New: created. Empty: taken.
        let new = base.path().join("new");
        let c = given(&new, "t", false).unwrap();
        assert!(new.join(LOCK).is_file());
        drop(c);
        given(&new, "t", false).expect("only a stale lock: empty");
        // A file.
        let file = base.path().join("file");
        std::fs::write(&file, "x").unwrap();
        assert!(matches!(
            given(&file, "t", true),
            Err(ClaimError::NotAFolder { .. })
        ));
        // Something else: refused even with replace, and left without a lock file.
        let other = base.path().join("other");
        std::fs::create_dir(&other).unwrap();
        std::fs::write(other.join("notes.txt"), "mine").unwrap();
        let err = given(&other, "t", true).unwrap_err();
        assert!(matches!(err, ClaimError::NotEmpty { .. }), "{err}");
        assert!(err.to_string().contains("notes.txt"), "{err}");
        assert!(!other.join(LOCK).exists());
    }

    #[test]
    fn a_run_is_replaced_only_when_asked_and_then_nothing_of_it_is_left() {
        let base = tempfile::tempdir().unwrap();
        let run = base.path().join("run");
        std::fs::create_dir(&run).unwrap();
        std::fs::write(run.join(SCENARIO), "name = \"a\"").unwrap();
        std::fs::write(run.join(TRAJECTORY), "t\n").unwrap();
        std::fs::create_dir(run.join(LOGS)).unwrap();
        let err = given(&run, "t", false).unwrap_err();
        assert!(err.to_string().contains("did not finish"), "{err}");
        assert!(err.to_string().contains("--force"), "{err}");
        assert!(run.join(TRAJECTORY).is_file(), "refused: untouched");
        let c = given(&run, "t", true).unwrap();
        let left = entries(&run).unwrap();
        assert_eq!(left, vec![LOCK.to_string()]);
        drop(c);
    }

    #[test]
    fn a_live_holder_is_refused_even_with_replace() {
        let base = tempfile::tempdir().unwrap();
        let run = base.path().join("run");
        let first = given(&run, "cohort run", false).unwrap();
        std::fs::write(run.join(SUMMARY), "{}").unwrap();
        let err = given(&run, "cohort run", true).unwrap_err();
        assert!(
            matches!(err, ClaimError::Lock(LockError::Held { .. })),
            "{err}"
        );
        assert!(err.is_refusal());
        assert!(run.join(SUMMARY).is_file(), "the live run's files stay");
        drop(first);
    }

    #[test]
    fn fresh_folders_never_collide() {
        let base = tempfile::tempdir().unwrap();
        let a = fresh(base.path(), "x", "t").unwrap();
        let b = fresh(base.path(), "x", "t").unwrap();
        assert_eq!(a.path(), base.path().join("x"));
        assert_eq!(b.path(), base.path().join("x-2"));
        // Two threads at once: every folder is someone's alone.
        let paths: Vec<PathBuf> = std::thread::scope(|s| {
            let hs: Vec<_> = (0..8)
                .map(|_| s.spawn(|| fresh(base.path(), "y", "t").unwrap().path().to_path_buf()))
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let unique: std::collections::BTreeSet<_> = paths.iter().collect();
        assert_eq!(unique.len(), 8, "{paths:?}");
        // An unused fresh folder is discarded; a used one stays.
        let c = fresh(base.path(), "z", "t").unwrap();
        let p = c.path().to_path_buf();
        c.discard();
        assert!(!p.exists());
    }
}
