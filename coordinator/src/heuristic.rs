//! The built-in reasoner: answers every request with the planning rules of
//! [`crate::reasoner::rules`], in the same text form an LLM would write, and
//! estimates the tokens the rendered prompt and the answer would have cost.
//! It is the baseline, the LLM's fallback when its answer is unusable, and
//! the test double for the whole cycle. (The planner falls back to the rules
//! through `reasoner::Fallback`, so it needs no prompt rendering or tokenizer.)

use crate::prompt::{self, CaseLibrary};
use crate::reasoner::{
    AnswerNotes, BoxFuture, Reasoner, ReasonerAnswer, ReasonerError, ReasonerRequest, Usage,
    repairs,
};
use crate::tokens;
use std::sync::Arc;
use std::time::Duration;

pub use crate::reasoner::rules::{DEFAULT_CHAIN_LEN, plan_request};

/// The heuristic answer with estimated token usage: the tokens the rendered
/// prompt and an answer in the template's JSON shape would have cost.
pub fn answer(req: &ReasonerRequest, cases: &CaseLibrary, max_len: usize) -> ReasonerAnswer {
    let mut a = answer_unpriced(req, max_len);
    let p = prompt::render(req, cases);
    let json = prompt::answer_for(req, &a.proposals, &a.reason);
    a.usage = Usage {
        prompt_tokens: tokens::count_static(&p.system) + tokens::count(&p.user),
        completion_tokens: tokens::count(&json.to_string()),
        cached_prompt_tokens: 0,
        estimated: true,
    };
    a
}

/// The heuristic answer without a token estimate (usage zero): what an LLM
/// reasoner falls back to, which reports only the tokens it really spent,
/// so rendering and tokenizing a prompt there would be thrown away.
pub fn answer_unpriced(req: &ReasonerRequest, max_len: usize) -> ReasonerAnswer {
    let (mut proposals, reason) = plan_request(req, max_len);
    // A chain that starts with an offered repair is answered by that choice:
    // what the planner gets is then the chain the choice stands for.
    if let [p] = proposals.as_mut_slice()
        && let Some((_, chosen)) = repairs::as_choice(req, &p.actions)
    {
        p.actions = chosen;
    }
    ReasonerAnswer {
        proposals,
        reason,
        usage: Usage::default(),
        latency: Duration::ZERO,
        notes: AnswerNotes {
            calls: 0,
            json_valid: true,
            ..AnswerNotes::default()
        },
    }
}

/// The rule-based reasoner.
#[derive(Clone, Debug)]
pub struct HeuristicReasoner {
    /// The prompts priced; `None`: answers carry no token estimate.
    cases: Option<Arc<CaseLibrary>>,
    max_chain_len: usize,
}

impl Default for HeuristicReasoner {
    fn default() -> Self {
        HeuristicReasoner::new()
    }
}

impl HeuristicReasoner {
    /// A heuristic reasoner with the embedded case library (for token accounting).
    pub fn new() -> HeuristicReasoner {
        HeuristicReasoner {
            cases: Some(Arc::new(CaseLibrary::load())),
            max_chain_len: DEFAULT_CHAIN_LEN,
        }
    }

    /// The same rules with no token estimate: an LLM reasoner's fallback,
    /// which discards the estimate (only tokens actually sent count).
    pub fn unpriced() -> HeuristicReasoner {
        HeuristicReasoner {
            cases: None,
            max_chain_len: DEFAULT_CHAIN_LEN,
        }
    }

    /// Caps the chains it writes (at least 2: an action and `replan`).
    pub fn with_max_chain_len(mut self, n: usize) -> HeuristicReasoner {
        self.max_chain_len = n.max(2);
        self
    }

    /// Answers synchronously (what `call` does inside its future).
    pub fn answer_now(&self, req: &ReasonerRequest) -> ReasonerAnswer {
        match &self.cases {
            Some(cases) => answer(req, cases, self.max_chain_len),
            None => answer_unpriced(req, self.max_chain_len),
        }
    }
}

impl Reasoner for HeuristicReasoner {
    fn name(&self) -> String {
        "heuristic".into()
    }

    fn call(&self, req: ReasonerRequest) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>> {
        let me = self.clone();
        Box::pin(async move { Ok(me.answer_now(&req)) })
    }
}
