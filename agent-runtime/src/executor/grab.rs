//! `[gograb] <class> (object)`: go within reach of an object and grasp it.
//!
//! Phases: `Begin` -> `Go` (within reach of where it was seen, else of the
//! command's hint, in that room) -> `Skill` Grasp -> `Succeeded`. En route,
//! an object seen more than 0.5 m from the planned spot redirects the trip
//! (3 times at most). On arrival, an object out of sight is looked for from
//! `CLOSE_LOOK_M` (twice at most) and one still out of reach is approached
//! again (shares the 3 retargets). Holding the object at any point succeeds.
//!
//! Budget: `action_budget_frames`. Fails: `HandsFull` (both hands busy at
//! `Begin`), `HeldByOther`, `UnknownTarget` (never seen, no hint),
//! `NotFound` (not in sight on arrival), `Unreachable`, `Stuck`, `Timeout`,
//! or the refused Grasp's reason (`fail_reason`).

use super::ExecOutput;
use super::base::Base;
use super::base::{ActionMachine, Inputs};
use super::common::{fail_reason, room_bounds};
use crate::nav::GoalRegion;
use shared_types::messages::seen_flags;
use shared_types::physical::REACH_M;
use shared_types::{FailReason, ObjectId, SkillKind, SkillResult};
use std::ops::ControlFlow;

/// How close a robot walks up to a grab target it could not see from where
/// it first stopped, before it reports `NotFound`.
const CLOSE_LOOK_M: f32 = 0.6;

/// State of one grab action.
#[derive(Debug)]
pub(super) struct Grab {
    /// The object to grasp.
    object: ObjectId,
    /// Trips redirected or repeated because the object was elsewhere.
    retargets: u32,
}

impl Grab {
    /// A fresh grab of `object`.
    pub(super) fn new(object: ObjectId) -> Grab {
        Grab {
            object,
            retargets: 0,
        }
    }
}

impl ActionMachine for Grab {
    fn begin(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        let frame = i.frame;
        if frame.held.contains(&self.object.0) {
            return Some(base.succeed());
        }
        if frame.held.iter().all(|&h| h != u16::MAX) {
            return Some(base.fail(FailReason::HandsFull));
        }
        let pos = match i.seen.get(self.object.0) {
            Some(s) if s.flags & seen_flags::HELD_BY_OTHER != 0 => {
                return Some(base.fail(FailReason::HeldByOther));
            }
            Some(s) => Some((s.x, s.y)),
            None => base.hint.position(),
        };
        let Some((x, y)) = pos else {
            return Some(base.fail(FailReason::UnknownTarget));
        };
        let goal = base.reach_region(x, y, i.map);
        base.navigate(goal, i.map, frame)
    }

    fn en_route(
        &mut self,
        base: &mut Base,
        goal: GoalRegion,
        i: Inputs<'_>,
    ) -> ControlFlow<Option<ExecOutput>> {
        let frame = i.frame;
        if frame.held.contains(&self.object.0) {
            return ControlFlow::Break(Some(base.succeed()));
        }
        // Retarget when the object turns out elsewhere than planned.
        if let Some(s) = frame.visible.iter().find(|s| s.id == self.object.0) {
            if s.flags & seen_flags::HELD_BY_OTHER != 0 {
                return ControlFlow::Break(Some(base.fail(FailReason::HeldByOther)));
            }
            let planned = match goal {
                GoalRegion::Point { x, y, .. } => (x, y),
                GoalRegion::Rect { min_x, min_y, .. } => (min_x, min_y),
            };
            if (s.x - planned.0).hypot(s.y - planned.1) > 0.5 && self.retargets < 3 {
                self.retargets += 1;
                base.nav_replans += 1;
                let g = base.reach_region(s.x, s.y, i.map);
                return ControlFlow::Break(base.navigate(g, i.map, frame));
            }
        }
        ControlFlow::Continue(())
    }

    fn arrived(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        let (map, seen, frame) = (i.map, i.seen, i.frame);
        let object = self.object;
        let Some(s) = frame.visible.iter().find(|s| s.id == object.0) else {
            // Out of sight from here (furniture or a teammate in the line of
            // sight): look again from close by first.
            let last = seen
                .get(object.0)
                .map(|s| (s.x, s.y))
                .or_else(|| base.hint.position());
            if let Some((x, y)) = last
                && self.retargets < 2
                && frame.pose.dist_xy(x, y) > CLOSE_LOOK_M + 0.1
            {
                self.retargets += 1;
                let goal = GoalRegion::Point {
                    x,
                    y,
                    tol: CLOSE_LOOK_M,
                    room: map.room_at(x, y).and_then(|r| room_bounds(map, r)),
                };
                return base.navigate(goal, map, frame);
            }
            tracing::debug!(
                tick = frame.header.tick,
                x = frame.pose.x,
                y = frame.pose.y,
                room = frame.room,
                object = object.0,
                last_seen = ?seen.get(object.0).map(|s| (s.x, s.y, s.z, s.room, s.flags)),
                visible = frame.visible.len(),
                "grab target not in sight on arrival"
            );
            return Some(base.fail(FailReason::NotFound));
        };
        if s.flags & seen_flags::HELD_BY_OTHER != 0 {
            return Some(base.fail(FailReason::HeldByOther));
        }
        if frame.pose.dist_xy(s.x, s.y) > REACH_M - 0.02 {
            if self.retargets >= 3 {
                return Some(base.fail(FailReason::Unreachable));
            }
            self.retargets += 1;
            let g = base.reach_region(s.x, s.y, map);
            return base.navigate(g, map, frame);
        }
        Some(base.request(SkillKind::Grasp, object.0, u16::MAX, frame))
    }

    fn skill_done(
        &mut self,
        base: &mut Base,
        kind: SkillKind,
        result: SkillResult,
        i: Inputs<'_>,
    ) -> Option<ExecOutput> {
        if kind != SkillKind::Grasp {
            return Some(base.fail(FailReason::SkillRejected));
        }
        if result == SkillResult::Ok || i.frame.held.contains(&self.object.0) {
            Some(base.succeed())
        } else {
            Some(base.fail(fail_reason(result)))
        }
    }
}
