//! The lockstep protocol over iceoryx2's `local` service, in one thread.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use iceoryx2::prelude::local;
use shared_types::bus::{Bus, RunId, Topic};
use shared_types::task::Suite;
use shared_types::{EpisodeStatus, Header, MotorCommand, RobotId, SensorFrame, TaskBrief};
use sim::server::{ServerConfig, SimServer, TickOutcome};
use sim::{World, WorldConfig, house, suite_tasks};
use std::time::Duration;

#[test]
fn lockstep_ticks_drop_stale_commands_and_survive_stalls() {
    let mut spec = suite_tasks(Suite::Household).remove(0);
    spec.horizon = 6;
    let world = World::new(house::build(&spec).unwrap(), WorldConfig::default());
    let run = RunId::fresh("simtest");
    let cfg = ServerConfig {
        stall_timeout: Duration::from_millis(150),
        grace: Duration::ZERO,
        ..Default::default()
    };
    let mut server = SimServer::<local::Service>::new(&run, world, cfg).unwrap();
    let bus = Bus::<local::Service>::join(&run, "robots").unwrap();
    let brief = bus.subscriber::<TaskBrief>(Topic::Brief).unwrap();
    let status = bus.subscriber::<EpisodeStatus>(Topic::Status).unwrap();
    let sensors: Vec<_> = (0..2)
        .map(|r| {
            bus.subscriber::<SensorFrame>(Topic::Sensor(RobotId(r)))
                .unwrap()
        })
        .collect();
    let mut motors: Vec<_> = (0..2)
        .map(|r| {
            bus.publisher::<MotorCommand>(Topic::Motor(RobotId(r)))
                .unwrap()
        })
        .collect();
    let wake_sim = bus.waker(Topic::WakeSim).unwrap();
    let robot_wake = bus.wait_point(Topic::WakeRobot(RobotId(0))).unwrap();

    // a late subscriber gets the brief once the server sends again (tick 0)
    server.begin_tick();
    let b = brief.latest().unwrap().expect("the brief is latched");
    assert_eq!(b.robots, 2);
    assert_eq!(b.furniture.len(), server.world().house().statics());

    let send = |motors: &mut Vec<shared_types::bus::Tx<local::Service, MotorCommand>>,
                r: usize,
                t: u64| {
        motors[r]
            .publish(|c, seq| {
                *c = MotorCommand {
                    header: Header::new(r as u32, seq, t),
                    robot: r as u8,
                    ..Default::default()
                };
            })
            .unwrap();
    };
    for t in 0..3u64 {
        server.begin_tick();
        assert!(robot_wake.wait(Duration::from_millis(100)).unwrap());
        for (r, rx) in sensors.iter().enumerate() {
            let f = rx.latest().unwrap().expect("a frame per tick");
            assert_eq!(f.header.tick, t);
            assert_eq!(f.robot as usize, r);
        }
        if t > 0 {
            send(&mut motors, 0, t - 1); // stale: dropped
        }
        assert_eq!(server.try_finish_tick(), TickOutcome::Waiting);
        send(&mut motors, 0, t);
        send(&mut motors, 1, t);
        wake_sim.wake().unwrap();
        assert_eq!(
            server.try_finish_tick(),
            TickOutcome::Stepped { done: false }
        );
        let st = status.latest().unwrap().expect("a status per tick");
        assert_eq!(st.header.tick, t);
    }
    assert_eq!(server.stats().stale_commands, 2);
    // robot 1 goes silent: the tick completes after the stall timeout
    server.begin_tick();
    send(&mut motors, 0, 3);
    assert_eq!(server.try_finish_tick(), TickOutcome::Waiting);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(
        server.try_finish_tick(),
        TickOutcome::Stepped { done: false }
    );
    assert_eq!(server.stats().stalls, 1);
    // while absent it is not waited for; the episode runs to its horizon
    let flag = std::sync::atomic::AtomicBool::new(false);
    for t in 4..6u64 {
        server.begin_tick();
        send(&mut motors, 0, t);
        let done = server.tick_once(&flag).unwrap();
        assert_eq!(done, Some(t == 5));
    }
    let st = status.latest().unwrap().unwrap();
    assert_eq!((st.header.tick, st.done), (5, 1));
    let m = server.metrics();
    assert_eq!(m.frames, 6);
    assert_eq!(m.stalls, 1);
}
