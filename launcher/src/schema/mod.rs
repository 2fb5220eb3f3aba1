//! `cohort schema`: the whole wire contract as one document, built from the definitions
//! the processes themselves use (message layouts from `cohort-ipc-schema`, service
//! settings from `cohort_ipc::contract`, slot meanings from `cohort-agents`, an agent's
//! ports from the run graph and `cohort_runtime::Wiring`), so that what a foreign process is told
//! is what cohort does. With a scenario and a vehicle it adds everything a foreign agent
//! needs to replace that vehicle and match cohort's own agent bit for bit.

use cohort_agents::{Agent, LawSpec};
use cohort_engine::{Freshness, Model};
use cohort_ipc::contract::{self, EventService, EventSettings, PubSubService};
use cohort_ipc_schema::graph::{CLOCK_BATCH, LOOKAHEAD};
use cohort_ipc_schema::layout::{FieldType, TypeLayout, layouts};
use cohort_ipc_schema::{self as s, names, process_index};
use cohort_ipc_schema::{Party, Role, Service};
use cohort_plant::{CarParams, SpeedLimit};
use cohort_runtime::Wiring;
use cohort_topology::Link;
use serde::Serialize;
use std::collections::BTreeMap;

use crate::args::Mode;

mod text;

pub use text::text;

/// The version of iceoryx2 cohort speaks (the workspace pins it with `=`).
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// The document.
#[derive(Debug, Clone, Serialize)]
pub struct Contract {
    pub schema_version: u32,
    pub iceoryx2: Iceoryx2,
    pub constants: Constants,
    pub types: Vec<TypeJson>,
    pub publish_subscribe: Vec<PubSubService>,
    pub events: Events,
    pub wake_flags: WakeFlagsJson,
    pub laws: Vec<LawSlots>,
    /// With `--scenario` and `--vehicle`: that agent's part.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<VehicleContract>,
}

/// How to join a run's iceoryx2 domain.
#[derive(Debug, Clone, Serialize)]
pub struct Iceoryx2 {
    pub version: &'static str,
    /// `ipc` (iceoryx2's inter-process service type).
    pub service_type: &'static str,
    pub config: &'static str,
    /// `config.global.prefix`.
    pub prefix: String,
    /// The prefix on a host with a tag (runs across hosts).
    pub prefix_on_tagged_host: &'static str,
    /// `config.global.root_path`.
    pub root_path: String,
    pub root_path_env: &'static str,
    pub services_root: String,
    pub attribute_key: &'static str,
    pub attribute_value: String,
    pub payload_type_name_prefix: &'static str,
    pub user_header: &'static str,
    pub publisher_backpressure: &'static str,
    pub publisher_max_loaned_samples: usize,
    pub signal_handling: &'static str,
}

/// Numbers every message refers to.
#[derive(Debug, Clone, Serialize)]
pub struct Constants {
    pub max_vehicles: usize,
    pub broadcast_len: usize,
    pub extras_len: usize,
    pub lookahead_ticks: u64,
    pub clock_batch_ticks: u64,
    pub source: BTreeMap<&'static str, u32>,
    pub process_index: BTreeMap<&'static str, usize>,
    pub command_kind: BTreeMap<&'static str, u32>,
    pub control: BTreeMap<&'static str, u32>,
    pub control_op: BTreeMap<&'static str, u32>,
    pub control_status: BTreeMap<&'static str, u32>,
    /// `Hello.mode`.
    pub hello_mode: BTreeMap<&'static str, u32>,
    /// Observers each `observe/*` service has slots for.
    pub observers: usize,
    /// An observer's node name.
    pub observer_node: &'static str,
}

/// A message type as JSON: what a ctypes or C struct needs.
#[derive(Debug, Clone, Serialize)]
pub struct TypeJson {
    pub name: &'static str,
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<FieldJson>,
}

#[derive(Debug, Clone, Serialize)]
pub struct FieldJson {
    pub name: &'static str,
    pub offset: usize,
    pub size: usize,
    /// `u32`, `f64[5]`, `Header`.
    #[serde(rename = "type")]
    pub ty: String,
    /// The element: `u8`, `u32`, `i32`, `u64`, `f64` or `Header`.
    pub scalar: &'static str,
    /// Array dimensions, outermost first; empty for a plain field.
    pub dims: Vec<usize>,
}

impl From<&TypeLayout> for TypeJson {
    fn from(l: &TypeLayout) -> TypeJson {
        TypeJson {
            name: l.name,
            type_name: l.type_name,
            size: l.size,
            align: l.align,
            fields: l
                .fields
                .iter()
                .map(|f| {
                    let (scalar, dims) = match &f.ty {
                        FieldType::Scalar(s) => (s.name(), Vec::new()),
                        FieldType::Array { of, dims } => (of.name(), dims.clone()),
                        FieldType::Header => ("Header", Vec::new()),
                    };
                    FieldJson {
                        name: f.name,
                        offset: f.offset,
                        size: f.ty.size(),
                        ty: f.ty.text(),
                        scalar,
                        dims,
                    }
                })
                .collect(),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Events {
    pub settings: EventSettings,
    pub services: Vec<EventService>,
    pub wake_names: [&'static str; 5],
}

/// The shared-memory "asleep" flags (see `cohort_ipc::wake_flags`).
#[derive(Debug, Clone, Serialize)]
pub struct WakeFlagsJson {
    /// `shm_open` name.
    pub shm_name: String,
    pub size: usize,
    /// Byte offset of process index `i`'s flag: `slot * i`.
    pub slot: usize,
    pub flag: &'static str,
    pub consumer: &'static str,
    pub producer: &'static str,
}

/// What a law puts in `Broadcast.values` and `Command.extras`.
#[derive(Debug, Clone, Serialize)]
pub struct LawSlots {
    pub law: &'static str,
    pub theorem: &'static str,
    pub broadcast: [&'static str; s::BROADCAST_LEN],
    /// Without a torque stage, or with the exact or robust one.
    pub extras: Vec<&'static str>,
    /// With the adaptive torque law (Thm 5.3).
    pub extras_adaptive: Vec<&'static str>,
}

/// One port a foreign agent opens.
#[derive(Debug, Clone, Serialize)]
pub struct PortJson {
    pub service: String,
    pub payload: &'static str,
    /// `subscriber`, `publisher`, `notifier`.
    pub port: &'static str,
    /// A subscriber's `buffer_size`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub buffer_size: Option<usize>,
    /// What the port is for.
    pub purpose: String,
}

/// One graph of the scenario as vehicle `j` sees it.
#[derive(Debug, Clone, Serialize)]
pub struct GraphJson {
    pub index: usize,
    pub name: String,
    /// `(i, a_ji)`, ascending `i`: the order the neighbour terms are summed in.
    pub neighbours: Vec<(usize, f64)>,
    /// `b_j`; 0: no leader link in this graph.
    pub leader_weight: f64,
}

/// The loss model of one of `j`'s incoming links.
#[derive(Debug, Clone, Serialize)]
pub struct LossJson {
    /// 0 is the leader.
    pub sender: usize,
    pub delay_ticks: u64,
    pub drop: f64,
}

/// `[safety]` as vehicle `j`'s agent applies it: cohort's agent runs the filter
/// (`cohort_agents::safety::filter`) behind its law when `filter` is true, on the vehicles
/// its sensor sample lists (`SensorSample.sensed`); a foreign agent that replaces it must
/// do the same to match it.
#[derive(Debug, Clone, Serialize)]
pub struct SafetyJson {
    /// Whether the filter runs for this vehicle.
    pub filter: bool,
    /// `D` (m): the distance the filter keeps between axles (a car's rear axles); also the
    /// body size the run's summary counts close approaches against, with the filter off.
    pub distance: f64,
    /// `gamma` (1/s) of the barrier condition (with the filter on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gain: Option<f64>,
    /// The sensing radius (m) around the look-ahead point (with the filter on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// `l` (m): the look-ahead point ahead of the axle (with the filter on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lookahead: Option<f64>,
    /// The plant whose one-step prediction the filter checks (with the filter on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub predicts: Option<&'static str>,
    /// Which command components the filter may change: `v, w` for a unicycle, `v` for a
    /// car (it brakes; its wheel reaches the heading only through the steering lag).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub changes: Option<&'static str>,
    /// The car whose step the filter predicts (`[car]`: wheelbase, steering limit, rate
    /// limit and lag), with the filter on for a car: a foreign filter needs all four to
    /// predict the car's step as cohort's does.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub car: Option<CarParams>,
}

impl SafetyJson {
    fn of(m: &Model) -> SafetyJson {
        use cohort_agents::safety::Vehicle;
        let f = m.r.safety.filter;
        SafetyJson {
            filter: f.is_some(),
            distance: m.r.safety.body_size,
            gain: f.map(|f| f.gain),
            radius: f.map(|f| f.radius),
            lookahead: f.map(|f| f.lookahead),
            predicts: f.map(|f| f.vehicle.model().name()),
            changes: f.map(|f| match f.vehicle {
                Vehicle::Unicycle => "v, w",
                Vehicle::Car(_) => "v",
            }),
            car: f.and_then(|f| match f.vehicle {
                Vehicle::Car(p) => Some(p),
                Vehicle::Unicycle => None,
            }),
        }
    }

    /// One line for the text tables.
    fn text(&self) -> String {
        match (self.gain, self.radius, self.lookahead, self.predicts) {
            (Some(gain), Some(radius), Some(l), Some(model)) if self.filter => format!(
                "safety filter on: D = {} m, gamma = {gain} 1/s, radius {radius} m, \
                 lookahead {l} m, predicts {model}, changes [{}]{}",
                self.distance,
                self.changes.unwrap_or(""),
                self.car.map_or(String::new(), |c| format!(
                    ", car wheelbase {} m, phi_max {} rad, phi_rate_max {} rad/s, \
                     steer_lag {} s",
                    c.wheelbase, c.phi_max, c.phi_rate_max, c.steer_lag
                ))
            ),
            _ => format!("safety filter off (body size D = {} m)", self.distance),
        }
    }
}

/// Everything agent `j` of a scenario must know.
#[derive(Debug, Clone, Serialize)]
pub struct VehicleContract {
    pub vehicle: usize,
    pub vehicles: usize,
    pub node_name: String,
    pub process_index: usize,
    pub header_source: usize,
    pub mode: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_id: Option<String>,
    pub scenario: String,
    /// The scenario's `name` (what the hello carries).
    pub scenario_name: String,
    pub plant_model: &'static str,
    pub state: Vec<&'static str>,
    pub input: Vec<&'static str>,
    pub command_kind: u32,
    pub dt: f64,
    /// The last tick `N`: ticks run `0..=N`.
    pub ticks: u64,
    /// The Euler step of the law's internal states: `dt` in lockstep, `speed / agent_rate`
    /// in realtime.
    pub control_period: f64,
    pub agent_rate: f64,
    pub plant_rate: f64,
    /// Realtime: what starts a control step, `timer` (its own loop at `agent_rate`) or
    /// `sensor` (the plant's sample of every `trigger_stride`-th tick).
    pub trigger: &'static str,
    /// Realtime, `sensor`: plant ticks per control step (`plant_rate / agent_rate`).
    pub trigger_stride: u64,
    /// Realtime: the `SCHED_FIFO` priority cohort's agents take (the plant runs above
    /// them, the leader and topology manager below); granted if the user may.
    pub realtime_priority: i32,
    /// A sample older than this many ticks is left out (realtime; never in lockstep).
    pub link_timeout_ticks: u64,
    pub offset: [f64; 2],
    /// The resolved `[law]` table of the scenario (kind and gains).
    pub law: serde_json::Value,
    /// The look-ahead law's smallest turning radius `r_min` (m) of its floor (L.4):
    /// `wheelbase / tan(phi_max)` of a car, 0 for a unicycle or another law.
    pub turn_radius: f64,
    /// The plant-side speed limit (`v_max`, `w_max`), which the safety filter's
    /// prediction applies as the plant will; `None`: no limit.
    pub speed_limit: Option<SpeedLimit>,
    pub broadcast: [&'static str; s::BROADCAST_LEN],
    pub extras: Vec<&'static str>,
    pub graphs: Vec<GraphJson>,
    /// Every sender `j` may hear, ascending (one delay line each).
    pub hears: Vec<usize>,
    pub hears_leader: bool,
    pub seed: u64,
    /// The loss model of every link `j` may hear (the leader as sender 0).
    pub loss: Vec<LossJson>,
    pub ports: Vec<PortJson>,
    /// Wake names its broadcast notifies (`vehicle/<i>`), and its command.
    pub broadcast_wakes: Vec<String>,
    pub command_wakes: Vec<String>,
    /// `[safety]`: whether the collision-avoidance filter runs behind the law, and how.
    pub safety: SafetyJson,
    /// What the controller's behaviour depends on, hashed: the foreign process sends it
    /// back in its hello, and the launcher refuses a contract that does not fit the run.
    pub fingerprint: Fingerprint,
    /// Realtime, in a run folder (`cohort run --external` writes it): where the agent
    /// may write its loop's timing report, in the format of `latency.json`'s processes,
    /// so that the run's latency table lists it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timing_report: Option<String>,
}

/// What [`Fingerprint::text`] is made of, in words (for a mismatch's explanation).
pub const FINGERPRINT_COVERS: [&str; 9] = [
    "the resolved scenario.toml (without comments, and without [realtime] tolerance and heading_tolerance)",
    "vehicle",
    "mode",
    "run id (when the contract names one)",
    "ticks",
    "dt",
    "control period",
    "agent rate",
    "plant rate",
];

/// The fingerprint of a vehicle's contract: FNV-1a 64 of [`Fingerprint::text`], which
/// holds everything the controller's behaviour depends on. The key fields also travel in
/// the hello on their own, so that a mismatch can be said in words.
#[derive(Debug, Clone, Serialize)]
pub struct Fingerprint {
    /// The hash, 16 lowercase hex digits (`Hello.fingerprint` as a `u64`).
    pub value: String,
    pub algorithm: &'static str,
    pub covers: [&'static str; 9],
    #[serde(skip)]
    pub hash: u64,
}

/// FNV-1a, 64 bits: small, stable, and easy to write in any language.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl Fingerprint {
    /// The text hashed for vehicle `j` of `m` in `mode` (`run_id`: `None` for a contract
    /// that fits any run id). Comments are left out (the resolved text names where it
    /// came from, which a run folder's copy says otherwise), and so are `[realtime]
    /// tolerance` and `heading_tolerance`: the launcher computes that bound (how a
    /// realtime run is judged) at launch and writes it into the run's scenario; no
    /// controller reads it.
    pub fn text(m: &Model, j: usize, mode: Mode, run_id: Option<&str>) -> String {
        let mut table = String::new();
        let mut scenario = String::new();
        for line in m.resolved_toml.lines() {
            let t = line.trim_start();
            if t.starts_with('[') {
                table = t.to_string();
            }
            let judged = t.starts_with("tolerance =") || t.starts_with("heading_tolerance =");
            if t.starts_with('#') || (table == "[realtime]" && judged) {
                continue;
            }
            scenario.push_str(line);
            scenario.push('\n');
        }
        let control_period = match mode {
            Mode::Lockstep => m.dt(),
            Mode::Realtime => m.r.realtime.control_period(),
        };
        format!(
            "cohort contract fingerprint 1\nvehicle = {j}\nmode = {}\nrun_id = {}\n\
             ticks = {}\ndt = {:e}\ncontrol_period = {control_period:e}\n\
             agent_rate = {:e}\nplant_rate = {:e}\n[scenario.toml]\n{scenario}",
            mode.name(),
            run_id.unwrap_or(""),
            m.ticks(),
            m.dt(),
            m.r.realtime.agent_rate,
            m.r.realtime.plant_rate,
        )
    }

    pub fn of(m: &Model, j: usize, mode: Mode, run_id: Option<&str>) -> Fingerprint {
        let hash = fnv1a64(Self::text(m, j, mode, run_id).as_bytes());
        Fingerprint {
            value: format!("{hash:016x}"),
            algorithm: "FNV-1a 64",
            covers: FINGERPRINT_COVERS,
            hash,
        }
    }
}

/// The contract; with `vehicle`, the part of agent `j` of `model` in `mode` (service
/// names concrete if `run_id` is given).
pub fn contract(
    vehicle: Option<(&Model, usize)>,
    run_id: Option<&str>,
    mode: Mode,
) -> anyhow::Result<Contract> {
    let id = run_id.unwrap_or("<run-id>");
    let root_path = match run_id {
        Some(_) => cohort_ipc::domain::iceoryx2_root()?,
        None => format!(
            "/tmp/cohort-<uid>/iceoryx2/ (or ${})",
            cohort_ipc::domain::ROOT_ENV
        ),
    };
    let vehicle = vehicle
        .map(|(m, j)| vehicle_contract(m, j, run_id, mode))
        .transpose()?;
    Ok(Contract {
        schema_version: s::SCHEMA_VERSION,
        iceoryx2: Iceoryx2 {
            version: ICEORYX2_VERSION,
            service_type: "ipc",
            config: "iceoryx2's built-in defaults (not a user iceoryx2.toml), with prefix and root_path set",
            prefix: s::domain_prefix(id),
            prefix_on_tagged_host: "cohort_<run-id>.<host>_",
            root_path,
            root_path_env: cohort_ipc::domain::ROOT_ENV,
            services_root: format!("{}/", names::root(id)),
            attribute_key: s::SCHEMA_ATTRIBUTE,
            attribute_value: s::SCHEMA_VERSION.to_string(),
            payload_type_name_prefix: "cohort::",
            user_header: "() (iceoryx2's unit type: name \"()\", size 0, alignment 1)",
            publisher_backpressure: "RetryUntilDelivered",
            publisher_max_loaned_samples: 1,
            signal_handling: "the process's own (cohort's processes disable iceoryx2's)",
        },
        constants: constants(),
        types: layouts().iter().map(TypeJson::from).collect(),
        publish_subscribe: contract::pubsub_services(),
        events: Events {
            settings: contract::event_settings(),
            services: contract::event_services(),
            wake_names: contract::WAKE_NAMES,
        },
        wake_flags: WakeFlagsJson {
            shm_name: format!("/{}", cohort_ipc::wake_flags::segment_name(id)),
            size: cohort_ipc::wake_flags::SIZE,
            slot: cohort_ipc::wake_flags::SLOT,
            flag: "u32",
            consumer: "before sleeping: store 1, full fence, poll once more, sleep on wake/<who> only if still nothing; store 0 after waking",
            producer: "after publishing: full fence; if the consumer's flag is not 0, atomically swap it to 0 and, if it was not 0, notify its wake/<who> event (event id 0)",
        },
        laws: law_slots(),
        vehicle,
    })
}

fn constants() -> Constants {
    use s::{command_kind as ck, control as c, control_op as op, control_status as st};
    Constants {
        max_vehicles: s::MAX_VEHICLES,
        broadcast_len: s::BROADCAST_LEN,
        extras_len: s::EXTRAS_LEN,
        lookahead_ticks: LOOKAHEAD,
        clock_batch_ticks: CLOCK_BATCH,
        observers: cohort_ipc_schema::graph::OBSERVERS,
        observer_node: cohort_ipc_schema::graph::OBSERVER_NODE,
        source: BTreeMap::from([
            ("leader", s::source::LEADER),
            ("plant", s::source::PLANT),
            ("topology", s::source::TOPOLOGY),
            ("recorder", s::source::RECORDER),
            ("launcher", s::source::LAUNCHER),
            ("tool", s::source::TOOL),
        ]),
        process_index: BTreeMap::from([
            ("leader", process_index::LEADER),
            ("plant", process_index::PLANT),
            ("topology", process_index::TOPOLOGY),
            ("recorder", process_index::RECORDER),
        ]),
        command_kind: BTreeMap::from([
            ("velocities", ck::VELOCITIES),
            ("torques", ck::TORQUES),
            ("scalar", ck::SCALAR),
        ]),
        control: BTreeMap::from([
            ("START", c::START),
            ("STOP", c::STOP),
            ("TICK", c::TICK),
            ("DIVERGED", c::DIVERGED),
            ("DONE", c::DONE),
            ("VEHICLE_LOST", c::VEHICLE_LOST),
        ]),
        control_op: BTreeMap::from([
            ("DISABLE_LINK", op::DISABLE_LINK),
            ("ENABLE_LINK", op::ENABLE_LINK),
            ("DISABLE_VEHICLE", op::DISABLE_VEHICLE),
            ("STATUS", op::STATUS),
            ("VEHICLE_DIED", op::VEHICLE_DIED),
        ]),
        control_status: BTreeMap::from([
            ("OK", st::OK),
            ("NO_SUCH_LINK", st::NO_SUCH_LINK),
            ("NO_SUCH_VEHICLE", st::NO_SUCH_VEHICLE),
            ("BAD_REQUEST", st::BAD_REQUEST),
            ("RUN_OVER", st::RUN_OVER),
        ]),
        hello_mode: BTreeMap::from([
            ("lockstep", s::hello_mode::LOCKSTEP),
            ("realtime", s::hello_mode::REALTIME),
        ]),
    }
}

/// One law of each kind, to read the slot names off.
fn law_slots() -> Vec<LawSlots> {
    use cohort_agents::{EtaDerivative, TorqueLaw, TorqueSpec};
    let adaptive = || {
        Some(TorqueSpec {
            law: TorqueLaw::Adaptive {
                gamma: [1.0, 1.0],
                projection: [0.1, 10.0],
            },
            k: 1.0,
            nominal: cohort_plant::DynamicParams {
                m: 1.0,
                inertia: 1.0,
                r1: 0.1,
                r2: 0.1,
                b: 0.25,
            },
            eta_derivative: EtaDerivative::Analytic,
        })
    };
    let cascade = |torque| LawSpec::Cascade {
        k2: 1.0,
        k3: 1.0,
        p1: 1.0,
        p2: 1.0,
        torque,
    };
    let novel = |torque| LawSpec::Novel {
        alpha1: 1.0,
        ku: 1.0,
        rho1: 1.0,
        rho2: 1.0,
        boundary_layer: 0.0,
        torque,
    };
    let look_ahead = LawSpec::LookAhead {
        distance: 1.0,
        gain: 1.0,
        turn_radius: 0.0,
    };
    let rows: [(&str, &str, LawSpec, LawSpec); 6] = [
        (
            "first-order",
            "Ex 3.1, (3.8)",
            LawSpec::FirstOrder { p: 1.0 },
            LawSpec::FirstOrder { p: 1.0 },
        ),
        (
            "double-integrator",
            "Ex 3.2, (3.20)",
            LawSpec::DoubleIntegrator { k1: 1.0, p: 1.0 },
            LawSpec::DoubleIntegrator { k1: 1.0, p: 1.0 },
        ),
        (
            "single-vehicle",
            "Thm 4.4",
            LawSpec::SingleVehicle {
                k1: 1.0,
                k2: 1.0,
                k3: 1.0,
            },
            LawSpec::SingleVehicle {
                k1: 1.0,
                k2: 1.0,
                k3: 1.0,
            },
        ),
        (
            "cascade",
            "Thm 4.5-4.7 (+ Thm 5.1-5.3)",
            cascade(None),
            cascade(adaptive()),
        ),
        (
            "novel",
            "Thm 4.8-4.10 (+ Thm 5.1-5.3)",
            novel(None),
            novel(adaptive()),
        ),
        (
            "look-ahead",
            "beyond the thesis (docs/control-laws.md §14)",
            look_ahead.clone(),
            look_ahead,
        ),
    ];
    rows.into_iter()
        .map(|(law, theorem, plain, adaptive)| LawSlots {
            law,
            theorem,
            broadcast: Agent::broadcast_slots(&plain),
            extras: Agent::extra_columns(&plain).to_vec(),
            extras_adaptive: Agent::extra_columns(&adaptive).to_vec(),
        })
        .collect()
}

fn vehicle_contract(
    m: &Model,
    j: usize,
    run_id: Option<&str>,
    mode: Mode,
) -> anyhow::Result<VehicleContract> {
    let vehicles = m.vehicles();
    anyhow::ensure!(
        (1..=vehicles).contains(&j),
        "--vehicle {j}: {} has vehicles 1..={vehicles}",
        m.r.name
    );
    let id = run_id.unwrap_or("<run-id>");
    let wiring = Wiring::of(m);
    let me = Role::Agent(j);
    let realtime = mode == Mode::Realtime;
    let buffer = |service: Service| service.buffer_for(Party::Role(me), realtime);
    let wakes = |service: Service| -> Vec<String> {
        wiring.wakes(service).into_iter().map(Role::wake).collect()
    };
    let rt = &m.r.realtime;
    let control_period = match mode {
        Mode::Lockstep => m.dt(),
        Mode::Realtime => rt.control_period(),
    };
    let law: toml::Value = toml::from_str::<toml::Table>(&m.resolved_toml)?
        .remove("law")
        .unwrap_or(toml::Value::Table(toml::Table::new()));
    let loss = std::iter::once(0)
        .filter(|_| wiring.hears_leader(j))
        .chain(wiring.hears(j).iter().copied())
        .map(|i| {
            let l = m.r.faults.loss.for_link(Link::new(j, i));
            LossJson {
                sender: i,
                delay_ticks: l.delay,
                drop: l.drop,
            }
        })
        .collect();
    let graphs =
        m.r.graphs
            .iter()
            .enumerate()
            .map(|(index, (name, g))| GraphJson {
                index,
                name: name.clone(),
                neighbours: g.in_neighbours(j),
                leader_weight: g.leader_weight(j),
            })
            .collect();
    let sub = |service: Service, purpose: &str| PortJson {
        service: service.name(id),
        payload: service.doc().payload,
        port: "subscriber",
        buffer_size: Some(buffer(service)),
        purpose: purpose.to_string(),
    };
    let publ = |service: Service, purpose: &str| PortJson {
        service: service.name(id),
        payload: service.doc().payload,
        port: "publisher",
        buffer_size: None,
        purpose: purpose.to_string(),
    };
    let mut ports = vec![
        sub(Service::Control, "START (begin), STOP (the run is over)"),
        PortJson {
            service: names::ready(id),
            payload: "event",
            port: "notifier",
            buffer_size: None,
            purpose: format!("notify event id {j} once every port is up, every 0.5 s until START"),
        },
    ];
    for &i in wiring.hears(j) {
        ports.push(sub(
            Service::Broadcast(i),
            &format!("vehicle {i}'s broadcast"),
        ));
    }
    ports.extend([
        publ(
            Service::Broadcast(j),
            "this vehicle's broadcast, every tick",
        ),
        publ(Service::Command(j), "this vehicle's command, every tick"),
        sub(Service::Sensor(j), "this vehicle's state"),
        sub(
            Service::Leader,
            "the leader (runs up to lookahead_ticks ahead)",
        ),
        sub(
            Service::Topology,
            "the links in force (runs up to lookahead_ticks ahead)",
        ),
        sub(
            Service::Lost,
            "VEHICLE_LOST notices: stop waiting for that neighbour",
        ),
        publ(
            Service::Hello(j),
            "with every ready notification until START: this contract's key fields and fingerprint",
        ),
        sub(
            Service::Welcome(j),
            "the launcher's answer to each hello: the run's values; another fingerprint: leave",
        ),
    ]);
    Ok(VehicleContract {
        vehicle: j,
        vehicles,
        node_name: me.node(),
        process_index: j,
        header_source: j,
        mode: mode.name(),
        run_id: run_id.map(str::to_string),
        scenario: m.origin.clone(),
        scenario_name: m.r.name.clone(),
        plant_model: m.r.model.name(),
        state: m.r.model.state_names().to_vec(),
        input: m.r.model.input_names().to_vec(),
        command_kind: cohort_runtime::wire::command_kind(m),
        dt: m.dt(),
        ticks: m.ticks(),
        control_period,
        agent_rate: rt.agent_rate,
        plant_rate: rt.plant_rate,
        trigger: rt.trigger.name(),
        trigger_stride: cohort_scenario::Realtime::stride_of(rt.plant_rate, rt.agent_rate)
            .unwrap_or(1),
        realtime_priority: cohort_os::sched::priority::AGENT,
        link_timeout_ticks: Freshness::from_seconds(rt.link_timeout, m.dt()).max_age_ticks,
        offset: m.r.offsets[j - 1],
        law: serde_json::to_value(law)?,
        turn_radius: match m.r.law {
            LawSpec::LookAhead { turn_radius, .. } => turn_radius,
            _ => 0.0,
        },
        speed_limit: m.r.speed_limit,
        broadcast: Agent::broadcast_slots(&m.r.law),
        extras: Agent::extra_columns(&m.r.law).to_vec(),
        graphs,
        hears: wiring.hears(j).to_vec(),
        hears_leader: wiring.hears_leader(j),
        seed: m.r.seed,
        loss,
        ports,
        broadcast_wakes: wakes(Service::Broadcast(j)),
        command_wakes: wakes(Service::Command(j)),
        safety: SafetyJson::of(m),
        fingerprint: Fingerprint::of(m, j, mode, run_id),
        timing_report: None,
    })
}

/// The flags of `cohort schema`.
#[derive(clap::Args, Debug, Clone)]
pub struct SchemaArgs {
    /// Print the contract as JSON (what a foreign process or a code generator reads)
    /// instead of tables.
    #[arg(long)]
    pub json: bool,
    /// A scenario (path or built-in name): with --vehicle, add that vehicle's part: its
    /// law and gains, neighbours and link weights per graph, loss model, ports [default:
    /// none, the contract alone].
    #[arg(long, value_name = "SCENARIO", requires = "vehicle")]
    pub scenario: Option<String>,
    /// (--scenario) The vehicle a foreign agent replaces, 1..=m.
    #[arg(long, value_name = "J", requires = "scenario")]
    pub vehicle: Option<usize>,
    /// Give the service names, prefix and root path of this run id instead of
    /// placeholders [default: `<run-id>`].
    #[arg(long, value_name = "ID")]
    pub run_id: Option<String>,
    /// (--vehicle) The run's mode: lockstep or realtime (settles the buffer sizes and
    /// the control period).
    #[arg(long, value_enum, default_value_t = Mode::Lockstep)]
    pub mode: Mode,
}

/// `cohort schema`: prints the contract (with `model`, vehicle `args.vehicle`'s part).
pub fn print(args: &SchemaArgs, model: Option<&Model>) -> anyhow::Result<()> {
    if let Some(id) = &args.run_id {
        s::check_run_id(id)?;
    }
    let vehicle = model.zip(args.vehicle);
    let c = contract(vehicle, args.run_id.as_deref(), args.mode)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c)?);
    } else {
        print!("{}", text(&c));
    }
    Ok(())
}
