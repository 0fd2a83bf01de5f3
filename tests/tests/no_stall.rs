//! No planner mode stalls on the built-in tasks: the stall detector (frames
//! during which every robot waited while ŝ_t knew work) stays under a bound
//! in every episode. A sample runs by default (household-02 and -06 were the
//! stepwise livelocks, transport-07 the repeated-failure case);
//! `ELHPLAN_ALL_TASKS=1` runs every task of both suites.
#![allow(clippy::unwrap_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::PlannerMode;
use elhplan_tests::{scratch, spec};
use harness::episode::Runner;
use shared_types::task::Suite;
use std::sync::Arc;

/// Longest all-robots-wait stretch allowed, frames. A team may wait out a
/// bar after a failed action (40 frames after the first failure) or a
/// teammate opening the container both deliver to; a livelock waits for
/// the rest of the episode (household-06 stepwise: 1 477 of 1 500 frames).
const MAX_STALL_FRAMES: u64 = 120;

fn tasks() -> Vec<(Suite, usize)> {
    if std::env::var_os("ELHPLAN_ALL_TASKS").is_some() {
        let mut v: Vec<(Suite, usize)> = (0..10).map(|i| (Suite::Household, i)).collect();
        v.extend((0..24).map(|i| (Suite::Transport, i)));
        v
    } else {
        vec![
            (Suite::Household, 2),
            (Suite::Household, 6),
            (Suite::Transport, 7),
        ]
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_mode_stalls_on_the_built_in_tasks() {
    let mut bad = Vec::new();
    for (suite, index) in tasks() {
        for mode in PlannerMode::ALL {
            let tag = format!("{}-{index}-{mode}", suite.name());
            let r = Runner::InProcess
                .run(
                    &spec(suite, index, 2, mode, &scratch(&format!("stall-{tag}"))),
                    Arc::new(HeuristicReasoner::new()),
                    None,
                )
                .await;
            assert!(r.error.is_none(), "{tag}: {:?}", r.error);
            if r.longest_stall_frames > MAX_STALL_FRAMES {
                bad.push(format!(
                    "{tag}: longest stall {} frames ({} in all), TR {}",
                    r.longest_stall_frames, r.stalled_frames, r.tr
                ));
            }
        }
    }
    assert!(bad.is_empty(), "stalls:\n{}", bad.join("\n"));
}
