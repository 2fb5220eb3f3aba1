//! The errors of cohort's iceoryx2 transport, each naming the service it concerns.

/// Errors of the transport layer.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error(transparent)]
    RunId(#[from] cohort_ipc_schema::BadRunId),
    #[error(
        "service {service} speaks cohort schema version {theirs}, this process speaks \
         version {ours}: every process of a run must be built from the same cohort schema"
    )]
    SchemaMismatch {
        service: String,
        theirs: String,
        ours: u32,
    },
    #[error(
        "service {service} exists with other settings than this process asks for: {}; \
         every process of a run must open it as `cohort schema` says",
        differences.join("; ")
    )]
    SettingsMismatch {
        service: String,
        differences: Vec<String>,
    },
    #[error(
        "service {service} already has its publisher: only one process may publish on it \
         (is another process of this run, or an impostor, already running?)"
    )]
    PublisherTaken { service: String },
    #[error(
        "run {domain} is in use by another Unix user: {path} belongs to uid {owner} (this \
         is uid {me}). iceoryx2 names a run's shared memory by its run id alone, so two \
         users cannot share a run id while one of them has files of it: choose another run \
         id, or wait until that user's run ends (if it has ended, that user or root may \
         remove {pattern})"
    )]
    OtherUsersDomain {
        domain: String,
        path: String,
        owner: u32,
        me: u32,
        pattern: String,
    },
    #[error("{what} {service}: {detail}")]
    Iceoryx {
        what: &'static str,
        service: String,
        detail: String,
    },
}

pub(crate) fn iox(what: &'static str, service: &str, detail: impl std::fmt::Debug) -> IpcError {
    IpcError::Iceoryx {
        what,
        service: service.to_string(),
        detail: format!("{detail:?}"),
    }
}
