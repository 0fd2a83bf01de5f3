//! Snapshots of the work nobody claims. Each chain records one when it is
//! planned; a `replan` placeholder or a wait-only chain needs a new plan only
//! when the snapshot gained something since (otherwise the reasoner would see
//! nothing new). This is where ELHPlan saves calls over the stepwise baseline.

use crate::memory::StateEstimate;
use shared_types::catalog::{self, role};
use shared_types::{Action, ActionChain, ObjectId, RobotId, RoomId};
use std::collections::BTreeSet;

/// Work no other robot claims, as known in ŝ_t.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct FreeWork {
    /// Targets that can be grabbed now (goal class still open, not held,
    /// not at a goal, position known), unclaimed by other robots.
    targets: BTreeSet<ObjectId>,
    /// Unexplored rooms and unchecked closed containers, unclaimed.
    search: BTreeSet<(u8, u32)>,
    /// Actions barred for the robot now.
    barred: usize,
}

impl FreeWork {
    /// What `state` and the other robots' chains leave to `robot`.
    pub(crate) fn of(
        state: &StateEstimate,
        chains: &[Option<ActionChain>],
        robot: RobotId,
    ) -> FreeWork {
        FreeWork::left_by(state, robot, &claimed_by_others(state, chains, robot))
    }

    /// As [`FreeWork::of`], with the other robots' claims already known.
    pub(crate) fn left_by(state: &StateEstimate, robot: RobotId, claimed: &[Target]) -> FreeWork {
        let targets = state
            .objects
            .values()
            .filter(|o| o.held_by.is_none() && !o.at_goal && !o.lost)
            .filter(|o| state.hidden_in(o.id).is_none())
            .filter(|o| {
                !state.open_goals_for(o.class).is_empty()
                    || (state.transport
                        && catalog::class(o.class).is_some_and(|c| c.has(role::CARRY)))
            })
            .filter(|o| !claimed.contains(&Target::Obj(o.id)))
            .map(|o| o.id)
            .collect();
        let mut search: BTreeSet<(u8, u32)> = state
            .rooms
            .iter()
            .filter(|r| !r.explored && !claimed.contains(&Target::Room(r.id)))
            .map(|r| (0, u32::from(r.id.0)))
            .collect();
        search.extend(
            state
                .fixtures
                .values()
                .filter(|f| f.is_container && !f.open && !f.checked)
                .filter(|f| !claimed.contains(&Target::Obj(f.id)))
                .map(|f| (1, u32::from(f.id.0))),
        );
        let barred = state
            .barred
            .iter()
            .filter(|b| b.robot == robot && state.tick < b.until)
            .count();
        FreeWork {
            targets,
            search,
            barred,
        }
    }

    /// Targets known now that were not known (or were claimed) before.
    pub(crate) fn new_targets(&self, before: &FreeWork) -> bool {
        !self.targets.is_subset(&before.targets)
    }

    /// Anything gained: targets, places to search, or a bar expired.
    pub(crate) fn gained(&self, before: &FreeWork) -> bool {
        self.new_targets(before)
            || !self.search.is_subset(&before.search)
            || self.barred < before.barred
    }
}

/// What an action claims: an object (grab, check) or a room (explore).
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Target {
    Obj(ObjectId),
    Room(RoomId),
}

/// What the other robots' chains (their committed parts, up to the next
/// `replan`) and current actions claim.
pub(crate) fn claimed_by_others(
    state: &StateEstimate,
    chains: &[Option<ActionChain>],
    robot: RobotId,
) -> Vec<Target> {
    let mut claimed: Vec<Target> = Vec::new();
    for (i, c) in chains.iter().enumerate() {
        if i == robot.index() {
            continue;
        }
        if let Some(c) = c {
            claimed.extend(c.committed().iter().filter_map(target));
        }
        if let Some(d) = state.robots.get(i).and_then(|rb| rb.doing.as_ref()) {
            claimed.extend(target(d));
        }
    }
    claimed
}

/// The object or room `a` claims, if any.
pub(crate) fn target(a: &Action) -> Option<Target> {
    match *a {
        Action::Grab { object, .. } | Action::Check { object, .. } => Some(Target::Obj(object)),
        Action::Explore { room, .. } => Some(Target::Room(room)),
        _ => None,
    }
}
