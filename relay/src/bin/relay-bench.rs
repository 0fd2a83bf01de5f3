//! What a zenoh hop costs a planning loop: robots report at a fixed rate,
//! a stand-in coordinator answers each report with an action at once, and
//! the bench times the report hop, the action hop and the round trip
//!
//! * `iceoryx2`: robots and coordinator on one bus (one host), with the
//!   wake-ups a real agent and coordinator use;
//! * `zenoh`: robots on bus domain A, the coordinator on bus domain B, two
//!   `elhplan-zenoh` processes between them over loopback QUIC with TLS (or TCP with
//!   `--insecure-tcp`), as two hosts would run them.
//!
//! Both sides share this machine's monotonic clock, so each hop is timed
//! one way (publish stamp to read). A report with no action within 1 s is
//! lost. The relays' CPU is read from `/proc` over the zenoh run.
//!
//!   relay-bench [--robots 4] [--reports 2500] [--rate-hz 100] [--insecure-tcp]

use anyhow::{Context, Result, bail};
use clap::Parser;
use iceoryx2::prelude::ipc;
use shared_types::bus::{Bus, RunId, Topic, remove_run_files};
use shared_types::ids::RobotId;
use shared_types::{ActionCommand, AgentReport, monotonic_ns};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Time the zenoh hop against the local bus.
#[derive(Parser, Debug)]
#[command(name = "relay-bench")]
struct Args {
    /// Robots reporting at once.
    #[arg(long, default_value_t = 4)]
    robots: u8,
    /// Reports per robot.
    #[arg(long, default_value_t = 2500)]
    reports: u64,
    /// Reports per second per robot.
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
    /// Plain TCP between the relays instead of TLS.
    #[arg(long)]
    insecure_tcp: bool,
}

/// Latencies of one run, µs.
#[derive(Default)]
struct Times {
    report: Vec<f64>,
    action: Vec<f64>,
    round: Vec<f64>,
    lost: u64,
}

fn us_since(stamp_ns: u64) -> f64 {
    monotonic_ns().saturating_sub(stamp_ns) as f64 / 1000.0
}

/// The stand-in coordinator: each report answered by an action at once.
fn echo(run: RunId, robots: u8, stop: Arc<AtomicBool>) -> Result<Vec<f64>> {
    let bus = Bus::<ipc::Service>::join(&run, "bench-coordinator")?;
    let wake = bus.wait_point(Topic::WakeCoordinator)?;
    let mut ports = Vec::new();
    for r in 0..robots {
        let r = RobotId(r);
        ports.push((
            bus.subscriber::<AgentReport>(Topic::Report(r))?,
            bus.publisher::<ActionCommand>(Topic::Action(r))?,
            bus.waker(Topic::WakeRobot(r))?,
        ));
    }
    let mut hops = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        wake.wait(Duration::from_millis(10))?;
        for (rx, tx, waker) in &mut ports {
            let mut got = Vec::new();
            rx.drain(|m| {
                hops.push(us_since(m.header.stamp_ns));
                got.push((m.robot, m.header.tick));
            })?;
            for (robot, tick) in got {
                tx.publish(|c, seq| {
                    c.header.seq = seq;
                    c.header.tick = tick;
                    c.header.stamp_ns = monotonic_ns();
                    c.robot = robot;
                    c.command_seq = tick as u32;
                })?;
                waker.wake()?;
            }
        }
    }
    Ok(hops)
}

/// The robots: every period one report each, then each robot's action.
fn robots_side(run: &RunId, args: &Args, times: &mut Times) -> Result<()> {
    let bus = Bus::<ipc::Service>::join(run, "bench-robots")?;
    let wake_coord = bus.waker(Topic::WakeCoordinator)?;
    let mut ports = Vec::new();
    for r in 0..args.robots {
        let r = RobotId(r);
        ports.push((
            bus.publisher_nonblocking::<AgentReport>(Topic::Report(r))?,
            bus.subscriber::<ActionCommand>(Topic::Action(r))?,
            bus.wait_point(Topic::WakeRobot(r))?,
        ));
    }
    let mut fds: Vec<libc::pollfd> = ports
        .iter()
        .map(|(_, _, w)| shared_types::rt::readable(w.raw_fd()))
        .collect();
    let period = Duration::from_secs_f64(1.0 / args.rate_hz.max(1.0));
    let start = Instant::now();
    let mut sent = vec![0u64; ports.len()];
    for i in 1..=args.reports {
        let due = start + period.mul_f64(i as f64);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        for (r, (tx, _, _)) in ports.iter_mut().enumerate() {
            sent[r] = monotonic_ns();
            tx.publish(|m, seq| {
                m.header.seq = seq;
                m.header.tick = i;
                m.header.stamp_ns = sent[r];
                m.robot = r as u8;
            })?;
        }
        wake_coord.wake()?;
        let mut answered = vec![false; ports.len()];
        let give_up = Instant::now() + Duration::from_secs(1);
        while answered.iter().any(|a| !a) && Instant::now() < give_up {
            shared_types::rt::poll_readable(&mut fds, Duration::from_millis(5))?;
            for (r, (_, rx, w)) in ports.iter().enumerate() {
                let _ = w.try_consume();
                rx.drain(|c| {
                    if c.header.tick == i {
                        times.action.push(us_since(c.header.stamp_ns));
                        times.round.push(us_since(sent[r]));
                        answered[r] = true;
                    }
                })?;
            }
        }
        times.lost += answered.iter().filter(|a| !**a).count() as u64;
    }
    Ok(())
}

/// One measured run: the coordinator on `coord_run`, robots on `robot_run`.
fn measure(robot_run: &RunId, coord_run: &RunId, args: &Args) -> Result<Times> {
    let stop = Arc::new(AtomicBool::new(false));
    let (run, robots, flag) = (coord_run.clone(), args.robots, stop.clone());
    let echo = std::thread::spawn(move || echo(run, robots, flag));
    std::thread::sleep(Duration::from_millis(300));
    let mut times = Times::default();
    let result = robots_side(robot_run, args, &mut times);
    stop.store(true, Ordering::Relaxed);
    times.report = echo
        .join()
        .map_err(|_| anyhow::anyhow!("echo thread panicked"))??;
    result?;
    Ok(times)
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

struct Relays(Vec<Child>);

impl Drop for Relays {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn start_relays(id: &str, args: &Args, dir: &std::path::Path) -> Result<Relays> {
    let exe = std::env::current_exe()?;
    let bin_dir = exe.parent().context("bench binary has no folder")?;
    let relay = bin_dir.join("elhplan-zenoh");
    if !relay.is_file() {
        bail!(
            "{} is missing: cargo build --release -p elhplan-zenoh",
            relay.display()
        );
    }
    std::fs::create_dir_all(dir)?;
    if !args.insecure_tcp {
        elhplan_zenoh::certs::make(dir, &["robots", "planner"], &[])?;
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let proto = if args.insecure_tcp { "tcp" } else { "quic" };
    let ep = format!("{proto}/127.0.0.1:{port}");
    let mut children = Relays(Vec::new());
    for (side, domain, me, peer, flag) in [
        ("robots", "ra", "robots", "planner", "--listen"),
        ("planner", "rb", "planner", "robots", "--connect"),
    ] {
        let mut c = Command::new(&relay);
        c.env(shared_types::bus::BUS_DOMAIN_ENV, domain)
            .args(["--run-id", id, "--side", side])
            .args(["--robots", &format!("0-{}", args.robots - 1)])
            .args([flag, &ep]);
        if args.insecure_tcp {
            c.arg("--insecure-tcp");
        } else {
            let f = |n: &str| dir.join(n).display().to_string();
            c.args(["--tls-ca", &f("ca.pem")])
                .args(["--tls-cert", &f(&format!("{me}.pem"))])
                .args(["--tls-key", &f(&format!("{me}.key"))])
                .args(["--peer-name", peer]);
        }
        let log = std::fs::File::create(dir.join(format!("relay-{side}.log")))?;
        children.0.push(
            c.stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(log)
                .spawn()?,
        );
    }
    // both must have linked before anything is timed
    let out = children.0[1].stdout.take().context("relay stdout")?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            if line == "LINKED" {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(20)).with_context(|| {
        format!(
            "the relays did not link within 20 s (see {}/relay-*.log)",
            dir.display()
        )
    })?;
    Ok(children)
}

fn main() -> Result<()> {
    let args = Args::parse();
    anyhow::ensure!(
        (1..=shared_types::MAX_ROBOTS as u8).contains(&args.robots),
        "--robots: 1 to {}",
        shared_types::MAX_ROBOTS
    );
    let local = RunId::fresh("rbench");
    let mut base = measure(&local, &local, &args)?;
    remove_run_files(&local);

    let id = RunId::fresh("rbenchz");
    let dir: PathBuf = std::env::temp_dir().join(format!("elh-relay-bench-{}", id.as_str()));
    let relays = start_relays(id.as_str(), &args, &dir)?;
    let pids: Vec<u32> = relays.0.iter().map(Child::id).collect();
    let cpu0: Vec<f64> = pids
        .iter()
        .map(|p| shared_types::rt::cpu_seconds(Some(*p)).unwrap_or(0.0))
        .collect();
    let t0 = Instant::now();
    let ra = RunId::in_domain(id.as_str(), Some("ra"))?;
    let rb = RunId::in_domain(id.as_str(), Some("rb"))?;
    let mut z = measure(&ra, &rb, &args)?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu: Vec<f64> = pids
        .iter()
        .zip(&cpu0)
        .map(|(p, c0)| shared_types::rt::cpu_seconds(Some(*p)).unwrap_or(0.0) - c0)
        .collect();
    drop(relays);
    for r in [&ra, &rb] {
        remove_run_files(r);
    }
    let _ = std::fs::remove_dir_all(&dir);

    let link = if args.insecure_tcp { "tcp" } else { "quic+tls" };
    println!(
        "{} robots x {} reports at {} Hz each, zenoh over loopback {link}",
        args.robots, args.reports, args.rate_hz
    );
    println!(
        "{:<22} {:>10} {:>10} {:>10}",
        "path", "median_us", "p99_us", "max_us"
    );
    let row = |name: &str, v: &mut Vec<f64>| {
        let (m, p, x) = (pct(v, 0.5), pct(v, 0.99), pct(v, 1.0));
        println!("{name:<22} {m:>10.1} {p:>10.1} {x:>10.1}");
        (m, p)
    };
    let rb0 = row("report hop, iceoryx2", &mut base.report);
    let rz = row("report hop, zenoh", &mut z.report);
    let ab0 = row("action hop, iceoryx2", &mut base.action);
    let az = row("action hop, zenoh", &mut z.action);
    row("round trip, iceoryx2", &mut base.round);
    row("round trip, zenoh", &mut z.round);
    println!(
        "added by zenoh per hop: report +{:.1} us median / +{:.1} us p99, action +{:.1} / +{:.1}",
        rz.0 - rb0.0,
        rz.1 - rb0.1,
        az.0 - ab0.0,
        az.1 - ab0.1
    );
    let sent = args.reports * u64::from(args.robots);
    println!(
        "reports sent {sent}: answered {} over iceoryx2 ({} lost), {} over zenoh ({} lost)",
        sent - base.lost,
        base.lost,
        sent - z.lost,
        z.lost
    );
    println!(
        "relay CPU over {wall:.1} s: robots side {:.2} s, planner side {:.2} s = {:.2} % of a core per robot per relay",
        cpu[0],
        cpu[1],
        100.0 * (cpu[0] + cpu[1]) / 2.0 / wall / f64::from(args.robots)
    );
    Ok(())
}
