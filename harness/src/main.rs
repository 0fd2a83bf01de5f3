//! `elhplan`: run an episode (`run`), benchmark planners (`bench`), or serve
//! as the coordinator of a run started elsewhere (`coordinate`, e.g. with a
//! hardware bridge), or stop every robot of a run (`estop`).

use clap::{Args, Parser, Subcommand};
use coordinator::planner::PlannerConfig;
use coordinator::planner::PlannerMode;
use coordinator::runtime::{ClockMode, Progress};
use coordinator::setup::{CoordinateArgs, ReasonerArgs};
use harness::episode::{EpisodeSpec, Runner, TaskRef, fresh_run_id};
use harness::launch::locate_binaries;
use harness::prepare::{BadInput, OutLock};
use harness::supervise::{RestartPolicy, Supervision};
use shared_types::bus::RunId;
use shared_types::task::Suite;
use std::path::PathBuf;
use std::time::Duration;

#[path = "cli/bench.rs"]
mod bench;
#[path = "cli/estop.rs"]
mod estop;
#[path = "cli/files.rs"]
mod files;
#[path = "cli/replay.rs"]
mod replay;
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
    Coordinate(CoordinateCli),
    /// Remove what dead runs left in /tmp/iceoryx2 and /dev/shm (`elh_*`);
    /// a run with a live node keeps every file.
    Clean,
    /// Operator stop: every robot of the run comes to rest and the planner
    /// dispatches nothing until every operator who engaged it resumed.
    /// Latched: the stop holds after this command exits; it re-publishes
    /// for `--hold-s` so that every participant (a late joiner too) reads it.
    Estop(estop::EstopArgs),
    /// Read a recording (`--record`): per channel count, rate, gaps, sizes
    /// and schema misfits, report -> action latency per robot, goal
    /// progress, calls, failures and stops. Exits 2 for a file that is not
    /// a recording or was cut off (after reporting what is readable).
    Inspect(files::InspectArgs),
    /// Play a lockstep recording back (bag play): the recorded brief,
    /// frames and status, tick by tick, to the unchanged agents and
    /// coordinator, in-process; their commands are compared with the
    /// recorded ones, tick for tick.
    Replay(replay::ReplayArgs),
    /// A site instead of a generated house: a ROS map_server map plus a
    /// semantic file (rooms, doors, furniture, objects, robot starts).
    #[command(subcommand)]
    Site(files::SiteCommand),
}

#[derive(Args)]
struct CoordinateCli {
    #[command(flatten)]
    inner: CoordinateArgs,
    /// Record every sample of the run into this MCAP file, from the brief
    /// on (the robots come from it).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
}

#[derive(Args)]
struct RunArgs {
    /// A task file (JSON; schema in the README). Overrides --suite/--index.
    #[arg(long)]
    task: Option<PathBuf>,
    /// A site (`elhplan site check FILE`): rehearse a real building and its
    /// goals in the simulator. Overrides --suite/--index.
    #[arg(long, conflicts_with = "task")]
    site: Option<PathBuf>,
    /// Built-in suite.
    #[arg(long, value_enum, default_value_t = Suite::Household)]
    suite: Suite,
    /// Task index in the suite.
    #[arg(long, default_value_t = 0)]
    index: usize,
    /// Team size (default: the task file's `robots`; 2 for the built-in suites).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=shared_types::MAX_ROBOTS as i64))]
    robots: Option<u8>,
    /// Planner mode: elhplan, stepwise, no-intention, single-action-refine, no-proactive.
    #[arg(long, default_value = "elhplan", value_parser = parse_mode)]
    planner: PlannerMode,
    #[command(flatten)]
    reasoner: ReasonerArgs,
    /// lockstep (deterministic, as fast as possible) or realtime (wall clock).
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    clock: ClockMode,
    /// How the agents drive: `velocity` each frame, or `waypoint` (the
    /// path's next waypoint, which the simulator drives to: a rehearsal of
    /// robots that `elhplan-ros2 --waypoints nav2` will send Nav2 goals).
    #[arg(long, value_enum, default_value_t = agent_runtime::Motion::Velocity)]
    agent_motion: agent_runtime::Motion,
    /// Realtime speed-up factor (finite, above 0; 0.25 runs at quarter speed).
    #[arg(long, default_value_t = 1.0, value_parser = sim::parse_speedup)]
    speedup: f32,
    /// Seed override for the house.
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory (metrics JSON, trajectory SVG, logs).
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
    /// Wall-clock limit for the episode, seconds (at least 1).
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u64).range(1..))]
    timeout_s: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// How the episode runs: `process` (sim and agents as child processes,
    /// the deployment shape) or `in-process` (threads, as benchmarks run).
    #[arg(long, value_enum, default_value_t = RunnerArg::Process)]
    runner: RunnerArg,
    /// Realtime: robots waiting on a reasoner call stand still instead of
    /// taking a default (nearest unexplored room) the answer pre-empts.
    #[arg(long)]
    no_defaults: bool,
    /// Realtime: ask the Chain Insertion a `replan` needs when the action
    /// before it starts, on the state predicted for its end, instead of
    /// when the robot gets there (off by default: see bench/RESULTS.md).
    #[arg(long)]
    early_insertion: bool,
    #[command(flatten)]
    supervision: SupervisionArgs,
    /// Inject a fault (repeatable; process runner): `kill-agent:0@200`,
    /// `stop-agent:1@random+2s`, `restart-coordinator@400`,
    /// `llm-outage@300+10s`. The run exits 0 when the episode still completes.
    #[arg(long)]
    fault: Vec<harness::faults::Fault>,
    /// Record every sample of the run (HAL, planning, operator stop,
    /// status, brief) and the reasoner exchanges into this MCAP file;
    /// `elhplan inspect FILE` reads it, so does any MCAP reader.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
}

/// Restart policy and stall timeout, shared by `run` and `bench`.
#[derive(Args, Clone, Debug)]
pub(crate) struct SupervisionArgs {
    /// When an agent (or the coordinator) that ended before the episode is
    /// started again: never (its teammates take its robot's work),
    /// on-failure (crashed, killed, non-zero exit) or always.
    #[arg(long, value_enum, default_value_t = RestartPolicy::OnFailure)]
    restart: RestartPolicy,
    /// Restarts per process and episode before it stays down.
    #[arg(long, default_value_t = 3)]
    max_restarts: u32,
    /// Milliseconds before the first restart, doubled for each next one (at most 5 s).
    #[arg(long, default_value_t = 200)]
    restart_backoff_ms: u64,
    /// Lockstep: seconds the sim waits for a silent robot before it holds it
    /// still and steps without it (the sim's default: 2).
    #[arg(long)]
    stall_timeout_s: Option<f64>,
}

impl SupervisionArgs {
    /// The launcher's policy.
    pub(crate) fn supervision(&self) -> Supervision {
        Supervision {
            policy: self.restart,
            max_restarts: self.max_restarts,
            backoff: Duration::from_millis(self.restart_backoff_ms),
        }
    }

    /// Flags for the sim.
    pub(crate) fn sim_args(&self) -> Vec<String> {
        self.stall_timeout_s
            .map(|s| vec!["--stall-timeout-s".to_string(), s.to_string()])
            .unwrap_or_default()
    }
}

/// How an episode's components run (see [`harness::episode::Runner`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum RunnerArg {
    /// Sim and agents as child processes over shared memory (deployment shape).
    Process,
    /// Everything as threads of this process (benchmarks).
    InProcess,
}

impl RunnerArg {
    /// The runner, finding (and under `cargo run` building) the binaries.
    pub(crate) fn runner(self) -> anyhow::Result<Runner> {
        Ok(match self {
            RunnerArg::Process => Runner::Processes(locate_binaries()?),
            RunnerArg::InProcess => Runner::InProcess,
        })
    }
}

pub(crate) use coordinator::setup::parse_mode;

fn init_tracing() {
    shared_types::logging::init_logging("warn");
}

async fn cmd_run(args: RunArgs) -> anyhow::Result<()> {
    let task = match (&args.task, &args.site) {
        (_, Some(p)) => TaskRef::Site(p.clone()),
        (Some(p), None) => TaskRef::File(p.clone()),
        (None, None) => TaskRef::Suite {
            suite: args.suite,
            index: args.index,
        },
    };
    // The sim's own validator, before anything starts or is written: the
    // task file's `robots` holds unless --robots is given.
    let overrides = sim::TaskOverrides {
        robots: args.robots,
        seed: args.seed,
        horizon: None,
    };
    let checked = sim::prepare_task(&task.source(), overrides)
        .map_err(|e| harness::prepare::bad_task(&task, e))?;
    let spec = EpisodeSpec {
        task,
        robots: checked.0.robots,
        seed: args.seed,
        horizon: None,
        trial: 0,
        planner: PlannerConfig {
            wait_defaults: !args.no_defaults,
            early_insertion: args.early_insertion,
            ..PlannerConfig::for_mode(args.planner)
        },
        clock: args.clock,
        out_dir: args.out.clone(),
        timeout: Duration::from_secs(args.timeout_s),
        speedup: args.speedup,
        extra_sim_args: args.supervision.sim_args(),
        supervision: args.supervision.supervision(),
        faults: args.fault.clone(),
        record: args.record.clone(),
        replay: None,
        agent_motion: args.agent_motion,
    };
    harness::faults::check_faults(&spec.faults, spec.robots)
        .map_err(|e| BadInput(e.to_string()))?;
    harness::prepare::check_speedup(spec.clock, spec.speedup)?;
    if !spec.faults.is_empty() && args.runner == RunnerArg::InProcess {
        return Err(BadInput(
            "--fault needs --runner process (faults kill, pause and restart processes)".into(),
        )
        .into());
    }
    if let Some(rec) = &args.reasoner.replay
        && same_folder(rec, &args.out)
    {
        return Err(BadInput(format!(
            "--replay {} is the output folder: the run would overwrite the recording it replays; \
             pass another --out",
            rec.display()
        ))
        .into());
    }
    // A bad reasoner flag (URL, latency, config file) is refused here,
    // before the lock or any file, as a usage error.
    let reasoner = args
        .reasoner
        .make_reasoner()
        .map_err(|e| BadInput(e.to_string()))?;
    let runner = args.runner.runner()?;
    // Another live run writing here would mix results: refused.
    let _lock = OutLock::acquire(&args.out)?;
    let run = fresh_run_id(&spec);
    println!("run id: {run}  (output: {})", args.out.display());
    let (tx, rx) = tokio::sync::watch::channel(Progress::default());
    let bar = (!args.quiet).then(|| report::progress_bar(rx));
    let result = runner.run_as(&spec, run, reasoner, Some(tx)).await;
    if let Some(bar) = bar {
        bar.await.ok();
    }
    let path = args.out.join("metrics.json");
    shared_types::outfile::write_atomic(&path, serde_json::to_string_pretty(&result)?.as_bytes())?;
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

/// Whether a `--replay` path (a folder or its `exchanges.jsonl`) is the folder `out`.
fn same_folder(replay: &std::path::Path, out: &std::path::Path) -> bool {
    let dir = if replay.is_dir() {
        replay
    } else {
        replay.parent().unwrap_or(replay)
    };
    match (dir.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

async fn cmd_coordinate(args: CoordinateCli) -> anyhow::Result<()> {
    let recording = match &args.record {
        Some(path) => {
            let run = RunId::new(&args.inner.run_id).map_err(|e| BadInput(e.to_string()))?;
            let opts = record::RecordOptions::new(
                path.clone(),
                0,
                std::collections::BTreeMap::from([
                    ("planner".to_string(), args.inner.planner.to_string()),
                    ("clock".to_string(), args.inner.clock.to_string()),
                    (
                        "commit".to_string(),
                        coordinator::provenance::GIT_COMMIT.to_string(),
                    ),
                    (
                        "prompts_hash".to_string(),
                        coordinator::provenance::prompts_hash(),
                    ),
                ]),
            )
            .in_background(args.inner.clock == coordinator::runtime::ClockMode::Realtime);
            let wait = Duration::from_secs(args.inner.brief_timeout_s);
            Some(tokio::task::spawn_blocking(move || {
                record::Recording::start_on_brief::<iceoryx2::prelude::ipc::Service>(
                    &run, opts, wait,
                )
            }))
        }
        None => None,
    };
    let result = args.inner.coordinate().await;
    if let Some(started) = recording {
        match started.await? {
            Ok(r) => {
                let s = r.finish();
                println!(
                    "recording {}: {} messages, {} dropped",
                    s.path, s.messages, s.dropped
                );
            }
            Err(e) => eprintln!("warning: not recorded: {e}"),
        }
    }
    println!("{}", result?);
    Ok(())
}

/// Removes dead runs' files; says what it did when asked to (`clean`).
fn clean_dead_runs(verbose: bool) {
    let r = shared_types::bus::clean_dead_runs();
    if verbose {
        println!(
            "removed {} files of {} dead runs; {} live runs left alone",
            r.removed_files,
            r.removed_runs.len(),
            r.live_runs.len()
        );
        for p in &r.live_runs {
            println!("live: {p}");
        }
    } else if r.removed_files > 0 {
        tracing::info!(
            files = r.removed_files,
            runs = r.removed_runs.len(),
            "removed what dead runs left"
        );
    }
}

fn main() -> anyhow::Result<()> {
    init_tracing();
    // Our own SIGINT/SIGTERM handling: loops see the flag and stop cleanly,
    // children are stopped and the run's shared memory removed.
    let _ = shared_types::bus::shutdown_flag();
    let cli = Cli::parse();
    match cli.command {
        Command::Clean => {
            clean_dead_runs(true);
            return Ok(());
        }
        Command::Run(_) | Command::Bench(_) | Command::Replay(_) => clean_dead_runs(false),
        Command::Coordinate(_) | Command::Estop(_) => {}
        Command::Inspect(a) => std::process::exit(files::cmd_inspect(&a)),
        Command::Site(c) => std::process::exit(files::cmd_site(&c)),
    }
    let result = match cli.command {
        Command::Estop(a) => estop::cmd_estop(a),
        command => {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()?;
            rt.block_on(async {
                match command {
                    Command::Run(a) => cmd_run(a).await,
                    Command::Bench(a) => bench::cmd_bench(a).await,
                    Command::Coordinate(a) => cmd_coordinate(a).await,
                    Command::Replay(a) => replay::cmd_replay(a).await,
                    Command::Clean | Command::Estop(_) | Command::Inspect(_) | Command::Site(_) => {
                        Ok(())
                    }
                }
            })
        }
    };
    // A bad task file, flag value or output path: usage error, exit 2 (as
    // clap's own refusals), nothing started.
    if let Err(e) = &result
        && let Some(bad) = e.downcast_ref::<BadInput>()
    {
        eprintln!("error: {bad}");
        std::process::exit(2);
    }
    result
}
