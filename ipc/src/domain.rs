//! Where a run's iceoryx2 resources live: its domain (the run id, or `<run-id>.<host>` for
//! one of several hosts on a machine), this process's host tag, the iceoryx2
//! configuration of a domain and the per-user root folder of node and service records.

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
/// [`domain_of`]): the global one with the domain's file prefix.
pub fn run_config(domain: &str) -> Result<Config, IpcError> {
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
    Ok(config)
}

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
