//! `elhplan-coordinator`: the deployable planner. Joins a run whose HAL
//! provider (simulator or hardware bridge) and agents were started
//! elsewhere, plans until the provider reports the episode done, and prints
//! what it cost. No launcher, no plots: what a deployment links.

use anyhow::Context;
use clap::Parser;
use coordinator::planner::{PlannerConfig, PlannerMode};
use coordinator::runtime::{ClockMode, CoordinatorConfig, run_coordinator};
use coordinator::setup::ReasonerArgs;
use shared_types::bus::RunId;
use std::time::Duration;

/// The ELHPlan coordinator of one run.
#[derive(Parser, Debug)]
#[command(name = "elhplan-coordinator", version)]
struct Args {
    /// Run id the HAL provider and the agents use (`[a-z0-9-]{1,24}`).
    #[arg(long)]
    run_id: String,
    /// Planner mode.
    #[arg(long, default_value = "elhplan", value_parser = parse_mode)]
    planner: PlannerMode,
    #[command(flatten)]
    reasoner: ReasonerArgs,
    /// Clock mode of the run; must match what the HAL provider announces.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    clock: ClockMode,
    /// Seconds to wait for the task brief.
    #[arg(long, default_value_t = 120)]
    brief_timeout_s: u64,
}

fn parse_mode(s: &str) -> Result<PlannerMode, String> {
    s.parse::<PlannerMode>().map_err(|e| e.to_string())
}

fn main() -> anyhow::Result<()> {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    let _ = shared_types::bus::shutdown_flag();
    let args = Args::parse();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(coordinate(args))
}

async fn coordinate(args: Args) -> anyhow::Result<()> {
    let config = CoordinatorConfig {
        run: RunId::new(&args.run_id)?,
        clock: args.clock,
        planner: PlannerConfig::for_mode(args.planner),
        brief_timeout: Duration::from_secs(args.brief_timeout_s),
        silence_timeout: Duration::from_secs(120),
    };
    let reasoner = args.reasoner.make_reasoner()?;
    let outcome = run_coordinator(config, reasoner, None, None)
        .await
        .context("coordinating the run")?;
    println!("{}", outcome.summary());
    Ok(())
}
