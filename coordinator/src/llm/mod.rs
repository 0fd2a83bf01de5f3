//! The LLM reasoner: renders a request into a prompt, asks an
//! OpenAI-compatible `/v1/chat/completions` server, extracts and checks the
//! JSON answer, repairs it once by quoting the errors back, and falls back
//! to the heuristic when the LLM still fails, so an episode always goes on.
//!
//! * [`config`]: [`LlmConfig`] (env defaults, API key never serialized/printed).
//! * [`client`]: the HTTP client (timeouts, retries, backoff, concurrency).
//! * [`error`]: why a chat call failed ([`ChatError`]).
//! * [`completion`]: a completion's body parsed (content, usage, served model).
//! * [`extract`]: the first JSON object in what a model wrote.
//! * [`liveness`]: a hung server told from a slow one (a probe after a few seconds).
//! * [`core`]: the codec over the planning core's prompts and action space.
//! * [`mock`]: a scripted OpenAI server on a local port, for tests.
//! * [`served`]: the model the server serves, and per-request transcripts.
//!
//! Cancellation: the future returned by [`LlmReasoner::call`] owns its HTTP
//! requests; dropping it (or aborting the task that polls it) cancels them.
//! [`LlmReasoner::call_cancellable`] also stops on a `watch` signal.

pub mod client;
pub mod completion;
pub mod config;
pub mod core;
pub mod error;
pub mod extract;
pub mod liveness;
#[cfg(any(test, feature = "testing"))]
pub mod mock;
mod reply;
pub mod served;

pub use client::{CallStats, ChatClient, ChatError, ChatMessage, ChatResponse, ResponseSchema};
pub use config::{LlmConfig, LlmConfigError, StructuredOutput};
pub use core::{CoreCodec, asked_robots};
pub use extract::{ExtractError, extract_json};
#[cfg(any(test, feature = "testing"))]
pub use mock::{MockLlmServer, MockRequest, Reply, RequestTap};

use crate::reasoner::{
    AnswerNotes, BoxFuture, ChainProposal, Reasoner, ReasonerAnswer, ReasonerError,
    ReasonerRequest, Usage,
};
use serde_json::Value;
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;
use tokio::sync::watch;

/// A rendered prompt: what is sent, and the shape the answer must have.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderedPrompt {
    /// System message.
    pub system: String,
    /// User message.
    pub user: String,
    /// JSON schema for `json_schema` structured output (`None`: json_object).
    pub schema: Option<ResponseSchema>,
}

/// A decoded, checked answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Decoded {
    /// One proposal per robot asked about.
    pub proposals: Vec<ChainProposal>,
    /// Free-text reasoning from the answer.
    pub reason: String,
}

/// Why an answer cannot be used; the sentences are quoted in the repair call.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// Not JSON, or JSON of the wrong shape.
    #[error("wrong shape: {}", .0.join("; "))]
    Shape(Vec<String>),
    /// The right shape, but some actions are not in the action space.
    #[error("invalid actions: {}", .0.join("; "))]
    Actions(Vec<String>),
}

impl DecodeError {
    /// The individual error sentences.
    pub fn messages(&self) -> &[String] {
        match self {
            DecodeError::Shape(m) | DecodeError::Actions(m) => m,
        }
    }
}

/// Turns requests into prompts and answers into checked proposals. The LLM
/// client is independent of the planning core through this seam:
/// [`CoreCodec`] wires in the planning core's templates and action space;
/// tests may plug in their own.
pub trait PromptCodec: Send + Sync {
    /// The prompt for `req`.
    fn render(&self, req: &ReasonerRequest) -> RenderedPrompt;
    /// Checks a JSON answer against the stage's shape and `req.state`'s action space.
    fn decode(&self, req: &ReasonerRequest, answer: &Value) -> Result<Decoded, DecodeError>;
}

/// The LLM reasoner (`llm:<model>`). Cheap to clone; clones share the
/// client, its connection pool and its concurrency limit.
#[derive(Clone)]
pub struct LlmReasoner {
    client: Arc<ChatClient>,
    codec: Arc<dyn PromptCodec>,
    fallback: Option<Arc<dyn Reasoner>>,
    served: Arc<served::Served>,
    transcripts: Arc<served::Transcripts>,
    #[cfg(any(test, feature = "testing"))]
    tap: Option<RequestTap>,
}

impl LlmReasoner {
    /// A reasoner talking to `config`'s server through `codec`, answering
    /// with `fallback` when the LLM fails (if `config.fallback` is set).
    pub fn new(
        config: LlmConfig,
        codec: Arc<dyn PromptCodec>,
        fallback: Option<Arc<dyn Reasoner>>,
    ) -> Result<Self, ReasonerError> {
        if config.base_url.trim().is_empty() {
            return Err(ReasonerError::Config("empty base-url".into()));
        }
        if config.model.trim().is_empty() {
            return Err(ReasonerError::Config("empty model".into()));
        }
        let client = ChatClient::new(config).map_err(|e| ReasonerError::Config(e.to_string()))?;
        Ok(LlmReasoner {
            client: Arc::new(client),
            codec,
            fallback,
            served: Arc::default(),
            transcripts: Arc::default(),
            #[cfg(any(test, feature = "testing"))]
            tap: None,
        })
    }

    /// Publishes each request in `tap` while it is being answered, so the
    /// mock's smart mode can answer it (tests only; costs a map insert).
    #[cfg(any(test, feature = "testing"))]
    pub fn with_tap(mut self, tap: RequestTap) -> Self {
        self.tap = Some(tap);
        self
    }

    /// The HTTP client (for its config and current structured-output mode).
    pub fn client(&self) -> &ChatClient {
        &self.client
    }

    /// Like [`Reasoner::call`], but gives up with `Cancelled` as soon as
    /// `cancel` becomes true (or its sender is dropped).
    pub fn call_cancellable(
        &self,
        req: ReasonerRequest,
        mut cancel: watch::Receiver<bool>,
    ) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>> {
        let fut = self.call(req);
        Box::pin(async move {
            if *cancel.borrow() {
                return Err(ReasonerError::Cancelled);
            }
            tokio::select! {
                r = fut => r,
                _ = async {
                    loop {
                        if cancel.changed().await.is_err() || *cancel.borrow() {
                            break;
                        }
                    }
                } => Err(ReasonerError::Cancelled),
            }
        })
    }

    /// What `/v1/models` and the answers say the server serves.
    pub fn served(&self) -> &served::Served {
        &self.served
    }

    async fn answer(self, req: ReasonerRequest) -> Result<ReasonerAnswer, ReasonerError> {
        let id = req.id;
        let mut calls = Vec::new();
        let result = self.answer_logged(req, &mut calls).await;
        let mode = format!("{:?}", self.client.structured_output());
        self.transcripts.put(id, calls, &mode);
        result
    }

    async fn answer_logged(
        &self,
        req: ReasonerRequest,
        calls: &mut Vec<Value>,
    ) -> Result<ReasonerAnswer, ReasonerError> {
        let start = Instant::now();
        #[cfg(any(test, feature = "testing"))]
        let _guard = self.tap.as_ref().map(|t| t.publish(&req));
        let prompt = self.codec.render(&req);
        let mut messages = vec![
            ChatMessage::system(prompt.system),
            ChatMessage::user(prompt.user),
        ];
        let mut stats = CallStats::default();
        let mut notes = AnswerNotes::default();
        let mut failure;
        let mut attempt = 0u32;
        loop {
            let resp = match self
                .client
                .complete(&messages, prompt.schema.as_ref(), Some(req.id), &mut stats)
                .await
            {
                Ok(r) => {
                    self.served.saw(&r);
                    if self.transcripts.enabled() {
                        calls.push(served::call_entry(&r));
                    }
                    r
                }
                Err(e) if e.is_config() => {
                    let cfg = self.client.config();
                    let msg = format!(
                        "the LLM server refused the configuration: {e} (POST {}, model `{}`; check --llm-base-url (with /v1), --llm-model and OPENAI_API_KEY, or pass --llm-fallback heuristic)",
                        cfg.chat_url(),
                        self.client.model()
                    );
                    if !cfg.fallback_on_config_error {
                        return Err(ReasonerError::Config(msg));
                    }
                    failure = ReasonerError::Config(msg);
                    break;
                }
                Err(e) => {
                    tracing::warn!(request = req.id, error = %e, "LLM call failed");
                    failure = ReasonerError::Transport(e.to_string());
                    break;
                }
            };
            match self.check(&req, &resp) {
                Ok(decoded) => {
                    if attempt == 0 {
                        notes.json_valid = true;
                    }
                    notes.repaired = attempt > 0;
                    notes.calls = stats.calls;
                    notes.retries = stats.retries;
                    return Ok(ReasonerAnswer {
                        proposals: decoded.proposals,
                        reason: decoded.reason,
                        usage: stats.usage,
                        latency: start.elapsed(),
                        notes,
                    });
                }
                Err(e) => {
                    if attempt == 0 {
                        notes.json_valid = matches!(e, DecodeError::Actions(_));
                    }
                    tracing::info!(request = req.id, attempt, error = %e, "unusable LLM answer");
                    failure = ReasonerError::Unusable(e.to_string());
                    if attempt >= self.client.config().max_repairs {
                        break;
                    }
                    attempt += 1;
                    notes.repaired = true;
                    // a bounded excerpt of the answer, never the whole of it
                    messages.push(ChatMessage::assistant(excerpt(
                        &resp.content,
                        REPAIR_EXCERPT_CHARS,
                    )));
                    messages.push(ChatMessage::user(repair_message(&e)));
                }
            }
        }
        notes.calls = stats.calls;
        notes.retries = stats.retries;
        self.fall_back(req, failure, stats.usage, notes, start)
            .await
    }

    /// Truncation, JSON extraction and the codec's checks, as one verdict.
    fn check(&self, req: &ReasonerRequest, resp: &ChatResponse) -> Result<Decoded, DecodeError> {
        if resp.truncated() {
            return Err(DecodeError::Shape(vec![
                "the answer was cut off (finish_reason = length); answer shorter, JSON only".into(),
            ]));
        }
        let value =
            extract_json(&resp.content).map_err(|e| DecodeError::Shape(vec![e.to_string()]))?;
        self.codec.decode(req, &value)
    }

    async fn fall_back(
        &self,
        req: ReasonerRequest,
        failure: ReasonerError,
        usage: Usage,
        mut notes: AnswerNotes,
        start: Instant,
    ) -> Result<ReasonerAnswer, ReasonerError> {
        let fallback = match &self.fallback {
            Some(f) if self.client.config().fallback => f.clone(),
            _ => return Err(failure),
        };
        let ans = fallback.call(req).await?;
        notes.fell_back = true;
        Ok(ReasonerAnswer {
            proposals: ans.proposals,
            reason: format!("fallback to {} after: {failure}", fallback.name()),
            // Only tokens the LLM actually spent; the heuristic's are estimates of nothing sent.
            usage,
            latency: start.elapsed(),
            notes,
        })
    }
}

/// Most characters of the unusable answer quoted back in a repair call.
pub const REPAIR_EXCERPT_CHARS: usize = 2000;
/// Most error sentences quoted in a repair call, and characters of each.
const REPAIR_ERRORS: usize = 8;
const REPAIR_ERROR_CHARS: usize = 300;

/// The first `max` characters of `text`, marked when cut.
pub fn excerpt(text: &str, max: usize) -> String {
    let mut out: String = text.chars().take(max).collect();
    if out.len() < text.len() {
        out.push_str(" …[cut]");
    }
    out
}

/// The user message of a repair call: the errors (at most
/// `REPAIR_ERRORS`, each bounded), quoted, and what to do.
pub fn repair_message(err: &DecodeError) -> String {
    let mut s = String::from("Your previous answer cannot be used:\n");
    let all = err.messages();
    for m in all.iter().take(REPAIR_ERRORS) {
        s.push_str("- ");
        s.push_str(&excerpt(m, REPAIR_ERROR_CHARS));
        s.push('\n');
    }
    if all.len() > REPAIR_ERRORS {
        s.push_str(&format!("- ... and {} more\n", all.len() - REPAIR_ERRORS));
    }
    s.push_str(
        "Answer again with only the JSON object in the required format. \
         Use only actions from the action space, written exactly as listed, with their ids.",
    );
    s
}

impl Reasoner for LlmReasoner {
    fn name(&self) -> String {
        format!("llm:{}", self.client.model())
    }

    fn call(&self, req: ReasonerRequest) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>> {
        Box::pin(self.clone().answer(req))
    }

    fn settings(&self) -> Value {
        let cfg = self.client.config();
        serde_json::json!({
            "name": self.name(),
            // LlmConfig never serializes its API key.
            "llm": serde_json::to_value(cfg).unwrap_or(Value::Null),
            "structured-output-now": format!("{:?}", self.client.structured_output()),
        })
    }

    fn served_model(&self) -> Option<String> {
        self.served.model(&self.client.config().model)
    }

    fn prepare(&self) -> BoxFuture<()> {
        let me = self.clone();
        Box::pin(async move {
            let cfg = me.client.config();
            me.served.probe(cfg).await;
            // no model asked for, and the server serves one: name that one
            if let [only] = me.served.listed().as_slice()
                && !cfg.model_asked
                && *only != cfg.model
            {
                tracing::info!(
                    default = %cfg.model,
                    served = %only,
                    "no LLM model asked for: requests name the one the server serves"
                );
                me.client.use_model(only.clone());
            }
        })
    }

    fn keep_transcripts(&self) {
        self.transcripts.enable();
    }

    fn take_transcript(&self, id: u64) -> Option<Value> {
        self.transcripts.take(id)
    }
}
