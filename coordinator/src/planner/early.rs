//! Early Chain Insertion (realtime): when a robot starts the action before
//! its chain's final `replan`, the insertion is asked at once, on ŝ_t moved
//! on by that action, so the answer is there when the robot arrives. The
//! answer is held behind the `replan` ([`super::answer`]): used when nothing
//! new became known meanwhile, asked again when something did.

use super::{Planner, PlannerOutput};
use crate::reasoner::RequestKind;
use crate::space;
use shared_types::{Action, RobotId};

impl Planner {
    /// Called after `action` from `r`'s chain was dispatched.
    pub(super) fn maybe_insert_early(
        &mut self,
        r: RobotId,
        action: &Action,
        out: &mut Vec<PlannerOutput>,
    ) {
        if !(self.realtime && self.config.early_insertion) || self.config.mode.stepwise() {
            return;
        }
        if *action == Action::Wait || self.slots[r.index()].in_flight.is_some() {
            return;
        }
        let Some(c) = self.chains[r.index()].clone() else {
            return;
        };
        if c.remaining() != [Action::Replan] {
            return;
        }
        let mut predicted = self.state.clone();
        space::predict(&mut predicted, r, action);
        // The predicted ŝ is the one after the action: nothing runs then
        // (left set, planning on it would apply the action a second time).
        predicted.robots[r.index()].doing = None;
        self.metrics.early_insertions += 1;
        let kind = RequestKind::Insert { robot: r, chain: c };
        let ask = self.ask_on(kind, vec![r], None, predicted, true);
        out.push(ask);
    }
}
