//! The mock server itself, and its smart mode: an LLM reasoner against a
//! mock that answers by asking the heuristic, for every request kind.

mod llm_common;

use coordinator::heuristic::HeuristicReasoner;
use coordinator::llm::{MockLlmServer, Reply, RequestTap};
use coordinator::reasoner::{Reasoner, ReasonerRequest, RequestKind, Stage};
use llm_common::*;
use shared_types::{Action, ActionChain, RobotId, SubGoal};
use std::sync::Arc;

fn with_kind(id: u64, kind: RequestKind) -> ReasonerRequest {
    ReasonerRequest {
        kind,
        ..construct(id)
    }
}

fn chain(actions: Vec<Action>) -> ActionChain {
    ActionChain::new("explore", SubGoal::default(), actions, 1)
}

#[tokio::test]
async fn smart_mode_answers_every_stage_like_the_heuristic() {
    let tap = RequestTap::default();
    let heuristic = Arc::new(HeuristicReasoner::new());
    let m = MockLlmServer::smart(tap.clone(), heuristic.clone())
        .await
        .expect("mock");
    let r = reasoner(config(&m.base_url())).with_tap(tap);
    let requests = vec![
        construct(1),
        with_kind(2, RequestKind::NextAction { robot: RobotId(1) }),
        with_kind(
            3,
            RequestKind::Insert {
                robot: RobotId(0),
                chain: chain(vec![Action::Replan]),
            },
        ),
        with_kind(
            4,
            RequestKind::Resolve {
                robots: [RobotId(0), RobotId(1)],
                chains: [chain(vec![Action::Wait]), chain(vec![Action::Wait])],
                conflict: "both grab the apple (23)".into(),
            },
        ),
    ];
    for req in requests {
        let want = heuristic.answer_now(&req);
        let got = r.call(req.clone()).await.expect("answer");
        assert!(
            got.notes.json_valid && !got.notes.repaired && !got.notes.fell_back,
            "{:?}: {:?}",
            req.kind.stage(),
            got.notes
        );
        assert_eq!(got.proposals.len(), want.proposals.len());
        for (g, w) in got.proposals.iter().zip(&want.proposals) {
            assert_eq!(g.robot, w.robot);
            if req.kind.stage() != Stage::Stepwise {
                // The stepwise shape has no intention field.
                assert_eq!(g.intention, w.intention);
            }
            // Typed on both sides.
            assert_eq!(g.actions, w.actions, "{:?}", req.kind.stage());
        }
        assert!(!got.usage.estimated);
    }
    assert_eq!(m.requests().len(), 4);
    // Tokens in results are the mock's.
    assert_eq!(m.completions_sent(), 4);
}

#[tokio::test]
async fn smart_mode_without_tap_is_an_error_then_fallback() {
    let m = MockLlmServer::smart(RequestTap::default(), Arc::new(HeuristicReasoner::new()))
        .await
        .expect("mock");
    let r = reasoner(config(&m.base_url())); // no tap: the mock cannot see the request
    let ans = r.call(construct(1)).await.expect("fallback");
    assert!(ans.notes.fell_back);
}

#[tokio::test]
async fn queue_first_then_responder_and_models_endpoint() {
    let m = MockLlmServer::with_responder(|req| {
        let n = req.messages().len();
        Reply::Json(
            valid_construction(),
            coordinator::reasoner::Usage {
                prompt_tokens: n as u64,
                ..Default::default()
            },
        )
    })
    .await
    .expect("mock");
    m.push(Reply::Malformed);
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    // Malformed from the queue, then the responder saw 4 messages (repair).
    assert!(ans.notes.repaired);
    assert_eq!(ans.usage.prompt_tokens, m.reported_usage().prompt_tokens);
    assert!(ans.usage.prompt_tokens >= 4);

    let body = reqwest::get(format!("{}/models", m.base_url()))
        .await
        .expect("get")
        .text()
        .await
        .expect("body");
    assert!(body.contains("mock"));
    assert_eq!(
        m.requests().last().map(|q| q.method.clone()),
        Some("GET".into())
    );
}
