//! Sim + one agent-runtime process over real iceoryx2 services, driven by a
//! scripted "coordinator" in this test: explore → (check) → grab → put
//! satisfies a goal unit on the ground truth, and a command for an object
//! nobody has seen fails with a reason.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use elhplan_tests::{Proc, TestRun, bin_path};
use iceoryx2::prelude::ipc;
use shared_types::bus::{Bus, Topic};
use shared_types::catalog::RoomKind;
use shared_types::{
    Action, ActionCommand, ActionStatus, AgentReport, ClassId, EpisodeStatus, FailReason, Header,
    ObjectId, RobotId, RoomId, TaskBrief,
};
use std::collections::BTreeMap;
use std::process::Command;
use std::time::{Duration, Instant};

/// What the driver remembers of a sighting: (class, room, x, y, inside).
type Seen = (u16, u8, f32, f32, u16);

struct Driver {
    bus: Bus<ipc::Service>,
    brief: TaskBrief,
    reports: shared_types::bus::Rx<ipc::Service, AgentReport>,
    status: shared_types::bus::Rx<ipc::Service, EpisodeStatus>,
    actions: shared_types::bus::Tx<ipc::Service, ActionCommand>,
    wake: shared_types::bus::Waker<ipc::Service>,
    seq: u32,
    seen: BTreeMap<u16, Seen>,
    last_status: EpisodeStatus,
}

impl Driver {
    fn send(&mut self, action: Action, hint: Option<(u8, f32, f32)>) -> u32 {
        self.seq += 1;
        let mut cmd = ActionCommand::new(Header::new(u32::MAX, 0, 0), 0, self.seq, 1, &action);
        if let Some((room, x, y)) = hint {
            cmd = cmd.with_hint(room, x, y);
        }
        self.actions.send(&cmd).unwrap();
        self.wake.wake().unwrap();
        self.seq
    }

    /// Waits until the robot reports the end of command `seq`.
    fn wait_done(&mut self, seq: u32, timeout: Duration) -> (ActionStatus, FailReason) {
        let start = Instant::now();
        loop {
            let mut done = None;
            let seen = &mut self.seen;
            self.reports
                .drain(|r| {
                    for s in r.sightings.iter() {
                        seen.insert(s.id, (s.class, s.room, s.x, s.y, s.inside));
                    }
                    let st = r.status().unwrap();
                    if r.command_seq == seq
                        && matches!(st, ActionStatus::Succeeded | ActionStatus::Failed)
                    {
                        done = Some((st, r.reason().unwrap()));
                    }
                })
                .unwrap();
            if let Some(s) = self.status.latest().unwrap() {
                self.last_status = s;
            }
            if let Some(d) = done {
                return d;
            }
            assert!(
                start.elapsed() < timeout,
                "command {seq} did not finish in {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn goal(&self) -> (u16, u16) {
        let g = self.brief.goals[0];
        (g.class, g.location)
    }

    fn find(&self, class: u16) -> Option<(u16, Seen)> {
        self.seen
            .iter()
            .find(|(_, v)| v.0 == class)
            .map(|(k, v)| (*k, *v))
    }
}

#[test]
fn scripted_commands_complete_a_goal_unit_and_unknown_objects_fail() {
    let run = TestRun::new("agsim");
    let mut sim = Command::new(bin_path("elhplan-sim"));
    sim.args([
        "--run-id",
        run.id.as_str(),
        "--suite",
        "household",
        "--index",
        "0",
        "--robots",
        "1",
    ]);
    let _sim = Proc::spawn("sim", sim).unwrap();
    let mut agent = Command::new(bin_path("elhplan-agent"));
    agent.args([
        "--run-id",
        run.id.as_str(),
        "--robot",
        "0",
        "--clock",
        "lockstep",
    ]);
    let _agent = Proc::spawn("agent", agent).unwrap();

    let bus = Bus::<ipc::Service>::join(&run.id, "test-driver").unwrap();
    let brief_rx = bus.subscriber::<TaskBrief>(Topic::Brief).unwrap();
    let start = Instant::now();
    let brief = loop {
        if let Some(b) = brief_rx.latest().unwrap() {
            break b;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no brief");
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut d = Driver {
        reports: bus.subscriber(Topic::Report(RobotId(0))).unwrap(),
        status: bus.subscriber(Topic::Status).unwrap(),
        actions: bus.publisher(Topic::Action(RobotId(0))).unwrap(),
        wake: bus.waker(Topic::WakeRobot(RobotId(0))).unwrap(),
        bus,
        brief,
        seq: 0,
        seen: BTreeMap::new(),
        last_status: EpisodeStatus::default(),
    };
    let (class, location) = d.goal();
    let timeout = Duration::from_secs(60);

    // Explore rooms until a target of the goal's class is seen.
    let rooms: Vec<(u8, u8)> = d.brief.rooms.iter().map(|r| (r.id, r.kind)).collect();
    for (id, kind) in rooms {
        if d.find(class).is_some() {
            break;
        }
        let seq = d.send(
            Action::Explore {
                room: RoomId(id),
                kind: RoomKind::from_tag(kind).unwrap(),
            },
            None,
        );
        let (st, why) = d.wait_done(seq, timeout);
        assert_eq!(st, ActionStatus::Succeeded, "explore failed: {why:?}");
        // Open every closed container of the room: targets may hide inside.
        let containers: Vec<(u16, u16)> = d
            .brief
            .furniture
            .iter()
            .filter(|f| f.room == id)
            .filter(|f| {
                shared_types::catalog::class(ClassId(f.class))
                    .is_some_and(|c| c.has(shared_types::catalog::role::CLOSED))
            })
            .map(|f| (f.id, f.class))
            .collect();
        if d.find(class).is_none() {
            for (cid, cclass) in containers {
                let seq = d.send(
                    Action::Check {
                        object: ObjectId(cid),
                        class: ClassId(cclass),
                    },
                    None,
                );
                let (st, why) = d.wait_done(seq, timeout);
                assert_eq!(st, ActionStatus::Succeeded, "check failed: {why:?}");
                if d.find(class).is_some() {
                    break;
                }
            }
        }
    }
    let (obj, (_, room, x, y, _)) = d
        .find(class)
        .expect("no object of the goal class was ever seen");

    let seq = d.send(
        Action::Grab {
            object: ObjectId(obj),
            class: ClassId(class),
        },
        Some((room, x, y)),
    );
    let (st, why) = d.wait_done(seq, timeout);
    assert_eq!(st, ActionStatus::Succeeded, "grab failed: {why:?}");

    let loc_class = d
        .brief
        .furniture
        .iter()
        .find(|f| f.id == location)
        .map(|f| f.class)
        .unwrap();
    let seq = d.send(
        Action::Put {
            object: ObjectId(location),
            class: ClassId(loc_class),
        },
        None,
    );
    let (st, why) = d.wait_done(seq, timeout);
    assert_eq!(st, ActionStatus::Succeeded, "put failed: {why:?}");

    // Ground truth agrees (the status may lag the report by a tick).
    let start = Instant::now();
    while d.last_status.satisfied == 0 && start.elapsed() < Duration::from_secs(10) {
        let seq = d.send(Action::Wait, None);
        d.wait_done(seq, timeout);
    }
    assert!(
        d.last_status.satisfied >= 1,
        "goal check did not see the placed object: {:?}",
        d.last_status
    );

    // A command for an object nobody has seen (and no hint) fails with a reason.
    let unseen = (0..d.brief.objects)
        .rev()
        .find(|id| !d.seen.contains_key(id) && !d.brief.furniture.iter().any(|f| f.id == *id))
        .expect("every object seen?");
    let seq = d.send(
        Action::Grab {
            object: ObjectId(unseen),
            class: ClassId(3),
        },
        None,
    );
    let (st, why) = d.wait_done(seq, timeout);
    assert_eq!(st, ActionStatus::Failed);
    assert!(
        matches!(why, FailReason::NotFound | FailReason::UnknownTarget),
        "{why:?}"
    );
    let _ = &d.bus;
}
