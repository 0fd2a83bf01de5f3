//! The codec of real runs: the planning core's templates
//! (`crate::prompt::render`), its shape parser (`crate::prompt::parse_answer`)
//! and its action space (`crate::space::resolve_proposal`), so the LLM and
//! the heuristic are judged by the same rules.

use super::client::ResponseSchema;
use super::{DecodeError, Decoded, LlmConfig, LlmReasoner, PromptCodec, RenderedPrompt};
use crate::heuristic::HeuristicReasoner;
use crate::prompt;
use crate::prompt::CaseLibrary;
use crate::reasoner::{ChainProposal, ReasonerError, ReasonerRequest, RequestKind, repairs};
use serde_json::Value;
use shared_types::RobotId;
use std::sync::Arc;

/// [`PromptCodec`] over the planning core's prompts and action space.
#[derive(Clone, Debug)]
pub struct CoreCodec {
    cases: Arc<CaseLibrary>,
}

impl CoreCodec {
    /// A codec drawing few-shot cases from `cases`.
    pub fn new(cases: Arc<CaseLibrary>) -> Self {
        CoreCodec { cases }
    }
}

/// The robots a request asks about, in answer order.
pub fn asked_robots(kind: &RequestKind) -> Vec<RobotId> {
    match kind {
        RequestKind::Construct { robots } => robots.clone(),
        RequestKind::Refine { robot, .. }
        | RequestKind::Insert { robot, .. }
        | RequestKind::NextAction { robot } => vec![*robot],
        RequestKind::Resolve { robots, .. } => robots.to_vec(),
    }
}

impl PromptCodec for CoreCodec {
    fn render(&self, req: &ReasonerRequest) -> RenderedPrompt {
        let p = prompt::render(req, &self.cases);
        RenderedPrompt {
            system: p.system,
            user: p.user,
            schema: Some(ResponseSchema {
                name: format!("elhplan_{}", p.stage.name()),
                schema: p.schema,
                constrained: Some(prompt::constrained_schema(req, &asked_robots(&req.kind))),
            }),
        }
    }

    fn decode(&self, req: &ReasonerRequest, answer: &Value) -> Result<Decoded, DecodeError> {
        let robots = asked_robots(&req.kind);
        if let Some(d) = decode_choice(req, answer)? {
            return Ok(d);
        }
        let written = prompt::parse_answer(req.kind.stage(), answer, &robots)
            .map_err(|e| DecodeError::Shape(vec![e.to_string()]))?;
        let mut proposals = Vec::with_capacity(written.len());
        let mut errs = Vec::new();
        // Text ends here: the planner gets typed actions.
        for w in &written {
            match w.resolve(&req.state) {
                Ok(p) => proposals.push(p),
                Err(es) => errs.extend(es.iter().map(|e| format!("robot {}, {e}", w.robot.0))),
            }
        }
        if errs.is_empty() {
            Ok(Decoded {
                proposals,
                reason: prompt::answer_reason(req.kind.stage(), answer),
            })
        } else {
            Err(DecodeError::Actions(errs))
        }
    }
}

/// A refinement answered by the action that takes the refused one's place
/// (`{"choice": "<action>"}`, no `action_chain`): the chain it stands for.
/// `None` when the answer is not a choice; an error names the bad choice.
fn decode_choice(req: &ReasonerRequest, answer: &Value) -> Result<Option<Decoded>, DecodeError> {
    let (RequestKind::Refine { robot, chain, .. }, Value::Object(o)) = (&req.kind, answer) else {
        return Ok(None);
    };
    let Some(v) = o.get("choice").filter(|_| !o.contains_key("action_chain")) else {
        return Ok(None);
    };
    let text = v
        .as_str()
        .ok_or_else(|| DecodeError::Shape(vec![format!("choice {v} is not an action")]))?;
    let actions =
        repairs::chosen(req, text.trim()).map_err(|e| DecodeError::Actions(vec![e.to_string()]))?;
    Ok(Some(Decoded {
        proposals: vec![ChainProposal {
            robot: *robot,
            intention: chain.intention.clone(),
            actions,
        }],
        reason: prompt::answer_reason(req.kind.stage(), answer),
    }))
}

impl LlmReasoner {
    /// The reasoner of real runs: the core's prompts with the embedded case
    /// library, and the heuristic as fallback.
    pub fn with_core(config: LlmConfig) -> Result<LlmReasoner, ReasonerError> {
        let cases = Arc::new(CaseLibrary::load());
        LlmReasoner::new(
            config,
            Arc::new(CoreCodec::new(cases)),
            Some(Arc::new(HeuristicReasoner::unpriced())),
        )
    }
}
