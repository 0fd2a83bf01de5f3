use super::*;
use crate::action::Action;
use crate::header::Header;
use crate::ids::{ClassId, ObjectId};
use crate::validate::{Limits, Validate, WireError};
use crate::{MAX_CARRIED, codec};
use core::mem::{align_of, size_of};
use iceoryx2_bb_container::vector::Vector;

fn hdr() -> Header {
    Header::new(0, 1, 7)
}

fn limits() -> Limits {
    Limits {
        robots: 2,
        objects: 100,
        rooms: 6,
    }
}

fn frame() -> SensorFrame {
    let mut f = SensorFrame {
        header: hdr(),
        robot: 1,
        room: 2,
        skill_result: SkillResult::Ok as u8,
        held: [3, u16::MAX],
        carried: [u16::MAX; MAX_CARRIED],
        ..SensorFrame::default()
    };
    f.visible
        .push(SeenObject {
            id: 4,
            class: 3,
            room: 2,
            ..SeenObject::default()
        })
        .unwrap();
    f
}

#[test]
fn sizes_and_layouts_are_fixed() {
    // These numbers are part of the wire contract: a change here needs a
    // SCHEMA_VERSION bump.
    assert_eq!(size_of::<Header>(), 32);
    assert_eq!(size_of::<Pose>(), 16);
    assert_eq!(size_of::<SeenObject>(), 24);
    assert_eq!(size_of::<SkillRequest>(), 12);
    assert_eq!(size_of::<MotorCommand>(), 64);
    assert_eq!(size_of::<ActionCommand>(), 56);
    assert_eq!(size_of::<SensorFrame>(), 1240);
    assert_eq!(size_of::<OperatorStop>(), 72);
    assert_eq!(size_of::<AgentReport>(), 1240);
    assert_eq!(size_of::<EpisodeStatus>(), 32 + 16 + 4 * crate::MAX_ROBOTS);
    assert!(size_of::<TaskBrief>() <= crate::MAX_MESSAGE_BYTES);
    assert_eq!(align_of::<SensorFrame>(), 8);
}

#[test]
fn type_names_are_versioned() {
    use iceoryx2::prelude::ZeroCopySend;
    #[allow(unsafe_code)]
    let names = unsafe {
        [
            SensorFrame::type_name(),
            MotorCommand::type_name(),
            ActionCommand::type_name(),
            AgentReport::type_name(),
            EpisodeStatus::type_name(),
            TaskBrief::type_name(),
            OperatorStop::type_name(),
        ]
    };
    for n in names {
        let version = n.rsplit_once("/v").map(|(_, v)| v.parse::<u32>());
        assert!(
            n.starts_with("elhplan::") && matches!(version, Some(Ok(v)) if v >= 1),
            "{n}"
        );
    }
}

#[test]
fn valid_messages_pass() {
    let l = limits();
    frame().validate(&l).unwrap();
    let cmd = MotorCommand {
        header: hdr(),
        robot: 1,
        mode: MotionMode::Velocity as u8,
        vx: crate::physical::ROBOT_SPEED_MPS,
        ..MotorCommand::default()
    };
    cmd.validate(&l).unwrap();
    // faster than the robot can drive: implausible, rejected (a foreign
    // writer's 1 m/s once reached the sim, which only clamped it)
    let fast = MotorCommand { vx: 1.0, ..cmd };
    assert_eq!(
        fast.validate(&l),
        Err(crate::WireError::OutOfRange("velocity"))
    );
    let grab = Action::Grab {
        object: ObjectId(4),
        class: ClassId(3),
    };
    ActionCommand::new(hdr(), 0, 1, 1, &grab)
        .validate(&l)
        .unwrap();
    assert_eq!(
        ActionCommand::new(hdr(), 0, 1, 1, &grab).action().unwrap(),
        grab
    );
    AgentReport {
        header: hdr(),
        room: u8::MAX,
        explored_room: u8::MAX,
        held: [u16::MAX; 2],
        carried: [u16::MAX; MAX_CARRIED],
        ..AgentReport::default()
    }
    .validate(&l)
    .unwrap();
    EpisodeStatus {
        header: hdr(),
        total: 3,
        satisfied: 1,
        ..EpisodeStatus::default()
    }
    .validate(&l)
    .unwrap();
}

#[test]
fn rejections_are_typed() {
    let l = limits();
    let mut f = frame();
    f.header.schema_version = 99;
    assert!(matches!(
        f.validate(&l),
        Err(WireError::SchemaVersion { got: 99, .. })
    ));

    let mut f = frame();
    f.pose.x = f32::NAN;
    assert_eq!(f.validate(&l), Err(WireError::NotFinite("pose")));
    let mut f = frame();
    f.pose.yaw = f32::INFINITY;
    assert_eq!(f.validate(&l), Err(WireError::NotFinite("pose")));

    let mut f = frame();
    f.skill_result = 200;
    assert!(matches!(
        f.validate(&l),
        Err(WireError::UnknownTag {
            field: "skill_result",
            ..
        })
    ));

    let mut f = frame();
    f.robot = 5;
    assert!(matches!(
        f.validate(&l),
        Err(WireError::UnknownId { field: "robot", .. })
    ));

    let mut f = frame();
    f.held[0] = 100;
    assert!(matches!(
        f.validate(&l),
        Err(WireError::UnknownId { field: "held", .. })
    ));

    let mut f = frame();
    f.visible
        .push(SeenObject {
            id: 500,
            ..SeenObject::default()
        })
        .unwrap();
    assert!(matches!(
        f.validate(&l),
        Err(WireError::UnknownId {
            field: "seen.id",
            ..
        })
    ));

    let mut f = frame();
    f.visible[0].x = f32::NAN;
    assert!(matches!(f.validate(&l), Err(WireError::NotFinite(_))));

    let mut m = MotorCommand {
        header: hdr(),
        mode: 9,
        ..MotorCommand::default()
    };
    assert!(matches!(
        m.validate(&l),
        Err(WireError::UnknownTag { field: "mode", .. })
    ));
    m.mode = MotionMode::Velocity as u8;
    m.vx = 100.0;
    assert_eq!(m.validate(&l), Err(WireError::OutOfRange("velocity")));
    m.vx = 0.0;
    m.skill.kind = SkillKind::Grasp as u8;
    m.skill.target = u16::MAX;
    assert!(matches!(
        m.validate(&l),
        Err(WireError::UnknownId {
            field: "skill.target",
            ..
        })
    ));
    m.skill.kind = 77;
    assert!(matches!(m.validate(&l), Err(WireError::UnknownTag { .. })));

    let mut a = ActionCommand::new(
        hdr(),
        0,
        1,
        1,
        &Action::Grab {
            object: ObjectId(4),
            class: ClassId(3),
        },
    );
    a.kind = 42;
    assert!(matches!(
        a.validate(&l),
        Err(WireError::UnknownTag { field: "kind", .. })
    ));
    a.kind = 2;
    a.target = 300;
    assert!(matches!(
        a.validate(&l),
        Err(WireError::UnknownId {
            field: "target",
            ..
        })
    ));

    let r = AgentReport {
        header: hdr(),
        status: 9,
        ..AgentReport::default()
    };
    assert!(matches!(
        r.validate(&l),
        Err(WireError::UnknownTag {
            field: "status",
            ..
        })
    ));

    let s = EpisodeStatus {
        header: hdr(),
        total: 1,
        satisfied: 2,
        ..EpisodeStatus::default()
    };
    assert_eq!(s.validate(&l), Err(WireError::OutOfRange("satisfied")));
}

#[test]
fn brief_rejects_broken_plans() {
    let mut b = TaskBrief {
        header: hdr(),
        robots: 2,
        objects: 10,
        horizon: 100,
        ..TaskBrief::default()
    };
    b.rooms
        .push(RoomInfo {
            id: 0,
            kind: 3,
            max_x: 5.0,
            max_y: 4.0,
            ..RoomInfo::default()
        })
        .unwrap();
    b.validate(&Limits::MAX).unwrap();
    assert_eq!(b.limits().rooms, 1);
    let mut bad = b.clone();
    bad.rooms[0].kind = 40;
    assert!(bad.validate(&Limits::MAX).is_err());
    let mut bad = b.clone();
    bad.rooms[0].max_x = -1.0;
    assert_eq!(
        bad.validate(&Limits::MAX),
        Err(WireError::OutOfRange("rooms.bounds"))
    );
    let mut bad = b.clone();
    bad.goals
        .push(GoalInfo {
            relation: 5,
            ..GoalInfo::default()
        })
        .unwrap();
    assert!(bad.validate(&Limits::MAX).is_err());
    let mut bad = b;
    bad.robots = 0;
    assert_eq!(
        bad.validate(&Limits::MAX),
        Err(WireError::OutOfRange("robots"))
    );
}

#[test]
fn postcard_round_trips() {
    let f = frame();
    let bytes = codec::encode(&f).unwrap();
    assert_eq!(codec::decode::<SensorFrame>(&bytes).unwrap(), f);
    let fixed = codec::encode_fixed::<_, 2048>(&f).unwrap();
    assert_eq!(fixed.as_slice(), bytes.as_slice());
    let m = MotorCommand {
        header: hdr(),
        vx: 0.5,
        ..MotorCommand::default()
    };
    let mut buf = [0u8; 128];
    let used = codec::encode_into(&m, &mut buf).unwrap().len();
    assert_eq!(codec::decode::<MotorCommand>(&buf[..used]).unwrap(), m);
    assert!(codec::decode::<SensorFrame>(&bytes[..bytes.len() / 2]).is_err());
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn postcard_frame_round_trip(
            x in any::<f32>(), y in any::<f32>(), tick in any::<u64>(),
            ids in proptest::collection::vec(0u16..100, 0..48),
        ) {
            let mut f = frame();
            f.pose.x = x;
            f.pose.y = y;
            f.header.tick = tick;
            f.visible.clear();
            for id in ids {
                f.visible.push(SeenObject { id, ..SeenObject::default() }).unwrap();
            }
            let bytes = codec::encode(&f).unwrap();
            let back: SensorFrame = codec::decode(&bytes).unwrap();
            // NaN != NaN, so compare bit patterns of the floats.
            prop_assert_eq!(back.pose.x.to_bits(), f.pose.x.to_bits());
            prop_assert_eq!(back.visible.len(), f.visible.len());
            prop_assert_eq!(back.header, f.header);
            // validate never panics, whatever the floats are
            let _ = back.validate(&limits());
        }

        #[test]
        fn decode_garbage_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let _ = codec::decode::<SensorFrame>(&bytes);
            let _ = codec::decode::<AgentReport>(&bytes);
            let _ = codec::decode::<MotorCommand>(&bytes);
        }
    }
}
