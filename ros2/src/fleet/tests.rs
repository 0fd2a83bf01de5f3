#![allow(clippy::unwrap_used)]

use super::*;
use crate::msgs::{
    Detection3D, Header as RosHeader, ObjectHypothesis, ObjectHypothesisWithPose,
    PoseWithCovariance, Quaternion, Transform, TransformStamped, Vector3,
};
use shared_types::{ClockMode, Limits, Validate};
use std::path::PathBuf;

fn example() -> (Fleet, TaskBrief) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../sites/example/site.json");
    let site = elhplan_site::check(&p).unwrap();
    let brief = site.brief(ClockMode::Realtime, 3000);
    (
        Fleet::new(
            &brief,
            SiteIds::of(&site),
            &site.namespaces(),
            &site.object_starts(),
            1.0,
        ),
        brief,
    )
}

fn odom(frame: &str, x: f64, y: f64, yaw: f64) -> Odometry {
    let mut o = Odometry {
        header: RosHeader {
            frame_id: frame.into(),
            ..RosHeader::default()
        },
        child_frame_id: "robot0/base_link".into(),
        ..Odometry::default()
    };
    o.pose.pose.position = Vector3 { x, y, z: 0.0 };
    o.pose.pose.orientation = Quaternion::from_yaw(yaw);
    o
}

fn tf(child: &str, x: f64, y: f64, yaw: f64) -> TfMessage {
    TfMessage {
        transforms: vec![TransformStamped {
            header: RosHeader {
                frame_id: "map".into(),
                ..RosHeader::default()
            },
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 { x, y, z: 0.0 },
                rotation: Quaternion::from_yaw(yaw),
            },
        }],
    }
}

fn detection(frame: &str, class: &str, x: f64, y: f64) -> Detection3D {
    let mut pose = PoseWithCovariance::default();
    pose.pose.position = Vector3 { x, y, z: 0.8 };
    Detection3D {
        header: RosHeader {
            frame_id: frame.into(),
            ..RosHeader::default()
        },
        results: vec![ObjectHypothesisWithPose {
            hypothesis: ObjectHypothesis {
                class_id: class.into(),
                score: 0.9,
            },
            pose,
        }],
        ..Detection3D::default()
    }
}

#[test]
fn odometry_in_odom_is_placed_in_map_through_tf_and_makes_a_valid_frame() {
    let (mut f, brief) = example();
    let t0 = Instant::now();
    // before map -> odom is known, an odom-frame pose cannot be placed
    f.on_odom(0, &odom("robot0/odom", 0.0, 0.0, 0.0), t0)
        .unwrap();
    assert_eq!(f.hold(0, t0), Some(Hold::NoPose));
    assert!(f.frame(0, 1).is_none());
    // the robot started at (1, 1) facing +y: odom's origin is there
    f.on_tf(&tf("robot0/odom", 1.0, 1.0, std::f64::consts::FRAC_PI_2));
    f.on_odom(0, &odom("robot0/odom", 0.5, 0.0, 0.0), t0)
        .unwrap();
    let p = f.pose(0).unwrap();
    assert!(
        (p.x - 1.0).abs() < 1e-5 && (p.y - 1.5).abs() < 1e-5,
        "{p:?}"
    );
    assert!((p.yaw - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
    assert_eq!(f.hold(0, t0), None);
    let fr = f.frame(0, 1).unwrap();
    assert_eq!(fr.room, 0);
    assert_eq!(fr.validate(&brief.limits()), Ok(()));
    // another robot's odom frame is not this robot's
    assert_eq!(
        f.on_odom(0, &odom("robot1/odom", 0.5, 0.0, 0.0), t0),
        Err(Bad::UnknownFrame)
    );
}

#[test]
fn nan_jumps_and_silence_hold_the_robot() {
    let (mut f, _) = example();
    let t0 = Instant::now();
    f.on_odom(0, &odom("map", 1.0, 1.0, 0.0), t0).unwrap();
    assert_eq!(
        f.on_odom(0, &odom("map", f64::NAN, 1.0, 0.0), t0),
        Err(Bad::NonFinite)
    );
    assert_eq!(f.pose(0).unwrap().x, 1.0);
    // a 10 m jump holds; JUMP_SETTLE agreeing poses there make it the position
    let t1 = t0 + Duration::from_millis(50);
    assert_eq!(
        f.on_odom(0, &odom("map", 7.0, 4.0, 0.0), t1),
        Err(Bad::Jump)
    );
    assert_eq!(f.hold(0, t1), Some(Hold::Jump));
    for _ in 1..JUMP_SETTLE - 1 {
        assert_eq!(
            f.on_odom(0, &odom("map", 7.0, 4.0, 0.0), t1),
            Err(Bad::Jump)
        );
    }
    f.on_odom(0, &odom("map", 7.0, 4.0, 0.0), t1).unwrap();
    assert_eq!(f.hold(0, t1), None);
    assert_eq!(f.counters.jumps, 1);
    // the jump is not distance driven
    assert!(f.distance_m(0) < 1e-6);
    // silence: 1 Hz odometry is stale within a second
    assert_eq!(f.hold(0, t1 + Duration::from_millis(200)), None);
    assert_eq!(f.hold(0, t1 + Duration::from_secs(1)), Some(Hold::Stale));
}

#[test]
fn detections_get_the_site_ids_by_class_and_nearest_known_position() {
    let (mut f, brief) = example();
    let t0 = Instant::now();
    f.on_odom(0, &odom("map", 5.0, 2.0, 0.0), t0).unwrap();
    let apple = f.ids().id("apple-1").unwrap();
    let table = f.ids().id("table-1").unwrap();
    // the apple on the table, seen 0.5 m ahead and 0.6 m left of the robot
    let det = Detection3DArray {
        header: RosHeader::default(),
        detections: vec![
            detection("robot0/base_link", "apple", 0.5, -0.6),
            detection("map", "spaceship", 5.0, 1.0),
            detection("map", "apple", 2.0, 2.0), // the site has one apple
            detection("camera_link", "bread", 1.0, 1.0),
        ],
    };
    assert_eq!(f.on_detections(0, &det), Err(Bad::UnknownFrame));
    assert_eq!(
        (
            f.counters.unknown_class,
            f.counters.extra,
            f.counters.unknown_frame
        ),
        (1, 1, 1)
    );
    let fr = f.frame(0, 1).unwrap();
    assert_eq!(fr.visible.len(), 1);
    let s = fr.visible[0];
    assert_eq!(s.id, apple);
    assert!(
        (s.x - 5.5).abs() < 1e-5 && (s.y - 1.4).abs() < 1e-5,
        "{s:?}"
    );
    assert_eq!(s.on, table);
    assert_eq!(
        s.flags & seen_flags::AT_GOAL,
        0,
        "the goal is bread on table-1, not apples"
    );
    assert_eq!(fr.validate(&brief.limits()), Ok(()));
}

#[test]
fn skill_results_move_objects_into_hands_and_out_of_sight() {
    let (mut f, brief) = example();
    let t0 = Instant::now();
    f.on_odom(0, &odom("map", 5.0, 2.0, 0.0), t0).unwrap();
    let apple = f.ids().id("apple-1").unwrap();
    f.skill_done(
        0,
        1,
        SkillKind::Grasp,
        apple,
        SkillResult::Ok.tag(),
        &["apple-1".into(), String::new()],
    );
    let fr = f.frame(0, 2).unwrap();
    assert_eq!(
        (fr.held, fr.skill_seq, fr.skill_result),
        ([apple, u16::MAX], 1, SkillResult::Ok.tag())
    );
    // robot 1 sees robot 0's apple as held by another
    f.on_odom(1, &odom("map", 5.0, 1.0, 0.0), t0).unwrap();
    let det = Detection3DArray {
        header: RosHeader::default(),
        detections: vec![detection("map", "apple", 5.0, 2.0)],
    };
    f.on_detections(1, &det).unwrap();
    let s = f.frame(1, 2).unwrap().visible[0];
    assert_eq!((s.id, s.room), (apple, u8::MAX));
    assert_ne!(s.flags & seen_flags::HELD_BY_OTHER, 0);
    assert_eq!(f.held_names(0), vec!["apple-1".to_string(), String::new()]);
    assert_eq!(f.frame(1, 2).unwrap().validate(&brief.limits()), Ok(()));
    let _ = Limits::MAX;
}

#[test]
fn a_map_velocity_becomes_a_body_twist() {
    let (fwd, left) = body_velocity(0.0, 0.5, std::f32::consts::FRAC_PI_2);
    assert!((fwd - 0.5).abs() < 1e-6 && left.abs() < 1e-6);
    let (fwd, left) = body_velocity(0.5, 0.0, std::f32::consts::FRAC_PI_2);
    assert!(fwd.abs() < 1e-6 && (left + 0.5).abs() < 1e-6);
}

#[test]
fn bread_seen_on_the_goal_table_is_at_goal() {
    let (mut f, _) = example();
    f.on_odom(0, &odom("map", 5.0, 2.0, 0.0), Instant::now())
        .unwrap();
    let det = Detection3DArray {
        header: RosHeader::default(),
        detections: vec![detection("map", "bread", 5.5, 1.4)],
    };
    f.on_detections(0, &det).unwrap();
    let s = f.frame(0, 1).unwrap().visible[0];
    assert_eq!(s.id, f.ids().id("bread-1").unwrap());
    assert_eq!(s.on, f.ids().id("table-1").unwrap());
    assert_ne!(s.flags & seen_flags::AT_GOAL, 0);
}

/// A pose the robot did not drive to must lie in a room of the site: a
/// first pose outside every room is refused (the robot stays held for want
/// of a pose), and so is a jump that settles outside (held as a jump);
/// one that settles inside is taken.
#[test]
fn a_first_pose_or_a_settled_jump_off_the_map_is_refused_and_holds_the_robot() {
    let (mut f, _) = example();
    let t0 = Instant::now();
    assert_eq!(
        f.on_odom(0, &odom("map", 40.0, 40.0, 0.0), t0),
        Err(Bad::OffMap)
    );
    assert_eq!(f.hold(0, t0), Some(Hold::NoPose));
    f.on_odom(0, &odom("map", 1.0, 1.0, 0.0), t0).unwrap();
    let t1 = t0 + Duration::from_millis(50);
    let mut last = Ok(());
    for _ in 0..JUMP_SETTLE * 3 {
        last = f.on_odom(0, &odom("map", 40.0, 40.0, 0.0), t1);
        assert!(last.is_err());
        assert_eq!(f.hold(0, t1), Some(Hold::Jump));
    }
    assert!(matches!(last, Err(Bad::Jump | Bad::OffMap)));
    assert!(f.counters.off_map >= 3, "{:?}", f.counters);
    assert_eq!(f.pose(0).unwrap().x, 1.0, "the off-map pose was not taken");
    // settling in a room is a re-localisation
    for _ in 0..JUMP_SETTLE {
        let _ = f.on_odom(0, &odom("map", 7.0, 4.0, 0.0), t1);
    }
    assert_eq!(f.hold(0, t1), None);
    assert_eq!(f.pose(0).unwrap().x, 7.0);
}
