//! What the server says it is, and what each request exchanged with it:
//! the served model (from `/v1/models` and every answer's `model` field)
//! so results name the model that answered rather than a configured
//! default, and per-request transcripts (raw completions) kept only while a
//! recorder takes them.

use super::LlmConfig;
use super::completion::ChatResponse;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Most transcripts held for a recorder that has not taken them yet; older
/// ones are dropped (a recorder takes each as its request ends).
const MAX_HELD: usize = 256;

/// Longest a `/v1/models` probe waits, whatever the call timeout.
const PROBE_TIMEOUT: Duration = Duration::from_secs(10);

/// The served model as last learnt.
#[derive(Debug, Default)]
pub struct Served {
    state: Mutex<ServedState>,
}

#[derive(Debug, Default)]
struct ServedState {
    /// Ids `/v1/models` listed.
    listed: Vec<String>,
    /// The `model` field of the latest answer.
    answered: Option<String>,
}

impl Served {
    /// What answered last, else what `/v1/models` lists (the configured
    /// name if listed, else the first listed).
    pub fn model(&self, configured: &str) -> Option<String> {
        let s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        s.answered.clone().or_else(|| {
            s.listed
                .iter()
                .find(|m| m.as_str() == configured)
                .or_else(|| s.listed.first())
                .cloned()
        })
    }

    /// The ids `/v1/models` listed (empty before a probe or when it failed).
    pub fn listed(&self) -> Vec<String> {
        self.state
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .listed
            .clone()
    }

    /// Takes the `model` field of an answer.
    pub fn saw(&self, resp: &ChatResponse) {
        if let Some(m) = &resp.model {
            let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
            if s.answered.as_deref() != Some(m.as_str()) {
                s.answered = Some(m.clone());
            }
        }
    }

    /// Asks `GET {base_url}/models` once; a failure is logged, never fatal
    /// (the chat path reports a wrong URL or key in its own words).
    pub async fn probe(&self, cfg: &LlmConfig) {
        match list_models(cfg).await {
            Ok(ids) => {
                // not asked for, one served: the client names that one
                let adopted = !cfg.model_asked && ids.len() == 1;
                if !ids.is_empty() && !ids.contains(&cfg.model) && !adopted {
                    tracing::warn!(
                        configured = %cfg.model,
                        served = ?ids,
                        "the LLM server does not list the configured model; results name what it serves"
                    );
                }
                self.state.lock().unwrap_or_else(|p| p.into_inner()).listed = ids;
            }
            Err(e) => tracing::info!(error = %e, "could not list the LLM server's models"),
        }
    }
}

/// The ids of `GET {base_url}/models` (`{"data":[{"id":...}]}`).
async fn list_models(cfg: &LlmConfig) -> Result<Vec<String>, String> {
    let url = format!("{}/models", cfg.base_url.trim_end_matches('/'));
    let http = reqwest::Client::builder()
        .timeout(cfg.timeout().min(PROBE_TIMEOUT))
        .build()
        .map_err(|e| e.to_string())?;
    let mut rb = http.get(&url);
    if let Some(key) = &cfg.api_key {
        rb = rb.bearer_auth(key);
    }
    let resp = rb.send().await.map_err(|e| e.to_string())?;
    if !resp.status().is_success() {
        return Err(format!("GET {url}: HTTP {}", resp.status().as_u16()));
    }
    let body: Value = resp.json().await.map_err(|e| e.to_string())?;
    Ok(body
        .get("data")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(|m| m.get("id").and_then(Value::as_str))
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default())
}

/// Per-request transcripts, held only once a recorder asked for them.
#[derive(Debug, Default)]
pub struct Transcripts {
    enabled: AtomicBool,
    held: Mutex<BTreeMap<u64, Value>>,
}

impl Transcripts {
    /// Keep transcripts from now on.
    pub fn enable(&self) {
        self.enabled.store(true, Ordering::Relaxed);
    }

    /// Whether transcripts are kept.
    pub fn enabled(&self) -> bool {
        self.enabled.load(Ordering::Relaxed)
    }

    /// Holds request `id`'s transcript until taken (the oldest goes past [`MAX_HELD`]).
    pub fn put(&self, id: u64, calls: Vec<Value>, mode: &str) {
        if !self.enabled() {
            return;
        }
        let mut held = self.held.lock().unwrap_or_else(|p| p.into_inner());
        held.insert(id, json!({ "structured-output": mode, "calls": calls }));
        while held.len() > MAX_HELD {
            held.pop_first();
        }
    }

    /// Request `id`'s transcript, once.
    pub fn take(&self, id: u64) -> Option<Value> {
        self.held
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .remove(&id)
    }
}

/// One HTTP completion of a request, as a transcript entry (content bounded
/// by the client's `max_response_bytes`).
pub fn call_entry(resp: &ChatResponse) -> Value {
    json!({
        "content": resp.content,
        "finish-reason": resp.finish_reason,
        "usage": resp.usage,
        "model": resp.model,
    })
}
