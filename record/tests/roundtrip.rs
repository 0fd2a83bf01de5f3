//! Recordings over a real (process-local) iceoryx2 bus: every channel
//! written and read back against its schema, files cut off mid-write,
//! files that are not recordings, and a stalled writer that must not hold
//! up any publisher.

use iceoryx2::prelude::local;
use record::recorder::{EXCHANGES_TOPIC, RecordOptions, Recording};
use record::{InspectError, inspect};
use shared_types::bus::{Bus, RunId, Topic};
use shared_types::vec::Vector as _;
use shared_types::{
    ActionCommand, AgentReport, EpisodeStatus, Header, MotorCommand, OperatorStop, Pose, RobotId,
    SeenObject, SensorFrame, TaskBrief,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

fn temp_file(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("elhplan-record-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join("run.mcap")
}

fn options(path: &Path, paused: Option<Arc<AtomicBool>>) -> RecordOptions {
    let mut o = RecordOptions::new(
        path.to_path_buf(),
        2,
        BTreeMap::from([("task".to_string(), "household-00".to_string())]),
    );
    o.writer_paused = paused;
    o
}

/// Publishes `n` rounds of every sample service of a 2-robot run.
fn publish_rounds(run: &RunId, n: u64, pause_every: Option<(u64, Duration)>) -> u64 {
    let bus = Bus::<local::Service>::join(run, "sim").expect("join");
    let mut brief = bus.publisher::<TaskBrief>(Topic::Brief).expect("brief");
    let mut status = bus
        .publisher::<EpisodeStatus>(Topic::Status)
        .expect("status");
    let mut estop = bus.publisher::<OperatorStop>(Topic::Estop).expect("estop");
    let mut per_robot = Vec::new();
    for r in 0..2u8 {
        let id = RobotId(r);
        per_robot.push((
            bus.publisher::<SensorFrame>(Topic::Sensor(id))
                .expect("sensor"),
            bus.publisher::<MotorCommand>(Topic::Motor(id))
                .expect("motor"),
            bus.publisher::<AgentReport>(Topic::Report(id))
                .expect("report"),
            bus.publisher::<ActionCommand>(Topic::Action(id))
                .expect("action"),
        ));
    }
    let mut sent = 0;
    brief
        .publish(|m, seq| m.header = Header::new(u32::MAX, seq, 0))
        .expect("send");
    estop
        .publish(|m, seq| m.header = Header::new(7, seq, 0))
        .expect("send");
    sent += 2;
    for tick in 0..n {
        for (r, (sensor, motor, report, action)) in per_robot.iter_mut().enumerate() {
            sensor
                .publish(|m, seq| {
                    m.header = Header::new(u32::MAX, seq, tick);
                    m.robot = r as u8;
                    m.pose = Pose {
                        x: tick as f32 * 0.01,
                        y: 1.5,
                        z: 0.0,
                        yaw: 0.25,
                    };
                    let _ = m.visible.push(SeenObject {
                        id: 3,
                        class: 1,
                        x: 2.0,
                        ..SeenObject::default()
                    });
                })
                .expect("send");
            motor
                .publish(|m, seq| {
                    m.header = Header::new(r as u32, seq, tick);
                    m.robot = r as u8;
                    m.mode = 1;
                    m.vx = 0.3;
                })
                .expect("send");
            report
                .publish(|m, seq| {
                    m.header = Header::new(r as u32, seq, tick);
                    m.robot = r as u8;
                    m.flags = shared_types::report_flags::STATUS;
                    m.status = 2;
                    m.held = [u16::MAX; 2];
                })
                .expect("send");
            action
                .publish(|m, seq| {
                    m.header = Header::new(u32::MAX, seq, tick);
                    m.robot = r as u8;
                    m.command_seq = tick as u32 + 1;
                })
                .expect("send");
            sent += 4;
        }
        status
            .publish(|m, seq| {
                m.header = Header::new(u32::MAX, seq, tick);
                m.total = 4;
                m.satisfied = (tick / 10).min(4) as u16;
                m.horizon = 1000;
                m.finished_tick = u32::MAX;
                m.robots = 2;
            })
            .expect("send");
        sent += 1;
        if let Some((every, pause)) = pause_every
            && tick % every == every - 1
        {
            std::thread::sleep(pause);
        } else {
            // lockstep pace: the tap reads frame services (4 deep) in time
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    sent
}

#[test]
fn every_channel_round_trips_and_fits_its_schema() {
    let run = RunId::fresh("recrt");
    let path = temp_file("roundtrip");
    let rec = Recording::start::<local::Service>(&run, &options(&path, None)).expect("start");
    let sent = publish_rounds(&run, 50, None);
    rec.exchanges()
        .send(r#"{"seq":0,"stage":"construct","outcome":"ok"}"#.to_string());
    std::thread::sleep(Duration::from_millis(50));
    let stats = rec.finish();
    assert_eq!(stats.error, None);
    assert_eq!(stats.dropped, 0, "{stats:?}");
    // the scene: house once, a transform per frame, each robot's pose and
    // entity every 5th frame, a log line for the operator stop
    let scene = 1 + 2 * 50 + 2 * 10 + 2 * 10 + 1;
    assert_eq!(stats.messages, sent + 1 + scene, "{stats:?}");

    let i = inspect(&path).expect("inspect");
    assert!(i.complete && i.cut.is_none(), "{:?}", i.cut);
    assert_eq!(i.invalid(), 0, "{}", i.render());
    assert_eq!(i.provenance["task"], "household-00");
    assert_eq!(i.provenance["run_id"], run.to_string());
    assert_eq!(i.recorder["dropped"], "0");
    let count = |t: &str| {
        i.channels
            .iter()
            .find(|c| c.topic == t)
            .map_or(0, |c| c.count)
    };
    for t in [
        "/elhplan/robot0/sensor",
        "/elhplan/robot1/action",
        "/elhplan/status",
    ] {
        assert_eq!(count(t), 50, "{t}");
    }
    assert_eq!(count("/elhplan/brief"), 1);
    assert_eq!(count("/elhplan/estop"), 1);
    assert_eq!(count(EXCHANGES_TOPIC), 1);
    assert_eq!(count("/scene/house"), 1);
    assert_eq!(count("/tf"), 100);
    assert_eq!(count("/elhplan/robot1/pose"), 10);
    assert_eq!(count("/scene/robots"), 20);
    assert_eq!(count("/log"), 1);
    assert_eq!(i.calls["construct"], 1);
    // every action followed its robot's report: one latency sample each
    assert_eq!(i.latency.len(), 2);
    assert!(i.latency.iter().all(|l| l.samples == 50));
    assert_eq!(i.progress.last(), Some(&(40, 4, 4)));
    assert!(i.render().contains("/elhplan/robot1/report"));
}

#[test]
fn a_file_cut_off_mid_write_reads_up_to_the_last_flush() {
    let run = RunId::fresh("reccut");
    let path = temp_file("cut");
    let rec = Recording::start::<local::Service>(&run, &options(&path, None)).expect("start");
    // two batches with a flush between them
    publish_rounds(&run, 20, Some((10, record::recorder::FLUSH_EVERY * 2)));
    let stats = rec.finish();
    let full = std::fs::read(&path).expect("read");
    let whole = inspect(&path).expect("whole");
    let total: u64 = whole.channels.iter().map(|c| c.count).sum();
    assert_eq!(total, stats.messages);
    // cut inside the first chunk (schemas and channels): nothing to read,
    // but it says so
    let early = path.with_file_name("cut-early.mcap");
    std::fs::write(&early, &full[..200]).expect("write");
    let i = inspect(&early).expect("an early cut is still ours");
    assert!(i.cut.is_some() && i.channels.is_empty());
    for keep in [full.len() - 9, full.len() * 2 / 3, full.len() / 3] {
        let cut = path.with_file_name(format!("cut-{keep}.mcap"));
        std::fs::write(&cut, &full[..keep]).expect("write");
        let i = inspect(&cut).unwrap_or_else(|e| panic!("cut at {keep}: {e}"));
        assert!(i.cut.is_some(), "cut at {keep} not noticed");
        let got: u64 = i.channels.iter().map(|c| c.count).sum();
        assert!(got <= total, "cut at {keep}: {got} > {total}");
        assert_eq!(i.invalid(), 0);
        // the channels are on disk before the first sample
        assert!(
            i.channels
                .iter()
                .any(|c| c.topic == "/elhplan/robot0/sensor")
        );
    }
    // cut after the first flush: the first batch is all there
    let mid =
        inspect(&path.with_file_name(format!("cut-{}.mcap", full.len() * 2 / 3))).expect("mid");
    let sensor = mid
        .channels
        .iter()
        .find(|c| c.topic == "/elhplan/robot0/sensor")
        .map_or(0, |c| c.count);
    assert!(sensor >= 10, "{sensor} frames before the cut");
}

#[test]
fn files_that_are_not_recordings_are_named_as_such() {
    let path = temp_file("foreign");
    std::fs::write(&path, b"definitely not a bag").expect("write");
    assert!(matches!(inspect(&path), Err(InspectError::NotMcap { .. })));
    let other = path.with_file_name("camera.mcap");
    {
        let f = std::fs::File::create(&other).expect("create");
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .profile("ros2")
            .create(std::io::BufWriter::new(f))
            .expect("writer");
        let ch = w
            .add_channel(0, "/camera/image", "cdr", &BTreeMap::new())
            .expect("channel");
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 1,
            log_time: 1,
            publish_time: 1,
        };
        w.write_to_known_channel(&h, &[1, 2, 3]).expect("write");
        w.finish().expect("finish");
    }
    match inspect(&other) {
        Err(InspectError::Foreign { profile, .. }) => assert_eq!(profile, "ros2"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        inspect(&path.with_file_name("absent.mcap")),
        Err(InspectError::Io { .. })
    ));
}

#[test]
fn a_stalled_writer_drops_and_counts_and_never_holds_up_a_publisher() {
    let run = RunId::fresh("recstall");
    let path = temp_file("stall");
    let paused = Arc::new(AtomicBool::new(true));
    let rec = Recording::start::<local::Service>(&run, &options(&path, Some(paused.clone())))
        .expect("start");
    // more samples than the queue holds, while the writer writes nothing
    let publisher = {
        let run = run.clone();
        std::thread::spawn(move || publish_rounds(&run, 2500, Some((500, Duration::ZERO))))
    };
    let start = std::time::Instant::now();
    while !publisher.is_finished() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "a publisher waited on the stalled recorder"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let sent = publisher.join().expect("publisher");
    paused.store(false, Ordering::Relaxed);
    let stats = rec.finish();
    assert!(stats.dropped > 0, "{stats:?}");
    let queue: u64 = stats.channels.values().map(|c| c.dropped_queue).sum();
    assert!(queue > 0, "{stats:?}");
    // what was not written was counted, in the file as in the stats
    let missed: u64 = stats.channels.values().map(|c| c.missed_on_bus).sum();
    // bus samples only (the scene is derived from those written)
    let written: u64 = record::channels::bus_topics(2)
        .iter()
        .map(|(t, _)| stats.channels[&record::channels::topic_of(*t)].written)
        .sum();
    assert_eq!(written + queue + missed, sent, "{stats:?}");
    let i = inspect(&path).expect("inspect");
    assert_eq!(i.recorder["dropped"], stats.dropped.to_string());
}
