//! Skills, goals, perception and determinism on the bus-free world API.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use glam::Vec2;
use shared_types::physical::REACH_M;
use shared_types::task::Suite;
use shared_types::{Header, MotionMode, MotorCommand, Relation, SkillKind, SkillResult};
use sim::house::{self, ObjKind};
use sim::world::Place;
use sim::{World, WorldConfig, scripted, suite_tasks};

fn world(suite: Suite, i: usize) -> World {
    let spec = suite_tasks(suite).remove(i);
    World::new(house::build(&spec).unwrap(), WorldConfig::default())
}

/// A free reachable point within reach of `p` (for placing the robot).
fn stand_near(w: &World, p: Vec2, within: f32) -> Vec2 {
    let h = w.house();
    let reach = h.grid.reachable_from(h.robot_starts[0]);
    let room = h.room_at(p, 0.0);
    (0..h.grid.len())
        .filter(|&c| reach[c] && h.grid.point(c).distance(p) <= within)
        .filter(|&c| h.room_at(h.grid.point(c), 0.15) == room)
        .map(|c| h.grid.point(c))
        .min_by(|a, b| a.distance(p).total_cmp(&b.distance(p)))
        .expect("a free cell near the point")
}

fn stand_near_static(w: &World, id: u16) -> Vec2 {
    let h = w.house();
    let fp = h.objects[id as usize].footprint();
    let room = Some(h.objects[id as usize].room);
    let reach = h.grid.reachable_from(h.robot_starts[0]);
    (0..h.grid.len())
        .filter(|&c| reach[c] && fp.distance(h.grid.point(c)) <= REACH_M - 0.2)
        .filter(|&c| h.room_at(h.grid.point(c), 0.15) == room)
        .map(|c| h.grid.point(c))
        .next()
        .expect("a free cell near the furniture")
}

fn first(w: &World, pred: impl Fn(&sim::house::ObjectSpec, &sim::world::ObjState) -> bool) -> u16 {
    w.house()
        .objects
        .iter()
        .zip(w.objects())
        .find(|(s, o)| pred(s, o))
        .map(|(s, _)| s.id)
        .expect("such an object")
}

fn hold(r: u8, t: u64) -> MotorCommand {
    MotorCommand {
        header: Header::new(r as u32, 1, t),
        robot: r,
        ..Default::default()
    }
}

#[test]
fn grasp_and_put_paths() {
    let mut w = world(Suite::Transport, 0);
    let free_target = |w: &World| {
        first(w, |s, o| {
            s.kind == ObjKind::Target && o.place == Place::Free
        })
    };
    let t = free_target(&w);
    let bed = w.house().goals[0].location;
    // unknown object / wrong target
    assert_eq!(
        w.run_skill(0, SkillKind::Grasp, 9999, u16::MAX),
        SkillResult::UnknownObject
    );
    assert_eq!(
        w.run_skill(0, SkillKind::Grasp, bed, u16::MAX),
        SkillResult::WrongTarget
    );
    assert_eq!(
        w.run_skill(0, SkillKind::Open, t, u16::MAX),
        SkillResult::WrongTarget
    );
    // out of reach
    let tp = w.objects()[t as usize].pos.truncate();
    let far = w.house().robot_starts[0];
    if far.distance(tp) > REACH_M {
        assert_eq!(
            w.run_skill(0, SkillKind::Grasp, t, u16::MAX),
            SkillResult::OutOfReach
        );
    }
    // put with nothing held
    assert_eq!(
        w.run_skill(0, SkillKind::PutOn, bed, u16::MAX),
        SkillResult::NotHeld
    );
    // in reach: ok, then held by other for robot 1
    w.teleport_robot(0, stand_near(&w, tp, REACH_M - 0.2));
    w.teleport_robot(1, stand_near(&w, tp, REACH_M - 0.2));
    assert_eq!(
        w.run_skill(0, SkillKind::Grasp, t, u16::MAX),
        SkillResult::Ok
    );
    assert_eq!(
        w.objects()[t as usize].place,
        Place::Held { robot: 0, hand: 0 }
    );
    assert_eq!(
        w.run_skill(1, SkillKind::Grasp, t, u16::MAX),
        SkillResult::HeldByOther
    );
    // put on a far bed: out of reach; put on the bed from near: ok, settles there
    assert_eq!(
        w.run_skill(0, SkillKind::PutOn, bed, u16::MAX),
        SkillResult::OutOfReach
    );
    w.teleport_robot(0, stand_near_static(&w, bed));
    assert_eq!(w.run_skill(0, SkillKind::PutOn, bed, t), SkillResult::Ok);
    assert_eq!(w.objects()[t as usize].place, Place::Free);
    for r in 0..20 {
        w.step(&[hold(0, r), hold(1, r)]);
    }
    assert!(
        w.satisfies(t, Relation::On, bed),
        "object did not stay on the bed"
    );
    assert_eq!(w.status().satisfied, 1);
    assert_eq!(w.objects()[t as usize].on, bed);
    // PutIn on furniture: wrong target
    assert_eq!(
        w.run_skill(0, SkillKind::PutIn, bed, u16::MAX),
        SkillResult::WrongTarget
    );
}

#[test]
fn hands_and_carry_containers() {
    let mut w = world(Suite::Transport, 0);
    let carries: Vec<u16> = w
        .house()
        .objects
        .iter()
        .filter(|o| o.kind == ObjKind::Carry)
        .map(|o| o.id)
        .collect();
    let targets: Vec<u16> = w
        .house()
        .objects
        .iter()
        .filter(|o| o.kind == ObjKind::Target && w.objects()[o.id as usize].place == Place::Free)
        .map(|o| o.id)
        .collect();
    let grab = |w: &mut World, id: u16| {
        let p = w.objects()[id as usize].pos.truncate();
        w.teleport_robot(0, stand_near(w, p, REACH_M - 0.2));
        w.run_skill(0, SkillKind::Grasp, id, u16::MAX)
    };
    assert_eq!(grab(&mut w, carries[0]), SkillResult::Ok);
    // a second carry-container may not be grasped
    assert_eq!(grab(&mut w, carries[1]), SkillResult::WrongTarget);
    assert_eq!(grab(&mut w, targets[0]), SkillResult::Ok);
    // both hands full
    assert_eq!(grab(&mut w, targets[1]), SkillResult::HandsFull);
    // into the held container: wrong target / not held / ok
    assert_eq!(
        w.run_skill(0, SkillKind::PutIntoHeld, targets[0], u16::MAX),
        SkillResult::WrongTarget
    );
    assert_eq!(
        w.run_skill(0, SkillKind::PutIntoHeld, carries[1], u16::MAX),
        SkillResult::NotHeld
    );
    assert_eq!(
        w.run_skill(0, SkillKind::PutIntoHeld, carries[0], targets[1]),
        SkillResult::NotHeld
    );
    assert_eq!(
        w.run_skill(0, SkillKind::PutIntoHeld, carries[0], u16::MAX),
        SkillResult::Ok
    );
    assert_eq!(
        w.objects()[targets[0] as usize].place,
        Place::InCarry(carries[0])
    );
    for &t in &targets[1..3] {
        assert_eq!(grab(&mut w, t), SkillResult::Ok);
        assert_eq!(
            w.run_skill(0, SkillKind::PutIntoHeld, carries[0], t),
            SkillResult::Ok
        );
    }
    assert_eq!(grab(&mut w, targets[3]), SkillResult::Ok);
    assert_eq!(
        w.run_skill(0, SkillKind::PutIntoHeld, carries[0], u16::MAX),
        SkillResult::ContainerFull
    );
    w.refresh_frames();
    let f = &w.frames()[0];
    assert_eq!(f.carried, [targets[0], targets[1], targets[2]]);
    assert!(f.held.contains(&carries[0]) && f.held.contains(&targets[3]));
    // take one out of the container onto the bed; then the container with the rest
    let bed = w.house().goals[0].location;
    w.teleport_robot(0, stand_near_static(&w, bed));
    assert_eq!(
        w.run_skill(0, SkillKind::PutOn, bed, targets[1]),
        SkillResult::Ok
    );
    assert_eq!(
        w.run_skill(0, SkillKind::PutOn, bed, carries[0]),
        SkillResult::Ok
    );
    for t in 0..15 {
        w.step(&[hold(0, t), hold(1, t)]);
    }
    for id in [targets[0], targets[1], targets[2]] {
        assert!(w.satisfies(id, Relation::On, bed), "{id}");
    }
}

#[test]
fn closed_containers_open_and_hide_contents() {
    // household tasks hide some targets in closed containers
    let mut w = (0..10)
        .map(|i| world(Suite::Household, i))
        .find(|w| {
            w.objects()
                .iter()
                .any(|o| matches!(o.place, Place::InClosed(_)))
        })
        .unwrap();
    let t = first(&w, |_, o| matches!(o.place, Place::InClosed(_)));
    let Place::InClosed(c) = w.objects()[t as usize].place else {
        unreachable!()
    };
    let stand = stand_near_static(&w, c);
    w.teleport_robot(0, stand);
    w.step(&[hold(0, 0), hold(1, 0)]);
    let sees = |w: &World, id: u16| w.frames()[0].visible.iter().any(|s| s.id == id);
    assert!(sees(&w, c), "the closed container itself is visible");
    assert!(
        !sees(&w, t),
        "contents of a closed container must not be visible"
    );
    assert_eq!(
        w.run_skill(0, SkillKind::Grasp, t, u16::MAX),
        SkillResult::ContainerClosed
    );
    assert_eq!(
        w.run_skill(0, SkillKind::Open, c, u16::MAX),
        SkillResult::Ok
    );
    w.step(&[hold(0, 1), hold(1, 1)]);
    assert!(
        sees(&w, t),
        "contents of an open container in reach are visible"
    );
    let seen = w.frames()[0].visible.iter().find(|s| s.id == c).unwrap();
    assert_ne!(seen.flags & shared_types::seen_flags::OPEN, 0);
    assert_eq!(
        w.run_skill(0, SkillKind::Grasp, t, u16::MAX),
        SkillResult::Ok
    );
    // put it back in: PutIn needs an open closed container
    assert_eq!(w.run_skill(0, SkillKind::PutIn, c, t), SkillResult::Ok);
    assert!(w.satisfies(t, Relation::Inside, c));
    // far away: open is out of reach
    w.teleport_robot(1, w.house().robot_starts[1]);
    if w.reach_distance(1, c) > REACH_M {
        assert_eq!(
            w.run_skill(1, SkillKind::Open, c, u16::MAX),
            SkillResult::OutOfReach
        );
    }
    // closing does not exist; a closed one rejects PutIn
    let other = first(&w, |s, o| s.kind == ObjKind::Closed && !o.open);
    assert_eq!(
        w.run_skill(0, SkillKind::Grasp, t, u16::MAX),
        SkillResult::Ok
    );
    w.teleport_robot(0, stand_near_static(&w, other));
    assert_eq!(
        w.run_skill(0, SkillKind::PutIn, other, t),
        SkillResult::ContainerClosed
    );
}

#[test]
fn perception_sees_only_its_room_in_line_of_sight() {
    let w = world(Suite::Transport, 0);
    for (r, f) in w.frames().iter().enumerate() {
        let room = w.robots()[r].last_room;
        assert!(f.visible.len() <= shared_types::MAX_SEEN);
        for s in f.visible.iter() {
            let o = &w.objects()[s.id as usize];
            assert!(
                o.room == room || s.inside != u16::MAX,
                "saw into another room"
            );
            assert_ne!(w.house().objects[s.id as usize].kind, ObjKind::Furniture);
            assert!(!matches!(o.place, Place::InClosed(_)));
        }
        // nearest first
        let d: Vec<f32> = f
            .visible
            .iter()
            .map(|s| Vec2::new(s.x, s.y).distance(w.robots()[r].pos))
            .collect();
        assert!(d.windows(2).all(|p| p[0] <= p[1] + 1e-4));
    }
}

#[test]
fn invalid_commands_are_counted_and_held_still() {
    let mut w = world(Suite::Transport, 0);
    let p0 = w.robots()[0].pos;
    let mut bad = hold(0, 0);
    bad.mode = MotionMode::Velocity.tag();
    bad.vx = f32::NAN;
    bad.skill.seq = 7;
    bad.skill.kind = SkillKind::Grasp.tag();
    bad.skill.target = 0;
    w.step(&[bad, hold(1, 0)]);
    assert_eq!(w.stats().invalid_commands, 1);
    assert_eq!(w.robots()[0].pos, p0);
    assert_eq!(w.frames()[0].skill_seq, 7);
    assert_eq!(
        w.frames()[0].skill_result,
        SkillResult::InvalidRequest.tag()
    );
    // speed is clamped to ROBOT_SPEED_MPS
    let mut fast = hold(0, 1);
    fast.mode = MotionMode::Velocity.tag();
    fast.vx = 2.5;
    w.step(&[fast, hold(1, 1)]);
    let moved = w.robots()[0].pos.distance(p0);
    assert!(moved <= 0.1001, "{moved}");
    // a missing command holds the robot still
    w.step(&[]);
    assert_eq!(w.stats().missing_commands, 2);
}

#[test]
fn same_seed_and_commands_give_identical_worlds() {
    let run = || {
        let mut w = world(Suite::Transport, 4);
        let mut team = scripted::ScriptedTeam::new(&w);
        let mut cmds = Vec::new();
        for _ in 0..400 {
            team.commands(&w, &mut cmds);
            w.step(&cmds);
        }
        (w.state_hash(), w.status().satisfied)
    };
    let a = run();
    let b = run();
    assert_eq!(a, b);
    assert_ne!(a.0, world(Suite::Transport, 4).state_hash());
}

#[test]
fn scripted_team_finishes_within_the_horizon() {
    // The suite horizon is calibrated to be tight for planners; the world
    // and skills are checked here, with the old, generous 3000 frames.
    let mut spec = suite_tasks(Suite::Transport).remove(0);
    spec.horizon = 3000;
    let w = World::new(house::build(&spec).unwrap(), WorldConfig::default());
    let w = scripted::run_episode(w);
    let st = *w.status();
    assert_eq!(st.done, 1);
    assert_eq!(st.satisfied, st.total);
    assert!(st.finished_tick < 3000);
    let m = sim::EpisodeMetrics::from_world(&w, 0.0);
    assert_eq!(m.transport_rate, 1.0);
    assert!(m.total_distance_m > 10.0);
    let w = scripted::run_episode(world(Suite::Household, 2));
    assert_eq!(w.status().satisfied, w.status().total);
}

#[test]
fn horizon_ends_the_episode() {
    let mut spec = suite_tasks(Suite::Household).remove(0);
    spec.horizon = 5;
    let mut w = World::new(house::build(&spec).unwrap(), WorldConfig::default());
    for t in 0..5 {
        assert!(!w.done());
        w.step(&[hold(0, t), hold(1, t)]);
    }
    assert!(w.done());
    assert_eq!(w.status().header.tick, 4);
    assert_eq!(w.status().finished_tick, u32::MAX);
}

#[test]
fn svg_is_written() {
    let w = scripted::run_episode(world(Suite::Household, 0));
    let path = std::env::temp_dir().join(format!("sim-test-{}.svg", std::process::id()));
    sim::svg::write_svg(&w, &path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("<svg") && text.contains("polyline"));
    let _ = std::fs::remove_file(&path);
}
