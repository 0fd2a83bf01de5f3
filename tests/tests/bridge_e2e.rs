//! The HAL as a product, end to end with no simulator anywhere: the example
//! firmware (a kinematic fake robot world on the no_std wire core) behind
//! `elhplan-bridge`, once over UDP and once over a serial line (a
//! pseudo-terminal pair), with the coordinator and an agent as processes,
//! until the firmware reports the goal met; and once over UDP through a
//! relay that cuts the link both ways mid-episode.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use elhplan_tests::{Proc, TestRun, bin_path, elhplan_command, scratch};
use shared_types::link::{self, LINK_MAX_FRAME, LinkMsg};
use shared_types::physical::DEADMAN_STOP_BOUND_M;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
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

/// How the firmware reaches the bridge.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Via {
    Udp,
    Serial,
    /// UDP through a [`Cutter`] that drops everything both ways for
    /// [`BLACKOUT`] once the robot is driving.
    UdpCut,
}

/// How long the cut link stays cut: three link timeouts (500 ms), so both
/// ends and the agent (frame timeout 500 ms) see it on a loaded machine.
const BLACKOUT: Duration = Duration::from_millis(1500);

/// What the cutter saw and did.
#[derive(Default)]
struct CutStats {
    /// Datagrams dropped, firmware to bridge and bridge to firmware.
    dropped_up: AtomicU64,
    dropped_down: AtomicU64,
    /// Datagrams passed after the blackout ended, firmware to bridge.
    passed_after: AtomicU64,
    /// The robot's odometer when the cut began, millimetres.
    cut_at_mm: AtomicU64,
    /// The blackout is over.
    restored: AtomicBool,
}

/// A UDP relay between the firmware and the bridge that cuts the link both
/// ways for [`BLACKOUT`] once robot 0's frames show it driving (more than
/// 0.5 m on its odometer and moving), then passes everything again.
struct Cutter {
    /// Where the firmware sends.
    front: SocketAddr,
    stats: Arc<CutStats>,
    stop: Arc<AtomicBool>,
}

impl Cutter {
    fn start(bridge: SocketAddr) -> Cutter {
        let front = UdpSocket::bind("127.0.0.1:0").unwrap();
        let back = UdpSocket::bind("127.0.0.1:0").unwrap();
        for s in [&front, &back] {
            s.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
        }
        let addr = front.local_addr().unwrap();
        let stats = Arc::new(CutStats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let cut = Arc::new(AtomicBool::new(false));
        let firmware = Arc::new(Mutex::new(None::<SocketAddr>));
        {
            // firmware -> bridge; decides when to cut and when to restore
            let (front, back) = (front.try_clone().unwrap(), back.try_clone().unwrap());
            let (stats, stop, cut, firmware) =
                (stats.clone(), stop.clone(), cut.clone(), firmware.clone());
            std::thread::spawn(move || {
                let (mut buf, mut dec) = ([0u8; LINK_MAX_FRAME], [0u8; LINK_MAX_FRAME]);
                let (mut last_mm, mut cut_since) = (None::<f32>, None::<Instant>);
                while !stop.load(Ordering::Relaxed) {
                    if let Some(t) = cut_since
                        && t.elapsed() >= BLACKOUT
                        && !stats.restored.load(Ordering::Relaxed)
                    {
                        cut.store(false, Ordering::Relaxed);
                        stats.restored.store(true, Ordering::Relaxed);
                        eprintln!("cutter: link restored after {BLACKOUT:?}");
                    }
                    let Ok((n, from)) = front.recv_from(&mut buf) else {
                        continue;
                    };
                    *firmware.lock().unwrap() = Some(from);
                    dec[..n].copy_from_slice(&buf[..n]);
                    if cut_since.is_none()
                        && let Ok(LinkMsg::Frame(f)) = link::decode(&mut dec[..n])
                        && f.robot == 0
                    {
                        let d = f.distance_m;
                        if d > 0.5 && last_mm.is_some_and(|l| d > l) {
                            cut.store(true, Ordering::Relaxed);
                            cut_since = Some(Instant::now());
                            stats
                                .cut_at_mm
                                .store((d * 1000.0) as u64, Ordering::Relaxed);
                            eprintln!("cutter: link cut at {d:.3} m, tick {}", f.header.tick);
                        }
                        last_mm = Some(d);
                    }
                    if cut.load(Ordering::Relaxed) {
                        stats.dropped_up.fetch_add(1, Ordering::Relaxed);
                    } else {
                        if stats.restored.load(Ordering::Relaxed) {
                            stats.passed_after.fetch_add(1, Ordering::Relaxed);
                        }
                        let _ = back.send_to(&buf[..n], bridge);
                    }
                }
            });
        }
        {
            // bridge -> firmware
            let (stats, stop, cut) = (stats.clone(), stop.clone(), cut.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; LINK_MAX_FRAME];
                while !stop.load(Ordering::Relaxed) {
                    let Ok((n, _)) = back.recv_from(&mut buf) else {
                        continue;
                    };
                    if cut.load(Ordering::Relaxed) {
                        stats.dropped_down.fetch_add(1, Ordering::Relaxed);
                    } else if let Some(fw) = *firmware.lock().unwrap() {
                        let _ = front.send_to(&buf[..n], fw);
                    }
                }
            });
        }
        Cutter {
            front: addr,
            stats,
            stop,
        }
    }
}

impl Drop for Cutter {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// What one episode reported: the firmware's and the bridge's metrics
/// lines (JSON), the agent's hold-stills for stale frames, and the
/// cutter's counters when there was one.
struct Episode {
    fw: serde_json::Value,
    bridge: serde_json::Value,
    agent_stale_stops: u64,
    cut: Option<Arc<CutStats>>,
}

/// The agent's `stale_frame_stops` from its final log line
/// (`loop_counters=LoopCounters { .., stale_frame_stops: N, .. }`).
fn stale_stops(line: &str) -> Option<u64> {
    let (_, rest) = line.split_once("stale_frame_stops: ")?;
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// Firmware, bridge, coordinator, one agent, until the firmware's metrics.
fn episode(tag: &str, via: Via) -> Episode {
    let run = TestRun::new(tag);
    let id = run.id.as_str().to_string();
    let dir = scratch(tag);
    let brief = dir.join("brief.json");
    let brief_s = brief.display().to_string();

    let mut fw = Command::new(bin_path("elhplan-fake-firmware"));
    fw.args(["--brief-out", &brief_s, "--speedup", "4"]);
    let port = free_udp_port();
    let bridge_at: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let cutter = (via == Via::UdpCut).then(|| Cutter::start(bridge_at));
    match (via, &cutter) {
        (Via::Serial, _) => {
            fw.arg("--serial-pty");
        }
        (_, Some(c)) => {
            fw.args(["--udp", &c.front.to_string()]);
        }
        (_, None) => {
            fw.args(["--udp", &bridge_at.to_string()]);
        }
    }
    let mut fw = Proc::spawn("firmware", fw).unwrap();
    let fw_out = lines(&mut fw);
    let mut bridge = Command::new(bin_path("elhplan-bridge"));
    bridge.args(["--run-id", &id, "--brief", &brief_s]);
    if via == Via::Serial {
        let path = line_with(&fw_out, "SERIAL ", Duration::from_secs(10));
        bridge.args(["--serial", &path]);
    } else {
        let t0 = Instant::now();
        while !brief.is_file() && t0.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(20));
        }
        bridge.args(["--udp-listen", &bridge_at.to_string()]);
    }
    let mut bridge = Proc::spawn("bridge", bridge).unwrap();
    let bridge_out = lines(&mut bridge);

    let mut coord = elhplan_command();
    coord.args(["coordinate", "--run-id", &id, "--clock", "realtime"]);
    let mut coord = Proc::spawn("coordinator", coord).unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    // The agent's log is read for its hold-still counter (and echoed).
    let mut agent = Command::new(bin_path("elhplan-agent"));
    agent.args(["--run-id", &id, "--robot", "0", "--clock", "realtime"]);
    agent.args(["--rt-priority", "0"]).env("NO_COLOR", "1");
    let mut agent = Proc {
        child: agent
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        name: "agent0".into(),
    };
    let agent_log = agent.child.stderr.take().unwrap();
    let agent_stale = std::thread::spawn(move || {
        let mut stale = None;
        for l in BufReader::new(agent_log).lines().map_while(Result::ok) {
            eprintln!("{l}");
            stale = stale_stops(&l).or(stale);
        }
        stale
    });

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
    let agent_stale_stops = agent_stale
        .join()
        .unwrap()
        .expect("the agent's final log line with its loop counters");
    let _ = coord.wait_timeout(Duration::from_secs(30));
    Episode {
        fw: serde_json::from_str(&metrics).unwrap(),
        bridge: serde_json::from_str(&stats).unwrap(),
        agent_stale_stops,
        cut: cutter.as_ref().map(|c| c.stats.clone()),
    }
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
    assert_eq!(bridge["wait_errors"], 0, "{tag}: {bridge}");
    eprintln!("{tag}: firmware {fw}\n{tag}: bridge {bridge}");
}

#[test]
fn a_goal_is_met_through_the_bridge_over_udp_with_no_simulator() {
    let e = episode("bridge-udp", Via::Udp);
    check("udp", &e.fw, &e.bridge);
    eprintln!("udp: agent stale-frame stops {}", e.agent_stale_stops);
}

#[test]
fn a_goal_is_met_through_the_bridge_over_a_serial_line_with_no_simulator() {
    let e = episode("bridge-serial", Via::Serial);
    check("serial", &e.fw, &e.bridge);
}

/// The link is cut both ways for 1.5 s while the robot drives: the bridge
/// counts a link loss, the firmware's own deadman stops the robot (it moves
/// no more than the deadman's stopping bound from the last message it
/// heard), the agent holds still for want of frames, and once the link is
/// back the episode still reaches the goal. Counts, not timings, are
/// asserted (the blackout is three link timeouts long).
#[test]
fn a_cut_link_stops_the_robot_and_the_episode_completes_once_it_is_back() {
    let e = episode("bridge-cut", Via::UdpCut);
    let (fw, bridge) = (&e.fw, &e.bridge);
    let cut = e.cut.as_ref().unwrap();
    eprintln!(
        "cut: firmware {fw}\ncut: bridge {bridge}\ncut: agent stale-frame stops {}, \
         dropped {} up / {} down, cut at {} mm",
        e.agent_stale_stops,
        cut.dropped_up.load(Ordering::Relaxed),
        cut.dropped_down.load(Ordering::Relaxed),
        cut.cut_at_mm.load(Ordering::Relaxed),
    );
    assert!(
        cut.restored.load(Ordering::Relaxed),
        "the link was never cut"
    );
    assert!(cut.dropped_up.load(Ordering::Relaxed) > 0, "{fw}");
    assert!(cut.dropped_down.load(Ordering::Relaxed) > 0, "{bridge}");
    assert!(
        cut.passed_after.load(Ordering::Relaxed) > 0,
        "never restored"
    );
    // the bridge saw the far side go silent
    assert!(bridge["link_losses"].as_u64().unwrap() >= 1, "{bridge}");
    // the firmware saw the bridge go silent and its deadman stopped the robot
    assert!(fw["link_losses"].as_u64().unwrap() >= 1, "{fw}");
    assert!(fw["link_down_ticks"].as_u64().unwrap() > 0, "{fw}");
    assert!(fw["deadman_expiries"].as_u64().unwrap() >= 1, "{fw}");
    let moved = fw["max_move_while_silent_m"].as_f64().unwrap();
    assert!(
        moved <= f64::from(DEADMAN_STOP_BOUND_M),
        "the robot drove {moved} m on a silent link: {fw}"
    );
    // the agent held still while no frames came: at 100 Hz, about 100
    // iterations of the blackout are past its 500 ms frame timeout (a few
    // before its first frame count too: the UDP test without a cut logs
    // its own number for comparison)
    assert!(
        e.agent_stale_stops >= 20,
        "agent held still only {} times",
        e.agent_stale_stops
    );
    // and the episode completed after the link came back
    assert_eq!(fw["goal_met"], true, "{fw}");
    assert_eq!(fw["rejected_commands"], 0, "{fw}");
    assert_eq!(bridge["rejected_frames"], 0, "{bridge}");
    assert_eq!(bridge["rejected_commands"], 0, "{bridge}");
    assert_eq!(bridge["wait_errors"], 0, "{bridge}");
}
