//! `run` end to end: sim + one agent process per robot + the coordinator,
//! over real iceoryx2 services, with the heuristic reasoner.
#![allow(clippy::unwrap_used)]

use coordinator::episode::{EpisodeResult, run_episode};
use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::PlannerMode;
use elhplan_tests::{binaries, scratch, spec};
use shared_types::task::Suite;
use std::sync::Arc;

async fn episode(
    suite: Suite,
    index: usize,
    robots: u8,
    mode: PlannerMode,
    tag: &str,
) -> EpisodeResult {
    let out = scratch(tag);
    let r = run_episode(
        &spec(suite, index, robots, mode, &out),
        &binaries(),
        Arc::new(HeuristicReasoner::new()),
        None,
    )
    .await;
    assert!(r.error.is_none(), "{tag}: {:?}", r.error);
    r
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn household_task_completes_well_within_the_horizon() {
    let r = episode(Suite::Household, 0, 2, PlannerMode::Elhplan, "hh0").await;
    assert!(r.finished, "not finished: TR {} at {} frames", r.tr, r.ss);
    assert!(
        r.ss < r.horizon as u64 * 3 / 4,
        "SS {} of H {}",
        r.ss,
        r.horizon
    );
    assert!(r.calls > 0 && r.tc.total > 0 && r.tc.estimated);
    assert!(
        r.metrics
            .stages
            .contains_key(&coordinator::reasoner::Stage::Construction)
    );
    assert!(r.md > 0.0);
    assert_eq!(r.rejected_messages, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn transport_task_reaches_tr_0_7() {
    let r = episode(Suite::Transport, 0, 2, PlannerMode::Elhplan, "tr0").await;
    assert!(r.tr >= 0.7, "TR {}", r.tr);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_lockstep_episode_twice_gives_identical_metrics() {
    let a = episode(Suite::Household, 1, 2, PlannerMode::Elhplan, "det-a").await;
    let b = episode(Suite::Household, 1, 2, PlannerMode::Elhplan, "det-b").await;
    let key = |r: &EpisodeResult| {
        (
            r.tr,
            r.ss,
            r.md,
            r.tc,
            r.calls,
            r.commands,
            r.metrics.stages.clone(),
        )
    };
    assert_eq!(key(&a), key(&b));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_planner_mode_runs_an_episode_end_to_end() {
    for mode in PlannerMode::ALL {
        let r = episode(Suite::Household, 2, 2, mode, &format!("mode-{mode}")).await;
        assert!(r.tr > 0.0, "{mode}: TR {}", r.tr);
        if mode == PlannerMode::Stepwise {
            assert!(
                r.metrics
                    .stages
                    .contains_key(&coordinator::reasoner::Stage::Stepwise)
            );
        }
    }
}
