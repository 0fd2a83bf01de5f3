//! Provenance and replay: an LLM episode against the mock server records
//! every exchange (`exchanges.jsonl`), names the model the server served,
//! and replayed from that recording with no server at all gives the same
//! lockstep episode; a recording that no longer matches the requests stops
//! the replay naming the exchange that differs.
#![allow(clippy::unwrap_used)]

use coordinator::exchange::{FILE_NAME, Line, Outcome, Replay};
use coordinator::heuristic::HeuristicReasoner;
use coordinator::llm::{CoreCodec, LlmConfig, LlmReasoner, MockLlmServer, Reply, RequestTap};
use coordinator::planner::PlannerMode;
use coordinator::prompt::CaseLibrary;
use coordinator::reasoner::Reasoner;
use elhplan_tests::{scratch, spec};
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
        r.stalled_frames,
        r.metrics.stages.clone(),
        r.answers.clone(),
        r.json_validity,
    )
}

fn lines(dir: &std::path::Path) -> Vec<Line> {
    std::fs::read_to_string(dir.join(FILE_NAME))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_llm_episode_replays_identically_without_a_server() {
    let tap = RequestTap::default();
    let heuristic: Arc<dyn Reasoner> = Arc::new(HeuristicReasoner::new());
    let mock = MockLlmServer::smart(tap.clone(), heuristic.clone())
        .await
        .unwrap();
    // A repair and a fallback on the way, so those are replayed too.
    mock.push_all([Reply::Malformed, Reply::Malformed, Reply::Malformed]);
    let mut cfg = LlmConfig::for_server(mock.base_url(), "configured-name");
    cfg.api_key = Some("sk-test-secret".into());
    let codec = Arc::new(CoreCodec::new(Arc::new(CaseLibrary::load())));
    let llm = LlmReasoner::new(cfg, codec, Some(heuristic))
        .unwrap()
        .with_tap(tap);

    let out = scratch("replay-record");
    let s = spec(Suite::Household, 0, 2, PlannerMode::Elhplan, &out);
    let recorded = Runner::InProcess.run(&s, Arc::new(llm), None).await;
    assert!(recorded.error.is_none(), "{:?}", recorded.error);
    assert!(recorded.finished);
    drop(mock);

    // Provenance: the served model beside the configured one, no secret.
    let p = recorded.provenance.clone().unwrap();
    assert_eq!(p.served_model.as_deref(), Some("mock"));
    assert_eq!(p.configured_model.as_deref(), Some("configured-name"));
    assert_eq!(p.prompts_hash, coordinator::provenance::prompts_hash());
    assert!(!p.commit.is_empty());
    assert_eq!(p.recording_error, None);
    assert!(
        !serde_json::to_string(&recorded)
            .unwrap()
            .contains("sk-test")
    );

    // The recording: a header, then one line per request, the first
    // answer malformed, repaired malformed, then the fallback.
    let recording = lines(&out);
    assert!(matches!(&recording[0], Line::Header(h) if h.reasoner == "llm:configured-name"));
    let exchanges: Vec<_> = recording
        .iter()
        .filter_map(|l| match l {
            Line::Exchange(e) => Some(e),
            Line::Header(_) => None,
        })
        .collect();
    assert_eq!(exchanges.len() as u64, recorded.calls);
    assert!(exchanges.iter().any(|e| e.outcome == Outcome::FellBack));
    let first = exchanges.iter().find(|e| e.seq == 0).unwrap();
    assert!(
        first.system.is_some(),
        "the first line of a stage has its system text"
    );
    let calls = first.transcript.as_ref().unwrap()["calls"]
        .as_array()
        .unwrap();
    assert_eq!(calls.len(), 2, "the malformed answer and its repair");
    assert!(
        exchanges
            .iter()
            .all(|e| e.served_model.as_deref() == Some("mock"))
    );
    assert!(
        !std::fs::read_to_string(out.join(FILE_NAME))
            .unwrap()
            .contains("sk-test")
    );

    // Replay, no server: the same episode.
    let replay = Arc::new(Replay::load(&out).unwrap());
    let again_dir = scratch("replay-again");
    let s2 = spec(Suite::Household, 0, 2, PlannerMode::Elhplan, &again_dir);
    let again = Runner::InProcess.run(&s2, replay.clone(), None).await;
    assert!(again.error.is_none(), "{:?}", again.error);
    assert_eq!(key(&again), key(&recorded));
    assert_eq!(
        replay.remaining(),
        0,
        "every recorded exchange was asked for"
    );
    assert_eq!(again.reasoner, "replay:llm:configured-name");
    let p2 = again.provenance.unwrap();
    assert_eq!(p2.served_model.as_deref(), Some("mock"));

    // A recording whose user message no longer matches: the replay stops
    // at that exchange and says where.
    let text = std::fs::read_to_string(out.join(FILE_NAME)).unwrap();
    let mut tampered = Vec::new();
    let mut done = false;
    for l in text.lines() {
        let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
        if !done && v["kind"] == "exchange" && v["seq"] == 0 {
            let user = v["user"]
                .as_str()
                .unwrap()
                .replacen('\n', "\nextra line\n", 1);
            v["user"] = user.into();
            v["user-hash"] = coordinator::provenance::fnv1a_hex(&["not this"]).into();
            done = true;
        }
        tampered.push(v.to_string());
    }
    let bad = scratch("replay-tampered");
    std::fs::write(bad.join(FILE_NAME), tampered.join("\n")).unwrap();
    let replay = Arc::new(Replay::load(&bad).unwrap());
    let s3 = spec(
        Suite::Household,
        0,
        2,
        PlannerMode::Elhplan,
        &scratch("replay-bad-out"),
    );
    let failed = Runner::InProcess.run(&s3, replay, None).await;
    let err = failed.error.unwrap_or_default();
    assert!(
        err.contains("exchange 0") && err.contains("differs at line"),
        "{err}"
    );
}
