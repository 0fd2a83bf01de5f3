//! [`LlmConfig`]: where the OpenAI-compatible server is and how to talk to it.
//! Defaults come from the environment so a run can be pointed at another
//! server without editing a config file; the API key is never serialized
//! nor printed.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::time::Duration;

/// Default base URL when `OPENAI_BASE_URL` is unset: the local script's server.
pub const DEFAULT_BASE_URL: &str = "http://127.0.0.1:8080/v1";
/// Default model when `ELHPLAN_LLM_MODEL` is unset.
pub const DEFAULT_MODEL: &str = "gpt-4o-mini";

/// How the answer's JSON shape is asked for. Servers differ: OpenAI and
/// llama.cpp take `json_schema`, older vLLM/Ollama builds only `json_object`;
/// the client downgrades automatically when a server rejects the mode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StructuredOutput {
    /// `response_format: {type: json_schema, json_schema: {name, schema, strict}}`.
    #[default]
    JsonSchema,
    /// `response_format: {type: json_object}`.
    JsonObject,
    /// No `response_format`; the prompt alone asks for JSON.
    None,
}

impl StructuredOutput {
    /// The next weaker mode, used after the server rejected this one.
    pub fn downgrade(self) -> Option<StructuredOutput> {
        match self {
            StructuredOutput::JsonSchema => Some(StructuredOutput::JsonObject),
            StructuredOutput::JsonObject => Some(StructuredOutput::None),
            StructuredOutput::None => None,
        }
    }

    pub(crate) fn to_u8(self) -> u8 {
        match self {
            StructuredOutput::JsonSchema => 0,
            StructuredOutput::JsonObject => 1,
            StructuredOutput::None => 2,
        }
    }

    pub(crate) fn from_u8(v: u8) -> StructuredOutput {
        match v {
            0 => StructuredOutput::JsonSchema,
            1 => StructuredOutput::JsonObject,
            _ => StructuredOutput::None,
        }
    }
}

/// Everything the LLM reasoner needs to reach a server. Loaded from a JSON
/// file with [`LlmConfig::from_file`] (`--llm-config`), kebab-case keys; every
/// field has a default so a partial file works, and an unknown key is an
/// error that names it.
#[derive(Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", default, deny_unknown_fields)]
pub struct LlmConfig {
    /// Base URL up to and including `/v1` (env `OPENAI_BASE_URL`).
    pub base_url: String,
    /// Bearer token (env `OPENAI_API_KEY`). Never serialized, never printed.
    #[serde(skip_serializing)]
    pub api_key: Option<String>,
    /// Model name sent to the server (env `ELHPLAN_LLM_MODEL`).
    pub model: String,
    /// Whether `model` was asked for (flag, file, env or [`Self::for_server`])
    /// rather than the built-in default: when it was not and the server
    /// serves exactly one model, requests name that one.
    #[serde(skip)]
    pub model_asked: bool,
    /// Sampling temperature; 0 for reproducible plans.
    pub temperature: f32,
    /// Sampling seed, for servers that honour it.
    pub seed: Option<u64>,
    /// Cap on completion tokens per call.
    pub max_tokens: Option<u32>,
    /// The field the cap is sent in: `max-tokens` (llama.cpp, vLLM, most
    /// servers) or `max-completion-tokens` (OpenAI's newer models refuse
    /// `max_tokens`); a server that names the other field in a 400 gets it
    /// from then on.
    pub max_tokens_field: MaxTokensField,
    /// Wall-clock limit of one HTTP call, milliseconds.
    pub timeout_ms: u64,
    /// Transport retries per call (timeouts, connection errors, 429, 5xx).
    pub max_retries: u32,
    /// First backoff delay, milliseconds; doubles each retry.
    pub backoff_base_ms: u64,
    /// Longest backoff delay (and longest honoured `Retry-After`), milliseconds.
    pub backoff_cap_ms: u64,
    /// HTTP calls in flight at once, over all requests of this reasoner.
    pub max_concurrency: usize,
    /// How the JSON shape is asked for (downgraded automatically on rejection).
    pub structured_output: StructuredOutput,
    /// `strict` flag of the `json_schema` response format.
    pub schema_strict: bool,
    /// In `json-schema` mode, send each request's schema over its A(ŝ_t)
    /// (the actions each robot may take now, as enums) instead of the
    /// stage's static schema; a server that refuses one gets the static
    /// schema from then on (`--llm-constrained off` never sends it).
    pub constrained: bool,
    /// llama.cpp's `cache_prompt` extra field; `None` leaves it out.
    pub cache_prompt: Option<bool>,
    /// Repair calls after an unusable answer (the design uses one).
    pub max_repairs: u32,
    /// Answer with the heuristic when the LLM fails, so the episode goes on.
    pub fallback: bool,
    /// Also answer with the heuristic when the server refuses the
    /// configuration (HTTP 401/403/404: key, model or URL wrong). Off by
    /// default: such a run fails fast naming the URL and model
    /// (`--llm-fallback heuristic` turns it on).
    pub fallback_on_config_error: bool,
    /// Wall-clock limit of one request, every retry and backoff included,
    /// milliseconds (a hung server costs at most this per request).
    pub deadline_ms: u64,
    /// A request without an answer after this long probes the server
    /// (`GET {base}/models`, 2 s); no answer to that either ends the request
    /// as hung, so a hung server costs about 5 s, not `deadline-ms`
    /// ([`super::liveness`]); 0: never probe.
    pub liveness_probe_ms: u64,
    /// Consecutive failed requests after which the circuit opens: requests
    /// fail at once (and fall back) without calling the server.
    pub breaker_failures: u32,
    /// How long an open circuit stays open before one request may try the
    /// server again, milliseconds.
    pub breaker_cooldown_ms: u64,
    /// Largest response body read, bytes; a larger one is an error, never
    /// read whole.
    pub max_response_bytes: usize,
}

fn env_nonempty(key: &str) -> Option<String> {
    std::env::var(key).ok().filter(|v| !v.trim().is_empty())
}

impl Default for LlmConfig {
    fn default() -> Self {
        LlmConfig {
            base_url: env_nonempty("OPENAI_BASE_URL").unwrap_or_else(|| DEFAULT_BASE_URL.into()),
            api_key: env_nonempty("OPENAI_API_KEY"),
            model: env_nonempty("ELHPLAN_LLM_MODEL").unwrap_or_else(|| DEFAULT_MODEL.into()),
            model_asked: env_nonempty("ELHPLAN_LLM_MODEL").is_some(),
            temperature: 0.0,
            seed: Some(1),
            max_tokens: Some(1024),
            max_tokens_field: MaxTokensField::MaxTokens,
            timeout_ms: 60_000,
            max_retries: 3,
            backoff_base_ms: 250,
            backoff_cap_ms: 8_000,
            max_concurrency: 4,
            structured_output: StructuredOutput::JsonSchema,
            constrained: true,
            schema_strict: true,
            cache_prompt: None,
            max_repairs: 1,
            fallback: true,
            fallback_on_config_error: false,
            deadline_ms: 90_000,
            liveness_probe_ms: 3_000,
            breaker_failures: 3,
            breaker_cooldown_ms: 30_000,
            max_response_bytes: 1 << 20,
        }
    }
}

/// Why an LLM config file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum LlmConfigError {
    /// The file could not be read.
    #[error("cannot read LLM config {path}: {source}")]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a valid config (names the key or line).
    #[error("invalid LLM config {path}: {reason}")]
    Parse {
        /// The file.
        path: std::path::PathBuf,
        /// serde's message: the unknown or mistyped key and its line.
        reason: String,
    },
    /// A value is out of its range.
    #[error("invalid LLM config {path}: `{field}` {reason}")]
    Value {
        /// The file.
        path: std::path::PathBuf,
        /// The key.
        field: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl LlmConfig {
    /// Reads a JSON config file; keys it leaves out keep their defaults
    /// (environment included), so a file can hold only what differs.
    pub fn from_file(path: &std::path::Path) -> Result<LlmConfig, LlmConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| LlmConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut config: LlmConfig =
            serde_json::from_str(&text).map_err(|e| LlmConfigError::Parse {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
        // a file that names the model asks for it
        config.model_asked |= serde_json::from_str::<serde_json::Value>(&text)
            .is_ok_and(|v| v.get("model").is_some());
        let bad = |field, reason| LlmConfigError::Value {
            path: path.to_path_buf(),
            field,
            reason,
        };
        if !config.temperature.is_finite() || config.temperature < 0.0 {
            return Err(bad("temperature", "must be a finite number >= 0"));
        }
        if config.max_concurrency == 0 {
            return Err(bad("max-concurrency", "must be at least 1"));
        }
        if config.timeout_ms == 0 {
            return Err(bad("timeout-ms", "must be at least 1"));
        }
        if !(config.base_url.starts_with("http://") || config.base_url.starts_with("https://")) {
            return Err(bad("base-url", "must start with http:// or https://"));
        }
        Ok(config)
    }

    /// A config for a given server and model, other fields default (key from env).
    pub fn for_server(base_url: impl Into<String>, model: impl Into<String>) -> Self {
        LlmConfig {
            base_url: base_url.into(),
            model: model.into(),
            model_asked: true,
            ..LlmConfig::default()
        }
    }

    /// Per-call timeout as a `Duration`.
    pub fn timeout(&self) -> Duration {
        Duration::from_millis(self.timeout_ms.max(1))
    }

    /// The chat endpoint: `{base_url}/chat/completions`.
    pub fn chat_url(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }
}

impl fmt::Debug for LlmConfig {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LlmConfig")
            .field("base_url", &self.base_url)
            .field(
                "api_key",
                &if self.api_key.is_some() {
                    "<set>"
                } else {
                    "<unset>"
                },
            )
            .field("model", &self.model)
            .field("temperature", &self.temperature)
            .field("seed", &self.seed)
            .field("max_tokens", &self.max_tokens)
            .field("max_tokens_field", &self.max_tokens_field)
            .field("timeout_ms", &self.timeout_ms)
            .field("max_retries", &self.max_retries)
            .field("backoff_base_ms", &self.backoff_base_ms)
            .field("backoff_cap_ms", &self.backoff_cap_ms)
            .field("max_concurrency", &self.max_concurrency)
            .field("structured_output", &self.structured_output)
            .field("schema_strict", &self.schema_strict)
            .field("constrained", &self.constrained)
            .field("cache_prompt", &self.cache_prompt)
            .field("max_repairs", &self.max_repairs)
            .field("fallback", &self.fallback)
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("elh-llmcfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write");
        p
    }

    #[test]
    fn a_partial_file_keeps_the_other_defaults() {
        let p = write(
            "partial.json",
            r#"{"model": "smollm2", "max-concurrency": 3}"#,
        );
        let c = LlmConfig::from_file(&p).expect("valid");
        assert_eq!(c.model, "smollm2");
        assert_eq!(c.max_concurrency, 3);
        assert_eq!(c.max_repairs, LlmConfig::default().max_repairs);
    }

    #[test]
    fn an_unknown_key_is_named() {
        let p = write("unknown.json", r#"{"modle": "x"}"#);
        let e = LlmConfig::from_file(&p)
            .expect_err("unknown key")
            .to_string();
        assert!(e.contains("modle"), "{e}");
    }

    #[test]
    fn a_bad_value_is_named() {
        let p = write("zero.json", r#"{"max-concurrency": 0}"#);
        let e = LlmConfig::from_file(&p).expect_err("zero").to_string();
        assert!(e.contains("max-concurrency"), "{e}");
    }
}

/// Which request field carries the completion-token cap.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum MaxTokensField {
    /// `max_tokens`.
    #[default]
    MaxTokens,
    /// `max_completion_tokens`.
    MaxCompletionTokens,
}

impl MaxTokensField {
    /// The JSON field name.
    pub fn name(self) -> &'static str {
        match self {
            MaxTokensField::MaxTokens => "max_tokens",
            MaxTokensField::MaxCompletionTokens => "max_completion_tokens",
        }
    }
}
