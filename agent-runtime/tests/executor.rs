//! Executor state machine against the kinematic fake HAL: every action kind,
//! pre-emption, stale commands, failure reasons, invalid frames.
#![allow(clippy::unwrap_used)] // test helpers: a panic is the failure report

use agent_runtime::testkit::{
    FRIDGE, FakeHal, FakeObject, TABLE, closed_wall_brief, two_room_brief,
};
use agent_runtime::{Agent, AgentConfig, Motion, Verdict};
use shared_types::catalog::{RoomKind, class_id};
use shared_types::messages::report_flags;
use shared_types::physical::WAIT_FRAMES;
use shared_types::{
    Action, ActionCommand, ActionStatus, AgentReport, ClassId, FailReason, Header, MotionMode,
    MotorCommand, ObjectId, RobotId, RoomId, SkillKind, SkillResult, TaskBrief,
};

fn cls(name: &str) -> ClassId {
    class_id(name).expect("known class")
}

fn cmd(seq: u32, action: Action) -> ActionCommand {
    ActionCommand::new(Header::new(u32::MAX, seq as u64, 0), 0, seq, 1, &action)
}

struct Rig {
    agent: Agent,
    hal: FakeHal,
    tick: u64,
    reports: Vec<AgentReport>,
    /// Every motor command sent, in order.
    motors: Vec<MotorCommand>,
}

impl Rig {
    fn new(brief: &TaskBrief, x: f32, y: f32) -> Rig {
        Rig::with(brief, x, y, AgentConfig::default())
    }

    fn with(brief: &TaskBrief, x: f32, y: f32, config: AgentConfig) -> Rig {
        Rig {
            agent: Agent::new(RobotId(0), brief, config).unwrap(),
            hal: FakeHal::new(brief, 0, x, y),
            tick: 0,
            reports: Vec::new(),
            motors: Vec::new(),
        }
    }

    fn tick(&mut self, c: Option<&ActionCommand>) {
        self.tick += 1;
        let frame = self.hal.frame(self.tick);
        let (motor, report) = self.agent.on_frame(&frame, c);
        assert_eq!(motor.header.tick, self.tick);
        self.hal.apply(&motor);
        self.reports.push(report);
        self.motors.push(motor);
    }

    /// Sends `c`, then ticks until the action is no longer running.
    fn run(&mut self, c: ActionCommand, max: u64) -> (ActionStatus, FailReason) {
        self.tick(Some(&c));
        for _ in 0..max {
            if self.agent.executor().status() != ActionStatus::Running {
                break;
            }
            self.tick(None);
        }
        let r = self.reports.last().unwrap();
        assert_eq!(r.command_seq, c.command_seq);
        (r.status().unwrap(), r.reason().unwrap())
    }
}

#[test]
fn explore_other_room_succeeds_with_explored_room() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    let (s, r) = rig.run(
        cmd(
            1,
            Action::Explore {
                room: RoomId(1),
                kind: RoomKind::Livingroom,
            },
        ),
        600,
    );
    assert_eq!((s, r), (ActionStatus::Succeeded, FailReason::None));
    let last = rig.reports.last().unwrap();
    assert_eq!(last.explored_room, 1);
    assert_eq!(last.room, 1);
    assert!(rig.hal.distance > 4.0);
    // The room change was flagged on the way.
    assert!(
        rig.reports
            .iter()
            .any(|r| r.flags & report_flags::ROOM != 0)
    );
}

/// A full state (a coordinator's resync) names every room the robot
/// explored, so one that lost the report of the exploration does not send
/// it there again; other reports carry none.
#[test]
fn a_full_state_names_the_rooms_explored() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    let explore = Action::Explore {
        room: RoomId(1),
        kind: RoomKind::Livingroom,
    };
    let (s, _) = rig.run(cmd(1, explore), 600);
    assert_eq!(s, ActionStatus::Succeeded);
    assert!(rig.reports.iter().all(|r| r.explored == 0));
    rig.agent.request_full_state();
    rig.tick(None);
    let full = rig.reports.last().unwrap();
    assert!(full.flags & report_flags::FULL != 0, "{:#x}", full.flags);
    assert_eq!(full.explored, 1 << 1);
    rig.tick(None);
    assert_eq!(rig.reports.last().unwrap().explored, 0);
}

/// Grabs an apple seen in the other room and puts it on the table, with
/// `config`: both succeed, the apple was reported, and it ends on the table.
fn apple_errand(config: AgentConfig) -> Rig {
    let mut rig = Rig::with(&two_room_brief(), 1.0, 1.0, config);
    rig.hal.objects.push(FakeObject::new(10, "apple", 7.5, 1.0));
    let grab = cmd(
        1,
        Action::Grab {
            object: ObjectId(10),
            class: cls("apple"),
        },
    )
    .with_hint(1, 7.5, 1.0);
    assert_eq!(
        rig.run(grab, 600),
        (ActionStatus::Succeeded, FailReason::None)
    );
    assert!(rig.hal.held.contains(&10));
    // Sightings of the apple went out in some report.
    assert!(
        rig.reports
            .iter()
            .any(|r| r.sightings.iter().any(|s| s.id == 10))
    );
    let put = cmd(
        2,
        Action::Put {
            object: ObjectId(TABLE),
            class: cls("dinnertable"),
        },
    );
    assert_eq!(
        rig.run(put, 600),
        (ActionStatus::Succeeded, FailReason::None)
    );
    assert_eq!(rig.hal.held, [u16::MAX; 2]);
    let apple = rig.hal.objects.iter().find(|o| o.id == 10).unwrap();
    assert_eq!(apple.on, TABLE);
    rig
}

#[test]
fn grab_seen_object_then_put_on_table() {
    apple_errand(AgentConfig::default());
}

/// Waypoint mode (a robot whose own navigation drives, Nav2): the base is
/// sent the path's next waypoint, never a velocity, and the same grab and
/// put succeed; every waypoint sent lies on free floor.
#[test]
fn waypoint_mode_sends_waypoints_and_the_errand_succeeds() {
    let mut config = AgentConfig::default();
    config.exec.motion = Motion::Waypoint;
    let rig = apple_errand(config);
    let modes: std::collections::BTreeSet<u8> = rig.motors.iter().map(|m| m.mode).collect();
    assert!(modes.contains(&MotionMode::Waypoint.tag()), "{modes:?}");
    assert!(!modes.contains(&MotionMode::Velocity.tag()), "{modes:?}");
    let grid = &rig.agent.map().grid;
    for m in rig
        .motors
        .iter()
        .filter(|m| m.mode == MotionMode::Waypoint.tag())
    {
        let free = grid.flags_at(m.vx, m.vy) & floorplan::grid::HARD == 0;
        assert!(free, "waypoint ({}, {}) is not on free floor", m.vx, m.vy);
    }
    assert!(rig.hal.distance > 5.0, "{}", rig.hal.distance);
}

/// Regression (household-02): a plate is a household target *and* a
/// carry-container; `put` skipped held carry-containers, so putting a held
/// plate failed `NothingHeld` every tick.
#[test]
fn put_delivers_a_held_plate_itself() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    rig.hal.objects.push(FakeObject::new(10, "plate", 3.0, 1.0));
    let grab = cmd(
        1,
        Action::Grab {
            object: ObjectId(10),
            class: cls("plate"),
        },
    )
    .with_hint(0, 3.0, 1.0);
    assert_eq!(
        rig.run(grab, 600),
        (ActionStatus::Succeeded, FailReason::None)
    );
    let put = cmd(
        2,
        Action::Put {
            object: ObjectId(TABLE),
            class: cls("dinnertable"),
        },
    );
    assert_eq!(
        rig.run(put, 600),
        (ActionStatus::Succeeded, FailReason::None)
    );
    assert_eq!(rig.hal.held, [u16::MAX; 2]);
    let plate = rig.hal.objects.iter().find(|o| o.id == 10).unwrap();
    assert_eq!(plate.on, TABLE);
}

/// Regression (transport-06/10): the target was hidden from the first
/// standing spot (furniture in the line of sight) and the grab failed
/// `NotFound` at once; the object was then lost for good. Now the robot
/// walks up close and looks again.
#[test]
fn grab_target_out_of_sight_from_first_stop_is_looked_for_close_by() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    rig.hal.sight_m = 0.8;
    rig.hal.objects.push(FakeObject::new(10, "apple", 3.5, 1.0));
    let grab = cmd(
        1,
        Action::Grab {
            object: ObjectId(10),
            class: cls("apple"),
        },
    )
    .with_hint(0, 3.5, 1.0);
    assert_eq!(
        rig.run(grab, 600),
        (ActionStatus::Succeeded, FailReason::None)
    );
    assert!(rig.hal.held.contains(&10));
}

#[test]
fn grab_missing_object_fails_not_found() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    let grab = cmd(
        1,
        Action::Grab {
            object: ObjectId(11),
            class: cls("apple"),
        },
    )
    .with_hint(1, 7.0, 2.0);
    assert_eq!(
        rig.run(grab, 600),
        (ActionStatus::Failed, FailReason::NotFound)
    );
}

#[test]
fn grab_without_any_position_is_unknown_target() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    let grab = cmd(
        1,
        Action::Grab {
            object: ObjectId(11),
            class: cls("apple"),
        },
    );
    assert_eq!(
        rig.run(grab, 10),
        (ActionStatus::Failed, FailReason::UnknownTarget)
    );
}

#[test]
fn grab_held_by_other_fails() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    let mut o = FakeObject::new(12, "banana", 3.0, 1.0);
    o.held_by_other = true;
    rig.hal.objects.push(o);
    let grab = cmd(
        1,
        Action::Grab {
            object: ObjectId(12),
            class: cls("banana"),
        },
    )
    .with_hint(0, 3.0, 1.0);
    assert_eq!(
        rig.run(grab, 200),
        (ActionStatus::Failed, FailReason::HeldByOther)
    );
}

#[test]
fn grab_with_full_hands_fails() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    rig.hal.held = [20, 21];
    let grab = cmd(
        1,
        Action::Grab {
            object: ObjectId(10),
            class: cls("apple"),
        },
    )
    .with_hint(0, 2.0, 1.0);
    assert_eq!(
        rig.run(grab, 10),
        (ActionStatus::Failed, FailReason::HandsFull)
    );
}

#[test]
fn check_opens_the_fridge_and_sees_inside() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    let mut o = FakeObject::new(13, "juice", 9.0, 3.3);
    o.inside = FRIDGE;
    rig.hal.objects.push(o);
    let check = cmd(
        1,
        Action::Check {
            object: ObjectId(FRIDGE),
            class: cls("fridge"),
        },
    );
    assert_eq!(
        rig.run(check, 600),
        (ActionStatus::Succeeded, FailReason::None)
    );
    assert!(rig.hal.open.contains(&FRIDGE));
    assert!(
        rig.agent.sightings().get(13).is_some(),
        "contents seen after opening"
    );
}

#[test]
fn check_refused_reports_the_reason() {
    let mut rig = Rig::new(&two_room_brief(), 7.0, 2.0);
    rig.hal.refuse = Some((SkillKind::Open, SkillResult::WrongTarget));
    let check = cmd(
        1,
        Action::Check {
            object: ObjectId(FRIDGE),
            class: cls("fridge"),
        },
    );
    assert_eq!(
        rig.run(check, 300),
        (ActionStatus::Failed, FailReason::SkillRejected)
    );
}

#[test]
fn putin_then_transport_unloads_container_contents() {
    let mut rig = Rig::new(&two_room_brief(), 3.0, 1.5);
    rig.hal
        .objects
        .push(FakeObject::new(14, "wicker_basket", 3.5, 1.5));
    rig.hal.objects.push(FakeObject::new(15, "pen", 3.0, 1.0));
    let g1 = cmd(
        1,
        Action::Grab {
            object: ObjectId(14),
            class: cls("wicker_basket"),
        },
    );
    assert_eq!(rig.run(g1, 100).0, ActionStatus::Succeeded);
    let g2 = cmd(
        2,
        Action::Grab {
            object: ObjectId(15),
            class: cls("pen"),
        },
    );
    assert_eq!(rig.run(g2, 100).0, ActionStatus::Succeeded);
    let putin = cmd(
        3,
        Action::PutIn {
            object: ObjectId(14),
            class: cls("wicker_basket"),
        },
    );
    assert_eq!(
        rig.run(putin, 50),
        (ActionStatus::Succeeded, FailReason::None)
    );
    assert!(rig.hal.carried.contains(&15));
    // PutIn again with the other hand empty: nothing to put.
    let again = cmd(
        4,
        Action::PutIn {
            object: ObjectId(14),
            class: cls("wicker_basket"),
        },
    );
    assert_eq!(
        rig.run(again, 10),
        (ActionStatus::Failed, FailReason::NothingHeld)
    );
    let tr = cmd(
        5,
        Action::Transport {
            object: ObjectId(TABLE),
            class: cls("dinnertable"),
        },
    );
    assert_eq!(
        rig.run(tr, 600),
        (ActionStatus::Succeeded, FailReason::None)
    );
    assert_eq!(rig.hal.carried, [u16::MAX; 3]);
    assert!(rig.hal.held.contains(&14), "the container stays in hand");
}

#[test]
fn put_into_closed_fridge_opens_it_first() {
    let mut rig = Rig::new(&two_room_brief(), 7.5, 2.0);
    rig.hal.objects.push(FakeObject::new(16, "apple", 7.6, 2.0));
    let g = cmd(
        1,
        Action::Grab {
            object: ObjectId(16),
            class: cls("apple"),
        },
    );
    assert_eq!(rig.run(g, 100).0, ActionStatus::Succeeded);
    let put = cmd(
        2,
        Action::Put {
            object: ObjectId(FRIDGE),
            class: cls("fridge"),
        },
    );
    assert_eq!(
        rig.run(put, 400),
        (ActionStatus::Succeeded, FailReason::None)
    );
    assert_eq!(
        rig.hal.objects.iter().find(|o| o.id == 16).unwrap().inside,
        FRIDGE
    );
}

#[test]
fn put_with_nothing_held_fails() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    let put = cmd(
        1,
        Action::Put {
            object: ObjectId(TABLE),
            class: cls("dinnertable"),
        },
    );
    assert_eq!(
        rig.run(put, 10),
        (ActionStatus::Failed, FailReason::NothingHeld)
    );
}

#[test]
fn full_container_fails_container_full() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    rig.hal.held = [14, 15];
    rig.hal.carried = [20, 21, 22];
    let putin = cmd(
        1,
        Action::PutIn {
            object: ObjectId(14),
            class: cls("wicker_basket"),
        },
    );
    assert_eq!(
        rig.run(putin, 10),
        (ActionStatus::Failed, FailReason::ContainerFull)
    );
}

#[test]
fn wait_holds_still_then_succeeds() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    let t0 = rig.tick;
    assert_eq!(
        rig.run(cmd(1, Action::Wait), 100),
        (ActionStatus::Succeeded, FailReason::None)
    );
    let frames = rig.tick - t0;
    assert!(
        (WAIT_FRAMES as u64..=WAIT_FRAMES as u64 + 2).contains(&frames),
        "{frames}"
    );
    assert_eq!(rig.hal.distance, 0.0);
}

#[test]
fn replan_never_runs() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    assert_eq!(
        rig.run(cmd(1, Action::Replan), 5),
        (ActionStatus::Failed, FailReason::UnknownTarget)
    );
}

#[test]
fn unreachable_room_fails_fast() {
    let mut rig = Rig::new(&closed_wall_brief(), 1.0, 1.0);
    let ex = cmd(
        1,
        Action::Explore {
            room: RoomId(1),
            kind: RoomKind::Livingroom,
        },
    );
    assert_eq!(
        rig.run(ex, 5),
        (ActionStatus::Failed, FailReason::Unreachable)
    );
}

#[test]
fn jammed_base_fails_stuck() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    rig.hal.jammed = true;
    let ex = cmd(
        1,
        Action::Explore {
            room: RoomId(1),
            kind: RoomKind::Livingroom,
        },
    );
    let (s, r) = rig.run(ex, 500);
    assert_eq!((s, r), (ActionStatus::Failed, FailReason::Stuck));
    assert!(rig.agent.executor().replans() >= 3);
}

#[test]
fn timeout_bounds_every_action() {
    let brief = two_room_brief();
    let mut config = AgentConfig::default();
    config.exec.explore_budget_frames = 10;
    let mut rig = Rig::new(&brief, 1.0, 1.0);
    rig.agent = Agent::new(RobotId(0), &brief, config).unwrap();
    let ex = cmd(
        1,
        Action::Explore {
            room: RoomId(1),
            kind: RoomKind::Livingroom,
        },
    );
    assert_eq!(
        rig.run(ex, 100),
        (ActionStatus::Failed, FailReason::Timeout)
    );
}

#[test]
fn preemption_and_stale_commands() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    rig.tick(Some(&cmd(
        5,
        Action::Explore {
            room: RoomId(1),
            kind: RoomKind::Livingroom,
        },
    )));
    for _ in 0..5 {
        rig.tick(None);
    }
    assert_eq!(rig.agent.executor().status(), ActionStatus::Running);
    // Stale and duplicate commands are ignored and counted.
    assert_eq!(
        rig.agent.offer_command(&cmd(5, Action::Wait)),
        Verdict::Stale
    );
    assert_eq!(
        rig.agent.offer_command(&cmd(3, Action::Wait)),
        Verdict::Stale
    );
    assert_eq!(rig.agent.counters().commands_stale, 2);
    assert!(matches!(
        rig.agent.executor().action(),
        Some(Action::Explore { .. })
    ));
    // A command for another robot is invalid.
    let mut other = cmd(9, Action::Wait);
    other.robot = 1;
    assert_eq!(rig.agent.offer_command(&other), Verdict::Invalid);
    // A newer one pre-empts cleanly: the next motor command already holds still.
    rig.tick(Some(&cmd(6, Action::Wait)));
    let r = rig.reports.last().unwrap();
    assert_eq!(
        (r.command_seq, r.status().unwrap()),
        (6, ActionStatus::Running)
    );
    assert!(r.flags & report_flags::STATUS != 0);
    let before = rig.hal.distance;
    rig.tick(None);
    assert_eq!(rig.hal.distance, before);
}

#[test]
fn invalid_frame_is_dropped_and_counted() {
    let brief = two_room_brief();
    let mut agent = Agent::new(RobotId(0), &brief, AgentConfig::default()).unwrap();
    let mut hal = FakeHal::new(&brief, 0, 1.0, 1.0);
    let mut f = hal.frame(1);
    f.pose.x = f32::NAN;
    let (motor, report) = agent.on_frame(&f, None);
    assert_eq!(motor.mode, MotionMode::Stop as u8);
    assert_eq!(motor.header.tick, 1);
    assert_eq!(agent.counters().frames_invalid, 1);
    assert!(report.pose.x.is_finite());
    let mut f = hal.frame(2);
    f.header.schema_version = 77;
    agent.on_frame(&f, None);
    let mut f = hal.frame(3);
    f.robot = 1;
    agent.on_frame(&f, None);
    assert_eq!(agent.counters().frames_invalid, 3);
    assert_eq!(agent.counters().frames, 0);
}

#[test]
fn idle_reports_are_heartbeats() {
    let mut rig = Rig::new(&two_room_brief(), 1.0, 1.0);
    for _ in 0..3 {
        rig.tick(None);
    }
    let r = rig.reports.last().unwrap();
    assert_eq!(r.flags, report_flags::HEARTBEAT);
    assert_eq!(r.status().unwrap(), ActionStatus::Idle);
    assert!(rig.agent.needs_command());
}

#[test]
fn tick_marks_arm_the_lockstep_barrier_and_only_ever_advance() {
    let brief = two_room_brief();
    let mut agent = Agent::new(RobotId(0), &brief, AgentConfig::default()).unwrap();
    // no mark yet (a scripted driver, an older coordinator): never held
    assert!(agent.coordinator_done(5));
    let mark = |m: u64| {
        ActionCommand::heartbeat(Header::new(u32::MAX, 1, 0), 0, 0, false).with_done_below(m)
    };
    assert_eq!(
        agent.offer_command(&mark(3)),
        Verdict::Stale,
        "a mark is no action"
    );
    assert!(agent.coordinator_done(3) && !agent.coordinator_done(4));
    // a restarted coordinator starts its marks at 0: the newest one holds
    agent.offer_command(&mark(0));
    assert!(agent.coordinator_done(3));
    agent.offer_command(&mark(7));
    assert!(agent.coordinator_done(7) && !agent.coordinator_done(8));
    // a plain heartbeat says nothing about ticks
    let plain = ActionCommand::heartbeat(Header::new(u32::MAX, 2, 99), 0, 0, false);
    assert_eq!(plain.done_below(), None);
    agent.offer_command(&plain);
    assert!(!agent.coordinator_done(8));
    assert!(agent.needs_command(), "marks never start an action");
}
