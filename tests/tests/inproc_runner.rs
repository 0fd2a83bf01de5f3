//! The in-process runner (sim, agents and coordinator as threads over
//! iceoryx2's `local` service) gives the same lockstep episodes as the
//! process mode (child processes over `ipc::Service`), seed for seed; and a
//! 16-robot team completes a lockstep episode.
#![allow(clippy::unwrap_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::PlannerMode;
use elhplan_tests::{binaries, scratch, spec};
use harness::episode::{EpisodeResult, Runner};
use shared_types::task::Suite;
use std::sync::Arc;

fn key(r: &EpisodeResult) -> impl PartialEq + std::fmt::Debug {
    (
        r.tr,
        r.ss,
        r.md,
        r.finished,
        r.tc,
        r.calls,
        r.commands,
        r.idle_s,
        r.stalled_frames,
        r.metrics.stages.clone(),
        r.rejected_messages,
        r.rejected.clone(),
    )
}

/// Each agent's counters file (`agent<N>-metrics.json`) in an episode's
/// directory: both runners write one per robot, with the same fields and,
/// in lockstep, the same dropped-message counts.
fn agent_counters(dir: &std::path::Path, robots: u8) -> Vec<serde_json::Value> {
    (0..robots)
        .map(|r| {
            let path = dir.join(format!("agent{r}-metrics.json"));
            let text = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let v: serde_json::Value = serde_json::from_str(&text).unwrap();
            let o = v.as_object().unwrap();
            // the fields that reach `rejected` (frames and reports may count
            // repeats the runners time differently)
            let mut kept = serde_json::Map::new();
            for k in ["frames_invalid", "commands_invalid", "commands_implausible"] {
                kept.insert(k.into(), o.get(k).cloned().unwrap_or_default());
            }
            let mut keys: Vec<_> = o.keys().cloned().collect();
            keys.sort();
            kept.insert("fields".into(), keys.into());
            kept.into()
        })
        .collect()
}

async fn both(suite: Suite, index: usize, robots: u8, mode: PlannerMode) {
    let tag = format!("{}-{index}-{mode}", suite.name());
    let (p_dir, i_dir) = (scratch(&format!("p-{tag}")), scratch(&format!("i-{tag}")));
    let p = Runner::Processes(binaries())
        .run(
            &spec(suite, index, robots, mode, &p_dir),
            Arc::new(HeuristicReasoner::new()),
            None,
        )
        .await;
    let i = Runner::InProcess
        .run(
            &spec(suite, index, robots, mode, &i_dir),
            Arc::new(HeuristicReasoner::new()),
            None,
        )
        .await;
    assert!(p.error.is_none(), "process {tag}: {:?}", p.error);
    assert!(i.error.is_none(), "in-process {tag}: {:?}", i.error);
    assert_eq!(key(&p), key(&i), "{tag}: process vs in-process");
    assert_eq!(
        agent_counters(&p_dir, robots),
        agent_counters(&i_dir, robots),
        "{tag}: agent counters, process vs in-process"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn in_process_and_process_mode_give_identical_lockstep_results() {
    both(Suite::Household, 0, 2, PlannerMode::Elhplan).await;
    both(Suite::Transport, 1, 3, PlannerMode::Elhplan).await;
    both(Suite::Household, 4, 2, PlannerMode::Stepwise).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_team_of_16_robots_completes_a_lockstep_episode() {
    let out = scratch("r16");
    let r = Runner::InProcess
        .run(
            &spec(Suite::Transport, 0, 16, PlannerMode::Elhplan, &out),
            Arc::new(HeuristicReasoner::new()),
            None,
        )
        .await;
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!(r.robots, 16);
    assert!(
        r.tr > 0.0 && r.ss <= r.horizon as u64,
        "TR {} SS {}",
        r.tr,
        r.ss
    );
    assert!(r.commands >= 16, "every robot got commands: {}", r.commands);
}
