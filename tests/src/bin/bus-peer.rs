//! A peer process for cross-process bus tests: publishes frames, or joins
//! and hangs so a test can SIGKILL it and check stale-resource cleanup.

use anyhow::{Context, bail};
use iceoryx2::prelude::ipc;
use iceoryx2_bb_container::vector::Vector;
use shared_types::bus::{Bus, Qos, RunId, Topic};
use shared_types::{Header, RobotId, SeenObject, SensorFrame};
use std::time::Duration;

/// The buffer both ends of the bulk test use: big enough that a blocking
/// publisher never loses a frame.
pub const BULK_QOS: Qos = Qos {
    buffer: 256,
    history: 0,
    safe_overflow: false,
};

/// Content derived from the sequence number, so the receiver can check it.
fn fill(frame: &mut SensorFrame, seq: u64) {
    frame.header = Header::new(0, seq, seq);
    frame.robot = 0;
    frame.room = (seq % 5) as u8;
    frame.pose.x = seq as f32;
    frame.pose.y = -(seq as f32);
    frame.visible.clear();
    for i in 0..(seq % 8) {
        let _ = frame.visible.push(SeenObject {
            id: (seq as u16).wrapping_add(i as u16) % 500,
            class: (i % 3) as u16,
            ..SeenObject::default()
        });
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(mode), Some(run)) = (args.get(1), args.get(2)) else {
        bail!("usage: bus-peer <publish N | hold> <run-id>");
    };
    let run = RunId::new(run)?;
    let bus = Bus::<ipc::Service>::join(&run, "bus-peer")?;
    match mode.as_str() {
        "publish" => {
            let count: u64 = args.get(3).context("publish needs a count")?.parse()?;
            let mut tx = bus.publisher_with::<SensorFrame>(Topic::Sensor(RobotId(0)), BULK_QOS)?;
            let wake = bus.waker(Topic::WakeRobot(RobotId(0)))?;
            println!("ready");
            for _ in 0..count {
                tx.publish(fill)?;
            }
            wake.wake()?;
            println!("done {count}");
            Ok(())
        }
        "hold" => {
            let _tx = bus.publisher::<SensorFrame>(Topic::Sensor(RobotId(0)))?;
            println!("ready");
            loop {
                std::thread::sleep(Duration::from_secs(1));
            }
        }
        other => bail!("unknown mode {other}"),
    }
}
