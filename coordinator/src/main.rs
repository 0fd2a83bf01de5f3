//! `elhplan-coordinator`: the deployable planner. Joins a run whose HAL
//! provider (simulator or hardware bridge) and agents were started
//! elsewhere, plans until the provider reports the episode done, and prints
//! what it cost. No launcher, no plots: what a deployment links.

use clap::Parser;
use coordinator::setup::CoordinateArgs;

/// The ELHPlan coordinator of one run.
#[derive(Parser, Debug)]
#[command(name = "elhplan-coordinator", version)]
struct Args {
    #[command(flatten)]
    coordinate: CoordinateArgs,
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
    let summary = rt.block_on(args.coordinate.coordinate())?;
    println!("{summary}");
    Ok(())
}
