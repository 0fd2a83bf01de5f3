//! Constrained decoding against the mock server: the request's schema lists
//! A(ŝ_t) per robot; a server that ignores the schema and answers outside
//! the enum is still caught by validation (repair); a server that refuses
//! the large schema gets the static one; `constrained = false` never sends it.

mod llm_common;

use coordinator::llm::{MockLlmServer, Reply};
use coordinator::reasoner::{Reasoner, Usage};
use coordinator::space::action_space;
use llm_common::*;
use shared_types::RobotId;

fn usage() -> Usage {
    Usage {
        prompt_tokens: 10,
        completion_tokens: 5,
        cached_prompt_tokens: 0,
        estimated: false,
    }
}

async fn mock() -> MockLlmServer {
    match MockLlmServer::start().await {
        Ok(m) => m,
        Err(e) => panic!("mock: {e}"),
    }
}

fn sent_schema(m: &MockLlmServer, i: usize) -> serde_json::Value {
    m.requests()[i].json()["response_format"]["json_schema"]["schema"].clone()
}

#[tokio::test]
async fn an_answer_outside_the_enum_is_still_caught_by_validation() {
    let m = mock().await;
    m.push(Reply::Json(hallucinated_construction(), usage()));
    m.push(Reply::Json(valid_construction(), usage()));
    let r = reasoner(config(&m.base_url()));
    let req = construct(3);
    let state = req.state.clone();
    let ans = r.call(req).await.expect("answer");
    // The schema offered robot 0 exactly its A(ŝ_t) (+ replan) first...
    let schema = sent_schema(&m, 0);
    let branches = schema["properties"]["robot_id_task_pairs"]["items"]["anyOf"]
        .as_array()
        .expect("one branch per robot")
        .clone();
    assert_eq!(branches.len(), 2);
    let first: Vec<String> = branches[0]["properties"]["action_chain"]["anyOf"][0]["prefixItems"]
        [0]["enum"]
        .as_array()
        .expect("enum")
        .iter()
        .map(|v| v.as_str().unwrap_or_default().to_string())
        .collect();
    let mut expected: Vec<String> = action_space(&state, RobotId(0))
        .iter()
        .map(ToString::to_string)
        .collect();
    expected.push("replan".into());
    assert_eq!(first, expected);
    assert!(!first.contains(&"[gograb] <apple> (99)".to_string()));
    // ...the mock ignored it, and the answer was repaired, not taken.
    assert!(ans.notes.json_valid, "right shape, wrong actions");
    assert!(ans.notes.repaired && !ans.notes.fell_back);
    assert_eq!(ans.notes.calls, 2);
    assert_eq!(
        ans.proposals[0].action_texts(),
        vec!["[gograb] <apple> (23)", "[goput] <dinnertable> (7)"]
    );
    // The repair call is constrained too; the system prompt is unchanged.
    assert!(sent_schema(&m, 1)["$defs"]["later_action"]["enum"].is_array());
    assert_eq!(m.requests()[0].messages()[0], m.requests()[1].messages()[0]);
}

#[tokio::test]
async fn a_refused_constrained_schema_falls_back_to_the_static_one() {
    let m = mock().await;
    m.push(Reply::Body(
        400,
        "{\"error\":{\"message\":\"failed to parse grammar: too many rules\"}}".into(),
    ));
    m.push(Reply::Json(valid_construction(), usage()));
    m.push(Reply::Json(valid_construction(), usage()));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    assert!(ans.notes.json_valid && !ans.notes.fell_back);
    assert_eq!(ans.notes.calls, 2);
    assert!(sent_schema(&m, 0).get("$defs").is_some());
    assert_eq!(
        sent_schema(&m, 1),
        coordinator::prompt::schema(coordinator::reasoner::Stage::Construction)
    );
    assert!(!r.client().constrains());
    // From then on, the static schema at once; json_schema mode is kept.
    r.call(construct(2)).await.expect("answer");
    assert_eq!(m.requests().len(), 3);
    assert!(sent_schema(&m, 2).get("$defs").is_none());
    assert_eq!(
        r.client().structured_output(),
        coordinator::llm::StructuredOutput::JsonSchema
    );
}

#[tokio::test]
async fn constrained_off_sends_the_static_schema() {
    let m = mock().await;
    m.push(Reply::Json(valid_construction(), usage()));
    let mut cfg = config(&m.base_url());
    cfg.constrained = false;
    let r = reasoner(cfg);
    r.call(construct(1)).await.expect("answer");
    assert_eq!(
        sent_schema(&m, 0),
        coordinator::prompt::schema(coordinator::reasoner::Stage::Construction)
    );
}
