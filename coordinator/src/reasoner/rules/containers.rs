//! Carry-containers in the rules: whether fetching one pays by the trip
//! model, and whether a grab passed over one that did (the validator's
//! refinement and the results' missed-container count).

use super::trips::{self, TripEstimate};
use super::{Claims, grabbable_nearest_first, has_role, is_target, location_for, need};
use crate::memory::StateEstimate;
use shared_types::catalog::role;
use shared_types::{Action, ActionChain, ClassId, ObjectId, RobotId};

/// The carry-container worth fetching now, by the trip model: the targets
/// `avail` (nearest first) still needed and bound for the nearest one's goal
/// location, against each grabbable unclaimed container; the one with the
/// least travel if it saves travel over carrying in the hands.
pub(super) fn container_worth(
    s: &StateEstimate,
    robot: RobotId,
    here: (f32, f32),
    claims: &Claims,
    avail: &[(f32, ObjectId, ClassId)],
) -> Option<(ObjectId, ClassId, TripEstimate)> {
    let &(_, _, first_class) = avail.first()?;
    let dest = location_for(s, first_class)?;
    let (_, gx, gy) = s.locate(dest)?;
    let mut left = need(s, claims);
    let mut targets = Vec::new();
    for &(_, id, class) in avail {
        if location_for(s, class) != Some(dest) {
            continue;
        }
        if let Some(n) = left.get_mut(&class).filter(|n| **n > 0)
            && let Some((_, x, y)) = s.locate(id)
        {
            *n -= 1;
            targets.push((x, y));
        }
    }
    if targets.len() <= trips::HANDS {
        return None;
    }
    let boxes = grabbable_nearest_first(s, robot, here, |o| {
        has_role(o.class, role::CARRY) && !is_target(s, o.id) && !claims.objects.contains(&o.id)
    });
    boxes
        .iter()
        .filter_map(|&(_, bid, bclass)| {
            let (_, bx, by) = s.locate(bid)?;
            let e = trips::estimate(|a, b| s.travel_m(a, b), here, (bx, by), &targets, (gx, gy));
            Some((bid, bclass, e))
        })
        .filter(|(_, _, e)| e.pays())
        .min_by(|a, b| a.2.with_m.total_cmp(&b.2.with_m).then(a.0.cmp(&b.0)))
}

/// Whether sending `robot` to grab a target now ignores a carry-container
/// the trip model says would save travel (the results' missed-container
/// count): a transport task, empty hands, the action a target grab, and a
/// known container worth fetching given what the other chains claim.
pub fn container_missed(
    state: &StateEstimate,
    chains: &[Option<ActionChain>],
    robot: RobotId,
    action: &Action,
) -> bool {
    let Action::Grab { class, .. } = *action else {
        return false;
    };
    let Some(rb) = state.robots.get(robot.index()) else {
        return false;
    };
    if !state.transport || rb.held.iter().any(Option::is_some) || has_role(class, role::CARRY) {
        return false;
    }
    let claims = Claims::of_chains(state, chains, &[robot]);
    let here = (rb.pose.x, rb.pose.y);
    let n = need(state, &claims);
    let avail = grabbable_nearest_first(state, robot, here, |o| {
        n.get(&o.class).copied().unwrap_or(0) > 0 && !claims.objects.contains(&o.id)
    });
    container_worth(state, robot, here, &claims, &avail).is_some()
}
