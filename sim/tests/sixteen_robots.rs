//! A full team (`MAX_ROBOTS`) fits every house of the built-in suites: the
//! overflow beyond room 0 continues into the next rooms (see `house::starts`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use shared_types::MAX_ROBOTS;
use shared_types::physical::ROOM_INSET_M;
use shared_types::task::Suite;
use sim::house;
use sim::suite::suite_tasks;

#[test]
fn every_suite_task_builds_with_sixteen_robots() {
    let mut tasks = suite_tasks(Suite::Transport);
    tasks.extend(suite_tasks(Suite::Household));
    for mut spec in tasks {
        spec.robots = MAX_ROBOTS as u8;
        let h = house::build(&spec).unwrap_or_else(|e| panic!("{}: {e}", spec.name));
        let name = &spec.name;
        assert_eq!(h.robot_starts.len(), MAX_ROBOTS, "{name}");
        // Room 0 is filled first: the first start is where a one-robot team starts.
        spec.robots = 1;
        let one = house::build(&spec).unwrap();
        assert_eq!(one.robot_starts[0], h.robot_starts[0], "{name}");
        let reach = h.grid.reachable_from(h.robot_starts[0]);
        for (i, s) in h.robot_starts.iter().enumerate() {
            assert!(
                h.grid.cell(*s).is_some_and(|c| reach[c]),
                "{name}: start {i} cut off from the team"
            );
            assert!(
                h.room_at(*s, ROOM_INSET_M).is_some(),
                "{name}: start {i} in a doorway"
            );
            for t in &h.robot_starts[..i] {
                assert!(s.distance(*t) >= 0.9, "{name}: starts {i} too close");
            }
        }
        // The brief announces the whole team.
        assert_eq!(h.brief().robots as usize, MAX_ROBOTS, "{name}");
    }
}
