//! The two reading policies of an inbox, over real iceoryx2 services in this process: in
//! lockstep every tick in order (a sample past the tick asked for is a protocol error),
//! in realtime the newest sample, whatever its tick.

use cohort_ipc::{IpcError, Kind, Run};
use cohort_ipc_schema::{SensorSample, names};
use cohort_runtime::Mode;
use cohort_runtime::ports::{Depth, Inbox, Outbox, Ports};

fn sample(tick: u64) -> SensorSample {
    cohort_runtime::wire::sensor_msg(1, tick, tick as f64 * 0.001, &[tick as f64; 5], &[])
}

fn run_id(tag: &str) -> String {
    format!("p{}-{tag}", std::process::id())
}

/// A run of this test alone in `mode`, with vehicle 1's sensor service: its outbox and
/// an inbox on it.
fn open(tag: &str, mode: Mode) -> (Run, Outbox<SensorSample>, Inbox<SensorSample>) {
    let id = run_id(tag);
    let run = Run::join_mode(&id, "probe", 5, mode.is_realtime()).expect("joining");
    let ports = Ports { run: &run, mode };
    let name = names::sensor(&id, 1);
    let out = ports.outbox(name.clone(), Kind::Sensor).expect("outbox");
    let inbox = ports.inbox(name, Kind::Sensor, Depth::Step).expect("inbox");
    (run, out, inbox)
}

fn end(run: Run) {
    let domain = run.domain().to_string();
    drop(run);
    let _ = cohort_ipc::transport::cleanup_dead_nodes(&domain);
    let _ = cohort_ipc::transport::remove_domain_counter(&domain);
}

#[test]
fn lockstep_inboxes_deliver_every_tick_in_order() {
    let (run, out, mut inbox) = open("exact", Mode::Lockstep);
    assert!(!inbox.poll(0).expect("poll"), "nothing yet");
    out.send(sample(0)).expect("send");
    out.send(sample(1)).expect("send");
    assert!(inbox.poll(0).expect("poll"));
    assert_eq!(inbox.latest().map(|s| s.header.tick), Some(0));
    assert!(inbox.poll(1).expect("poll"));
    assert_eq!(inbox.stamped().map(|s| s.tick), Some(1));
    // Tick 3 where 2 was due: out of step.
    out.send(sample(3)).expect("send");
    assert!(matches!(
        inbox.poll(2),
        Err(IpcError::OutOfStep {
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
    let (run, out, mut inbox) = open("newest", Mode::Realtime);
    assert!(!inbox.poll(0).expect("poll"));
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
