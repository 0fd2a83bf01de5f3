//! The deadman end to end: a realtime sim and one agent process; the agent
//! is frozen with SIGSTOP while its robot drives, and the robot's travel
//! after the freeze, read from its sensor frames as an observer, must stay
//! under `DEADMAN_STOP_BOUND_M`. SIGCONT lets the agent take over again.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use elhplan_tests::{Proc, TestRun, bin_path, read_new, speed};
use iceoryx2::prelude::ipc;
use shared_types::bus::{Bus, Topic};
use shared_types::catalog::RoomKind;
use shared_types::physical::{DEADMAN_DECEL_MPS2, DEADMAN_STOP_BOUND_M, FRAME_DT_S};
use shared_types::{
    Action, ActionCommand, Header, Pose, RobotId, RoomId, SensorFrame, TaskBrief, safety_flags,
};
use std::process::Command;
use std::time::{Duration, Instant};

const SPEEDUP: f32 = 2.0;

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} {pid}");
}

#[test]
fn a_frozen_agents_robot_stops_within_the_deadman_bound() {
    let run = TestRun::new("deadman");
    let mut sim = Command::new(bin_path("elhplan-sim"));
    sim.args(["--run-id", run.id.as_str(), "--suite", "household"]);
    sim.args(["--index", "0", "--robots", "1", "--clock", "realtime"]);
    sim.args(["--speedup", &SPEEDUP.to_string(), "--horizon", "100000"]);
    let _sim = Proc::spawn("sim", sim).unwrap();
    let mut agent = Command::new(bin_path("elhplan-agent"));
    agent.args(["--run-id", run.id.as_str(), "--robot", "0"]);
    agent.args(["--clock", "realtime", "--rt-priority", "0"]);
    let agent = Proc::spawn("agent", agent).unwrap();
    let pid = agent.child.id();

    let bus = Bus::<ipc::Service>::join(&run.id, "test-observer").unwrap();
    let brief_rx = bus.subscriber::<TaskBrief>(Topic::Brief).unwrap();
    let sensor = bus
        .subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))
        .unwrap();
    let mut actions = bus
        .publisher::<ActionCommand>(Topic::Action(RobotId(0)))
        .unwrap();
    let wake = bus.waker(Topic::WakeRobot(RobotId(0))).unwrap();
    let start = Instant::now();
    let brief = loop {
        if let Some(b) = brief_rx.latest().unwrap() {
            break b;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no brief");
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut track = Vec::new();
    while track.is_empty() {
        read_new(&sensor, &mut track).unwrap();
        assert!(start.elapsed() < Duration::from_secs(30), "no frame");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Send the robot to the farthest room: a long drive at cruise speed.
    let here = track[0].1.pose;
    let far = brief
        .rooms
        .iter()
        .max_by(|a, b| {
            let d = |r: &shared_types::RoomInfo| {
                here.dist_xy((r.min_x + r.max_x) / 2.0, (r.min_y + r.max_y) / 2.0)
            };
            d(a).total_cmp(&d(b))
        })
        .copied()
        .unwrap();
    let explore = Action::Explore {
        room: RoomId(far.id),
        kind: RoomKind::from_tag(far.kind).unwrap(),
    };
    // The agent may join after this: repeat until it drives.
    let mut sent_at = Instant::now() - Duration::from_secs(1);
    let freeze = loop {
        if sent_at.elapsed() > Duration::from_millis(500) {
            let cmd = ActionCommand::new(Header::new(u32::MAX, 0, 0), 0, 1, 1, &explore);
            actions.send(&cmd).unwrap();
            wake.wake().unwrap();
            sent_at = Instant::now();
        }
        read_new(&sensor, &mut track).unwrap();
        let n = track.len();
        // Three frames in a row at cruise speed: freeze it now.
        if n >= 4 && (n - 3..n).all(|i| speed(&track[i - 1].1, &track[i].1) > 0.45) {
            break track[n - 1].1.pose;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the robot never drove"
        );
        std::thread::sleep(Duration::from_millis(1));
    };
    signal(pid, "-STOP");
    let frozen_at = Instant::now();
    let from = track.len() - 1;
    while frozen_at.elapsed() < Duration::from_millis(2000) {
        read_new(&sensor, &mut track).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    signal(pid, "-CONT");
    let after: Vec<&(Instant, SensorFrame)> = track[from..].iter().collect();
    let dist = |p: &Pose| p.dist_xy(freeze.x, freeze.y);
    let travel = after
        .iter()
        .map(|(_, f)| dist(&f.pose))
        .fold(0.0f32, f32::max);
    let speeds: Vec<f32> = after.windows(2).map(|w| speed(&w[0].1, &w[1].1)).collect();
    let rest = speeds
        .iter()
        .position(|v| *v < 1e-4)
        .expect("the robot never stopped");
    let stop_s = after[rest].0.duration_since(frozen_at).as_secs_f64();
    let last = &after.last().unwrap().1;
    eprintln!(
        "deadman e2e: travel after the freeze {travel:.3} m, at rest {stop_s:.3} s wall \
         ({:.3} s sim) after SIGSTOP, speeds {speeds:.2?}",
        stop_s * SPEEDUP as f64
    );
    assert!(
        travel < DEADMAN_STOP_BOUND_M,
        "travelled {travel} m after the freeze"
    );
    for w in speeds[..rest].windows(2) {
        assert!(
            w[0] - w[1] <= DEADMAN_DECEL_MPS2 * FRAME_DT_S + 0.05,
            "stopped harder than the decel limit: {speeds:?}"
        );
    }
    assert!(
        speeds[rest..].iter().all(|v| *v < 1e-4),
        "moved again while frozen"
    );
    assert!(last.deadman_stops >= 1, "no deadman stop counted");
    assert_ne!(last.safety & safety_flags::DEADMAN, 0);

    // Thawed, the agent commands again and the deadman lets go.
    let thawed = Instant::now();
    loop {
        read_new(&sensor, &mut track).unwrap();
        if track.last().unwrap().1.safety & safety_flags::DEADMAN == 0 {
            break;
        }
        assert!(
            thawed.elapsed() < Duration::from_secs(5),
            "the deadman never released"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}
