//! Two relays over real zenoh TLS links between two bus domains on this
//! machine (two "hosts"): samples cross once and never come back, a late
//! joiner gets the latched brief, and a peer whose certificate names
//! another host can neither command robots nor read reports.

use elhplan_zenoh::{LinkConfig, Relay, RelaySpec, Side, TlsFiles, certs};
use iceoryx2::prelude::ipc;
use shared_types::bus::{self, Bus, RunId, Topic};
use shared_types::ids::RobotId;
use shared_types::{ActionCommand, AgentReport, TaskBrief};
use std::time::{Duration, Instant};
use zenoh::Wait;

struct Hosts {
    id: RunId,
    dir: std::path::PathBuf,
    files: Vec<TlsFiles>,
    port: u16,
}

impl Hosts {
    fn new(tag: &str) -> Hosts {
        let id = RunId::fresh(tag);
        let dir = std::env::temp_dir().join(format!("elh-relay-{}", id.as_str()));
        let files = certs::make(&dir, &["robots", "planner", "intruder"], &[]).expect("certs");
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free port");
        Hosts {
            id,
            dir,
            files,
            port,
        }
    }

    fn run(&self, domain: &str) -> RunId {
        RunId::in_domain(self.id.as_str(), Some(domain)).expect("valid")
    }

    fn relay(&self, side: Side) -> Relay {
        let (domain, files, peer, listen, connect) = match side {
            Side::Robots => ("ha", &self.files[0], "planner", true, false),
            Side::Planner => ("hb", &self.files[1], "robots", false, true),
        };
        let ep = format!("quic/127.0.0.1:{}", self.port);
        Relay::start(RelaySpec {
            run: self.run(domain),
            side,
            robots: vec![RobotId(0)],
            link: LinkConfig {
                listen: if listen { vec![ep.clone()] } else { vec![] },
                connect: if connect { vec![ep] } else { vec![] },
                tls: Some(files.clone()),
                peers: vec![peer.into()],
            },
        })
        .expect("relay starts")
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        bus::remove_run_files(&self.run("ha"));
        bus::remove_run_files(&self.run("hb"));
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    f()
}

#[test]
fn samples_cross_once_in_order_and_never_come_back() {
    let h = Hosts::new("relayloop");
    let a = h.relay(Side::Robots);
    let b = h.relay(Side::Planner);
    assert!(
        a.wait_linked(Duration::from_secs(10)),
        "robot host never linked"
    );
    assert!(
        b.wait_linked(Duration::from_secs(10)),
        "planner host never linked"
    );
    let bus_a = Bus::<ipc::Service>::join(&h.run("ha"), "test-a").expect("bus a");
    let bus_b = Bus::<ipc::Service>::join(&h.run("hb"), "test-b").expect("bus b");
    let r0 = RobotId(0);
    // robot host: the agent's report writer and an observer of both services
    let mut report_tx = bus_a
        .publisher_nonblocking::<AgentReport>(Topic::Report(r0))
        .expect("report tx");
    let seen_reports_a = bus_a
        .subscriber::<AgentReport>(Topic::Report(r0))
        .expect("observer");
    let actions_a = bus_a
        .subscriber::<ActionCommand>(Topic::Action(r0))
        .expect("agent rx");
    let robot_wake = bus_a.wait_point(Topic::WakeRobot(r0)).expect("robot wake");
    // planner host: the coordinator's reader, its wake-up and the action writer
    let reports_b = bus_b
        .subscriber::<AgentReport>(Topic::Report(r0))
        .expect("coordinator rx");
    let coord_wake = bus_b
        .wait_point(Topic::WakeCoordinator)
        .expect("coordinator wake");
    let mut action_tx = bus_b
        .publisher::<ActionCommand>(Topic::Action(r0))
        .expect("action tx");
    let seen_actions_b = bus_b
        .subscriber::<ActionCommand>(Topic::Action(r0))
        .expect("observer");

    const N: u64 = 300;
    let mut got = Vec::new();
    for i in 0..N {
        report_tx
            .publish(|m, seq| {
                m.header.seq = seq;
                m.header.tick = 1000 + i;
                m.robot = 0;
            })
            .expect("publish");
        // bursts of 25 at 1 kHz, then the far side catches up: the relay's
        // reader and this test's each hold 64, and neither waits
        std::thread::sleep(Duration::from_millis(1));
        if i % 25 == 24 {
            let want = i + 1;
            until(Duration::from_secs(5), || {
                let _ = reports_b.drain(|m| got.push((m.header.seq, m.header.tick)));
                got.len() as u64 >= want
            });
        }
        let _ = seen_reports_a.drain(|_| {});
    }
    assert!(
        until(Duration::from_secs(5), || {
            let _ = reports_b.drain(|m| got.push((m.header.seq, m.header.tick)));
            got.len() as u64 >= N
        }),
        "{} of {N} reports crossed",
        got.len()
    );
    let expected: Vec<(u64, u64)> = (0..N).map(|i| (i + 1, 1000 + i)).collect();
    assert_eq!(
        got, expected,
        "every report once, in order, with the agent's own seq"
    );
    assert!(
        coord_wake.wait(Duration::from_millis(100)).unwrap_or(false),
        "coordinator woken"
    );

    for i in 0..50u32 {
        action_tx
            .publish(|c, seq| {
                c.header.seq = seq;
                c.command_seq = i + 1;
                c.robot = 0;
            })
            .expect("publish");
    }
    let mut cmds = Vec::new();
    assert!(until(Duration::from_secs(5), || {
        let _ = actions_a.drain(|c| cmds.push(c.command_seq));
        cmds.len() >= 50
    }));
    assert_eq!(cmds, (1..=50).collect::<Vec<u32>>());
    assert!(
        robot_wake.wait(Duration::from_millis(100)).unwrap_or(false),
        "agent woken"
    );

    // nothing came back: no report arrived twice on the planner host, the
    // planner host's own observer saw its actions once, and the relays'
    // counts below show each route went one way
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(seen_actions_b.drain(|_| {}).unwrap_or(0), 50);
    let _ = reports_b.drain(|_| got.push((0, 0)));
    assert_eq!(got.len() as u64, N, "no report arrived twice");
    let (sa, sb) = (a.stop(), b.stop());
    assert_eq!((sa.exported, sa.imported), (N, 50), "{sa:?}");
    assert_eq!((sb.exported, sb.imported), (50, N), "{sb:?}");
    assert_eq!(
        sa.refused + sb.refused + sa.failed + sb.failed,
        0,
        "{sa:?} {sb:?}"
    );
}

#[test]
fn a_late_joiner_gets_the_latched_brief() {
    let h = Hosts::new("relaylatch");
    let a = h.relay(Side::Robots);
    let bus_a = Bus::<ipc::Service>::join(&h.run("ha"), bus::HAL_NODE).expect("bus a");
    let mut brief_tx = bus_a
        .publisher::<TaskBrief>(Topic::Brief)
        .expect("brief tx");
    brief_tx
        .publish(|b, seq| {
            b.header.seq = seq;
            b.robots = 2;
            b.horizon = 777;
        })
        .expect("publish");
    // the planner host comes up after the brief went out
    std::thread::sleep(Duration::from_millis(300));
    let b = h.relay(Side::Planner);
    let bus_b = Bus::<ipc::Service>::join(&h.run("hb"), "test-b").expect("bus b");
    let brief_b = bus_b
        .subscriber::<TaskBrief>(Topic::Brief)
        .expect("brief rx");
    let mut got = None;
    assert!(
        until(Duration::from_secs(10), || {
            if let Ok(Some(m)) = brief_b.latest() {
                got = Some((m.robots, m.horizon));
            }
            got.is_some()
        }),
        "the late joiner never got the brief"
    );
    assert_eq!(got, Some((2, 777)));
    let sa = a.stop();
    assert!(sa.answered >= 1, "{sa:?}");
    let sb = b.stop();
    assert_eq!(sb.imported, 1, "one brief, not one per query: {sb:?}");
}

fn intruder_session(h: &Hosts, files: &TlsFiles) -> zenoh::Session {
    let cfg = serde_json::json!({
        "mode": "peer",
        "connect": { "endpoints": [format!("quic/127.0.0.1:{}", h.port)] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": { "link": { "tls": {
            "root_ca_certificate": files.ca.display().to_string(),
            "connect_certificate": files.cert.display().to_string(),
            "connect_private_key": files.key.display().to_string(),
            "enable_mtls": true,
        }}},
    });
    let cfg = zenoh::Config::from_json5(&cfg.to_string()).expect("config");
    zenoh::open(cfg).wait().expect("session")
}

#[test]
fn a_peer_with_another_certificate_name_cannot_command_or_listen() {
    let h = Hosts::new("relayacl");
    let a = h.relay(Side::Robots);
    let bus_a = Bus::<ipc::Service>::join(&h.run("ha"), "test-a").expect("bus a");
    let actions_a = bus_a
        .subscriber::<ActionCommand>(Topic::Action(RobotId(0)))
        .expect("agent rx");
    let mut report_tx = bus_a
        .publisher_nonblocking::<AgentReport>(Topic::Report(RobotId(0)))
        .expect("report tx");
    // signed by the run's own authority, so TLS admits it; named `intruder`
    let s = intruder_session(&h, &h.files[2]);
    let key = format!("elhplan/{}/robot0/action", h.id.as_str());
    let heard = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let counter = heard.clone();
    let _sub = s
        .declare_subscriber(format!("elhplan/{}/**", h.id.as_str()))
        // (its own puts would reach it locally)
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |_| {
            counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .wait()
        .expect("subscriber");
    assert!(
        until(Duration::from_secs(5), || s
            .info()
            .peers_zid()
            .wait()
            .count()
            > 0),
        "the intruder did not even connect (TLS should admit it; access control stops it)"
    );
    let cmd = ActionCommand {
        robot: 0,
        command_seq: 1,
        ..Default::default()
    };
    let bytes = postcard::to_allocvec(&cmd).expect("encode");
    for _ in 0..20 {
        s.put(&key, bytes.clone()).wait().expect("put");
        let _ = report_tx.publish(|m, seq| m.header.seq = seq);
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        actions_a.drain(|_| {}).unwrap_or(0),
        0,
        "a forged action reached the robot"
    );
    assert_eq!(
        heard.load(std::sync::atomic::Ordering::Relaxed),
        0,
        "the intruder read the run"
    );
    let sa = a.stop();
    assert_eq!(sa.imported, 0, "{sa:?}");
    assert!(!a_linked_to_intruder(&sa), "{sa:?}");
    let _ = s.close().wait();
}

/// The robot host counts a link only when its exports have the far
/// subscriber: an intruder's denied declarations never make one.
fn a_linked_to_intruder(s: &elhplan_zenoh::Stats) -> bool {
    s.linked > 0
}

#[test]
fn the_planner_host_takes_no_report_or_brief_from_another_certificate_name() {
    let h = Hosts::new("relayacl2");
    // the planner host listening this time, so the intruder can reach it
    let b = Relay::start(RelaySpec {
        run: h.run("hb"),
        side: Side::Planner,
        robots: vec![RobotId(0)],
        link: LinkConfig {
            listen: vec![format!("quic/127.0.0.1:{}", h.port)],
            connect: vec![],
            tls: Some(h.files[1].clone()),
            peers: vec!["robots".into()],
        },
    })
    .expect("relay starts");
    let bus_b = Bus::<ipc::Service>::join(&h.run("hb"), "test-b").expect("bus b");
    let reports_b = bus_b
        .subscriber::<AgentReport>(Topic::Report(RobotId(0)))
        .expect("coordinator rx");
    let brief_b = bus_b
        .subscriber::<TaskBrief>(Topic::Brief)
        .expect("brief rx");
    let s = intruder_session(&h, &h.files[2]);
    assert!(
        until(Duration::from_secs(5), || s
            .info()
            .peers_zid()
            .wait()
            .count()
            > 0),
        "the intruder did not even connect"
    );
    let report = AgentReport {
        robot: 0,
        ..Default::default()
    };
    let brief = TaskBrief {
        robots: 1,
        ..Default::default()
    };
    let (rk, bk) = (
        format!("elhplan/{}/robot0/report", h.id.as_str()),
        format!("elhplan/{}/brief", h.id.as_str()),
    );
    let (rb, bb) = (
        postcard::to_allocvec(&report).expect("encode"),
        postcard::to_allocvec(&brief).expect("encode"),
    );
    for _ in 0..20 {
        s.put(&rk, rb.clone()).wait().expect("put");
        s.put(&bk, bb.clone()).wait().expect("put");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        reports_b.drain(|_| {}).unwrap_or(0),
        0,
        "a forged report reached the planner"
    );
    assert_eq!(
        brief_b.drain(|_| {}).unwrap_or(0),
        0,
        "a forged brief reached the planner"
    );
    let sb = b.stop();
    assert_eq!(sb.imported, 0, "{sb:?}");
    let _ = s.close().wait();
}
