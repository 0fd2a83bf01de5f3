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
    out.retain(|a| feasible(state, robot, a).is_ok());
    out.push(Action::Wait);
    out
}

/// Applies the expected effect of `action` by `robot` to a copy of ŝ_t, so
/// the rest of a chain can be validated before the robot gets there.
pub fn predict(state: &mut StateEstimate, robot: RobotId, action: &Action) {
    let Some(rb) = state.robots.get(robot.index()) else {
        return;
    };
    let mut rb = rb.clone();
    let goto = |s: &StateEstimate, id: ObjectId| s.locate(id).map(|(room, x, y)| (room, x, y));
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
            if let Some(slot) = rb.held.iter_mut().find(|h| h.is_some_and(|h| h != object)) {
                if let Some(o) = slot.take() {
                    rb.carried.push(o);
                }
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
