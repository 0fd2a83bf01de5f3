//! What one episode produced: the JSON line of results (`results.jsonl`,
//! `metrics.json`), built from the coordinator's outcome or from a failure.

use crate::spec::{EpisodeSpec, TaskRef, version};
use coordinator::metrics::PlannerMetrics;
use coordinator::runtime::EpisodeOutcome;
use serde::{Deserialize, Serialize};

/// The outcome one side of an episode saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct SeenOutcome {
    /// Goal units satisfied.
    pub satisfied: u16,
    /// Goal units in total.
    pub total: u16,
    /// Frame count at which every goal first held (SS), if it did.
    pub finished_frame: Option<u32>,
}

/// Both sides of a disagreement between the coordinator and the HAL provider.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Inconsistency {
    /// What the coordinator's final `EpisodeStatus` said.
    pub coordinator: SeenOutcome,
    /// What the sim wrote into `sim-metrics.json`; `None` if it wrote nothing.
    pub sim: Option<SeenOutcome>,
}

/// Token totals of an episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct TokenTotals {
    /// Prompt tokens.
    pub prompt: u64,
    /// Completion tokens.
    pub completion: u64,
    /// Cached prompt tokens (server-reported).
    pub cached: u64,
    /// Prompt + completion.
    pub total: u64,
    /// Counted by our tokenizer, not reported by a server.
    pub estimated: bool,
}

/// The reasoner as results name it: an LLM by the model that answered (or
/// that the server lists), not only the one configured: with the local
/// server and no `--llm-model`, results said `llm:gpt-4o-mini` while the
/// provenance said `served-model: smollm2-135m`.
pub(crate) fn reasoner_label(reasoner: &dyn coordinator::reasoner::Reasoner) -> String {
    let name = reasoner.name();
    match (name.strip_prefix("llm:"), reasoner.served_model()) {
        (Some(configured), Some(served)) if served != configured => format!("llm:{served}"),
        _ => name,
    }
}

impl From<&coordinator::reasoner::Usage> for TokenTotals {
    fn from(u: &coordinator::reasoner::Usage) -> TokenTotals {
        TokenTotals {
            prompt: u.prompt_tokens,
            completion: u.completion_tokens,
            cached: u.cached_prompt_tokens,
            total: u.total(),
            estimated: u.estimated,
        }
    }
}

/// One JSON line of results. Fields missing from an older file read as
/// their defaults, so `--summarize-only` works across versions.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", default)]
pub struct EpisodeResult {
    /// Task label (`transport-03`, or a file stem).
    pub task: String,
    /// `transport` or `household`.
    pub suite: String,
    /// Planner mode.
    pub planner: String,
    /// Reasoner name.
    pub reasoner: String,
    /// Team size.
    pub robots: u8,
    /// Trial number.
    pub trial: u32,
    /// Seed used.
    pub seed: u64,
    /// Clock mode.
    pub clock: String,
    /// Fraction of goal units satisfied at the end (Transport Rate).
    pub tr: f64,
    /// Frames to finish (the horizon if not finished): Simulation Steps.
    pub ss: u64,
    /// Whether every goal held before the horizon.
    pub finished: bool,
    /// Metres moved, all robots.
    pub md: f64,
    /// Token consumption.
    pub tc: TokenTotals,
    /// Sum of reasoner latencies, seconds.
    pub it_sum_s: f64,
    /// Wall time with a reasoner call in flight, seconds.
    pub it_wall_s: f64,
    /// Reasoner calls.
    pub calls: u64,
    /// Planner counters, per stage.
    pub metrics: PlannerMetrics,
    /// Robot idle time waiting for a command, seconds of sim time, summed.
    pub idle_s: f64,
    /// Frames during which every robot waited while work was known (the
    /// planner's stall detector; a livelock shows here).
    #[serde(default)]
    pub stalled_frames: u64,
    /// The longest such stretch, frames.
    #[serde(default)]
    pub longest_stall_frames: u64,
    /// Commands published.
    pub commands: u64,
    /// Commands sent again because a robot never took them up (lost messages).
    pub resent_commands: u64,
    /// Messages dropped by validation or plausibility checks, in every
    /// process of the run (the sum of `rejected`).
    pub rejected_messages: u64,
    /// Dropped messages by `process/kind` (`coordinator/<reason>`,
    /// `agent0/commands-implausible`, `sim/invalid-commands`, ...).
    #[serde(default)]
    pub rejected: std::collections::BTreeMap<String, u64>,
    /// Set when the coordinator's final `EpisodeStatus` and the HAL
    /// provider's own metrics disagree (a forged or lost status): the result
    /// then takes TR/SS/finished from the HAL provider and never claims a
    /// success the provider did not report.
    #[serde(default)]
    pub inconsistent: Option<Inconsistency>,
    /// Per stage: answers, HTTP calls, valid JSON, repairs, fallbacks, retries.
    pub answers: std::collections::BTreeMap<
        coordinator::reasoner::Stage,
        coordinator::runtime::AnswerTotals,
    >,
    /// Share of requests whose first JSON was valid (LLM runs; 1.0 for the
    /// heuristic); requests that ended in an error count as not valid.
    pub json_validity: f64,
    /// An LLM reasoner was asked but never answered itself: every request
    /// fell back to the heuristic or failed (a wrong key, model or URL under
    /// `--llm-fallback heuristic`, or a dead server).
    pub llm_never_answered: bool,
    /// A realtime run the machine did not keep up with: why (motor commands
    /// that expired and stopped their robot, in a share of robot-ticks no
    /// healthy run comes near). Its numbers measure the machine, not the
    /// planner.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_not_sustained: Option<String>,
    /// Horizon in frames.
    pub horizon: u32,
    /// Goal units satisfied at the end (the numerator of TR).
    #[serde(default)]
    pub satisfied_units: u16,
    /// Goal units of the task (the denominator of TR).
    #[serde(default)]
    pub total_units: u16,
    /// Episode wall time, seconds.
    pub wall_s: f64,
    /// `elhplan-rs <version>, schema <n>`.
    pub version: String,
    /// Coordinator time per handled tick (reasoner calls excluded), µs.
    pub coordinator_tick: coordinator::runtime::Percentiles,
    /// Latency of one reasoner request, µs.
    pub reasoner_call: coordinator::runtime::Percentiles,
    /// From the event deciding a dispatch (an answer, a report) reaching the
    /// coordinator's event loop to the command on the bus, µs.
    pub dispatch: coordinator::runtime::Percentiles,
    /// The run id (the prefix of its shared memory, named in its logs).
    pub run_id: String,
    /// Wall seconds from the episode's start until every robot had
    /// reported once (processes started, brief read, team working).
    pub startup_s: f64,
    /// The episode did not complete: `error` says why, and TR/SS/MD are the
    /// partial progress the simulator recorded (`sim-metrics.json`), if any.
    pub failed: bool,
    /// Why the episode failed, if it did (plain text, no ANSI codes).
    pub error: Option<String>,
    /// Robots the coordinator declared lost (left out while none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lost: Vec<coordinator::runtime::RobotEvent>,
    /// Robots that came back (left out while none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub rejoined: Vec<coordinator::runtime::RobotEvent>,
    /// Restarts by process (`agent0`, `coordinator`; left out while none).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub restarts: std::collections::BTreeMap<String, u32>,
    /// The commit, prompt templates' hash, reasoner settings and the model
    /// the server served (beside the configured name), and the recording
    /// of every exchange (`exchanges.jsonl`; `--replay` answers from it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub provenance: Option<coordinator::provenance::Provenance>,
    /// Faults injected and what each cost (left out while none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<crate::faults::FaultRecord>,
    /// The run's MCAP recording (`--record`): what it holds and what it
    /// dropped, or why there is none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<record::RecordStats>,
}

impl EpisodeResult {
    /// A result for an episode that did not complete.
    pub fn failed(spec: &EpisodeSpec, reasoner: &str, error: String) -> EpisodeResult {
        EpisodeResult {
            failed: true,
            task: spec.task.label(),
            suite: suite_of(&spec.task),
            planner: spec.planner.mode.to_string(),
            reasoner: reasoner.to_string(),
            robots: spec.robots,
            trial: spec.trial,
            seed: spec.seed.unwrap_or_default(),
            clock: spec.clock.to_string(),
            version: version(),
            error: Some(shared_types::outfile::strip_ansi(&error)),
            ..EpisodeResult::default()
        }
    }

    pub(crate) fn from_outcome(
        spec: &EpisodeSpec,
        reasoner: &str,
        o: &EpisodeOutcome,
    ) -> EpisodeResult {
        let s = &o.status;
        let usage = o.metrics.total_usage();
        let robots = (o.brief.robots as usize).min(s.distance_m.len());
        let finished = s.finished_tick != u32::MAX;
        EpisodeResult {
            task: spec.task.label(),
            suite: match o.brief.suite() {
                Ok(shared_types::SuiteKind::Household) => "household".into(),
                _ => "transport".into(),
            },
            planner: spec.planner.mode.to_string(),
            reasoner: reasoner.to_string(),
            robots: o.brief.robots,
            trial: spec.trial,
            seed: o.brief.seed,
            clock: spec.clock.to_string(),
            tr: if s.total == 0 {
                0.0
            } else {
                s.satisfied as f64 / s.total as f64
            },
            ss: if finished {
                s.finished_tick as u64 + 1
            } else {
                o.brief.horizon as u64
            },
            finished,
            md: s.distance_m[..robots].iter().map(|d| *d as f64).sum(),
            tc: TokenTotals::from(&usage),
            it_sum_s: o.it_sum.as_secs_f64(),
            it_wall_s: o.it_wall.as_secs_f64(),
            calls: o.metrics.total_calls(),
            metrics: o.metrics.clone(),
            idle_s: o.idle_frames.iter().sum::<u64>() as f64
                * shared_types::physical::FRAME_DT_S as f64,
            stalled_frames: o.metrics.stalled_frames,
            longest_stall_frames: o.metrics.longest_stall_frames,
            commands: o.commands,
            resent_commands: o.resent_commands,
            rejected_messages: o.rejected_messages.values().sum(),
            rejected: o
                .rejected_messages
                .iter()
                .map(|(k, v)| (format!("coordinator/{k}"), *v))
                .collect(),
            inconsistent: None,
            satisfied_units: s.satisfied,
            total_units: s.total,
            answers: o.answers.clone(),
            json_validity: {
                let (n, ok) = o.answers.values().fold((0, 0), |(n, ok), t| {
                    (n + t.answers + t.errors, ok + t.json_valid)
                });
                if n == 0 { 1.0 } else { ok as f64 / n as f64 }
            },
            llm_never_answered: reasoner.starts_with("llm:") && {
                let (asked, own) = o.answers.values().fold((0, 0), |(n, own), t| {
                    (
                        n + t.answers + t.errors,
                        own + t.answers - t.fell_back.min(t.answers),
                    )
                });
                asked > 0 && own == 0
            },
            speed_not_sustained: None,
            horizon: o.brief.horizon,
            wall_s: o.wall.as_secs_f64(),
            version: version(),
            coordinator_tick: o.tick_cost,
            reasoner_call: o.call_latency,
            dispatch: o.dispatch_latency,
            run_id: String::new(),
            startup_s: o.startup.map_or(0.0, |d| d.as_secs_f64()),
            failed: false,
            error: None,
            lost: o.lost.clone(),
            rejoined: o.rejoined.clone(),
            restarts: Default::default(),
            faults: Vec::new(),
            recording: None,
            provenance: None,
        }
    }
}

fn suite_of(task: &TaskRef) -> String {
    match task {
        TaskRef::Suite { suite, .. } => suite.name().to_string(),
        TaskRef::File(_) => String::new(),
        TaskRef::Site(_) => "site".into(),
    }
}
