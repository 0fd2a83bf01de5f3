//! Beyond one host, end to end: the sim and the agents on a robot "host"
//! (bus domain `ha`), the coordinator on a planner "host" (domain `hb`),
//! joined only by two `elhplan-zenoh` relays over TLS with client
//! certificates. In lockstep the episode equals the one-host episode of
//! the same task; in realtime a dropped link holds the robots still and the
//! episode resumes when it comes back.

use elhplan_tests::{bin_path, scratch, sim_outcome, status_at_tick};
use iceoryx2::prelude::ipc;
use shared_types::bus::{self, RunId};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A child whose stdout and stderr go to `<dir>/<name>.out|.log`; killed
/// and reaped on drop.
struct Logged {
    child: Child,
    out: PathBuf,
    log: PathBuf,
}

impl Logged {
    fn start(dir: &Path, name: &str, mut cmd: Command, domain: Option<&str>) -> Logged {
        let out = dir.join(format!("{name}.out"));
        let log = dir.join(format!("{name}.log"));
        let file = |p: &Path| std::fs::File::create(p).expect("log file");
        if let Some(d) = domain {
            cmd.env(bus::BUS_DOMAIN_ENV, d);
        }
        let child = cmd
            .stdin(Stdio::null())
            .stdout(file(&out))
            .stderr(file(&log))
            .spawn()
            .expect("spawn");
        Logged { child, out, log }
    }

    fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }

    fn stdout(&self) -> String {
        std::fs::read_to_string(&self.out).unwrap_or_default()
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until stdout has a line `line`.
    fn wait_line(&self, line: &str, timeout: Duration) -> bool {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if self.stdout().lines().any(|l| l == line) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        false
    }
}

impl Drop for Logged {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// The run's files in every domain this test used, removed at the end.
struct Domains(RunId);

impl Drop for Domains {
    fn drop(&mut self) {
        for d in [None, Some("ha"), Some("hb")] {
            if let Ok(r) = RunId::in_domain(self.0.as_str(), d) {
                bus::remove_run_files(&r);
            }
        }
    }
}

fn free_port() -> u16 {
    // QUIC listens on UDP; a port free for TCP is almost always free for
    // UDP too, and a clash fails the relay's start loudly
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

struct Episode {
    clock: &'static str,
    robots: u8,
    suite: &'static str,
    index: usize,
    extra_sim: Vec<String>,
}

impl Episode {
    fn sim(&self, run: &RunId, out: &Path) -> Command {
        let mut c = Command::new(bin_path("elhplan-sim"));
        c.args(["--run-id", run.as_str(), "--clock", self.clock])
            .args(["--robots", &self.robots.to_string()])
            .args(["--suite", self.suite, "--index", &self.index.to_string()])
            .args(["--grace-ms", "50"])
            .arg("--metrics")
            .arg(out.join("sim-metrics.json"))
            .args(&self.extra_sim);
        c
    }

    fn agent(&self, run: &RunId, r: u8) -> Command {
        let mut c = Command::new(bin_path("elhplan-agent"));
        c.args(["--run-id", run.as_str(), "--robot", &r.to_string()])
            .args(["--clock", self.clock]);
        c
    }

    fn coordinator(&self, run: &RunId) -> Command {
        let mut c = Command::new(bin_path("elhplan-coordinator"));
        c.args(["--run-id", run.as_str(), "--clock", self.clock]);
        c
    }
}

/// The coordinator's summary line (`episode done at tick ...`).
fn summary(c: &Logged) -> String {
    c.stdout()
        .lines()
        .find(|l| l.starts_with("episode done"))
        .unwrap_or_default()
        .to_string()
}

fn relay(run: &RunId, side: &str, robots: u8, certs: &Path, ep: Ep) -> Command {
    let (me, peer) = match side {
        "robots" => ("robots", "planner"),
        _ => ("planner", "robots"),
    };
    let mut c = Command::new(bin_path("elhplan-zenoh"));
    c.args(["--run-id", run.as_str(), "--side", side])
        .args(["--robots", &format!("0-{}", robots - 1)])
        .arg("--tls-ca")
        .arg(certs.join("ca.pem"))
        .arg("--tls-cert")
        .arg(certs.join(format!("{me}.pem")))
        .arg("--tls-key")
        .arg(certs.join(format!("{me}.key")))
        .args(["--peer-name", peer]);
    match ep {
        Ep::Listen(p) => c.args(["--listen", &format!("quic/127.0.0.1:{p}")]),
        Ep::Connect(p) => c.args(["--connect", &format!("quic/127.0.0.1:{p}")]),
    };
    c
}

#[derive(Clone, Copy)]
enum Ep {
    Listen(u16),
    Connect(u16),
}

fn make_certs(dir: &Path) -> PathBuf {
    let certs = dir.join("certs");
    let status = Command::new(bin_path("elhplan-zenoh-certs"))
        .arg(&certs)
        .args(["robots", "planner"])
        .stdout(Stdio::null())
        .status()
        .expect("elhplan-zenoh-certs");
    assert!(status.success());
    certs
}

/// The relay's final counts (`RELAY {json}`).
fn relay_stats(r: &Logged) -> serde_json::Value {
    r.stdout()
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("RELAY "))
        .and_then(|j| serde_json::from_str(j).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// Runs the episode on one bus, as every test before this file does.
fn one_host(ep: &Episode, tag: &str) -> (String, Option<(u64, u64, Option<u64>)>) {
    let dir = scratch(tag);
    let run = RunId::fresh(tag);
    let _files = Domains(run.clone());
    let mut coord = Logged::start(&dir, "coordinator", ep.coordinator(&run), None);
    let mut sim = Logged::start(&dir, "sim", ep.sim(&run, &dir), None);
    std::thread::sleep(Duration::from_millis(300));
    let _agents: Vec<Logged> = (0..ep.robots)
        .map(|r| Logged::start(&dir, &format!("agent{r}"), ep.agent(&run, r), None))
        .collect();
    let s = sim.wait(Duration::from_secs(180)).expect("sim ended");
    assert!(s.success(), "sim: {}", sim.stderr());
    coord.wait(Duration::from_secs(10));
    (summary(&coord), sim_outcome(&dir))
}

struct TwoHosts {
    dir: PathBuf,
    run: RunId,
    _files: Domains,
    relay_a: Logged,
    relay_b: Logged,
    coord: Logged,
    sim: Logged,
    agents: Vec<Logged>,
}

/// Starts both hosts: relay on A listening on `a_port`, relay on B
/// connecting to `b_connect` (the same port, or a proxy in front of it).
fn two_hosts(ep: &Episode, tag: &str, a_port: u16, b_connect: u16) -> TwoHosts {
    let dir = scratch(tag);
    let run = RunId::fresh(tag);
    let files = Domains(run.clone());
    let certs = make_certs(&dir);
    let relay_a = Logged::start(
        &dir,
        "relay-a",
        relay(&run, "robots", ep.robots, &certs, Ep::Listen(a_port)),
        Some("ha"),
    );
    let relay_b = Logged::start(
        &dir,
        "relay-b",
        relay(&run, "planner", ep.robots, &certs, Ep::Connect(b_connect)),
        Some("hb"),
    );
    // the run starts once each relay hears the other (what crosses before
    // that is dropped by zenoh: a lost tick-0 report would change the run)
    for r in [&relay_a, &relay_b] {
        assert!(
            r.wait_line("LINKED", Duration::from_secs(20)),
            "relay never linked: {}",
            r.stderr()
        );
    }
    let coord = Logged::start(&dir, "coordinator", ep.coordinator(&run), Some("hb"));
    let sim = Logged::start(&dir, "sim", ep.sim(&run, &dir), Some("ha"));
    std::thread::sleep(Duration::from_millis(300));
    let agents = (0..ep.robots)
        .map(|r| Logged::start(&dir, &format!("agent{r}"), ep.agent(&run, r), Some("ha")))
        .collect();
    TwoHosts {
        dir,
        run,
        _files: files,
        relay_a,
        relay_b,
        coord,
        sim,
        agents,
    }
}

impl TwoHosts {
    /// Waits for the episode and the relays to end on their own.
    fn finish(&mut self) -> (String, Option<(u64, u64, Option<u64>)>) {
        let s = self.sim.wait(Duration::from_secs(180)).expect("sim ended");
        assert!(s.success(), "sim: {}", self.sim.stderr());
        let c = self.coord.wait(Duration::from_secs(20));
        assert!(
            c.is_some_and(|c| c.success()),
            "coordinator on the planner host: {c:?} {}",
            self.coord.stderr()
        );
        for a in &mut self.agents {
            a.wait(Duration::from_secs(10));
        }
        // each relay stops once its host's half of the run is gone (within
        // a watch period and the grace; the margin is for a loaded CI host,
        // a doubt about an unreadable node takes at most DOUBT_LIMIT more)
        for (r, domain) in [(&mut self.relay_a, "ha"), (&mut self.relay_b, "hb")] {
            let s = r.wait(bus::DOUBT_LIMIT + Duration::from_secs(20));
            if !s.is_some_and(|s| s.success()) {
                let nodes = RunId::in_domain(self.run.as_str(), Some(domain))
                    .map(|run| bus::live_nodes::<ipc::Service>(&bus::run_config(&run)));
                panic!(
                    "relay of host {domain}: {s:?}\nnodes the test sees there: {nodes:?}\n{}",
                    r.stderr()
                );
            }
        }
        (summary(&self.coord), sim_outcome(&self.dir))
    }
}

#[test]
fn a_lockstep_episode_over_two_hosts_equals_the_one_host_episode() {
    let ep = Episode {
        clock: "lockstep",
        robots: 2,
        suite: "household",
        index: 0,
        extra_sim: vec![],
    };
    let (one, one_sim) = one_host(&ep, "twoh-one");
    let port = free_port();
    let mut h = two_hosts(&ep, "twoh-two", port, port);
    let (two, two_sim) = h.finish();
    eprintln!("one host:  {one}\ntwo hosts: {two}");
    assert!(one.starts_with("episode done"), "{one}");
    assert_eq!(
        two, one,
        "TR/SS/calls/tokens/commands differ over two hosts"
    );
    assert_eq!(two_sim, one_sim, "the simulator's own outcome differs");
    let (a, b) = (relay_stats(&h.relay_a), relay_stats(&h.relay_b));
    eprintln!("relay a {a}\nrelay b {b}");
    assert_eq!(
        a["exported"], b["imported"],
        "every report, brief and status crossed"
    );
    // the coordinator's last heartbeats may leave after the robot host's
    // relay stopped with its HAL (the episode is over by then)
    let (sent, got) = (b["exported"].as_u64(), a["imported"].as_u64());
    assert!(
        sent >= got && sent.zip(got).is_some_and(|(s, g)| s - g <= 5),
        "actions lost on the way: {sent:?} sent, {got:?} arrived"
    );
    for s in [&a, &b] {
        assert_eq!(s["refused"], 0, "{s}");
        assert_eq!(s["failed"], 0, "{s}");
    }
}

/// A UDP forwarder between the relays (QUIC runs on UDP) that can drop
/// every datagram both ways, as a pulled cable or a dead switch would. Each
/// client address gets its own socket towards the target (as a NAT would),
/// and a refused datagram (the far relay not bound yet, or restarting) does
/// not end the forwarding: the first CI run lost the way back that way.
struct Cable {
    port: u16,
    cut: Arc<AtomicBool>,
}

/// Whether a UDP receive error is a passing one (an ICMP "port
/// unreachable" reported on a connected socket, an interrupted call).
fn passing(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(e.kind(), ConnectionRefused | ConnectionReset | Interrupted)
}

impl Cable {
    fn to(target: u16) -> Cable {
        let front = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let port = front.local_addr().expect("addr").port();
        let cut = Arc::new(AtomicBool::new(false));
        let c = cut.clone();
        std::thread::spawn(move || {
            let mut backs = std::collections::HashMap::new();
            let mut buf = [0u8; 65536];
            loop {
                let (n, from) = match front.recv_from(&mut buf) {
                    Ok(got) => got,
                    Err(e) if passing(&e) => continue,
                    Err(_) => return,
                };
                if c.load(Ordering::Relaxed) {
                    continue;
                }
                let back = backs
                    .entry(from)
                    .or_insert_with(|| Cable::way_back(&front, from, target, c.clone()));
                let _ = back.send(&buf[..n]);
            }
        });
        Cable { port, cut }
    }

    /// A socket towards `target` for the client at `from`, and the thread
    /// that carries the target's answers back to it.
    fn way_back(
        front: &UdpSocket,
        from: std::net::SocketAddr,
        target: u16,
        cut: Arc<AtomicBool>,
    ) -> UdpSocket {
        let back = UdpSocket::bind("127.0.0.1:0").expect("bind");
        back.connect(("127.0.0.1", target)).expect("connect");
        let (f, b) = (
            front.try_clone().expect("clone"),
            back.try_clone().expect("clone"),
        );
        std::thread::spawn(move || {
            let mut buf = [0u8; 65536];
            loop {
                match b.recv(&mut buf) {
                    Ok(n) if !cut.load(Ordering::Relaxed) => {
                        let _ = f.send_to(&buf[..n], from);
                    }
                    Ok(_) => {}
                    Err(e) if passing(&e) => {}
                    Err(_) => return,
                }
            }
        });
        back
    }

    fn cut(&self) {
        self.cut.store(true, Ordering::Relaxed);
    }

    fn restore(&self) {
        self.cut.store(false, Ordering::Relaxed);
    }
}

/// `coordinator_holds: N` from an agent's closing log line.
fn coordinator_holds(agent_log: &str) -> u64 {
    agent_log
        .rsplit("coordinator_holds: ")
        .next()
        .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

#[test]
fn a_dropped_link_holds_the_robots_still_and_the_episode_resumes() {
    let ep = Episode {
        clock: "realtime",
        robots: 2,
        suite: "household",
        index: 0,
        // a loaded debug build loses realtime frames, and the cut holds
        // the team still for 4 s: twice the horizon
        extra_sim: ["--speedup", "4", "--horizon", "2400"]
            .map(String::from)
            .to_vec(),
    };
    let port = free_port();
    let cable = Cable::to(port);
    let mut h = two_hosts(&ep, "twoh-cut", port, cable.port);
    assert!(
        h.relay_b.wait_line("LINKED", Duration::from_secs(20)),
        "never linked: {}",
        h.relay_b.stderr()
    );
    let run_a = RunId::in_domain(h.run.as_str(), Some("ha")).expect("valid");
    let before = status_at_tick(&run_a, 60, Duration::from_secs(60)).expect("tick 60");
    // longer than the link's lease (3 s): zenoh must notice the silence
    cable.cut();
    std::thread::sleep(Duration::from_millis(4000));
    let during = status_at_tick(&run_a, 0, Duration::from_secs(5)).expect("status while cut");
    cable.restore();
    let (_, outcome) = h.finish();
    let (satisfied, total, finished) = outcome.expect("sim metrics");
    let (a, b) = (relay_stats(&h.relay_a), relay_stats(&h.relay_b));
    let holds: Vec<u64> = h
        .agents
        .iter()
        .map(|a| coordinator_holds(&a.stderr()))
        .collect();
    eprintln!(
        "cut at tick {} ({}/{total}), restored at tick {} ({}/{total}); end {satisfied}/{total} \
         finished {finished:?}; holds {holds:?}; relay a {a}; relay b {b}",
        before.header.tick, before.satisfied, during.header.tick, during.satisfied
    );
    assert!(
        holds.iter().all(|h| *h > 0),
        "a robot kept moving while the planner was unreachable: {holds:?}"
    );
    // the reports the cut swallowed took sightings with them: the planner
    // noticed the gap in their numbers and asked for the robots' full state
    assert!(
        h.coord
            .stderr()
            .contains("reports missed: asking for its full state"),
        "the planner never noticed the reports lost in the cut: {}",
        h.coord.stderr()
    );
    for s in [&a, &b] {
        assert!(
            s["unlinked"].as_u64() >= Some(1),
            "the cut went unnoticed: {s}"
        );
        assert!(
            s["linked"].as_u64() >= Some(2),
            "the link never came back: {s}"
        );
    }
    assert!(
        u64::from(during.satisfied) < total && satisfied > u64::from(during.satisfied),
        "no progress after the link came back: {}/{total} then {satisfied}/{total}",
        during.satisfied
    );
}

#[test]
fn an_operator_stop_engaged_while_the_link_is_down_arrives_when_it_returns() {
    use iceoryx2::prelude::ipc;
    use shared_types::{Header, OperatorStop};
    let dir = scratch("twoh-estop");
    let run = RunId::fresh("twohestop");
    let _files = Domains(run.clone());
    let certs = make_certs(&dir);
    let port = free_port();
    let cable = Cable::to(port);
    let relay_a = Logged::start(
        &dir,
        "relay-a",
        relay(&run, "robots", 1, &certs, Ep::Listen(port)),
        Some("ha"),
    );
    let relay_b = Logged::start(
        &dir,
        "relay-b",
        relay(&run, "planner", 1, &certs, Ep::Connect(cable.port)),
        Some("hb"),
    );
    assert!(
        relay_b.wait_line("LINKED", Duration::from_secs(20)),
        "{}",
        relay_b.stderr()
    );
    let ha = RunId::in_domain(run.as_str(), Some("ha")).expect("valid");
    let hb = RunId::in_domain(run.as_str(), Some("hb")).expect("valid");
    let bus_a = bus::Bus::<ipc::Service>::join(&ha, "test-hal").expect("bus a");
    let bus_b = bus::Bus::<ipc::Service>::join(&hb, "test-operator").expect("bus b");
    let estop_a = bus_a
        .subscriber::<OperatorStop>(bus::Topic::Estop)
        .expect("HAL's estop reader");
    let mut estop_b = bus_b
        .publisher::<OperatorStop>(bus::Topic::Estop)
        .expect("operator");
    let send = |tx: &mut bus::Tx<ipc::Service, OperatorStop>, engaged: bool| {
        tx.publish(|m, seq| *m = OperatorStop::new(Header::new(1, seq, 0), engaged, "test"))
            .expect("publish");
    };
    let engaged_seen = |rx: &bus::Rx<ipc::Service, OperatorStop>, want: u8, timeout: Duration| {
        let start = Instant::now();
        while start.elapsed() < timeout {
            let mut last = None;
            let _ = rx.drain(|m| last = Some(m.engaged));
            if last == Some(want) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    };
    send(&mut estop_b, false);
    assert!(
        engaged_seen(&estop_a, 0, Duration::from_secs(5)),
        "the release never crossed"
    );
    cable.cut();
    assert!(
        relay_b.wait_line("UNLINKED", Duration::from_secs(10)),
        "the cut went unnoticed: {}",
        relay_b.stderr()
    );
    // engaged once, while nobody on the robot host can hear it
    send(&mut estop_b, true);
    std::thread::sleep(Duration::from_millis(300));
    cable.restore();
    assert!(
        engaged_seen(&estop_a, 1, Duration::from_secs(10)),
        "the stop engaged during the outage never reached the robot host: {}",
        relay_a.stderr()
    );
}
