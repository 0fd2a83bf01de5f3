//! Constrained decoding over A(ŝ_t): the answer schema of one request, with
//! each asked robot's chain limited to what it may do *now* in its first
//! position (its action space: feasible actions, `[wait]`, and `replan`
//! where a chain may defer; for a refinement asked while the robot still
//! runs an action, taken once that action is done,
//! [`ReasonerRequest::start_state`]) and to the grammar over the ids ŝ_t knows in
//! later positions, and robot ids limited to those asked. A server that
//! follows `json_schema` (llama.cpp, vLLM, OpenAI structured outputs) then
//! cannot write an invented or unavailable action. The prompt text is not
//! touched (its static part stays byte-identical for caching): the enums
//! live only here. Free-text fields get a `maxLength`, so a small model
//! cannot spend its token budget on one reason. A refinement that offers
//! repairs ([`crate::reasoner::repairs`]) may also be answered with one
//! of them (`anyOf`: the choice, an enum of the action space, or the chain). Answers are still
//! parsed and validated as before, since a server may ignore the schema.

use super::schema::schema;
use crate::reasoner::{ReasonerRequest, RequestKind, Stage};
use crate::space::{action_space, candidates};
use serde_json::{Value, json};
use shared_types::{Action, RobotId};

/// Name of the shared definition of later chain positions in `$defs`.
const LATER: &str = "later_action";

/// The texts a robot's chain may start with now: A(ŝ_t) for `robot`
/// (`[wait]` included), and `replan` unless `no_replan` (stepwise: one
/// action, no chain; insertion: it replaces a `replan`, so starting with
/// one again would only ask the same question).
pub fn first_actions(req: &ReasonerRequest, robot: RobotId, no_replan: bool) -> Vec<String> {
    let mut out: Vec<String> = action_space(&req.start_state(robot), robot)
        .iter()
        .map(ToString::to_string)
        .collect();
    if !no_replan {
        out.push(Action::Replan.to_string());
    }
    out
}

/// The texts later chain positions may hold: the grammar over ŝ_t's ids,
/// `[wait]` and `replan`.
pub fn later_actions(req: &ReasonerRequest) -> Vec<String> {
    let mut out: Vec<String> = candidates(&req.state)
        .iter()
        .map(ToString::to_string)
        .collect();
    out.push(Action::Wait.to_string());
    out.push(Action::Replan.to_string());
    out.sort();
    out.dedup();
    out
}

/// Most characters of a free-text field (reasons, intentions) under
/// constrained decoding: a small model otherwise fills its token budget
/// with one sentence repeated, and the answer is cut off.
pub const MAX_TEXT_CHARS: u64 = 240;

/// Caps every free-text string property (any depth) at [`MAX_TEXT_CHARS`].
fn bound_text(v: &mut Value) {
    match v {
        Value::Object(o) => {
            let free_text =
                o.get("type").and_then(Value::as_str) == Some("string") && !o.contains_key("enum");
            if free_text {
                o.insert("maxLength".into(), json!(MAX_TEXT_CHARS));
            }
            o.values_mut().for_each(bound_text);
        }
        Value::Array(a) => a.iter_mut().for_each(bound_text),
        _ => {}
    }
}

fn props(v: &mut Value) -> Option<&mut serde_json::Map<String, Value>> {
    v.get_mut("properties")?.as_object_mut()
}

/// A chain whose first action is one of `first`, later ones
/// `$defs/later_action`, 1 to [`MAX_CHAIN`] actions long: one fixed-length
/// `prefixItems` tuple per length, as `anyOf`. (llama.cpp's schema
/// converter reads `prefixItems` only as an exact tuple and ignores it when
/// `items` is present, so "first, then any number of later" is written as
/// alternatives; standard validators read the same meaning.)
fn chain(first: Vec<String>) -> Value {
    let first = json!({"type": "string", "enum": first});
    let later = json!({"$ref": format!("#/$defs/{LATER}")});
    let tuples: Vec<Value> = (1..=MAX_CHAIN)
        .map(|n| {
            let mut items = vec![first.clone()];
            items.extend(std::iter::repeat_n(later.clone(), n - 1));
            json!({"type": "array", "prefixItems": items, "minItems": n, "maxItems": n})
        })
        .collect();
    json!({"anyOf": tuples})
}

/// Longest chain a constrained answer may hold: the heuristic's chain
/// length (a small model otherwise repeats `replan` until its budget ends).
pub const MAX_CHAIN: usize = crate::reasoner::rules::DEFAULT_CHAIN_LEN;

/// The answer schema of `req` over A(ŝ_t), asking about `robots` (in
/// answer order): the stage's static [`schema`] with chains, the stepwise
/// action and robot ids replaced by enums.
pub fn constrained_schema(req: &ReasonerRequest, robots: &[RobotId]) -> Value {
    let stage = req.kind.stage();
    let mut s = schema(stage);
    let first =
        |r: RobotId| first_actions(req, r, matches!(stage, Stage::Stepwise | Stage::Insertion));
    match &req.kind {
        RequestKind::Construct { .. } => {
            let text = json!({"type": "string"});
            let branches: Vec<Value> = robots
                .iter()
                .map(|r| {
                    json!({
                        "type": "object",
                        "properties": {
                            "robot_id": {"type": "integer", "enum": [r.0]},
                            "intention": text,
                            "action_chain": chain(first(*r)),
                        },
                        "required": ["robot_id", "intention", "action_chain"],
                        "additionalProperties": false
                    })
                })
                .collect();
            if let Some(p) = props(&mut s) {
                p.insert(
                    "robot_id_task_pairs".into(),
                    json!({
                        "type": "array",
                        "minItems": robots.len(),
                        "maxItems": robots.len(),
                        "items": {"anyOf": branches}
                    }),
                );
            }
        }
        RequestKind::Refine { robot, .. } | RequestKind::Insert { robot, .. } => {
            if let Some(p) = props(&mut s) {
                p.insert("action_chain".into(), chain(first(*robot)));
            }
        }
        RequestKind::Resolve { robots: pair, .. } => {
            if let Some(p) = props(&mut s) {
                p.insert("action_chain0".into(), chain(first(pair[0])));
                p.insert("action_chain1".into(), chain(first(pair[1])));
            }
        }
        RequestKind::NextAction { robot } => {
            if let Some(p) = props(&mut s) {
                p.insert(
                    "action".into(),
                    json!({"type": "string", "enum": first(*robot)}),
                );
            }
        }
    }
    let menu = crate::reasoner::repairs::offered(req);
    if !menu.is_empty() {
        // A refinement may also be answered by the number of a repair.
        let n: Vec<String> = menu.iter().map(ToString::to_string).collect();
        let choice = json!({
            "type": "object",
            "properties": {"choice": {"type": "string", "enum": n}},
            "required": ["choice"],
            "additionalProperties": false
        });
        s = json!({"anyOf": [choice, s]});
    }
    bound_text(&mut s);
    if stage != Stage::Stepwise
        && let Some(o) = s.as_object_mut()
    {
        o.insert(
            "$defs".into(),
            json!({ LATER: {"type": "string", "enum": later_actions(req)} }),
        );
    }
    s
}

/// A first-position enum: the robot id its construction branch names
/// (`None` outside construction) and its members.
pub type FirstEnum = (Option<u64>, Vec<String>);

/// Every action text a constrained schema offers, by where it is offered:
/// `(robot, first_position_enum)` per chain, and the later-position enum
/// (empty for stepwise). For tests and diagnostics.
pub fn offered(schema: &Value) -> (Vec<FirstEnum>, Vec<String>) {
    fn strings(v: Option<&Value>) -> Vec<String> {
        v.and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(Value::as_str)
                    .map(str::to_string)
                    .collect()
            })
            .unwrap_or_default()
    }
    let mut firsts = Vec::new();
    // A refinement that offers repairs: the chain is the last alternative.
    let chain_side = schema["anyOf"].as_array().and_then(|a| a.last());
    let props = match chain_side {
        Some(b) if schema.get("properties").is_none() => &b["properties"],
        _ => &schema["properties"],
    };
    if let Some(branches) = props["robot_id_task_pairs"]["items"]["anyOf"].as_array() {
        for b in branches {
            let id = b["properties"]["robot_id"]["enum"][0].as_u64();
            firsts.push((
                id,
                strings(b["properties"]["action_chain"]["anyOf"][0]["prefixItems"][0].get("enum")),
            ));
        }
    }
    for key in ["action_chain", "action_chain0", "action_chain1"] {
        if let Some(first) = props[key]["anyOf"][0]["prefixItems"][0].get("enum") {
            firsts.push((None, strings(Some(first))));
        }
    }
    if let Some(e) = props["action"].get("enum") {
        firsts.push((None, strings(Some(e))));
    }
    (firsts, strings(schema["$defs"][LATER].get("enum")))
}

#[cfg(test)]
#[path = "constrain_tests.rs"]
mod tests;
