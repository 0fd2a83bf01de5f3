//! Where a result came from: the commit the binary was built from, a hash
//! of the prompt templates as loaded (embedded or `ELHPLAN_PROMPTS_DIR`),
//! the reasoner's settings (secrets never included) and the model the
//! server says it serves, beside the configured name. Results carry it so a
//! number can be traced to the code, prompts and model that made it.

use crate::prompt::{CaseLibrary, system_text};
use crate::reasoner::{Reasoner, Stage};
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The commit this binary was built from (`build.rs`; `-dirty` with
/// uncommitted changes; `unknown` outside git).
pub const GIT_COMMIT: &str = env!("ELHPLAN_GIT_COMMIT");

/// Provenance of one episode's answers.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", default)]
pub struct Provenance {
    /// Git commit of the build.
    pub commit: String,
    /// [`prompts_hash`] of the templates this process loaded.
    pub prompts_hash: String,
    /// The reasoner's name (`llm:<configured model>`, `heuristic`, ...).
    pub reasoner: String,
    /// The model name sent to the server (LLM reasoners).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub configured_model: Option<String>,
    /// The model the server says answered (its `model` field, else `/v1/models`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub served_model: Option<String>,
    /// Reasoner settings: kind, mistakes, latency model, LLM config.
    pub settings: Value,
    /// The recording of every exchange, relative to the episode folder.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exchanges: Option<String>,
    /// Why the exchanges were not (all) recorded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_error: Option<String>,
}

impl Provenance {
    /// The provenance of `reasoner`'s answers in this process.
    pub fn of(reasoner: &dyn Reasoner) -> Provenance {
        let settings = reasoner.settings();
        let configured_model = find_model(&settings);
        Provenance {
            commit: GIT_COMMIT.to_string(),
            prompts_hash: prompts_hash(),
            reasoner: reasoner.name(),
            configured_model,
            served_model: reasoner.served_model(),
            settings,
            exchanges: None,
            recording_error: None,
        }
    }
}

/// The `llm.model` of a settings object, at any wrapper depth.
fn find_model(v: &Value) -> Option<String> {
    if let Some(m) = v.pointer("/llm/model").and_then(Value::as_str) {
        return Some(m.to_string());
    }
    v.get("inner").and_then(find_model)
}

/// FNV-1a, 64 bit, hex: stable across Rust releases and platforms.
pub fn fnv1a_hex(parts: &[&str]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for p in parts {
        for b in p.bytes().chain(std::iter::once(0u8)) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}

/// A hash of every prompt template as loaded: each stage's system message
/// (common part included, physical constants filled in) and every case of
/// the few-shot library, names and tags included.
pub fn prompts_hash() -> String {
    let systems: Vec<String> = Stage::ALL.iter().map(|s| system_text(*s)).collect();
    let cases = CaseLibrary::load();
    let case_texts: Vec<String> = cases
        .cases
        .iter()
        .map(|c| format!("{}\n{}\n{}", c.name, c.tags.join(","), c.text))
        .collect();
    let parts: Vec<&str> = systems
        .iter()
        .chain(case_texts.iter())
        .map(String::as_str)
        .collect();
    fnv1a_hex(&parts)
}

/// A reasoner with the settings that made it (the flags: kind, mistakes,
/// latency model, seeds) attached, for [`Reasoner::settings`]; everything
/// else is the inner reasoner's.
pub struct Described {
    inner: std::sync::Arc<dyn Reasoner>,
    settings: Value,
}

impl Described {
    /// `inner`, described by `settings` (its own settings go under `inner`).
    pub fn new(inner: std::sync::Arc<dyn Reasoner>, settings: Value) -> Described {
        Described { inner, settings }
    }
}

impl Reasoner for Described {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn call(
        &self,
        req: crate::reasoner::ReasonerRequest,
    ) -> crate::reasoner::BoxFuture<
        Result<crate::reasoner::ReasonerAnswer, crate::reasoner::ReasonerError>,
    > {
        self.inner.call(req)
    }

    fn for_episode(&self) -> Option<std::sync::Arc<dyn Reasoner>> {
        let inner = self.inner.for_episode()?;
        Some(std::sync::Arc::new(Described::new(
            inner,
            self.settings.clone(),
        )))
    }

    fn settings(&self) -> Value {
        let mut s = self.settings.clone();
        if let Some(o) = s.as_object_mut() {
            o.insert("inner".into(), self.inner.settings());
        }
        s
    }

    fn served_model(&self) -> Option<String> {
        self.inner.served_model()
    }

    fn prepare(&self) -> crate::reasoner::BoxFuture<()> {
        self.inner.prepare()
    }

    fn keep_transcripts(&self) {
        self.inner.keep_transcripts()
    }

    fn take_transcript(&self, id: u64) -> Option<Value> {
        self.inner.take_transcript(id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::heuristic::HeuristicReasoner;

    #[test]
    fn the_heuristic_has_a_commit_and_a_prompt_hash() {
        let p = Provenance::of(&HeuristicReasoner::new());
        assert!(!p.commit.is_empty());
        assert_eq!(p.prompts_hash.len(), 16);
        assert_eq!(p.prompts_hash, prompts_hash(), "stable within a process");
        assert_eq!(p.reasoner, "heuristic");
        assert_eq!(p.served_model, None);
    }

    #[test]
    fn the_hash_separates_its_parts() {
        assert_ne!(fnv1a_hex(&["ab", "c"]), fnv1a_hex(&["a", "bc"]));
    }
}
