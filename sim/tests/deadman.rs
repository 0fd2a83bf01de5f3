//! The deadman over iceoryx2's `local` service: a realtime sim and a fake
//! agent thread that sends one cruise-speed command and goes silent. The
//! robot must ramp down within the deceleration limit and rest within
//! `DEADMAN_STOP_BOUND_M` of where its agent fell silent, and its frames must
//! say so.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use iceoryx2::prelude::local;
use shared_types::bus::{Bus, RunId, Topic};
use shared_types::physical::{
    DEADMAN_DECEL_MPS2, DEADMAN_STOP_BOUND_M, FRAME_DT_S, ROBOT_SPEED_MPS,
};
use shared_types::task::Suite;
use shared_types::{
    Header, MotionMode, MotorCommand, RobotId, SensorFrame, TaskBrief, safety_flags,
};
use sim::server::{ClockMode, ServerConfig, SimServer};
use sim::{World, WorldConfig, house, suite_tasks};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn wait_frame(rx: &shared_types::bus::Rx<local::Service, SensorFrame>) -> SensorFrame {
    let start = Instant::now();
    loop {
        if let Some(f) = rx.latest().unwrap() {
            return f;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "no frame");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn a_robot_whose_agent_falls_silent_ramps_down_and_stops_within_the_bound() {
    let mut spec = suite_tasks(Suite::Household).remove(0);
    spec.robots = 1;
    spec.horizon = 100_000;
    let run = RunId::fresh("deadman");
    let shutdown = Arc::new(AtomicBool::new(false));
    let server = {
        let (run, shutdown) = (run.clone(), Arc::clone(&shutdown));
        std::thread::spawn(move || {
            let world = World::new(house::build(&spec).unwrap(), WorldConfig::default());
            let cfg = ServerConfig {
                clock: ClockMode::Realtime,
                speedup: 5.0,
                grace: Duration::ZERO,
                ..ServerConfig::default()
            };
            let mut server = SimServer::<local::Service>::new(&run, world, cfg).unwrap();
            server.run(&shutdown).unwrap()
        })
    };
    // The fake agent.
    let bus = Bus::<local::Service>::join(&run, "fake-agent").unwrap();
    let brief_rx = bus.subscriber::<TaskBrief>(Topic::Brief).unwrap();
    let sensor = bus
        .subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))
        .unwrap();
    let mut motor = bus
        .publisher::<MotorCommand>(Topic::Motor(RobotId(0)))
        .unwrap();
    let first = wait_frame(&sensor);
    let brief = loop {
        if let Some(b) = brief_rx.latest().unwrap() {
            break b;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    // Drive where the floor is free for 0.6 m: clear of furniture and walls.
    let room = brief
        .rooms
        .iter()
        .find(|r| r.id == first.room)
        .copied()
        .unwrap_or(brief.rooms[0]);
    let clear = |x: f32, y: f32| {
        let m = 0.27;
        let in_room =
            x > room.min_x + m && x < room.max_x - m && y > room.min_y + m && y < room.max_y - m;
        in_room
            && brief.furniture.iter().all(|f| {
                let dx = (f.min_x - x).max(x - f.max_x).max(0.0);
                let dy = (f.min_y - y).max(y - f.max_y).max(0.0);
                dx.hypot(dy) > m
            })
    };
    let (dx, dy) = (0..16)
        .map(|i| (i as f32 * std::f32::consts::TAU / 16.0).sin_cos())
        .find(|(s, c)| {
            (1..=6).all(|k| {
                let d = k as f32 * 0.1;
                clear(first.pose.x + c * d, first.pose.y + s * d)
            })
        })
        .map(|(s, c)| (c, s))
        .expect("no free direction around the robot");
    let (vx, vy) = (dx * ROBOT_SPEED_MPS, dy * ROBOT_SPEED_MPS);
    motor
        .publish(|c, seq| {
            *c = MotorCommand {
                header: Header::new(0, seq, first.header.tick),
                robot: 0,
                mode: MotionMode::Velocity.tag(),
                vx,
                vy,
                ..MotorCommand::default()
            };
        })
        .unwrap();
    let silent_at = wait_frame(&sensor).pose;
    // Silent from here on: watch the frames for 1.5 s (75 frames at 5x).
    let mut track: Vec<SensorFrame> = Vec::new();
    let end = Instant::now() + Duration::from_millis(1500);
    while Instant::now() < end {
        sensor
            .drain(|f| {
                if track.last().is_none_or(|l| f.header.tick > l.header.tick) {
                    track.push(f.clone());
                }
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    shutdown.store(true, Ordering::Relaxed);
    let metrics = server.join().unwrap();

    let travel = track
        .iter()
        .map(|f| f.pose.dist_xy(silent_at.x, silent_at.y))
        .fold(0.0f32, f32::max);
    let speeds: Vec<f32> = track
        .windows(2)
        .map(|w| {
            w[1].pose.dist_xy(w[0].pose.x, w[0].pose.y)
                / ((w[1].header.tick - w[0].header.tick) as f32 * FRAME_DT_S)
        })
        .collect();
    let peak = speeds
        .iter()
        .position(|v| *v > ROBOT_SPEED_MPS * 0.9)
        .unwrap_or_else(|| panic!("the robot never drove: {speeds:?}"));
    let last = track.last().unwrap();
    eprintln!("deadman: travel after silence {travel:.3} m, speeds {speeds:.2?}");
    assert!(travel > 0.05, "the robot never moved: {travel}");
    assert!(travel < DEADMAN_STOP_BOUND_M, "travelled {travel} m");
    for w in speeds[peak..].windows(2) {
        assert!(
            w[0] - w[1] <= DEADMAN_DECEL_MPS2 * FRAME_DT_S + 0.02,
            "faster than the decel limit: {speeds:?}"
        );
    }
    assert!(*speeds.last().unwrap() < 1e-4, "still moving: {speeds:?}");
    assert_eq!(last.deadman_stops, 1);
    assert_ne!(last.safety & safety_flags::DEADMAN, 0);
    assert_eq!(metrics.deadman_stops, 1);
}
