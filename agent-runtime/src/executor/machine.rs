//! The action kinds, one [`ActionMachine`](super::base::ActionMachine) per
//! kind, stored inline in [`Machine`] (no allocation) and reached through
//! the one `match` in [`Machine::get`]. The hooks themselves live with the
//! mechanics that call them (`base.rs`), so no action file imports this one.

use super::base::ActionMachine;
use super::check::Check;
use super::explore::Explore;
use super::grab::Grab;
use super::put::Put;
use super::put_in::PutIn;
use super::replan::Replan;
use super::wait::Wait;
use shared_types::Action;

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
