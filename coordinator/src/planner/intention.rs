//! Whether a chain's actions still do what its intention says. An answer
//! states the sub-goal each chain serves ("fetch plate (24), then deliver
//! to dishwasher (15)"); when something the intention names and that is
//! still to do has no action in the chain (a model that put a teammate's
//! step where its own pickup was, a repair that dropped a step), the chain
//! goes back as Chain Refinement before it runs, the mismatch named. This
//! is what intention binding gives over bare action sequences: without
//! intentions (`no-intention`) nothing says what a chain was for.
//!
//! Names are read in the `name (id)` form the prompt writes every object
//! and room in; a pair the estimate does not know (another name for the id,
//! an id nobody saw) is not read as a promise, so free text costs nothing.

use crate::memory::StateEstimate;
use crate::prompt::{obj_name, room_name};
use shared_types::catalog::class_name;
use shared_types::{Action, ActionChain, ObjectId, RoomId};

/// Something an intention names: an object (a target, a container) or a
/// room.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Named {
    Object(ObjectId),
    Room(RoomId),
}

/// The `name (id)` pairs of `text` that name an object or room the
/// estimate knows under that name, in order (repeats included).
fn named<'a>(s: &'a StateEstimate, text: &'a str) -> impl Iterator<Item = Named> + 'a {
    text.match_indices('(').filter_map(move |(open, _)| {
        let rest = &text[open + 1..];
        let digits = rest.len() - rest.trim_start_matches(|c: char| c.is_ascii_digit()).len();
        if digits == 0 || !rest[digits..].starts_with(')') {
            return None;
        }
        let id: u16 = rest[..digits].parse().ok()?;
        let before = text[..open].trim_end().trim_end_matches('>');
        let word = before
            .rsplit(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .next()
            .unwrap_or("");
        let is = |name: &str| !word.is_empty() && word.eq_ignore_ascii_case(name);
        let o = ObjectId(id);
        if s.objects.get(&o).is_some_and(|b| is(class_name(b.class)))
            || s.fixtures.get(&o).is_some_and(|f| is(class_name(f.class)))
        {
            return Some(Named::Object(o));
        }
        let room = u8::try_from(id).ok().map(RoomId)?;
        s.rooms
            .iter()
            .any(|r| r.id == room && is(r.kind.name()))
            .then_some(Named::Room(room))
    })
}

/// Whether `n` is still to do: a target not delivered, held by nobody (one
/// the robot holds is served: what follows is delivery) and not lost, a
/// closed container nobody looked into, an unexplored room.
fn still_to_do(s: &StateEstimate, n: Named) -> bool {
    match n {
        Named::Object(o) => {
            if let Some(b) = s.objects.get(&o) {
                let target = s.goals.iter().any(|g| g.class == b.class);
                return target && !b.at_goal && b.held_by.is_none() && !b.lost;
            }
            s.fixtures
                .get(&o)
                .is_some_and(|f| f.is_container && !f.open && !f.checked)
        }
        Named::Room(r) => s.rooms.iter().any(|x| x.id == r && !x.explored),
    }
}

/// Whether an action of `actions` does `n`: grabs, checks, puts into or
/// carries to the object, or explores the room.
fn touches(actions: &[Action], n: Named) -> bool {
    actions.iter().any(|a| match (n, *a) {
        (Named::Room(r), Action::Explore { room, .. }) => room == r,
        (Named::Object(o), a) => a.object() == Some(o),
        _ => false,
    })
}

/// What `c`'s intention names that is still to do and that no action of
/// the chain (done or to come) does, in order (repeats included).
fn unserved<'a>(s: &'a StateEstimate, c: &'a ActionChain) -> impl Iterator<Item = Named> + 'a {
    named(s, &c.intention).filter(|n| still_to_do(s, *n) && !touches(&c.actions, *n))
}

/// The first of [`unserved`]; `None` when the chain serves what it says.
/// Allocates nothing: it runs before every dispatch.
pub(super) fn first_unserved(s: &StateEstimate, c: &ActionChain) -> Option<Named> {
    unserved(s, c).next()
}

/// Every such thing once, written as the prompt names it (`plate (24)`),
/// for the refinement request.
pub(super) fn unserved_names(s: &StateEstimate, c: &ActionChain) -> String {
    let mut seen: Vec<Named> = Vec::new();
    for n in unserved(s, c) {
        if !seen.contains(&n) {
            seen.push(n);
        }
    }
    let name = |n: &Named| match *n {
        Named::Object(o) => obj_name(s, o),
        Named::Room(r) => room_name(s, r),
    };
    seen.iter().map(name).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::testkit::{self, Rep, seen};
    use shared_types::{SubGoal, SuiteKind};

    fn state() -> StateEstimate {
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 2, 0)).unwrap();
        let apples = [
            seen(10, "apple", 0, 1.0, 1.0),
            seen(11, "apple", 0, 4.0, 4.0),
        ];
        s.apply_report(&Rep::new(0, 0, 0, 1.0, 2.0).sees(&apples).0)
            .unwrap();
        s
    }

    fn chain(intention: &str, actions: &[&str]) -> ActionChain {
        let s = state();
        let texts: Vec<String> = actions.iter().map(|a| a.to_string()).collect();
        let (acts, errs) = crate::space::resolve_lenient(&s, &texts);
        assert!(errs.is_empty(), "{errs:?}");
        ActionChain::new(intention, SubGoal::default(), acts, 1)
    }

    /// A pickup the intention names and the chain lacks is found, with the
    /// name the prompt uses; one the chain does, or a room already explored
    /// by then, is not.
    #[test]
    fn a_named_pickup_the_chain_lacks_is_unserved() {
        let s = state();
        let c = chain(
            "fetch apple (10), then apple (11), then deliver to bed (0)",
            &[
                "[gograb] <apple> (10)",
                "[gocheck] <fridge> (1)",
                "[goput] <bed> (0)",
            ],
        );
        assert_eq!(first_unserved(&s, &c), Some(Named::Object(ObjectId(11))));
        assert_eq!(unserved_names(&s, &c), "apple (11)");
        let whole = chain(
            "fetch apple (10), then apple (11)",
            &["[gograb] <apple> (10)", "[gograb] <apple> (11)"],
        );
        assert_eq!(first_unserved(&s, &whole), None);
    }

    /// Rooms and containers are read too; a name that does not match the
    /// id (`apple (1)`: 1 is the fridge), an unknown id, or text without
    /// ids is not a promise.
    #[test]
    fn rooms_and_containers_are_read_and_loose_text_is_not() {
        let s = state();
        let c = chain(
            "explore <kitchen> (1), look inside fridge (1)",
            &["[goexplore] <bedroom> (2)"],
        );
        assert_eq!(first_unserved(&s, &c), Some(Named::Room(RoomId(1))));
        assert_eq!(unserved_names(&s, &c), "kitchen (1), fridge (1)");
        for loose in [
            "fetch apple (1) and the pen (99)",
            "search the house for apples",
            "fetch apple (10",
            "apple )10( (x11) (7) ()",
        ] {
            let c = chain(loose, &["[goexplore] <bedroom> (2)"]);
            assert_eq!(first_unserved(&s, &c), None, "{loose}");
        }
    }

    /// What is no longer to do is not asked for: a target a teammate holds,
    /// one delivered, a room explored.
    #[test]
    fn what_is_done_or_taken_is_not_unserved() {
        let mut s = state();
        let c = chain(
            "fetch apple (11), explore kitchen (1)",
            &["[gograb] <apple> (10)"],
        );
        assert_eq!(first_unserved(&s, &c), Some(Named::Object(ObjectId(11))));
        s.apply_report(&Rep::new(1, 1, 0, 4.0, 4.0).held(Some(11), None).0)
            .unwrap();
        assert_eq!(first_unserved(&s, &c), Some(Named::Room(RoomId(1))));
        s.rooms[1].explored = true;
        assert_eq!(first_unserved(&s, &c), None);
    }
}
