//! The dynamic action space A(ŝ_t): which actions a robot can take under the
//! current state estimate, why an action is infeasible, the predicted effect
//! of an action (to validate the rest of a chain), and the single place where
//! reasoner text becomes typed actions.

use crate::memory::StateEstimate;
use serde::{Deserialize, Serialize};
use shared_types::catalog::{self, role};
use shared_types::physical::CONTAINER_CAPACITY;
use shared_types::{Action, ObjectId, ParseError, RobotId, RoomId, parse_action};
use thiserror::Error;

/// Why an action's precondition is false under ŝ_t. Quoted in refinement prompts.
#[derive(Clone, Debug, PartialEq, Eq, Error, Serialize, Deserialize)]
pub enum Infeasible {
    /// No such robot.
    #[error("robot {0} is not in the team")]
    UnknownRobot(RobotId),
    /// No such room.
    #[error("room {0} does not exist")]
    UnknownRoom(RoomId),
    /// The id is not a known object.
    #[error("object {0} is unknown (never seen)")]
    UnknownObject(ObjectId),
    /// The object was not found where it was last seen.
    #[error("position of object {0} is unknown (not found where last seen)")]
    PositionUnknown(ObjectId),
    /// Another robot holds it.
    #[error("object {0} is held by another robot")]
    HeldByOther(ObjectId),
    /// This robot holds it already.
    #[error("object {0} is already in hand")]
    AlreadyHeld(ObjectId),
    /// Both hands hold something.
    #[error("both hands are full")]
    HandsFull,
    /// The action needs something in hand.
    #[error("nothing is held")]
    NothingHeld,
    /// The object lies in a closed container, or the location is a closed container.
    #[error("container {0} is closed; check it first")]
    ContainerClosed(ObjectId),
    /// `gocheck` on something that is not a closed container.
    #[error("object {0} is not a closed container")]
    NotAContainer(ObjectId),
    /// `putin` into something that is not a held carry-container.
    #[error("object {0} is not a carry-container in hand")]
    NotACarryContainer(ObjectId),
    /// The carried container has no room left.
    #[error("container {0} is full")]
    ContainerFull(ObjectId),
    /// Furniture and closed containers cannot be picked up.
    #[error("object {0} is furniture and cannot be grabbed")]
    NotGrabbable(ObjectId),
    /// `goput`/`transport` to something that is not furniture or a container.
    #[error("object {0} is not a place to put things")]
    NotALocation(ObjectId),
    /// The room is explored already.
    #[error("room {0} is already explored")]
    AlreadyExplored(RoomId),
    /// The container is open or was checked already.
    #[error("container {0} was already checked")]
    AlreadyChecked(ObjectId),
    /// The object already satisfies a goal where it lies.
    #[error("object {0} is already at its goal")]
    AlreadyAtGoal(ObjectId),
    /// `replan` is a placeholder, never executed.
    #[error("replan is a placeholder, not an executable action")]
    Placeholder,
    /// This robot failed at this very action recently; another robot may try.
    #[error("this robot failed at this action recently; another robot or another action")]
    RecentlyFailed,
}

impl Infeasible {
    /// Kebab-case name for metrics.
    pub fn kind(&self) -> &'static str {
        match self {
            Infeasible::UnknownRobot(_) => "unknown-robot",
            Infeasible::UnknownRoom(_) => "unknown-room",
            Infeasible::UnknownObject(_) => "unknown-object",
            Infeasible::PositionUnknown(_) => "position-unknown",
            Infeasible::HeldByOther(_) => "held-by-other",
            Infeasible::AlreadyHeld(_) => "already-held",
            Infeasible::HandsFull => "hands-full",
            Infeasible::NothingHeld => "nothing-held",
            Infeasible::ContainerClosed(_) => "container-closed",
            Infeasible::NotAContainer(_) => "not-a-container",
            Infeasible::NotACarryContainer(_) => "not-a-carry-container",
            Infeasible::ContainerFull(_) => "container-full",
            Infeasible::NotGrabbable(_) => "not-grabbable",
            Infeasible::NotALocation(_) => "not-a-location",
            Infeasible::AlreadyExplored(_) => "already-explored",
            Infeasible::AlreadyChecked(_) => "already-checked",
            Infeasible::AlreadyAtGoal(_) => "already-at-goal",
            Infeasible::Placeholder => "placeholder",
            Infeasible::RecentlyFailed => "recently-failed",
        }
    }
}

fn is_carry(state: &StateEstimate, id: ObjectId) -> bool {
    state
        .objects
        .get(&id)
        .and_then(|o| catalog::class(o.class))
        .is_some_and(|c| c.has(role::CARRY))
}

/// Checks `action`'s preconditions for `robot` under ŝ_t.
pub fn feasible(state: &StateEstimate, robot: RobotId, action: &Action) -> Result<(), Infeasible> {
    let rb = state
        .robots
        .get(robot.index())
        .ok_or(Infeasible::UnknownRobot(robot))?;
    let held: Vec<ObjectId> = rb.held.iter().flatten().copied().collect();
    if state.is_barred(robot, action) {
        return Err(Infeasible::RecentlyFailed);
    }
    match *action {
        Action::Explore { room, .. } => {
            let r = state
                .rooms
                .get(room.index())
                .ok_or(Infeasible::UnknownRoom(room))?;
            if r.explored {
                return Err(Infeasible::AlreadyExplored(room));
            }
            Ok(())
        }
        Action::Check { object, .. } => {
            let f = state
                .fixtures
                .get(&object)
                .ok_or(if state.objects.contains_key(&object) {
                    Infeasible::NotAContainer(object)
                } else {
                    Infeasible::UnknownObject(object)
                })?;
            if !f.is_container {
                return Err(Infeasible::NotAContainer(object));
            }
            if f.open || f.checked {
                return Err(Infeasible::AlreadyChecked(object));
            }
            Ok(())
        }
        Action::Grab { object, .. } => {
            if state.fixtures.contains_key(&object) {
                return Err(Infeasible::NotGrabbable(object));
            }
            let o = state
                .objects
                .get(&object)
                .ok_or(Infeasible::UnknownObject(object))?;
            match o.held_by {
                Some(h) if h == robot => return Err(Infeasible::AlreadyHeld(object)),
                Some(_) => return Err(Infeasible::HeldByOther(object)),
                None => {}
            }
            if o.lost {
                return Err(Infeasible::PositionUnknown(object));
            }
            if let Some(c) = state.hidden_in(object) {
                return Err(Infeasible::ContainerClosed(c));
            }
            if o.at_goal {
                return Err(Infeasible::AlreadyAtGoal(object));
            }
            if held.len() >= 2 {
                return Err(Infeasible::HandsFull);
            }
            Ok(())
        }
        Action::Put { object, .. } | Action::Transport { object, .. } => {
            let f = state
                .fixtures
                .get(&object)
                .ok_or(if state.objects.contains_key(&object) {
                    Infeasible::NotALocation(object)
                } else {
                    Infeasible::UnknownObject(object)
                })?;
            if f.is_container && !f.open {
                return Err(Infeasible::ContainerClosed(object));
            }
            if held.is_empty() {
                return Err(Infeasible::NothingHeld);
            }
            Ok(())
        }
        Action::PutIn { object, .. } => {
            if !held.contains(&object) || !is_carry(state, object) {
                return Err(
                    if state.objects.contains_key(&object) || state.fixtures.contains_key(&object) {
                        Infeasible::NotACarryContainer(object)
                    } else {
                        Infeasible::UnknownObject(object)
                    },
                );
            }
            if !held.iter().any(|h| *h != object) {
                return Err(Infeasible::NothingHeld);
            }
            if rb.carried.len() >= CONTAINER_CAPACITY {
                return Err(Infeasible::ContainerFull(object));
            }
            Ok(())
        }
        Action::Wait => Ok(()),
        Action::Replan => Err(Infeasible::Placeholder),
    }
}

/// A(ŝ_t) for one robot: every feasible action worth offering, `[wait]` last.
pub fn action_space(state: &StateEstimate, robot: RobotId) -> Vec<Action> {
    let mut out = candidates(state);
    out.retain(|a| feasible(state, robot, a).is_ok());
    out.push(Action::Wait);
    out
}

/// Every action the grammar can form over the ids ŝ_t knows (rooms,
/// containers, objects, goal locations), feasible now or not: what a chain
/// may hold after its first action (constrained decoding's later positions).
/// `[wait]` and `replan` are not included.
pub fn candidates(state: &StateEstimate) -> Vec<Action> {
    let mut out = Vec::new();
    for r in &state.rooms {
        out.push(Action::Explore {
            room: r.id,
            kind: r.kind,
        });
    }
    for f in state.fixtures.values().filter(|f| f.is_container) {
        out.push(Action::Check {
            object: f.id,
            class: f.class,
        });
    }
    for o in state.objects.values() {
        out.push(Action::Grab {
            object: o.id,
            class: o.class,
        });
        out.push(Action::PutIn {
            object: o.id,
            class: o.class,
        });
    }
    let mut locations: Vec<ObjectId> = state.goals.iter().map(|g| g.location).collect();
    locations.sort();
    locations.dedup();
    for l in locations {
        if let Some(f) = state.fixtures.get(&l) {
            out.push(Action::Put {
                object: f.id,
                class: f.class,
            });
            out.push(Action::Transport {
                object: f.id,
                class: f.class,
            });
        }
    }
    out
}

/// A copy of ŝ_t moved on by the action `robot` is running, if any: the
/// state the rest of its chain starts from.
pub fn after_running(state: &StateEstimate, robot: RobotId) -> StateEstimate {
    let mut s = state.clone();
    if let Some(d) = s.robots.get(robot.index()).and_then(|rb| rb.doing) {
        predict(&mut s, robot, &d);
    }
    s
}

/// Applies the expected effect of `action` by `robot` to a copy of ŝ_t, so
/// the rest of a chain can be validated before the robot gets there.
pub fn predict(state: &mut StateEstimate, robot: RobotId, action: &Action) {
    let Some(rb) = state.robots.get(robot.index()) else {
        return;
    };
    let mut rb = rb.clone();
    let goto = |s: &StateEstimate, id: ObjectId| s.locate(id);
    match *action {
        Action::Explore { room, .. } => {
            if let Some(r) = state.rooms.get_mut(room.index()) {
                r.explored = true;
            }
            if let Some((x, y)) = state.room_center(room) {
                rb.pose.x = x;
                rb.pose.y = y;
                rb.room = Some(room);
            }
        }
        Action::Check { object, .. } => {
            if let Some((room, x, y)) = goto(state, object) {
                rb.pose.x = x;
                rb.pose.y = y;
                rb.room = room;
            }
            if let Some(f) = state.fixtures.get_mut(&object) {
                f.open = true;
                f.checked = true;
            }
        }
        Action::Grab { object, .. } => {
            if let Some((room, x, y)) = goto(state, object) {
                rb.pose.x = x;
                rb.pose.y = y;
                rb.room = room;
            }
            if let Some(slot) = rb.held.iter_mut().find(|h| h.is_none()) {
                *slot = Some(object);
                if let Some(o) = state.objects.get_mut(&object) {
                    o.held_by = Some(robot);
                    o.room = None;
                    o.inside = None;
                    o.on = None;
                }
            }
        }
        Action::PutIn { object, .. } => {
            if let Some(slot) = rb.held.iter_mut().find(|h| h.is_some_and(|h| h != object))
                && let Some(o) = slot.take()
            {
                rb.carried.push(o);
            }
        }
        Action::Put { object, .. } | Action::Transport { object, .. } => {
            if let Some((room, x, y)) = goto(state, object) {
                rb.pose.x = x;
                rb.pose.y = y;
                rb.room = room;
            }
            let inside = state.fixtures.get(&object).is_some_and(|f| f.is_container);
            let dropped: Vec<ObjectId> = rb
                .held
                .iter()
                .flatten()
                .copied()
                .chain(rb.carried.iter().copied())
                .collect();
            rb.held = [None, None];
            rb.carried.clear();
            for id in dropped {
                if let Some(o) = state.objects.get_mut(&id) {
                    o.held_by = None;
                    o.room = rb.room;
                    o.pos = [rb.pose.x, rb.pose.y, o.pos[2]];
                    o.inside = inside.then_some(object);
                    o.on = (!inside).then_some(object);
                }
            }
            state.update_goals();
        }
        Action::Wait | Action::Replan => {}
    }
    state.robots[robot.index()] = rb;
}

/// Why one proposed action text was rejected.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("action {index} `{text}`: {error}")]
pub struct ProposalError {
    /// Position in the proposed chain (0-based).
    pub index: usize,
    /// The text as written.
    pub text: String,
    /// The parser's reason.
    pub error: ParseError,
}

impl ProposalError {
    /// Kebab-case name of the reason, for metrics.
    pub fn kind(&self) -> &'static str {
        match self.error {
            ParseError::Empty => "parse:empty",
            ParseError::UnknownVerb(_) => "parse:unknown-verb",
            ParseError::MissingTarget(_) => "parse:missing-target",
            ParseError::BadId(_) => "parse:bad-id",
            ParseError::UnknownName(_) => "parse:unknown-name",
            ParseError::Ambiguous { .. } => "parse:ambiguous",
            ParseError::NameMismatch { .. } => "parse:name-mismatch",
            ParseError::UnknownId(_) => "parse:unknown-id",
            ParseError::Trailing(_) => "parse:trailing",
        }
    }
}

/// Parses every string of a proposal; returns the actions that parsed and the
/// errors of those that did not (the planner drops and counts those).
pub fn resolve_lenient(
    state: &StateEstimate,
    texts: &[String],
) -> (Vec<Action>, Vec<ProposalError>) {
    let names = state.name_table();
    let mut ok = Vec::new();
    let mut errs = Vec::new();
    for (index, text) in texts.iter().enumerate() {
        match parse_action(text, &names) {
            Ok(a) => ok.push(a),
            Err(error) => errs.push(ProposalError {
                index,
                text: text.clone(),
                error,
            }),
        }
    }
    (ok, errs)
}

/// Turns a proposal's texts into actions against the names known in ŝ_t;
/// all errors are returned so a repair prompt can quote them. `_robot` is
/// kept in the signature so per-robot name scopes can be added later.
pub fn resolve_proposal(
    state: &StateEstimate,
    _robot: RobotId,
    texts: &[String],
) -> Result<Vec<Action>, Vec<ProposalError>> {
    let (ok, errs) = resolve_lenient(state, texts);
    if errs.is_empty() { Ok(ok) } else { Err(errs) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::testkit::{self, Rep, cls, seen};
    use shared_types::catalog::RoomKind;
    use shared_types::{ClassId, SuiteKind, seen_flags};

    fn state() -> StateEstimate {
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 2, 1)).unwrap();
        let mut other = seen(13, "apple", u8::MAX, 0.0, 0.0);
        other.flags = seen_flags::HELD_BY_OTHER;
        let mut in_fridge = seen(14, "apple", 1, 7.5, 4.0);
        in_fridge.inside = 1;
        let sights = [
            seen(10, "apple", 0, 1.0, 1.0),
            seen(11, "pen", 0, 2.0, 1.0),
            seen(12, "wicker_basket", 0, 3.0, 1.0),
            other,
        ];
        s.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).sees(&sights).0)
            .unwrap();
        // The fridge was seen open with the apple inside, then closed.
        s.apply_report(&Rep::new(1, 1, 1, 7.0, 2.0).sees(&[in_fridge]).0)
            .unwrap();
        s.fixtures.get_mut(&ObjectId(1)).unwrap().open = false;
        s.fixtures.get_mut(&ObjectId(1)).unwrap().checked = false;
        s
    }

    fn grab(id: u16, c: &str) -> Action {
        Action::Grab {
            object: ObjectId(id),
            class: cls(c),
        }
    }

    #[test]
    fn each_precondition_is_checked() {
        let mut s = state();
        let r0 = RobotId(0);
        let bed = ObjectId(0);
        let bedc = cls("bed");
        let kitchen = Action::Explore {
            room: RoomId(1),
            kind: RoomKind::Kitchen,
        };
        assert_eq!(feasible(&s, r0, &kitchen), Ok(()));
        assert_eq!(
            feasible(&s, RobotId(5), &kitchen),
            Err(Infeasible::UnknownRobot(RobotId(5)))
        );
        assert_eq!(
            feasible(
                &s,
                r0,
                &Action::Explore {
                    room: RoomId(9),
                    kind: RoomKind::Kitchen
                }
            ),
            Err(Infeasible::UnknownRoom(RoomId(9)))
        );
        s.rooms[1].explored = true;
        assert_eq!(
            feasible(&s, r0, &kitchen),
            Err(Infeasible::AlreadyExplored(RoomId(1)))
        );
        assert_eq!(feasible(&s, r0, &grab(10, "apple")), Ok(()));
        assert_eq!(
            feasible(&s, r0, &grab(99, "apple")),
            Err(Infeasible::UnknownObject(ObjectId(99)))
        );
        assert_eq!(
            feasible(&s, r0, &grab(13, "apple")),
            Err(Infeasible::HeldByOther(ObjectId(13)))
        );
        assert_eq!(
            feasible(&s, r0, &grab(14, "apple")),
            Err(Infeasible::ContainerClosed(ObjectId(1)))
        );
        assert_eq!(
            feasible(&s, r0, &grab(0, "bed")),
            Err(Infeasible::NotGrabbable(bed))
        );
        let fridge = Action::Check {
            object: ObjectId(1),
            class: cls("fridge"),
        };
        assert_eq!(feasible(&s, r0, &fridge), Ok(()));
        assert_eq!(
            feasible(
                &s,
                r0,
                &Action::Check {
                    object: bed,
                    class: bedc
                }
            ),
            Err(Infeasible::NotAContainer(bed))
        );
        let put = Action::Transport {
            object: bed,
            class: bedc,
        };
        assert_eq!(feasible(&s, r0, &put), Err(Infeasible::NothingHeld));
        assert_eq!(
            feasible(
                &s,
                r0,
                &Action::Put {
                    object: ObjectId(10),
                    class: cls("apple")
                }
            ),
            Err(Infeasible::NotALocation(ObjectId(10)))
        );
        let putin = Action::PutIn {
            object: ObjectId(12),
            class: cls("wicker_basket"),
        };
        assert_eq!(
            feasible(&s, r0, &putin),
            Err(Infeasible::NotACarryContainer(ObjectId(12)))
        );
        s.mark_lost(ObjectId(11));
        assert_eq!(
            feasible(&s, r0, &grab(11, "pen")),
            Err(Infeasible::PositionUnknown(ObjectId(11)))
        );
        assert_eq!(
            feasible(&s, r0, &Action::Replan),
            Err(Infeasible::Placeholder)
        );
        assert_eq!(feasible(&s, r0, &Action::Wait), Ok(()));
        // Hold the basket and the apple.
        s.apply_report(&Rep::new(0, 2, 0, 1.0, 1.0).held(Some(12), Some(10)).0)
            .unwrap();
        assert_eq!(feasible(&s, r0, &putin), Ok(()));
        assert_eq!(feasible(&s, r0, &put), Ok(()));
        assert_eq!(
            feasible(&s, r0, &grab(10, "apple")),
            Err(Infeasible::AlreadyHeld(ObjectId(10)))
        );
        s.objects.get_mut(&ObjectId(11)).unwrap().lost = false;
        assert_eq!(
            feasible(&s, r0, &grab(11, "pen")),
            Err(Infeasible::HandsFull)
        );
        let mut full = Rep::new(0, 3, 0, 1.0, 1.0).held(Some(12), Some(11)).0;
        full.carried = [10, 15, 16];
        s.apply_report(&full).unwrap();
        assert_eq!(
            feasible(&s, r0, &putin),
            Err(Infeasible::ContainerFull(ObjectId(12)))
        );
        s.fixtures.get_mut(&ObjectId(1)).unwrap().checked = true;
        assert_eq!(
            feasible(&s, r0, &fridge),
            Err(Infeasible::AlreadyChecked(ObjectId(1)))
        );
        assert_eq!(
            feasible(
                &s,
                r0,
                &Action::Put {
                    object: ObjectId(1),
                    class: cls("fridge")
                }
            ),
            Err(Infeasible::ContainerClosed(ObjectId(1)))
        );
        s.objects.get_mut(&ObjectId(13)).unwrap().held_by = None;
        s.objects.get_mut(&ObjectId(13)).unwrap().at_goal = true;
        s.apply_report(&Rep::new(0, 4, 0, 1.0, 1.0).0).unwrap();
        assert_eq!(
            feasible(&s, r0, &grab(13, "apple")),
            Err(Infeasible::AlreadyAtGoal(ObjectId(13)))
        );
    }

    #[test]
    fn action_space_holds_only_feasible_actions() {
        let s = state();
        let space = action_space(&s, RobotId(0));
        assert_eq!(space.last(), Some(&Action::Wait));
        for a in &space {
            assert!(feasible(&s, RobotId(0), a).is_ok(), "{a}");
        }
        let text: Vec<String> = space.iter().map(|a| a.to_string()).collect();
        assert!(text.contains(&"[gograb] <apple> (10)".to_string()));
        assert!(text.contains(&"[gocheck] <fridge> (1)".to_string()));
        assert!(!text.iter().any(|t| t.contains("(13)")), "held by other");
        assert!(
            !text.iter().any(|t| t.starts_with("[transport]")),
            "nothing held"
        );
    }

    #[test]
    fn proposals_resolve_against_the_name_table() {
        let s = state();
        let texts = vec![
            "[gograb] <apple> (10)".to_string(),
            "go grab pen 11".into(),
            "[gograb] <apple>".into(),
            "[fly] <x> (1)".into(),
        ];
        let err = resolve_proposal(&s, RobotId(0), &texts).unwrap_err();
        assert_eq!(err.len(), 2);
        assert_eq!(err[0].index, 2);
        assert_eq!(err[0].kind(), "parse:ambiguous");
        assert!(err[0].to_string().contains("ambiguous"), "{}", err[0]);
        let (ok, _) = resolve_lenient(&s, &texts);
        assert_eq!(ok, vec![grab(10, "apple"), grab(11, "pen")]);
        assert_eq!(
            resolve_proposal(&s, RobotId(0), &texts[..2]).unwrap().len(),
            2
        );
        let _ = ClassId(0);
    }

    #[test]
    fn predict_moves_objects_along_a_chain() {
        let mut s = state();
        let r = RobotId(0);
        for a in [
            grab(12, "wicker_basket"),
            grab(10, "apple"),
            Action::PutIn {
                object: ObjectId(12),
                class: cls("wicker_basket"),
            },
        ] {
            assert_eq!(feasible(&s, r, &a), Ok(()), "{a}");
            predict(&mut s, r, &a);
        }
        assert_eq!(s.robots[0].carried, vec![ObjectId(10)]);
        let t = Action::Transport {
            object: ObjectId(0),
            class: cls("bed"),
        };
        predict(&mut s, r, &t);
        assert_eq!(s.goals[0].done, vec![ObjectId(10)]);
        assert!(s.held_by_robot(r).is_empty());
    }
}
