//! Generator invariants, suite files, and task-file rejection.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use shared_types::catalog::role;
use shared_types::physical::REACH_M;
use shared_types::task::Suite;
use sim::TaskError;
use sim::house::{self, ObjKind, Start};
use sim::suite::{self, parse_task, suite_tasks, task_file_name, task_json};

fn all_tasks() -> Vec<shared_types::task::TaskSpec> {
    let mut v = suite_tasks(Suite::Transport);
    v.extend(suite_tasks(Suite::Household));
    v
}

#[test]
fn suites_have_the_promised_shape() {
    let t = suite_tasks(Suite::Transport);
    assert_eq!(t.len(), 24);
    let h = suite_tasks(Suite::Household);
    assert_eq!(h.len(), 10);
    for spec in &t {
        assert_eq!(spec.goal_units(), 10, "{}", spec.name);
        assert!(spec.goal.iter().all(|g| g.location == "bed"));
        assert!([2, 5].contains(&spec.carry_containers.len()));
        assert_eq!(spec.horizon, suite::TRANSPORT_HORIZON);
    }
    for spec in &h {
        assert!((3..=5).contains(&spec.goal.len()), "{}", spec.name);
        assert!(spec.goal_units() <= 5, "{}", spec.name);
    }
}

#[test]
fn houses_respect_every_invariant() {
    for spec in all_tasks() {
        check_house(&spec);
    }
}

#[test]
fn variety_houses_respect_every_invariant() {
    // The first 40 in full (reachability of every object from every start);
    // the files test builds all of them.
    let tasks = suite::variety_tasks();
    for spec in tasks.iter().take(40) {
        check_house(spec);
    }
    for fam in 0..2u8 {
        assert!(tasks.iter().any(|t| t.house.family == fam));
    }
    let rooms: Vec<usize> = tasks
        .iter()
        .map(|t| t.house.rooms.as_ref().map_or(0, Vec::len))
        .collect();
    for n in 4..=8 {
        assert!(rooms.contains(&n), "no variety house with {n} rooms");
    }
    assert!(rooms.iter().all(|n| (4..=8).contains(n)));
    let household = tasks.iter().filter(|t| t.suite == Suite::Household).count();
    assert!((15..=35).contains(&household), "{household}");
    for want in [2usize, 5] {
        assert!(
            tasks
                .iter()
                .any(|t| t.suite == Suite::Transport && t.carry_containers.len() == want)
        );
    }
}

#[test]
fn variety_files_equal_generator_output() {
    // The generated suites (variety, unseen): files equal the generator, and
    // each one loads (which validates it and builds its house).
    for (dir, tasks) in [
        (suite::variety_dir(), suite::variety_tasks()),
        (suite::unseen_dir(), suite::unseen_tasks()),
    ] {
        assert_committed_files_equal(&dir, &tasks);
    }
}

/// The files in `dir` are exactly `tasks`' (names and text), and each one
/// loads (which validates it and builds its house) back into its task.
fn assert_committed_files_equal(dir: &std::path::Path, tasks: &[shared_types::task::TaskSpec]) {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    files.sort();
    let mut names: Vec<String> = tasks.iter().map(task_file_name).collect();
    names.sort();
    assert_eq!(
        files, names,
        "regenerate with elhplan-sim --write-suites sim/suites"
    );
    for t in tasks {
        let path = dir.join(task_file_name(t));
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, task_json(t), "{} differs from the generator", t.name);
        let loaded = suite::load_task(&path).unwrap_or_else(|e| panic!("{}: {e}", t.name));
        assert_eq!(&loaded, t);
    }
}

#[test]
fn unseen_suite_is_broader_than_variety() {
    use shared_types::task::RelationSpec;
    use std::collections::BTreeSet;
    let tasks = suite::unseen_tasks();
    assert_eq!(tasks.len(), suite::UNSEEN_TASKS);
    // seeds of its own
    let mut seeds: Vec<u64> = all_tasks().iter().map(|t| t.house.seed).collect();
    seeds.extend(suite::variety_tasks().iter().map(|t| t.house.seed));
    for t in &tasks {
        assert!(!seeds.contains(&t.house.seed), "{}: seed shared", t.name);
    }
    let names: BTreeSet<&str> = tasks.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names.len(), tasks.len(), "names repeat");
    let rooms: BTreeSet<usize> = tasks
        .iter()
        .map(|t| t.house.rooms.as_ref().map_or(0, Vec::len))
        .collect();
    assert_eq!(rooms, suite::unseen::UNSEEN_ROOMS.collect());
    let robots: BTreeSet<u8> = tasks.iter().map(|t| t.robots).collect();
    assert_eq!(robots, suite::unseen::UNSEEN_ROBOTS.collect());
    let families: BTreeSet<u8> = tasks.iter().map(|t| t.house.family).collect();
    assert_eq!(families, [0, 1].into());
    let transport: Vec<_> = tasks
        .iter()
        .filter(|t| t.suite == Suite::Transport)
        .collect();
    let household: Vec<_> = tasks
        .iter()
        .filter(|t| t.suite == Suite::Household)
        .collect();
    assert_eq!(transport.len(), 24);
    assert_eq!(household.len(), 24);
    for t in &transport {
        assert_eq!(t.horizon, suite::TRANSPORT_HORIZON, "{}", t.name);
        assert!(
            suite::unseen::UNSEEN_TARGETS.contains(&(t.goal_units() as u16)),
            "{}: {} targets",
            t.name,
            t.goal_units()
        );
    }
    for t in &household {
        assert_eq!(t.horizon, suite::HOUSEHOLD_HORIZON, "{}", t.name);
        assert!(t.inside_closed > 0.0, "{}", t.name);
    }
    let carries: BTreeSet<usize> = tasks.iter().map(|t| t.carry_containers.len()).collect();
    assert_eq!(carries, suite::unseen::UNSEEN_CARRY.collect());
    let targets: BTreeSet<u32> = transport.iter().map(|t| t.goal_units()).collect();
    assert!(targets.len() >= 6, "target counts {targets:?}");
    // both relations in transport, locations beyond the usual ones
    for rel in [RelationSpec::On, RelationSpec::Inside] {
        assert!(
            transport
                .iter()
                .any(|t| t.goal.iter().any(|g| g.relation == rel)),
            "no transport goal {rel:?}"
        );
    }
    let locations: BTreeSet<&str> = tasks
        .iter()
        .flat_map(|t| t.goal.iter().map(|g| g.location.as_str()))
        .collect();
    assert!(locations.len() >= 12, "locations {locations:?}");
    // food, stuff and mixed goals; two-location goals
    for what in ["-food-", "-stuff-", "-mixed-", "-tidy-", "-clustered"] {
        assert!(
            tasks.iter().any(|t| t.name.contains(what)),
            "no {what} task"
        );
    }
    assert!(tasks.iter().any(|t| {
        let l: BTreeSet<&str> = t.goal.iter().map(|g| g.location.as_str()).collect();
        l.len() == 2
    }));
    // every built-in household goal once at least
    for h in suite_tasks(Suite::Household) {
        assert!(
            household.iter().any(|t| t.goal == h.goal),
            "{} goal missing",
            h.name
        );
    }
    assert!(
        tasks
            .iter()
            .any(|t| t.inside_closed > 0.0 && t.suite == Suite::Transport)
    );
    assert!(tasks.iter().any(|t| !t.distractors.is_empty()));
    assert!(tasks.iter().any(|t| {
        let r = t.house.rooms.as_ref().unwrap();
        (1..r.len()).any(|i| r[..i].contains(&r[i]))
    }));
    // no goal overloads its location (the generator's budgets)
    for t in &tasks {
        let mut by_loc: std::collections::BTreeMap<&str, u16> = Default::default();
        for g in &t.goal {
            let w = match g.relation {
                RelationSpec::On => suite::unseen::weight(&g.class),
                RelationSpec::Inside => 1,
            };
            *by_loc.entry(&g.location).or_default() += w * g.count;
        }
        for (loc, load) in by_loc {
            let rel = t.goal.iter().find(|g| g.location == loc).unwrap().relation;
            let mut load = load;
            if rel == RelationSpec::On {
                load += t
                    .carry_containers
                    .iter()
                    .map(|c| suite::unseen::weight(c))
                    .sum::<u16>();
                if t.suite == Suite::Household {
                    load += t
                        .distractors
                        .iter()
                        .map(|c| suite::unseen::weight(c))
                        .sum::<u16>();
                }
            }
            let budget = suite::unseen::location_budget(loc, rel, t.suite);
            assert!(load <= budget, "{}: {loc} load {load} > {budget}", t.name);
        }
    }
}

/// Every unseen task loads from its committed file (which builds its house),
/// has every invariant of the built-in houses (every room and every object
/// reachable from every robot start, nothing in a wall, a valid brief), has
/// enough objects of every goal class, and every goal can be met: one robot,
/// set down within reach of each goal object in turn (after opening its
/// container), grasps it and puts it on or in its location, and after the
/// world settles every goal unit counts. (Set down rather than driven: the
/// scripted team's path following, which stops a few centimetres short of a
/// waypoint, can leave it in a doorway and it then retries for ever; that
/// says nothing about the task.)
#[test]
fn every_unseen_task_loads_and_is_reachable() {
    use shared_types::physical::ROOM_INSET_M;
    use shared_types::{Relation, SkillKind, SkillResult};
    use sim::world::Place;
    let dir = suite::unseen_dir();
    for t in suite::unseen_tasks() {
        let name = &t.name;
        let loaded = suite::load_task(&dir.join(task_file_name(&t)))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(loaded, t);
        check_house(&t);
        let h = house::build(&t).unwrap();
        assert_eq!(h.rooms.len(), t.house.rooms.as_ref().unwrap().len());
        let mut w = sim::World::new(h, sim::WorldConfig::default());
        let reach = {
            let h = w.house();
            h.grid.reachable_from(h.robot_starts[0])
        };
        // A reachable cell well inside `room` within reach of `near`.
        let stand = |w: &sim::World, room: u8, dist: &dyn Fn(glam::Vec2) -> f32| {
            let h = w.house();
            (0..h.grid.len())
                .map(|c| h.grid.point(c))
                .zip(&reach)
                .filter(|(p, r)| **r && dist(*p) <= REACH_M - 0.2)
                .map(|(p, _)| p)
                .find(|p| h.room_at(*p, ROOM_INSET_M + 0.05) == Some(room))
                .unwrap_or_else(|| panic!("{name}: no spot in room {room}"))
        };
        let goals = w.house().goals.clone();
        let mut used = vec![false; w.house().objects.len()];
        for g in &goals {
            let mut done = 0;
            let objects: Vec<u16> = w
                .house()
                .objects
                .iter()
                .filter(|o| o.kind == ObjKind::Target && o.class == g.class)
                .map(|o| o.id)
                .collect();
            for id in objects {
                if done == g.count || used[id as usize] {
                    continue;
                }
                used[id as usize] = true;
                done += 1;
                if w.satisfies(id, g.relation, g.location) {
                    continue;
                }
                let o = w.house().objects[id as usize];
                if let Place::InClosed(c) = w.objects()[id as usize].place {
                    let fp = w.house().objects[c as usize].footprint();
                    let p = stand(&w, o.room, &|p| fp.distance(p));
                    w.teleport_robot(0, p);
                    assert_eq!(
                        w.run_skill(0, SkillKind::Open, c, u16::MAX),
                        SkillResult::Ok
                    );
                    w.teleport_robot(0, p);
                } else {
                    let at = w.objects()[id as usize].pos.truncate();
                    let p = stand(&w, o.room, &|p| p.distance(at));
                    w.teleport_robot(0, p);
                }
                let r = w.run_skill(0, SkillKind::Grasp, id, u16::MAX);
                assert_eq!(r, SkillResult::Ok, "{name}: grasp {id}");
                let loc = w.house().objects[g.location as usize];
                let fp = loc.footprint();
                w.teleport_robot(0, stand(&w, loc.room, &|p| fp.distance(p)));
                let kind = match g.relation {
                    Relation::On => SkillKind::PutOn,
                    Relation::Inside => {
                        let r = w.run_skill(0, SkillKind::Open, g.location, u16::MAX);
                        assert_eq!(r, SkillResult::Ok, "{name}: open {}", g.location);
                        SkillKind::PutIn
                    }
                };
                let r = w.run_skill(0, kind, g.location, id);
                assert_eq!(r, SkillResult::Ok, "{name}: put {id} at {}", g.location);
            }
            assert_eq!(done, g.count, "{name}: too few objects of a goal class");
        }
        for _ in 0..30 {
            w.step(&[]);
        }
        let st = *w.status();
        assert_eq!(
            st.satisfied, st.total,
            "{name}: {} of {} goal units met",
            st.satisfied, st.total
        );
    }
}

fn check_house(spec: &shared_types::task::TaskSpec) {
    {
        let h = house::build(spec).unwrap_or_else(|e| panic!("{}: {e}", spec.name));
        let name = &spec.name;
        assert!((4..=8).contains(&h.rooms.len()), "{name}");
        let across = (h.bounds.max - h.bounds.min).max_element() - 1.0;
        assert!((15.0..=25.5).contains(&across), "{name}: {across} m across");
        // counts, and static ids first
        let statics = h.statics();
        assert!(
            h.objects[statics..]
                .iter()
                .all(|o| matches!(o.kind, ObjKind::Target | ObjKind::Carry))
        );
        let targets = h
            .objects
            .iter()
            .filter(|o| o.kind == ObjKind::Target)
            .count();
        let carries = h
            .objects
            .iter()
            .filter(|o| o.kind == ObjKind::Carry)
            .count();
        assert_eq!(
            targets,
            spec.goal_units() as usize + spec.distractors.len(),
            "{name}"
        );
        assert_eq!(carries, spec.carry_containers.len(), "{name}");
        for (i, o) in h.objects.iter().enumerate() {
            assert_eq!(o.id as usize, i);
        }
        assert_eq!(h.robot_starts.len(), spec.robots as usize);
        // goal locations exist and have the right role
        for g in &h.goals {
            let loc = shared_types::catalog::class(h.objects[g.location as usize].class).unwrap();
            assert!(loc.roles & (role::FURNITURE | role::CLOSED) != 0);
        }
        // every object reachable from every robot start (coarse grid flood fill)
        for s in &h.robot_starts {
            let reach = h.grid.reachable_from(*s);
            for o in &h.objects {
                let ok = (0..h.grid.len()).any(|c| {
                    reach[c]
                        && h.room_at(h.grid.point(c), 0.15) == Some(o.room)
                        && match o.kind {
                            ObjKind::Furniture | ObjKind::Closed => {
                                o.footprint().distance(h.grid.point(c)) <= REACH_M
                            }
                            _ => o.pos.truncate().distance(h.grid.point(c)) <= REACH_M,
                        }
                });
                assert!(ok, "{name}: object {} unreachable", o.id);
            }
            for room in &h.rooms {
                let inner = room.rect.inflate(-0.3);
                assert!((0..h.grid.len()).any(|c| reach[c] && inner.contains(h.grid.point(c))));
            }
        }
        // nothing inside a wall or a piece of furniture
        for o in &h.objects[statics..] {
            let fp = o.footprint();
            assert!(
                !h.walls.iter().any(|w| w.overlaps(&fp)),
                "{name}: {} in a wall",
                o.id
            );
            match o.start {
                Start::Floor => {
                    assert!(
                        !h.objects[..statics]
                            .iter()
                            .any(|f| f.footprint().overlaps(&fp)),
                        "{name}: {} inside furniture",
                        o.id
                    );
                }
                Start::On(f) => {
                    let s = &h.objects[f as usize];
                    assert!(s.footprint().contains(o.pos.truncate()));
                    assert!(o.pos.z > s.top());
                }
                Start::InClosed(c) => {
                    assert_eq!(h.objects[c as usize].kind, ObjKind::Closed);
                }
                Start::Fixed => panic!("movable object marked fixed"),
            }
        }
        for (i, a) in h.objects[..statics].iter().enumerate() {
            assert!(
                !h.walls
                    .iter()
                    .any(|w| w.overlaps(&a.footprint().inflate(-0.01)))
            );
            for b in &h.objects[i + 1..statics] {
                assert!(
                    !a.footprint().overlaps(&b.footprint()),
                    "{name}: furniture overlaps"
                );
            }
        }
        // the brief is valid and holds exactly the statics
        let brief = h.brief();
        use shared_types::Validate;
        brief.validate(&shared_types::Limits::MAX).unwrap();
        assert_eq!(brief.furniture.len(), statics);
    }
}

#[test]
fn household_tasks_put_some_targets_in_closed_containers() {
    let inside: usize = suite_tasks(Suite::Household)
        .iter()
        .map(|s| {
            house::build(s)
                .unwrap()
                .objects
                .iter()
                .filter(|o| matches!(o.start, Start::InClosed(_)))
                .count()
        })
        .sum();
    assert!(inside >= 10, "{inside}");
}

#[test]
fn generation_is_deterministic() {
    for spec in suite_tasks(Suite::Household).iter().take(3) {
        let a = house::build(spec).unwrap();
        let b = house::build(spec).unwrap();
        assert_eq!(a.objects, b.objects);
        assert_eq!(a.walls, b.walls);
        assert_eq!(a.robot_starts, b.robot_starts);
    }
}

#[test]
fn suite_files_equal_generator_output() {
    for s in [Suite::Transport, Suite::Household] {
        assert_committed_files_equal(&suite::suite_dir(s), &suite_tasks(s));
    }
}

fn base_json() -> serde_json::Value {
    serde_json::from_str(&task_json(&suite_tasks(Suite::Household)[0])).unwrap()
}

fn field_of(e: TaskError) -> String {
    match e {
        TaskError::UnknownClass { field, .. }
        | TaskError::UnknownRoom { field, .. }
        | TaskError::WrongRole { field, .. }
        | TaskError::MissingLocation { field, .. }
        | TaskError::TooMany { field, .. }
        | TaskError::OutOfRange { field, .. }
        | TaskError::Field { field, .. } => field,
        other => panic!("unexpected error {other}"),
    }
}

#[test]
fn bad_task_files_are_rejected_naming_the_field() {
    let reject = |v: serde_json::Value| field_of(parse_task(&v.to_string(), "test").unwrap_err());
    assert!(parse_task(&base_json().to_string(), "test").is_ok());

    let mut v = base_json();
    v["goal"][1]["class"] = "spaceship".into();
    assert_eq!(reject(v), "goal[1].class");

    let mut v = base_json();
    v["goal"][0]["location"] = "apple".into();
    assert_eq!(reject(v), "goal[0].location");

    let mut v = base_json();
    v["house"]["rooms"][2] = "Garage".into();
    assert_eq!(reject(v), "house.rooms[2]");

    let mut v = base_json();
    v["carry-containers"][0] = "apple".into();
    assert_eq!(reject(v), "carry-containers[0]");

    let mut v = base_json();
    v["distractors"][0] = "unicorn".into();
    assert_eq!(reject(v), "distractors[0]");

    let mut v = base_json();
    v["goal"][0]["count"] = 400.into();
    assert_eq!(reject(v), "goal");

    let mut v = base_json();
    v["robots"] = 0.into();
    assert_eq!(reject(v), "robots");

    let mut v = base_json();
    v["house"]["rooms"] = serde_json::json!(["Bedroom", "Office", "Bathroom", "Office"]);
    assert_eq!(reject(v), "goal[0].location");

    let mut v = base_json();
    v["placement"] = serde_json::json!([{"room": "Cellar", "targets": 1}]);
    assert_eq!(reject(v), "placement[0].room");

    let mut v = base_json();
    v["placement"] = serde_json::json!([{"room": "Kitchen", "targets": 40}]);
    assert_eq!(reject(v), "placement.targets");

    // a value out of its type's range names its field
    let mut v = base_json();
    v["goal"][0]["count"] = (-1).into();
    assert_eq!(reject(v), "goal[0].count");
    let mut v = base_json();
    v["horizon"] = (1u64 << 40).into();
    assert_eq!(reject(v), "horizon");

    // malformed JSON is a Json error with a position
    assert!(matches!(
        parse_task("{ nope", "test"),
        Err(TaskError::Json { .. })
    ));
}

#[test]
fn hand_written_placement_is_honoured() {
    let mut v = base_json();
    v["placement"] = serde_json::json!([{"room": "Kitchen", "targets": 3, "containers": 1}]);
    v["inside-closed"] = 0.0.into();
    let spec = parse_task(&v.to_string(), "test").unwrap();
    let h = house::build(&spec).unwrap();
    let kitchen_targets = h
        .objects
        .iter()
        .filter(|o| {
            o.kind == ObjKind::Target
                && h.rooms[o.room as usize].kind == shared_types::catalog::RoomKind::Kitchen
        })
        .count();
    assert!(kitchen_targets >= 3);
}
