//! Reading a stage's answer JSON back into proposals: tolerant of how a
//! model spells ids, keys and chains, strict about which robots it names.
//! The actions stay text here ([`WrittenProposal`]); [`WrittenProposal::resolve`]
//! turns them into the typed [`ChainProposal`] every reasoner returns.

use crate::memory::StateEstimate;
use crate::reasoner::{ChainProposal, Stage};
use crate::space::{self, ProposalError};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use shared_types::RobotId;
use thiserror::Error;

/// One robot's chain as a model writes it (and as recordings keep it):
/// action text that only [`WrittenProposal::resolve`] makes actions of.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WrittenProposal {
    /// Robot the chain is for.
    pub robot: RobotId,
    /// Intention text (empty in the `no-intention` ablation).
    pub intention: String,
    /// Actions in the grammar's text form.
    pub actions: Vec<String>,
}

impl WrittenProposal {
    /// The text a typed proposal is written as (canonical action text).
    pub fn of(p: &ChainProposal) -> WrittenProposal {
        WrittenProposal {
            robot: p.robot,
            intention: p.intention.clone(),
            actions: p.actions.iter().map(ToString::to_string).collect(),
        }
    }

    /// The typed proposal, every action resolved against the names `state`
    /// knows; all errors are returned so a repair prompt can quote them.
    pub fn resolve(&self, state: &StateEstimate) -> Result<ChainProposal, Vec<ProposalError>> {
        space::resolve_proposal(state, self.robot, &self.actions).map(|actions| ChainProposal {
            robot: self.robot,
            intention: self.intention.clone(),
            actions,
        })
    }

    /// The typed proposal with the actions that do not resolve left out
    /// (a recording replayed against the state it was made on loses none).
    pub fn resolve_lenient(&self, state: &StateEstimate) -> ChainProposal {
        ChainProposal {
            robot: self.robot,
            intention: self.intention.clone(),
            actions: space::resolve_lenient(state, &self.actions).0,
        }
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
) -> Result<Vec<WrittenProposal>, AnswerError> {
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
                out.push(WrittenProposal {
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
            Ok(vec![WrittenProposal {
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
                out.push(WrittenProposal {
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
            Ok(vec![WrittenProposal {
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
