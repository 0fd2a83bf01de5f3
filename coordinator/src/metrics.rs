//! What the planner counts while it runs: calls, tokens and latency per
//! stage, rejected actions, refinements, stale answers and fallbacks. These
//! feed the episode report (TC, IT, calls per stage).

use crate::reasoner::{Stage, Usage};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Duration;

/// Calls, tokens and latency of one stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct StageMetrics {
    /// Reasoner requests answered (successfully or not).
    pub calls: u64,
    /// Prompt tokens.
    pub prompt_tokens: u64,
    /// Completion tokens.
    pub completion_tokens: u64,
    /// Prompt tokens served from the server's cache.
    pub cached_prompt_tokens: u64,
    /// Sum of call latencies, seconds.
    pub latency_s_sum: f64,
    /// Calls with a latency measurement.
    pub latency_count: u64,
}

impl StageMetrics {
    /// Adds one answered call.
    pub fn record(&mut self, usage: &Usage, latency: Duration) {
        self.calls += 1;
        self.prompt_tokens += usage.prompt_tokens;
        self.completion_tokens += usage.completion_tokens;
        self.cached_prompt_tokens += usage.cached_prompt_tokens;
        self.latency_s_sum += latency.as_secs_f64();
        self.latency_count += 1;
    }
}

/// Everything the planner counts in one episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct PlannerMetrics {
    /// Per-stage calls, tokens, latency.
    pub stages: BTreeMap<Stage, StageMetrics>,
    /// Requests asked of the reasoner (planning iterations).
    pub requests: u64,
    /// Reasoner actions rejected, by reason (`parse:<kind>`, `infeasible:<kind>`).
    pub rejected_actions: BTreeMap<String, u64>,
    /// Refine requests (validation or failure), including proactive ones.
    pub refinements: u64,
    /// Of those, issued in the background for a busy robot.
    pub proactive_refinements: u64,
    /// Insert requests (a `replan` reached).
    pub insertions: u64,
    /// Resolve requests (conflict detected).
    pub conflicts: u64,
    /// Construct requests.
    pub constructions: u64,
    /// Stepwise NextAction requests.
    pub next_actions: u64,
    /// Answers dropped because the robot's situation had changed.
    pub stale_answers: u64,
    /// Requests cancelled because they were no longer needed.
    pub cancelled: u64,
    /// Times the built-in rules answered instead of the reasoner.
    pub fallbacks: u64,
    /// Reasoner errors (transport, unusable).
    pub reasoner_errors: u64,
    /// Actions dispatched to robots.
    pub dispatched: u64,
    /// Of those, `[wait]`.
    pub waits: u64,
    /// Of those, actions that failed `space::feasible` when sent: must stay
    /// 0 (nothing a reasoner says reaches a robot unchecked).
    pub dispatched_infeasible: u64,
    /// Robot action failures reported.
    pub action_failures: u64,
    /// Frames during which every robot waited while ŝ_t knew work (the stall
    /// detector: a livelock shows here).
    pub stalled_frames: u64,
    /// The longest such stretch, frames.
    pub longest_stall_frames: u64,
    /// Reports that could not be merged (bad robot id, bad tags).
    pub bad_reports: u64,
    /// Target grabs dispatched to a robot with empty hands while the trip
    /// model said a known carry-container would save travel (goal: 0; see
    /// `reasoner::trips`).
    pub containers_missed: u64,
    /// Robots declared lost (silent past the heartbeat timeout): their
    /// claims released, their work re-planned onto teammates.
    #[serde(skip_serializing_if = "is_zero")]
    pub robots_lost: u64,
    /// Robots that came back (a lost one that spoke again, a restarted agent)
    /// and got a fresh chain.
    #[serde(skip_serializing_if = "is_zero")]
    pub robots_rejoined: u64,
    /// Robots found mid-episode (a late or restarted coordinator): their
    /// command numbering adopted from their reports.
    #[serde(skip_serializing_if = "is_zero")]
    pub robots_adopted: u64,
    /// Realtime: defaults dispatched to robots waiting on a call.
    #[serde(skip_serializing_if = "is_zero")]
    pub default_dispatches: u64,
    /// Of those, pre-empted by the answer they waited for.
    #[serde(skip_serializing_if = "is_zero")]
    pub default_preemptions: u64,
    /// Robot time spent on defaults, frames summed over robots.
    #[serde(skip_serializing_if = "is_zero")]
    pub default_ticks: u64,
    /// Chain Insertions asked early, when the action before a `replan`
    /// started (realtime; see `planner/early.rs`).
    #[serde(skip_serializing_if = "is_zero")]
    pub early_insertions: u64,
    /// Some token numbers are estimates (tokenizer, not server).
    pub estimated: bool,
}

/// Fault counters are left out of results while zero, so a fault-free
/// episode writes the same JSON as before they existed.
fn is_zero(n: &u64) -> bool {
    *n == 0
}

impl PlannerMetrics {
    /// Counts one answered call of `stage`.
    pub fn record_call(&mut self, stage: Stage, usage: &Usage, latency: Duration) {
        self.stages.entry(stage).or_default().record(usage, latency);
        self.estimated |= usage.estimated;
    }

    /// Counts one rejected action.
    pub fn reject(&mut self, reason: impl Into<String>) {
        *self.rejected_actions.entry(reason.into()).or_default() += 1;
    }

    /// Total rejected actions.
    pub fn rejected_total(&self) -> u64 {
        self.rejected_actions.values().sum()
    }

    /// Total calls over all stages.
    pub fn total_calls(&self) -> u64 {
        self.stages.values().map(|s| s.calls).sum()
    }

    /// Total usage over all stages.
    pub fn total_usage(&self) -> Usage {
        let mut u = Usage {
            estimated: self.estimated,
            ..Usage::default()
        };
        for s in self.stages.values() {
            u.prompt_tokens += s.prompt_tokens;
            u.completion_tokens += s.completion_tokens;
            u.cached_prompt_tokens += s.cached_prompt_tokens;
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_and_serializes() {
        let mut m = PlannerMetrics::default();
        let u = Usage {
            prompt_tokens: 10,
            completion_tokens: 5,
            cached_prompt_tokens: 2,
            estimated: true,
        };
        m.record_call(Stage::Refinement, &u, Duration::from_millis(500));
        m.reject("parse:unknown-id");
        assert_eq!(m.total_calls(), 1);
        assert_eq!(m.total_usage().total(), 15);
        assert!(m.estimated);
        let json = serde_json::to_value(&m).unwrap();
        assert_eq!(json["stages"]["refinement"]["prompt-tokens"], 10);
        let back: PlannerMetrics = serde_json::from_value(json).unwrap();
        assert_eq!(back, m);
    }
}
