//! Who of the team gets somewhere first. A chain commits its robot only up
//! to its next `replan`, but the steps written after it are where the robot
//! goes if nothing new turns up; two robots whose written-down routes run
//! through the same rooms search behind each other (built-in household,
//! RESULTS round 16). So a place is left to a teammate whose route reaches
//! it sooner, and a pickup to an idle teammate that is nearer to it.

use super::search::place_of;
use crate::memory::StateEstimate;
use shared_types::{Action, ActionChain, ObjectId, RobotId, RoomId};
use std::collections::BTreeMap;

/// Ties go to the robot being planned: a place or pickup is left to a
/// teammate only when it gets there this much sooner, metres. Not derived
/// from physics; about one robot length, so equal walks do not flip.
pub(super) const LEAVE_MARGIN_M: f32 = 1.0;

/// What a walk goes to: a room to explore or an object to check or grab.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum Spot {
    Room(RoomId),
    Obj(ObjectId),
}

impl Spot {
    /// The spot a search or pickup action walks to.
    pub(super) fn of(a: &Action) -> Option<Spot> {
        match *a {
            Action::Explore { room, .. } => Some(Spot::Room(room)),
            Action::Check { object, .. } | Action::Grab { object, .. } => Some(Spot::Obj(object)),
            _ => None,
        }
    }
}

/// The team's routes and who is free, as a plan for one robot sees them.
#[derive(Clone, Debug, Default)]
pub(super) struct Team {
    /// The earliest any teammate reaches each spot its plan walks to
    /// (current action, then the whole rest of its chain), metres from now.
    first_at: BTreeMap<Spot, f32>,
    /// Teammates with nothing to do and a hand free, where they stand, and
    /// how many pickups they can still be left (their free hands).
    free: BTreeMap<RobotId, ((f32, f32), usize)>,
}

impl Team {
    /// Adds robot `r`'s route: its current action, then `plan` in order.
    pub(super) fn add_route(&mut self, s: &StateEstimate, r: RobotId, plan: &[Action]) {
        let Some(rb) = s.robots.get(r.index()) else {
            return;
        };
        let (mut at, mut m) = ((rb.pose.x, rb.pose.y), 0.0f32);
        for a in rb.doing.iter().chain(plan.iter()) {
            let Some(p) = place_of(s, a) else {
                continue;
            };
            m += s.travel_m(at, p);
            at = p;
            if let Some(spot) = Spot::of(a) {
                let e = self.first_at.entry(spot).or_insert(f32::INFINITY);
                *e = e.min(m);
            }
        }
        self.free.remove(&r);
    }

    /// Counts robot `r` as free when it has nothing to do and a hand free.
    pub(super) fn add_free(&mut self, s: &StateEstimate, r: RobotId) {
        let Some(rb) = s.robots.get(r.index()) else {
            return;
        };
        let hands = rb.held.iter().filter(|h| h.is_none()).count();
        if hands > 0 {
            self.free.insert(r, ((rb.pose.x, rb.pose.y), hands));
        }
    }

    /// Adds teammate `r` as `chain` and its current action leave it: free
    /// when it waits or has nothing, else on its route.
    pub(super) fn add_teammate(
        &mut self,
        s: &StateEstimate,
        r: RobotId,
        chain: Option<&ActionChain>,
    ) {
        let doing = s.robots.get(r.index()).and_then(|rb| rb.doing);
        let rest = chain.map_or(&[][..], |c| c.remaining());
        let idle =
            doing.is_none_or(|d| d == Action::Wait) && rest.iter().all(|a| *a == Action::Wait);
        if idle {
            self.add_free(s, r);
        } else {
            self.add_route(s, r, rest);
        }
    }

    /// The routes of every robot but `robot` that has a chain to follow.
    pub(super) fn of_others(
        s: &StateEstimate,
        chains: &[Option<ActionChain>],
        robot: RobotId,
    ) -> Team {
        let mut t = Team::default();
        for (i, c) in chains.iter().enumerate() {
            if i != robot.index() {
                t.add_teammate(s, RobotId(i as u8), c.as_ref());
            }
        }
        t
    }

    /// Whether a teammate's route reaches `a`'s spot sooner than `robot`
    /// would, `mine` metres from now.
    pub(super) fn reached_sooner(&self, a: &Action, mine: f32) -> bool {
        self.first_at(a)
            .is_some_and(|theirs| theirs + LEAVE_MARGIN_M < mine)
    }

    /// Metres from now at which the first teammate's route reaches `a`'s
    /// spot; `None` when no route goes there.
    pub(super) fn first_at(&self, a: &Action) -> Option<f32> {
        Spot::of(a).and_then(|spot| self.first_at.get(&spot).copied())
    }

    /// A free teammate other than `robot` that stands nearer to `p` than
    /// `mine` metres and can still take a pickup; taking it counts one hand.
    pub(super) fn leave_pickup(
        &mut self,
        s: &StateEstimate,
        robot: RobotId,
        p: (f32, f32),
        mine: f32,
    ) -> bool {
        let best = self
            .free
            .iter()
            .filter(|(o, (_, hands))| **o != robot && *hands > 0)
            .map(|(o, (at, _))| (s.travel_m(*at, p), *o))
            .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        match best {
            Some((theirs, o)) if theirs + LEAVE_MARGIN_M < mine => {
                if let Some(f) = self.free.get_mut(&o) {
                    f.1 -= 1;
                }
                true
            }
            _ => false,
        }
    }
}

/// Whether a teammate's route (its current action, then its whole chain,
/// tentative steps included) reaches the place of `robot`'s search step `a`
/// sooner than `robot` walking there from where it stands: the validator
/// passes over such a step ([`team`]).
pub fn teammate_gets_there_first(
    s: &StateEstimate,
    chains: &[Option<ActionChain>],
    robot: RobotId,
    a: &Action,
) -> bool {
    let (Some(rb), Some(p)) = (s.robots.get(robot.index()), place_of(s, a)) else {
        return false;
    };
    let mine = s.travel_m((rb.pose.x, rb.pose.y), p);
    Team::of_others(s, chains, robot).reached_sooner(a, mine)
}

/// The best of `options` (walks from where the plan stands, `walked`
/// metres into it) that no teammate's route reaches sooner; with
/// `or_first`, the best option when every one is on such a route (the
/// robot searches on rather than idle).
pub(super) fn first_not_followed(
    options: &[(f32, Action)],
    team: &Team,
    walked: f32,
    or_first: bool,
) -> Option<Action> {
    options
        .iter()
        .find(|(m, a)| !team.reached_sooner(a, walked + m))
        .or(options.first().filter(|_| or_first))
        .map(|(_, a)| *a)
}
