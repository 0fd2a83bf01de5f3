//! `elhplan`: run an episode (`run`), benchmark planners (`bench`), or serve
//! as the coordinator of a run started elsewhere (`coordinate`, e.g. with a
//! hardware bridge).

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use coordinator::episode::{EpisodeSpec, TaskRef, planner_config, run_episode};
use coordinator::launch::locate_binaries;
use coordinator::planner::PlannerMode;
use coordinator::reasoner::Reasoner;
use coordinator::runtime::{ClockMode, CoordinatorConfig, Progress, run_coordinator};
use shared_types::bus::RunId;
use shared_types::task::Suite;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

#[path = "cli/bench.rs"]
mod bench;
#[path = "cli/report.rs"]
mod report;

#[derive(Parser)]
#[command(
    name = "elhplan",
    version,
    about = "ELHPlan multi-robot planning over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one episode: sim + one agent per robot + the coordinator.
    Run(RunArgs),
    /// Run many episodes and summarise them (the paper's tables and figures).
    Bench(bench::BenchArgs),
    /// Only the coordinator, joining a run whose sim/bridge and agents run elsewhere.
    Coordinate(CoordinateArgs),
}

/// Which reasoner answers planning requests, and how to reach an LLM.
#[derive(Args, Clone, Debug)]
pub struct ReasonerArgs {
    /// `heuristic` (rules, no network) or `llm` (OpenAI-compatible server).
    #[arg(long, default_value = "heuristic")]
    pub reasoner: String,
    /// LLM base URL (default: $OPENAI_BASE_URL or http://127.0.0.1:8080/v1).
    #[arg(long)]
    pub llm_base_url: Option<String>,
    /// LLM model name (default: $ELHPLAN_LLM_MODEL or gpt-4o-mini).
    #[arg(long)]
    pub llm_model: Option<String>,
    /// Per-call timeout in seconds.
    #[arg(long)]
    pub llm_timeout_s: Option<f64>,
    /// Most completion tokens per call.
    #[arg(long)]
    pub llm_max_tokens: Option<u32>,
}

#[derive(Args)]
struct RunArgs {
    /// A task file (JSON; schema in the README). Overrides --suite/--index.
    #[arg(long)]
    task: Option<PathBuf>,
    /// Built-in suite.
    #[arg(long, default_value = "household")]
    suite: String,
    /// Task index in the suite.
    #[arg(long, default_value_t = 0)]
    index: usize,
    /// Team size.
    #[arg(long, default_value_t = 2)]
    robots: u8,
    /// Planner mode: elhplan, stepwise, no-intention, single-action-refine, no-proactive.
    #[arg(long, default_value = "elhplan")]
    planner: String,
    #[command(flatten)]
    reasoner: ReasonerArgs,
    /// lockstep (deterministic, as fast as possible) or realtime (wall clock).
    #[arg(long, default_value = "lockstep")]
    clock: String,
    /// Realtime speed-up factor.
    #[arg(long, default_value_t = 1.0)]
    speedup: f32,
    /// Seed override for the house.
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory (metrics JSON, trajectory SVG, logs).
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
    /// Wall-clock limit for the episode, seconds.
    #[arg(long, default_value_t = 900)]
    timeout_s: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct CoordinateArgs {
    /// Run id the sim/bridge and agents use.
    #[arg(long)]
    run_id: String,
    /// Planner mode.
    #[arg(long, default_value = "elhplan")]
    planner: String,
    #[command(flatten)]
    reasoner: ReasonerArgs,
    /// Clock mode of the run.
    #[arg(long, default_value = "lockstep")]
    clock: String,
}

pub(crate) fn parse_suite(s: &str) -> anyhow::Result<Suite> {
    match s {
        "transport" => Ok(Suite::Transport),
        "household" => Ok(Suite::Household),
        other => anyhow::bail!("unknown suite `{other}` (transport|household)"),
    }
}

pub(crate) fn parse_mode(s: &str) -> anyhow::Result<PlannerMode> {
    s.parse::<PlannerMode>().map_err(|e| anyhow::anyhow!("{e}"))
}

pub(crate) fn parse_clock(s: &str) -> anyhow::Result<ClockMode> {
    s.parse::<ClockMode>().map_err(|e| anyhow::anyhow!(e))
}

/// Builds the reasoner the flags ask for.
pub(crate) fn make_reasoner(args: &ReasonerArgs) -> anyhow::Result<Arc<dyn Reasoner>> {
    match args.reasoner.as_str() {
        "heuristic" => Ok(Arc::new(coordinator::heuristic::HeuristicReasoner::new())),
        "llm" => {
            let mut cfg = coordinator::llm::LlmConfig::default();
            if let Some(url) = &args.llm_base_url {
                cfg.base_url = url.clone();
            }
            if let Some(model) = &args.llm_model {
                cfg.model = model.clone();
            }
            if let Some(t) = args.llm_timeout_s {
                cfg.timeout_ms = (t * 1000.0) as u64;
            }
            if let Some(n) = args.llm_max_tokens {
                cfg.max_tokens = Some(n);
            }
            let cases = Arc::new(coordinator::memory::CaseLibrary::load());
            let codec = Arc::new(coordinator::llm::CoreCodec::new(cases));
            let fallback: Arc<dyn Reasoner> =
                Arc::new(coordinator::heuristic::HeuristicReasoner::new());
            Ok(Arc::new(
                coordinator::llm::LlmReasoner::new(cfg, codec, Some(fallback))
                    .context("LLM reasoner")?,
            ))
        }
        other => anyhow::bail!("unknown reasoner `{other}` (heuristic|llm)"),
    }
}

fn init_tracing() {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

async fn cmd_run(args: RunArgs) -> anyhow::Result<()> {
    let task = match &args.task {
        Some(p) => TaskRef::File(p.clone()),
        None => TaskRef::Suite {
            suite: parse_suite(&args.suite)?,
            index: args.index,
        },
    };
    let spec = EpisodeSpec {
        task,
        robots: args.robots,
        seed: args.seed,
        trial: 0,
        planner: planner_config(parse_mode(&args.planner)?),
        clock: parse_clock(&args.clock)?,
        out_dir: args.out.clone(),
        timeout: Duration::from_secs(args.timeout_s),
        speedup: args.speedup,
        extra_sim_args: Vec::new(),
    };
    let reasoner = make_reasoner(&args.reasoner)?;
    let bins = locate_binaries()?;
    let (tx, rx) = tokio::sync::watch::channel(Progress::default());
    let bar = (!args.quiet).then(|| report::progress_bar(rx));
    let result = run_episode(&spec, &bins, reasoner, Some(tx)).await;
    if let Some(bar) = bar {
        bar.await.ok();
    }
    std::fs::create_dir_all(&args.out)?;
    let path = args.out.join("metrics.json");
    std::fs::write(&path, serde_json::to_string_pretty(&result)?)?;
    report::print_episode(&result);
    println!("metrics: {}", path.display());
    let svg = args.out.join("trajectories.svg");
    if svg.exists() {
        println!("trajectories: {}", svg.display());
    }
    if let Some(e) = &result.error {
        if shared_types::bus::shutdown_requested() {
            eprintln!("interrupted: children stopped, the run's shared memory removed");
            std::process::exit(130);
        }
        anyhow::bail!("episode failed: {e}");
    }
    Ok(())
}

async fn cmd_coordinate(args: CoordinateArgs) -> anyhow::Result<()> {
    let config = CoordinatorConfig {
        run: RunId::new(&args.run_id)?,
        clock: parse_clock(&args.clock)?,
        planner: planner_config(parse_mode(&args.planner)?),
        brief_timeout: Duration::from_secs(120),
        silence_timeout: Duration::from_secs(120),
    };
    let reasoner = make_reasoner(&args.reasoner)?;
    let outcome = run_coordinator(config, reasoner, None, None).await?;
    let usage = outcome.metrics.total_usage();
    println!(
        "episode done at tick {}: {}/{} goal units, {} reasoner calls, {} tokens{}, {} commands",
        outcome.status.header.tick,
        outcome.status.satisfied,
        outcome.status.total,
        outcome.metrics.total_calls(),
        usage.total(),
        if usage.estimated { " (estimated)" } else { "" },
        outcome.commands
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    init_tracing();
    // Our own SIGINT/SIGTERM handling: loops see the flag and stop cleanly,
    // children are stopped and the run's shared memory removed.
    let _ = shared_types::bus::shutdown_flag();
    let cli = Cli::parse();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async {
        match cli.command {
            Command::Run(a) => cmd_run(a).await,
            Command::Bench(a) => bench::cmd_bench(a).await,
            Command::Coordinate(a) => cmd_coordinate(a).await,
        }
    })
}
