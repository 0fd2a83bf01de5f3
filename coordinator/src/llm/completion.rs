//! A chat completion as the server sends it: the body parsed into the few
//! fields the reasoner reads, never panicking on foreign input.

use super::error::ChatError;
use crate::reasoner::Usage;
use serde::Deserialize;

/// A successful chat completion.
#[derive(Clone, Debug, PartialEq)]
pub struct ChatResponse {
    /// `choices[0].message.content` (empty when the server sent none).
    pub content: String,
    /// `choices[0].finish_reason`; `length` means the answer was cut off.
    pub finish_reason: Option<String>,
    /// Tokens as the server reported them (zero and `estimated` if it did not).
    pub usage: Usage,
    /// The `model` field of the response: what the server says answered.
    pub model: Option<String>,
}

impl ChatResponse {
    /// Whether the server stopped because it hit `max_tokens`.
    pub fn truncated(&self) -> bool {
        self.finish_reason.as_deref() == Some("length")
    }
}

#[derive(Deserialize)]
struct WireResponse {
    #[serde(default)]
    choices: Vec<WireChoice>,
    #[serde(default)]
    usage: Option<WireUsage>,
    #[serde(default)]
    model: Option<String>,
}

#[derive(Deserialize)]
struct WireChoice {
    #[serde(default)]
    message: Option<WireMessage>,
    #[serde(default)]
    finish_reason: Option<String>,
}

#[derive(Deserialize)]
struct WireMessage {
    #[serde(default)]
    content: Option<String>,
}

#[derive(Deserialize)]
struct WireUsage {
    #[serde(default)]
    prompt_tokens: u64,
    #[serde(default)]
    completion_tokens: u64,
    #[serde(default)]
    prompt_tokens_details: Option<WireDetails>,
}

#[derive(Deserialize)]
struct WireDetails {
    #[serde(default)]
    cached_tokens: Option<u64>,
}

/// Parses a chat-completion body; never panics on foreign input.
pub fn parse_completion(body: &str) -> Result<ChatResponse, ChatError> {
    let wire: WireResponse =
        serde_json::from_str(body).map_err(|e| ChatError::BadBody(format!("{e}")))?;
    let choice = wire
        .choices
        .into_iter()
        .next()
        .ok_or_else(|| ChatError::BadBody("no choices".into()))?;
    let usage = match wire.usage {
        Some(u) => Usage {
            prompt_tokens: u.prompt_tokens,
            completion_tokens: u.completion_tokens,
            cached_prompt_tokens: u
                .prompt_tokens_details
                .and_then(|d| d.cached_tokens)
                .unwrap_or(0),
            estimated: false,
        },
        None => Usage {
            estimated: true,
            ..Usage::default()
        },
    };
    Ok(ChatResponse {
        content: choice.message.and_then(|m| m.content).unwrap_or_default(),
        finish_reason: choice.finish_reason,
        usage,
        model: wire.model.filter(|m| !m.trim().is_empty()),
    })
}
