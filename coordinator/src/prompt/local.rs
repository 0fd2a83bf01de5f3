//! The local view of one robot (Templates 2 and 3): the goal, its own
//! state and room, task-related objects it could fetch, what teammates
//! claim, its recent observations and the actions relevant to it.

use super::names::{container_state, obj_name, render_goals, room_name};
use crate::memory::{ObjectBelief, StateEstimate};
use crate::reasoner::ReasonerRequest;
use crate::space;
use shared_types::{Action, ObjectId, RobotId, catalog};
use std::fmt::Write as _;

/// What other robots' chains and current actions claim (objects and rooms).
fn claimed_by_others(req: &ReasonerRequest, robot: RobotId) -> Vec<Action> {
    let mut out: Vec<Action> = Vec::new();
    for (i, c) in req.chains.iter().enumerate() {
        if i == robot.index() {
            continue;
        }
        let doing = req.state.robots.get(i).and_then(|rb| rb.doing);
        let rest = c.as_ref().map(|c| c.remaining()).unwrap_or_default();
        for a in doing.iter().chain(rest.iter()) {
            let claims = matches!(
                a,
                Action::Grab { .. } | Action::Check { .. } | Action::Explore { .. }
            );
            if claims && !out.contains(a) {
                out.push(*a);
            }
        }
    }
    out
}

/// A target object the team still needs (its goal is open), or a
/// carry-container on the transport suite.
fn task_related(s: &StateEstimate, o: &ObjectBelief) -> bool {
    !o.at_goal
        && (!s.open_goals_for(o.class).is_empty()
            || (s.transport
                && catalog::class(o.class).is_some_and(|c| c.has(catalog::role::CARRY))))
}

/// The local view of one robot (Templates 2 and 3): the goal, its own state
/// and room, task-related objects it could fetch, what teammates claim, its
/// recent observations and the actions relevant to it.
pub(super) fn render_local(out: &mut String, req: &ReasonerRequest, r: RobotId) {
    let s = &req.state;
    render_goals(out, s);
    let Some(rb) = s.robots.get(r.index()) else {
        return;
    };
    let hands: Vec<String> = rb
        .held
        .iter()
        .map(|h| h.map_or("empty".to_string(), |h| obj_name(s, h)))
        .collect();
    let _ = write!(
        out,
        "## Robot {r}\nin {} at ({:.1}, {:.1}); hands: {}",
        rb.room.map_or("a doorway".to_string(), |x| room_name(s, x)),
        rb.pose.x,
        rb.pose.y,
        hands.join(", ")
    );
    if !rb.carried.is_empty() {
        let c: Vec<String> = rb.carried.iter().map(|c| obj_name(s, *c)).collect();
        let _ = write!(out, "; in its container: {}", c.join(", "));
    }
    let barred: Vec<String> = s
        .barred
        .iter()
        .filter(|b| b.robot == r && s.tick < b.until)
        .map(|b| b.action.to_string())
        .collect();
    if !barred.is_empty() {
        let _ = write!(out, "; failed recently: {}", barred.join(", "));
    }
    out.push('\n');
    let here = rb.room;
    if let Some(room) = here {
        let explored = s.rooms.get(room.index()).is_some_and(|x| x.explored);
        let _ = writeln!(
            out,
            "## In {} ({})",
            room_name(s, room),
            if explored { "explored" } else { "unexplored" }
        );
        let containers: Vec<String> = s
            .fixtures
            .values()
            .filter(|f| f.is_container && f.room == room)
            .map(|f| format!("{} {}", obj_name(s, f.id), container_state(f)))
            .collect();
        if !containers.is_empty() {
            let _ = writeln!(out, "containers: {}", containers.join("; "));
        }
    }
    let claimed = claimed_by_others(req, r);
    let claimed_obj = |id: ObjectId| claimed.iter().any(|a| a.object() == Some(id));
    let mut local = Vec::new();
    let mut elsewhere = Vec::new();
    for o in s.objects.values() {
        if o.held_by.is_some() || o.lost || !task_related(s, o) {
            continue;
        }
        let mut line = obj_name(s, o.id);
        if let Some(c) = o.inside {
            let _ = write!(line, " inside {}", obj_name(s, c));
        } else if let Some(f) = o.on {
            let _ = write!(line, " on {}", obj_name(s, f));
        }
        if o.room == here && here.is_some() {
            let _ = write!(line, " at ({:.1}, {:.1})", o.pos[0], o.pos[1]);
            local.push(line);
        } else if !claimed_obj(o.id) {
            if let Some(x) = o.room {
                let _ = write!(line, " in {}", room_name(s, x));
            }
            elsewhere.push(line);
        }
    }
    let _ = writeln!(
        out,
        "task-related objects here: {}",
        if local.is_empty() {
            "none".to_string()
        } else {
            local.join("; ")
        }
    );
    if !elsewhere.is_empty() {
        let _ = writeln!(
            out,
            "## Task-related objects elsewhere, unclaimed\n{}",
            elsewhere.join("; ")
        );
    }
    if !claimed.is_empty() {
        let c: Vec<String> = claimed.iter().map(|a| a.to_string()).collect();
        let _ = writeln!(out, "## Claimed by teammates\n{}", c.join(" | "));
    }
    if let Some(h) = s.history.get(r.index()).filter(|h| !h.is_empty()) {
        let _ = writeln!(out, "## Recent observations of robot {r}");
        for o in h.iter().rev().take(2).rev() {
            let mut line = format!("t={}", o.tick);
            if let Some(room) = o.room {
                let _ = write!(line, " in {}", room_name(s, room));
            }
            if !o.seen.is_empty() {
                let seen: Vec<String> = o.seen.iter().take(8).map(|x| obj_name(s, *x)).collect();
                let _ = write!(line, "; saw {}", seen.join(", "));
            }
            if let Some(e) = o.explored {
                let _ = write!(line, "; finished exploring {}", room_name(s, e));
            }
            if let Some(st) = &o.status {
                let _ = write!(line, "; action {st}");
            }
            out.push_str(&line);
            out.push('\n');
        }
    }
    let space: Vec<String> = space::action_space(&req.start_state(r), r)
        .into_iter()
        .filter(|a| !claimed.contains(a))
        .filter(|a| match a {
            Action::Grab { object, .. } => {
                s.objects.get(object).is_some_and(|o| task_related(s, o))
            }
            _ => true,
        })
        .map(|a| a.to_string())
        .collect();
    let _ = writeln!(out, "## Action space of robot {r}\n{}", space.join(" | "));
}
