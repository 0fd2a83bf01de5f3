//! The HAL as a product, end to end with no simulator anywhere: the example
//! firmware (a kinematic fake robot world on the no_std wire core) behind
//! `elhplan-bridge`, once over UDP and once over a serial line (a
//! pseudo-terminal pair), with the coordinator and an agent as processes,
//! until the firmware reports the goal met.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use elhplan_tests::{Proc, TestRun, bin_path, scratch};
use std::io::{BufRead, BufReader};
use std::process::Command;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Lines of a child's stdout, as they come.
fn lines(p: &mut Proc) -> mpsc::Receiver<String> {
    let out = p.child.stdout.take().expect("piped stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    rx
}

fn line_with(rx: &mpsc::Receiver<String>, prefix: &str, timeout: Duration) -> String {
    let end = Instant::now() + timeout;
    loop {
        let left = end.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(l) if l.starts_with(prefix) => return l[prefix.len()..].trim().to_string(),
            Ok(_) => {}
            Err(e) => panic!("no `{prefix}` line within {timeout:?}: {e}"),
        }
    }
}

fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    s.local_addr().unwrap().port()
}

/// Firmware, bridge, coordinator, one agent; returns the firmware's and the
/// bridge's metrics lines (JSON).
fn episode(tag: &str, serial: bool) -> (serde_json::Value, serde_json::Value) {
    let run = TestRun::new(tag);
    let id = run.id.as_str().to_string();
    let dir = scratch(tag);
    let brief = dir.join("brief.json");
    let brief_s = brief.display().to_string();

    let mut fw = Command::new(bin_path("elhplan-fake-firmware"));
    fw.args(["--brief-out", &brief_s, "--speedup", "4"]);
    let port = free_udp_port();
    if serial {
        fw.arg("--serial-pty");
    } else {
        fw.args(["--udp", &format!("127.0.0.1:{port}")]);
    }
    let mut fw = Proc::spawn("firmware", fw).unwrap();
    let fw_out = lines(&mut fw);
    let mut bridge = Command::new(bin_path("elhplan-bridge"));
    bridge.args(["--run-id", &id, "--brief", &brief_s]);
    if serial {
        let path = line_with(&fw_out, "SERIAL ", Duration::from_secs(10));
        bridge.args(["--serial", &path]);
    } else {
        let t0 = Instant::now();
        while !brief.is_file() && t0.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(20));
        }
        bridge.args(["--udp-listen", &format!("127.0.0.1:{port}")]);
    }
    let mut bridge = Proc::spawn("bridge", bridge).unwrap();
    let bridge_out = lines(&mut bridge);

    let mut coord = Command::new(bin_path("elhplan"));
    coord.args(["coordinate", "--run-id", &id, "--clock", "realtime"]);
    let mut coord = Proc::spawn("coordinator", coord).unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let mut agent = Command::new(bin_path("elhplan-agent"));
    agent.args(["--run-id", &id, "--robot", "0", "--clock", "realtime"]);
    agent.args(["--rt-priority", "0"]);
    let mut agent = Proc::spawn("agent0", agent).unwrap();

    let metrics = line_with(&fw_out, "METRICS ", Duration::from_secs(240));
    let fw_status = fw.wait_timeout(Duration::from_secs(10)).unwrap();
    assert!(fw_status.success(), "firmware: {fw_status}");
    let stats = line_with(&bridge_out, "BRIDGE ", Duration::from_secs(20));
    assert!(
        bridge
            .wait_timeout(Duration::from_secs(10))
            .unwrap()
            .success()
    );
    assert!(
        agent
            .wait_timeout(Duration::from_secs(30))
            .unwrap()
            .success(),
        "agent"
    );
    let _ = coord.wait_timeout(Duration::from_secs(30));
    (
        serde_json::from_str(&metrics).unwrap(),
        serde_json::from_str(&stats).unwrap(),
    )
}

fn check(tag: &str, fw: &serde_json::Value, bridge: &serde_json::Value) {
    assert_eq!(fw["goal_met"], true, "{tag}: {fw}");
    assert_eq!(fw["rejected_commands"], 0, "{tag}: {fw}");
    assert_eq!(fw["link_losses"], 0, "{tag}: {fw}");
    assert!(fw["finished_tick"].as_u64().unwrap() < 3000, "{tag}: {fw}");
    assert!(bridge["frames"].as_u64().unwrap() > 10, "{tag}: {bridge}");
    assert!(bridge["commands"].as_u64().unwrap() > 10, "{tag}: {bridge}");
    assert_eq!(bridge["rejected_frames"], 0, "{tag}: {bridge}");
    assert_eq!(bridge["rejected_commands"], 0, "{tag}: {bridge}");
    assert_eq!(bridge["link_losses"], 0, "{tag}: {bridge}");
    eprintln!("{tag}: firmware {fw}\n{tag}: bridge {bridge}");
}

#[test]
fn a_goal_is_met_through_the_bridge_over_udp_with_no_simulator() {
    let (fw, bridge) = episode("bridge-udp", false);
    check("udp", &fw, &bridge);
}

#[test]
fn a_goal_is_met_through_the_bridge_over_a_serial_line_with_no_simulator() {
    let (fw, bridge) = episode("bridge-serial", true);
    check("serial", &fw, &bridge);
}
