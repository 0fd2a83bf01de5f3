//! What a robot's teammates already claim (objects, rooms, goal units,
//! their plans) and what is still needed once they have it: the ledger each
//! rule reads before it picks work.

use super::team::Team;
use crate::memory::StateEstimate;
use crate::reasoner::ReasonerRequest;
use shared_types::{Action, ActionChain, ClassId, ObjectId, RobotId, RoomId};
use std::collections::{BTreeMap, BTreeSet};

/// What other robots' chains already claim (their committed actions, up to
/// the next `replan`, and the action they are executing).
#[derive(Clone, Debug, Default)]
pub(super) struct Claims {
    pub(super) objects: BTreeSet<ObjectId>,
    pub(super) rooms: BTreeSet<RoomId>,
    pub(super) units: BTreeMap<ClassId, usize>,
    /// Each teammate's current action and committed actions, in order: the
    /// plans a robot with nothing left may take a pickup over from.
    pub(super) plans: BTreeMap<RobotId, Vec<Action>>,
    /// Teammates' whole routes (tentative steps included) and who is free:
    /// what is left to whom ([`team`]).
    pub(super) team: Team,
}

impl Claims {
    pub(super) fn add_actions<'a>(
        &mut self,
        state: &StateEstimate,
        actions: impl Iterator<Item = &'a Action>,
    ) {
        for a in actions {
            match *a {
                Action::Grab { object, class } => {
                    self.objects.insert(object);
                    let held = state
                        .objects
                        .get(&object)
                        .is_some_and(|o| o.held_by.is_some());
                    if !held {
                        *self.units.entry(class).or_default() += 1;
                    }
                }
                Action::Check { object, .. } => {
                    self.objects.insert(object);
                }
                Action::Explore { room, .. } => {
                    self.rooms.insert(room);
                }
                _ => {}
            }
        }
    }

    pub(super) fn of_others(req: &ReasonerRequest, exclude: &[RobotId]) -> Claims {
        Claims::of_chains(&req.state, &req.chains, exclude)
    }

    pub(super) fn of_chains(
        state: &StateEstimate,
        chains: &[Option<ActionChain>],
        exclude: &[RobotId],
    ) -> Claims {
        let mut c = Claims::default();
        for (i, ch) in chains.iter().enumerate() {
            let r = RobotId(i as u8);
            if exclude.contains(&r) {
                // Planned in this request: free until its plan is made.
                c.team.add_free(state, r);
                continue;
            }
            c.team.add_teammate(state, r, ch.as_ref());
            let plan = plan_of(state, r, ch.as_ref().map_or(&[], |ch| ch.committed()));
            c.add_actions(state, plan.iter());
            c.plans.insert(r, plan);
        }
        c
    }
}

/// A robot's current action and then `committed`: what a teammate may
/// take a pickup over from ([`Claims::plans`]).
pub(super) fn plan_of(state: &StateEstimate, r: RobotId, committed: &[Action]) -> Vec<Action> {
    let doing = state.robots.get(r.index()).and_then(|rb| rb.doing);
    doing.into_iter().chain(committed.iter().copied()).collect()
}

/// Objects of each class still needed: open goal units minus what is held or claimed.
pub(super) fn need(s: &StateEstimate, claims: &Claims) -> BTreeMap<ClassId, usize> {
    let mut need: BTreeMap<ClassId, usize> = BTreeMap::new();
    for g in &s.goals {
        *need.entry(g.class).or_default() += (g.count as usize).saturating_sub(g.done.len());
    }
    for o in s.objects.values().filter(|o| o.held_by.is_some()) {
        if let Some(n) = need.get_mut(&o.class) {
            *n = n.saturating_sub(1);
        }
    }
    for (c, u) in &claims.units {
        if let Some(n) = need.get_mut(c) {
            *n = n.saturating_sub(*u);
        }
    }
    need
}
