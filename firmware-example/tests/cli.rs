//! The example firmware's argument errors say what is wrong. (These tests
//! also make `cargo test --workspace` build the binary the no-simulator
//! end-to-end tests in `tests/` start.)

use std::process::Command;

fn firmware(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_elhplan-fake-firmware"))
        .args(args)
        .output()
        .expect("the firmware binary starts");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn it_needs_exactly_one_link() {
    let (ok, err) = firmware(&[]);
    assert!(!ok);
    assert!(err.contains("exactly one of --udp"), "{err}");
    let (ok, err) = firmware(&["--udp", "127.0.0.1:9", "--serial-pty"]);
    assert!(!ok);
    assert!(err.contains("exactly one of --udp"), "{err}");
}

#[test]
fn a_bad_speedup_is_named() {
    for bad in ["0", "-1", "NaN", "1000"] {
        let (ok, err) = firmware(&["--udp", "127.0.0.1:9", "--speedup", bad]);
        assert!(!ok, "{bad}");
        assert!(
            err.contains("--speedup") || err.contains("invalid float"),
            "{bad}: {err}"
        );
    }
    let (ok, err) = firmware(&["--bogus"]);
    assert!(!ok);
    assert!(err.contains("unknown argument --bogus"), "{err}");
}
