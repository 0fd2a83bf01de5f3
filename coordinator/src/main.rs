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
    shared_types::logging::init_logging("warn");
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
