//! Prompt rendering (Templates 1-4 of the paper plus the stepwise baseline)
//! and answer parsing. Layout for prompt caching: the system message is the
//! static part (role, world facts, grammar, rules, the stage's task and
//! output format) and is byte-identical for every call of a stage; the user
//! message holds what changes (selected examples, goal, state, chains,
//! action space, the request), rendered compactly with names and ids.

use crate::memory::cases::prompt_text;
use crate::memory::{CaseLibrary, StateEstimate};
use crate::reasoner::{ChainProposal, ReasonerRequest, RequestKind, Stage};
use crate::space;
use serde_json::{Value, json};
use shared_types::catalog;
use shared_types::{ActionChain, ObjectId, RobotId, RoomId};
use std::fmt::Write as _;
use std::sync::OnceLock;
use thiserror::Error;

/// A rendered prompt: chat messages plus the JSON schema of the expected answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Prompt {
    /// Static part (cacheable prefix).
    pub system: String,
    /// Changing part.
    pub user: String,
    /// Stage it serves.
    pub stage: Stage,
    /// JSON schema of the answer (usable as OpenAI `response_format` `json_schema`).
    pub schema: Value,
}

struct Templates {
    common: String,
    stages: [String; 5],
}

fn templates() -> &'static Templates {
    static T: OnceLock<Templates> = OnceLock::new();
    T.get_or_init(|| Templates {
        common: prompt_text("common.txt", include_str!("../../prompts/common.txt")),
        stages: [
            prompt_text(
                "construction.txt",
                include_str!("../../prompts/construction.txt"),
            ),
            prompt_text(
                "refinement.txt",
                include_str!("../../prompts/refinement.txt"),
            ),
            prompt_text("insertion.txt", include_str!("../../prompts/insertion.txt")),
            prompt_text("conflict.txt", include_str!("../../prompts/conflict.txt")),
            prompt_text("stepwise.txt", include_str!("../../prompts/stepwise.txt")),
        ],
    })
}

fn stage_index(stage: Stage) -> usize {
    Stage::ALL.iter().position(|s| *s == stage).unwrap_or(0)
}

/// The static system message of a stage.
pub fn system_text(stage: Stage) -> String {
    let t = templates();
    format!(
        "{}\n{}",
        t.common.trim_end(),
        t.stages[stage_index(stage)].trim_end()
    )
}

fn room_name(s: &StateEstimate, r: RoomId) -> String {
    s.rooms
        .get(r.index())
        .map_or(format!("room ({r})"), |x| format!("{} ({})", x.kind, r))
}

fn obj_name(s: &StateEstimate, id: ObjectId) -> String {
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

fn chain_text(actions: &[shared_types::Action]) -> String {
    let v: Vec<String> = actions.iter().map(|a| a.to_string()).collect();
    serde_json::to_string(&v).unwrap_or_default()
}

/// The goal section, the same in the team and the local view.
fn render_goals(out: &mut String, s: &crate::memory::StateEstimate) {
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

fn render_state(out: &mut String, req: &ReasonerRequest, focus: &[RobotId]) {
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
        let space: Vec<String> = space::action_space(s, *r)
            .iter()
            .map(|a| a.to_string())
            .collect();
        let _ = writeln!(out, "## Action space of robot {r}\n{}", space.join(" | "));
    }
}

/// What other robots' chains and current actions claim (objects and rooms).
fn claimed_by_others(req: &ReasonerRequest, robot: RobotId) -> Vec<shared_types::Action> {
    let mut out: Vec<shared_types::Action> = Vec::new();
    for (i, c) in req.chains.iter().enumerate() {
        if i == robot.index() {
            continue;
        }
        let doing = req.state.robots.get(i).and_then(|rb| rb.doing);
        let rest = c.as_ref().map(|c| c.remaining()).unwrap_or_default();
        for a in doing.iter().chain(rest.iter()) {
            let claims = matches!(
                a,
                shared_types::Action::Grab { .. }
                    | shared_types::Action::Check { .. }
                    | shared_types::Action::Explore { .. }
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
fn task_related(s: &StateEstimate, o: &crate::memory::state::ObjectBelief) -> bool {
    !o.at_goal
        && (!s.open_goals_for(o.class).is_empty()
            || (s.transport
                && catalog::class(o.class).is_some_and(|c| c.has(catalog::role::CARRY))))
}

/// The local view of one robot (Templates 2 and 3): the goal, its own state
/// and room, task-related objects it could fetch, what teammates claim, its
/// recent observations and the actions relevant to it.
fn render_local(out: &mut String, req: &ReasonerRequest, r: RobotId) {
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
    let space: Vec<String> = space::action_space(s, r)
        .into_iter()
        .filter(|a| !claimed.contains(a))
        .filter(|a| match a {
            shared_types::Action::Grab { object, .. } => {
                s.objects.get(object).is_some_and(|o| task_related(s, o))
            }
            _ => true,
        })
        .map(|a| a.to_string())
        .collect();
    let _ = writeln!(out, "## Action space of robot {r}\n{}", space.join(" | "));
}

fn chain_line(c: &ActionChain, with_intention: bool) -> String {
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

/// Renders the prompt of a request; examples are chosen from `cases` by situation.
pub fn render(req: &ReasonerRequest, cases: &CaseLibrary) -> Prompt {
    let stage = req.kind.stage();
    let mut user = String::new();
    let selected = cases.select(req);
    if !selected.is_empty() {
        user.push_str("## Examples\n");
        for c in selected {
            user.push_str(c.text.trim());
            user.push_str("\n\n");
        }
    }
    let focus: Vec<RobotId> = match &req.kind {
        RequestKind::Construct { robots } => robots.clone(),
        RequestKind::Refine { robot, .. }
        | RequestKind::Insert { robot, .. }
        | RequestKind::NextAction { robot } => vec![*robot],
        RequestKind::Resolve { robots, .. } => robots.to_vec(),
    };
    match &req.kind {
        // Templates 2 and 3 are about one agent: its observation, its chain
        // and the actions relevant to it.
        RequestKind::Refine { robot, .. } | RequestKind::Insert { robot, .. } => {
            render_local(&mut user, req, *robot)
        }
        _ => render_state(&mut user, req, &focus),
    }
    user.push_str("## Request\n");
    match &req.kind {
        RequestKind::Construct { robots } => {
            let ids: Vec<String> = robots.iter().map(|r| r.to_string()).collect();
            let _ = writeln!(
                user,
                "Assign an action chain to robot(s) {}.",
                ids.join(", ")
            );
        }
        RequestKind::Refine {
            robot,
            chain,
            failed,
            reason,
        } => {
            let _ = writeln!(
                user,
                "Robot {robot}: action {failed} cannot be executed: {reason}.\nIts chain: {}\nGive the refined chain from that action on.",
                chain_line(chain, req.with_intention)
            );
        }
        RequestKind::Insert { robot, chain } => {
            let _ = writeln!(
                user,
                "Robot {robot} reached `replan`. Its chain: {}\nGive the actions that replace the `replan` and what follows it.",
                chain_line(chain, req.with_intention)
            );
        }
        RequestKind::Resolve {
            robots,
            chains,
            conflict,
        } => {
            let _ = writeln!(
                user,
                "Conflict between robot {} (agent 0) and robot {} (agent 1): {conflict}.\nAgent 0 chain: {}\nAgent 1 chain: {}\nGive both new chains.",
                robots[0],
                robots[1],
                chain_line(&chains[0], req.with_intention),
                chain_line(&chains[1], req.with_intention)
            );
        }
        RequestKind::NextAction { robot } => {
            let _ = writeln!(user, "Choose the next action of robot {robot}.");
        }
    }
    Prompt {
        system: system_text(stage),
        user,
        stage,
        schema: schema(stage),
    }
}

fn strict(props: Value, required: &[&str]) -> Value {
    json!({
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": false
    })
}

/// JSON schema of a stage's answer (strict-mode compatible).
pub fn schema(stage: Stage) -> Value {
    let text = json!({"type": "string"});
    let chain = json!({"type": "array", "items": {"type": "string"}});
    match stage {
        Stage::Construction => strict(
            json!({
                "reason": text,
                "robot_id_task_pairs": {
                    "type": "array",
                    "items": strict(
                        json!({"robot_id": {"type": "integer"}, "intention": text, "action_chain": chain}),
                        &["robot_id", "intention", "action_chain"],
                    )
                }
            }),
            &["reason", "robot_id_task_pairs"],
        ),
        Stage::Refinement | Stage::Insertion => strict(
            json!({"inference_process": text, "intention": text, "action_chain": chain}),
            &["inference_process", "intention", "action_chain"],
        ),
        Stage::Conflict => strict(
            json!({
                "reason_agent0": text, "action_chain0": chain, "intention0": text,
                "reason_agent1": text, "action_chain1": chain, "intention1": text
            }),
            &[
                "reason_agent0",
                "action_chain0",
                "intention0",
                "reason_agent1",
                "action_chain1",
                "intention1",
            ],
        ),
        Stage::Stepwise => strict(
            json!({"reason": text, "action": text}),
            &["reason", "action"],
        ),
    }
}

/// The answer a reasoner would write for these proposals, in the stage's
/// template shape (the heuristic's completion-token estimate; test doubles).
pub fn answer_json(stage: Stage, proposals: &[ChainProposal], reason: &str) -> Value {
    let first = proposals.first();
    let chain = |p: Option<&ChainProposal>| json!(p.map(|p| p.actions.clone()).unwrap_or_default());
    let intention =
        |p: Option<&ChainProposal>| json!(p.map(|p| p.intention.clone()).unwrap_or_default());
    match stage {
        Stage::Construction => json!({
            "reason": reason,
            "robot_id_task_pairs": proposals.iter().map(|p| json!({
                "robot_id": p.robot.0, "intention": p.intention, "action_chain": p.actions
            })).collect::<Vec<_>>()
        }),
        Stage::Refinement | Stage::Insertion => json!({
            "inference_process": reason, "intention": intention(first), "action_chain": chain(first)
        }),
        Stage::Conflict => json!({
            "reason_agent0": reason, "action_chain0": chain(first), "intention0": intention(first),
            "reason_agent1": reason, "action_chain1": chain(proposals.get(1)), "intention1": intention(proposals.get(1))
        }),
        Stage::Stepwise => json!({
            "reason": reason,
            "action": first.and_then(|p| p.actions.first().cloned()).unwrap_or_default()
        }),
    }
}

/// Why an answer's JSON could not be mapped to proposals.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum AnswerError {
    /// The top level is not an object (or array of pairs for construction).
    #[error("expected a JSON object")]
    NotAnObject,
    /// A required field is absent.
    #[error("missing field `{0}`")]
    Missing(&'static str),
    /// A robot id that is not one of the robots asked about.
    #[error("robot id `{0}` is not one of the robots asked about")]
    UnknownRobot(String),
    /// No robots were given to map the answer onto.
    #[error("no robots to map the answer onto")]
    NoRobots,
}

/// Reads a robot id written as `0`, `"0"`, `"robot 0"`, `"Agent0"`, `"robot_0"`.
pub fn parse_robot_id(v: &Value) -> Option<RobotId> {
    match v {
        Value::Number(n) => n.as_u64().and_then(|n| u8::try_from(n).ok()).map(RobotId),
        Value::String(s) => {
            let digits: String = s
                .chars()
                .skip_while(|c| !c.is_ascii_digit())
                .take_while(|c| c.is_ascii_digit())
                .collect();
            digits.parse::<u8>().ok().map(RobotId)
        }
        _ => None,
    }
}

fn get<'a>(o: &'a serde_json::Map<String, Value>, keys: &[&str]) -> Option<&'a Value> {
    keys.iter().find_map(|k| {
        o.get(*k).or_else(|| {
            o.iter()
                .find(|(key, _)| {
                    key.eq_ignore_ascii_case(k)
                        || key
                            .replace(['_', ' '], "")
                            .eq_ignore_ascii_case(&k.replace('_', ""))
                })
                .map(|(_, v)| v)
        })
    })
}

fn text(v: Option<&Value>) -> String {
    match v {
        Some(Value::String(s)) => s.clone(),
        Some(Value::Null) | None => String::new(),
        Some(other) => other.to_string(),
    }
}

/// Action texts from an array of strings, a single string, or a
/// comma/newline separated string.
fn actions(v: Option<&Value>) -> Option<Vec<String>> {
    match v? {
        Value::Array(items) => Some(
            items
                .iter()
                .map(|i| match i {
                    Value::String(s) => s.trim().to_string(),
                    other => other.to_string(),
                })
                .filter(|s| !s.is_empty())
                .collect(),
        ),
        Value::String(s) => Some(
            s.split(['\n', ';'])
                .flat_map(|l| {
                    if l.matches('[').count() > 1 {
                        l.split(',').map(str::to_string).collect::<Vec<_>>()
                    } else {
                        vec![l.to_string()]
                    }
                })
                .map(|x| x.trim().to_string())
                .filter(|x| !x.is_empty())
                .collect(),
        ),
        _ => None,
    }
}

/// Maps a stage's answer JSON onto proposals for `robots` (the robots asked
/// about, in request order). Tolerant of id spellings, key case and chains
/// written as one string; strict about which robots may be named.
pub fn parse_answer(
    stage: Stage,
    json: &Value,
    robots: &[RobotId],
) -> Result<Vec<ChainProposal>, AnswerError> {
    let first = *robots.first().ok_or(AnswerError::NoRobots)?;
    match stage {
        Stage::Construction => {
            let pairs = match json {
                Value::Array(a) => a,
                Value::Object(o) => {
                    match get(o, &["robot_id_task_pairs", "assignments", "tasks", "pairs"]) {
                        Some(Value::Array(a)) => a,
                        _ => {
                            // A single pair at the top level.
                            if get(o, &["action_chain"]).is_some() {
                                return parse_answer(Stage::Refinement, json, &robots[..1]);
                            }
                            return Err(AnswerError::Missing("robot_id_task_pairs"));
                        }
                    }
                }
                _ => return Err(AnswerError::NotAnObject),
            };
            let mut out = Vec::new();
            for (i, p) in pairs.iter().enumerate() {
                let Value::Object(o) = p else { continue };
                let robot = match get(o, &["robot_id", "robot", "agent", "agent_id", "id"]) {
                    Some(v) => {
                        parse_robot_id(v).ok_or_else(|| AnswerError::UnknownRobot(v.to_string()))?
                    }
                    None => *robots.get(i).ok_or(AnswerError::Missing("robot_id"))?,
                };
                if !robots.contains(&robot) {
                    return Err(AnswerError::UnknownRobot(robot.to_string()));
                }
                let acts = actions(get(o, &["action_chain", "actions", "chain", "plan"]))
                    .ok_or(AnswerError::Missing("action_chain"))?;
                out.push(ChainProposal {
                    robot,
                    intention: text(get(o, &["intention", "intent"])),
                    actions: acts,
                });
            }
            if out.is_empty() {
                return Err(AnswerError::Missing("robot_id_task_pairs"));
            }
            Ok(out)
        }
        Stage::Refinement | Stage::Insertion => {
            let Value::Object(o) = json else {
                return Err(AnswerError::NotAnObject);
            };
            let acts = actions(get(o, &["action_chain", "actions", "chain", "plan"]))
                .ok_or(AnswerError::Missing("action_chain"))?;
            Ok(vec![ChainProposal {
                robot: first,
                intention: text(get(o, &["intention", "intent"])),
                actions: acts,
            }])
        }
        Stage::Conflict => {
            let Value::Object(o) = json else {
                return Err(AnswerError::NotAnObject);
            };
            let second = *robots.get(1).ok_or(AnswerError::NoRobots)?;
            let mut out = Vec::new();
            for (k, robot) in [(0usize, first), (1, second)] {
                let ck = [
                    format!("action_chain{k}"),
                    format!("action_chain_{k}"),
                    format!("agent{k}_action_chain"),
                ];
                let ik = [
                    format!("intention{k}"),
                    format!("intention_{k}"),
                    format!("agent{k}_intention"),
                ];
                let ck: Vec<&str> = ck.iter().map(String::as_str).collect();
                let ik: Vec<&str> = ik.iter().map(String::as_str).collect();
                let acts = actions(get(o, &ck)).ok_or(AnswerError::Missing("action_chain0/1"))?;
                out.push(ChainProposal {
                    robot,
                    intention: text(get(o, &ik)),
                    actions: acts,
                });
            }
            Ok(out)
        }
        Stage::Stepwise => {
            let acts = match json {
                Value::String(s) => vec![s.clone()],
                Value::Object(o) => actions(get(o, &["action", "next_action", "action_chain"]))
                    .ok_or(AnswerError::Missing("action"))?,
                _ => return Err(AnswerError::NotAnObject),
            };
            Ok(vec![ChainProposal {
                robot: first,
                intention: String::new(),
                actions: acts.into_iter().take(1).collect(),
            }])
        }
    }
}

/// The free-text reasoning field of an answer, for logs.
pub fn answer_reason(stage: Stage, json: &Value) -> String {
    let Value::Object(o) = json else {
        return String::new();
    };
    match stage {
        Stage::Construction | Stage::Stepwise => text(get(o, &["reason"])),
        Stage::Refinement | Stage::Insertion => text(get(o, &["inference_process", "reason"])),
        Stage::Conflict => format!(
            "{} | {}",
            text(get(o, &["reason_agent0"])),
            text(get(o, &["reason_agent1"]))
        ),
    }
}

/// How a closed container is described in the state part of a prompt.
fn container_state(f: &crate::memory::FixtureBelief) -> &'static str {
    if f.open {
        "open"
    } else if f.checked {
        "closed, checked"
    } else {
        "closed, unchecked"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::testkit::{self, Rep, seen};
    use shared_types::SuiteKind;
    use std::sync::Arc;

    fn req(kind: RequestKind, sights: &[shared_types::SeenObject]) -> ReasonerRequest {
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 2, 1)).unwrap();
        s.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).sees(sights).0)
            .unwrap();
        ReasonerRequest {
            id: 1,
            kind,
            state: Arc::new(s),
            chains: vec![None, None],
            with_intention: true,
        }
    }

    #[test]
    fn static_prefix_is_identical_across_states() {
        let lib = CaseLibrary::load();
        let k = RequestKind::Construct {
            robots: vec![RobotId(0), RobotId(1)],
        };
        let a = render(&req(k.clone(), &[]), &lib);
        let b = render(
            &req(
                k,
                &[seen(10, "apple", 0, 1.0, 1.0), seen(11, "pen", 0, 2.0, 2.0)],
            ),
            &lib,
        );
        assert_eq!(a.system, b.system);
        assert_ne!(a.user, b.user);
        assert!(a.system.contains("[gograb] <object> (id)"));
        assert!(a.system.contains("robot_id_task_pairs"));
        assert!(b.user.contains("apple (10)"));
        assert!(b.user.contains("## Action space of robot 0"));
        assert!(
            a.user.contains("## Examples"),
            "unexplored rooms select a case"
        );
        assert_eq!(a.schema["required"][1], "robot_id_task_pairs");
        for st in Stage::ALL {
            assert_eq!(schema(st)["type"], "object");
        }
    }

    #[test]
    fn insertion_renders_the_local_view_with_a_static_prefix() {
        let lib = CaseLibrary::load();
        let k = RequestKind::Insert {
            robot: RobotId(0),
            chain: ActionChain::default(),
        };
        let a = render(&req(k.clone(), &[]), &lib);
        let b = render(&req(k, &[seen(10, "apple", 0, 1.0, 1.0)]), &lib);
        assert_eq!(a.system, b.system);
        assert_eq!(a.system, system_text(Stage::Insertion));
        assert!(b.user.contains("## Robot 0"), "{}", b.user);
        assert!(!b.user.contains("## Robots"), "no team state: {}", b.user);
        assert!(b.user.contains("## Action space of robot 0"));
        assert!(!b.user.contains("## Action space of robot 1"));
        let global = render(
            &req(
                RequestKind::Construct {
                    robots: vec![RobotId(0), RobotId(1)],
                },
                &[seen(10, "apple", 0, 1.0, 1.0)],
            ),
            &lib,
        );
        assert!(global.user.contains("## Robots"));
        let state_part = |u: &str| u[u.find("## Goal").unwrap_or(0)..].len();
        assert!(
            state_part(&b.user) < state_part(&global.user),
            "local {} vs global {}",
            b.user.len(),
            global.user.len()
        );
    }

    /// FNV-1a, 64 bit: a hash that no Rust release changes.
    fn fnv1a(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
            (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
        })
    }

    /// Planner situations from the testkit: a fresh transport team, the same
    /// team mid-episode (sightings, chains with intentions, a held object, a
    /// barred action, history) and a household team with closed containers.
    fn golden_requests() -> Vec<ReasonerRequest> {
        let (r0, r1) = (RobotId(0), RobotId(1));
        let mut fresh =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 2, 1)).unwrap();
        fresh.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).0).unwrap();
        fresh.apply_report(&Rep::new(1, 1, 1, 7.0, 2.0).0).unwrap();
        let mut mid = fresh.clone();
        mid.apply_report(
            &Rep::new(0, 40, 0, 1.5, 1.5)
                .sees(&[
                    seen(10, "apple", 0, 1.0, 1.0),
                    seen(11, "apple", 0, 4.0, 4.0),
                    seen(12, "pen", 0, 2.0, 2.0),
                    seen(20, "wicker_basket", 0, 1.5, 2.0),
                ])
                .explored(0)
                .0,
        )
        .unwrap();
        mid.apply_report(&Rep::new(1, 41, 1, 6.0, 1.0).held(Some(12), None).0)
            .unwrap();
        let grab = |id: u16, class: &str| shared_types::Action::Grab {
            object: ObjectId(id),
            class: testkit::cls(class),
        };
        mid.bar(r0, grab(11, "apple"));
        mid.robots[1].doing = Some(grab(12, "pen"));
        let mut household =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Household, 2, 1, 1)).unwrap();
        household
            .apply_report(
                &Rep::new(0, 5, 1, 7.5, 3.0)
                    .sees(&[seen(15, "pen", 1, 6.0, 1.0)])
                    .0,
            )
            .unwrap();
        household
            .apply_report(&Rep::new(1, 5, 2, 12.0, 1.0).explored(2).0)
            .unwrap();
        let explore = |room: u8| shared_types::Action::Explore {
            room: RoomId(room),
            kind: fresh.rooms[room as usize].kind,
        };
        let put_bed = shared_types::Action::Put {
            object: ObjectId(0),
            class: testkit::cls("bed"),
        };
        let mut c0 = ActionChain::new(
            "fetch the apples",
            shared_types::SubGoal::default(),
            vec![
                grab(10, "apple"),
                grab(11, "apple"),
                put_bed,
                shared_types::Action::Replan,
            ],
            3,
        );
        c0.advance();
        let c1 = ActionChain::new(
            "search the kitchen",
            shared_types::SubGoal::default(),
            vec![explore(1), shared_types::Action::Replan],
            4,
        );
        let kinds = |c0: &ActionChain, c1: &ActionChain| {
            vec![
                RequestKind::Construct {
                    robots: vec![r0, r1],
                },
                RequestKind::Construct { robots: vec![r1] },
                RequestKind::Refine {
                    robot: r0,
                    chain: c0.clone(),
                    failed: grab(11, "apple"),
                    reason: "the robot reported failure: not found".into(),
                },
                RequestKind::Insert {
                    robot: r1,
                    chain: c1.clone(),
                },
                RequestKind::Resolve {
                    robots: [r0, r1],
                    chains: [c0.clone(), c1.clone()],
                    conflict: "both chains explore room (1)".into(),
                },
                RequestKind::NextAction { robot: r1 },
            ]
        };
        let mut out = Vec::new();
        for (state, chains) in [
            (fresh, vec![None, None]),
            (mid, vec![Some(c0.clone()), Some(c1.clone())]),
            (household, vec![None, Some(c1.clone())]),
        ] {
            let state = Arc::new(state);
            for kind in kinds(&c0, &c1) {
                for with_intention in [true, false] {
                    out.push(ReasonerRequest {
                        id: out.len() as u64,
                        kind: kind.clone(),
                        state: state.clone(),
                        chains: chains.clone(),
                        with_intention,
                    });
                }
            }
        }
        out
    }

    /// Every stage's prompt for the golden situations, byte for byte: system,
    /// user and schema. The hash was recorded before `prompt.rs` was split
    /// into `prompt/`; change it only for a prompt change made on purpose.
    /// `ELHPLAN_GOLDEN_DUMP=<file>` writes the rendered text for a diff.
    #[test]
    fn rendered_prompts_match_the_recorded_golden_hash() {
        let lib = CaseLibrary::load();
        let mut all = String::new();
        for req in golden_requests() {
            let p = render(&req, &lib);
            let _ = write!(
                all,
                "=== request {} ({:?})\n{}\n---\n{}\n---\n{}\n",
                req.id, p.stage, p.system, p.user, p.schema
            );
        }
        if let Some(path) = std::env::var_os("ELHPLAN_GOLDEN_DUMP") {
            std::fs::write(path, &all).unwrap();
        }
        assert_eq!(
            (fnv1a(all.as_bytes()), all.len()),
            (14_985_499_529_178_110_097, 157_480),
            "rendered prompts changed"
        );
    }

    #[test]
    fn parse_answer_reads_every_template_shape() {
        let rs = [RobotId(0), RobotId(1)];
        let t1 = json!({"reason": "r", "robot_id_task_pairs": [
            {"robot_id": "robot 1", "intention": "i1", "action_chain": ["[gograb] <apple> (10)"]},
            {"robot_id": 0, "intention": "i0", "action_chain": "[goexplore] <kitchen> (1), [gograb] <pen> (11)"}
        ]});
        let p = parse_answer(Stage::Construction, &t1, &rs).unwrap();
        assert_eq!(p[0].robot, RobotId(1));
        assert_eq!(
            p[1].actions,
            vec!["[goexplore] <kitchen> (1)", "[gograb] <pen> (11)"]
        );
        for id in [json!("Agent0"), json!("0"), json!("robot_0"), json!(0)] {
            assert_eq!(parse_robot_id(&id), Some(RobotId(0)));
        }
        let bad = json!({"robot_id_task_pairs": [{"robot_id": 5, "action_chain": []}]});
        assert!(matches!(
            parse_answer(Stage::Construction, &bad, &rs),
            Err(AnswerError::UnknownRobot(_))
        ));
        let t2 = json!({"inference_process": "x", "intention": "i", "action_chain": ["replan"]});
        let p = parse_answer(Stage::Refinement, &t2, &rs[..1]).unwrap();
        assert_eq!(
            (p[0].robot, p[0].actions.clone()),
            (RobotId(0), vec!["replan".to_string()])
        );
        let t3 = json!({"Inference_Process": "x", "Intention": "i", "Action_Chain": ["[wait]"]});
        assert_eq!(
            parse_answer(Stage::Insertion, &t3, &rs[1..]).unwrap()[0].robot,
            RobotId(1)
        );
        let t4 = json!({"reason_agent0": "a", "action_chain0": ["[wait]"], "intention0": "i0",
            "reason_agent1": "b", "action_chain_1": ["replan"], "intention1": "i1"});
        let p = parse_answer(Stage::Conflict, &t4, &rs).unwrap();
        assert_eq!((p[1].robot, p[1].intention.as_str()), (RobotId(1), "i1"));
        assert_eq!(answer_reason(Stage::Conflict, &t4), "a | b");
        let sw = json!({"reason": "r", "action": "[wait]"});
        assert_eq!(
            parse_answer(Stage::Stepwise, &sw, &rs[..1]).unwrap()[0].actions,
            vec!["[wait]"]
        );
        assert!(matches!(
            parse_answer(Stage::Refinement, &json!([1]), &rs),
            Err(AnswerError::NotAnObject)
        ));
        assert!(matches!(
            parse_answer(Stage::Refinement, &json!({}), &rs),
            Err(AnswerError::Missing(_))
        ));
        assert!(matches!(
            parse_answer(Stage::Stepwise, &sw, &[]),
            Err(AnswerError::NoRobots)
        ));
    }

    #[test]
    fn answer_json_round_trips_through_parse_answer() {
        let props = vec![
            ChainProposal {
                robot: RobotId(0),
                intention: "a".into(),
                actions: vec!["[wait]".into()],
            },
            ChainProposal {
                robot: RobotId(1),
                intention: "b".into(),
                actions: vec!["replan".into()],
            },
        ];
        let rs = [RobotId(0), RobotId(1)];
        for st in [Stage::Construction, Stage::Conflict] {
            assert_eq!(
                parse_answer(st, &answer_json(st, &props, "why"), &rs).unwrap(),
                props,
                "{st:?}"
            );
        }
    }
}
