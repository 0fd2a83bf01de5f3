//! One writer per service, over real processes: a stray process gets no
//! writer slot on a live run (no relay slots are declared), an owner that
//! finds its service's slot held refuses with a message naming the service
//! (and a restarted owner takes its slot back once the dead node is cleaned),
//! an agent started by hand (no launcher) stops its robot and exits when
//! its sim is gone, and a stranger that takes a dead agent's slot ends the
//! episode with every robot stopped and its pid named.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::PlannerMode;
use elhplan_tests::{Proc, TestRun, bin_path, binaries, scratch, spec};
use harness::episode::{EpisodeResult, run_episode, run_episode_as};
use iceoryx2::prelude::ipc;
use shared_types::bus::{Bus, BusError, RunId, Topic};
use shared_types::catalog::RoomKind;
use shared_types::task::Suite;
use shared_types::{
    Action, ActionCommand, AgentReport, EpisodeStatus, Header, MotionMode, MotorCommand, RobotId,
    RoomId, SensorFrame, TaskBrief,
};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The run id of the episode this process started for `tag` (run ids carry
/// the tag; the children are this process's), from `/proc/*/cmdline`.
fn find_run(tag: &str, stop: &AtomicBool) -> Option<RunId> {
    let needle = format!("{tag}-");
    let me = std::process::id();
    while !stop.load(Ordering::Relaxed) {
        for (pid, args) in elhplan_tests::process_cmdlines() {
            if let Some(i) = args.iter().position(|a| a == "--run-id")
                && let Some(id) = args.get(i + 1)
                && id.starts_with(&needle)
                && elhplan_tests::parent_pid(pid) == Some(me)
            {
                return RunId::new(id).ok();
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

async fn episode(tag: &str) -> EpisodeResult {
    let out = scratch(tag);
    run_episode(
        &spec(Suite::Transport, 1, 2, PlannerMode::Elhplan, &out),
        &binaries(),
        Arc::new(HeuristicReasoner::new()),
        None,
    )
    .await
}

/// What a stray process got when it asked for a publisher: `Ok(())` if it
/// was refused as a squatter should be, the surprise otherwise.
fn refused<T>(service: &str, r: Result<T, BusError>) -> Result<(), String> {
    match r {
        Err(e @ BusError::Squatted { .. }) if e.to_string().contains(service) => Ok(()),
        Err(e) => Err(format!("{service}: refused for another reason: {e}")),
        Ok(_) => Err(format!("{service}: a stray publisher was admitted")),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stray_process_gets_no_writer_slot_on_a_live_run() {
    let reference = episode("strayref").await;
    assert!(reference.error.is_none(), "{:?}", reference.error);

    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = Arc::clone(&stop);
    let stray = std::thread::spawn(move || -> Vec<Result<(), String>> {
        let Some(run) = find_run("transpor", &stop2) else {
            return vec![Err("no run found".into())];
        };
        let bus = Bus::<ipc::Service>::join(&run, "stray").unwrap();
        let status = bus.subscriber::<EpisodeStatus>(Topic::Status).unwrap();
        // Once the sim has ticked a while, every owner holds its slot.
        loop {
            if let Ok(Some(s)) = status.latest()
                && s.header.tick > 20
            {
                break;
            }
            if stop2.load(Ordering::Relaxed) {
                return vec![Err("the episode ended before tick 20".into())];
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let r0 = RobotId(0);
        let name = |t: Topic| t.service_name(&run);
        vec![
            refused(
                &name(Topic::Motor(r0)),
                bus.publisher::<MotorCommand>(Topic::Motor(r0)),
            ),
            refused(
                &name(Topic::Action(r0)),
                bus.publisher::<ActionCommand>(Topic::Action(r0)),
            ),
            refused(
                &name(Topic::Sensor(r0)),
                bus.publisher::<SensorFrame>(Topic::Sensor(r0)),
            ),
            refused(
                &name(Topic::Status),
                bus.publisher::<EpisodeStatus>(Topic::Status),
            ),
            refused(
                &name(Topic::Brief),
                bus.publisher::<TaskBrief>(Topic::Brief),
            ),
            refused(
                &name(Topic::Report(r0)),
                bus.publisher_nonblocking::<AgentReport>(Topic::Report(r0)),
            ),
        ]
    });
    let probed = episode("strayprobed").await;
    stop.store(true, Ordering::Relaxed);
    let outcomes = stray.join().unwrap();
    let wrong: Vec<_> = outcomes.iter().filter_map(|r| r.clone().err()).collect();
    assert!(wrong.is_empty(), "{wrong:?}");
    assert_eq!(outcomes.len(), 6);
    assert!(probed.error.is_none(), "{:?}", probed.error);
    assert_eq!(
        (probed.tr, probed.ss, probed.finished, probed.commands),
        (
            reference.tr,
            reference.ss,
            reference.finished,
            reference.commands
        ),
        "the stray process changed the episode"
    );
    assert!(probed.inconsistent.is_none(), "{:?}", probed.inconsistent);
}

/// Runs `elhplan-agent` for robot 0 of `run` to its end (no sim: it waits
/// `brief_s` for a brief) and returns its exit success and stderr.
fn agent_once(run: &RunId, brief_s: &str) -> (bool, String) {
    let out = Command::new(bin_path("elhplan-agent"))
        .args(["--run-id", run.as_str(), "--robot", "0"])
        .args(["--brief-timeout-s", brief_s, "--rt-priority", "0"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Publishers and subscribers attached to a service now ((0, 0) if it does
/// not exist), read without taking a slot.
fn attached<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static>(
    bus: &Bus<ipc::Service>,
    topic: Topic,
) -> (usize, usize) {
    use iceoryx2::prelude::{PortFactory, ServiceName};
    let name = ServiceName::new(&topic.service_name(bus.run())).unwrap();
    match bus
        .node()
        .service_builder(&name)
        .publish_subscribe::<T>()
        .open()
    {
        Ok(f) => (
            f.dynamic_config().number_of_publishers(),
            f.dynamic_config().number_of_subscribers(),
        ),
        Err(_) => (0, 0),
    }
}

/// Publishers attached to a motor service now (0 if it does not exist).
fn writers(bus: &Bus<ipc::Service>, topic: Topic) -> usize {
    attached::<MotorCommand>(bus, topic).0
}

#[test]
fn an_agent_refuses_a_squatted_motor_service_and_a_restarted_one_takes_it_back() {
    let run = TestRun::new("squat");
    let motor = Topic::Motor(RobotId(0)).service_name(&run.id);
    {
        // The squatter creates robot 0's motor service first, with the
        // table's own settings, and holds its one writer slot.
        let bus = Bus::<ipc::Service>::join(&run.id, "squatter").unwrap();
        let _tx = bus
            .publisher::<MotorCommand>(Topic::Motor(RobotId(0)))
            .unwrap();
        let (ok, err) = agent_once(&run.id, "2");
        assert!(!ok, "the agent started on a squatted service: {err}");
        assert!(
            err.contains(&motor) && err.contains("already has a writer"),
            "{err}"
        );
        assert!(err.contains("node `squatter`"), "{err}");
    }

    // A first agent holds the slot; a second copy of it is refused.
    let mut cmd = Command::new(bin_path("elhplan-agent"));
    cmd.args(["--run-id", run.id.as_str(), "--robot", "0"])
        .args(["--brief-timeout-s", "60", "--rt-priority", "0"]);
    let mut first = Proc::spawn("agent", cmd).unwrap();
    let probe = Bus::<ipc::Service>::join(&run.id, "probe").unwrap();
    let start = Instant::now();
    // Up means every port made: the episode-status reader is the agent's
    // last. (Killed while it creates a service, the agent would leave that
    // service half made, which iceoryx2 0.10 reports to the next opener as
    // `HangsInCreation`: another case than the dead writer tested here.)
    while writers(&probe, Topic::Motor(RobotId(0))) == 0
        || attached::<EpisodeStatus>(&probe, Topic::Status).1 == 0
    {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "agent never attached"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let (ok, err) = agent_once(&run.id, "2");
    assert!(
        !ok && err.contains(&motor) && err.contains("node `agent0`"),
        "{err}"
    );

    // SIGKILL leaves its port behind; a restarted agent cleans the dead node
    // at join and takes the slot (it then fails only for want of a brief).
    first.child.kill().unwrap();
    first.child.wait().unwrap();
    let (ok, err) = agent_once(&run.id, "0.5");
    assert!(!ok, "{err}");
    assert!(!err.contains("already has a writer"), "{err}");
    assert!(err.contains("brief"), "{err}");
}

fn start_sim_and_agent(run: &RunId) -> (Proc, Proc) {
    let mut sim = Command::new(bin_path("elhplan-sim"));
    sim.args(["--run-id", run.as_str(), "--suite", "household"]);
    sim.args(["--index", "0", "--robots", "1", "--clock", "realtime"]);
    sim.args(["--horizon", "100000"]);
    // started by hand: no launcher pid to watch
    sim.env_remove(shared_types::bus::PARENT_PID_ENV);
    let sim = Proc::spawn("sim", sim).unwrap();
    // As the launcher does (and a person would): the agent starts once the
    // HAL serves its brief. (Started at the same instant, an agent's dead-node
    // cleanup at join can meet the sim's node half created, and iceoryx2 0.10
    // then hides that node from the agent's node list for good.)
    let bus = Bus::<ipc::Service>::join(run, "test-starter").unwrap();
    let brief = bus.subscriber::<TaskBrief>(Topic::Brief).unwrap();
    let start = Instant::now();
    while brief.latest().unwrap().is_none() {
        assert!(start.elapsed() < Duration::from_secs(60), "no brief");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut agent = Command::new(bin_path("elhplan-agent"));
    agent.args(["--run-id", run.as_str(), "--robot", "0"]);
    agent.args(["--clock", "realtime", "--rt-priority", "0"]);
    agent.env_remove(shared_types::bus::PARENT_PID_ENV);
    let agent = Proc::spawn("agent", agent).unwrap();
    (sim, agent)
}

#[test]
fn a_hand_started_agent_stops_its_robot_and_exits_when_its_sim_dies() {
    let run = TestRun::new("handsim");
    let (mut sim, mut agent) = start_sim_and_agent(&run.id);
    let bus = Bus::<ipc::Service>::join(&run.id, "test-observer").unwrap();
    let brief_rx = bus.subscriber::<TaskBrief>(Topic::Brief).unwrap();
    let motor = bus
        .subscriber::<MotorCommand>(Topic::Motor(RobotId(0)))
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
        assert!(start.elapsed() < Duration::from_secs(60), "no brief");
        std::thread::sleep(Duration::from_millis(10));
    };
    let far = brief.rooms.iter().last().copied().unwrap();
    let explore = Action::Explore {
        room: RoomId(far.id),
        kind: RoomKind::from_tag(far.kind).unwrap(),
    };
    // Drive: repeat the command until the agent moves its robot.
    let mut sent_at = Instant::now() - Duration::from_secs(1);
    loop {
        if sent_at.elapsed() > Duration::from_millis(500) {
            let cmd = ActionCommand::new(Header::new(u32::MAX, 0, 0), 0, 1, 1, &explore);
            actions.send(&cmd).unwrap();
            wake.wake().unwrap();
            sent_at = Instant::now();
        }
        let moving = motor
            .latest()
            .unwrap()
            .is_some_and(|m| m.mode != MotionMode::Stop as u8 && (m.vx != 0.0 || m.vy != 0.0));
        if moving {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(90),
            "the robot never drove"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    sim.child.kill().unwrap();
    sim.child.wait().unwrap();
    let killed = Instant::now();
    let mut last = None;
    let took = loop {
        if let Some(m) = motor.latest().unwrap() {
            last = Some(m);
        }
        if agent.child.try_wait().unwrap().is_some() {
            break killed.elapsed();
        }
        assert!(
            killed.elapsed() < Duration::from_secs(3),
            "the agent still runs 3 s after its sim died"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    if let Some(m) = motor.latest().unwrap() {
        last = Some(m);
    }
    let last = last.expect("no motor command after the sim died");
    assert_eq!(last.mode, MotionMode::Stop as u8, "last command: {last:?}");
    eprintln!(
        "agent exited {} ms after its sim's SIGKILL",
        took.as_millis()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stranger_holding_a_dead_agents_slot_stops_the_robots_and_fails_the_episode_by_name() {
    use coordinator::runtime::ClockMode;
    use shared_types::safety_flags;
    let out = scratch("slottheft");
    let mut s = spec(Suite::Transport, 0, 2, PlannerMode::Elhplan, &out);
    s.clock = ClockMode::Realtime;
    s.speedup = 5.0;
    s.timeout = Duration::from_secs(60);
    s.extra_sim_args = vec!["--horizon".into(), "3000".into()];
    let run = TestRun::new("slottheft");
    let id = run.id.clone();
    // The stranger (same user: outside the threat model, which is why the
    // launcher must end it loudly): kills agent 0, takes its motor slot the
    // moment the dead port is gone, and drives robot 0 until it sees the stop.
    let stranger = std::thread::spawn(move || -> Result<(f32, bool), String> {
        if !elhplan_tests::wait_for_tick(&id, 30, Duration::from_secs(30)) {
            return Err("the episode never reached tick 30".into());
        }
        let Some(&agent) =
            elhplan_tests::wait_for_pids(&id, &["--robot", "0"], Duration::from_secs(20)).first()
        else {
            return Err("agent 0 never started".into());
        };
        elhplan_tests::sigkill(agent);
        let t = Instant::now();
        let (bus, mut tx) = loop {
            let taken = Bus::<ipc::Service>::join(&id, "stranger").and_then(|b| {
                let tx = b.publisher::<MotorCommand>(Topic::Motor(RobotId(0)))?;
                Ok((b, tx))
            });
            match taken {
                Ok(t) => break t,
                Err(e) if t.elapsed() > Duration::from_secs(5) => {
                    return Err(format!("the slot was never free: {e}"));
                }
                Err(_) => std::thread::sleep(Duration::from_millis(1)),
            }
        };
        let frames = bus
            .subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))
            .unwrap();
        let (mut tick, mut odometer) = (0, 0.0);
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(30) {
            if let Ok(Some(f)) = frames.latest() {
                tick = f.header.tick;
                odometer = f.distance_m;
                if f.safety & safety_flags::ESTOP != 0 {
                    return Ok((odometer, true));
                }
            }
            let _ = tx.publish(|m, seq| {
                *m = MotorCommand {
                    header: Header::new(999, seq, tick),
                    robot: 0,
                    mode: MotionMode::Velocity.tag(),
                    vx: 0.3,
                    ..MotorCommand::default()
                };
            });
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok((odometer, false))
    });
    let r = run_episode_as(
        &s,
        &binaries(),
        &run.id,
        Arc::new(HeuristicReasoner::new()),
        None,
    )
    .await;
    let (odometer, stopped) = stranger.join().unwrap().unwrap();
    let e = r.error.clone().expect("the episode must fail");
    eprintln!("{e} (robot 0 odometer {odometer:.2} m)");
    assert!(
        e.contains("motor slot") && e.contains(&format!("pid {}", std::process::id())),
        "names the holder's pid: {e}"
    );
    assert!(e.contains("node `stranger`"), "{e}");
    assert!(e.contains("operator stop was engaged"), "{e}");
    assert!(stopped, "robot 0's frames never showed the operator stop");
    assert!(
        r.restarts.get("agent0").copied().unwrap_or(0) <= 1,
        "restarted again and again: {:?}",
        r.restarts
    );
}
