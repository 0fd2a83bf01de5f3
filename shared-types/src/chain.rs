//! Action Chains: action sequences bound to a sub-goal intention.

use crate::action::Action;
use crate::ids::{ObjectId, RoomId};
use serde::{Deserialize, Serialize};

/// The structured half of an intention: which goal predicates and which
/// objects/rooms a chain serves. Two chains conflict when their bindings
/// claim the same object or the same goal units; the validator decides that
/// without asking the LLM again.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SubGoal {
    /// Indices into the task's goal predicates.
    pub goals: Vec<usize>,
    /// Objects (targets, containers) the chain will touch.
    pub objects: Vec<ObjectId>,
    /// Rooms the chain will explore.
    pub rooms: Vec<RoomId>,
}

impl SubGoal {
    /// Whether two bindings claim a common object or room.
    pub fn overlaps(&self, other: &SubGoal) -> bool {
        self.objects.iter().any(|o| other.objects.contains(o))
            || self.rooms.iter().any(|r| other.rooms.contains(r))
    }

    /// Derives the binding from the chain's own actions (what the chain touches).
    pub fn from_actions(actions: &[Action], goals: Vec<usize>) -> SubGoal {
        let mut sg = SubGoal {
            goals,
            ..SubGoal::default()
        };
        for a in actions {
            match *a {
                Action::Grab { object, .. } | Action::Check { object, .. }
                    if !sg.objects.contains(&object) =>
                {
                    sg.objects.push(object);
                }
                Action::Explore { room, .. } if !sg.rooms.contains(&room) => {
                    sg.rooms.push(room);
                }
                _ => {}
            }
        }
        sg
    }
}

/// `{ intention, sub_goal, actions[], iteration }` of the paper: one robot's
/// committed plan, with a cursor at the next unexecuted action.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActionChain {
    /// The intention text the reasoner wrote.
    pub intention: String,
    /// The structured binding of that intention.
    pub sub_goal: SubGoal,
    /// The actions, possibly with `replan` placeholders.
    pub actions: Vec<Action>,
    /// Planning call that produced (or last rewrote) the chain: provenance.
    pub iteration: u32,
    /// Index of the next unexecuted action.
    pub cursor: usize,
}

/// The actions before the first `replan` (all of them without one): what a
/// plan commits to before it asks again.
pub fn until_replan(actions: &[Action]) -> &[Action] {
    let end = actions
        .iter()
        .position(|a| *a == Action::Replan)
        .unwrap_or(actions.len());
    &actions[..end]
}

impl ActionChain {
    /// A new chain with its cursor at the start.
    pub fn new(
        intention: impl Into<String>,
        sub_goal: SubGoal,
        actions: Vec<Action>,
        iteration: u32,
    ) -> Self {
        ActionChain {
            intention: intention.into(),
            sub_goal,
            actions,
            iteration,
            cursor: 0,
        }
    }

    /// The next unexecuted action.
    pub fn next(&self) -> Option<&Action> {
        self.actions.get(self.cursor)
    }

    /// Actions not yet executed, the next one first.
    pub fn remaining(&self) -> &[Action] {
        self.actions.get(self.cursor..).unwrap_or(&[])
    }

    /// The remaining actions the chain holds against teammates: those before
    /// its next `replan`. What lies behind that placeholder is tentative (it
    /// is planned again when something new turns up), so a teammate may serve
    /// it first and the chain passes it over. Right after the action before
    /// a `replan` is dispatched, nothing more is held.
    pub fn committed(&self) -> &[Action] {
        until_replan(self.remaining())
    }

    /// Actions already executed.
    pub fn executed(&self) -> &[Action] {
        &self.actions[..self.cursor.min(self.actions.len())]
    }

    /// Marks the next action executed.
    pub fn advance(&mut self) {
        if self.cursor < self.actions.len() {
            self.cursor += 1;
        }
    }

    /// No action left.
    pub fn is_exhausted(&self) -> bool {
        self.cursor >= self.actions.len()
    }

    /// Replaces everything from the cursor on (refinement and insertion keep
    /// the executed prefix).
    pub fn replace_remaining(&mut self, actions: Vec<Action>, iteration: u32) {
        self.actions.truncate(self.cursor);
        self.actions.extend(actions);
        self.iteration = iteration;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalog::RoomKind;
    use crate::ids::ClassId;

    #[test]
    fn cursor_and_replace() {
        let grab = Action::Grab {
            object: ObjectId(3),
            class: ClassId(3),
        };
        let explore = Action::Explore {
            room: RoomId(1),
            kind: RoomKind::Kitchen,
        };
        let mut c = ActionChain::new(
            "get apple",
            SubGoal::from_actions(&[explore, grab], vec![0]),
            vec![explore, Action::Replan],
            1,
        );
        assert_eq!(c.next(), Some(&explore));
        c.advance();
        assert_eq!(c.next(), Some(&Action::Replan));
        c.replace_remaining(vec![grab], 2);
        assert_eq!(c.executed(), &[explore]);
        assert_eq!(c.remaining(), &[grab]);
        assert_eq!(c.iteration, 2);
        c.advance();
        assert!(c.is_exhausted());
        c.advance();
        assert!(c.remaining().is_empty());
        assert_eq!(c.sub_goal.objects, vec![ObjectId(3)]);
        let other = SubGoal {
            objects: vec![ObjectId(3)],
            ..SubGoal::default()
        };
        assert!(c.sub_goal.overlaps(&other));
        assert!(!c.sub_goal.overlaps(&SubGoal::default()));
    }

    #[test]
    fn committed_ends_at_the_next_replan() {
        let explore = |r: u8| Action::Explore {
            room: RoomId(r),
            kind: RoomKind::Kitchen,
        };
        let grab = Action::Grab {
            object: ObjectId(3),
            class: ClassId(3),
        };
        let mut c = ActionChain::new(
            "search",
            SubGoal::default(),
            vec![explore(1), Action::Replan, explore(2), Action::Replan],
            1,
        );
        assert_eq!(c.committed(), &[explore(1)]);
        c.advance();
        assert!(
            c.committed().is_empty(),
            "behind the placeholder: tentative"
        );
        c.advance();
        assert_eq!(c.committed(), &[explore(2)]);
        c.advance();
        c.advance();
        assert!(c.committed().is_empty());
        let c = ActionChain::new("fetch", SubGoal::default(), vec![grab, explore(1)], 1);
        assert_eq!(c.committed(), c.remaining(), "no placeholder: all of it");
    }
}
