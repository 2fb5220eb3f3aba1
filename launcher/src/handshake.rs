//! The contract handshake of an outside agent (`cohort run --external agent:J`): what it
//! says on `vehicle/<j>/hello` (the key fields and the fingerprint of the contract it was
//! given, [`crate::schema::Fingerprint`]), what the launcher answers on
//! `vehicle/<j>/welcome` (the run's own values), and the comparison both sides make, in
//! words. A contract of another scenario, run id, duration or mode would otherwise be
//! followed silently: the process would listen to the wrong neighbours, or leave early.

use cohort_engine::Model;
use cohort_ipc_schema::{
    HELLO_RUN_ID_LEN, HELLO_SCENARIO_LEN, Header, Hello, Role, hello_mode, source,
};

use crate::args::Mode;
use crate::schema;

/// A contract that does not fit the run it was brought to: the launcher refuses it (exit
/// status 2) with this text.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ContractRefused(pub String);

/// The values a contract of vehicle `j` of `m` in `mode` carries (`run_id`: `None` for a
/// contract made without one, which fits any run id).
pub fn hello_of(m: &Model, j: usize, mode: Mode, run_id: Option<&str>, source: u32) -> Hello {
    let fingerprint = schema::Fingerprint::of(m, j, mode, run_id);
    encode(&Said {
        scenario: m.r.name.clone(),
        vehicle: j,
        mode: mode.name().to_string(),
        ticks: m.ticks(),
        run_id: run_id.map(str::to_string),
        fingerprint: fingerprint.hash,
        source,
    })
}

/// The launcher's answer to `theirs` in run `run_id`: the run's values, with the
/// fingerprint made the way theirs was (with or without the run id).
pub fn welcome(m: &Model, theirs: &Hello, mode: Mode, run_id: &str) -> Hello {
    let j = theirs.vehicle as usize;
    let fingerprint =
        schema::Fingerprint::of(m, j, mode, (theirs.run_id_len > 0).then_some(run_id));
    encode(&Said {
        scenario: m.r.name.clone(),
        vehicle: j,
        mode: mode.name().to_string(),
        ticks: m.ticks(),
        run_id: Some(run_id.to_string()),
        fingerprint: fingerprint.hash,
        source: source::LAUNCHER,
    })
}

/// A [`Hello`] read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Said {
    pub scenario: String,
    pub vehicle: usize,
    pub mode: String,
    pub ticks: u64,
    pub run_id: Option<String>,
    pub fingerprint: u64,
    pub source: u32,
}

fn text_of(bytes: &[u8], len: u32) -> String {
    let len = (len as usize).min(bytes.len());
    String::from_utf8_lossy(&bytes[..len]).into_owned()
}

/// Reads `h` back.
pub fn decode(h: &Hello) -> Said {
    Said {
        scenario: text_of(&h.scenario, h.scenario_len),
        vehicle: h.vehicle as usize,
        mode: match h.mode {
            hello_mode::LOCKSTEP => "lockstep".to_string(),
            hello_mode::REALTIME => "realtime".to_string(),
            other => format!("mode {other}"),
        },
        ticks: h.ticks,
        run_id: (h.run_id_len > 0).then(|| text_of(&h.run_id, h.run_id_len)),
        fingerprint: h.fingerprint,
        source: h.header.source,
    }
}

/// Cuts `text` to at most `N` bytes on a character boundary.
fn padded<const N: usize>(text: &str) -> ([u8; N], u32) {
    let mut end = text.len().min(N);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let mut out = [0u8; N];
    out[..end].copy_from_slice(&text.as_bytes()[..end]);
    (out, end as u32)
}

fn encode(s: &Said) -> Hello {
    let (scenario, scenario_len) = padded::<HELLO_SCENARIO_LEN>(&s.scenario);
    let (run_id, run_id_len) = padded::<HELLO_RUN_ID_LEN>(s.run_id.as_deref().unwrap_or(""));
    Hello {
        header: Header::new(s.source, 0, 0.0, cohort_os::clock::monotonic_ns()),
        vehicle: s.vehicle as u32,
        mode: if s.mode == "realtime" {
            hello_mode::REALTIME
        } else {
            hello_mode::LOCKSTEP
        },
        fingerprint: s.fingerprint,
        ticks: s.ticks,
        scenario_len,
        run_id_len,
        scenario,
        run_id,
    }
}

/// What differs between the contract an outside process was given (`theirs`) and the run
/// (`ours`), in words; `None` if the fingerprints agree. The Python package
/// (`cohort.contract.differences`) words it the same.
pub fn differences(theirs: &Said, ours: &Said) -> Option<String> {
    if theirs.fingerprint == ours.fingerprint {
        return None;
    }
    let mut parts = Vec::new();
    if theirs.scenario != ours.scenario {
        parts.push(format!(
            "the contract is for scenario {}, this run is {}",
            theirs.scenario, ours.scenario
        ));
    }
    if let (Some(t), Some(o)) = (&theirs.run_id, &ours.run_id)
        && t != o
    {
        parts.push(format!("the contract is for run {t}, this run is {o}"));
    }
    if theirs.ticks != ours.ticks {
        parts.push(format!(
            "the contract is for {} ticks, this run has {}",
            theirs.ticks, ours.ticks
        ));
    }
    if theirs.mode != ours.mode {
        parts.push(format!(
            "the contract is for {}, this run is {}",
            theirs.mode, ours.mode
        ));
    }
    if theirs.vehicle != ours.vehicle {
        parts.push(format!(
            "the contract is for vehicle {}, this process is {}",
            theirs.vehicle,
            Role::Agent(ours.vehicle).node()
        ));
    }
    if parts.is_empty() {
        parts.push(format!(
            "the contract was made from another resolved scenario of the same name (an \
             edited file, another seed or override): fingerprint {:016x}, this run's {:016x} \
             (it covers {})",
            theirs.fingerprint,
            ours.fingerprint,
            schema::FINGERPRINT_COVERS.join(", ")
        ));
    }
    Some(format!("contract mismatch: {}", parts.join("; ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(name: &str, duration: Option<f64>) -> Model {
        let overrides = cohort_engine::Overrides {
            duration,
            ..Default::default()
        };
        Model::load_with(name, &overrides).expect("a built-in scenario")
    }

    #[test]
    fn the_same_contract_agrees_and_every_key_field_is_named_when_it_differs() {
        let run = model("sim1-cascade", None);
        let ours = decode(&hello_of(&run, 3, Mode::Lockstep, Some("r1"), 3));
        assert_eq!(differences(&ours, &ours), None);
        let ring = model("sim1-cascade-ring", None);
        let cases = [
            (
                hello_of(&ring, 3, Mode::Lockstep, Some("r1"), 3),
                "the contract is for scenario sim1-cascade-ring, this run is sim1-cascade",
            ),
            (
                hello_of(&run, 3, Mode::Lockstep, Some("wrong1"), 3),
                "the contract is for run wrong1, this run is r1",
            ),
            (
                hello_of(&run, 3, Mode::Realtime, Some("r1"), 3),
                "the contract is for realtime, this run is lockstep",
            ),
        ];
        for (theirs, words) in cases {
            let said = differences(&decode(&theirs), &ours).expect("a mismatch");
            assert!(said.contains(words), "{said}");
        }
        let longer = model("sim1-cascade", Some(run.r.duration * 1.5));
        let said = differences(
            &decode(&hello_of(&longer, 3, Mode::Lockstep, Some("r1"), 3)),
            &ours,
        )
        .expect("a mismatch");
        assert!(
            said.contains(&format!(
                "the contract is for {} ticks, this run has {}",
                longer.ticks(),
                run.ticks()
            )),
            "{said}"
        );
    }

    #[test]
    fn a_contract_without_a_run_id_fits_any_run_id() {
        let run = model("ex3.1-first-order", None);
        let theirs = hello_of(&run, 5, Mode::Lockstep, None, 5);
        let answer = welcome(&run, &theirs, Mode::Lockstep, "any-id");
        assert_eq!(differences(&decode(&theirs), &decode(&answer)), None);
        // Negative control: with a run id, another one differs.
        let bound = hello_of(&run, 5, Mode::Lockstep, Some("other"), 5);
        let answer = welcome(&run, &bound, Mode::Lockstep, "any-id");
        assert!(differences(&decode(&bound), &decode(&answer)).is_some());
    }

    #[test]
    fn the_run_folders_copy_of_the_scenario_has_the_runs_fingerprint() {
        let run = model("ex3.1-first-order", Some(2.0));
        let dir = std::env::temp_dir().join(format!("cohort-fp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a scratch folder");
        let file = dir.join("scenario.toml");
        std::fs::write(&file, &run.resolved_toml).expect("writing");
        let copy = Model::load_with(file.to_str().expect("utf-8"), &Default::default())
            .expect("the copy loads");
        let _ = std::fs::remove_dir_all(&dir);
        // The copy's text names another source in a comment: not a difference.
        assert_ne!(copy.resolved_toml, run.resolved_toml);
        let fp = |m: &Model| schema::Fingerprint::of(m, 5, Mode::Lockstep, Some("r")).hash;
        assert_eq!(fp(&copy), fp(&run));
        // Negative control: another duration is.
        assert_ne!(fp(&model("ex3.1-first-order", Some(1.0))), fp(&run));
    }

    #[test]
    fn texts_round_trip_through_the_message() {
        let run = model("sim2-novel", None);
        let h = hello_of(&run, 2, Mode::Realtime, Some("abc-1"), 2);
        let s = decode(&h);
        assert_eq!(
            (s.scenario.as_str(), s.run_id.as_deref(), s.mode.as_str()),
            ("sim2-novel", Some("abc-1"), "realtime")
        );
        assert_eq!(s.ticks, run.ticks());
    }
}
