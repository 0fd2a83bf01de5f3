//! The horizon in the rules: what a robot holds counts only once it is
//! delivered, so one more target is not fetched when the walk to it and on
//! to the goal location would end past the horizon, and a room is explored
//! on the way to the goal location only when it lies nearer and the walk
//! round still ends in time. Walks are door-aware travel ending within
//! reach (`REACH_M`) of what they are for.

use super::{is_target, location_for, trips};
use crate::memory::StateEstimate;
use shared_types::physical::REACH_M;
use shared_types::{Action, ObjectId, RobotId};

/// Whether fetching target `id` from `here` (`spent` metres into a plan)
/// and then walking to the goal location `dest` ends past the horizon,
/// while walking to `dest` straight away does not: what is held would be
/// lost for the one more target. Each walk ends within reach of what it is
/// for (the goal location's nearest side), so this errs late.
pub(super) fn fetch_too_late(
    s: &StateEstimate,
    here: (f32, f32),
    spent: f32,
    id: ObjectId,
    dest: ObjectId,
) -> bool {
    let (Some((_, x, y)), Some(goal)) = (s.locate(id), s.fixtures.get(&dest)) else {
        return false;
    };
    let to_goal = |p: (f32, f32)| delivery_walk_m(s, p, goal.bounds);
    let via = leg_m(s, here, (x, y)) + to_goal((x, y)) + trips::ACTION_COST_M;
    let left = s.walk_left_m() - spent;
    via > left && to_goal(here) <= left
}

/// Whether a robot at `here` (`spent` metres into a plan) that holds
/// targets for `dest` and has room for more should explore the room whose
/// centre is `centre` before delivering: the centre is nearer than the goal
/// location, so going there first walks no further than delivering and
/// coming back (what the room holds may share the delivery), and the walk
/// there and on to `dest` still ends before the horizon. The walk inside
/// the room while covering it is not counted (exploring often ends on the
/// way in, once enough of the room was in view), so this errs early.
pub(super) fn look_on_the_way(
    s: &StateEstimate,
    here: (f32, f32),
    spent: f32,
    centre: (f32, f32),
    dest: ObjectId,
) -> bool {
    let Some(goal) = s.fixtures.get(&dest) else {
        return false;
    };
    let to_goal = |p: (f32, f32)| delivery_walk_m(s, p, goal.bounds);
    let there = s.travel_m(here, centre);
    there < to_goal(here) && there + to_goal(centre) <= s.walk_left_m() - spent
}

/// Metres walked from `a` to where `b` is within reach.
pub(super) fn leg_m(s: &StateEstimate, a: (f32, f32), b: (f32, f32)) -> f32 {
    short_of_reach(s.travel_m(a, b))
}

/// Metres walked from `p` until a goal location with footprint `bounds`
/// is within reach (its nearest side).
fn delivery_walk_m(s: &StateEstimate, p: (f32, f32), bounds: [f32; 4]) -> f32 {
    short_of_reach(to_footprint_m(s, p, bounds))
}

/// A walk of `m` metres to a thing, cut where the thing comes within reach.
fn short_of_reach(m: f32) -> f32 {
    (m - REACH_M).max(0.0)
}

/// Metres from `p` to the nearest of a footprint's sides: the least walk
/// to its corners, its sides' middles and the point straight across.
fn to_footprint_m(s: &StateEstimate, p: (f32, f32), [x0, y0, x1, y1]: [f32; 4]) -> f32 {
    let (mx, my) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    [
        (p.0.clamp(x0, x1), p.1.clamp(y0, y1)),
        (x0, y0),
        (x1, y0),
        (x0, y1),
        (x1, y1),
        (mx, y0),
        (mx, y1),
        (x0, my),
        (x1, my),
    ]
    .into_iter()
    .map(|q| s.travel_m(p, q))
    .fold(f32::INFINITY, f32::min)
}

/// Whether `robot`, holding goal targets, should deliver them before the
/// target grab `action`: fetching it first would reach the goal location
/// past the horizon (the validator's deadline check; the rules plan so).
pub fn deliver_first(state: &StateEstimate, robot: RobotId, action: &Action) -> bool {
    let Action::Grab { object, class } = *action else {
        return false;
    };
    let Some(rb) = state.robots.get(robot.index()) else {
        return false;
    };
    let holds_target = rb
        .held
        .iter()
        .flatten()
        .chain(rb.carried.iter())
        .any(|h| is_target(state, *h));
    if !holds_target || !is_target(state, object) {
        return false;
    }
    location_for(state, class)
        .is_some_and(|d| fetch_too_late(state, (rb.pose.x, rb.pose.y), 0.0, object, d))
}
