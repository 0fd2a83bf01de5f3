//! The answer side of each template: the JSON schema an answer must match
//! (strict-mode structured output) and the answer a reasoner would write for
//! given proposals (the heuristic's completion-token estimate, test doubles).

use super::WrittenProposal;
use crate::reasoner::{ChainProposal, ReasonerRequest, Stage, repairs};
use serde_json::{Value, json};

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
    let chain =
        |p: Option<&ChainProposal>| json!(p.map(ChainProposal::action_texts).unwrap_or_default());
    let intention =
        |p: Option<&ChainProposal>| json!(p.map(|p| p.intention.clone()).unwrap_or_default());
    match stage {
        Stage::Construction => json!({
            "reason": reason,
            "robot_id_task_pairs": proposals.iter().map(|p| json!({
                "robot_id": p.robot.0, "intention": p.intention, "action_chain": p.action_texts()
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
            "action": first.and_then(|p| p.actions.first()).map(ToString::to_string).unwrap_or_default()
        }),
    }
}

/// The answer a reasoner writes for these proposals to `req`: a refinement
/// whose chain starts with an offered repair and then commits to what the
/// chain's rest commits to is written as that choice ([`repairs::as_choice`]),
/// anything else as [`answer_json`] writes it.
pub fn answer_for(req: &ReasonerRequest, proposals: &[ChainProposal], reason: &str) -> Value {
    let stage = req.kind.stage();
    if let (Stage::Refinement, [p]) = (stage, proposals) {
        // Only a chain whose every action names what ŝ_t knows is a choice
        // (a made-up id stays in the text, for the codec to refuse).
        if let Ok(known) = WrittenProposal::of(p).resolve(&req.state)
            && let Some((a, _)) = repairs::as_choice(req, &known.actions)
        {
            return json!({ "choice": a.to_string() });
        }
    }
    answer_json(stage, proposals, reason)
}
