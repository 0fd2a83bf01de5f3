//! The bridge's own errors, in the user's words and at once: a missing or
//! malformed brief file is named before anything joins the bus. (These tests
//! also make `cargo test --workspace` build the binary the no-simulator
//! end-to-end tests in `tests/` start.)

use std::process::Command;
use std::time::{Duration, Instant};

fn bridge(brief: &std::path::Path) -> (std::process::Output, Duration) {
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_elhplan-bridge"))
        .args([
            "--run-id",
            "cli-test",
            "--udp-listen",
            "127.0.0.1:0",
            "--brief",
        ])
        .arg(brief)
        .env("NO_COLOR", "1")
        .output()
        .expect("the bridge binary starts");
    (out, t0.elapsed())
}

#[test]
fn a_missing_brief_file_is_named() {
    let path = std::env::temp_dir().join("elhplan-bridge-cli-test/no-such-brief.json");
    let (out, took) = bridge(&path);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("no-such-brief.json"), "{err}");
    assert!(took < Duration::from_secs(5), "{took:?}");
}

#[test]
fn a_malformed_brief_is_refused_with_the_reason() {
    let dir = std::env::temp_dir().join(format!("elhplan-bridge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("brief.json");
    std::fs::write(&path, "{\"robots\": \"two\"}").expect("writes");
    let (out, _) = bridge(&path);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("parsing the brief"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
