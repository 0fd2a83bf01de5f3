//! `elhplan-ros2` refuses what it cannot serve before it touches the bus or
//! DDS: a lockstep run, a speed-up out of range, a site that fails its
//! check (naming the field). (This file is also what makes `cargo test
//! --workspace` build the binary the fleet tests in `tests/` start.)
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn provider(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_elhplan-ros2"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    (out.status.success(), text)
}

#[test]
fn a_lockstep_run_is_refused_with_the_reason() {
    let (ok, err) = provider(&[
        "--run-id",
        "clitest-1",
        "--site",
        "sites/example/site.json",
        "--clock",
        "lockstep",
    ]);
    assert!(!ok);
    assert!(err.contains("realtime only"), "{err}");
}

#[test]
fn a_speedup_out_of_range_is_refused() {
    for s in ["0", "-1", "1e6", "NaN"] {
        let flag = format!("--speedup={s}");
        let (ok, err) = provider(&[
            "--run-id",
            "clitest-2",
            "--site",
            "sites/example/site.json",
            &flag,
        ]);
        assert!(!ok, "--speedup {s} accepted");
        assert!(err.contains("--speedup"), "{s}: {err}");
    }
}

#[test]
fn a_bad_site_is_refused_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("elhplan-ros2-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../sites/example");
    for f in ["map.yaml", "map.pgm"] {
        std::fs::copy(format!("{example}/{f}"), dir.join(f)).unwrap();
    }
    let site = std::fs::read_to_string(format!("{example}/site.json")).unwrap();
    let bad = site.replace(
        "\"location\": \"table-1\"",
        "\"location\": \"no-such-table\"",
    );
    assert_ne!(bad, site);
    let path = dir.join("site.json");
    std::fs::write(&path, bad).unwrap();
    let (ok, err) = provider(&["--run-id", "clitest-3", "--site", path.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("goals[0].location"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
