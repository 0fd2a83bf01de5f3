//! What a report does: merged into ŝ_t, and a terminal status of the
//! current command moves the robot's slot on (success: ready for the next
//! action; failure: the action is barred, ŝ_t corrected for what the failure
//! says about the world, the chain's cursor stepped back for a Refine).

use super::{Phase, Planner, PlannerOutput};
use shared_types::{Action, ActionStatus, AgentReport, FailReason, RobotId};

impl Planner {
    /// Merges a report; a terminal status of the current command advances
    /// the chain (success) or schedules a refinement (failure).
    pub fn on_report(&mut self, report: &AgentReport) {
        let delta = match self.state.apply_report(report) {
            Ok(d) => d,
            Err(_) => {
                self.metrics.bad_reports += 1;
                return;
            }
        };
        self.dirty |= delta.changed();
        self.forget_holdings_of_lost();
        let r = report.robot as usize;
        let Ok(status) = report.status() else { return };
        if self.adopt(report) {
            return;
        }
        let slot = &mut self.slots[r];
        if report.command_seq != slot.seq || slot.handled == Some((slot.seq, status)) {
            return;
        }
        slot.handled = Some((slot.seq, status));
        match status {
            ActionStatus::Idle => {
                if slot.seq == 0 && slot.phase == Phase::Starting {
                    slot.phase = Phase::Ready;
                }
            }
            ActionStatus::Running => {}
            ActionStatus::Succeeded => {
                if slot.phase == Phase::Busy {
                    slot.phase = Phase::Ready;
                    let done = self.state.robots[r].doing.take();
                    match done {
                        Some(Action::Check { object, .. }) => {
                            if let Some(f) = self.state.fixtures.get_mut(&object) {
                                f.checked = true;
                                f.open = true;
                            }
                        }
                        Some(Action::Explore { room, .. }) => {
                            if let Some(x) = self.state.rooms.get_mut(room.index()) {
                                x.explored = true;
                            }
                        }
                        _ => {}
                    }
                    self.dirty = true;
                }
            }
            ActionStatus::Failed => {
                if slot.phase == Phase::Busy {
                    let reason = report.reason().unwrap_or(FailReason::None);
                    self.on_failure(RobotId(r as u8), reason);
                }
            }
        }
    }

    /// A robot's command failed: bar the action for it, correct ŝ_t for what
    /// the failure says, cancel its pending call and step its cursor back.
    fn on_failure(&mut self, robot: RobotId, reason: FailReason) {
        let r = robot.index();
        self.metrics.action_failures += 1;
        let failed = self.state.robots[r].doing.take();
        use FailReason as F;
        // Never the same action again at once for this robot; longer after
        // repeated failures. Other robots may still take it.
        // (A closed container or a teammate's hold changes ŝ_t instead.)
        if let Some(a) = failed
            && !matches!(a, Action::Wait | Action::Replan)
            && !matches!(reason, F::ContainerClosed | F::HeldByOther)
        {
            self.state.bar(robot, a);
        }
        match (failed, reason) {
            // Not where it was seen: lost, and its room is searched again.
            (Some(Action::Grab { object, .. }), F::NotFound | F::UnknownTarget) => {
                let room = self.state.objects.get(&object).and_then(|o| o.room);
                self.state.mark_lost(object);
                if let Some(x) = room.and_then(|rm| self.state.rooms.get_mut(rm.index())) {
                    x.explored = false;
                }
            }
            // Could not get there: the position is still good; the bar keeps
            // this robot away for a while and leaves it to the others.
            (Some(Action::Grab { object, .. }), F::HeldByOther) => {
                if let Some(o) = self.state.objects.get_mut(&object) {
                    o.held_by.get_or_insert(RobotId::NONE);
                }
            }
            (Some(Action::Grab { object, .. }), F::ContainerClosed) => {
                if let Some(c) = self.state.objects.get(&object).and_then(|o| o.inside)
                    && let Some(f) = self.state.fixtures.get_mut(&c)
                {
                    f.open = false;
                    f.checked = false;
                }
            }
            (
                Some(Action::Put { object, .. } | Action::Transport { object, .. }),
                F::ContainerClosed,
            ) => {
                if let Some(f) = self.state.fixtures.get_mut(&object) {
                    f.open = false;
                    f.checked = false;
                }
            }
            (Some(Action::Explore { room, .. }), F::Unreachable | F::Stuck | F::Timeout) => {
                if let Some(x) = self.state.rooms.get_mut(room.index()) {
                    x.explored = true;
                }
            }
            (Some(Action::Check { object, .. }), _) => {
                if let Some(f) = self.state.fixtures.get_mut(&object) {
                    f.checked = true;
                }
            }
            _ => {}
        }
        if self.slots[r].on_default.is_some() {
            // A default is nobody's plan: the call it waits on stands, the
            // chain is untouched; the next poll finds it another.
            self.end_default(robot);
            self.slots[r].phase = Phase::Ready;
            self.dirty = true;
            return;
        }
        self.cancel_for(robot);
        if let (Some(c), Some(f)) = (self.chains[r].as_mut(), failed)
            && c.cursor > 0
            && c.actions.get(c.cursor - 1) == Some(&f)
        {
            c.cursor -= 1;
        }
        let slot = &mut self.slots[r];
        slot.version += 1;
        slot.phase = Phase::Failed(crate::memory::update::fail_text(reason).replace('-', " "));
        self.dirty = true;
    }

    /// Cancels the request a robot is part of (it is no longer needed).
    pub(super) fn cancel_for(&mut self, robot: RobotId) {
        if let Some(id) = self.slots[robot.index()].in_flight
            && let Some(p) = self.pending.remove(&id)
        {
            for r in &p.robots {
                self.slots[r.index()].in_flight = None;
            }
            if self.construct_in_flight == Some(id) {
                self.construct_in_flight = None;
            }
            self.metrics.cancelled += 1;
            self.outbox.push(PlannerOutput::Cancel(id));
        }
    }
}
