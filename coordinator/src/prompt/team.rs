//! The team view (Templates 1 and 4, and the stepwise baseline): the goal,
//! every room, closed container, object seen and robot, the focus robots'
//! recent observations, every chain, and the focus robots' action spaces.

use super::names::{chain_text, container_state, obj_name, render_goals, room_name};
use crate::reasoner::ReasonerRequest;
use crate::space;
use shared_types::RobotId;
use std::fmt::Write as _;

pub(super) fn render_state(out: &mut String, req: &ReasonerRequest, focus: &[RobotId]) {
    let s = &req.state;
    render_goals(out, s);
    out.push_str("## Rooms\n");
    let rooms: Vec<String> = s
        .rooms
        .iter()
        .map(|r| {
            format!(
                "{} ({}) {}",
                r.kind,
                r.id,
                if r.explored { "explored" } else { "unexplored" }
            )
        })
        .collect();
    let _ = writeln!(out, "{}", rooms.join("; "));
    let containers: Vec<String> = s
        .fixtures
        .values()
        .filter(|f| f.is_container)
        .map(|f| {
            format!(
                "{} in {}: {}",
                obj_name(s, f.id),
                room_name(s, f.room),
                container_state(f)
            )
        })
        .collect();
    if !containers.is_empty() {
        let _ = writeln!(out, "## Closed containers\n{}", containers.join("; "));
    }
    out.push_str("## Objects seen\n");
    if s.objects.is_empty() {
        out.push_str("none yet\n");
    }
    for o in s.objects.values() {
        let mut line = obj_name(s, o.id);
        if let Some(h) = o.held_by {
            if h.is_none() {
                line.push_str(" held by another robot");
            } else {
                let _ = write!(line, " held by robot {h}");
            }
        } else if o.lost {
            line.push_str(" not found where last seen");
        } else {
            if let Some(c) = o.inside {
                let _ = write!(line, " inside {}", obj_name(s, c));
            } else if let Some(f) = o.on {
                let _ = write!(line, " on {}", obj_name(s, f));
            }
            if let Some(r) = o.room {
                let _ = write!(line, " in {}", room_name(s, r));
            }
            let _ = write!(line, " at ({:.1}, {:.1})", o.pos[0], o.pos[1]);
        }
        if o.at_goal {
            line.push_str(" [at goal]");
        }
        out.push_str(&line);
        out.push('\n');
    }
    out.push_str("## Robots\n");
    for rb in &s.robots {
        let hands: Vec<String> = rb
            .held
            .iter()
            .map(|h| h.map_or("empty".to_string(), |h| obj_name(s, h)))
            .collect();
        let _ = write!(
            out,
            "robot {}: in {} at ({:.1}, {:.1}); hands: {}",
            rb.id,
            rb.room.map_or("a doorway".to_string(), |r| room_name(s, r)),
            rb.pose.x,
            rb.pose.y,
            hands.join(", ")
        );
        if !rb.carried.is_empty() {
            let c: Vec<String> = rb.carried.iter().map(|c| obj_name(s, *c)).collect();
            let _ = write!(out, "; in its container: {}", c.join(", "));
        }
        if let Some(d) = rb.doing {
            let _ = write!(out, "; doing {d}");
        }
        let barred: Vec<String> = s
            .barred
            .iter()
            .filter(|b| b.robot == rb.id && s.tick < b.until)
            .map(|b| b.action.to_string())
            .collect();
        if !barred.is_empty() {
            let _ = write!(
                out,
                "; failed recently, not for this robot now: {}",
                barred.join(", ")
            );
        }
        out.push('\n');
    }
    for r in focus {
        if let Some(h) = s.history.get(r.index()).filter(|h| !h.is_empty()) {
            let _ = writeln!(out, "## Recent observations of robot {r}");
            for o in h.iter().rev().take(4).rev() {
                let mut line = format!("t={}", o.tick);
                if let Some(room) = o.room {
                    let _ = write!(line, " in {}", room_name(s, room));
                }
                if !o.seen.is_empty() {
                    let seen: Vec<String> =
                        o.seen.iter().take(8).map(|x| obj_name(s, *x)).collect();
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
    }
    let chains: Vec<String> = req
        .chains
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.as_ref().map(|c| (i, c)))
        .map(|(i, c)| {
            let mut line = format!("robot {i} (iteration {})", c.iteration);
            if req.with_intention && !c.intention.is_empty() {
                let _ = write!(line, " intention \"{}\"", c.intention);
            }
            let _ = write!(
                line,
                "; executed {}; remaining {}",
                chain_text(c.executed()),
                chain_text(c.remaining())
            );
            line
        })
        .collect();
    if !chains.is_empty() {
        let _ = writeln!(out, "## Action chains\n{}", chains.join("\n"));
    }
    for r in focus {
        let space: Vec<String> = space::action_space(&req.start_state(*r), *r)
            .iter()
            .map(|a| a.to_string())
            .collect();
        let _ = writeln!(out, "## Action space of robot {r}\n{}", space.join(" | "));
    }
}
