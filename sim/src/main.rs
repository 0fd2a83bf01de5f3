//! `elhplan-sim`: serves the robot HAL of one run over iceoryx2 (lockstep
//! or realtime), writes metrics and an SVG at the end; also regenerates and
//! lists the task suites.

use anyhow::{Context, Result, bail};
use clap::Parser;
use iceoryx2::prelude::ipc;
use shared_types::bus::{RunId, shutdown_flag};
use shared_types::task::Suite;
use sim::server::{ClockMode, ServerConfig, SimServer};
use sim::{World, WorldConfig, suite};
use std::path::PathBuf;
use std::time::Duration;

/// rapier3d household simulator serving the ELHPlan robot HAL.
#[derive(Debug, Parser)]
#[command(name = "elhplan-sim", version)]
struct Args {
    /// Run id: every service lives under elhplan/<run-id>/.
    #[arg(long)]
    run_id: Option<String>,
    /// Task file (JSON).
    #[arg(long, conflicts_with = "suite")]
    task: Option<PathBuf>,
    /// A site (a ROS map plus a semantic file, `elhplan site check`) instead
    /// of a generated house.
    #[arg(long, conflicts_with_all = ["suite", "task"])]
    site: Option<PathBuf>,
    /// Built-in suite to take the task from.
    #[arg(long, value_enum)]
    suite: Option<Suite>,
    /// Index into the suite.
    #[arg(long, default_value_t = 0)]
    index: usize,
    /// Team size (overrides the task).
    #[arg(long)]
    robots: Option<u8>,
    /// House seed (overrides the task).
    #[arg(long)]
    seed: Option<u64>,
    /// Horizon in frames (overrides the task).
    #[arg(long)]
    horizon: Option<u32>,
    /// Clock mode.
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockMode,
    /// Realtime speed-up factor (finite, above 0).
    #[arg(long, default_value_t = 1.0, value_parser = sim::parse_speedup)]
    speedup: f32,
    /// Seconds a robot that sends nothing (not even a keepalive, which live
    /// agents send every 100 ms) is waited for in lockstep before the tick
    /// steps without it.
    #[arg(long, default_value_t = sim::server::DEFAULT_STALL_TIMEOUT.as_secs_f64())]
    stall_timeout_s: f64,
    /// Milliseconds to stay up after the final status.
    #[arg(long, default_value_t = 500)]
    grace_ms: u64,
    /// Run perception every N ticks.
    #[arg(long, default_value_t = 1)]
    perception_every: u32,
    /// Write a top-down SVG with trajectories at the end.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Write episode metrics (JSON) at the end.
    #[arg(long)]
    metrics: Option<PathBuf>,
    /// Record every sample of the run into this MCAP file (`elhplan
    /// inspect` reads it), from before the first frame.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Regenerate the suite files under DIR (e.g. sim/suites) and exit.
    #[arg(long, value_name = "DIR")]
    write_suites: Option<PathBuf>,
    /// List the tasks of the suites and exit.
    #[arg(long)]
    list: bool,
}

fn main() -> Result<()> {
    shared_types::logging::init_logging("info");
    let args = Args::parse();
    if let Some(dir) = &args.write_suites {
        let paths = suite::write_suites(dir)?;
        println!("wrote {} task files under {}", paths.len(), dir.display());
        return Ok(());
    }
    if args.list {
        for s in [Suite::Transport, Suite::Household] {
            for (i, t) in suite::suite_tasks(s).iter().enumerate() {
                println!(
                    "{:<10} {:>2}  {:<44} robots {} horizon {} goal units {}",
                    s.name(),
                    i,
                    t.name,
                    t.robots,
                    t.horizon,
                    t.goal_units()
                );
            }
        }
        return Ok(());
    }
    let source = match (&args.task, args.suite, &args.site) {
        (_, _, Some(path)) => suite::TaskSource::Site(path),
        (Some(path), _, _) => suite::TaskSource::File(path),
        (None, Some(s), _) => suite::TaskSource::Suite(s, args.index),
        (None, None, None) => bail!("give --task FILE, --suite NAME --index N or --site FILE"),
    };
    let overrides = suite::TaskOverrides {
        robots: args.robots,
        seed: args.seed,
        horizon: args.horizon,
    };
    // The launcher ran this same check before starting us.
    let (spec, house) = suite::prepare_task(&source, overrides).context("checking the task")?;
    let world = World::new(
        house,
        WorldConfig {
            perception_every: args.perception_every,
            ..Default::default()
        },
    );
    let run = match &args.run_id {
        Some(id) => RunId::new(id)?,
        None => RunId::fresh("sim"),
    };
    let max = shared_types::physical::MAX_REALTIME_SPEEDUP;
    if args.clock == ClockMode::Realtime && args.speedup > max {
        bail!(
            "--speedup {}: at most {max} in realtime; beyond it commands expire before the next frame",
            args.speedup
        );
    }
    let cfg = ServerConfig {
        clock: args.clock,
        speedup: args.speedup,
        stall_timeout: Duration::from_secs_f64(args.stall_timeout_s.max(0.001)),
        grace: Duration::from_millis(args.grace_ms),
    };
    let shutdown = shutdown_flag();
    // Started by a launcher: stop when it is gone (no orphans).
    shared_types::bus::exit_with_parent(Duration::from_secs(1));
    // Started by hand or not: stop once every agent and the coordinator that
    // joined are gone (nobody is left to serve).
    shared_types::bus::exit_when_gone(
        &run,
        "every agent and the coordinator",
        |name| {
            name == shared_types::bus::COORDINATOR_NODE || shared_types::bus::is_agent_node(name)
        },
        Duration::from_secs(1),
    );
    tracing::info!(run = %run, task = %spec.name, robots = spec.robots, "serving the HAL");
    let recording = args.record.as_ref().and_then(|path| {
        let opts = record::RecordOptions::new(
            path.clone(),
            usize::from(spec.robots),
            std::collections::BTreeMap::from([
                ("task".to_string(), spec.name.clone()),
                ("seed".to_string(), spec.house.seed.to_string()),
                (
                    "clock".to_string(),
                    format!("{:?}", args.clock).to_lowercase(),
                ),
                ("provider".to_string(), "elhplan-sim".to_string()),
            ]),
        )
        .in_background(args.clock == ClockMode::Realtime);
        record::Recording::start_or_log::<ipc::Service>(&run, &opts)
    });
    let mut server = SimServer::<ipc::Service>::new(&run, world, cfg)?;
    let metrics = server.run(&shutdown)?;
    if let Some(r) = recording {
        r.finish_logged();
    }
    tracing::info!(
        satisfied = metrics.satisfied,
        total = metrics.total,
        frames = metrics.frames,
        "episode over"
    );
    if let Some(path) = &args.metrics {
        let text = serde_json::to_string_pretty(&metrics)?;
        shared_types::outfile::write_atomic(path, (text + "\n").as_bytes())?;
    }
    if let Some(path) = &args.svg {
        sim::svg::write_svg(server.world(), path)?;
    }
    Ok(())
}
