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
    )
}

async fn both(suite: Suite, index: usize, robots: u8, mode: PlannerMode) {
    let tag = format!("{}-{index}-{mode}", suite.name());
    let p = Runner::Processes(binaries())
        .run(
            &spec(suite, index, robots, mode, &scratch(&format!("p-{tag}"))),
            Arc::new(HeuristicReasoner::new()),
            None,
        )
        .await;
    let i = Runner::InProcess
        .run(
            &spec(suite, index, robots, mode, &scratch(&format!("i-{tag}"))),
            Arc::new(HeuristicReasoner::new()),
            None,
        )
        .await;
    assert!(p.error.is_none(), "process {tag}: {:?}", p.error);
    assert!(i.error.is_none(), "in-process {tag}: {:?}", i.error);
    assert_eq!(key(&p), key(&i), "{tag}: process vs in-process");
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
