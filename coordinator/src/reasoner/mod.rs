//! The reasoner seam: one trait, four ELHPlan requests (construct, refine,
//! insert, resolve) plus `NextAction` for the stepwise baseline. The
//! heuristic and the LLM implement it; the planner never knows which.
//!
//! Answers carry actions as *text*, exactly as an LLM would write them, so
//! both reasoners go through the same parser and validator: nothing a
//! reasoner says reaches a robot unchecked.
//!
//! [`Fallback`] is the synchronous side of the seam: what the planner asks
//! when it must decide for a robot now (an unusable answer, too many asks).
//! [`rules`] holds the built-in planning rules, the default fallback and the
//! core of the heuristic reasoner.

pub mod latency;
pub mod repairs;
pub mod rules;
pub mod trips;

use crate::memory::StateEstimate;
use serde::{Deserialize, Serialize};
use shared_types::{Action, ActionChain, RobotId};
use std::borrow::Cow;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;
use thiserror::Error;

/// Which ELHPlan stage a call serves; calls and tokens are counted per stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// Template 1: assign chains to robots.
    Construction,
    /// Template 2: realign a chain whose next action is infeasible.
    Refinement,
    /// Template 3: replace a `replan` placeholder with a new chain.
    Insertion,
    /// Template 4: rebuild two conflicting chains.
    Conflict,
    /// The stepwise baseline: one call per action.
    Stepwise,
}

impl Stage {
    /// Every stage, in report order.
    pub const ALL: [Stage; 5] = [
        Stage::Construction,
        Stage::Refinement,
        Stage::Insertion,
        Stage::Conflict,
        Stage::Stepwise,
    ];

    /// Lower-case name for reports.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Construction => "construction",
            Stage::Refinement => "refinement",
            Stage::Insertion => "insertion",
            Stage::Conflict => "conflict",
            Stage::Stepwise => "stepwise",
        }
    }
}

/// What is asked.
#[derive(Clone, Debug, PartialEq)]
pub enum RequestKind {
    /// Assign a chain to each of these robots (all idle ones, or one whose chain is exhausted).
    Construct {
        /// Robots that need a chain.
        robots: Vec<RobotId>,
    },
    /// The next action of `robot`'s chain is infeasible: realign the chain to its intention.
    Refine {
        /// Robot whose chain is refined.
        robot: RobotId,
        /// Its chain, cursor at the infeasible action.
        chain: ActionChain,
        /// The infeasible action.
        failed: Action,
        /// Why it is infeasible (validator or robot report), quoted in the prompt.
        reason: String,
    },
    /// The next action of `robot`'s chain is `replan`: plan that part now.
    Insert {
        /// Robot whose chain gets the insertion.
        robot: RobotId,
        /// Its chain, cursor at the `replan`.
        chain: ActionChain,
    },
    /// Two robots' chains target the same thing: rebuild both.
    Resolve {
        /// The two robots.
        robots: [RobotId; 2],
        /// Their chains.
        chains: [ActionChain; 2],
        /// What they both target, quoted in the prompt.
        conflict: String,
    },
    /// Stepwise baseline: the single next action of `robot`.
    NextAction {
        /// Robot asking.
        robot: RobotId,
    },
}

impl RequestKind {
    /// The stage this request is counted under.
    pub fn stage(&self) -> Stage {
        match self {
            RequestKind::Construct { .. } => Stage::Construction,
            RequestKind::Refine { .. } => Stage::Refinement,
            RequestKind::Insert { .. } => Stage::Insertion,
            RequestKind::Resolve { .. } => Stage::Conflict,
            RequestKind::NextAction { .. } => Stage::Stepwise,
        }
    }
}

/// A request with the state it must be answered against. The state is a
/// snapshot: the planner keeps going while the call is in flight.
#[derive(Clone, Debug)]
pub struct ReasonerRequest {
    /// Ticket; the answer event carries it back.
    pub id: u64,
    /// What is asked.
    pub kind: RequestKind,
    /// ŝ_t at the time of asking.
    pub state: Arc<StateEstimate>,
    /// Every robot's current chain (index = robot id), for context.
    pub chains: Vec<Option<ActionChain>>,
    /// Whether chains carry intentions (false in the `no-intention` ablation).
    pub with_intention: bool,
}

impl ReasonerRequest {
    /// ŝ_t where the actions asked of `robot` begin. A refinement asked
    /// while the robot still runs its chain's previous action (the
    /// validator looking ahead) replaces the chain after that action, so
    /// its new actions start from the state the running action leaves; the
    /// action space offered, and constrained decoding's enum, are what will
    /// be feasible then. Anything else starts now (an idle robot; a default
    /// the answer pre-empts; an early insertion, asked on a predicted ŝ).
    pub fn start_state(&self, robot: RobotId) -> Cow<'_, StateEstimate> {
        let RequestKind::Refine {
            robot: r, chain, ..
        } = &self.kind
        else {
            return Cow::Borrowed(&self.state);
        };
        let running = self.state.robots.get(robot.index()).and_then(|rb| rb.doing);
        if *r != robot || running.is_none() || running.as_ref() != chain.executed().last() {
            return Cow::Borrowed(&self.state);
        }
        Cow::Owned(crate::space::after_running(&self.state, robot))
    }
}

/// One robot's proposed chain, typed: what every reasoner returns. Text
/// exists only inside the LLM path ([`crate::prompt::WrittenProposal`]) and
/// in recordings, so the planner never parses an answer again.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChainProposal {
    /// Robot the chain is for.
    pub robot: RobotId,
    /// Intention text (empty in the `no-intention` ablation).
    pub intention: String,
    /// The actions, resolved against the request's ŝ_t (an id the reasoner
    /// invented never gets here: its text does not resolve).
    pub actions: Vec<Action>,
}

impl ChainProposal {
    /// The actions in the grammar's canonical text (logs, tests).
    pub fn action_texts(&self) -> Vec<String> {
        self.actions.iter().map(ToString::to_string).collect()
    }
}

/// Token usage of one call. Real numbers from the server's `usage` when it
/// gives them; otherwise estimated with a tokenizer, and flagged so.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Usage {
    /// Prompt tokens.
    pub prompt_tokens: u64,
    /// Completion tokens.
    pub completion_tokens: u64,
    /// Prompt tokens the server served from its cache.
    pub cached_prompt_tokens: u64,
    /// True when counted by us rather than reported by a server.
    pub estimated: bool,
}

impl Usage {
    /// Sum of prompt and completion tokens.
    pub fn total(&self) -> u64 {
        self.prompt_tokens + self.completion_tokens
    }

    /// Adds another call's usage (estimated if either is).
    pub fn add(&mut self, other: &Usage) {
        self.prompt_tokens += other.prompt_tokens;
        self.completion_tokens += other.completion_tokens;
        self.cached_prompt_tokens += other.cached_prompt_tokens;
        self.estimated |= other.estimated;
    }
}

/// What happened on the way to an answer (LLM path), counted per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AnswerNotes {
    /// HTTP calls made (1 unless retried or repaired).
    pub calls: u32,
    /// The first answer was valid JSON of the right shape.
    pub json_valid: bool,
    /// A repair call was needed.
    pub repaired: bool,
    /// The LLM failed and the heuristic answered instead.
    pub fell_back: bool,
    /// Transport retries (timeouts, 429, 5xx, dropped connections).
    pub retries: u32,
}

/// A reasoner's answer to one request.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReasonerAnswer {
    /// Proposed chains, one per robot asked about.
    pub proposals: Vec<ChainProposal>,
    /// Free-text reasoning the reasoner gave (kept for logs, not parsed).
    pub reason: String,
    /// Tokens spent.
    pub usage: Usage,
    /// Time the call took.
    pub latency: Duration,
    /// Repair / fallback bookkeeping.
    pub notes: AnswerNotes,
}

/// Why a reasoner gave no answer.
#[derive(Debug, Error)]
pub enum ReasonerError {
    /// Transport failure after all retries.
    #[error("transport: {0}")]
    Transport(String),
    /// The server answered, but not with anything usable, even after repair.
    #[error("unusable answer: {0}")]
    Unusable(String),
    /// The request was cancelled because it is no longer needed.
    #[error("cancelled")]
    Cancelled,
    /// Misconfiguration (no base URL, bad model name...).
    #[error("configuration: {0}")]
    Config(String),
}

/// A boxed future, so reasoners can be chosen at run time.
pub type BoxFuture<T> = Pin<Box<dyn Future<Output = T> + Send + 'static>>;

/// Anything that can answer planning requests. Implementations must be
/// cheap to call: heavy work happens inside the returned future, which the
/// coordinator runs as a tokio task.
pub trait Reasoner: Send + Sync {
    /// Short name for reports (`heuristic`, `llm:<model>`).
    fn name(&self) -> String;

    /// Starts answering `req`.
    fn call(&self, req: ReasonerRequest) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>>;

    /// A fresh copy for another episode, for a reasoner that keeps
    /// per-episode state (the synthetic reasoner's stale-view history);
    /// `None`: episodes share this one (an LLM client and its limits).
    fn for_episode(&self) -> Option<Arc<dyn Reasoner>> {
        None
    }

    /// The settings that produced the answers (kind, presets, LLM config
    /// without secrets), for the provenance of results.
    fn settings(&self) -> serde_json::Value {
        serde_json::json!({ "name": self.name() })
    }

    /// The model the server says it serves (an LLM's `/v1/models` or its
    /// answers' `model` field), so results name it rather than a default.
    fn served_model(&self) -> Option<String> {
        None
    }

    /// Once before an episode: an LLM asks the server what it serves.
    /// Never fails; a reasoner that cannot find out leaves it unknown.
    fn prepare(&self) -> BoxFuture<()> {
        Box::pin(async {})
    }

    /// From now on keep, per request, what was exchanged beyond the
    /// answer (an LLM's raw completions) for [`Reasoner::take_transcript`].
    fn keep_transcripts(&self) {}

    /// What request `id` exchanged beyond its answer, once, if kept.
    fn take_transcript(&self, _id: u64) -> Option<serde_json::Value> {
        None
    }
}

/// Decides for a robot at once, without a call: the planner's last resort,
/// so no robot stalls. Must be deterministic for lockstep episodes to repeat.
pub trait Fallback: Send + Sync + std::fmt::Debug {
    /// Proposals for `req` (the planner asks one robot's construction), at
    /// most `max_len` actions each, as text like an answer's.
    fn propose(&self, req: &ReasonerRequest, max_len: usize) -> Vec<ChainProposal>;
}
