//! LLM failures are loud and bounded, one test per failure class against
//! the mock server: a refused configuration (401, 404) fails fast naming
//! the URL and model unless the heuristic fallback is asked for; a hung
//! server costs at most the request deadline; consecutive failures open the
//! circuit; a huge body is never read whole; a repair quotes only the
//! errors and a bounded excerpt.

mod llm_common;

use coordinator::llm::{LlmConfig, MockLlmServer, REPAIR_EXCERPT_CHARS, Reply};
use coordinator::reasoner::{Reasoner, ReasonerError};
use llm_common::*;
use std::time::{Duration, Instant};

async fn mock() -> MockLlmServer {
    match MockLlmServer::start().await {
        Ok(m) => m,
        Err(e) => panic!("mock: {e}"),
    }
}

#[tokio::test]
async fn refused_configuration_fails_fast_naming_url_and_model() {
    for status in [401u16, 404] {
        let m = mock().await;
        m.push(Reply::Status(status, None));
        let r = reasoner(config(&m.base_url()));
        let t0 = Instant::now();
        let err = r.call(construct(1)).await.expect_err("config error");
        assert!(t0.elapsed() < Duration::from_secs(1), "{status}: slow");
        let ReasonerError::Config(msg) = &err else {
            panic!("{status}: {err}")
        };
        assert!(msg.contains(&status.to_string()), "{msg}");
        assert!(
            msg.contains(&format!("{}/chat/completions", m.base_url())),
            "{msg}"
        );
        assert!(msg.contains("mock-model"), "{msg}");
        assert!(msg.contains("--llm-fallback heuristic"), "{msg}");
        assert_eq!(m.requests().len(), 1, "{status}: not retried");
    }
}

#[tokio::test]
async fn refused_configuration_falls_back_when_asked() {
    let m = mock().await;
    m.push(Reply::Status(401, None));
    let cfg = LlmConfig {
        fallback_on_config_error: true,
        ..config(&m.base_url())
    };
    let ans = reasoner(cfg).call(construct(1)).await.expect("fallback");
    assert!(
        ans.notes.fell_back && !ans.notes.json_valid,
        "{:?}",
        ans.notes
    );
    assert!(ans.reason.contains("401"), "{}", ans.reason);
}

#[tokio::test]
async fn a_hung_server_costs_at_most_the_request_deadline() {
    let m = mock().await;
    m.push_all((0..8).map(|_| Reply::Delay(Duration::from_secs(30), Box::new(Reply::Malformed))));
    let cfg = LlmConfig {
        timeout_ms: 300,
        max_retries: 5,
        deadline_ms: 700,
        ..config(&m.base_url())
    };
    let t0 = Instant::now();
    let ans = reasoner(cfg).call(construct(1)).await.expect("fallback");
    let took = t0.elapsed();
    assert!(ans.notes.fell_back, "{:?}", ans.notes);
    assert!(took < Duration::from_millis(1500), "{took:?}");
    assert!(ans.reason.contains("deadline"), "{}", ans.reason);
}

/// A server that accepts connections and never answers anything (a
/// stopped process, a wedged proxy): with the default settings the request
/// falls back after the liveness probe, about 5 s, not the 90 s deadline,
/// and the third such request opens the circuit.
#[tokio::test]
async fn a_server_that_never_answers_falls_back_within_five_seconds() {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move {
        let mut held = Vec::new();
        while let Ok((stream, _)) = listener.accept().await {
            held.push(stream); // read nothing, answer nothing
        }
    });
    let cfg = LlmConfig {
        timeout_ms: LlmConfig::default().timeout_ms,
        ..config(&format!("http://{addr}/v1"))
    };
    assert_eq!(cfg.deadline_ms, 90_000);
    let r = reasoner(cfg);
    let t0 = Instant::now();
    let ans = r.call(construct(1)).await.expect("fallback");
    let took = t0.elapsed();
    assert!(ans.notes.fell_back, "{:?}", ans.notes);
    assert!(
        took >= Duration::from_secs(4) && took < Duration::from_millis(5_500),
        "{took:?}"
    );
    assert!(ans.reason.contains("hung"), "{}", ans.reason);
}

#[tokio::test]
async fn consecutive_failures_open_the_circuit() {
    let m = MockLlmServer::with_responder(|_| Reply::Status(503, None))
        .await
        .expect("mock");
    let cfg = LlmConfig {
        max_retries: 0,
        breaker_failures: 2,
        breaker_cooldown_ms: 60_000,
        ..config(&m.base_url())
    };
    let r = reasoner(cfg);
    for id in 1..=2 {
        assert!(
            r.call(construct(id))
                .await
                .expect("fallback")
                .notes
                .fell_back
        );
    }
    assert_eq!(m.requests().len(), 2);
    let t0 = Instant::now();
    let ans = r.call(construct(3)).await.expect("fallback");
    assert!(ans.notes.fell_back);
    assert!(ans.reason.contains("circuit open"), "{}", ans.reason);
    assert_eq!(m.requests().len(), 2, "the open circuit calls nobody");
    assert!(t0.elapsed() < Duration::from_millis(200));
}

#[tokio::test]
async fn a_refusal_with_a_huge_body_is_still_a_loud_refusal() {
    // a 401 whose error page is over 1 MiB fell back quietly ("too large")
    let m = mock().await;
    m.push(Reply::Body(401, "<html>denied</html>".repeat(80_000)));
    let cfg = LlmConfig {
        max_response_bytes: 64 * 1024,
        ..config(&m.base_url())
    };
    let err = reasoner(cfg)
        .call(construct(1))
        .await
        .expect_err("a refused configuration");
    let ReasonerError::Config(msg) = &err else {
        panic!("{err}")
    };
    assert!(msg.contains("401"), "{msg}");
    assert!(msg.len() < 4096, "the error quotes a snippet, not the page");
    assert_eq!(m.requests().len(), 1, "not retried");
}

#[tokio::test]
async fn a_huge_response_is_refused_not_read_whole() {
    let m = mock().await;
    m.push(Reply::Text("x".repeat(300_000)));
    let cfg = LlmConfig {
        max_response_bytes: 64 * 1024,
        ..config(&m.base_url())
    };
    let ans = reasoner(cfg).call(construct(1)).await.expect("fallback");
    assert!(ans.notes.fell_back, "{:?}", ans.notes);
    assert!(ans.reason.contains("larger than 65536"), "{}", ans.reason);
    assert_eq!(m.requests().len(), 1, "no repair of an unread answer");
}

#[tokio::test]
async fn a_repair_quotes_the_errors_and_a_bounded_excerpt() {
    let m = mock().await;
    // 100 kB of prose with no JSON in it, then a valid answer
    m.push(Reply::Text("no json here ".repeat(8_000)));
    m.push(Reply::Text(valid_construction()));
    let ans = reasoner(config(&m.base_url()))
        .call(construct(1))
        .await
        .expect("repaired");
    assert!(
        ans.notes.repaired && !ans.notes.fell_back,
        "{:?}",
        ans.notes
    );
    let reqs = m.requests();
    assert_eq!(reqs.len(), 2);
    let msgs = reqs[1].messages();
    let (role, quoted) = &msgs[msgs.len() - 2];
    assert_eq!(role, "assistant");
    assert!(
        quoted.chars().count() <= REPAIR_EXCERPT_CHARS + 10,
        "{} chars quoted",
        quoted.chars().count()
    );
    assert!(msgs[msgs.len() - 1].1.contains("cannot be used"));
    assert!(
        reqs[1].body.len() < reqs[0].body.len() + 2 * REPAIR_EXCERPT_CHARS + 2000,
        "the repair call quotes an excerpt, not the 100 kB answer"
    );
}
