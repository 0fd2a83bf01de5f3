//! The lockstep runtime over `local::Service` with a fake sim + coordinator
//! thread: frames out, reports back every tick, idle waits for a command,
//! the motor command of each tick comes back for that tick.
#![allow(clippy::unwrap_used)] // test helpers: a panic is the failure report

use agent_runtime::testkit::{FakeHal, two_room_brief};
use agent_runtime::{AgentRuntime, ClockMode, RuntimeConfig, StepOutcome};
use iceoryx2::prelude::local;
use shared_types::bus::{Bus, RunId, Topic};
use shared_types::catalog::RoomKind;
use shared_types::{
    Action, ActionCommand, ActionStatus, AgentReport, Header, MotorCommand, RobotId, RoomId,
    SensorFrame, TaskBrief, motor_flags,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Fake sim and coordinator in one thread; returns (ticks run, reports seen, final status).
fn fake_sim(
    run: RunId,
    ready: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    ticks: u64,
) -> (u64, Vec<AgentReport>) {
    let bus = Bus::<local::Service>::join(&run, "fakesim").unwrap();
    let r = RobotId(0);
    let brief = two_room_brief();
    let mut brief_tx = bus.publisher::<TaskBrief>(Topic::Brief).unwrap();
    let mut sensor = bus.publisher::<SensorFrame>(Topic::Sensor(r)).unwrap();
    let motor = bus.subscriber::<MotorCommand>(Topic::Motor(r)).unwrap();
    let reports = bus.subscriber::<AgentReport>(Topic::Report(r)).unwrap();
    let mut actions = bus.publisher::<ActionCommand>(Topic::Action(r)).unwrap();
    let wake_robot = bus.waker(Topic::WakeRobot(r)).unwrap();
    let wake_sim = bus.wait_point(Topic::WakeSim).unwrap();
    let _wake_coord = bus.wait_point(Topic::WakeCoordinator).unwrap();
    while !ready.load(Ordering::Relaxed) {
        brief_tx.send(&brief).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut hal = FakeHal::new(&brief, 0, 1.0, 1.0);
    let plan = [
        Action::Wait,
        Action::Explore {
            room: RoomId(1),
            kind: RoomKind::Livingroom,
        },
    ];
    let mut next_cmd = 0usize;
    let mut seen = Vec::new();
    let mut done = 0;
    for tick in 1..=ticks {
        let f = hal.frame(tick);
        sensor.send(&f).unwrap();
        wake_robot.wake().unwrap();
        let t0 = Instant::now();
        let mut got = None;
        while got.is_none() && t0.elapsed() < Duration::from_secs(5) {
            reports
                .drain(|rep| {
                    if rep.header.tick == tick
                        && rep.status().unwrap() != ActionStatus::Running
                        && next_cmd < plan.len()
                        && rep.command_seq as usize == next_cmd
                    {
                        let c = ActionCommand::new(
                            Header::new(u32::MAX, 0, tick),
                            0,
                            next_cmd as u32 + 1,
                            1,
                            &plan[next_cmd],
                        );
                        actions.send(&c).unwrap();
                        wake_robot.wake().unwrap();
                        next_cmd += 1;
                    }
                    seen.push(rep.clone());
                })
                .unwrap();
            if seen.last().is_some_and(|r: &AgentReport| {
                r.command_seq == 2 && r.status().unwrap() != ActionStatus::Running
            }) {
                // The last action ended: the agent now waits for a command that never comes.
                stop.store(true, Ordering::Relaxed);
                wake_robot.wake().unwrap();
                return (tick, seen);
            }
            motor
                .drain(|m| {
                    // A hold-still sent before the robot waits for a command
                    // is flagged KEEPALIVE and is never the tick's command
                    // (the real sim ignores it too): taking it would end the
                    // tick before the idle report was answered.
                    if m.header.tick == tick && m.flags & motor_flags::KEEPALIVE == 0 {
                        got = Some(*m)
                    }
                })
                .unwrap();
            if got.is_none() {
                let _ = wake_sim.wait(Duration::from_millis(2));
            }
        }
        let Some(m) = got else {
            stop.store(true, Ordering::Relaxed);
            let last = seen
                .last()
                .map(|r| (r.header.tick, r.command_seq, r.status, r.reason));
            panic!(
                "no motor command for tick {tick}; last report {last:?}, commands sent {next_cmd}"
            );
        };
        hal.apply(&m);
        done = tick;
        if seen
            .last()
            .is_some_and(|r| r.command_seq == 2 && r.status().unwrap() == ActionStatus::Succeeded)
        {
            break;
        }
    }
    stop.store(true, Ordering::Relaxed);
    wake_robot.wake().unwrap();
    (done, seen)
}

#[test]
fn lockstep_over_local_service() {
    let run = RunId::fresh("arlock");
    let ready = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    let sim = {
        let (run, ready, stop) = (run.clone(), ready.clone(), stop.clone());
        std::thread::spawn(move || fake_sim(run, ready, stop, 800))
    };
    let bus = Bus::<local::Service>::join(&run, "agent0").unwrap();
    let config = RuntimeConfig {
        clock: ClockMode::Lockstep,
        brief_timeout: Duration::from_secs(5),
        command_wait_timeout: Duration::from_secs(5),
        ..RuntimeConfig::default()
    };
    let mut rt = AgentRuntime::with_shutdown(bus, RobotId(0), config, stop.clone()).unwrap();
    ready.store(true, Ordering::Relaxed);
    let mut stepped = 0;
    loop {
        match rt.step_lockstep().unwrap() {
            StepOutcome::Stepped { .. } => stepped += 1,
            StepOutcome::Shutdown | StepOutcome::EpisodeOver => break,
            StepOutcome::NoFrame | StepOutcome::Dropped { .. } => {}
        }
    }
    let (ticks, reports) = sim.join().unwrap();
    assert!(ticks > 20 && ticks < 800, "episode took {ticks} ticks");
    assert!(
        stepped as u64 + 1 >= ticks,
        "{stepped} steps for {ticks} ticks"
    );
    // Exactly one report per tick, in order.
    let mut t: Vec<u64> = reports.iter().map(|r| r.header.tick).collect();
    t.dedup();
    assert_eq!(t.len(), reports.len(), "one report per tick");
    let last = reports.last().unwrap();
    assert_eq!(
        (last.command_seq, last.status().unwrap(), last.explored_room),
        (2, ActionStatus::Succeeded, 1)
    );
    assert_eq!(rt.agent().counters().frames_invalid, 0);
}
