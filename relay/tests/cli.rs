//! `elhplan-zenoh` refuses bad settings at once, naming what is wrong in
//! the user's terms (the flag, the variable, the file), before it opens a
//! link or touches the bus.

use std::process::Command;
use std::time::{Duration, Instant};

fn refusal(args: &[&str], env: &[(&str, &str)]) -> String {
    let start = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_elhplan-zenoh"))
        .args(args)
        .envs(env.iter().copied())
        .output()
        .expect("run elhplan-zenoh");
    assert!(!out.status.success(), "{args:?} was accepted");
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{args:?} took {:?}",
        start.elapsed()
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

const BASE: &[&str] = &[
    "--run-id",
    "cli1",
    "--side",
    "robots",
    "--listen",
    "quic/127.0.0.1:1",
];

#[test]
fn bad_settings_are_refused_in_the_users_words() {
    let e = refusal(BASE, &[]);
    assert!(
        e.contains("--tls-ca") && e.contains("--insecure-tcp"),
        "{e}"
    );
    let mut a = BASE.to_vec();
    a.extend([
        "--tls-ca",
        "/nonexistent/ca.pem",
        "--tls-cert",
        "/x.pem",
        "--tls-key",
        "/x.key",
    ]);
    let e = refusal(&a, &[]);
    assert!(
        e.contains("--tls-ca") && e.contains("/nonexistent/ca.pem"),
        "{e}"
    );
    let e = refusal(
        &[
            "--run-id",
            "cli1",
            "--side",
            "robots",
            "--insecure-tcp",
            "--listen",
            "quic/127.0.0.1:1",
        ],
        &[],
    );
    assert!(e.contains("quic/127.0.0.1:1"), "{e}");
    let e = refusal(
        &[
            "--run-id",
            "cli1",
            "--side",
            "planner",
            "--insecure-tcp",
            "--connect",
            "tcp/127.0.0.1:1",
            "--robots",
            "0-99",
        ],
        &[],
    );
    assert!(e.contains("--robots") && e.contains("99"), "{e}");
    let e = refusal(
        &[
            "--run-id",
            "cli1",
            "--side",
            "planner",
            "--insecure-tcp",
            "--connect",
            "tcp/127.0.0.1:1",
        ],
        &[("ELHPLAN_BUS_DOMAIN", "Host.A")],
    );
    assert!(
        e.contains("ELHPLAN_BUS_DOMAIN") && e.contains("Host.A"),
        "{e}"
    );
    let e = refusal(
        &[
            "--run-id",
            "Bad_Id",
            "--side",
            "planner",
            "--insecure-tcp",
            "--connect",
            "tcp/127.0.0.1:1",
        ],
        &[],
    );
    assert!(e.contains("Bad_Id"), "{e}");
}
