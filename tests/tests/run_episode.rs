//! `run` end to end: sim + one agent process per robot + the coordinator,
//! over real iceoryx2 services, with the heuristic reasoner.
#![allow(clippy::unwrap_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::PlannerMode;
use elhplan_tests::{binaries, scratch, spec};
use harness::episode::{EpisodeResult, run_episode};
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

/// Answers like the heuristic, but only after a delay: a slow LLM.
struct Slow(HeuristicReasoner, std::time::Duration);

impl coordinator::reasoner::Reasoner for Slow {
    fn name(&self) -> String {
        "heuristic".into()
    }

    fn call(
        &self,
        req: coordinator::reasoner::ReasonerRequest,
    ) -> coordinator::reasoner::BoxFuture<
        Result<coordinator::reasoner::ReasonerAnswer, coordinator::reasoner::ReasonerError>,
    > {
        let fut = self.0.call(req);
        let delay = self.1;
        Box::pin(async move {
            tokio::time::sleep(delay).await;
            fut.await
        })
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_results_do_not_depend_on_planning_latency() {
    let fast = episode(Suite::Household, 1, 2, PlannerMode::Elhplan, "lat-fast").await;
    // Every call takes longer than the sim's stall timeout: robots waiting
    // for their planner must be waited for (keepalives), not dropped.
    let out = scratch("lat-slow");
    let mut s = spec(Suite::Household, 1, 2, PlannerMode::Elhplan, &out);
    s.extra_sim_args = vec!["--stall-timeout-s".into(), "0.3".into()];
    let slow = run_episode(
        &s,
        &binaries(),
        Arc::new(Slow(
            HeuristicReasoner::new(),
            std::time::Duration::from_millis(700),
        )),
        None,
    )
    .await;
    assert!(slow.error.is_none(), "{:?}", slow.error);
    assert_eq!(
        (slow.tr, slow.ss, slow.md, slow.commands),
        (fast.tr, fast.ss, fast.md, fast.commands)
    );
    assert!(slow.it_sum_s > fast.it_sum_s);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn realtime_episode_completes_on_the_wall_clock() {
    let out = scratch("realtime");
    let mut s = spec(Suite::Household, 0, 2, PlannerMode::Elhplan, &out);
    s.clock = coordinator::runtime::ClockMode::Realtime;
    s.speedup = 10.0;
    let r = run_episode(&s, &binaries(), Arc::new(HeuristicReasoner::new()), None).await;
    assert!(r.error.is_none(), "{:?}", r.error);
    assert!(r.tr > 0.0, "TR {}", r.tr);
    assert_eq!(r.clock, "realtime");
    // Frames ran on the wall clock: at 10x, one frame is 10 ms.
    assert!(
        r.wall_s >= r.ss.min(r.horizon as u64) as f64 * 0.01 * 0.8,
        "wall {} for {} frames",
        r.wall_s,
        r.ss
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dead_agent_fails_the_episode_with_a_clear_error() {
    let out = scratch("dead-agent");
    let mut bins = binaries();
    // An "agent" that dies at once.
    bins.agent = std::path::PathBuf::from("/bin/false");
    let started = std::time::Instant::now();
    let r = run_episode(
        &spec(Suite::Household, 0, 2, PlannerMode::Elhplan, &out),
        &bins,
        Arc::new(HeuristicReasoner::new()),
        None,
    )
    .await;
    let err = r.error.expect("the episode must fail");
    assert!(
        err.contains("agent") && err.contains("exited early"),
        "{err}"
    );
    assert!(
        started.elapsed() < std::time::Duration::from_secs(30),
        "took {:?}",
        started.elapsed()
    );
    assert_eq!(r.tr, 0.0);
}
