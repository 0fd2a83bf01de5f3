//! Every planner mode runs built-in tasks with the synthetic reasoner at
//! `--mistakes high` without an error (goal met or horizon reached), and no
//! corrupted action reaches a robot. A sample here; `ELHPLAN_ALL_TASKS=1`
//! runs every task of both suites.
#![allow(clippy::unwrap_used)]

use coordinator::planner::PlannerMode;
use coordinator::synthetic::{MistakeRates, SyntheticReasoner};
use elhplan_tests::{scratch, spec};
use harness::episode::Runner;
use shared_types::task::Suite;
use std::sync::Arc;

fn tasks() -> Vec<(Suite, usize)> {
    if std::env::var_os("ELHPLAN_ALL_TASKS").is_some() {
        let mut v: Vec<(Suite, usize)> = (0..10).map(|i| (Suite::Household, i)).collect();
        v.extend((0..24).map(|i| (Suite::Transport, i)));
        v
    } else {
        vec![(Suite::Household, 0), (Suite::Transport, 1)]
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_mode_survives_high_mistakes_on_built_in_tasks() {
    for (suite, index) in tasks() {
        for mode in PlannerMode::ALL {
            let tag = format!("{}-{index}-{mode}", suite.name());
            let reasoner = SyntheticReasoner::new(MistakeRates::preset("high").unwrap(), 1);
            let r = Runner::InProcess
                .run(
                    &spec(suite, index, 2, mode, &scratch(&format!("mistakes-{tag}"))),
                    Arc::new(reasoner),
                    None,
                )
                .await;
            assert!(r.error.is_none(), "{tag}: {:?}", r.error);
            assert_eq!(r.metrics.dispatched_infeasible, 0, "{tag}");
            assert!(
                r.reasoner.starts_with("synthetic:high"),
                "{tag}: {}",
                r.reasoner
            );
        }
    }
}
