//! What a finished or failed episode's result takes from the HAL
//! provider's own files: the cross-check of the coordinator's final status
//! against `sim-metrics.json`, the sim's and agents' dropped-message
//! counters, and the partial progress of an episode that failed (goals
//! from the sim, tokens and calls from the recording of its exchanges).

use crate::result::{EpisodeResult, Inconsistency, SeenOutcome, TokenTotals};
use crate::spec::EpisodeSpec;
use coordinator::exchange;
use coordinator::reasoner::Usage;
use serde::Deserialize;
use std::path::Path;

/// The part of the sim's `sim-metrics.json` the launcher checks and reports.
#[derive(Clone, Debug, Default, Deserialize)]
struct SimMetricsFile {
    satisfied: u16,
    total: u16,
    finished_frame: Option<u32>,
    #[serde(default)]
    invalid_commands: u64,
    #[serde(default)]
    horizon: u32,
    #[serde(default)]
    total_distance_m: f32,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    deadman_stops: u64,
    #[serde(default)]
    estop_ticks: u64,
}

/// Share of robot-ticks whose motor command expired above which a realtime
/// run is said not to have kept up. A healthy run has a few at start-up,
/// before the agents' first commands (0.1-0.3 %).
const NOT_SUSTAINED_SHARE: f64 = 0.02;

impl SimMetricsFile {
    /// `out_dir/sim-metrics.json`, if the sim wrote one that parses.
    fn read(out_dir: &Path) -> Option<SimMetricsFile> {
        let text = std::fs::read_to_string(out_dir.join("sim-metrics.json")).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// The counters an agent writes with `--metrics`.
#[derive(Clone, Debug, Default, Deserialize)]
struct AgentMetricsFile {
    #[serde(default)]
    frames_invalid: u64,
    #[serde(default)]
    commands_invalid: u64,
    #[serde(default)]
    commands_implausible: u64,
}

impl EpisodeResult {
    /// Cross-checks this result (built from the coordinator's final status)
    /// against the sim's own metrics file and adds the sim's and agents'
    /// dropped-message counters. Both runners' sims write `sim-metrics.json`
    /// (agent counters exist only for agent processes).
    pub(crate) fn check_against_hal(&mut self, out_dir: &std::path::Path, robots: u8) {
        let seen = SeenOutcome {
            satisfied: self.satisfied_units,
            total: self.total_units,
            finished_frame: self.finished.then_some(self.ss as u32),
        };
        let sim = SimMetricsFile::read(out_dir);
        let sim_seen = sim.as_ref().map(|m| SeenOutcome {
            satisfied: m.satisfied,
            total: m.total,
            finished_frame: m.finished_frame,
        });
        if let Some(m) = &sim {
            self.count_rejected("sim/invalid-commands", m.invalid_commands);
        }
        for r in 0..robots {
            let path = agent_metrics_path(out_dir, r);
            let Some(a) = std::fs::read_to_string(&path)
                .ok()
                .and_then(|t| serde_json::from_str::<AgentMetricsFile>(&t).ok())
            else {
                continue;
            };
            self.count_rejected(&format!("agent{r}/frames-invalid"), a.frames_invalid);
            self.count_rejected(&format!("agent{r}/commands-invalid"), a.commands_invalid);
            self.count_rejected(
                &format!("agent{r}/commands-implausible"),
                a.commands_implausible,
            );
        }
        if sim_seen == Some(seen) {
            return;
        }
        tracing::error!(
            coordinator = ?seen,
            sim = ?sim_seen,
            "the coordinator's final status disagrees with the sim's metrics; the result takes the sim's"
        );
        self.inconsistent = Some(Inconsistency {
            coordinator: seen,
            sim: sim_seen,
        });
        match sim_seen {
            Some(m) => {
                self.tr = if m.total == 0 {
                    0.0
                } else {
                    m.satisfied as f64 / m.total as f64
                };
                self.satisfied_units = m.satisfied;
                self.total_units = m.total;
                self.finished = m.finished_frame.is_some();
                self.ss = m.finished_frame.map_or(self.horizon as u64, u64::from);
            }
            None => {
                self.satisfied_units = 0;
                self.tr = 0.0;
                self.finished = false;
                self.ss = self.horizon as u64;
            }
        }
    }

    /// Says whether a realtime run kept up with its speed-up, from the
    /// sim's deadman count (operator stops and injected faults aside, which
    /// stop robots on purpose).
    pub(crate) fn note_sustained(&mut self, spec: &EpisodeSpec) {
        if spec.clock != coordinator::runtime::ClockMode::Realtime || !spec.faults.is_empty() {
            return;
        }
        let Some(sim) = SimMetricsFile::read(&spec.out_dir) else {
            return;
        };
        let robot_ticks = (self.ss.max(1) * u64::from(spec.robots)) as f64;
        let share = sim.deadman_stops as f64 / robot_ticks;
        if sim.estop_ticks == 0 && share > NOT_SUSTAINED_SHARE {
            self.speed_not_sustained = Some(format!(
                "this machine did not keep up with x{}: {} motor commands ({:.0} % of robot-ticks) \
                 expired before the next and stopped their robot; run at a lower --speedup \
                 (results at this one measure the machine, not the planner)",
                spec.speedup,
                sim.deadman_stops,
                share * 100.0
            ));
        }
    }

    fn count_rejected(&mut self, key: &str, n: u64) {
        if n > 0 {
            *self.rejected.entry(key.to_string()).or_default() += n;
            self.rejected_messages += n;
        }
    }

    /// A result for an episode that did not complete, with the partial
    /// progress the simulator wrote into `out_dir/sim-metrics.json` (when
    /// it got that far; a sim stopped by the launcher still writes it).
    pub fn failed_with_partial(spec: &EpisodeSpec, reasoner: &str, error: String) -> EpisodeResult {
        let mut r = EpisodeResult::failed(spec, reasoner, error);
        if let Some(m) = SimMetricsFile::read(&spec.out_dir) {
            r.satisfied_units = m.satisfied;
            r.total_units = m.total;
            r.tr = if m.total == 0 {
                0.0
            } else {
                m.satisfied as f64 / m.total as f64
            };
            r.finished = m.finished_frame.is_some();
            r.horizon = m.horizon;
            r.ss = m.finished_frame.map_or(m.horizon as u64, u64::from);
            r.md = m.total_distance_m as f64;
            r.seed = m.seed;
        }
        // The coordinator's counters died with it; what the reasoner spent
        // is in the recording of its exchanges, written as they happened.
        if let Some((tc, calls)) = tokens_from_recording(&spec.out_dir.join(exchange::FILE_NAME)) {
            r.tc = tc;
            r.calls = calls;
        }
        r
    }
}

/// Where robot `r`'s agent writes its counters (`elhplan-agent --metrics`,
/// or the in-process runner for it), read back here.
pub(crate) fn agent_metrics_path(out_dir: &Path, r: u8) -> std::path::PathBuf {
    out_dir.join(format!("agent{r}-metrics.json"))
}

/// Token totals and answered calls summed over a recording
/// (`exchanges.jsonl`); `None` without one. Lines that do not parse are
/// skipped (the last may be cut off by the interruption).
fn tokens_from_recording(path: &Path) -> Option<(TokenTotals, u64)> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut usage = Usage::default();
    let mut calls = 0;
    for line in text.lines() {
        if let Ok(exchange::Line::Exchange(e)) = serde_json::from_str(line)
            && let Some(a) = &e.answer
        {
            calls += 1;
            usage.add(&a.usage);
        }
    }
    Some((TokenTotals::from(&usage), calls))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("elh-halcheck-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// What a forged `done = 1` with every goal met would make the
    /// coordinator report.
    fn claimed_success() -> EpisodeResult {
        EpisodeResult {
            satisfied_units: 4,
            total_units: 4,
            tr: 1.0,
            finished: true,
            ss: 6,
            horizon: 1500,
            ..EpisodeResult::default()
        }
    }

    #[test]
    fn an_interrupted_episode_gets_its_tokens_from_the_recording() {
        let d = dir("recording");
        let line = |p: u64, c: u64| {
            let usage = Usage {
                prompt_tokens: p,
                completion_tokens: c,
                cached_prompt_tokens: 5,
                estimated: false,
            };
            let e = exchange::Exchange {
                seq: 0,
                request_id: 1,
                stage: coordinator::reasoner::Stage::Construction,
                robots: vec![0],
                system_hash: String::new(),
                user_hash: String::new(),
                system: None,
                user: String::new(),
                outcome: exchange::Outcome::Answered,
                answer: Some(exchange::RecordedAnswer {
                    proposals: Vec::new(),
                    reason: String::new(),
                    usage,
                    latency_ms: 1.0,
                    notes: coordinator::reasoner::AnswerNotes::default(),
                }),
                error: None,
                transcript: None,
                served_model: None,
                check: None,
            };
            serde_json::to_string(&exchange::Line::Exchange(Box::new(e))).unwrap()
        };
        let text = format!(
            "{{\"kind\":\"header\"}}\n{}\n{}\n{{\"kind\":\"exchange\",\"answ",
            line(100, 20),
            line(50, 10)
        );
        std::fs::write(d.join("exchanges.jsonl"), text).unwrap();
        let (tc, calls) = tokens_from_recording(&d.join("exchanges.jsonl")).unwrap();
        assert_eq!(calls, 2, "the cut-off last line is skipped");
        assert_eq!(
            (tc.prompt, tc.completion, tc.cached, tc.total),
            (150, 30, 10, 180)
        );
        assert!(tokens_from_recording(&d.join("none.jsonl")).is_none());
    }

    #[test]
    fn a_success_the_sim_did_not_see_is_marked_and_replaced_by_the_sims_numbers() {
        let d = dir("forged");
        std::fs::write(
            d.join("sim-metrics.json"),
            r#"{"satisfied": 0, "total": 4, "finished_frame": null, "invalid_commands": 2}"#,
        )
        .unwrap();
        let mut r = claimed_success();
        r.check_against_hal(&d, 2);
        let inc = r.inconsistent.expect("marked inconsistent");
        assert_eq!(inc.coordinator.satisfied, 4);
        assert_eq!(inc.sim.map(|s| s.satisfied), Some(0));
        assert_eq!((r.tr, r.finished, r.ss), (0.0, false, 1500));
        assert_eq!(r.rejected.get("sim/invalid-commands"), Some(&2));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn an_outcome_no_simulator_vouches_for_claims_no_success() {
        let d = dir("nosim");
        let mut r = claimed_success();
        r.check_against_hal(&d, 2);
        assert!(r.inconsistent.is_some_and(|i| i.sim.is_none()));
        assert_eq!((r.tr, r.finished, r.satisfied_units), (0.0, false, 0));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn agreeing_sides_leave_the_result_as_it_is() {
        let d = dir("agree");
        std::fs::write(
            d.join("sim-metrics.json"),
            r#"{"satisfied": 4, "total": 4, "finished_frame": 6}"#,
        )
        .unwrap();
        let mut r = claimed_success();
        r.check_against_hal(&d, 2);
        assert_eq!(r.inconsistent, None);
        assert_eq!((r.tr, r.finished, r.ss), (1.0, true, 6));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_realtime_run_whose_commands_kept_expiring_is_said_not_to_have_kept_up() {
        let d = dir("sustain");
        let spec = |clock| EpisodeSpec {
            task: crate::spec::TaskRef::Suite {
                suite: shared_types::task::Suite::Household,
                index: 0,
            },
            robots: 2,
            seed: None,
            horizon: None,
            trial: 0,
            planner: coordinator::planner::PlannerConfig::default(),
            clock,
            out_dir: d.clone(),
            timeout: std::time::Duration::from_secs(1),
            speedup: 100.0,
            extra_sim_args: Vec::new(),
            supervision: Default::default(),
            faults: Vec::new(),
            record: None,
            replay: None,
            agent_motion: agent_runtime::Motion::Velocity,
        };
        let realtime = spec(coordinator::runtime::ClockMode::Realtime);
        let metrics = |stops: u64| {
            let text = format!(
                r#"{{"satisfied": 3, "total": 4, "finished_frame": null, "deadman_stops": {stops}}}"#
            );
            std::fs::write(d.join("sim-metrics.json"), text).unwrap();
        };
        let mut r = EpisodeResult {
            ss: 1000,
            ..EpisodeResult::default()
        };
        // start-up expiries of a healthy run: 4 of 2 000 robot-ticks
        metrics(4);
        r.note_sustained(&realtime);
        assert_eq!(r.speed_not_sustained, None);
        metrics(400);
        r.note_sustained(&realtime);
        let why = r.speed_not_sustained.clone().expect("said");
        assert!(
            why.contains("x100") && why.contains("400 motor commands"),
            "{why}"
        );
        // lockstep never waits on the wall clock
        let mut l = EpisodeResult {
            ss: 1000,
            ..EpisodeResult::default()
        };
        l.note_sustained(&spec(coordinator::runtime::ClockMode::Lockstep));
        assert_eq!(l.speed_not_sustained, None);
        let _ = std::fs::remove_dir_all(&d);
    }
}
