//! `elhplan-agent`: the runtime of one robot of a run, between the HAL
//! (simulator or hardware bridge) and the coordinator.

use agent_runtime::runtime::RuntimeError;
use agent_runtime::{AgentRuntime, ClockMode, Motion, RuntimeConfig};
use anyhow::Context;
use clap::Parser;
use shared_types::RobotId;
use shared_types::bus::{Bus, BusError, RunId};
use std::time::Duration;

/// One robot's control loop: navigation and skill execution on the bus of a run.
#[derive(Debug, Parser)]
#[command(name = "elhplan-agent", version)]
struct Args {
    /// Run id (`[a-z0-9-]{1,24}`): selects the bus of the run.
    #[arg(long)]
    run_id: String,
    /// Robot index, `0..robots`.
    #[arg(long, default_value_t = 0)]
    robot: u8,
    /// Clock mode; must match the one the HAL provider announces in the brief.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    clock: ClockMode,
    /// Loop rate in realtime mode.
    #[arg(long, default_value_t = 100.0)]
    rate_hz: f64,
    /// Seconds to wait for the task brief.
    #[arg(long, default_value_t = 30.0)]
    brief_timeout_s: f64,
    /// Realtime: SCHED_FIFO priority of the loop (0 keeps the default scheduler).
    #[arg(long, default_value_t = 50)]
    rt_priority: i32,
    /// The site file the HAL provider serves (`site.json`): its occupancy
    /// map is laid over the brief's grid. Needed when the brief comes from a
    /// site (its `map_digest` is not 0), refused when it does not.
    #[arg(long)]
    site: Option<std::path::PathBuf>,
    /// Write the receive/drop counters (JSON) here when the loop stops, so
    /// the launcher can put every dropped message into the episode's results.
    #[arg(long)]
    metrics: Option<std::path::PathBuf>,
    /// How the base is driven: `velocity` every frame, or `waypoint` (the
    /// path's next waypoint, for a HAL whose robot navigates itself, such
    /// as `elhplan-ros2 --waypoints nav2`).
    #[arg(long, value_enum, default_value_t = Motion::Velocity)]
    motion: Motion,
}

fn main() -> anyhow::Result<()> {
    shared_types::logging::init_logging("info");
    let args = Args::parse();
    // Register SIGINT/SIGTERM before anything can block.
    let _ = shared_types::bus::shutdown_flag();
    // Started by a launcher: stop when it is gone (no orphans).
    shared_types::bus::exit_with_parent(Duration::from_secs(1));
    let run = RunId::new(&args.run_id)?;
    // Started by hand or not: stop (after a hold-still) once the HAL
    // provider this robot runs on is gone.
    shared_types::bus::exit_when_gone(
        &run,
        "the HAL provider",
        shared_types::bus::is_hal_node,
        Duration::from_secs(1),
    );
    let robot = RobotId(args.robot);
    let bus = Bus::<iceoryx2::prelude::ipc::Service>::join(&run, &format!("agent{}", args.robot))
        .context("joining the run's bus")?;
    let mut config = RuntimeConfig {
        clock: args.clock,
        rate_hz: args.rate_hz,
        brief_timeout: Duration::from_secs_f64(args.brief_timeout_s.max(0.0)),
        realtime_priority: (args.rt_priority > 0).then_some(args.rt_priority),
        agent: agent_runtime::AgentConfig::with_site(args.site.as_deref())?,
        ..RuntimeConfig::default()
    };
    config.agent.exec.motion = args.motion;
    let mut rt = match AgentRuntime::new(bus, robot, config) {
        Ok(rt) => rt,
        // Another live process holds this robot's motor slot: say so and
        // exit with the status the launcher ends the episode on (a restart
        // would only be refused again while the holder drives the robot).
        Err(e @ RuntimeError::Bus(BusError::Squatted { .. })) => {
            tracing::error!("starting the agent runtime: {e}");
            std::process::exit(shared_types::bus::EXIT_SLOT_HELD);
        }
        Err(e) => return Err(e).context("starting the agent runtime"),
    };
    tracing::info!(run = %run, robot = args.robot, clock = ?args.clock, motion = ?args.motion, "agent running");
    rt.run().context("agent loop")?;
    let c = rt.agent().counters();
    let period = rt.period_stats();
    tracing::info!(
        period_p50_us = period.p50_us,
        period_p99_us = period.p99_us,
        period_max_us = period.max_us,
        overruns = period.overruns,
        iterations = period.count,
        cpu_s = shared_types::rt::cpu_seconds(None).unwrap_or(f64::NAN),
        "loop timing"
    );
    tracing::info!(
        frames = c.frames,
        frames_invalid = c.frames_invalid,
        commands = c.commands_accepted,
        stale = c.commands_stale,
        invalid = c.commands_invalid,
        implausible = c.commands_implausible,
        heartbeats = c.heartbeats,
        full_states = c.full_states,
        loop_counters = ?rt.counters(),
        "agent stopped cleanly"
    );
    if let Some(path) = &args.metrics {
        // atomic: a full disk leaves no 0-byte metrics for the launcher to read
        shared_types::outfile::write_atomic(path, c.to_json().as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
