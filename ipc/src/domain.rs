//! Where a run's iceoryx2 resources live: its domain (the run id, or `<run-id>.<host>` for
//! one of several hosts on a machine), this process's host tag, the iceoryx2
//! configuration of a domain, the per-user root folder of node and service records, and
//! the check that a domain's shared memory is this user's.

use cohort_ipc_schema::{check_domain_key, check_host_tag, domain_key, domain_prefix};
use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, Path as IoxPath, SemanticString};

use crate::error::{IpcError, iox};

/// The iceoryx2 service variant of every cohort port: inter-process, single-threaded ports.
pub type Svc = iceoryx2::service::ipc::Service;

/// This process's host tag (`--host`), set once at start-up; `None`: untagged.
static HOST: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();

/// Sets this process's host tag: the iceoryx2 domain of every run it joins becomes
/// `<run-id>.<host>` (see [`cohort_ipc_schema::domain_key`]). Call once, before joining a
/// run; a second call with another tag is refused.
pub fn set_host(host: Option<&str>) -> Result<(), IpcError> {
    if let Some(h) = host {
        check_host_tag(h).map_err(|e| iox("host tag", h, e.to_string()))?;
    }
    let wanted = host.map(str::to_string);
    let set = HOST.get_or_init(|| wanted.clone());
    if *set != wanted {
        return Err(iox(
            "host tag",
            host.unwrap_or(""),
            "already set to another tag",
        ));
    }
    Ok(())
}

/// This process's host tag, if any.
pub fn host() -> Option<&'static str> {
    HOST.get().and_then(|h| h.as_deref())
}

/// The domain key of run `run_id` on this process's host.
pub fn domain_of(run_id: &str) -> String {
    domain_key(run_id, host())
}

/// The iceoryx2 configuration of a domain (a run id, or `<run-id>.<host>`, see
/// [`domain_of`]) for joining it: [`domain_config`], refused if a file of the domain in
/// `/dev/shm` belongs to another user (see [`check_shm_owner`]). Called once per process
/// and run (joining, preparing, a one-shot look-up), not by the supervisor's periodic
/// look-ups, which use [`domain_config`] on a domain already checked.
pub fn run_config(domain: &str) -> Result<Config, IpcError> {
    check_domain_key(domain)?;
    check_shm_owner(domain)?;
    domain_config(domain)
}

/// The iceoryx2 configuration of a domain: the global one with the domain's file prefix,
/// without [`check_shm_owner`]'s scan of `/dev/shm` (for a domain this process has already
/// checked, by joining it or preparing it).
pub fn domain_config(domain: &str) -> Result<Config, IpcError> {
    check_domain_key(domain)?;
    // iceoryx2's defaults, not a user's iceoryx2.toml: every process of a run must agree
    // on the settings, and cohort sets every limit it needs per service anyway.
    let mut config = Config::default();
    let prefix = domain_prefix(domain);
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| iox("file prefix", &prefix, e))?;
    let root = iceoryx2_root()?;
    let path = IoxPath::new(root.as_bytes()).map_err(|e| iox("iceoryx2 root", &root, e))?;
    config.global.set_root_path(&path);
    // How long an opener waits for a service another process is still creating before
    // iceoryx2 calls it hung (`HangsInCreation`): its 500 ms default is less than a
    // creator can be kept off the CPU while 60+ processes of a run start on 2 cores.
    config.global.creation_timeout = CREATION_TIMEOUT;
    Ok(config)
}

/// See [`domain_config`]: a creator that has not finished after this long has died.
pub const CREATION_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Environment variable naming the folder iceoryx2 keeps cohort's node and service
/// records in, instead of [`iceoryx2_root`]'s per-user default.
pub const ROOT_ENV: &str = "COHORT_IOX2_ROOT";

/// The folder iceoryx2 keeps the node and service records of cohort's runs in:
/// `$COHORT_IOX2_ROOT`, else `/tmp/cohort-<uid>/iceoryx2/`. One per Unix user, so that
/// users of a shared machine never meet in each other's records (iceoryx2's own default,
/// `/tmp/iceoryx2/`, is created by the first user with group read access only, which
/// locks every other user out). Every process of a run, a controller written elsewhere
/// included, must use the same folder. Shared memory stays in `/dev/shm`, named by the
/// run's domain prefix.
pub fn iceoryx2_root() -> Result<String, IpcError> {
    static ROOT: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    ROOT.get_or_init(|| {
        if let Some(dir) = std::env::var_os(ROOT_ENV) {
            let mut dir = dir.to_string_lossy().into_owned();
            if !dir.ends_with('/') {
                dir.push('/');
            }
            return Ok(dir);
        }
        // SAFETY: getuid has no preconditions.
        let uid = unsafe { libc::getuid() };
        let base = std::path::PathBuf::from(format!("/tmp/cohort-{uid}"));
        private_dir(&base, uid)?;
        Ok(format!("{}/iceoryx2/", base.display()))
    })
    .clone()
    .map_err(|detail| IpcError::Iceoryx {
        what: "iceoryx2 root folder",
        service: "/tmp".into(),
        detail,
    })
}

/// Creates `dir` readable by its owner only, or checks that an existing one is ours and
/// private (a folder of that name made by another user must not receive our records).
fn private_dir(dir: &std::path::Path, uid: u32) -> Result<(), String> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            let meta =
                std::fs::symlink_metadata(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            if !meta.is_dir() || meta.uid() != uid {
                Err(format!(
                    "{} exists but is not a folder of user {uid}: remove it, or set {ROOT_ENV} \
                     to a folder of your own",
                    dir.display()
                ))
            } else if meta.mode() & 0o077 != 0 {
                Err(format!(
                    "{} is open to other users (mode {:o}): chmod 700 it",
                    dir.display(),
                    meta.mode() & 0o777
                ))
            } else {
                Ok(())
            }
        }
        Err(e) => Err(format!("creating {}: {e}", dir.display())),
    }
}

/// The folder of POSIX shared memory: iceoryx2 keeps a domain's segments there, named
/// by the domain's prefix alone.
pub const SHM_DIR: &str = "/dev/shm";

/// The files in [`SHM_DIR`] whose name starts with `prefix`, each with its owner's uid.
pub(crate) fn shm_files_with_owner(prefix: &str) -> Vec<(String, u32)> {
    use std::os::unix::fs::MetadataExt;
    let Ok(dir) = std::fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    dir.flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            if !name.starts_with(prefix) {
                return None;
            }
            // Gone since the listing: not in anyone's way.
            let owner = e.metadata().ok()?.uid();
            Some((name, owner))
        })
        .collect()
}

/// The first of `files` (name, owner) that is not `uid`'s.
fn foreign(files: &[(String, u32)], uid: u32) -> Option<&(String, u32)> {
    files.iter().find(|(_, owner)| *owner != uid)
}

/// Refuses a domain whose shared memory belongs to another Unix user. iceoryx2 names a
/// domain's files in `/dev/shm` by its prefix only, which is the same for every user of
/// a run id: the node records are per user (see [`iceoryx2_root`]), the segments are not.
/// Another user's files are closed to us (mode 0600), so joining would fail deep inside
/// iceoryx2 with an `InternalError`; and root, which may open them, would join and
/// disturb that user's run instead of starting its own.
pub fn check_shm_owner(domain: &str) -> Result<(), IpcError> {
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    let prefix = domain_prefix(domain);
    match foreign(&shm_files_with_owner(&prefix), me) {
        None => Ok(()),
        Some((name, owner)) => Err(IpcError::OtherUsersDomain {
            domain: domain.to_string(),
            path: format!("{SHM_DIR}/{name}"),
            owner: *owner,
            me,
            pattern: format!("{SHM_DIR}/{prefix}*"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_of_another_user_is_found_and_ours_are_not() {
        let ours = vec![
            ("cohort_r1_a".to_string(), 7),
            ("cohort_r1_b".to_string(), 7),
        ];
        assert_eq!(foreign(&ours, 7), None);
        let mixed = vec![
            ("cohort_r1_a".to_string(), 7),
            ("cohort_r1_b".to_string(), 0),
        ];
        assert_eq!(foreign(&mixed, 7), Some(&("cohort_r1_b".to_string(), 0)));
        assert_eq!(foreign(&[], 7), None);
    }

    #[test]
    fn a_domain_with_no_files_is_ours() {
        // A run id no test uses: no file of it exists.
        assert!(check_shm_owner("never-used-by-any-run-x9").is_ok());
    }
}
