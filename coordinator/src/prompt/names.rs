//! How things are written in the changing part of a prompt: rooms and
//! objects by name and id, chains as JSON arrays of action text, container
//! states, and the goal section that both views start with.

use crate::memory::{FixtureBelief, StateEstimate};
use shared_types::{Action, ActionChain, ObjectId, RoomId, catalog};
use std::fmt::Write as _;

/// `kitchen (1)`; a room the plan does not know is `room (id)`.
pub(crate) fn room_name(s: &StateEstimate, r: RoomId) -> String {
    s.rooms
        .get(r.index())
        .map_or(format!("room ({r})"), |x| format!("{} ({})", x.kind, r))
}

/// `apple (10)`: class name and id, fixtures first.
pub(crate) fn obj_name(s: &StateEstimate, id: ObjectId) -> String {
    let class = s
        .fixtures
        .get(&id)
        .map(|f| f.class)
        .or_else(|| s.objects.get(&id).map(|o| o.class));
    match class {
        Some(c) => format!("{} ({})", catalog::class_name(c), id),
        None => format!("object ({id})"),
    }
}

/// Actions as a JSON array of their text, as an answer writes them.
pub(super) fn chain_text(actions: &[Action]) -> String {
    let v: Vec<String> = actions.iter().map(|a| a.to_string()).collect();
    serde_json::to_string(&v).unwrap_or_default()
}

/// The goal section, the same in the team and the local view.
pub(super) fn render_goals(out: &mut String, s: &StateEstimate) {
    out.push_str("## Goal\n");
    for (i, g) in s.goals.iter().enumerate() {
        let _ = writeln!(
            out,
            "goal {i}: {} x {} {} {}: {} done",
            g.count,
            catalog::class_name(g.class),
            if g.inside { "inside" } else { "on" },
            obj_name(s, g.location),
            g.done.len()
        );
    }
}

/// A chain in a request line: intention (when shown), executed, remaining.
pub(super) fn chain_line(c: &ActionChain, with_intention: bool) -> String {
    let mut s = String::new();
    if with_intention && !c.intention.is_empty() {
        let _ = write!(s, "intention \"{}\"; ", c.intention);
    }
    let _ = write!(
        s,
        "executed {}; remaining {}",
        chain_text(c.executed()),
        chain_text(c.remaining())
    );
    s
}

/// How a closed container is described in the state part of a prompt.
pub(super) fn container_state(f: &FixtureBelief) -> &'static str {
    if f.open {
        "open"
    } else if f.checked {
        "closed, checked"
    } else {
        "closed, unchecked"
    }
}
