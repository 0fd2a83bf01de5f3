//! An episode with the LLM reasoner against the scripted mock server:
//! faults on the way are survived, and the tokens in the results are
//! exactly what the server reported in `usage`.
#![allow(clippy::unwrap_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::llm::{CoreCodec, LlmConfig, LlmReasoner, MockLlmServer, Reply, RequestTap};
use coordinator::planner::PlannerMode;
use coordinator::prompt::CaseLibrary;
use coordinator::reasoner::{Reasoner, Stage};
use elhplan_tests::{binaries, scratch, spec};
use harness::episode::run_episode;
use shared_types::task::Suite;
use std::sync::Arc;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn llm_episode_against_the_mock_survives_faults_and_counts_real_tokens() {
    let tap = RequestTap::default();
    let heuristic: Arc<dyn Reasoner> = Arc::new(HeuristicReasoner::new());
    let mock = MockLlmServer::smart(tap.clone(), heuristic.clone())
        .await
        .unwrap();
    // Faults first, then the smart mode answers like the heuristic would.
    mock.push_all([
        Reply::Malformed,
        Reply::Status(429, Some(1)),
        Reply::Status(500, None),
        Reply::Drop,
        Reply::Text("Sure! Here is the plan:\n```json\n{\"oops\": true}\n```".into()),
        Reply::Delay(Duration::from_secs(5), Box::new(Reply::Malformed)),
    ]);
    let mut cfg = LlmConfig::for_server(mock.base_url(), "mock-model");
    cfg.timeout_ms = 2_000;
    cfg.backoff_base_ms = 20;
    cfg.backoff_cap_ms = 200;
    cfg.api_key = Some("sk-test-secret".into());
    let codec = Arc::new(CoreCodec::new(Arc::new(CaseLibrary::load())));
    let llm = LlmReasoner::new(cfg, codec, Some(heuristic))
        .unwrap()
        .with_tap(tap);

    let out = scratch("llm-episode");
    let r = run_episode(
        &spec(Suite::Household, 0, 2, PlannerMode::Elhplan, &out),
        &binaries(),
        Arc::new(llm),
        None,
    )
    .await;
    assert!(r.error.is_none(), "{:?}", r.error);
    assert!(r.finished, "TR {} SS {}", r.tr, r.ss);
    // configured `mock-model`, answered (and listed) by the server as
    // `mock`: results name what answered, as the provenance does
    assert_eq!(r.reasoner, "llm:mock");
    // Real numbers from the server, summed over every HTTP call.
    let reported = mock.reported_usage();
    assert!(
        !r.tc.estimated,
        "tokens must come from usage, not the tokenizer"
    );
    assert_eq!(r.tc.prompt, reported.prompt_tokens);
    assert_eq!(r.tc.completion, reported.completion_tokens);
    assert!(r.metrics.stages.contains_key(&Stage::Construction));
    assert!(r.calls > 0);
    // The key never reaches results.
    let json = std::fs::read_to_string(out.join("metrics.json")).unwrap_or_default();
    assert!(!json.contains("sk-test-secret"));
    assert!(
        !serde_json::to_string(&r)
            .unwrap()
            .contains("sk-test-secret")
    );
}
