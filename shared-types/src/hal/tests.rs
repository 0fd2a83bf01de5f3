//! The kit's protocol duties, over a real (in-process) iceoryx2 bus: what
//! every provider, the simulator and the bridge alike, inherits.

use super::relay::HalProvider;
use super::*;
use crate::bus::{Bus, Topic};
use crate::ids::RobotId;
use crate::messages::RoomInfo;
use crate::physical::{DEADMAN_DECEL_MPS2, FRAME_DT_S};
use crate::vec::Vector;
use crate::{SkillKind, SkillRequest, StopAction, safety_flags};
use iceoryx2::prelude::local;

fn brief(robots: u8, clock: ClockMode) -> TaskBrief {
    let mut b = TaskBrief {
        header: Header::new(u32::MAX, 1, 0),
        robots,
        clock: clock.tag(),
        objects: 1,
        horizon: 1_000,
        ..TaskBrief::default()
    };
    let _ = b.rooms.push(RoomInfo {
        max_x: 5.0,
        max_y: 5.0,
        ..RoomInfo::default()
    });
    b
}

fn frame(robot: u8, tick: u64, x: f32) -> SensorFrame {
    let mut f = SensorFrame {
        header: Header::new(robot as u32, tick, tick),
        robot,
        room: 0,
        held: [u16::MAX; 2],
        carried: [u16::MAX; crate::MAX_CARRIED],
        ..SensorFrame::default()
    };
    f.pose.x = x;
    f.pose.y = 1.0;
    f
}

fn drive(robot: u8, tick: u64, vx: f32) -> MotorCommand {
    MotorCommand {
        header: Header::new(robot as u32, tick, tick),
        robot,
        mode: MotionMode::Velocity.tag(),
        vx,
        ..MotorCommand::default()
    }
}

fn stop_msg(engaged: bool) -> OperatorStop {
    OperatorStop::new(Header::new(7, 1, 0), engaged, "test")
}

#[test]
fn opening_publishes_the_brief_and_a_late_joiner_gets_it_on_the_resend() {
    let run = RunId::fresh("halkit");
    let mut kit = HalKit::<local::Service>::open(&run, brief(2, ClockMode::Lockstep)).unwrap();
    assert_eq!((kit.robots(), kit.clock()), (2, ClockMode::Lockstep));
    assert_eq!(kit.stats().briefs, 1);
    let agent = Bus::<local::Service>::join(&run, "late-agent").unwrap();
    let rx = agent.subscriber::<TaskBrief>(Topic::Brief).unwrap();
    kit.republish_brief().unwrap();
    let got = rx.latest().unwrap().expect("the re-sent brief");
    assert_eq!((got.robots, got.horizon), (2, 1_000));
    assert_eq!(kit.stats().briefs, 2);
    assert!(!kit.brief_due(), "the re-send restarts the period");
}

#[test]
fn a_zero_wait_for_commands_returns_at_once_instead_of_blocking() {
    // iceoryx2's socket-based listener takes a zero timeout as none at all:
    // a provider whose frame was due waited for the next agent command.
    let run = RunId::fresh("halzero");
    let kit = HalKit::<iceoryx2::prelude::ipc::Service>::open(&run, brief(1, ClockMode::Realtime))
        .unwrap();
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (flag, far) = (done.clone(), run.clone());
    // a watchdog wakes the waiter after 5 s, so a regression fails instead
    // of hanging the suite
    let watchdog = std::thread::spawn(move || {
        for _ in 0..500 {
            if flag.load(std::sync::atomic::Ordering::SeqCst) {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let agent = Bus::<iceoryx2::prelude::ipc::Service>::join(&far, "unblock").unwrap();
        agent.waker(Topic::WakeSim).unwrap().wake().unwrap();
        true
    });
    let woken = kit.wait_commands(Duration::ZERO).unwrap();
    done.store(true, std::sync::atomic::Ordering::SeqCst);
    assert!(
        !watchdog.join().unwrap(),
        "wait_commands(0) blocked until woken"
    );
    assert!(!woken);
}

#[test]
fn an_invalid_brief_is_refused_before_the_bus_is_touched() {
    let run = RunId::fresh("halbad");
    let mut b = brief(1, ClockMode::Realtime);
    b.robots = 0;
    let err = HalKit::<local::Service>::open(&run, b).unwrap_err();
    assert!(
        matches!(err, HalError::Invalid { what: "brief", .. }),
        "{err}"
    );
}

#[test]
fn frames_carry_the_providers_safety_flags_and_wake_the_agent() {
    let run = RunId::fresh("halfr");
    let mut kit = HalKit::<local::Service>::open(&run, brief(1, ClockMode::Lockstep)).unwrap();
    let agent = Bus::<local::Service>::join(&run, "agent-0").unwrap();
    let rx = agent
        .subscriber::<SensorFrame>(Topic::Sensor(RobotId(0)))
        .unwrap();
    let woken = agent.wait_point(Topic::WakeRobot(RobotId(0))).unwrap();
    kit.received(0, 0);
    // stale for longer than the TTL: the deadman flag must reach the frame
    let mut cmd = drive(0, 0, 0.5);
    let t = MOTOR_COMMAND_TTL_FRAMES + 1;
    assert_eq!(kit.filter(0, t, [1.0, 1.0], &mut cmd), Verdict::Expired);
    assert_eq!(
        cmd.mode,
        MotionMode::Stop.tag(),
        "a still robot ramps to a stop"
    );
    kit.publish_frame(&frame(0, t, 1.0)).unwrap();
    let got = rx.latest().unwrap().expect("frame");
    assert_eq!(got.safety, safety_flags::DEADMAN);
    assert_eq!(got.deadman_stops, 1);
    assert!(woken.try_consume().unwrap(), "the agent was woken");
    let s = kit.stats();
    assert_eq!((s.frames, s.expiries, s.ramp_downs), (1, 1, 1));
}

#[test]
fn the_operator_stop_latches_overrides_commands_and_drops_skills() {
    let run = RunId::fresh("halstop");
    let mut kit = HalKit::<local::Service>::open(&run, brief(1, ClockMode::Realtime)).unwrap();
    let operator = Bus::<local::Service>::join(&run, "operator").unwrap();
    let mut tx = operator.publisher::<OperatorStop>(Topic::Estop).unwrap();
    assert_eq!(kit.poll_estop(0).unwrap(), None);
    tx.send(&stop_msg(true)).unwrap();
    assert_eq!(kit.poll_estop(1).unwrap(), Some(true));
    assert_eq!(kit.poll_estop(2).unwrap(), None, "latched, reported once");
    kit.received(0, 2);
    let mut cmd = MotorCommand {
        skill: SkillRequest {
            seq: 3,
            kind: SkillKind::Grasp.tag(),
            ..SkillRequest::default()
        },
        ..drive(0, 2, 0.5)
    };
    assert_eq!(kit.filter(0, 2, [0.0, 0.0], &mut cmd), Verdict::RampDown);
    assert_eq!(cmd.skill.kind, SkillKind::None.tag());
    assert_eq!(kit.guard().flags(0), safety_flags::ESTOP);
    // a corrupt message is counted, not obeyed
    let mut bad = stop_msg(false);
    bad.header.schema_version = 0xEE;
    tx.send(&bad).unwrap();
    assert_eq!(kit.poll_estop(3).unwrap(), None);
    assert_eq!(kit.stats().rejected_estops, 1);
    assert!(kit.estop());
    tx.send(&stop_msg(false)).unwrap();
    assert_eq!(kit.poll_estop(4).unwrap(), Some(false));
}

#[test]
fn a_status_is_validated_published_and_wakes_the_coordinator() {
    let run = RunId::fresh("halst");
    let mut kit = HalKit::<local::Service>::open(&run, brief(1, ClockMode::Realtime)).unwrap();
    let coord = Bus::<local::Service>::join(&run, "coordinator").unwrap();
    let rx = coord.subscriber::<EpisodeStatus>(Topic::Status).unwrap();
    let woken = coord.wait_point(Topic::WakeCoordinator).unwrap();
    let s = kit.status_without_ground_truth(1_000);
    assert_eq!((s.done, s.total), (1, 0), "done at the horizon, no claim");
    kit.publish_status(&s).unwrap();
    assert_eq!(rx.latest().unwrap().map(|s| s.done), Some(1));
    assert!(woken.try_consume().unwrap());
    let mut bad = s;
    bad.satisfied = 5; // more than the total
    assert!(matches!(
        kit.publish_status(&bad),
        Err(HalError::Invalid { what: "status", .. })
    ));
    assert_eq!(kit.stats().statuses, 1);
}

#[test]
fn a_relay_ramps_a_silent_robot_down_on_the_far_sides_clock() {
    let run = RunId::fresh("halrelay");
    let mut p = HalProvider::<local::Service>::open(&run, brief(1, ClockMode::Realtime)).unwrap();
    let agent = Bus::<local::Service>::join(&run, "agent-0").unwrap();
    let mut motor = agent
        .publisher::<MotorCommand>(Topic::Motor(RobotId(0)))
        .unwrap();
    let mut x = 0.0;
    assert_eq!(p.publish_frame(&frame(0, 1, x)).unwrap(), None);
    motor.send(&drive(0, 1, 0.5)).unwrap();
    let mut forwarded = 0;
    p.poll_commands(|_, _| forwarded += 1).unwrap();
    assert_eq!(forwarded, 1);
    // the far side obeys at 0.5 m/s, then the agent falls silent
    let mut speeds = Vec::new();
    for t in 2..20u64 {
        let v = match p.publish_frame(&frame(0, t, x)).unwrap() {
            None => 0.5,
            Some(c) if c.mode == MotionMode::Velocity.tag() => c.vx,
            Some(_) => 0.0,
        };
        x += v * FRAME_DT_S;
        speeds.push(v);
    }
    for w in speeds.windows(2) {
        assert!(
            w[0] - w[1] <= DEADMAN_DECEL_MPS2 * FRAME_DT_S + 1e-4,
            "{speeds:?}"
        );
    }
    assert_eq!(speeds.last().copied(), Some(0.0), "{speeds:?}");
    assert_eq!(p.stats().expiries, 1);
    // frames for an unknown robot or an old tick are refused and counted
    assert!(p.publish_frame(&frame(3, 30, x)).is_err());
    assert!(p.publish_frame(&frame(0, 5, x)).is_err());
    assert_eq!(p.stats().rejected_frames, 2);
}

#[test]
fn hold_still_is_a_valid_stop() {
    let c = hold_still(1, 9);
    assert!(c.validate(&Limits::MAX).is_ok());
    assert_eq!(
        (c.robot, c.header.tick, c.mode),
        (1, 9, MotionMode::Stop.tag())
    );
}

#[test]
fn a_stop_lands_on_the_providers_socket_when_every_writer_slot_is_held() {
    use crate::bus::TOPOLOGY;
    let run = RunId::fresh("halsock");
    let mut kit = HalKit::<local::Service>::open(&run, brief(1, ClockMode::Realtime)).unwrap();
    // a stray process holds every operator slot of the service
    let squatters: Vec<_> = (0..TOPOLOGY.operators)
        .map(|i| {
            let bus = Bus::<local::Service>::join(&run, &format!("stray{i}")).unwrap();
            let tx = bus.publisher::<OperatorStop>(Topic::Estop).unwrap();
            (bus, tx)
        })
        .collect();
    let extra = Bus::<local::Service>::join(&run, "operator").unwrap();
    assert!(
        extra.publisher::<OperatorStop>(Topic::Estop).is_err(),
        "the service should be full"
    );
    let alice = OperatorStop::new(
        Header::new(crate::estop::operator_id("alice"), 1, 0),
        true,
        "a",
    );
    assert_eq!(inbox::send_stop(&run, &alice).unwrap(), 1);
    assert_eq!(kit.poll_estop(1).unwrap(), Some(true));
    assert_eq!(kit.stats().direct_estops, 1);
    // bob resumes what bob never engaged: alice's stop holds
    let bob = OperatorStop::new(
        Header::new(crate::estop::operator_id("bob"), 1, 0),
        false,
        "b",
    );
    inbox::send_stop(&run, &bob).unwrap();
    assert_eq!(kit.poll_estop(2).unwrap(), None);
    assert!(kit.estop());
    assert_eq!(kit.stop_holders(), &[crate::estop::operator_id("alice")]);
    // garbage on the socket is counted, not obeyed
    let sock = std::os::unix::net::UnixDatagram::unbound().unwrap();
    for path in inbox::stop_sockets(&run) {
        sock.send_to(b"\xff\xfe not a stop", &path).unwrap();
    }
    assert_eq!(kit.poll_estop(3).unwrap(), None);
    assert_eq!(kit.stats().rejected_estops, 1);
    let mut alice_off = alice;
    alice_off.engaged = StopAction::Release.tag();
    inbox::send_stop(&run, &alice_off).unwrap();
    assert_eq!(kit.poll_estop(4).unwrap(), Some(false));
    drop(squatters);
    // the socket and its directory go with the provider
    let sockets = inbox::stop_sockets(&run);
    drop(kit);
    assert!(sockets.iter().all(|p| !p.exists()));
}

#[test]
fn an_inbox_directory_is_private_and_never_reused() {
    use std::os::unix::fs::PermissionsExt;
    let run = RunId::fresh("halpriv");
    let a = inbox::StopInbox::open(&run).unwrap();
    let b = inbox::StopInbox::open(&run).unwrap();
    let socks = inbox::stop_sockets(&run);
    assert_eq!(socks.len(), 2, "two providers, two directories: {socks:?}");
    for s in &socks {
        let dir = s.parent().unwrap();
        let mode = std::fs::metadata(dir).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700, "{}", dir.display());
        let mode = std::fs::metadata(s).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600, "{}", s.display());
    }
    drop((a, b));
    assert!(inbox::stop_sockets(&run).is_empty());
}

#[test]
fn a_provider_with_a_full_stop_queue_never_blocks_the_sender() {
    let run = RunId::fresh("halfull");
    let _inbox = inbox::StopInbox::open(&run).unwrap();
    let stop = OperatorStop::new(Header::new(crate::estop::operator_id("a"), 1, 0), true, "a");
    // nobody drains: the kernel queue fills (net.unix.max_dgram_qlen, 10
    // here), then the sender skips this provider instead of waiting for it
    let t0 = std::time::Instant::now();
    let skipped_at = (0..100_000).find(|_| inbox::send_stop(&run, &stop).unwrap() == 0);
    assert!(skipped_at.is_some(), "the queue never filled");
    assert!(t0.elapsed() < Duration::from_secs(10), "the sender waited");
}

#[test]
fn a_killed_providers_stop_socket_is_listed_and_removed_with_the_run() {
    use std::os::unix::fs::DirBuilderExt;
    let run = RunId::fresh("haldead");
    let root =
        std::path::PathBuf::from(crate::bus::run_config(&run).global.root_path().to_string());
    // what SIGKILL leaves: the directory and a socket nobody is bound to
    let dir = root.join(format!("{}ctl.dead", run.prefix()));
    std::fs::DirBuilder::new().mode(0o700).create(&dir).unwrap();
    drop(std::os::unix::net::UnixDatagram::bind(dir.join("estop.sock")).unwrap());
    let live = inbox::StopInbox::open(&run).unwrap();
    assert_eq!(
        crate::bus::count_run_files(&run),
        2,
        "{:?}",
        crate::bus::run_files(&run)
    );
    // a live provider's socket stays; the dead one goes
    assert_eq!(inbox::remove_dead_stop_dirs(&root, &run.prefix()), 1);
    assert!(!dir.exists());
    assert_eq!(inbox::stop_sockets(&run).len(), 1);
    drop(live);
    assert_eq!(crate::bus::count_run_files(&run), 0);
}
