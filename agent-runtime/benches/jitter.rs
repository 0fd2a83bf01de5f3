//! Jitter bench of the realtime loop: `AgentRuntime` at 100 Hz over
//! `local::Service` against a fake sim thread (10 Hz frames, kinematic base,
//! a coordinator that keeps the robot busy), once idle and once while a busy
//! child process loads the other core. Reports p50/p99/max period error and
//! overruns. Duration: first numeric argument or `JITTER_SECS` (default 30).

use agent_runtime::testkit::{FakeHal, two_room_brief};
use agent_runtime::{AgentRuntime, ClockMode, RuntimeConfig, Summary};
use iceoryx2::prelude::local;
use shared_types::bus::{Bus, RunId, Topic};
use shared_types::catalog::RoomKind;
use shared_types::physical::FRAME_DT_S;
use shared_types::{
    Action, ActionCommand, ActionStatus, AgentReport, Header, MotorCommand, RobotId, RoomId,
    SensorFrame, TaskBrief,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn fake_sim(run: RunId, ready: Arc<AtomicBool>, stop: Arc<AtomicBool>) {
    let bus = Bus::<local::Service>::join(&run, "fakesim").expect("bus");
    let r = RobotId(0);
    let brief = two_room_brief();
    let mut brief_tx = bus.publisher::<TaskBrief>(Topic::Brief).expect("brief");
    let mut sensor = bus
        .publisher::<SensorFrame>(Topic::Sensor(r))
        .expect("sensor");
    let motor = bus
        .subscriber::<MotorCommand>(Topic::Motor(r))
        .expect("motor");
    let reports = bus
        .subscriber::<AgentReport>(Topic::Report(r))
        .expect("reports");
    let mut actions = bus
        .publisher::<ActionCommand>(Topic::Action(r))
        .expect("actions");
    let _wake_sim = bus.wait_point(Topic::WakeSim).expect("wake sim");
    let _wake_coord = bus.wait_point(Topic::WakeCoordinator).expect("wake coord");
    while !ready.load(Ordering::Relaxed) && !stop.load(Ordering::Relaxed) {
        let _ = brief_tx.send(&brief);
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut hal = FakeHal::new(&brief, 0, 1.0, 1.0);
    let mut seq = 0u32;
    let mut tick = 0u64;
    let period = Duration::from_secs_f32(FRAME_DT_S);
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        tick += 1;
        let mut last = None;
        let _ = motor.drain(|m| last = Some(*m));
        if let Some(m) = last {
            hal.apply(&m);
        }
        let _ = sensor.send(&hal.frame(tick));
        let mut idle = false;
        let _ = reports.drain(|rep| idle = rep.status().is_ok_and(|s| s != ActionStatus::Running));
        if idle {
            seq += 1;
            // Alternate between the rooms so the robot keeps navigating.
            let room = (seq % 2) as u8;
            let kind = if room == 0 {
                RoomKind::Kitchen
            } else {
                RoomKind::Livingroom
            };
            let action = Action::Explore {
                room: RoomId(room),
                kind,
            };
            let _ = actions.send(&ActionCommand::new(
                Header::new(u32::MAX, 0, tick),
                0,
                seq,
                1,
                &action,
            ));
        }
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
}

fn run_once(secs: f64) -> (Summary, u32, u64) {
    let run = RunId::fresh("jitter");
    let ready = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    let sim = {
        let (run, ready, stop) = (run.clone(), ready.clone(), stop.clone());
        std::thread::spawn(move || fake_sim(run, ready, stop))
    };
    let bus = Bus::<local::Service>::join(&run, "agent0").expect("bus");
    let config = RuntimeConfig {
        clock: ClockMode::Realtime,
        rate_hz: 100.0,
        realtime_priority: rt_priority(),
        ..RuntimeConfig::default()
    };
    let mut rt =
        AgentRuntime::with_shutdown(bus, RobotId(0), config, Arc::new(AtomicBool::new(false)))
            .expect("runtime");
    ready.store(true, Ordering::Relaxed);
    // One second of warm-up (first A* plans, caches), then measure.
    let warm = Instant::now() + Duration::from_secs(1);
    rt.run_realtime_until(|| Instant::now() >= warm);
    rt.reset_stats();
    let end = Instant::now() + Duration::from_secs_f64(secs);
    rt.run_realtime_until(|| Instant::now() >= end);
    stop.store(true, Ordering::Relaxed);
    let _ = sim.join();
    let accepted = rt.agent().counters().commands_accepted as u32;
    (rt.period_stats(), accepted, rt.counters().motor_sent)
}

/// `SCHED_FIFO` priority for the loop: `ELHPLAN_RT_PRIORITY` (0 = off), default 50.
fn rt_priority() -> Option<i32> {
    let p = std::env::var("ELHPLAN_RT_PRIORITY")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50);
    (p > 0).then_some(p)
}

fn main() {
    let secs = std::env::args()
        .skip(1)
        .find_map(|a| a.parse::<f64>().ok())
        .or_else(|| {
            std::env::var("JITTER_SECS")
                .ok()
                .and_then(|s| s.parse().ok())
        })
        .unwrap_or(30.0);
    println!("jitter bench: AgentRuntime realtime loop at 100 Hz, {secs} s per run (+1 s warm-up)");
    let (idle, cmds, sent) = run_once(secs);
    println!("idle:   {idle}  (commands {cmds}, motor commands {sent})");
    let child = std::process::Command::new("sh")
        .args(["-c", "while :; do :; done"])
        .spawn();
    let (loaded, cmds, sent) = run_once(secs);
    match child {
        Ok(mut c) => {
            let _ = c.kill();
            let _ = c.wait();
        }
        Err(e) => println!("(could not start the load child: {e})"),
    }
    println!("loaded: {loaded}  (commands {cmds}, motor commands {sent})");
    let ok = |s: &Summary| s.p99_us <= 200.0 && s.overruns == 0;
    println!(
        "goal p99 <= 200 us, no overrun: idle {}, loaded {}",
        if ok(&idle) { "met" } else { "MISSED" },
        if ok(&loaded) { "met" } else { "MISSED" }
    );
}
