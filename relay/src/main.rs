//! `elhplan-zenoh`: one per host of a run that spans hosts. On the robot
//! host it sends reports, the brief and the status to the planner host and
//! brings actions (and operator stops) back; on the planner host the
//! reverse. Prints `RELAY {json}` (its counts) when it stops.

use anyhow::{Context, Result};
use clap::Parser;
use elhplan_zenoh::{LinkConfig, Relay, RelaySpec, Side, TlsFiles};
use shared_types::MAX_ROBOTS;
use shared_types::bus::{self, RunId, shutdown_flag};
use shared_types::ids::RobotId;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How long a relay whose run ended may take to stop cleanly.
const EXIT_GRACE: Duration = Duration::from_secs(5);

/// Relay a run's planning services between this host's bus and zenoh.
#[derive(Parser, Debug)]
#[command(name = "elhplan-zenoh")]
struct Args {
    /// Run id (the same on every host of the run).
    #[arg(long)]
    run_id: String,
    /// Which host this is: `robots` (HAL and agents here) or `planner`
    /// (the coordinator here).
    #[arg(long, value_enum)]
    side: Side,
    /// Robots whose reports and actions cross: `0-2` or `0,3`.
    #[arg(long, default_value = "0-1")]
    robots: String,
    /// Listen for the far relay here (zenoh endpoint, `quic/HOST:PORT`);
    /// repeatable.
    #[arg(long)]
    listen: Vec<String>,
    /// Connect to the far relay here; retried until it answers and after
    /// the link drops. Repeatable.
    #[arg(long)]
    connect: Vec<String>,
    /// PEM certificate authority both hosts trust.
    #[arg(long, requires_all = ["tls_cert", "tls_key"])]
    tls_ca: Option<PathBuf>,
    /// PEM certificate of this host (signed by `--tls-ca`).
    #[arg(long, requires = "tls_ca")]
    tls_cert: Option<PathBuf>,
    /// PEM private key of this host.
    #[arg(long, requires = "tls_ca")]
    tls_key: Option<PathBuf>,
    /// Common name of the far host's certificate to admit; repeatable.
    #[arg(long)]
    peer_name: Vec<String>,
    /// Run over plain TCP without TLS: anyone who reaches the port may
    /// publish and read the run's routes. For a trusted lab network only.
    #[arg(long, conflicts_with = "tls_ca")]
    insecure_tcp: bool,
    /// Print the counts every this many seconds (0: only at the end).
    #[arg(long, default_value_t = 0.0)]
    stats_every_s: f64,
}

/// `0-2,5` as robot ids, each below the build's team limit.
fn parse_robots(s: &str) -> Result<Vec<RobotId>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let n = |x: &str| -> Result<u8> {
            let v: usize = x
                .parse()
                .with_context(|| format!("--robots `{s}`: `{x}` is not a robot number"))?;
            anyhow::ensure!(
                v < MAX_ROBOTS,
                "--robots `{s}`: robot {v} is beyond this build's {MAX_ROBOTS} robots"
            );
            Ok(v as u8)
        };
        let (lo, hi) = (n(lo)?, n(hi)?);
        anyhow::ensure!(lo <= hi, "--robots `{s}`: `{part}` runs backwards");
        out.extend((lo..=hi).map(RobotId));
    }
    out.sort_unstable_by_key(|r| r.0);
    out.dedup();
    anyhow::ensure!(!out.is_empty(), "--robots `{s}` names no robot");
    Ok(out)
}

fn main() -> Result<()> {
    shared_types::logging::init_logging("info,zenoh=warn");
    let args = Args::parse();
    let run = RunId::new(&args.run_id)?;
    let robots = parse_robots(&args.robots)?;
    let tls = match (&args.tls_ca, &args.tls_cert, &args.tls_key) {
        (Some(ca), Some(cert), Some(key)) => Some(TlsFiles {
            ca: ca.clone(),
            cert: cert.clone(),
            key: key.clone(),
        }),
        _ if args.insecure_tcp => None,
        _ => anyhow::bail!(
            "give --tls-ca, --tls-cert and --tls-key (and --peer-name), or --insecure-tcp for plain TCP on a trusted network"
        ),
    };
    let link = LinkConfig {
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        tls,
        peers: args.peer_name.clone(),
    };
    link.check()?;
    if args.insecure_tcp {
        tracing::warn!("plain TCP: the link is neither encrypted nor authenticated");
    }
    let shutdown = shutdown_flag();
    bus::exit_with_parent(Duration::from_secs(1));
    // Stop once the local half of the run is gone: the HAL on a robot host,
    // the coordinator on the planner host (after each was seen). The grace
    // covers a send blocked on a far side that vanished first (until the
    // link's lease ends it) and the session's close.
    match args.side {
        Side::Robots => bus::exit_when_gone(&run, "the HAL", bus::is_hal_node, EXIT_GRACE),
        Side::Planner => bus::exit_when_gone(
            &run,
            "the coordinator",
            |n| n == bus::COORDINATOR_NODE,
            EXIT_GRACE,
        ),
    };
    let relay = Relay::start(RelaySpec {
        run: run.clone(),
        side: args.side,
        robots: robots.clone(),
        link,
    })
    .with_context(|| format!("cannot start the {} relay of run `{run}`", args.side))?;
    tracing::info!(
        run = %run,
        side = %args.side,
        robots = robots.len(),
        domain = run.domain().unwrap_or("default"),
        "relaying"
    );
    println!("READY");
    let mut linked = false;
    let every = (args.stats_every_s > 0.0).then(|| Duration::from_secs_f64(args.stats_every_s));
    let mut last = Instant::now();
    while !shutdown.load(Ordering::Relaxed) && relay.is_running() {
        std::thread::sleep(Duration::from_millis(20));
        if relay.is_linked() != linked {
            linked = !linked;
            println!("{}", if linked { "LINKED" } else { "UNLINKED" });
        }
        if every.is_some_and(|e| last.elapsed() >= e) {
            last = Instant::now();
            println!("RELAY {}", serde_json::to_string(&relay.stats())?);
        }
    }
    let running = relay.is_running();
    let stats = relay.stop();
    println!("RELAY {}", serde_json::to_string(&stats)?);
    anyhow::ensure!(
        running,
        "a relay thread stopped on its own (see the log above)"
    );
    Ok(())
}
