//! Housekeeping of a run's domain: the nodes of its processes, alive or dead, what a dead
//! one left behind, the files the domain keeps in `/dev/shm`, the sweep of dead runs'
//! leftovers, and fresh run ids.

use std::time::Duration;

use cohort_ipc_schema::domain_prefix;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::{Node, NodeBuilder, NodeState};
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::prelude::{NodeName, SignalHandlingMode};

use crate::domain::{SHM_DIR, Svc, check_shm_owner, domain_config, shm_files_with_owner};
use crate::error::{IpcError, iox};

/// Removes what dead processes of the domain (a run id, see [`domain_of`]) left behind
/// (shared memory, node and port records), e.g. after a `kill -9`. Returns (cleaned,
/// failed).
pub fn cleanup_dead_nodes(domain: &str) -> Result<(u64, u64), IpcError> {
    let config = domain_config(domain)?;
    // Since iceoryx2 0.10 the cleanup is a method of a node: a short-lived one of the
    // domain's, which leaves nothing behind when dropped.
    let node = NodeBuilder::new()
        .name(&NodeName::new("cleanup").map_err(|e| iox("node name", "cleanup", e))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| iox("cleanup node of domain", domain, e))?;
    let state = node.try_cleanup_dead_nodes();
    Ok((state.cleanups, state.failed_cleanups))
}

/// The process that made node `id` (0 when iceoryx2 cannot tell).
pub(crate) fn node_pid(id: &UniqueNodeId) -> u32 {
    id.pid::<Svc>()
        .ok()
        .and_then(|p| u32::try_from(p.value()).ok())
        .unwrap_or(0)
}

/// One node of a domain as [`nodes`] lists it: its name (the role, e.g. `agent-3`), the
/// process that made it, and whether that process is gone.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeEntry {
    pub name: String,
    pub pid: u32,
    pub dead: bool,
    /// iceoryx2's id of the node.
    pub id: u128,
}

/// Every node of the domain (a run id, see [`domain_of`]) this user may see, alive or
/// dead: how a process of a run that is not one's child (a split run's, a controller
/// started by hand) is seen to die.
pub fn nodes(domain: &str) -> Result<Vec<NodeEntry>, IpcError> {
    use iceoryx2::node::NodeView;
    let config = domain_config(domain)?;
    let mut out = Vec::new();
    Node::<Svc>::list(&config, |state| {
        let (view_name, id, dead) = match &state {
            NodeState::Alive(v) => (
                v.details().as_ref().map(|d| d.name().to_string()),
                *v.id(),
                false,
            ),
            NodeState::Dead(v) => (
                v.details().as_ref().map(|d| d.name().to_string()),
                *v.id(),
                true,
            ),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {
                return CallbackProgression::Continue;
            }
        };
        out.push(NodeEntry {
            name: view_name.unwrap_or_default(),
            pid: node_pid(&id),
            dead,
            id: id.value(),
        });
        CallbackProgression::Continue
    })
    .map_err(|e| iox("listing nodes of domain", domain, e))?;
    Ok(out)
}

/// Removes what the dead node `id` of the domain left behind (its ports' shared memory and
/// records), so that the processes that fed it are no longer held by its full queues.
/// Whether it was there to remove.
pub fn remove_dead_node(domain: &str, id: u128) -> Result<bool, IpcError> {
    use iceoryx2::node::NodeView;
    let config = domain_config(domain)?;
    let mut found = None;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Dead(view) = state
            && view.id().value() == id
        {
            found = Some(view);
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| iox("listing nodes of domain", domain, e))?;
    match found {
        Some(view) => view
            .try_remove_stale_resources()
            .map(|()| true)
            .map_err(|e| iox("removing a dead node of domain", domain, e)),
        None => Ok(false),
    }
}

/// Number of live nodes of the domain (any process still attached to it).
pub fn live_nodes(domain: &str) -> Result<usize, IpcError> {
    let config = domain_config(domain)?;
    let mut alive = 0;
    Node::<Svc>::list(&config, |state| {
        if let NodeState::Alive(_) = state {
            alive += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| iox("listing nodes of domain", domain, e))?;
    Ok(alive)
}

/// A short, unique-enough run id: time and pid in base 36.
pub fn fresh_run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or(Duration::ZERO)
        .as_nanos() as u64;
    format!(
        "r{}-{}",
        base36(nanos / 1000 % 36u64.pow(8)),
        base36(u64::from(std::process::id()))
    )
}

fn base36(mut v: u64) -> String {
    const DIGITS: &[u8] = b"0123456789abcdefghijklmnopqrstuvwxyz";
    let mut out = Vec::new();
    loop {
        out.push(DIGITS[(v % 36) as usize]);
        v /= 36;
        if v == 0 {
            break;
        }
    }
    out.reverse();
    String::from_utf8(out).unwrap_or_default()
}

/// Names of the files the domain (a run id, see [`domain_of`]) has in `/dev/shm`, for
/// leak checks.
pub fn shm_files(domain: &str) -> Vec<String> {
    shm_files_with_owner(&domain_prefix(domain))
        .into_iter()
        .map(|(name, _)| name)
        .collect()
}

/// Removes what is left of a run's domain once none of its processes is alive: every
/// file of the domain in `/dev/shm` that is this user's (its node counter
/// `<prefix>..._node.<version>.global_mgmt`, which iceoryx2 keeps for ever by design, its
/// wake flags, and any segment a process stopped half-way left) and the domain's records
/// in iceoryx2's root folder. With one domain per run, nothing else will ever use them. A
/// node that is alive, or whose state this user may not read, keeps them all. Returns the
/// domain's files still left in `/dev/shm`.
///
/// Call it once [`cleanup_dead_nodes`] has removed what it can. A process stopped while it
/// created or tore down its node or a port (a start that timed out stops the roles at
/// every stage of their start-up) leaves what iceoryx2 does not clean: a dead node whose
/// details file is gone (without it iceoryx2 looks for the node's records under its
/// global configuration, `/tmp/iceoryx2/` and the default prefix, not the run's),
/// half-made monitor files no node listing shows, a service segment without its service.
/// They kept the node counter and the wake flags for ever.
pub fn remove_domain_counter(domain: &str) -> Result<Vec<String>, IpcError> {
    let config = domain_config(domain)?;
    let mut blocking = 0;
    Node::<Svc>::list(&config, |state| {
        match state {
            NodeState::Alive(_) | NodeState::Inaccessible(_) => blocking += 1,
            NodeState::Dead(view) => {
                // What iceoryx2 can clean is cleaned its way; the rest goes below.
                let _ = view.try_remove_stale_resources();
            }
            NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| iox("listing nodes of domain", domain, e))?;
    if blocking == 0 {
        let prefix = domain_prefix(domain);
        // SAFETY: geteuid has no preconditions.
        let me = unsafe { libc::geteuid() };
        // Only our own: another user's run of the id (its nodes out of our sight) may have
        // begun since, and root could remove its files.
        for (name, owner) in shm_files_with_owner(&prefix) {
            if owner == me {
                let _ = std::fs::remove_file(std::path::Path::new(SHM_DIR).join(&name));
            }
        }
        // The records are under our own root folder: all ours.
        remove_records(&config.global.node_dir().to_string(), &prefix);
        remove_records(&config.global.service_dir().to_string(), &prefix);
    }
    Ok(shm_files(domain))
}

/// Removes the records of the domain with file prefix `prefix` from iceoryx2's folder
/// `dir` (of nodes or services): its files, named with the prefix, and each sub-folder
/// (a node's) that held only such files.
fn remove_records(dir: &str, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        if e.file_name().to_string_lossy().starts_with(prefix) {
            let _ = std::fs::remove_file(&path);
        } else if e.file_type().is_ok_and(|t| t.is_dir())
            && let Ok(inner) = std::fs::read_dir(&path)
        {
            let mut any = false;
            for f in inner.flatten() {
                if f.file_name().to_string_lossy().starts_with(prefix) {
                    any = true;
                    let _ = std::fs::remove_file(f.path());
                }
            }
            // Only a folder that held the domain's files, and now none (a folder of another
            // domain's node is never empty while its node lives).
            if any {
                let _ = std::fs::remove_dir(&path);
            }
        }
    }
}

/// Cleans up earlier runs whose processes are all gone but left files behind (their
/// launcher was killed, say): every `cohort_<id>_*` file in `/dev/shm` whose run has no
/// live node and that is older than `min_age` (so a run that is just starting is never
/// touched). Only this user's runs: another user's live nodes are out of our sight (their
/// records are under their own root folder), so their run would look dead, and root could
/// remove its files. Returns the run ids swept.
pub fn sweep_dead_runs(min_age: Duration) -> Vec<String> {
    use std::os::unix::fs::MetadataExt;
    let Ok(dir) = std::fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    let mut ids = std::collections::BTreeSet::new();
    for entry in dir.flatten() {
        let name = entry.file_name();
        let Some(id) = name.to_str().and_then(cohort_ipc_schema::domain_of_file) else {
            continue;
        };
        let Ok(meta) = entry.metadata() else {
            continue;
        };
        let old = meta
            .modified()
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= min_age);
        if old && meta.uid() == me {
            ids.insert(id.to_string());
        }
    }
    let mut swept = Vec::new();
    for id in ids {
        // Kept if another user has files of this domain as well: their live nodes are out
        // of our sight.
        if check_shm_owner(&id).is_ok() && live_nodes(&id).unwrap_or(1) == 0 {
            let _ = cleanup_dead_nodes(&id);
            let _ = remove_domain_counter(&id);
            swept.push(id);
        }
    }
    swept
}
