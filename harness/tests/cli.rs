//! The `elhplan` binary as a user meets it: help, and bad values refused at
//! once with the flag's name. (Also makes `cargo test` build the binary the
//! end-to-end tests start.)
#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::{Duration, Instant};

fn elhplan(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_elhplan"))
        .args(args)
        .env("ELHPLAN_NO_BUILD", "1")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn help_lists_every_subcommand() {
    let (code, text) = elhplan(&["--help"]);
    assert_eq!(code, 0, "{text}");
    for sub in ["run", "bench", "coordinate", "estop", "clean"] {
        assert!(text.contains(sub), "{sub} missing from: {text}");
    }
}

#[test]
fn bad_values_are_refused_at_once_naming_the_flag() {
    for (args, flag) in [
        (&["bench", "--trials", "0"][..], "--trials"),
        (&["bench", "--robots", "17"][..], "--robots"),
        (&["bench", "--planner", "fast"][..], "--planner"),
        (&["bench", "--tasks", "5-2"][..], "--tasks"),
        (&["run", "--clock", "wallclock"][..], "--clock"),
        (&["run", "--suite", "kitchen"][..], "--suite"),
    ] {
        let t0 = Instant::now();
        let (code, text) = elhplan(args);
        assert_ne!(code, 0, "{args:?} accepted: {text}");
        assert!(text.contains(flag), "{args:?}: {text}");
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "{args:?} took {:?}",
            t0.elapsed()
        );
    }
}
