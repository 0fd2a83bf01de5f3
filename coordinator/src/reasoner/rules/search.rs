//! Where the rules look next: the places left to search, ranked by walk,
//! and where an action takes a robot (for walks through a plan).

use super::Claims;
use crate::memory::StateEstimate;
use shared_types::{Action, RobotId, RoomId};
use std::collections::BTreeSet;

/// Extra metres charged to checking a closed container in a room nobody has
/// explored yet, so the room's open surfaces (covered on the way in) come
/// first. Not derived from physics: a ranking preference kept as it was.
const UNEXPLORED_CHECK_PENALTY_M: f32 = 4.0;

/// The places left to search from `at`, best first: unexplored rooms nobody
/// claims (by walk to the centre) and unchecked closed containers (by walk,
/// plus a penalty in rooms nobody explored; transport only once no room is
/// left), ties by action text so plans are deterministic.
pub(super) fn search_options(
    s: &StateEstimate,
    at: (f32, f32),
    claims: &Claims,
    explored_here: &BTreeSet<RoomId>,
) -> Vec<(f32, Action)> {
    let mut options: Vec<(f32, Action)> = Vec::new();
    for r in s.rooms.iter().filter(|r| !r.explored) {
        if claims.rooms.contains(&r.id) || explored_here.contains(&r.id) {
            continue;
        }
        if let Some(c) = s.room_center(r.id) {
            options.push((
                s.travel_m(at, c),
                Action::Explore {
                    room: r.id,
                    kind: r.kind,
                },
            ));
        }
    }
    let rooms_left = !options.is_empty();
    for f in s
        .fixtures
        .values()
        .filter(|f| f.is_container && !f.open && !f.checked)
    {
        if claims.objects.contains(&f.id) {
            continue;
        }
        // Transport targets mostly lie in the open: rooms first there.
        if s.transport && rooms_left {
            continue;
        }
        if let Some((_, x, y)) = s.locate(f.id) {
            let room_unexplored = s.rooms.get(f.room.index()).is_some_and(|r| !r.explored);
            let penalty = if room_unexplored {
                UNEXPLORED_CHECK_PENALTY_M
            } else {
                0.0
            };
            options.push((
                s.travel_m(at, (x, y)) + penalty,
                Action::Check {
                    object: f.id,
                    class: f.class,
                },
            ));
        }
    }
    options.sort_by(|a, b| {
        a.0.total_cmp(&b.0)
            .then(a.1.to_string().cmp(&b.1.to_string()))
    });
    options
}

/// Metres `robot` walks (from where its current action leaves it, through
/// the places of the actions before) to the first grab of `actions`;
/// infinite when the plan grabs nothing.
pub(super) fn first_pickup_m(s: &StateEstimate, robot: RobotId, actions: &[Action]) -> f32 {
    let (Some(rb), Some(k)) = (
        s.robots.get(robot.index()),
        actions
            .iter()
            .position(|a| matches!(a, Action::Grab { .. })),
    ) else {
        return f32::INFINITY;
    };
    let start = rb
        .doing
        .and_then(|d| place_of(s, &d))
        .unwrap_or((rb.pose.x, rb.pose.y));
    walk(s, start, actions[..=k].iter())
}

/// Metres walked from `start` through the places of `plan`, in order.
pub(super) fn walk<'a>(
    s: &StateEstimate,
    start: (f32, f32),
    plan: impl Iterator<Item = &'a Action>,
) -> f32 {
    let (mut at, mut m) = (start, 0.0);
    for p in plan.filter_map(|a| place_of(s, a)) {
        m += s.travel_m(at, p);
        at = p;
    }
    m
}

/// Where a robot stands to do `a`: the room's centre for an exploration, the
/// object's position otherwise (none for `[putin]`, `[wait]`, `replan`).
pub(super) fn place_of(s: &StateEstimate, a: &Action) -> Option<(f32, f32)> {
    match *a {
        Action::Explore { room, .. } => s.room_center(room),
        Action::PutIn { .. } | Action::Wait | Action::Replan => None,
        _ => a.object().and_then(|o| s.locate(o)).map(|(_, x, y)| (x, y)),
    }
}
