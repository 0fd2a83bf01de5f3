//! A relay stops once its host's half of the run is gone, even when that
//! half lived for less than one watch period: a lockstep episode in a
//! release build is over in well under a second, and a relay that never saw
//! its HAL would outlive the run (CI once caught a robot host's relay still
//! running 10 s after its episode).

use iceoryx2::prelude::ipc;
use shared_types::bus::{self, Bus, RunId};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn a_robot_hosts_relay_stops_after_a_hal_that_lived_half_a_watch_period() {
    let run = RunId::fresh("relaywatch");
    let dir = std::env::temp_dir().join(format!("elh-relaywatch-{}", run.as_str()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let log = dir.join("relay.log");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let mut relay = Command::new(env!("CARGO_BIN_EXE_elhplan-zenoh"))
        .args([
            "--run-id",
            run.as_str(),
            "--side",
            "robots",
            "--robots",
            "0",
        ])
        .args([
            "--insecure-tcp",
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
        ])
        .env_remove(bus::BUS_DOMAIN_ENV)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).expect("log file"))
        .spawn()
        .expect("start elhplan-zenoh");
    let read_log = || std::fs::read_to_string(&log).unwrap_or_default();
    let start = Instant::now();
    while !read_log().contains("relaying") {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the relay never started: {}",
            read_log()
        );
        if let Ok(Some(s)) = relay.try_wait() {
            panic!("the relay ended at start ({s}): {}", read_log());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // the HAL: a node named as the simulator's, alive for half a period
    let hal = Bus::<ipc::Service>::join(&run, bus::HAL_NODE).expect("join as the HAL");
    std::thread::sleep(bus::WATCH_PERIOD / 2);
    drop(hal);
    let gone = Instant::now();
    // a look, a period, and the relay's own shutdown (its grace is 5 s),
    // with room for a loaded CI host
    let limit = bus::WATCH_PERIOD * 2 + Duration::from_secs(15);
    let status = loop {
        if let Ok(Some(s)) = relay.try_wait() {
            break Some(s);
        }
        if gone.elapsed() > limit {
            let _ = relay.kill();
            let _ = relay.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = read_log();
    bus::remove_run_files(&run);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        status.is_some_and(|s| s.success()),
        "the relay did not stop within {limit:?} of its HAL: {status:?}\n{text}"
    );
    assert!(text.contains("the HAL is gone"), "{text}");
}
