//! The operator stop end to end: a realtime episode (sim, coordinator, two
//! agents as processes); `elhplan estop` mid-episode brings every robot to
//! rest within the deceleration limit and the coordinator publishes no
//! command while it holds; `elhplan estop --resume` lets the episode go on
//! to completion.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use elhplan_tests::{Proc, TestRun, Track, bin_path, elhplan_command, read_new, speed};
use iceoryx2::prelude::ipc;
use shared_types::bus::{Bus, Topic};
use shared_types::physical::{DEADMAN_DECEL_MPS2, FRAME_DT_S};
use shared_types::{ActionCommand, RobotId, SensorFrame, safety_flags};
use std::process::Command;
use std::time::{Duration, Instant};

const ROBOTS: u8 = 2;
const SPEEDUP: f32 = 5.0;

fn estop(run: &str, args: &[&str]) {
    let mut cmd = elhplan_command();
    cmd.args(["estop", "--run-id", run, "--hold-s", "0.5"])
        .args(args);
    let ok = cmd.status().unwrap().success();
    assert!(ok, "elhplan estop {args:?} failed");
}

#[test]
fn an_operator_stop_halts_every_robot_and_the_planner_until_resumed() {
    let run = TestRun::new("estop");
    let id = run.id.as_str().to_string();
    let mut sim = Command::new(bin_path("elhplan-sim"));
    sim.args(["--run-id", &id, "--suite", "household", "--index", "0"]);
    sim.args(["--robots", &ROBOTS.to_string(), "--clock", "realtime"]);
    sim.args(["--speedup", &SPEEDUP.to_string(), "--grace-ms", "200"]);
    let _sim = Proc::spawn("sim", sim).unwrap();
    let mut coord = elhplan_command();
    coord.args(["coordinate", "--run-id", &id, "--clock", "realtime"]);
    let mut coord = Proc::spawn("coordinator", coord).unwrap();
    // The coordinator listens on the report services before agents start.
    std::thread::sleep(Duration::from_millis(1500));
    let _agents: Vec<Proc> = (0..ROBOTS)
        .map(|r| {
            let mut a = Command::new(bin_path("elhplan-agent"));
            a.args(["--run-id", &id, "--robot", &r.to_string()]);
            a.args(["--clock", "realtime", "--rt-priority", "0"]);
            Proc::spawn(&format!("agent{r}"), a).unwrap()
        })
        .collect();

    let bus = Bus::<ipc::Service>::join(&run.id, "test-observer").unwrap();
    let sensors: Vec<_> = (0..ROBOTS)
        .map(|r| {
            bus.subscriber::<SensorFrame>(Topic::Sensor(RobotId(r)))
                .unwrap()
        })
        .collect();
    let actions: Vec<_> = (0..ROBOTS)
        .map(|r| {
            bus.subscriber::<ActionCommand>(Topic::Action(RobotId(r)))
                .unwrap()
        })
        .collect();
    let mut tracks: Vec<Track> = vec![Vec::new(); ROBOTS as usize];
    let read_all = |tracks: &mut Vec<Track>| {
        for (rx, t) in sensors.iter().zip(tracks.iter_mut()) {
            read_new(rx, t).unwrap();
        }
    };
    let count_actions = || {
        let mut n = 0;
        for rx in &actions {
            // Heartbeats say the coordinator is alive; they carry no action.
            rx.drain(|c: &ActionCommand| n += usize::from(!c.is_heartbeat()))
                .unwrap();
        }
        n
    };
    // Wait until some robot drives.
    let start = Instant::now();
    loop {
        read_all(&mut tracks);
        let moving = tracks
            .iter()
            .any(|t| t.len() >= 2 && speed(&t[t.len() - 2].1, &t[t.len() - 1].1) > 0.3);
        // Observers of a lossless service must keep reading, or the
        // coordinator's publisher waits for them.
        let _ = count_actions();
        if moving {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no robot ever drove"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let from: Vec<usize> = tracks.iter().map(|t| t.len().saturating_sub(1)).collect();
    let engaged_at = Instant::now();
    estop(&id, &["--reason", "test"]);
    // Hold the stop for 3 s; watch frames and commands.
    let _ = count_actions();
    let mut engaged_seen: Option<Instant> = None;
    let mut commands_while_engaged = 0;
    while engaged_at.elapsed() < Duration::from_secs(3) {
        read_all(&mut tracks);
        let all_flagged = tracks.iter().all(|t| {
            t.last()
                .is_some_and(|(_, f)| f.safety & safety_flags::ESTOP != 0)
        });
        if all_flagged && engaged_seen.is_none() {
            engaged_seen = Some(Instant::now());
            let _ = count_actions(); // what was in flight before the HAL saw it
        }
        if let Some(t) = engaged_seen
            && t.elapsed() > Duration::from_millis(200)
        {
            commands_while_engaged += count_actions();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let latency = engaged_seen.expect("no frame ever showed the stop") - engaged_at;
    let mut stop_s: f64 = 0.0;
    for (r, t) in tracks.iter().enumerate() {
        // From the frame before the first that shows the stop: the ramp.
        let e = t[from[r]..]
            .iter()
            .position(|(_, f)| f.safety & safety_flags::ESTOP != 0)
            .expect("the stop shows in every robot's frames");
        let after = &t[from[r] + e.saturating_sub(2)..];
        let speeds: Vec<f32> = after.windows(2).map(|w| speed(&w[0].1, &w[1].1)).collect();
        let rest = speeds.iter().rposition(|v| *v >= 1e-4).map_or(0, |i| i + 1);
        assert!(rest < speeds.len(), "robot {r} still moving: {speeds:?}");
        stop_s = stop_s.max(after[rest].0.duration_since(engaged_at).as_secs_f64());
        for w in speeds.windows(2) {
            assert!(
                w[0] - w[1] <= DEADMAN_DECEL_MPS2 * FRAME_DT_S + 0.05,
                "robot {r} stopped harder than the decel limit: {speeds:?}"
            );
        }
    }
    eprintln!(
        "estop e2e: stop seen in every frame {:.3} s after `elhplan estop` started, \
         every robot at rest after {stop_s:.3} s wall ({:.3} s sim), {commands_while_engaged} \
         commands while engaged",
        latency.as_secs_f64(),
        stop_s * SPEEDUP as f64
    );
    assert_eq!(
        commands_while_engaged, 0,
        "the coordinator dispatched while stopped"
    );

    // Another operator's resume releases only its own (it holds none): the
    // stop engaged above still holds.
    estop(&id, &["--resume", "--operator", "someone-else"]);
    let other_resumed = Instant::now();
    while other_resumed.elapsed() < Duration::from_millis(600) {
        read_all(&mut tracks);
        let _ = count_actions();
        std::thread::sleep(Duration::from_millis(5));
    }
    for (r, t) in tracks.iter().enumerate() {
        let (_, f) = t.last().expect("frames");
        assert!(
            f.safety & safety_flags::ESTOP != 0,
            "robot {r}: another operator's resume lifted the stop"
        );
    }
    estop(&id, &["--resume"]);
    let resumed = Instant::now();
    let status = loop {
        let _ = count_actions();
        if let Some(s) = coord.child.try_wait().unwrap() {
            break s;
        }
        assert!(
            resumed.elapsed() < Duration::from_secs(180),
            "the episode did not complete after the resume"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(status.success(), "coordinator: {status}");
}
