//! Two real processes over real iceoryx2 services.
#![allow(clippy::unwrap_used)]

use elhplan_tests::{Proc, TestRun, wait_for_line};
use iceoryx2::prelude::ipc;
use iceoryx2_bb_container::vector::Vector;
use shared_types::bus::{self, Bus, Qos, Topic};
use shared_types::{Limits, RobotId, SensorFrame, Validate};
use std::process::Command;
use std::time::{Duration, Instant};

const BULK_QOS: Qos = Qos {
    buffer: 256,
    history: 0,
    safe_overflow: false,
};

#[test]
fn ten_thousand_frames_arrive_in_order_and_intact() {
    let run = TestRun::new("xproc");
    let bus = Bus::<ipc::Service>::join(&run.id, "receiver").unwrap();
    // Subscribe before the publisher exists, so no frame can be missed.
    let rx = bus
        .subscriber_with::<SensorFrame>(Topic::Sensor(RobotId(0)), BULK_QOS)
        .unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_bus-peer"));
    cmd.args(["publish", run.id.as_str(), "10000"]);
    let mut peer = Proc::spawn("publisher", cmd).unwrap();

    let mut expected = 1u64;
    let deadline = Instant::now() + Duration::from_secs(60);
    let limits = Limits::MAX;
    while expected <= 10_000 && Instant::now() < deadline {
        rx.drain(|f| {
            assert_eq!(f.validate(&limits), Ok(()));
            assert_eq!(f.header.seq, expected, "lost or reordered frame");
            assert_eq!(f.pose.x, expected as f32, "corrupted pose");
            assert_eq!(f.pose.y, -(expected as f32));
            assert_eq!(f.room as u64, expected % 5);
            assert_eq!(f.visible.len() as u64, expected % 8, "corrupted list");
            for (i, s) in f.visible.iter().enumerate() {
                assert_eq!(s.id, (expected as u16).wrapping_add(i as u16) % 500);
            }
            expected += 1;
        })
        .unwrap();
        std::hint::spin_loop();
    }
    assert_eq!(
        expected,
        10_001,
        "received {} of 10000 frames",
        expected - 1
    );
    assert!(
        peer.wait_timeout(Duration::from_secs(20))
            .unwrap()
            .success()
    );
}

#[test]
fn sigkilled_publisher_is_cleaned_up_and_the_next_run_starts() {
    let run = TestRun::new("stale");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_bus-peer"));
    cmd.args(["hold", run.id.as_str()]);
    let mut peer = Proc::spawn("holder", cmd).unwrap();
    wait_for_line(&mut peer.child, "ready", Duration::from_secs(20)).unwrap();
    assert!(
        bus::count_run_files(&run.id) > 0,
        "the peer created no files?"
    );

    // SIGKILL: no destructor runs, the node and its ports stay behind.
    peer.child.kill().unwrap();
    peer.child.wait().unwrap();

    let removed = bus::remove_dead_nodes::<ipc::Service>(&bus::run_config(&run.id));
    assert!(removed >= 1, "the dead node was not found");

    // The next participant of the same run starts and talks normally.
    {
        let bus = Bus::<ipc::Service>::join(&run.id, "next").unwrap();
        let mut tx = bus
            .publisher::<SensorFrame>(Topic::Sensor(RobotId(0)))
            .unwrap();
        let rx = bus
            .subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))
            .unwrap();
        tx.publish(|f, seq| f.header = shared_types::Header::new(0, seq, 42))
            .unwrap();
        assert_eq!(rx.latest().unwrap().map(|f| f.header.tick), Some(42));
    }
    bus::remove_run_files(&run.id);
    assert_eq!(bus::count_run_files(&run.id), 0, "run files left behind");
}
