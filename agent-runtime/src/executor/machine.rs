//! The seam between the shared mechanics ([`super::base`]) and the action
//! kinds: one [`ActionMachine`] per kind, stored inline in [`Machine`] (no
//! allocation) and reached through the one `match` in [`Machine::get`].

use super::ExecConfig;
use super::ExecOutput;
use super::base::Base;
use super::check::Check;
use super::explore::Explore;
use super::grab::Grab;
use super::put::Put;
use super::put_in::PutIn;
use super::replan::Replan;
use super::wait::Wait;
use crate::map::Map;
use crate::nav::GoalRegion;
use crate::sightings::Sightings;
use shared_types::{Action, FailReason, SensorFrame, SkillKind, SkillResult};
use std::ops::ControlFlow;

/// What one tick sees: bundled so every hook takes the same three inputs.
#[derive(Debug, Clone, Copy)]
pub(super) struct Inputs<'a> {
    /// The building map.
    pub(super) map: &'a Map,
    /// What the robot has seen so far.
    pub(super) seen: &'a Sightings,
    /// The validated frame of this tick.
    pub(super) frame: &'a SensorFrame,
}

/// One action kind's state machine: the hooks the shared phases call.
///
/// A hook returning `None` has changed the phase and wants another pass in
/// the same tick; `Some(out)` is this tick's output. The defaults are what
/// an action that never navigates, dwells or requests a skill should do if
/// that ever happened anyway.
pub(super) trait ActionMachine {
    /// Frames the action may take before it fails with `Timeout`.
    fn budget(&self, config: &ExecConfig) -> u64 {
        config.action_budget_frames
    }

    /// Every running tick, before the phase passes (after the budget check).
    fn observe(&mut self, _i: Inputs<'_>) {}

    /// `Begin`: check preconditions and start the first phase.
    fn begin(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput>;

    /// `Go`, before arrival is checked: `Break` ends or redirects the trip.
    fn en_route(
        &mut self,
        _base: &mut Base,
        _goal: GoalRegion,
        _i: Inputs<'_>,
    ) -> ControlFlow<Option<ExecOutput>> {
        ControlFlow::Continue(())
    }

    /// `Go` reached its goal region.
    fn arrived(&mut self, base: &mut Base, _i: Inputs<'_>) -> Option<ExecOutput> {
        Some(base.fail(FailReason::UnknownTarget))
    }

    /// `Skill`: the HAL echoed the request of `kind` with `result`.
    fn skill_done(
        &mut self,
        base: &mut Base,
        _kind: SkillKind,
        _result: SkillResult,
        _i: Inputs<'_>,
    ) -> Option<ExecOutput> {
        Some(base.fail(FailReason::SkillRejected))
    }

    /// `Dwell` is over.
    fn dwell_done(&mut self, base: &mut Base, _i: Inputs<'_>) -> Option<ExecOutput> {
        Some(base.succeed())
    }
}

/// The current action's machine, by kind; `Idle` before the first command.
/// Inline on purpose: `Explore` carries its coverage bitmap (~2.3 kB, as the
/// executor always did), and boxing it would allocate on every offer.
#[expect(
    clippy::large_enum_variant,
    reason = "no allocation on offer; one executor per robot"
)]
#[derive(Debug)]
pub(super) enum Machine {
    /// No command accepted yet.
    Idle,
    /// `[goexplore]`.
    Explore(Explore),
    /// `[gocheck]`.
    Check(Check),
    /// `[gograb]`.
    Grab(Grab),
    /// `[goput]` and `[transport]`: the same machine.
    Put(Put),
    /// `[putin]`.
    PutIn(PutIn),
    /// `[wait]`.
    Wait(Wait),
    /// `replan`.
    Replan(Replan),
}

impl Machine {
    /// A fresh machine for `action`.
    pub(super) fn new(action: Action) -> Machine {
        match action {
            Action::Explore { room, .. } => Machine::Explore(Explore::new(room)),
            Action::Check { object, .. } => Machine::Check(Check::new(object)),
            Action::Grab { object, .. } => Machine::Grab(Grab::new(object)),
            Action::Put { object, class } | Action::Transport { object, class } => {
                Machine::Put(Put::new(object, class))
            }
            Action::PutIn { object, .. } => Machine::PutIn(PutIn::new(object)),
            Action::Wait => Machine::Wait(Wait),
            Action::Replan => Machine::Replan(Replan),
        }
    }

    /// The one dispatch: the machine to drive, `None` when idle.
    pub(super) fn get(&mut self) -> Option<&mut dyn ActionMachine> {
        match self {
            Machine::Idle => None,
            Machine::Explore(m) => Some(m),
            Machine::Check(m) => Some(m),
            Machine::Grab(m) => Some(m),
            Machine::Put(m) => Some(m),
            Machine::PutIn(m) => Some(m),
            Machine::Wait(m) => Some(m),
            Machine::Replan(m) => Some(m),
        }
    }
}
