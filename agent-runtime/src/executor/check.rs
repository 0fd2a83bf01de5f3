//! `[gocheck] <class> (container)`: go to a closed container, open it and
//! look inside.
//!
//! Phases: `Begin` -> `Go` (within reach of the footprint, in its room) ->
//! `Skill` Open (skipped when the container was already seen open) ->
//! `Dwell` 1 frame, so the contents are in the next frame -> `Succeeded`.
//! A refused Open still succeeds if the container is seen open.
//!
//! Budget: `action_budget_frames`. Fails: `UnknownTarget` (not furniture of
//! the map), `Unreachable`, `Stuck`, `Timeout`, or the refused Open's reason
//! (`fail_reason`).

use super::ExecOutput;
use super::base::Base;
use super::base::{ActionMachine, Inputs};
use super::common::fail_reason;
use shared_types::messages::seen_flags;
use shared_types::{FailReason, ObjectId, SkillKind, SkillResult};

/// State of one check action.
#[derive(Debug)]
pub(super) struct Check {
    /// The container.
    object: ObjectId,
}

impl Check {
    /// A fresh check of `object`.
    pub(super) fn new(object: ObjectId) -> Check {
        Check { object }
    }

    /// Whether the container was last seen open.
    fn seen_open(&self, i: Inputs<'_>) -> bool {
        i.seen
            .get(self.object.0)
            .is_some_and(|s| s.flags & seen_flags::OPEN != 0)
    }
}

impl ActionMachine for Check {
    fn begin(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        let Some(f) = i.map.furniture(self.object.0) else {
            return Some(base.fail(FailReason::UnknownTarget));
        };
        let goal = base.furniture_region(f, i.map);
        base.navigate(goal, i.map, i.frame)
    }

    fn arrived(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        if self.seen_open(i) {
            return Some(base.dwell(1, i.frame));
        }
        Some(base.request(SkillKind::Open, self.object.0, u16::MAX, i.frame))
    }

    fn skill_done(
        &mut self,
        base: &mut Base,
        kind: SkillKind,
        result: SkillResult,
        i: Inputs<'_>,
    ) -> Option<ExecOutput> {
        if kind != SkillKind::Open {
            return Some(base.fail(FailReason::SkillRejected));
        }
        if result == SkillResult::Ok || self.seen_open(i) {
            // Look inside: one more frame so the contents are seen.
            Some(base.dwell(1, i.frame))
        } else {
            Some(base.fail(fail_reason(result)))
        }
    }
}
