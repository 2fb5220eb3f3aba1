//! What a launch will do, decided before anything starts: the run id, this host's share
//! of the roles, the wait strategy, where the binaries are, and each role's command line.
//! Everything here is checked and refused with a clear message before a single process
//! or shared-memory file exists.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use cohort_engine::Model;
use cohort_ipc::WaitStrategy;
use cohort_ipc::tunnel::Placement;
use cohort_ipc_schema::Role;

use super::ProcessArgs;
use crate::args::{Mode, RoleArgs};

/// The binary of the Zenoh tunnel (built from the separate `tunnel/` workspace).
pub const TUNNEL_BINARY: &str = "cohort-tunnel";

/// One role process to start on this host.
#[derive(Debug, Clone, PartialEq)]
pub struct RolePlan {
    /// `plant`, `agent-3`, ...: its node, its log file, its name in every message.
    pub name: String,
    pub index: usize,
    pub binary: &'static str,
    /// Its own flags (`--vehicle 3`, `--out DIR`), before the shared [`RoleArgs`].
    pub extra: Vec<String>,
}

/// A launch, decided.
#[derive(Debug, Clone)]
pub struct Plan {
    pub run_id: String,
    /// This host's iceoryx2 domain of the run.
    pub domain: String,
    pub mode: Mode,
    pub placement: Placement,
    /// This host runs the plant: it starts and stops the run and writes the run folder.
    pub primary: bool,
    /// A run across hosts (`--only`).
    pub split: bool,
    pub wants_tunnel: bool,
    /// The wait strategy the roles get (polling across hosts).
    pub wait: WaitStrategy,
    pub bin_dir: PathBuf,
    /// The run folder, absolute.
    pub out: PathBuf,
    /// The run folder's resolved scenario, which every role loads.
    pub scenario_file: PathBuf,
    /// This host's roles, the recorder first.
    pub roles: Vec<RolePlan>,
    /// The roles left to processes cohort does not start (`--external`), as indices.
    pub external: Vec<usize>,
    /// How long the launcher waits for every process's ready (s).
    pub start_timeout: f64,
}

impl Plan {
    /// Decides the launch of `m` into `out` with `p`.
    pub fn new(m: &Model, out: &Path, p: &ProcessArgs) -> anyhow::Result<Plan> {
        let vehicles = m.vehicles();
        if vehicles > cohort_ipc_schema::MAX_VEHICLES {
            bail!(
                "{vehicles} vehicles: the process engine carries at most {}",
                cohort_ipc_schema::MAX_VEHICLES
            );
        }
        let placement = match &p.only {
            Some(spec) => Placement::parse(spec, vehicles)?,
            None => Placement::all(vehicles),
        };
        let external: Vec<usize> = match &p.external {
            Some(spec) => Placement::parse_external(spec, vehicles)?
                .indices()
                .collect(),
            None => Vec::new(),
        };
        let split = p.only.is_some();
        let run_id = match (&p.run_id, split) {
            (Some(id), _) => id.clone(),
            (None, false) => cohort_ipc::housekeeping::fresh_run_id(),
            (None, true) => {
                bail!("--only needs --run-id: every host of a run must be given the same run id")
            }
        };
        cohort_ipc_schema::check_run_id(&run_id)?;
        // Every strategy works across hosts (a wake flag is host-local, but each host's
        // tunnel wakes the sleepers of its host after relaying what came from another),
        // but a tunnel hop outlasts adaptive's polling budget, so adaptive would sleep at
        // every hop: it polls instead (sim2-novel on loopback, debug build: about 590
        // ticks/s with yield, 425 with block).
        let wait = match (split && p.mode == Mode::Lockstep, p.shared.wait) {
            (true, WaitStrategy::Adaptive) => WaitStrategy::Yield,
            (_, w) => w,
        };
        let wants_tunnel =
            !p.tunnel_listen.is_empty() || !p.tunnel_connect.is_empty() || p.zenoh_config.is_some();
        if wants_tunnel && !split {
            bail!("--tunnel-listen, --tunnel-connect and --zenoh-config need --only");
        }
        if let Some(cpus) = &p.shared.cpus {
            cohort_os::sched::parse_cpus(cpus)?;
        }
        cohort_ipc::domain::set_host(p.shared.host.as_deref())?;
        let bin_dir = find_bin_dir(p.bin_dir.as_deref())?;
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let out =
            std::fs::canonicalize(out).with_context(|| format!("resolving {}", out.display()))?;
        out.to_str()
            .ok_or_else(|| anyhow!("the run folder path {} is not UTF-8", out.display()))?;
        // The recorder first, so it is up before anything it records.
        let mut roles: Vec<RolePlan> = [Role::Recorder, Role::Plant, Role::Leader, Role::Topology]
            .into_iter()
            .chain((1..=vehicles).map(Role::Agent))
            .map(|r| RolePlan::of(r, &out))
            .collect();
        roles.retain(|r| placement.contains(r.index) && !external.contains(&r.index));
        Ok(Plan {
            domain: cohort_ipc::domain::domain_of(&run_id),
            primary: placement.is_primary(),
            scenario_file: out.join(cohort_runfolder::SCENARIO),
            run_id,
            mode: p.mode,
            placement,
            split,
            wants_tunnel,
            wait,
            bin_dir,
            out,
            roles,
            external,
            start_timeout: p.start_timeout(),
        })
    }

    /// The flags every role of this launch gets (each adds its own, [`RolePlan::extra`]).
    pub fn role_args(&self, m: &Model, p: &ProcessArgs, clock_offset_ns: i64) -> RoleArgs {
        let mut shared = p.shared.clone();
        shared.wait = self.wait;
        RoleArgs {
            origin: Some(m.origin.clone()),
            shared,
            parent_pid: Some(std::process::id()),
            clock_offset_ns,
            // The roles wait for START longer than the launcher waits for everyone's
            // ready, so that a slow outside process never leaves them gone.
            start_timeout: p.start_timeout() + 30.0,
            ..RoleArgs::new(
                &self.scenario_file.display().to_string(),
                &self.run_id,
                self.mode,
            )
        }
    }

    /// The command line of `role`: its own flags, then the shared ones, with its timing
    /// report in `latency_dir` (realtime).
    pub fn argv(&self, role: &RolePlan, base: &RoleArgs, latency_dir: &Path) -> Vec<String> {
        let mut args = base.clone();
        if self.mode.is_realtime() {
            args.latency_out = Some(latency_dir.join(format!("{}.json", role.name)));
        }
        let mut argv = role.extra.clone();
        argv.extend(args.to_argv());
        argv
    }

    /// The folder of this run's logs.
    pub fn logs(&self) -> PathBuf {
        self.out.join(cohort_runfolder::LOGS)
    }

    /// The folder of the processes' timing reports (realtime), merged into
    /// `latency.json` at the end.
    pub fn latency_dir(&self) -> PathBuf {
        self.out.join(cohort_runfolder::TIMING)
    }
}

impl RolePlan {
    /// `role`'s process, with the flags only it takes (the recorder its run folder `out`,
    /// an agent its vehicle).
    fn of(role: Role, out: &Path) -> RolePlan {
        let extra = match role {
            Role::Recorder => vec!["--out".into(), out.display().to_string()],
            Role::Agent(j) => vec!["--vehicle".into(), j.to_string()],
            Role::Plant | Role::Leader | Role::Topology => Vec::new(),
        };
        RolePlan {
            name: role.node(),
            index: role.index(),
            binary: role.binary(),
            extra,
        }
    }
}

/// The binaries of the roles, one per kind.
pub fn role_binaries() -> Vec<&'static str> {
    Role::all(1).map(Role::binary).collect()
}

/// Finds the folder holding the role binaries: `--bin-dir`, else the running executable's
/// folder, else its parent (a test binary runs from `target/<profile>/deps`).
pub fn find_bin_dir(explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
    let binaries = role_binaries();
    let has_all = |dir: &Path| binaries.iter().all(|b| dir.join(b).is_file());
    if let Some(dir) = explicit {
        if has_all(dir) {
            return Ok(dir.to_path_buf());
        }
        bail!(
            "--bin-dir {} does not hold all of {}",
            dir.display(),
            binaries.join(", ")
        );
    }
    let exe = std::env::current_exe().context("locating the running executable")?;
    let mut candidates = Vec::new();
    if let Some(dir) = exe.parent() {
        candidates.push(dir.to_path_buf());
        if let Some(parent) = dir.parent() {
            candidates.push(parent.to_path_buf());
        }
    }
    for dir in &candidates {
        if has_all(dir) {
            return Ok(dir.clone());
        }
    }
    bail!(
        "cannot find the process binaries ({}) next to {}; build them (`cargo build -p \
         cohort`) or pass --bin-dir",
        binaries.join(", "),
        exe.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_role_command_line_parses_back() {
        let m = Model::load("sim2-novel").expect("built-in");
        let dir = std::env::temp_dir().join(format!("cohort-plan-{}", std::process::id()));
        let p = ProcessArgs {
            run_id: Some("plan-test".into()),
            bin_dir: None,
            ..ProcessArgs::default()
        };
        // Without the binaries next to the test, only the pieces that need none.
        let plan = Plan {
            run_id: "plan-test".into(),
            domain: "plan-test".into(),
            mode: Mode::Lockstep,
            placement: Placement::all(5),
            primary: true,
            split: false,
            wants_tunnel: false,
            wait: WaitStrategy::Yield,
            bin_dir: dir.clone(),
            out: dir.clone(),
            scenario_file: dir.join("scenario.toml"),
            roles: Vec::new(),
            external: Vec::new(),
            start_timeout: 30.0,
        };
        let base = plan.role_args(&m, &p, 0);
        assert_eq!(
            base.shared.wait,
            WaitStrategy::Yield,
            "the plan's wait wins"
        );
        assert_eq!(base.parent_pid, Some(std::process::id()));
        let agent = RolePlan {
            name: "agent-2".into(),
            index: 2,
            binary: "cohort-agent",
            extra: vec!["--vehicle".into(), "2".into()],
        };
        let argv = plan.argv(&agent, &base, &dir);
        assert_eq!(&argv[..2], ["--vehicle", "2"]);
        assert!(argv.windows(2).any(|w| w == ["--run-id", "plan-test"]));
    }
}
