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
    let report = AgentReport {
        header: hdr(),
        room: u8::MAX,
        explored_room: u8::MAX,
        held: [u16::MAX; 2],
        carried: [u16::MAX; MAX_CARRIED],
        explored: 0b11_1111,
        ..AgentReport::default()
    };
    report.validate(&l).unwrap();
    // a room past the brief's six
    let past = AgentReport {
        explored: 1 << 6,
        ..report
    };
    assert_eq!(
        past.validate(&l),
        Err(crate::WireError::UnknownId {
            field: "explored",
            id: 1 << 6
        })
    );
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

/// Every message through the allocation-free codec path a firmware uses
/// (`encode_into` / `decode` on fixed buffers, and the COBS framing of the
/// bridge link): what goes in comes back bit for bit.
mod fixed_buffer_codec {
    use super::*;
    use proptest::prelude::*;

    /// Encodes into a stack buffer, plain and COBS, and decodes both back.
    fn both_ways<T>(value: &T) -> (T, T)
    where
        T: serde::Serialize + serde::de::DeserializeOwned,
    {
        let mut buf = [0u8; crate::MAX_MESSAGE_BYTES + 64];
        let n = codec::encode_into(value, &mut buf).unwrap().len();
        let plain = codec::decode::<T>(&buf[..n]).unwrap();
        let mut cobs = [0u8; crate::MAX_MESSAGE_BYTES + 128];
        let frame = codec::encode_cobs_into(value, &mut cobs).unwrap();
        assert_eq!(frame.last(), Some(&0), "COBS frame ends in its terminator");
        assert!(
            !frame[..frame.len() - 1].contains(&0),
            "no zero inside a frame"
        );
        let framed = codec::decode_cobs::<T>(frame).unwrap();
        (plain, framed)
    }

    fn header(seq: u64, tick: u64, stamp: u64) -> Header {
        Header::stamped(3, seq, tick, stamp)
    }

    proptest! {
        #[test]
        fn every_message_round_trips(
            seq in any::<u64>(), tick in any::<u64>(), stamp in any::<u64>(),
            f in any::<f32>(), tag in any::<u8>(), id in any::<u16>(),
            n in 0usize..=crate::MAX_SEEN,
        ) {
            let h = header(seq, tick, stamp);
            let seen = SeenObject { id, x: f, ..SeenObject::default() };

            let mut frame = SensorFrame { header: h, robot: tag, ..SensorFrame::default() };
            frame.pose.x = f;
            for _ in 0..n { frame.visible.push(seen).unwrap(); }
            let (a, b) = both_ways(&frame);
            prop_assert_eq!(codec::encode::<SensorFrame>(&a).unwrap(), codec::encode(&frame).unwrap());
            prop_assert_eq!(codec::encode::<SensorFrame>(&b).unwrap(), codec::encode(&frame).unwrap());

            let mut report = AgentReport { header: h, ..AgentReport::default() };
            for _ in 0..n { report.sightings.push(seen).unwrap(); }
            let (a, b) = both_ways(&report);
            prop_assert_eq!(codec::encode::<AgentReport>(&a).unwrap(), codec::encode(&report).unwrap());
            prop_assert_eq!(codec::encode::<AgentReport>(&b).unwrap(), codec::encode(&report).unwrap());

            let motor = MotorCommand { header: h, robot: tag, vx: f, wz: f, ..MotorCommand::default() };
            let (a, b) = both_ways(&motor);
            prop_assert_eq!((a.vx.to_bits(), a.header), (motor.vx.to_bits(), motor.header));
            prop_assert_eq!((b.wz.to_bits(), b.robot), (motor.wz.to_bits(), motor.robot));

            let action = ActionCommand { header: h, kind: tag, target: id, ..ActionCommand::default() };
            let (a, b) = both_ways(&action);
            prop_assert_eq!(a, action);
            prop_assert_eq!(b, action);

            let mut status = EpisodeStatus { header: h, satisfied: id, total: id, ..EpisodeStatus::default() };
            status.distance_m[0] = f;
            let (a, b) = both_ways(&status);
            prop_assert_eq!(a.distance_m[0].to_bits(), f.to_bits());
            prop_assert_eq!((b.header, b.satisfied), (h, id));

            let stop = OperatorStop { header: h, engaged: tag, reason_len: tag, ..OperatorStop::default() };
            let (a, b) = both_ways(&stop);
            prop_assert_eq!((a.header, a.engaged, a.reason), (h, tag, stop.reason));
            prop_assert_eq!((b.reason_len, b.reason), (tag, stop.reason));

            let mut brief = TaskBrief { header: h, robots: tag, objects: id, seed: seq, ..TaskBrief::default() };
            for _ in 0..n.min(crate::MAX_ROOMS) { brief.rooms.push(RoomInfo::default()).unwrap(); }
            for _ in 0..n.min(crate::MAX_GOALS) { brief.goals.push(GoalInfo::default()).unwrap(); }
            for _ in 0..n { brief.furniture.push(FurnitureInfo::default()).unwrap(); }
            let (a, b) = both_ways(&brief);
            prop_assert_eq!(a, brief.clone());
            prop_assert_eq!(b, brief);
        }
    }

    #[test]
    fn fixed_buffers_too_small_are_errors_not_panics() {
        let frame = super::frame();
        let mut small = [0u8; 16];
        assert!(codec::encode_into(&frame, &mut small).is_err());
        assert!(codec::encode_cobs_into(&frame, &mut small).is_err());
        let mut junk = [7u8, 1, 2, 0];
        assert!(codec::decode_cobs::<SensorFrame>(&mut junk).is_err());
    }
}
