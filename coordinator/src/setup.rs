//! Choosing and building a reasoner from command-line flags, shared by the
//! deployable `elhplan-coordinator` and the harness's `elhplan`, so both
//! accept the same flags with the same meaning.

use crate::heuristic::HeuristicReasoner;
use crate::llm::{CoreCodec, LlmConfig, LlmConfigError, LlmReasoner};
use crate::prompt::CaseLibrary;
use crate::reasoner::Reasoner;
use std::path::PathBuf;
use std::sync::Arc;

/// Which reasoner answers planning requests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ReasonerKind {
    /// Rules, no network; tokens estimated from the rendered prompts.
    #[default]
    Heuristic,
    /// An OpenAI-compatible chat-completions server.
    Llm,
    /// The heuristic with a seeded mistake model (`--mistakes`), its answers
    /// sent through the LLM path's codec, repair and fallback.
    Synthetic,
}

/// Which reasoner answers planning requests, and how to reach an LLM.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ReasonerArgs {
    /// The reasoner.
    #[arg(long, value_enum, default_value_t = ReasonerKind::Heuristic)]
    pub reasoner: ReasonerKind,
    /// LLM settings from a JSON file (kebab-case keys of `LlmConfig`); the
    /// flags below override it.
    #[arg(long)]
    pub llm_config: Option<PathBuf>,
    /// LLM base URL (default: $OPENAI_BASE_URL or http://127.0.0.1:8080/v1).
    #[arg(long)]
    pub llm_base_url: Option<String>,
    /// LLM model name (default: $ELHPLAN_LLM_MODEL or gpt-4o-mini).
    #[arg(long)]
    pub llm_model: Option<String>,
    /// Per-call timeout in seconds.
    #[arg(long)]
    pub llm_timeout_s: Option<f64>,
    /// Most completion tokens per call.
    #[arg(long)]
    pub llm_max_tokens: Option<u32>,
    /// The request field the token cap goes in: max-tokens (default; most
    /// servers) or max-completion-tokens (OpenAI's newer models). A server
    /// that names the other field in a 400 gets it from then on.
    #[arg(long, value_enum)]
    pub llm_max_tokens_field: Option<crate::llm::config::MaxTokensField>,
    /// HTTP calls to the LLM server in flight at once (`max-concurrency`;
    /// default 4). Give the server at least as many slots (`--parallel` of
    /// scripts/serve-local-llm.sh), or calls queue there instead.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub llm_concurrency: Option<u32>,
    /// Constrained decoding (json-schema mode): each request's schema lists
    /// the actions each robot may take now as enums (`on`, the default), or
    /// only the stage's static shape (`off`). A server that refuses the
    /// constrained schema gets the static one from then on.
    #[arg(long, value_enum)]
    pub llm_constrained: Option<OnOff>,
    /// Answer from a recording instead of a reasoner: a folder holding
    /// `exchanges.jsonl` (every `elhplan run` writes one) or the file. No
    /// server is called. Requests are matched in order per stage and robot
    /// set and must render the recorded prompts; the first that differs
    /// fails the episode naming it. In lockstep the episode repeats exactly.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// Mistakes of `--reasoner synthetic`: none, low, medium, high (rates
    /// and sources in coordinator/src/synthetic/MISTAKES.md) or
    /// kind=rate pairs (`invalid-id=0.1,infeasible=0.15`).
    #[arg(long, default_value = "none", value_parser = parse_mistakes)]
    pub mistakes: crate::synthetic::MistakeRates,
    /// Seed of the synthetic reasoner's mistakes.
    #[arg(long, default_value_t = 0)]
    pub mistake_seed: u64,
    /// What to do when the LLM server refuses the configuration (HTTP
    /// 401/403/404): by default the episode fails at once naming the URL and
    /// model; `heuristic` answers with the rules instead (a warning per
    /// episode, and `llm-never-answered` in its results).
    #[arg(long, value_enum)]
    pub llm_fallback: Option<LlmFallback>,
    /// Modelled call latency for the heuristic or synthetic reasoner:
    /// local-cpu (fitted to the committed SmolLM2 run), local-8b, hosted
    /// (both assumed), a fixed time (`2s`) or
    /// `overhead=S,prefill=TPS,decode=TPS,jitter=SIGMA,slots=N`. Costs IT in
    /// lockstep and robot time in realtime.
    #[arg(long, value_parser = parse_latency)]
    pub reasoner_latency: Option<crate::reasoner::latency::LatencyModel>,
    /// Seed of the latency model's jitter.
    #[arg(long, default_value_t = 0)]
    pub latency_seed: u64,
}

/// `--reasoner-latency` for clap.
fn parse_latency(s: &str) -> Result<crate::reasoner::latency::LatencyModel, String> {
    s.parse()
        .map_err(|e: crate::reasoner::latency::LatencySpecError| e.to_string())
}

/// A switch on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OnOff {
    /// Enabled.
    On,
    /// Disabled.
    Off,
}

/// The explicit fallback for an LLM server that refuses the configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LlmFallback {
    /// Answer with the built-in rules and go on.
    Heuristic,
}

/// `--mistakes` for clap.
fn parse_mistakes(s: &str) -> Result<crate::synthetic::MistakeRates, String> {
    s.parse()
        .map_err(|e: crate::synthetic::MistakeSpecError| e.to_string())
}

/// Why the flags do not make a reasoner.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The `--llm-config` file is unusable.
    #[error(transparent)]
    Config(#[from] LlmConfigError),
    /// A flag's value is out of range.
    #[error("--{flag}: {reason}")]
    Flag {
        /// The flag, without dashes.
        flag: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The LLM client could not be built.
    #[error("LLM reasoner: {0}")]
    Client(String),
}

/// An LLM base URL the client can POST to: absolute, http(s), with a host.
/// Checked before anything runs (a URL reqwest cannot build a request for
/// failed only at the first call, after the episode had started).
fn check_base_url(url: &str) -> Result<(), SetupError> {
    let bad = |reason: String| SetupError::Flag {
        flag: "llm-base-url",
        reason,
    };
    let parsed = reqwest::Url::parse(url.trim()).map_err(|e| {
        bad(format!(
            "`{url}` is not a URL ({e}); e.g. http://127.0.0.1:8080/v1"
        ))
    })?;
    if !matches!(parsed.scheme(), "http" | "https") || parsed.host_str().is_none() {
        return Err(bad(format!(
            "`{url}`: needs http:// or https:// and a host, e.g. http://127.0.0.1:8080/v1"
        )));
    }
    Ok(())
}

impl ReasonerArgs {
    /// The LLM settings: the file if given, then the flags on top.
    pub fn llm_config(&self) -> Result<LlmConfig, SetupError> {
        let mut cfg = match &self.llm_config {
            Some(path) => LlmConfig::from_file(path)?,
            None => LlmConfig::default(),
        };
        if let Some(url) = &self.llm_base_url {
            cfg.base_url = url.clone();
        }
        check_base_url(&cfg.base_url)?;
        if let Some(model) = &self.llm_model {
            cfg.model = model.clone();
            cfg.model_asked = true;
        }
        if let Some(t) = self.llm_timeout_s {
            if !t.is_finite() || t <= 0.0 {
                return Err(SetupError::Flag {
                    flag: "llm-timeout-s",
                    reason: format!("must be a positive number of seconds, got {t}"),
                });
            }
            cfg.timeout_ms = (t * 1000.0).ceil() as u64;
        }
        if let Some(n) = self.llm_max_tokens {
            cfg.max_tokens = Some(n);
        }
        if let Some(f) = self.llm_max_tokens_field {
            cfg.max_tokens_field = f;
        }
        if let Some(n) = self.llm_concurrency {
            cfg.max_concurrency = n as usize;
        }
        if let Some(c) = self.llm_constrained {
            cfg.constrained = c == OnOff::On;
        }
        if self.llm_fallback == Some(LlmFallback::Heuristic) {
            cfg.fallback = true;
            cfg.fallback_on_config_error = true;
        }
        Ok(cfg)
    }

    /// What the flags say about the reasoner, for the provenance of results
    /// (no secrets: the API key is never serialized).
    pub fn settings(&self) -> Result<serde_json::Value, SetupError> {
        use clap::ValueEnum as _;
        let kind = self
            .reasoner
            .to_possible_value()
            .map(|v| v.get_name().to_string());
        let mut s = serde_json::json!({
            "kind": kind,
            "mistakes": self.mistakes.to_string(),
            "mistake-seed": self.mistake_seed,
            "latency": self.reasoner_latency.map(|m| m.to_string()),
            "latency-seed": self.latency_seed,
        });
        if self.reasoner == ReasonerKind::Llm
            && let Some(o) = s.as_object_mut()
        {
            o.insert(
                "llm".into(),
                serde_json::to_value(self.llm_config()?).unwrap_or_default(),
            );
        }
        Ok(s)
    }

    /// Builds the reasoner the flags ask for (the LLM one falls back to the
    /// heuristic when configured to), described by [`ReasonerArgs::settings`].
    pub fn make_reasoner(&self) -> Result<Arc<dyn Reasoner>, SetupError> {
        if let Some(dir) = &self.replay {
            let replay = crate::exchange::Replay::load(dir).map_err(|e| SetupError::Flag {
                flag: "replay",
                reason: e.to_string(),
            })?;
            return Ok(Arc::new(replay));
        }
        let base = self.make_base()?;
        Ok(Arc::new(crate::provenance::Described::new(
            base,
            self.settings()?,
        )))
    }

    fn make_base(&self) -> Result<Arc<dyn Reasoner>, SetupError> {
        if self.mistakes.any() && self.reasoner != ReasonerKind::Synthetic {
            return Err(SetupError::Flag {
                flag: "mistakes",
                reason: format!(
                    "`{}` needs --reasoner synthetic (the heuristic and an LLM make their own)",
                    self.mistakes
                ),
            });
        }
        let base: Arc<dyn Reasoner> = match self.reasoner {
            ReasonerKind::Heuristic => Arc::new(HeuristicReasoner::new()),
            ReasonerKind::Synthetic => Arc::new(crate::synthetic::SyntheticReasoner::new(
                self.mistakes.clone(),
                self.mistake_seed,
            )),
            ReasonerKind::Llm if self.reasoner_latency.is_some() => {
                return Err(SetupError::Flag {
                    flag: "reasoner-latency",
                    reason: "an LLM brings its own latency; the model is for --reasoner \
                             heuristic or synthetic"
                        .into(),
                });
            }
            ReasonerKind::Llm => {
                let cfg = self.llm_config()?;
                let cases = Arc::new(CaseLibrary::load());
                let codec = Arc::new(CoreCodec::new(cases));
                let fallback: Arc<dyn Reasoner> = Arc::new(HeuristicReasoner::unpriced());
                let llm = LlmReasoner::new(cfg, codec, Some(fallback))
                    .map_err(|e| SetupError::Client(e.to_string()))?;
                return Ok(Arc::new(llm));
            }
        };
        Ok(match self.reasoner_latency {
            Some(model) => Arc::new(crate::reasoner::latency::Delayed::new(
                base,
                model,
                self.latency_seed,
            )),
            None => base,
        })
    }
}

/// A planner mode from its CLI name, for clap (the mode's own list of names).
pub fn parse_mode(s: &str) -> Result<crate::planner::PlannerMode, String> {
    s.parse::<crate::planner::PlannerMode>()
        .map_err(|e| e.to_string())
}

/// The flags of a coordinator that joins a run started elsewhere, shared by
/// `elhplan-coordinator` and `elhplan coordinate` so both mean the same.
#[derive(clap::Args, Clone, Debug)]
pub struct CoordinateArgs {
    /// Run id the HAL provider and the agents use (`[a-z0-9-]{1,24}`).
    #[arg(long)]
    pub run_id: String,
    /// Planner mode.
    #[arg(long, default_value = "elhplan", value_parser = parse_mode)]
    pub planner: crate::planner::PlannerMode,
    /// The reasoner and how to reach an LLM.
    #[command(flatten)]
    pub reasoner: ReasonerArgs,
    /// Clock mode of the run; must match what the HAL provider announces.
    #[arg(long, value_enum, default_value_t = shared_types::ClockMode::Lockstep)]
    pub clock: shared_types::ClockMode,
    /// Seconds to wait for the task brief.
    #[arg(long, default_value_t = 120)]
    pub brief_timeout_s: u64,
    /// Record every reasoner exchange into this JSONL file (what `--replay`
    /// reads; `elhplan run` writes `exchanges.jsonl` in its output folder).
    #[arg(long)]
    pub exchanges: Option<PathBuf>,
}

impl CoordinateArgs {
    /// Plans the run until its HAL provider reports it done; returns the
    /// one-line summary to print.
    pub async fn coordinate(&self) -> anyhow::Result<String> {
        use anyhow::Context;
        let config = crate::runtime::CoordinatorConfig {
            run: shared_types::bus::RunId::new(&self.run_id)?,
            clock: self.clock,
            planner: crate::planner::PlannerConfig::for_mode(self.planner),
            brief_timeout: std::time::Duration::from_secs(self.brief_timeout_s),
            silence_timeout: std::time::Duration::from_secs(120),
            handled_tick: None,
            events: None,
        };
        let reasoner = self.reasoner.make_reasoner()?;
        reasoner.prepare().await;
        let recorder = match &self.exchanges {
            Some(path) => Some(crate::exchange::Recorder::create(reasoner.clone(), path)?),
            None => None,
        };
        let answering: Arc<dyn Reasoner> = match &recorder {
            Some(r) => Arc::new(r.clone()),
            None => reasoner.clone(),
        };
        let outcome = crate::runtime::run_coordinator(config, answering, None, None)
            .await
            .context("coordinating the run")?;
        if let Some(e) = recorder.and_then(|r| r.finish()) {
            tracing::error!("{e}");
        }
        let p = crate::provenance::Provenance::of(reasoner.as_ref());
        Ok(format!(
            "{}\nprovenance: commit {}, prompts {}, reasoner {}{}",
            outcome.summary(),
            p.commit,
            p.prompts_hash,
            p.reasoner,
            p.served_model
                .map(|m| format!(", served model {m}"))
                .unwrap_or_default()
        ))
    }
}
