//! The benchmark harness on a tiny plan: JSONL fields, summary means equal
//! the JSONL's, a failed episode is recorded and the run goes on, and
//! parallel episodes never share shared-memory services.
#![allow(clippy::unwrap_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::PlannerMode;
use coordinator::runtime::ClockMode;
use elhplan_tests::{binaries, scratch};
use harness::bench::{BenchPlan, read_results, run_bench, summarize};
use harness::episode::{Runner, TaskRef};
use shared_types::task::Suite;
use std::sync::Arc;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tiny_bench_writes_consistent_results_and_records_failures() {
    let out = scratch("bench");
    let plan = BenchPlan {
        tasks: vec![
            TaskRef::Suite {
                suite: Suite::Household,
                index: 0,
            },
            TaskRef::Suite {
                suite: Suite::Household,
                index: 3,
            },
            TaskRef::File(out.join("no-such-task.json")),
        ],
        planners: vec![PlannerMode::Elhplan],
        robots: vec![2],
        trials: 1,
        horizon: None,
        jobs: 2,
        out: out.clone(),
        clock: ClockMode::Lockstep,
        timeout: Duration::from_secs(240),
        speedup: 1.0,
        supervision: Default::default(),
        extra_sim_args: Vec::new(),
        faults: Vec::new(),
        record: false,
        wait_defaults: true,
        early_insertion: false,
    };
    let results = run_bench(
        &plan,
        &Runner::Processes(binaries()),
        Arc::new(HeuristicReasoner::new()),
        |_| {},
    )
    .await
    .unwrap();
    assert_eq!(results.len(), 3);
    let failed: Vec<_> = results.iter().filter(|r| r.error.is_some()).collect();
    assert_eq!(
        failed.len(),
        1,
        "exactly the missing task fails: {results:#?}"
    );
    assert_eq!(failed[0].task, "no-such-task");

    // The JSONL has every episode and the documented fields.
    let text = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    assert_eq!(text.lines().count(), 3);
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        for field in [
            "task",
            "suite",
            "planner",
            "reasoner",
            "robots",
            "trial",
            "seed",
            "tr",
            "ss",
            "md",
            "tc",
            "it-sum-s",
            "it-wall-s",
            "calls",
            "metrics",
            "idle-s",
            "rejected-messages",
            "version",
        ] {
            assert!(v.get(field).is_some(), "missing `{field}` in {line}");
        }
        assert!(v["tc"].get("prompt").is_some() && v["tc"].get("cached").is_some());
    }
    let (back, bad) = read_results(&out.join("results.jsonl")).unwrap();
    assert_eq!((back.len(), bad), (3, 0));

    // Summary means equal the JSONL's (failed episodes excluded, but counted).
    let rows = summarize(&back);
    assert_eq!(rows.len(), 1);
    assert_eq!((rows[0].episodes, rows[0].failed), (2, 1));
    let ok: Vec<_> = back.iter().filter(|r| r.error.is_none()).collect();
    let tr = ok.iter().map(|r| r.tr).sum::<f64>() / ok.len() as f64;
    let tc = ok.iter().map(|r| r.tc.total as f64).sum::<f64>() / ok.len() as f64;
    assert!((rows[0].metrics["tr"].0 - tr).abs() < 1e-12);
    assert!((rows[0].metrics["tc"].0 - tc).abs() < 1e-9);

    // Two episodes ran in parallel, each on its own prefix: both finished
    // with their own, different task's numbers and no rejected messages.
    assert!(
        ok.iter()
            .all(|r| r.tr > 0.0 && r.commands > 0 && r.rejected_messages == 0),
        "{ok:#?}"
    );
    assert_ne!(ok[0].task, ok[1].task);
}
