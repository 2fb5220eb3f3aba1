//! Run ids, host tags and the iceoryx2 domains they make: what each may hold, and how a
//! shared-memory file name tells the run and the domain it belongs to.

/// How many characters of a refused run id or host tag an error shows: a run id is at
/// most 40, so anything cut is far past the limit.
const SHOWN_ID_CHARS: usize = 64;

/// `id` quoted for an error, cut to [`SHOWN_ID_CHARS`] characters and followed by
/// `…(N more bytes)` if longer (a 10 000-character id would otherwise fill the screen).
fn shown_id(id: &str) -> String {
    match id.char_indices().nth(SHOWN_ID_CHARS) {
        None => format!("{id:?}"),
        Some((cut, _)) => format!("{:?}…({} more bytes)", &id[..cut], id.len() - cut),
    }
}

/// Why a run id is unusable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadRunId(pub String);

impl std::fmt::Display for BadRunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "run id {} is not 1 to 40 characters of [A-Za-z0-9-]",
            shown_id(&self.0)
        )
    }
}

impl std::error::Error for BadRunId {}

/// Checks a run id: it becomes part of service names and of the shared-memory file prefix
/// `cohort_<run-id>_`, so it has no `_` (a file name then tells its run unambiguously).
pub fn check_run_id(run_id: &str) -> Result<(), BadRunId> {
    let ok = !run_id.is_empty()
        && run_id.len() <= 40
        && run_id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(BadRunId(run_id.to_string()))
    }
}

/// The iceoryx2 file prefix (`config.global.prefix`) of a domain (see [`domain_key`]):
/// every shared-memory and bookkeeping file of the domain starts with it, so runs are
/// isolated from each other and a run's leftovers can be found by name.
pub fn domain_prefix(domain: &str) -> String {
    format!("cohort_{domain}_")
}

/// Why a host tag is unusable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadHostTag(pub String);

impl std::fmt::Display for BadHostTag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "host tag {} is not 1 to 16 characters of [a-z0-9-]",
            shown_id(&self.0)
        )
    }
}

impl std::error::Error for BadHostTag {}

/// Checks a host tag (`--host`): it names one of several iceoryx2 domains of the same run
/// on one machine (a test bed standing in for several hosts).
pub fn check_host_tag(host: &str) -> Result<(), BadHostTag> {
    let ok = !host.is_empty()
        && host.len() <= 16
        && host
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(BadHostTag(host.to_string()))
    }
}

/// The iceoryx2 domain of run `run_id` on host `host`: `<run-id>` for a run on one machine
/// (or the untagged host of a run across machines), `<run-id>.<host>` for a tagged one.
/// `.` is never part of a run id, so no domain key is a prefix of another run's.
/// Service names do not change with the host (`cohort/<run-id>/...`): the Zenoh tunnel
/// matches services across domains by name.
pub fn domain_key(run_id: &str, host: Option<&str>) -> String {
    match host {
        Some(h) => format!("{run_id}.{h}"),
        None => run_id.to_string(),
    }
}

/// Checks a domain key: a run id, optionally followed by `.` and a host tag.
pub fn check_domain_key(domain: &str) -> Result<(), BadRunId> {
    let (run, host) = match domain.split_once('.') {
        Some((run, host)) => (run, Some(host)),
        None => (domain, None),
    };
    check_run_id(run)?;
    match host {
        Some(h) if check_host_tag(h).is_err() => Err(BadRunId(domain.to_string())),
        _ => Ok(()),
    }
}

/// The run id a shared-memory file name belongs to, if it is a cohort run's.
pub fn run_id_of_file(name: &str) -> Option<&str> {
    domain_of_file(name).map(|d| d.split('.').next().unwrap_or(d))
}

/// The domain key (`<run-id>` or `<run-id>.<host>`) a shared-memory file name belongs
/// to, if it is a cohort run's.
pub fn domain_of_file(name: &str) -> Option<&str> {
    let key = name.strip_prefix("cohort_")?.split('_').next()?;
    check_domain_key(key).ok().map(|_| key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_checked() {
        assert!(check_run_id("r-1a").is_ok());
        assert!(check_run_id("r_1").is_err());
        assert!(check_run_id("").is_err());
        assert!(check_run_id("a/b").is_err());
        assert!(check_run_id(&"a".repeat(41)).is_err());
    }

    #[test]
    fn a_long_run_id_is_cut_in_its_error() {
        let long = "x".repeat(10_000);
        let e = check_run_id(&long).unwrap_err().to_string();
        let shown = format!("\"{}\"…(9936 more bytes)", "x".repeat(SHOWN_ID_CHARS));
        assert_eq!(
            e,
            format!("run id {shown} is not 1 to 40 characters of [A-Za-z0-9-]")
        );
        assert!(e.len() < 200, "{e}");
        let e = check_host_tag(&long).unwrap_err().to_string();
        assert!(e.starts_with(&format!("host tag {shown} ")), "{e}");
        // Multi-byte characters are cut at a character boundary.
        let e = check_run_id(&"é".repeat(100)).unwrap_err().to_string();
        assert!(e.contains("…(72 more bytes)"), "{e}");
        // An id within the shown length is quoted whole (the negative control).
        let id = "y".repeat(SHOWN_ID_CHARS);
        assert_eq!(
            check_run_id(&id).unwrap_err().to_string(),
            format!("run id \"{id}\" is not 1 to 40 characters of [A-Za-z0-9-]")
        );
        assert_eq!(
            check_run_id("a_b").unwrap_err().to_string(),
            "run id \"a_b\" is not 1 to 40 characters of [A-Za-z0-9-]"
        );
    }

    #[test]
    fn a_file_name_tells_its_run() {
        let name = format!(
            "{}9204dd_node.0_9_3.global_mgmt",
            domain_prefix("t12-kill-3")
        );
        assert_eq!(run_id_of_file(&name), Some("t12-kill-3"));
        assert_eq!(run_id_of_file("iox2_abc.data"), None);
        assert_eq!(run_id_of_file("cohort__x"), None);
        let tagged = format!("{}9204dd.data", domain_prefix(&domain_key("r1", Some("b"))));
        assert_eq!(domain_of_file(&tagged), Some("r1.b"));
        assert_eq!(run_id_of_file(&tagged), Some("r1"));
        assert_eq!(
            domain_of_file("cohort_r1.B_x"),
            None,
            "host tags are lower case"
        );
    }

    #[test]
    fn host_tags_are_checked() {
        assert!(check_host_tag("host-b2").is_ok());
        assert!(check_host_tag("").is_err());
        assert!(check_host_tag("a.b").is_err());
        assert!(check_host_tag(&"a".repeat(17)).is_err());
        assert_eq!(domain_key("r1", None), "r1");
        assert!(check_domain_key("r1.a").is_ok() && check_domain_key("r1.").is_err());
    }
}
