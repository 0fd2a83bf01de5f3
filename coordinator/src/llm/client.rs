//! The OpenAI-compatible chat client: one POST to `{base_url}/chat/completions`
//! per attempt, with a per-call timeout, bounded retries (exponential backoff
//! with jitter; `Retry-After` honoured on 429), a concurrency limit, and an
//! automatic downgrade of `response_format` when a server rejects it.
//!
//! Cancellation: every method returns a future that owns its HTTP request;
//! dropping the future aborts the request and closes its connection.

use super::config::{LlmConfig, MaxTokensField, StructuredOutput};
use super::reply::{
    ERROR_BODY_BYTES, error_chain, mentions_response_format, names_the_other_token_field,
    read_prefix, refuses_schema, retry_after, snippet,
};
use crate::reasoner::Usage;
use serde::{Deserialize, Serialize};

pub use super::completion::{ChatResponse, parse_completion};
pub use super::error::ChatError;
use serde_json::{Value, json};
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Duration;
use tokio::sync::Semaphore;

/// Header that carries the reasoner request id, so a test server can tie a
/// chat call back to the planning request it serves. Harmless to real servers.
pub const REQUEST_ID_HEADER: &str = "x-elhplan-request-id";

/// One chat message of the OpenAI wire format.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChatMessage {
    /// `system`, `user` or `assistant`.
    pub role: String,
    /// The text.
    pub content: String,
}

impl ChatMessage {
    /// A system message.
    pub fn system(content: impl Into<String>) -> Self {
        ChatMessage {
            role: "system".into(),
            content: content.into(),
        }
    }

    /// A user message.
    pub fn user(content: impl Into<String>) -> Self {
        ChatMessage {
            role: "user".into(),
            content: content.into(),
        }
    }

    /// An assistant message (a previous answer, quoted back in a repair call).
    pub fn assistant(content: impl Into<String>) -> Self {
        ChatMessage {
            role: "assistant".into(),
            content: content.into(),
        }
    }
}

/// The JSON schema the answer must follow, for `json_schema` mode.
#[derive(Clone, Debug, PartialEq)]
pub struct ResponseSchema {
    /// Schema name (`[a-zA-Z0-9_-]`, as OpenAI requires).
    pub name: String,
    /// The JSON schema itself.
    pub schema: Value,
    /// The same schema over this request's A(ŝ_t) (enums of the actions
    /// each robot may take), sent instead while the client constrains.
    pub constrained: Option<Value>,
}

/// Attempt bookkeeping across one or more calls, so notes survive errors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CallStats {
    /// HTTP attempts made.
    pub calls: u32,
    /// Attempts that were retries after a transport failure.
    pub retries: u32,
    /// Usage summed over the attempts that returned a completion.
    pub usage: Usage,
    /// Times the token-cap field was switched (a server named the other).
    pub token_field_switches: u32,
}

/// The async client. Cheap to share behind an `Arc`; all state is internal.
pub struct ChatClient {
    cfg: LlmConfig,
    http: reqwest::Client,
    permits: Semaphore,
    mode: AtomicU8,
    /// Send a request's constrained schema (until a server refuses one).
    constrain: std::sync::atomic::AtomicBool,
    /// The token cap goes in `max_completion_tokens` (else `max_tokens`).
    completion_field: std::sync::atomic::AtomicBool,
    breaker: std::sync::Mutex<Breaker>,
    /// The model sent instead of the configured default: the one the
    /// server serves, when none was asked for ([`ChatClient::use_model`]).
    served: std::sync::OnceLock<String>,
}

/// Consecutive failed requests, and until when the circuit stays open.
#[derive(Default)]
struct Breaker {
    failures: u32,
    open_until: Option<std::time::Instant>,
}

enum Attempt {
    Done(ChatResponse),
    /// Retry after this long (or the backoff when `None`).
    Retry(Option<Duration>, ChatError),
    /// The server rejected `response_format`: try the weaker mode now.
    Downgrade,
    /// The server wants the token cap in the other field: switch, try again.
    SwitchTokenField,
    /// The server refused a constrained schema (too large, unsupported
    /// keyword): send the static one from now on, try again.
    Unconstrain,
    Fail(ChatError),
}

impl ChatClient {
    /// Builds a client; fails only if the TLS backend cannot start.
    pub fn new(cfg: LlmConfig) -> Result<Self, ChatError> {
        let http = reqwest::Client::builder()
            .build()
            .map_err(|e| ChatError::Request(e.to_string()))?;
        let permits = Semaphore::new(cfg.max_concurrency.max(1));
        let mode = AtomicU8::new(cfg.structured_output.to_u8());
        let completion_field = std::sync::atomic::AtomicBool::new(
            cfg.max_tokens_field == MaxTokensField::MaxCompletionTokens,
        );
        let constrain = std::sync::atomic::AtomicBool::new(cfg.constrained);
        Ok(ChatClient {
            cfg,
            http,
            permits,
            mode,
            constrain,
            completion_field,
            breaker: std::sync::Mutex::new(Breaker::default()),
            served: std::sync::OnceLock::new(),
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &LlmConfig {
        &self.cfg
    }

    /// The field the token cap goes in now (after a server named the other).
    pub fn max_tokens_field(&self) -> MaxTokensField {
        if self.completion_field.load(Ordering::Relaxed) {
            MaxTokensField::MaxCompletionTokens
        } else {
            MaxTokensField::MaxTokens
        }
    }

    /// The structured-output mode now in use (after any downgrade).
    pub fn structured_output(&self) -> StructuredOutput {
        StructuredOutput::from_u8(self.mode.load(Ordering::Relaxed))
    }

    /// Whether requests' constrained schemas are sent (the config says so
    /// and no server refused one yet).
    pub fn constrains(&self) -> bool {
        self.constrain.load(Ordering::Relaxed)
    }

    /// The model requests name: the served one once [`ChatClient::use_model`]
    /// set it, else the configured one.
    pub fn model(&self) -> &str {
        self.served.get().map_or(&self.cfg.model, String::as_str)
    }

    /// Names `model` in every request from now on (once; later calls are
    /// ignored): the model the server serves when none was asked for.
    pub fn use_model(&self, model: String) {
        let _ = self.served.set(model);
    }

    /// The schema sent: the constrained one while the client constrains.
    fn schema_sent<'a>(&self, s: &'a ResponseSchema) -> (&'a Value, bool) {
        match &s.constrained {
            Some(c) if self.constrains() => (c, true),
            _ => (&s.schema, false),
        }
    }

    /// The request body for `messages` under the current mode.
    pub fn body(&self, messages: &[ChatMessage], schema: Option<&ResponseSchema>) -> Value {
        let mut body = json!({
            "model": self.model(),
            "messages": messages,
            "temperature": self.cfg.temperature,
        });
        // `body` is a JSON object literal, so `as_object_mut` always succeeds.
        if let Some(obj) = body.as_object_mut() {
            if let Some(seed) = self.cfg.seed {
                obj.insert("seed".into(), json!(seed));
            }
            if let Some(max) = self.cfg.max_tokens {
                obj.insert(self.max_tokens_field().name().into(), json!(max));
            }
            if let Some(cp) = self.cfg.cache_prompt {
                obj.insert("cache_prompt".into(), json!(cp));
            }
            match (self.structured_output(), schema) {
                (StructuredOutput::JsonSchema, Some(s)) => {
                    // A constrained schema's largest answer must fit the
                    // cap, or a repeating model is cut off mid-JSON.
                    let sent = match (self.schema_sent(s), self.cfg.max_tokens) {
                        ((c, true), Some(max)) => crate::prompt::fit_to_budget(c.clone(), max),
                        ((c, _), _) => c.clone(),
                    };
                    obj.insert(
                        "response_format".into(),
                        json!({
                            "type": "json_schema",
                            "json_schema": {
                                "name": s.name,
                                "schema": sent,
                                "strict": self.cfg.schema_strict,
                            }
                        }),
                    );
                }
                (StructuredOutput::JsonSchema, None) | (StructuredOutput::JsonObject, _) => {
                    obj.insert("response_format".into(), json!({"type": "json_object"}));
                }
                (StructuredOutput::None, _) => {}
            }
        }
        body
    }

    /// One chat completion with retries, within the request deadline and
    /// behind the circuit breaker. `stats` is updated even on error.
    /// Dropping the returned future cancels the HTTP request in flight.
    pub async fn complete(
        &self,
        messages: &[ChatMessage],
        schema: Option<&ResponseSchema>,
        request_id: Option<u64>,
        stats: &mut CallStats,
    ) -> Result<ChatResponse, ChatError> {
        if let Some(n) = self.circuit_open() {
            return Err(ChatError::CircuitOpen(n));
        }
        let deadline = Duration::from_millis(self.cfg.deadline_ms.max(1));
        let probe_after = (self.cfg.liveness_probe_ms > 0)
            .then(|| Duration::from_millis(self.cfg.liveness_probe_ms));
        let result = super::liveness::within(
            self.complete_with_retries(messages, schema, request_id, stats),
            deadline,
            probe_after,
            || super::liveness::probe(&self.http, &self.cfg.base_url),
        )
        .await;
        self.record(&result);
        result
    }

    /// `Some(failures)` while the circuit is open. Once the cool-down has
    /// passed one request goes through (half-open); if it fails the circuit
    /// opens again at once.
    fn circuit_open(&self) -> Option<u32> {
        let mut b = self.breaker.lock().unwrap_or_else(|p| p.into_inner());
        match b.open_until {
            Some(t) if std::time::Instant::now() < t => Some(b.failures),
            Some(_) => {
                // half-open: let this one try; a failure re-opens at once
                b.open_until = None;
                b.failures = self.cfg.breaker_failures.saturating_sub(1);
                None
            }
            None => None,
        }
    }

    /// Counts a request's outcome towards the breaker. Configuration errors
    /// (the caller stops or falls back for good) and answers count as the
    /// server being reachable.
    fn record(&self, result: &Result<ChatResponse, ChatError>) {
        let mut b = self.breaker.lock().unwrap_or_else(|p| p.into_inner());
        match result {
            Ok(_) => *b = Breaker::default(),
            Err(e) if e.is_config() => *b = Breaker::default(),
            Err(ChatError::CircuitOpen(_)) => {}
            Err(e) => {
                b.failures += 1;
                if self.cfg.breaker_failures > 0 && b.failures >= self.cfg.breaker_failures {
                    if b.open_until.is_none() {
                        tracing::warn!(
                            failures = b.failures,
                            url = %self.cfg.chat_url(),
                            error = %e,
                            cooldown_ms = self.cfg.breaker_cooldown_ms,
                            "LLM circuit open: requests fall back without calling the server"
                        );
                    }
                    b.open_until = Some(
                        std::time::Instant::now()
                            + Duration::from_millis(self.cfg.breaker_cooldown_ms),
                    );
                }
            }
        }
    }

    async fn complete_with_retries(
        &self,
        messages: &[ChatMessage],
        schema: Option<&ResponseSchema>,
        request_id: Option<u64>,
        stats: &mut CallStats,
    ) -> Result<ChatResponse, ChatError> {
        let mut failures = 0u32;
        loop {
            stats.calls += 1;
            match self.attempt(messages, schema, request_id).await {
                Attempt::Done(resp) => {
                    stats.usage.add(&resp.usage);
                    return Ok(resp);
                }
                Attempt::Downgrade => {
                    let cur = self.structured_output();
                    match cur.downgrade() {
                        Some(next) => {
                            tracing::warn!(
                                from = ?cur,
                                to = ?next,
                                "server rejected response_format; downgrading"
                            );
                            let _ = self.mode.compare_exchange(
                                cur.to_u8(),
                                next.to_u8(),
                                Ordering::Relaxed,
                                Ordering::Relaxed,
                            );
                        }
                        None => {
                            return Err(ChatError::Status {
                                status: 400,
                                body: "response_format rejected in every mode".into(),
                            });
                        }
                    }
                }
                Attempt::Unconstrain => {
                    tracing::warn!(
                        "server refused the constrained schema; sending the static one from now on"
                    );
                    self.constrain.store(false, Ordering::Relaxed);
                }
                Attempt::SwitchTokenField => {
                    let to = match self.max_tokens_field() {
                        MaxTokensField::MaxTokens => MaxTokensField::MaxCompletionTokens,
                        MaxTokensField::MaxCompletionTokens => MaxTokensField::MaxTokens,
                    };
                    tracing::warn!(
                        to = to.name(),
                        "server refused the token-cap field; sending the other from now on"
                    );
                    self.completion_field
                        .store(to == MaxTokensField::MaxCompletionTokens, Ordering::Relaxed);
                    if stats.token_field_switches > 0 {
                        return Err(ChatError::Status {
                            status: 400,
                            body: "the server refused both max_tokens and max_completion_tokens"
                                .into(),
                        });
                    }
                    stats.token_field_switches += 1;
                }
                Attempt::Fail(e) => return Err(e),
                Attempt::Retry(after, e) => {
                    if failures >= self.cfg.max_retries {
                        return Err(e);
                    }
                    let delay = after.unwrap_or_else(|| self.backoff(failures));
                    tracing::debug!(error = %e, ?delay, "retrying chat call");
                    failures += 1;
                    stats.retries += 1;
                    tokio::time::sleep(delay).await;
                }
            }
        }
    }

    /// Exponential backoff with equal jitter: half fixed, half random.
    fn backoff(&self, failures: u32) -> Duration {
        let exp = self
            .cfg
            .backoff_base_ms
            .saturating_mul(1u64 << failures.min(20));
        let capped = exp.min(self.cfg.backoff_cap_ms).max(1);
        let half = capped / 2;
        Duration::from_millis(half + fastrand::u64(0..=capped - half))
    }

    async fn attempt(
        &self,
        messages: &[ChatMessage],
        schema: Option<&ResponseSchema>,
        request_id: Option<u64>,
    ) -> Attempt {
        let Ok(_permit) = self.permits.acquire().await else {
            return Attempt::Fail(ChatError::Request("client closed".into()));
        };
        let body = self.body(messages, schema);
        let constrained = self.structured_output() == StructuredOutput::JsonSchema
            && schema.is_some_and(|s| self.schema_sent(s).1);
        let mut rb = self
            .http
            .post(self.cfg.chat_url())
            .timeout(self.cfg.timeout())
            .json(&body);
        if let Some(key) = &self.cfg.api_key {
            rb = rb.bearer_auth(key);
        }
        if let Some(id) = request_id {
            rb = rb.header(REQUEST_ID_HEADER, id.to_string());
        }
        let resp = match rb.send().await {
            Ok(r) => r,
            Err(e) => return self.classify_transport(e),
        };
        let status = resp.status().as_u16();
        let retry_after = resp
            .headers()
            .get(reqwest::header::RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| retry_after(v, std::time::SystemTime::now()))
            .map(|d| d.min(Duration::from_millis(self.cfg.backoff_cap_ms.max(1000))));
        // A refusal is read only as far as its explanation goes: a 401 with
        // a megabyte of HTML is still a 401, loud, not a "too large" answer
        // that falls back quietly.
        let read = if (200..=299).contains(&status) {
            self.read_capped(resp).await
        } else {
            read_prefix(resp, ERROR_BODY_BYTES).await.map_err(Err)
        };
        let text = match read {
            Ok(t) => t,
            Err(Ok(e)) => return Attempt::Fail(e),
            Err(Err(e)) => return self.classify_transport(e),
        };
        match status {
            200..=299 => match parse_completion(&text) {
                Ok(r) => Attempt::Done(r),
                Err(e) => Attempt::Fail(e),
            },
            429 => Attempt::Retry(
                retry_after,
                ChatError::Status {
                    status,
                    body: snippet(&text),
                },
            ),
            500..=599 => Attempt::Retry(
                None,
                ChatError::Status {
                    status,
                    body: snippet(&text),
                },
            ),
            400 | 422 if names_the_other_token_field(&text, self.max_tokens_field()) => {
                Attempt::SwitchTokenField
            }
            // A refused constrained schema steps back to the static one
            // first, then (if refused too) to the weaker modes below.
            400 | 413 | 422 if constrained && refuses_schema(status, &text) => Attempt::Unconstrain,
            400 | 422
                if mentions_response_format(&text)
                    && self.structured_output() != StructuredOutput::None =>
            {
                Attempt::Downgrade
            }
            _ => Attempt::Fail(ChatError::Status {
                status,
                body: snippet(&text),
            }),
        }
    }

    /// The body, read chunk by chunk up to `max_response_bytes` (a larger
    /// one is refused as soon as it is known to be larger, never held whole).
    async fn read_capped(
        &self,
        mut resp: reqwest::Response,
    ) -> Result<String, Result<ChatError, reqwest::Error>> {
        let cap = self.cfg.max_response_bytes;
        if resp.content_length().is_some_and(|n| n > cap as u64) {
            return Err(Ok(ChatError::TooLarge(cap)));
        }
        let mut body = Vec::new();
        while let Some(chunk) = resp.chunk().await.map_err(Err)? {
            if body.len() + chunk.len() > cap {
                return Err(Ok(ChatError::TooLarge(cap)));
            }
            body.extend_from_slice(&chunk);
        }
        Ok(String::from_utf8_lossy(&body).into_owned())
    }

    fn classify_transport(&self, e: reqwest::Error) -> Attempt {
        // Never include the URL's query or headers: reqwest's Display has neither the key nor the body.
        if e.is_builder() {
            return Attempt::Fail(ChatError::Request(e.to_string()));
        }
        let attempts = self.cfg.max_retries + 1;
        if e.is_timeout() {
            Attempt::Retry(None, ChatError::Timeout { attempts })
        } else {
            Attempt::Retry(
                None,
                ChatError::Connection {
                    attempts,
                    message: error_chain(&e),
                },
            )
        }
    }
}
