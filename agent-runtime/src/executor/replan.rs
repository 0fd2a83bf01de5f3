//! `replan`: a placeholder in a chain ("plan this part when the robot knows
//! more"). The coordinator never dispatches it (`space::feasible` rejects a
//! placeholder); a robot that gets one anyway fails it.
//!
//! Phases: `Begin` -> `Failed(UnknownTarget)` at once.
//!
//! Budget: `action_budget_frames` (never used).

use super::ExecOutput;
use super::base::Base;
use super::base::{ActionMachine, Inputs};
use shared_types::FailReason;

/// The replan placeholder (no state).
#[derive(Debug)]
pub(super) struct Replan;

impl ActionMachine for Replan {
    fn begin(&mut self, base: &mut Base, _i: Inputs<'_>) -> Option<ExecOutput> {
        Some(base.fail(FailReason::UnknownTarget))
    }
}
