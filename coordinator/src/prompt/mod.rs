//! Prompt rendering (Templates 1-4 of the paper plus the stepwise baseline)
//! and answer parsing. Layout for prompt caching: the system message is the
//! static part (role, world facts, grammar, rules, the stage's task and
//! output format) and is byte-identical for every call of a stage; the user
//! message holds what changes (selected examples, goal, state, chains,
//! action space, the request), rendered compactly with names and ids.
//!
//! One file per part: `templates` (the static system part), [`cases`]
//! (few-shot selection), `names` (how ids, chains and the goal are
//! written), `team` and `local` (the two views of ŝ_t), `schema` (answer
//! schemas and template-shaped answers), `answer` (parsing answers back).
//! This file assembles a prompt.

mod answer;
pub mod budget;
pub mod cases;
pub mod constrain;
mod local;
mod names;
mod schema;
mod team;
mod templates;

pub use answer::{AnswerError, WrittenProposal, answer_reason, parse_answer, parse_robot_id};
pub use budget::fit_to_budget;
pub use cases::{Case, CaseLibrary, MAX_CASES};
pub use constrain::constrained_schema;
pub use schema::{answer_for, answer_json, schema};
pub use templates::{PROMPTS_DIR_ENV, system_text};

use crate::reasoner::{ReasonerRequest, RequestKind, Stage};
use names::chain_line;
/// How the prompt writes a room or an object, for text that must match it.
pub(crate) use names::{obj_name, room_name};
use serde_json::Value;
use shared_types::RobotId;
use std::fmt::Write as _;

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
            local::render_local(&mut user, req, *robot)
        }
        _ => team::render_state(&mut user, req, &focus),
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
            if !crate::reasoner::repairs::offered(req).is_empty() {
                user.push_str(
                    "Or answer {\"choice\": \"<action>\"}: one action of the action space in its place, the rest kept.\n",
                );
            }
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

#[cfg(test)]
mod tests;
