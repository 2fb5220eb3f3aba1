//! A run folder is one run's: the claim a command takes on it, seen from outside the
//! crate as `cohort run`, `replay` and `sweep` use it (a second claim on a held folder
//! fails, a finished run is replaced only with force, default folders never collide, a
//! bad `--out` names the path).

use cohort_runfolder::claim::{default_name, fresh, given};
use cohort_runfolder::{ClaimError, LOCK, LockError, SUMMARY, TRAJECTORY};

#[test]
fn a_held_folder_cannot_be_claimed_again_until_it_is_released() {
    let base = tempfile::tempdir().unwrap();
    let out = base.path().join("run");
    let first = given(&out, "cohort run", false).expect("a new folder");
    let err = given(&out, "cohort run", false).unwrap_err();
    assert!(
        matches!(err, ClaimError::Lock(LockError::Held { .. })),
        "{err}"
    );
    assert!(err.is_refusal());
    assert!(
        err.to_string().contains(&out.display().to_string()),
        "{err}"
    );
    // Force does not take a live run's folder either.
    assert!(given(&out, "cohort run", true).is_err());
    drop(first);
    let second = given(&out, "cohort run", false).expect("released on drop");
    assert_eq!(second.path(), out);
}

#[test]
fn a_finished_run_is_not_overwritten_without_force() {
    let base = tempfile::tempdir().unwrap();
    let out = base.path().join("run");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join(TRAJECTORY), "t,vehicle\n0,1\n").unwrap();
    std::fs::write(out.join(SUMMARY), "not json").unwrap();
    let err = given(&out, "cohort run", false).unwrap_err();
    assert!(matches!(err, ClaimError::HoldsRun { .. }), "{err}");
    assert!(err.to_string().contains("--force"), "{err}");
    assert_eq!(
        std::fs::read_to_string(out.join(TRAJECTORY)).unwrap(),
        "t,vehicle\n0,1\n",
        "refused: untouched"
    );
    // With force: emptied, so the old run's files cannot mix with the new one's.
    let claimed = given(&out, "cohort run", true).expect("replaced");
    assert!(!out.join(TRAJECTORY).exists() && !out.join(SUMMARY).exists());
    assert!(out.join(LOCK).is_file());
    drop(claimed);
}

#[test]
fn default_folders_never_reuse_an_existing_one() {
    let base = tempfile::tempdir().unwrap();
    let name = default_name("sim2-novel", &["in-process"]);
    // Someone's folder already has the name: it is left alone.
    let taken = base.path().join(&name);
    std::fs::create_dir(&taken).unwrap();
    std::fs::write(taken.join(SUMMARY), "{}").unwrap();
    let c = fresh(base.path(), &name, "cohort run").unwrap();
    assert_eq!(c.path(), base.path().join(format!("{name}-2")));
    assert_eq!(std::fs::read_dir(&taken).unwrap().count(), 1, "untouched");
    assert!(!taken.join(LOCK).exists());
    // Held or released, a claimed default folder is not handed out twice.
    let d = fresh(base.path(), &name, "cohort run").unwrap();
    assert_eq!(d.path(), base.path().join(format!("{name}-3")));
    drop(c);
    let e = fresh(base.path(), &name, "cohort run").unwrap();
    assert_eq!(e.path(), base.path().join(format!("{name}-4")));
}

#[test]
fn hostile_names_stay_inside_the_parent() {
    let base = tempfile::tempdir().unwrap();
    for label in [
        "../../escape",
        "/etc/passwd",
        "..",
        "a\nb\u{7}c",
        "x/../../y",
    ] {
        let name = default_name(label, &["in-process"]);
        assert!(!name.contains('/'), "{label:?}: {name}");
        assert!(!name.starts_with('.'), "{label:?}: {name}");
        assert!(!name.chars().any(char::is_control), "{label:?}: {name}");
        let c = fresh(base.path(), &name, "t").unwrap();
        assert_eq!(c.path().parent(), Some(base.path()), "{label:?}");
    }
    // A plain name is kept as it is (the negative control).
    assert!(default_name("sim2-novel", &[]).starts_with("sim2-novel-"));
}

#[test]
fn a_bad_out_is_refused_naming_the_path() {
    let base = tempfile::tempdir().unwrap();
    let file = base.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let err = given(&file, "cohort run", true).unwrap_err();
    assert!(matches!(err, ClaimError::NotAFolder { .. }), "{err}");
    assert!(
        err.to_string().contains(&file.display().to_string()),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
    // Below a file: cannot be made; the error names the path and is not a refusal.
    let below = file.join("run");
    let err = given(&below, "cohort run", false).unwrap_err();
    assert!(matches!(err, ClaimError::Io { .. }), "{err}");
    assert!(!err.is_refusal());
    assert!(
        err.to_string().contains(&below.display().to_string()),
        "{err}"
    );
    // A system folder, as written or through `..`.
    for p in ["/", "/usr", "/usr/bin/.."] {
        let err = given(std::path::Path::new(p), "cohort run", true).unwrap_err();
        assert!(matches!(err, ClaimError::SystemFolder { .. }), "{p}: {err}");
    }
}
