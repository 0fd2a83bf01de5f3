//! An LLM server that refuses the configuration (HTTP 401) ends `elhplan
//! run` at once with a message naming the URL and model, instead of a
//! silent heuristic-only run; with `--llm-fallback heuristic` the episode
//! goes on, warns, and its results say the LLM never answered.
#![allow(clippy::unwrap_used)]

use coordinator::llm::{MockLlmServer, Reply};
use std::process::Command;
use std::time::{Duration, Instant};

fn elhplan(args: Vec<String>) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_elhplan"))
        .args(args)
        .env("ELHPLAN_NO_BUILD", "1")
        .env_remove("OPENAI_API_KEY")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_key_fails_fast_or_falls_back_when_asked() {
    let m = MockLlmServer::with_responder(|_| Reply::Status(401, None))
        .await
        .unwrap();
    let dir = std::env::temp_dir().join(format!("elh-llm401-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("out");
    let base = |extra: &[&str]| {
        let mut v: Vec<String> = [
            "run",
            "--suite",
            "household",
            "--index",
            "0",
            "--runner",
            "in-process",
            "--quiet",
            "--reasoner",
            "llm",
            "--llm-model",
            "no-such-model",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.extend(["--llm-base-url".into(), m.base_url()]);
        v.extend(["--out".into(), out.display().to_string()]);
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let t0 = Instant::now();
    let args = base(&[]);
    let (code, text) = tokio::task::spawn_blocking(move || elhplan(args))
        .await
        .unwrap();
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("401"), "{text}");
    assert!(text.contains("no-such-model"), "{text}");
    assert!(text.contains(&m.base_url()), "{text}");
    assert!(t0.elapsed() < Duration::from_secs(20), "{:?}", t0.elapsed());
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(r["failed"], true, "{r}");

    let args = base(&["--llm-fallback", "heuristic"]);
    let (code, text) = tokio::task::spawn_blocking(move || elhplan(args))
        .await
        .unwrap();
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("warning: the LLM never answered"), "{text}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(r["llm-never-answered"], true, "{r}");
    assert!(r["json-validity"].as_f64().unwrap() < 0.01, "{r}");
    std::fs::remove_dir_all(&dir).unwrap();
}
