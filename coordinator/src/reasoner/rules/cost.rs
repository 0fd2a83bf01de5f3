//! The cost side of re-validation: whether what is known now makes a
//! chain's next pickup or search step clearly worse than what the rules
//! would do first (`planner::validate`'s `Advice::Cheaper` asks it).

use super::search::place_of;
use super::team::{LEAVE_MARGIN_M, Team};
use super::{Claims, is_target, plan_robot};
use crate::memory::StateEstimate;
use shared_types::{Action, ActionChain, RobotId};

/// Less walking than a refinement call costs is not worth one, metres: a
/// call to a hosted model (`--reasoner-latency hosted`: 0.5 s, a 1.3 k-token
/// prompt, ~150 tokens out) takes about 2 s, up to 4 s in its tail, while the
/// robot could walk 1-2 m at [`shared_types::physical::ROBOT_SPEED_MPS`].
pub const MIN_GAIN_M: f32 = 2.0;

/// Why a chain's next pickup or search step is clearly worse than what the
/// rules would do first now, and that step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Worse {
    /// Another step of the same purpose walks at least [`MIN_GAIN_M`] less.
    Nearer {
        /// The step the rules would take instead.
        step: Action,
        /// Metres to the chain's step.
        mine: f32,
        /// Metres to `step`.
        theirs: f32,
    },
    /// A teammate's plan (its current action, then its whole chain,
    /// tentative steps included) reaches the chain step's place first: the
    /// walk would be wasted.
    Followed {
        /// The step the rules would take instead, which no teammate's
        /// route reaches sooner.
        step: Action,
        /// Metres to the chain's step.
        mine: f32,
        /// Metres from now at which the first teammate gets there.
        first: f32,
    },
}

/// What the rules would do first for `robot` now, when it serves the same
/// purpose as the chain's next action `a` (a target pickup, or a place to
/// search) and `a` is clearly worse ([`Worse`]); `None` for a walk shorter
/// than [`MIN_GAIN_M`], which no call is worth. What a report made the
/// chain's step worse than: a nearer target seen, a search a teammate now
/// covers, a step a mistaken answer took from a teammate's plan.
pub fn cheaper_step(
    s: &StateEstimate,
    chains: &[Option<ActionChain>],
    robot: RobotId,
    a: &Action,
    max_len: usize,
) -> Option<Worse> {
    let purpose = |x: &Action| match *x {
        Action::Grab { object, .. } if is_target(s, object) => Some(0u8),
        Action::Explore { .. } | Action::Check { .. } => Some(1),
        _ => None,
    };
    let pa = purpose(a)?;
    let rb = s.robots.get(robot.index())?;
    let here = (rb.pose.x, rb.pose.y);
    let mine = s.travel_m(here, place_of(s, a)?);
    if !mine.is_finite() || mine < MIN_GAIN_M {
        return None;
    }
    // A goal location binds nobody (both robots may need it open).
    let team = Team::of_others(s, chains, robot);
    let first = team
        .first_at(a)
        .filter(|t| t + LEAVE_MARGIN_M < mine)
        .filter(|_| !a.object().is_some_and(|o| s.is_goal_location(o)));
    if first.is_none() && !within(s, pa, here, mine - MIN_GAIN_M) {
        return None;
    }
    let claims = Claims::of_chains(s, chains, &[robot]);
    let (_, plan) = plan_robot(s, robot, &claims, max_len);
    let step = *plan.first()?;
    if step == *a || purpose(&step) != Some(pa) {
        return None;
    }
    let theirs = s.travel_m(here, place_of(s, &step)?);
    if !theirs.is_finite() {
        return None;
    }
    if mine - theirs >= MIN_GAIN_M {
        return Some(Worse::Nearer { step, mine, theirs });
    }
    first
        .filter(|_| !team.reached_sooner(&step, theirs))
        .map(|first| Worse::Followed { step, mine, first })
}

/// Whether any place the rules could go to first for purpose `pa` (0: a
/// target to grab; 1: an unexplored room, a closed container) lies within
/// `reach` metres of `here` as the crow flies. Walks through doors are never
/// shorter, so without one no step of that purpose can save `MIN_GAIN_M`,
/// and the dispatch needs no planning unless a teammate's route reaches
/// the step first (it runs before every pickup and search step is sent).
fn within(s: &StateEstimate, pa: u8, here: (f32, f32), reach: f32) -> bool {
    let near = |(x, y): (f32, f32)| (x - here.0).hypot(y - here.1) <= reach;
    let at = |id| s.locate(id).is_some_and(|(_, x, y)| near((x, y)));
    if pa == 0 {
        return s.objects.values().any(|o| is_target(s, o.id) && at(o.id));
    }
    s.rooms
        .iter()
        .any(|r| !r.explored && s.room_center(r.id).is_some_and(near))
        || s.fixtures
            .values()
            .any(|f| f.is_container && !f.open && at(f.id))
}
