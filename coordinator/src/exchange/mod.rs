//! Reasoner exchanges on disk: every request a reasoner was asked (its
//! prompt messages, stage, robots), what came back (answer, usage, latency,
//! outcome, an LLM's raw completions) as one JSON line each in the episode
//! folder (`exchanges.jsonl`), written by [`Recorder`] at the reasoner seam
//! (any reasoner), and answered again from such a file by [`Replay`], so an
//! LLM episode re-runs offline and, in lockstep, identically.
//!
//! File format ([`FORMAT`]): a [`Header`] line, then one [`Exchange`] line
//! per request in the order answers ended (`seq` is the order asked). A
//! stage's system message is written the first time its hash appears; every
//! later line carries the hash only.

mod record;
mod replay;

pub use record::{Mirror, Recorder};
pub use replay::Replay;

use crate::memory::StateEstimate;
use crate::prompt::WrittenProposal;
use crate::reasoner::{
    AnswerNotes, ChainProposal, ReasonerAnswer, ReasonerError, ReasonerRequest, Stage, Usage,
};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::time::Duration;
use thiserror::Error;

/// The file name of a recording inside an episode folder.
pub const FILE_NAME: &str = "exchanges.jsonl";

/// Version of the line format; a replay refuses another.
pub const FORMAT: u32 = 1;

/// One line of a recording.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Line {
    /// First line: who answered, with what.
    Header(Header),
    /// One request and what came of it.
    Exchange(Box<Exchange>),
}

/// What a recording was made with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Header {
    /// [`FORMAT`].
    pub format: u32,
    /// The reasoner's name.
    pub reasoner: String,
    /// Its settings (no secrets).
    pub settings: Value,
    /// Commit of the build that recorded.
    pub commit: String,
    /// Hash of the prompt templates it loaded.
    pub prompts_hash: String,
}

/// How a request ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Answered at the first try.
    Answered,
    /// Answered after a repair call.
    Repaired,
    /// The reasoner failed and its fallback answered.
    FellBack,
    /// No answer: see `error`.
    Error,
    /// Dropped before it ended (the planner no longer needed it).
    Cancelled,
}

/// One request and its answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Exchange {
    /// Order asked (0, 1, ...), across stages.
    pub seq: u64,
    /// The planner's request id.
    pub request_id: u64,
    /// Stage asked.
    pub stage: Stage,
    /// Robots asked about, in answer order.
    pub robots: Vec<u8>,
    /// Hash of the system message.
    pub system_hash: String,
    /// Hash of the user message.
    pub user_hash: String,
    /// The system message, on the first line with this hash.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub system: Option<String>,
    /// The user message.
    pub user: String,
    /// How it ended.
    pub outcome: Outcome,
    /// The answer, unless it ended in an error or was cancelled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub answer: Option<RecordedAnswer>,
    /// The error, if it ended in one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<RecordedError>,
    /// An LLM's raw completions and mode, if the reasoner kept them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transcript: Option<Value>,
    /// The model the server said answered, as known after this request.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub served_model: Option<String>,
    /// The answer judged against the request's ŝ_t (diagnostics only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check: Option<AnswerCheck>,
}

/// An answer judged against the request's ŝ_t when it came back: what the
/// benchmark of constrained decoding counts (feasible, wait-only answers).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct AnswerCheck {
    /// Per proposal: its first action parses and is feasible where it
    /// would start (`ReasonerRequest::start_state`; `[wait]` and `replan`
    /// count as feasible).
    pub first_feasible: Vec<bool>,
    /// Every proposal holds nothing but `[wait]` (valid and useless).
    pub wait_only: bool,
}

impl AnswerCheck {
    /// Judges `proposals` against the state each robot's new actions start
    /// from ([`ReasonerRequest::start_state`]).
    pub fn of(req: &ReasonerRequest, proposals: &[ChainProposal]) -> AnswerCheck {
        use shared_types::Action;
        let first_feasible = proposals
            .iter()
            .map(|p| match p.actions.first() {
                Some(Action::Wait | Action::Replan) => true,
                Some(a) => crate::space::feasible(&req.start_state(p.robot), p.robot, a).is_ok(),
                None => false,
            })
            .collect();
        let wait_only = proposals
            .iter()
            .all(|p| p.actions.iter().all(|a| *a == Action::Wait));
        AnswerCheck {
            first_feasible,
            wait_only,
        }
    }
}

/// A [`ReasonerAnswer`] as recorded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct RecordedAnswer {
    /// Proposed chains (canonical action text).
    pub proposals: Vec<WrittenProposal>,
    /// The reasoner's free text.
    pub reason: String,
    /// Tokens spent.
    pub usage: Usage,
    /// Latency, milliseconds.
    pub latency_ms: f64,
    /// Repair and fallback bookkeeping.
    pub notes: AnswerNotes,
}

impl RecordedAnswer {
    /// Recorded form of an answer.
    pub fn of(a: &ReasonerAnswer) -> RecordedAnswer {
        RecordedAnswer {
            proposals: a.proposals.iter().map(WrittenProposal::of).collect(),
            reason: a.reason.clone(),
            usage: a.usage,
            latency_ms: a.latency.as_secs_f64() * 1e3,
            notes: a.notes,
        }
    }

    /// The answer again, its actions resolved against the request's ŝ_t
    /// (the one they were written for, when the replay follows the run).
    pub fn answer(&self, state: &StateEstimate) -> ReasonerAnswer {
        ReasonerAnswer {
            proposals: self
                .proposals
                .iter()
                .map(|p| p.resolve_lenient(state))
                .collect(),
            reason: self.reason.clone(),
            usage: self.usage,
            latency: Duration::from_secs_f64((self.latency_ms / 1e3).clamp(0.0, 1e7)),
            notes: self.notes,
        }
    }

    /// The outcome its notes say.
    pub fn outcome(&self) -> Outcome {
        if self.notes.fell_back {
            Outcome::FellBack
        } else if self.notes.repaired {
            Outcome::Repaired
        } else {
            Outcome::Answered
        }
    }
}

/// A [`ReasonerError`] as recorded.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct RecordedError {
    /// `transport`, `unusable`, `cancelled` or `config`.
    pub kind: String,
    /// Its text.
    pub message: String,
}

impl RecordedError {
    /// Recorded form of an error.
    pub fn of(e: &ReasonerError) -> RecordedError {
        let (kind, message) = match e {
            ReasonerError::Transport(m) => ("transport", m.clone()),
            ReasonerError::Unusable(m) => ("unusable", m.clone()),
            ReasonerError::Cancelled => ("cancelled", String::new()),
            ReasonerError::Config(m) => ("config", m.clone()),
        };
        RecordedError {
            kind: kind.into(),
            message,
        }
    }

    /// The error again (an unknown kind reads as transport).
    pub fn error(&self) -> ReasonerError {
        match self.kind.as_str() {
            "unusable" => ReasonerError::Unusable(self.message.clone()),
            "cancelled" => ReasonerError::Cancelled,
            "config" => ReasonerError::Config(self.message.clone()),
            _ => ReasonerError::Transport(self.message.clone()),
        }
    }
}

/// Why a recording cannot be written or read.
#[derive(Debug, Error)]
pub enum ExchangeError {
    /// The file cannot be created, opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// A line is not a recording line.
    #[error("{path}:{line}: {reason}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
}
