//! Robot starts: free cells reachable from room 0, spaced out.
//!
//! Rule: fill room 0 first, nearest its centre, 0.9 m apart and 0.4 m from
//! every movable object (exactly the rule of the single-room generator, so
//! a team that fits in room 0 starts where it always did). A team that does
//! not fit continues in the next rooms by door hops from room 0 (ties by
//! room index), each filled by the same rule: the overflow stays as close
//! to the rest of the team as the walls allow.

use super::ObjKind;
use super::layout::Plan;
use crate::error::TaskError;
use glam::Vec2;
use std::collections::VecDeque;

/// Smallest distance between two robot starts, metres.
const START_SPACING_M: f32 = 0.9;
/// Smallest distance from a start to a movable object's centre, metres.
const OBJECT_CLEARANCE_M: f32 = 0.4;
/// How far inside its room's boundary a start lies, metres.
const ROOM_INSET_M: f32 = 0.5;

/// Starts for `robots` robots, or a `robots` error when the house has fewer
/// spots than that.
pub(super) fn robot_starts(plan: &Plan, robots: usize) -> Result<Vec<Vec2>, TaskError> {
    let mut starts: Vec<Vec2> = Vec::with_capacity(robots);
    for room in rooms_by_door_hops(plan) {
        if starts.len() >= robots {
            break;
        }
        fill_room(plan, room, robots, &mut starts);
    }
    if starts.len() < robots {
        return Err(TaskError::TooMany {
            field: "robots".into(),
            requested: robots,
            capacity: starts.len(),
        });
    }
    Ok(starts)
}

/// Adds starts in `room` until there are `robots` or the room is full.
fn fill_room(plan: &Plan, room: usize, robots: usize, starts: &mut Vec<Vec2>) {
    let Some(r) = plan.rooms.get(room) else {
        return;
    };
    let centre = r.rect.centre();
    let inner = r.rect.inflate(-ROOM_INSET_M);
    let mut cands: Vec<usize> = (0..plan.grid.len())
        .filter(|&c| plan.reach[c] && inner.contains(plan.grid.point(c)))
        .collect();
    cands.sort_by(|&a, &b| {
        plan.grid
            .point(a)
            .distance(centre)
            .total_cmp(&plan.grid.point(b).distance(centre))
            .then(a.cmp(&b))
    });
    for c in cands {
        let p = plan.grid.point(c);
        let clear = plan
            .objects
            .iter()
            .filter(|o| o.kind != ObjKind::Furniture && o.kind != ObjKind::Closed)
            .all(|o| o.pos.truncate().distance(p) > OBJECT_CLEARANCE_M);
        if clear && starts.iter().all(|s| s.distance(p) >= START_SPACING_M) {
            starts.push(p);
            if starts.len() == robots {
                break;
            }
        }
    }
}

/// Every room index, room 0 first, then by door hops from it (breadth
/// first, neighbours by index); rooms no door leads to come last.
fn rooms_by_door_hops(plan: &Plan) -> Vec<usize> {
    let n = plan.rooms.len();
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut queue = VecDeque::new();
    if n > 0 {
        seen[0] = true;
        queue.push_back(0usize);
    }
    while let Some(r) = queue.pop_front() {
        order.push(r);
        let mut next: Vec<usize> = plan
            .doors
            .iter()
            .filter_map(|d| {
                let [a, b] = [d.rooms[0] as usize, d.rooms[1] as usize];
                if a == r {
                    Some(b)
                } else if b == r {
                    Some(a)
                } else {
                    None
                }
            })
            .filter(|&o| o < n)
            .collect();
        next.sort_unstable();
        for o in next {
            if !seen[o] {
                seen[o] = true;
                queue.push_back(o);
            }
        }
    }
    order.extend((0..n).filter(|&r| !seen[r]));
    order
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use shared_types::catalog::RoomKind;

    /// The suites' room 0 holds 16 robots, so this is where the overflow
    /// rule runs: a team far larger than room 0 spills over room by room,
    /// and room 0 keeps exactly the starts it gives a team that fits.
    #[test]
    fn a_team_too_large_for_room_0_continues_in_the_next_rooms() {
        let kinds = [
            RoomKind::Bedroom,
            RoomKind::Kitchen,
            RoomKind::Livingroom,
            RoomKind::Office,
            RoomKind::Bathroom,
        ];
        let mut rng = fastrand::Rng::with_seed(7);
        let plan = (0..40)
            .find_map(|_| super::super::layout::layout(&mut rng, &kinds, 0))
            .unwrap();
        let mut in_room_0 = Vec::new();
        fill_room(&plan, 0, usize::MAX, &mut in_room_0);
        let n = in_room_0.len() + 10;
        let starts = robot_starts(&plan, n).unwrap();
        assert_eq!(starts.len(), n);
        assert_eq!(&starts[..in_room_0.len()], &in_room_0[..]);
        let order = rooms_by_door_hops(&plan);
        assert_eq!(order[0], 0);
        assert_eq!(order.len(), kinds.len());
        for s in &starts[in_room_0.len()..] {
            assert!(!plan.rooms[0].rect.contains(*s));
            assert!(plan.grid.cell(*s).is_some_and(|c| plan.reach[c]));
        }
        for (i, s) in starts.iter().enumerate() {
            assert!(
                starts[..i]
                    .iter()
                    .all(|t| t.distance(*s) >= START_SPACING_M)
            );
        }
        // More than the whole house holds: a `robots` error, not a panic.
        match robot_starts(&plan, 10_000) {
            Err(TaskError::TooMany { field, .. }) => assert_eq!(field, "robots"),
            other => panic!("{other:?}"),
        }
    }
}
