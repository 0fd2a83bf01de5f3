//! `[goput] <class> (location)` and `[transport] <class> (location)`: go to
//! a location and put down everything held there. The two verbs differ for
//! the coordinator (any location vs the goal location), not for the robot,
//! so they share this machine.
//!
//! Phases: `Begin` -> `Go` (within reach of the location: furniture from the
//! map, else where it was seen, else the hint) -> `Skill` Open (only for a
//! closed container not seen open) -> `Skill` PutOn/PutIn once per held
//! target and per object in a held carry-container (the container stays in
//! hand; see `fill_put_queue`) -> `Succeeded`. Objects no longer held are
//! skipped.
//!
//! Budget: `action_budget_frames`. Fails: `NothingHeld` (nothing to put at
//! `Begin`), `UnknownTarget` (location unknown), `Unreachable`, `Stuck`,
//! `Timeout`, or a refused skill's reason (`fail_reason`).

use super::ExecOutput;
use super::base::Base;
use super::base::{ActionMachine, Inputs};
use super::common::{PutMode, fail_reason, fill_put_queue, put_mode};
use shared_types::catalog::{self, role};
use shared_types::messages::seen_flags;
use shared_types::{ClassId, FailReason, ObjectId, SensorFrame, SkillKind, SkillResult};

/// State of one put or transport action.
#[derive(Debug)]
pub(super) struct Put {
    /// The location.
    object: ObjectId,
    /// Its class as the command named it (the map's or a sighting's wins).
    class: ClassId,
    /// Objects still to put down, in order.
    queue: heapless::Vec<u16, 5>,
    /// Whether this action opened the location.
    opened: bool,
}

impl Put {
    /// A fresh put at `object` of class `class`.
    pub(super) fn new(object: ObjectId, class: ClassId) -> Put {
        Put {
            object,
            class,
            queue: heapless::Vec::new(),
            opened: false,
        }
    }

    /// Requests the next put of a still-held object, or succeeds when none
    /// is left.
    fn next_put(&mut self, base: &mut Base, mode: PutMode, frame: &SensorFrame) -> ExecOutput {
        // Skip anything no longer held (dropped, or put by an earlier request).
        while let Some(&id) = self.queue.first() {
            let held = frame.held.contains(&id) || frame.carried.contains(&id);
            if held {
                let kind = if mode == PutMode::On {
                    SkillKind::PutOn
                } else {
                    SkillKind::PutIn
                };
                return base.request(kind, self.object.0, id, frame);
            }
            self.queue.remove(0);
        }
        base.succeed()
    }
}

impl ActionMachine for Put {
    fn begin(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        if fill_put_queue(&mut self.queue, i.frame, i.seen) == 0 {
            return Some(base.fail(FailReason::NothingHeld));
        }
        let Some(goal) = base.location_region(self.object.0, i.map, i.seen) else {
            return Some(base.fail(FailReason::UnknownTarget));
        };
        base.navigate(goal, i.map, i.frame)
    }

    fn arrived(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        let (map, seen, frame) = (i.map, i.seen, i.frame);
        let location = self.object.0;
        fill_put_queue(&mut self.queue, frame, seen);
        let mode = put_mode(location, self.class, map, seen);
        let closed = map
            .furniture(location)
            .and_then(|f| catalog::class(ClassId(f.class)))
            .is_some_and(|c| c.has(role::CLOSED));
        let known_open = seen
            .get(location)
            .is_some_and(|s| s.flags & seen_flags::OPEN != 0);
        if mode == PutMode::In && closed && !known_open && !self.opened {
            return Some(base.request(SkillKind::Open, location, u16::MAX, frame));
        }
        Some(self.next_put(base, mode, frame))
    }

    fn skill_done(
        &mut self,
        base: &mut Base,
        kind: SkillKind,
        result: SkillResult,
        i: Inputs<'_>,
    ) -> Option<ExecOutput> {
        if result != SkillResult::Ok {
            return Some(base.fail(fail_reason(result)));
        }
        if kind == SkillKind::Open {
            self.opened = true;
        } else if !self.queue.is_empty() {
            self.queue.remove(0);
        }
        let mode = put_mode(self.object.0, self.class, i.map, i.seen);
        Some(self.next_put(base, mode, i.frame))
    }
}
