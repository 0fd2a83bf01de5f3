//! Chains that contradict themselves are cut where they do: an answer's
//! actions are played forward on ŝ_t (`space::predict`), and at the first
//! later action the chain's own earlier actions make infeasible (a second
//! grab of what is already in hand, a grab with both hands full, a put with
//! nothing held, a put into a full container) the rest is replaced by one
//! `replan`. The robot runs the consistent prefix and a Chain Insertion
//! asks again on the state it then has, instead of a Chain Refinement of a
//! chain that was never going to hold (a small model at temperature 0
//! answers the same refinement identically, so that loop never ends).
//! A later search the chain already made (a room explored twice, a
//! container checked twice) is dropped: proactive re-validation would
//! otherwise ask a refinement about each repeat. Reasons that depend on the
//! world, not on the chain (an unknown object, a closed container, a
//! teammate's hands), are left to validation before each step, as the
//! paper has it.

use crate::memory::StateEstimate;
use crate::space::{Infeasible, after_running, feasible, predict};
use shared_types::{Action, RobotId};

/// Whether `e` follows from the chain's own earlier actions alone.
fn self_contradiction(e: &Infeasible) -> bool {
    matches!(
        e,
        Infeasible::AlreadyHeld(_)
            | Infeasible::HandsFull
            | Infeasible::NothingHeld
            | Infeasible::ContainerFull(_)
    )
}

/// Cuts `actions` (starting from `robot`'s state in `state`, after the
/// action it is running, if any) at the first action, past the first, that
/// its predecessors make infeasible; the cut part becomes one `replan`.
/// Later explorations of explored rooms and checks of checked containers
/// are dropped. Returns the reason of the cut (or of the first drop), if
/// any. The first action is left to validation (the world may change
/// before it runs).
pub(crate) fn trim_self_contradictions(
    state: &StateEstimate,
    robot: RobotId,
    actions: &mut Vec<Action>,
) -> Option<Infeasible> {
    let mut s = after_running(state, robot);
    let mut k = 0;
    let mut dropped = None;
    while k < actions.len() {
        let a = actions[k];
        if k > 0 && a != Action::Replan && a != Action::Wait {
            match feasible(&s, robot, &a) {
                Err(e) if self_contradiction(&e) => {
                    actions.truncate(k);
                    actions.push(Action::Replan);
                    return Some(e);
                }
                // A search the chain (or a teammate) already did is a
                // no-op: dropped, the rest kept.
                Err(e @ (Infeasible::AlreadyExplored(_) | Infeasible::AlreadyChecked(_))) => {
                    actions.remove(k);
                    dropped.get_or_insert(e);
                    continue;
                }
                _ => {}
            }
        }
        predict(&mut s, robot, &a);
        k += 1;
    }
    dropped
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::testkit::{self, Rep, cls, seen};
    use shared_types::{ObjectId, SuiteKind};

    /// Robot 0 in room 0 sees two apples, a pen and a basket.
    fn state() -> StateEstimate {
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 2, 1)).unwrap();
        let sights = [
            seen(10, "apple", 0, 1.0, 1.0),
            seen(11, "pen", 0, 2.0, 1.0),
            seen(12, "apple", 0, 3.0, 1.0),
        ];
        s.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).sees(&sights).0)
            .unwrap();
        s
    }

    fn grab(id: u16, c: &str) -> Action {
        Action::Grab {
            object: ObjectId(id),
            class: cls(c),
        }
    }

    fn bed() -> Action {
        Action::Transport {
            object: ObjectId(0),
            class: cls("bed"),
        }
    }

    #[test]
    fn a_second_grab_of_the_same_object_is_cut_to_a_replan() {
        let s = state();
        let mut chain = vec![grab(10, "apple"), grab(10, "apple"), bed()];
        let why = trim_self_contradictions(&s, RobotId(0), &mut chain);
        assert_eq!(why, Some(Infeasible::AlreadyHeld(ObjectId(10))));
        assert_eq!(chain, vec![grab(10, "apple"), Action::Replan]);
    }

    #[test]
    fn a_third_grab_with_both_hands_full_is_cut() {
        let s = state();
        let mut chain = vec![grab(10, "apple"), grab(11, "pen"), grab(12, "apple")];
        let why = trim_self_contradictions(&s, RobotId(0), &mut chain);
        assert_eq!(why, Some(Infeasible::HandsFull));
        assert_eq!(chain.len(), 3);
        assert_eq!(chain[2], Action::Replan);
    }

    #[test]
    fn a_put_with_nothing_held_is_cut_after_the_delivery() {
        let s = state();
        let mut chain = vec![grab(10, "apple"), bed(), bed()];
        let why = trim_self_contradictions(&s, RobotId(0), &mut chain);
        assert_eq!(why, Some(Infeasible::NothingHeld));
        assert_eq!(chain, vec![grab(10, "apple"), bed(), Action::Replan]);
    }

    #[test]
    fn a_consistent_chain_and_an_infeasible_first_action_are_left_alone() {
        let s = state();
        let consistent = vec![grab(10, "apple"), grab(11, "pen"), bed(), grab(12, "apple")];
        let mut chain = consistent.clone();
        assert_eq!(trim_self_contradictions(&s, RobotId(0), &mut chain), None);
        assert_eq!(chain, consistent);
        // the first action is validation's business before the step
        let mut chain = vec![bed(), grab(10, "apple")];
        assert_eq!(trim_self_contradictions(&s, RobotId(0), &mut chain), None);
        assert_eq!(chain.len(), 2);
    }

    #[test]
    fn a_repeated_exploration_is_dropped_and_the_rest_kept() {
        let s = state();
        let room = |i: u8| Action::Explore {
            room: shared_types::RoomId(i),
            kind: s.rooms[i as usize].kind,
        };
        let mut chain = vec![room(1), room(1), room(1), room(2)];
        let why = trim_self_contradictions(&s, RobotId(0), &mut chain);
        assert!(
            matches!(why, Some(Infeasible::AlreadyExplored(_))),
            "{why:?}"
        );
        assert_eq!(chain, vec![room(1), room(2)]);
    }

    #[test]
    fn the_running_action_counts_as_done() {
        let mut s = state();
        // robot 0 is still grabbing the apple: a grab of it again is cut
        s.robots[0].doing = Some(grab(10, "apple"));
        let mut chain = vec![grab(11, "pen"), grab(10, "apple")];
        let why = trim_self_contradictions(&s, RobotId(0), &mut chain);
        assert_eq!(why, Some(Infeasible::AlreadyHeld(ObjectId(10))));
        assert_eq!(chain, vec![grab(11, "pen"), Action::Replan]);
    }
}
