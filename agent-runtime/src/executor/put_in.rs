//! `[putin] <class> (container)`: put the object in the other hand into this
//! held carry-container, where the robot stands.
//!
//! Phases: `Begin` -> `Skill` PutIntoHeld -> `Succeeded`. Never navigates.
//!
//! Budget: `action_budget_frames`. Fails: `NothingHeld` (the container is
//! not in hand, or the other hand is empty), `ContainerFull` (every carry
//! slot taken), `Timeout`, or the refused skill's reason (`fail_reason`).

use super::ExecOutput;
use super::base::Base;
use super::base::{ActionMachine, Inputs};
use super::common::fail_reason;
use shared_types::{FailReason, ObjectId, SkillKind, SkillResult};

/// State of one put-in action.
#[derive(Debug)]
pub(super) struct PutIn {
    /// The held carry-container.
    object: ObjectId,
}

impl PutIn {
    /// A fresh put-in into `object`.
    pub(super) fn new(object: ObjectId) -> PutIn {
        PutIn { object }
    }
}

impl ActionMachine for PutIn {
    fn begin(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        let frame = i.frame;
        let Some(hand) = frame.held.iter().position(|&h| h == self.object.0) else {
            return Some(base.fail(FailReason::NothingHeld));
        };
        let other = frame.held[1 - hand];
        if other == u16::MAX {
            return Some(base.fail(FailReason::NothingHeld));
        }
        if frame.carried.iter().all(|&c| c != u16::MAX) {
            return Some(base.fail(FailReason::ContainerFull));
        }
        Some(base.request(SkillKind::PutIntoHeld, self.object.0, other, frame))
    }

    fn skill_done(
        &mut self,
        base: &mut Base,
        _kind: SkillKind,
        result: SkillResult,
        _i: Inputs<'_>,
    ) -> Option<ExecOutput> {
        if result == SkillResult::Ok {
            Some(base.succeed())
        } else {
            Some(base.fail(fail_reason(result)))
        }
    }
}
