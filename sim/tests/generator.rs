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
    let dir = suite::variety_dir();
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    files.sort();
    let tasks = suite::variety_tasks();
    let mut names: Vec<String> = tasks.iter().map(task_file_name).collect();
    names.sort();
    assert_eq!(
        files, names,
        "regenerate with elhplan-sim --write-suites sim/suites"
    );
    for t in &tasks {
        let path = dir.join(task_file_name(t));
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, task_json(t), "{} differs from the generator", t.name);
        // Loading validates the task and builds its house.
        let loaded = suite::load_task(&path).unwrap_or_else(|e| panic!("{}: {e}", t.name));
        assert_eq!(&loaded, t);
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
        let dir = suite::suite_dir(s);
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        files.sort();
        let tasks = suite_tasks(s);
        let mut names: Vec<String> = tasks.iter().map(task_file_name).collect();
        names.sort();
        assert_eq!(
            files, names,
            "regenerate with elhplan-sim --write-suites sim/suites"
        );
        for t in &tasks {
            let text = std::fs::read_to_string(dir.join(task_file_name(t))).unwrap();
            assert_eq!(text, task_json(t), "{} differs from the generator", t.name);
            let loaded = suite::load_task(&dir.join(task_file_name(t))).unwrap();
            assert_eq!(&loaded, t);
        }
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
        | TaskError::OutOfRange { field, .. } => field,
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
