//! The runtime's ports over real iceoryx2 services in this process: the plant's outbox
//! and an agent's inbox on vehicle 1's sensor service, read by the two policies (in
//! lockstep every tick in order, a sample past the tick asked for a protocol error; in
//! realtime the newest sample, whatever its tick, never waited for), and a port the run graph does not
//! wire refused.

use cohort_engine::{Model, Overrides};
use cohort_ipc::Run;
use cohort_ipc_schema::{Role, SensorSample, Service};
use cohort_launcher::iox::IoxTransport;
use cohort_runtime::port::{Inbox, Outbox, PortError};
use cohort_runtime::{Policies, Ports, Wiring};

fn sample(tick: u64) -> SensorSample {
    cohort_runtime::wire::sensor_msg(1, tick, tick as f64 * 0.001, &[tick as f64; 5], &[])
}

fn run_id(tag: &str) -> String {
    format!("p{}-{tag}", std::process::id())
}

fn model() -> Model {
    Model::load_with("sim1-cascade", &Overrides::default()).expect("built-in")
}

/// A run of this test alone with `policies`: the plant's sensor outbox of vehicle 1 and
/// agent 1's inbox on it.
fn open(tag: &str, policies: Policies) -> (Run, Outbox<SensorSample>, Inbox<SensorSample>) {
    let id = run_id(tag);
    let m = model();
    let wiring = Wiring::of(&m);
    let run = Run::join_mode(&id, "probe", m.vehicles(), policies.is_realtime()).expect("joining");
    let transport = IoxTransport::new(&run).expect("transport");
    let ports = |role| Ports {
        transport: &transport,
        role,
        run_id: &id,
        wiring: &wiring,
        policies,
        meter: None,
    };
    let out = ports(Role::Plant)
        .outbox(Service::Sensor(1))
        .expect("outbox");
    let inbox = ports(Role::Agent(1))
        .inbox(Service::Sensor(1))
        .expect("inbox");
    (run, out, inbox)
}

fn end(run: Run) {
    let domain = run.domain().to_string();
    drop(run);
    let _ = cohort_ipc::housekeeping::cleanup_dead_nodes(&domain);
    let _ = cohort_ipc::housekeeping::remove_domain_counter(&domain);
}

#[test]
fn lockstep_inboxes_deliver_every_tick_in_order() {
    let (run, mut out, mut inbox) = open("exact", Policies::Lockstep);
    assert!(!inbox.poll(0).expect("poll"), "nothing yet");
    out.send(sample(0)).expect("send");
    out.send(sample(1)).expect("send");
    assert!(inbox.poll(0).expect("poll"));
    assert_eq!(inbox.latest().map(|s| s.header.tick), Some(0));
    assert!(inbox.poll(1).expect("poll"));
    assert_eq!(inbox.latest().map(|s| s.header.tick), Some(1));
    // Tick 3 where 2 was due: out of step.
    out.send(sample(3)).expect("send");
    assert!(matches!(
        inbox.poll(2),
        Err(PortError::OutOfStep {
            expected: 2,
            got: 3,
            ..
        })
    ));
    drop((out, inbox));
    end(run);
}

#[test]
fn realtime_inboxes_hold_the_newest_sample() {
    let (run, mut out, mut inbox) = open("newest", Policies::Realtime);
    // Never waited for: "in" at once, holding nothing yet.
    assert!(inbox.poll(0).expect("poll"));
    assert!(inbox.latest().is_none());
    // More than the buffer holds: the oldest are overwritten, the newest is kept, and
    // the tick asked for does not matter.
    for k in 0..20 {
        out.send(sample(k)).expect("send");
    }
    assert!(inbox.poll(5).expect("poll"));
    assert_eq!(inbox.latest().map(|s| s.header.tick), Some(19));
    drop((out, inbox));
    end(run);
}

#[test]
fn a_port_the_run_graph_does_not_wire_is_refused() {
    let id = run_id("unwired");
    let m = model();
    let wiring = Wiring::of(&m);
    let run = Run::join_mode(&id, "probe", m.vehicles(), false).expect("joining");
    let transport = IoxTransport::new(&run).expect("transport");
    let ports = |role| Ports {
        transport: &transport,
        role,
        run_id: &id,
        wiring: &wiring,
        policies: Policies::Lockstep,
        meter: None,
    };
    // Agent 2 does not read agent 1's sensor, nor publish the plant's samples...
    let refused = ports(Role::Agent(2)).inbox::<SensorSample>(Service::Sensor(1));
    assert!(matches!(refused, Err(PortError::NotWired { .. })));
    let refused = ports(Role::Agent(1)).outbox::<SensorSample>(Service::Sensor(1));
    assert!(matches!(refused, Err(PortError::NotWired { .. })));
    // ...while agent 1 may read its own.
    assert!(
        ports(Role::Agent(1))
            .inbox::<SensorSample>(Service::Sensor(1))
            .is_ok()
    );
    end(run);
}
