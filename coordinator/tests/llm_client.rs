//! The LLM reasoner against the scripted mock server: parsing, repair,
//! fallback, retries, token accounting. No LLM needed.

mod llm_common;

use coordinator::llm::{LlmConfig, MockLlmServer, Reply, StructuredOutput};
use coordinator::reasoner::{Reasoner, ReasonerError, Usage};
use llm_common::*;
use shared_types::RobotId;
use std::time::{Duration, Instant};

fn usage(p: u64, c: u64, cached: u64) -> Usage {
    Usage {
        prompt_tokens: p,
        completion_tokens: c,
        cached_prompt_tokens: cached,
        estimated: false,
    }
}

async fn mock() -> MockLlmServer {
    match MockLlmServer::start().await {
        Ok(m) => m,
        Err(e) => panic!("mock: {e}"),
    }
}

#[tokio::test]
async fn valid_chains_first_try() {
    let m = mock().await;
    m.push(Reply::Json(valid_construction(), usage(120, 40, 100)));
    let r = reasoner(config(&m.base_url()));
    assert_eq!(r.name(), "llm:mock-model");
    let ans = r.call(construct(7)).await.expect("answer");
    assert_eq!(ans.proposals.len(), 2);
    assert_eq!(ans.proposals[0].robot, RobotId(0));
    assert_eq!(
        ans.proposals[0].action_texts(),
        vec!["[gograb] <apple> (23)", "[goput] <dinnertable> (7)"]
    );
    assert_eq!(
        ans.proposals[1].action_texts(),
        vec!["[goexplore] <livingroom> (1)", "replan"]
    );
    assert_eq!(ans.proposals[0].intention, "put the apple on the table");
    assert!(ans.reason.contains("apple"));
    assert_eq!(ans.notes.calls, 1);
    assert!(ans.notes.json_valid && !ans.notes.repaired && !ans.notes.fell_back);
    assert_eq!(ans.notes.retries, 0);
    assert_eq!(ans.usage, usage(120, 40, 100));
    assert_eq!(ans.usage, m.reported_usage());

    // The wire request: OpenAI format, json_schema, request id header, no auth.
    let reqs = m.requests();
    assert_eq!(reqs.len(), 1);
    assert_eq!(reqs[0].method, "POST");
    assert_eq!(reqs[0].path, "/v1/chat/completions");
    assert_eq!(reqs[0].request_id(), Some(7));
    assert!(reqs[0].header("authorization").is_none());
    let body = reqs[0].json();
    assert_eq!(body["model"], "mock-model");
    assert_eq!(body["temperature"], 0.0);
    assert_eq!(body["messages"][0]["role"], "system");
    assert_eq!(body["messages"][1]["role"], "user");
    assert_eq!(body["response_format"]["type"], "json_schema");
    assert_eq!(
        body["response_format"]["json_schema"]["name"],
        "elhplan_construction"
    );
    assert_eq!(body["response_format"]["json_schema"]["strict"], true);
}

#[tokio::test]
async fn prose_around_json_and_code_fences() {
    let m = mock().await;
    m.push(Reply::Text(format!(
        "Let me think step by step. Robot 0 is near the apple.\n{}\nThat is my plan.",
        valid_construction()
    )));
    m.push(Reply::Text(format!(
        "Here is the assignment:\n```json\n{}\n```\n",
        valid_construction()
    )));
    let r = reasoner(config(&m.base_url()));
    for id in 0..2 {
        let ans = r.call(construct(id)).await.expect("answer");
        assert_eq!(ans.proposals.len(), 2);
        assert!(
            ans.notes.json_valid && !ans.notes.repaired,
            "{:?}",
            ans.notes
        );
    }
    assert_eq!(m.requests().len(), 2);
}

#[tokio::test]
async fn malformed_json_is_repaired() {
    let m = mock().await;
    m.push(Reply::Malformed);
    m.push(Reply::Json(valid_construction(), usage(300, 50, 0)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    assert_eq!(ans.proposals.len(), 2);
    assert!(!ans.notes.json_valid && ans.notes.repaired && !ans.notes.fell_back);
    assert_eq!(ans.notes.calls, 2);
    assert_eq!(ans.usage, m.reported_usage());
    // The repair call quotes the answer and the error.
    let msgs = m.requests()[1].messages();
    assert_eq!(msgs.len(), 4);
    assert_eq!(msgs[2].0, "assistant");
    assert!(msgs[2].1.contains("robot_id_task_pairs"));
    assert_eq!(msgs[3].0, "user");
    assert!(msgs[3].1.contains("does not parse"), "{}", msgs[3].1);
}

#[tokio::test]
async fn malformed_twice_falls_back() {
    let m = mock().await;
    m.push_all([Reply::Malformed, Reply::Malformed]);
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("fallback answer");
    assert!(ans.notes.fell_back && ans.notes.repaired && !ans.notes.json_valid);
    assert_eq!(ans.notes.calls, 2);
    assert_eq!(ans.proposals.len(), 2);
    assert_eq!(ans.proposals[0].action_texts(), vec!["[wait]"]);
    // Only what the LLM reported; the fallback's estimate is not added.
    assert_eq!(ans.usage, m.reported_usage());
    assert!(!ans.usage.estimated);
    assert_eq!(m.requests().len(), 2);
}

#[tokio::test]
async fn no_fallback_gives_unusable() {
    let m = mock().await;
    m.push_all([Reply::Malformed, Reply::Malformed]);
    let cfg = LlmConfig {
        fallback: false,
        ..config(&m.base_url())
    };
    let r = reasoner(cfg);
    let err = r.call(construct(1)).await.expect_err("no answer");
    assert!(matches!(err, ReasonerError::Unusable(_)), "{err}");
}

#[tokio::test]
async fn hallucinated_ids_are_quoted_in_the_repair() {
    let m = mock().await;
    m.push(Reply::Json(hallucinated_construction(), usage(200, 30, 0)));
    m.push(Reply::Json(valid_construction(), usage(260, 40, 150)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(3)).await.expect("answer");
    assert!(ans.notes.json_valid, "right shape, wrong actions");
    assert!(ans.notes.repaired && !ans.notes.fell_back);
    assert_eq!(ans.usage, usage(460, 70, 150));
    assert_eq!(ans.usage, m.reported_usage());
    let repair = &m.requests()[1].messages()[3].1;
    assert!(repair.contains("unknown id 99"), "{repair}");
    assert!(repair.contains("teleport"), "{repair}");
    assert!(repair.contains("robot 0, action 0"), "{repair}");
}

#[tokio::test]
async fn robot_not_asked_is_a_shape_error() {
    let m = mock().await;
    let wrong = serde_json::json!({"reason": "", "robot_id_task_pairs": [
        {"robot_id": "robot_5", "intention": "", "action_chain": ["[wait]"]}
    ]})
    .to_string();
    m.push(Reply::Json(wrong, usage(1, 1, 0)));
    m.push(Reply::Json(valid_construction(), usage(1, 1, 0)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(3)).await.expect("answer");
    assert!(!ans.notes.json_valid && ans.notes.repaired);
    let repair = &m.requests()[1].messages()[3].1;
    assert!(
        repair.contains("not one of the robots asked about"),
        "{repair}"
    );
}

#[tokio::test]
async fn finish_reason_length_is_a_failed_answer() {
    let m = mock().await;
    m.push(Reply::Truncated("{\"reason\": \"I will first".into()));
    m.push(Reply::Json(valid_construction(), usage(10, 10, 0)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    assert!(ans.notes.repaired && !ans.notes.json_valid);
    assert!(
        m.requests()[1].messages()[3]
            .1
            .contains("finish_reason = length")
    );
    assert_eq!(ans.usage, m.reported_usage());
}

#[tokio::test]
async fn a_slow_answer_times_out_and_is_retried() {
    let m = mock().await;
    m.push(Reply::Delay(
        Duration::from_secs(3),
        Box::new(Reply::Json(valid_construction(), usage(999, 999, 0))),
    ));
    m.push(Reply::Json(valid_construction(), usage(100, 20, 0)));
    let cfg = LlmConfig {
        timeout_ms: 300,
        ..config(&m.base_url())
    };
    let r = reasoner(cfg);
    let t0 = Instant::now();
    let ans = r.call(construct(1)).await.expect("answer");
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    assert_eq!(ans.notes.retries, 1);
    assert_eq!(ans.notes.calls, 2);
    assert!(ans.notes.json_valid && !ans.notes.fell_back);
    // The timed-out answer was never received: neither side counts it.
    assert_eq!(ans.usage, usage(100, 20, 0));
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(m.reported_usage(), usage(100, 20, 0));
    assert!(ans.latency >= Duration::from_millis(300));
}

#[tokio::test]
async fn retry_after_is_honoured_on_429() {
    let m = mock().await;
    m.push(Reply::Status(429, Some(1)));
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    let r = reasoner(config(&m.base_url()));
    let t0 = Instant::now();
    let ans = r.call(construct(1)).await.expect("answer");
    let dt = t0.elapsed();
    assert!(dt >= Duration::from_millis(950), "waited only {dt:?}");
    assert!(dt < Duration::from_secs(3), "{dt:?}");
    assert_eq!(ans.notes.retries, 1);
    assert_eq!(ans.notes.calls, 2);
}

#[tokio::test]
async fn server_error_is_retried_then_succeeds() {
    let m = mock().await;
    m.push_all([Reply::Status(500, None), Reply::Status(503, None)]);
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    assert_eq!(ans.notes.retries, 2);
    assert_eq!(ans.notes.calls, 3);
    assert!(!ans.notes.fell_back && ans.notes.json_valid);
    assert_eq!(ans.usage, usage(5, 5, 0));
}

#[tokio::test]
async fn dropped_connection_is_retried() {
    let m = mock().await;
    m.push(Reply::Drop);
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    assert_eq!(ans.notes.retries, 1);
    assert_eq!(ans.notes.calls, 2);
    assert_eq!(m.requests().len(), 2);
}

#[tokio::test]
async fn retries_are_bounded_then_fallback() {
    let m = mock().await;
    m.push_all((0..4).map(|_| Reply::Status(500, None)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("fallback answer");
    assert!(ans.notes.fell_back && !ans.notes.repaired);
    assert_eq!(ans.notes.calls, 4);
    assert_eq!(ans.notes.retries, 3);
    assert_eq!(ans.usage, Usage::default());
    assert_eq!(m.requests().len(), 4);
}

#[tokio::test]
async fn client_errors_are_not_retried() {
    let m = mock().await;
    m.push(Reply::Status(401, None));
    let r = reasoner(config(&m.base_url()));
    let err = r.call(construct(1)).await.expect_err("config error");
    assert!(matches!(err, ReasonerError::Config(_)), "{err}");
    assert_eq!(m.requests().len(), 1);

    // A 400 that is not about response_format: no retry, fallback.
    m.push(Reply::Body(
        400,
        "{\"error\":\"context length exceeded\"}".into(),
    ));
    let ans = r.call(construct(2)).await.expect("fallback");
    assert!(ans.notes.fell_back);
    assert_eq!(ans.notes.calls, 1);
    assert_eq!(m.requests().len(), 2);
}

#[tokio::test]
async fn response_format_rejection_downgrades_once_for_good() {
    let m = mock().await;
    let refusal = "{\"error\":{\"message\":\"Invalid parameter: 'response_format' of type 'json_schema' is not supported\"}}";
    // The constrained schema is refused, then the static one: json_object.
    m.push(Reply::Body(400, refusal.into()));
    m.push(Reply::Body(400, refusal.into()));
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    assert_eq!(ans.notes.calls, 3);
    assert_eq!(ans.notes.retries, 0);
    assert_eq!(r.client().structured_output(), StructuredOutput::JsonObject);
    assert!(!r.client().constrains());
    let reqs = m.requests();
    let schema = |i: usize| reqs[i].json()["response_format"]["json_schema"]["schema"].clone();
    assert_eq!(reqs[0].json()["response_format"]["type"], "json_schema");
    assert!(schema(0)["$defs"].is_object(), "constrained first");
    assert_eq!(reqs[1].json()["response_format"]["type"], "json_schema");
    assert!(schema(1).get("$defs").is_none(), "then the static schema");
    assert_eq!(reqs[2].json()["response_format"]["type"], "json_object");
    r.call(construct(2)).await.expect("answer");
    assert_eq!(
        m.requests()[3].json()["response_format"]["type"],
        "json_object"
    );
}

#[tokio::test]
async fn tokens_sum_over_every_call_of_a_request() {
    let m = mock().await;
    // 500 (no usage), then a hallucinated answer, then a valid repair.
    m.push(Reply::Status(500, None));
    m.push(Reply::Json(
        hallucinated_construction(),
        usage(1000, 100, 0),
    ));
    m.push(Reply::Json(valid_construction(), usage(1300, 120, 1000)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    assert_eq!(ans.notes.calls, 3);
    assert_eq!(ans.notes.retries, 1);
    assert_eq!(ans.usage, usage(2300, 220, 1000));
    assert_eq!(ans.usage, m.reported_usage());
    assert_eq!(ans.usage.total(), 2520);
}

#[tokio::test]
async fn extras_and_auth_go_on_the_wire() {
    let m = mock().await;
    m.push(Reply::Json(valid_construction(), usage(1, 1, 0)));
    let cfg = LlmConfig {
        api_key: Some("sk-test-wire".into()),
        cache_prompt: Some(false),
        seed: Some(42),
        max_tokens: Some(256),
        structured_output: StructuredOutput::None,
        ..config(&m.base_url())
    };
    let r = reasoner(cfg);
    r.call(construct(1)).await.expect("answer");
    let req = &m.requests()[0];
    assert_eq!(req.header("authorization"), Some("Bearer sk-test-wire"));
    let body = req.json();
    assert_eq!(body["cache_prompt"], false);
    assert_eq!(body["seed"], 42);
    assert_eq!(body["max_tokens"], 256);
    assert!(body.get("response_format").is_none());
}

#[tokio::test]
async fn concurrency_is_limited() {
    let m = mock().await;
    for _ in 0..2 {
        m.push(Reply::Delay(
            Duration::from_millis(300),
            Box::new(Reply::Json(valid_construction(), usage(1, 1, 0))),
        ));
    }
    let cfg = LlmConfig {
        max_concurrency: 1,
        ..config(&m.base_url())
    };
    let r = reasoner(cfg);
    let t0 = Instant::now();
    let (a, b) = tokio::join!(r.call(construct(1)), r.call(construct(2)));
    a.expect("a");
    b.expect("b");
    assert!(
        t0.elapsed() >= Duration::from_millis(600),
        "{:?}",
        t0.elapsed()
    );
}

#[tokio::test]
async fn dropping_or_cancelling_stops_the_request() {
    let m = mock().await;
    let slow = || {
        Reply::Delay(
            Duration::from_secs(2),
            Box::new(Reply::Json(valid_construction(), usage(7, 7, 0))),
        )
    };
    m.push_all([slow(), slow()]);
    let r = reasoner(config(&m.base_url()));
    // Dropped: abort the task polling the future.
    let task = tokio::spawn(r.call(construct(1)));
    tokio::time::sleep(Duration::from_millis(200)).await;
    task.abort();
    // Cancelled through a watch channel.
    let (tx, rx) = tokio::sync::watch::channel(false);
    let fut = r.call_cancellable(construct(2), rx);
    let t0 = Instant::now();
    let canceller = tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(200)).await;
        let _ = tx.send(true);
    });
    let err = fut.await.expect_err("cancelled");
    assert!(matches!(err, ReasonerError::Cancelled));
    assert!(t0.elapsed() < Duration::from_secs(1));
    canceller.await.expect("canceller");
    // The mock saw both clients hang up and sent nothing.
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(m.requests().len(), 2);
    assert_eq!(m.completions_sent(), 0);
    assert_eq!(m.reported_usage(), Usage::default());
}

#[test]
fn api_key_never_in_debug_or_serialized() {
    let cfg = LlmConfig {
        api_key: Some("sk-very-secret-123".into()),
        ..LlmConfig::for_server("http://x/v1", "m")
    };
    let dbg = format!("{cfg:?} {cfg:#?}");
    assert!(!dbg.contains("sk-very-secret"), "{dbg}");
    assert!(dbg.contains("<set>"));
    let json = serde_json::to_string(&cfg).expect("serialize");
    assert!(!json.contains("sk-very-secret"), "{json}");
    assert!(!json.contains("api-key"), "{json}");
}

#[test]
fn config_is_kebab_case_with_defaults() {
    let cfg: LlmConfig = serde_json::from_str(
        r#"{"base-url": "http://h:1/v1", "model": "m", "max-retries": 5,
            "structured-output": "json-object", "cache-prompt": false, "api-key": "k"}"#,
    )
    .expect("parse");
    assert_eq!(cfg.base_url, "http://h:1/v1");
    assert_eq!(cfg.max_retries, 5);
    assert_eq!(cfg.structured_output, StructuredOutput::JsonObject);
    assert_eq!(cfg.cache_prompt, Some(false));
    assert_eq!(cfg.api_key.as_deref(), Some("k"));
    assert_eq!(cfg.temperature, 0.0);
    assert_eq!(cfg.max_repairs, 1);
    assert_eq!(cfg.chat_url(), "http://h:1/v1/chat/completions");
    let back = serde_json::to_value(&cfg).expect("serialize");
    assert_eq!(back["structured-output"], "json-object");
    assert_eq!(back["timeout-ms"], 60_000);
}

#[tokio::test]
async fn retry_after_as_an_http_date_is_honoured() {
    let m = mock().await;
    let at = std::time::SystemTime::now() + Duration::from_secs(2);
    m.push(Reply::BodyWith(
        429,
        vec![("Retry-After".into(), httpdate::fmt_http_date(at))],
        r#"{"error":{"message":"slow down"}}"#.into(),
    ));
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    let r = reasoner(config(&m.base_url()));
    let t0 = Instant::now();
    let ans = r.call(construct(1)).await.expect("answer");
    let dt = t0.elapsed();
    // whole seconds on the wire: between 1 and 2 s from now
    assert!(dt >= Duration::from_millis(900), "waited only {dt:?}");
    assert!(dt < Duration::from_secs(4), "{dt:?}");
    assert_eq!(ans.notes.retries, 1);
}

#[tokio::test]
async fn a_server_that_wants_max_completion_tokens_gets_it() {
    let m = mock().await;
    m.push(Reply::Body(
        400,
        r#"{"error":{"message":"Unsupported parameter: 'max_tokens' is not supported with this model. Use 'max_completion_tokens' instead.","type":"invalid_request_error"}}"#.into(),
    ));
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    let r = reasoner(config(&m.base_url()));
    let ans = r.call(construct(1)).await.expect("answer");
    assert!(ans.notes.json_valid && !ans.notes.fell_back);
    let _ = r.call(construct(2)).await.expect("answer");
    let reqs = m.requests();
    assert_eq!(reqs.len(), 3);
    assert!(reqs[0].json().get("max_tokens").is_some());
    for q in &reqs[1..] {
        let b = q.json();
        assert!(b.get("max_tokens").is_none(), "{b}");
        assert_eq!(b["max_completion_tokens"], 1024);
    }
}

#[tokio::test]
async fn max_completion_tokens_can_be_chosen_up_front() {
    let m = mock().await;
    m.push(Reply::Json(valid_construction(), usage(5, 5, 0)));
    let cfg = LlmConfig {
        max_tokens_field: coordinator::llm::config::MaxTokensField::MaxCompletionTokens,
        ..config(&m.base_url())
    };
    let _ = reasoner(cfg).call(construct(1)).await.expect("answer");
    let b = m.requests()[0].json();
    assert_eq!(b["max_completion_tokens"], 1024);
    assert!(b.get("max_tokens").is_none());
}

/// With no model asked for (no flag, file key or env), requests name the
/// one model the server serves, and so do the results; an asked model is
/// sent as asked.
#[tokio::test]
async fn with_no_model_asked_requests_name_the_one_the_server_serves() {
    let m = mock().await;
    m.push_all([
        Reply::Json(valid_construction(), usage(1, 1, 0)),
        Reply::Json(valid_construction(), usage(1, 1, 0)),
    ]);
    let posts = |m: &MockLlmServer| -> Vec<String> {
        m.requests()
            .into_iter()
            .filter(|q| q.method == "POST")
            .map(|q| q.json()["model"].as_str().unwrap_or_default().to_string())
            .collect()
    };
    let cfg = LlmConfig {
        model: coordinator::llm::config::DEFAULT_MODEL.into(),
        model_asked: false,
        ..config(&m.base_url())
    };
    let r = reasoner(cfg);
    r.prepare().await;
    assert_eq!(r.name(), "llm:mock");
    r.call(construct(1)).await.expect("answer");
    assert_eq!(posts(&m), ["mock"]);
    let asked = reasoner(config(&m.base_url()));
    asked.prepare().await;
    assert_eq!(asked.name(), "llm:mock-model");
    asked.call(construct(2)).await.expect("answer");
    assert_eq!(posts(&m), ["mock", "mock-model"]);
}
