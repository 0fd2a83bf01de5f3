//! `elhplan bench`: many episodes, results as JSON lines, a summary table
//! in the paper's layout, and figures.

use crate::RunnerArg;
use crate::parse_mode;
use clap::Args;
use coordinator::planner::PlannerMode;
use coordinator::runtime::ClockMode;
use coordinator::setup::ReasonerArgs;
use harness::bench::{BenchPlan, read_results, run_bench, summarize, summary_markdown};
use harness::episode::TaskRef;
use harness::figures;
use indicatif::{ProgressBar, ProgressStyle};
use shared_types::task::Suite;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Flags of `bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// `transport`, `household`, `variety` (100 generated tasks, both
    /// floor-plan families), `unseen` (48 generated tasks no rule was
    /// written against; `--robots` still sets the team), or a task file
    /// (repeatable, comma-separated).
    #[arg(long, default_value = "transport")]
    pub suite: String,
    /// Only these task indices of the suite, e.g. `0,3,5` or `0-3`.
    #[arg(long)]
    pub tasks: Option<String>,
    /// Planner modes, comma-separated.
    #[arg(long, default_value = "elhplan", value_delimiter = ',', value_parser = parse_mode)]
    pub planner: Vec<PlannerMode>,
    #[command(flatten)]
    pub reasoner: ReasonerArgs,
    /// Team sizes, comma-separated.
    #[arg(long, default_value = "2", value_delimiter = ',', value_parser = clap::value_parser!(u8).range(1..=shared_types::MAX_ROBOTS as i64))]
    pub robots: Vec<u8>,
    /// Trials per configuration (the house seed varies per trial).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub trials: u32,
    /// Horizon of every task, frames (default: each task's own; transport
    /// is 1200, TDW-MAT's own budget is 3000).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub horizon: Option<u32>,
    /// Episodes in parallel (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Clock mode.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    pub clock: ClockMode,
    /// Output directory.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Wall limit per episode, seconds (at least 1).
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..))]
    pub timeout_s: u64,
    /// How episodes run: `in-process` (threads over iceoryx2's local
    /// service, fastest) or `process` (child processes, as `run` does).
    /// Default: in-process, or process when `--faults` are given.
    #[arg(long, value_enum)]
    pub runner: Option<RunnerArg>,
    /// Only re-summarise an existing results.jsonl in --out.
    #[arg(long)]
    pub summarize_only: bool,
    /// Realtime speed-up factor (finite, above 0).
    #[arg(long, default_value_t = 1.0, value_parser = sim::parse_speedup)]
    pub speedup: f32,
    /// Realtime: robots waiting on a reasoner call stand still instead of
    /// taking a default the answer pre-empts.
    #[arg(long)]
    pub no_defaults: bool,
    /// Realtime: ask the Chain Insertion a `replan` needs when the action
    /// before it starts, on the state predicted for its end, instead of
    /// when the robot gets there (off by default: see bench/RESULTS.md).
    #[arg(long)]
    pub early_insertion: bool,
    #[command(flatten)]
    pub supervision: crate::SupervisionArgs,
    /// Faults injected in every episode, comma-separated (see `run
    /// --fault`); each episode also runs without them, and a table of what
    /// the faults cost goes into the summary. Needs `--runner process`
    /// (the default when faults are given).
    #[arg(long, value_delimiter = ',')]
    pub faults: Vec<harness::faults::Fault>,
    /// Record each episode into `recording.mcap` in its folder
    /// (`elhplan inspect` reads them).
    #[arg(long)]
    pub record: bool,
    /// Robustness curves: the whole bench once per mistake level of
    /// `--reasoner synthetic` (presets, or one `kind=rate` each), e.g.
    /// `none,low,medium,high`; each level in `--out/mistakes-LEVEL/`, and a
    /// table and figure of TR, SS, TC and calls against the level.
    #[arg(long, value_delimiter = ',', value_parser = parse_level)]
    pub mistake_levels: Vec<coordinator::synthetic::MistakeRates>,
}

fn parse_level(s: &str) -> Result<coordinator::synthetic::MistakeRates, String> {
    s.parse()
        .map_err(|e: coordinator::synthetic::MistakeSpecError| e.to_string())
}

fn parse_indices(s: &str, n: usize) -> anyhow::Result<Vec<usize>> {
    let mut v = Vec::new();
    for part in s.split(',').map(str::trim).filter(|x| !x.is_empty()) {
        let index = |x: &str| {
            x.trim()
                .parse::<usize>()
                .map_err(|_| anyhow::anyhow!("--tasks: `{x}` is not a task index"))
        };
        if let Some((a, b)) = part.split_once('-') {
            let (a, b) = (index(a)?, index(b)?);
            if a > b {
                anyhow::bail!("--tasks: range `{part}` is empty (write it low-high)");
            }
            v.extend(a..=b);
        } else {
            v.push(index(part)?);
        }
    }
    if let Some(bad) = v.iter().find(|i| **i >= n) {
        anyhow::bail!(
            "--tasks: index {bad} out of range (the suite has {n} tasks, 0-{})",
            n.saturating_sub(1)
        );
    }
    Ok(v)
}

/// Tasks in a built-in suite (the generator's list, which the committed
/// files in `sim/suites/` equal; a test checks that).
fn suite_len(suite: Suite) -> usize {
    sim::suite_tasks(suite).len()
}

/// A generated suite the harness resolves to its committed files (`variety`,
/// `unseen`): its size, its folder and its generator.
type GeneratedSuite = (usize, PathBuf, fn(usize) -> shared_types::task::TaskSpec);

/// The generated suite called `name` (case-insensitive), if it is one.
fn generated_suite(name: &str) -> Option<GeneratedSuite> {
    use sim::suite as s;
    if name.eq_ignore_ascii_case(s::VARIETY) {
        Some((s::VARIETY_TASKS, s::variety_dir(), s::variety_task))
    } else if name.eq_ignore_ascii_case(s::UNSEEN) {
        Some((s::UNSEEN_TASKS, s::unseen_dir(), s::unseen_task))
    } else {
        None
    }
}

fn tasks(args: &BenchArgs) -> anyhow::Result<Vec<TaskRef>> {
    let mut out = Vec::new();
    for item in args.suite.split(',').map(str::trim) {
        if let Some((n, dir, task)) = generated_suite(item) {
            // The committed files (equal to the generator's output; a test
            // checks), so any binary can run the same tasks by path.
            let idx = match &args.tasks {
                Some(t) => parse_indices(t, n)?,
                None => (0..n).collect(),
            };
            for i in idx {
                let spec = task(i);
                out.push(TaskRef::File(dir.join(sim::suite::task_file_name(&spec))));
            }
            continue;
        }
        match <Suite as clap::ValueEnum>::from_str(item, true) {
            Ok(suite) => {
                let n = suite_len(suite);
                let idx = match &args.tasks {
                    Some(t) => parse_indices(t, n)?,
                    None => (0..n).collect(),
                };
                out.extend(idx.into_iter().map(|index| TaskRef::Suite { suite, index }));
            }
            Err(_) => out.push(TaskRef::File(PathBuf::from(item))),
        }
    }
    Ok(out)
}

/// The summary's last line: how long it took, and the command to repeat it.
fn footer(wall: Duration, jobs: usize) -> String {
    format!(
        "\nWall time {:.1} s with {jobs} jobs. Command: `elhplan bench {}`\n",
        wall.as_secs_f64(),
        std::env::args().skip(2).collect::<Vec<_>>().join(" ")
    )
}

/// Runs the plan's episodes with this reasoner (or, with
/// `--summarize-only`, reads back the results a run left in `plan.out`).
async fn run_or_read(
    args: &BenchArgs,
    plan: &BenchPlan,
    runner_arg: RunnerArg,
    reasoner_args: &coordinator::setup::ReasonerArgs,
) -> anyhow::Result<Vec<harness::episode::EpisodeResult>> {
    if args.summarize_only {
        let (r, bad) = read_results(&plan.out.join("results.jsonl"))?;
        if bad > 0 {
            eprintln!("skipped {bad} unreadable lines");
        }
        return Ok(r);
    }
    let reasoner = reasoner_args
        .make_reasoner()
        .map_err(|e| harness::prepare::BadInput(e.to_string()))?;
    let runner = runner_arg.runner()?;
    let total = plan.episodes().len() as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} episodes [{elapsed} < {eta}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let b = bar.clone();
    let results = run_bench(plan, &runner, reasoner, move |r| {
        b.inc(1);
        if r.llm_never_answered {
            b.println(format!(
                "warning: {} {} r{} t{}: the LLM never answered; every decision came from the heuristic",
                r.planner, r.task, r.robots, r.trial
            ));
        }
        if let Some(e) = &r.error {
            b.println(format!(
                "FAILED {} {} r{} t{}: {e}",
                r.planner, r.task, r.robots, r.trial
            ));
        }
    })
    .await?;
    bar.finish_and_clear();
    Ok(results)
}

/// `--mistake-levels` makes sense only for the synthetic reasoner, and
/// alone: refused before anything is written.
fn check_levels(args: &BenchArgs) -> anyhow::Result<()> {
    if args.reasoner.reasoner != coordinator::setup::ReasonerKind::Synthetic {
        return Err(harness::prepare::BadInput(
            "--mistake-levels needs --reasoner synthetic (the levels are its mistake rates)".into(),
        )
        .into());
    }
    if args.reasoner.mistakes.any() {
        return Err(harness::prepare::BadInput(
            "give either --mistakes or --mistake-levels, not both".into(),
        )
        .into());
    }
    Ok(())
}

/// `--mistake-levels`: the plan once per level, each in its own folder
/// with its own summary, then the robustness table and figure over all.
async fn bench_levels(
    args: &BenchArgs,
    plan: BenchPlan,
    runner_arg: RunnerArg,
    started: Instant,
) -> anyhow::Result<()> {
    use harness::robustness::{LevelRows, level_dir, robustness_figure, robustness_markdown};
    let mut levels = Vec::new();
    let mut md = String::new();
    for rates in &args.mistake_levels {
        let level = rates.to_string();
        let mut reasoner = args.reasoner.clone();
        reasoner.mistakes = rates.clone();
        let lp = BenchPlan {
            out: level_dir(&args.out, &level),
            ..plan.clone()
        };
        let results = run_or_read(args, &lp, runner_arg, &reasoner).await?;
        let rows = summarize(&results);
        let title = format!(
            "{} — mistakes {level}: {} episodes, {} clock",
            args.suite,
            results.len(),
            args.clock
        );
        let mut part = summary_markdown(&rows, &title);
        part.push_str(&harness::paired::paired_markdown(
            &harness::paired::paired_rows(&results),
        ));
        shared_types::outfile::write_atomic(&lp.out.join("summary.md"), part.as_bytes())?;
        md.push_str(&part);
        md.push('\n');
        levels.push(LevelRows { level, rows });
    }
    md.push_str(&robustness_markdown(&levels));
    md.push_str(&footer(started.elapsed(), plan.jobs));
    shared_types::outfile::write_atomic(&args.out.join("summary.md"), md.as_bytes())?;
    println!("{md}");
    let figs = args.out.join("figures");
    std::fs::create_dir_all(&figs)?;
    if let Err(e) = robustness_figure(&levels, &figs.join("robustness.svg")) {
        eprintln!("figures: {e}");
    }
    println!(
        "summary: {}  figure: {}",
        args.out.join("summary.md").display(),
        figs.join("robustness.svg").display()
    );
    Ok(())
}

/// Runs the benchmark and writes results, summary and figures.
pub async fn cmd_bench(args: BenchArgs) -> anyhow::Result<()> {
    let plan = BenchPlan {
        tasks: tasks(&args)?,
        planners: args.planner.clone(),
        robots: args.robots.clone(),
        trials: args.trials,
        horizon: args.horizon,
        jobs: args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get())),
        out: args.out.clone(),
        clock: args.clock,
        timeout: Duration::from_secs(args.timeout_s),
        speedup: args.speedup,
        supervision: args.supervision.supervision(),
        extra_sim_args: args.supervision.sim_args(),
        faults: args.faults.clone(),
        record: args.record,
        wait_defaults: !args.no_defaults,
        early_insertion: args.early_insertion,
    };
    let runner_arg = match (args.faults.is_empty(), args.runner) {
        (true, r) => r.unwrap_or(RunnerArg::InProcess),
        (false, None | Some(RunnerArg::Process)) => RunnerArg::Process,
        (false, Some(RunnerArg::InProcess)) => {
            return Err(harness::prepare::BadInput(
                "--faults needs --runner process (faults kill, pause and restart processes)".into(),
            )
            .into());
        }
    };
    for r in &plan.robots {
        harness::faults::check_faults(&plan.faults, *r)
            .map_err(|e| harness::prepare::BadInput(e.to_string()))?;
    }
    if !args.mistake_levels.is_empty() {
        check_levels(&args)?;
    }
    // Another live run writing here would mix results: refused.
    let _lock = harness::prepare::OutLock::acquire(&args.out)?;
    let started = Instant::now();
    if !args.mistake_levels.is_empty() {
        return bench_levels(&args, plan, runner_arg, started).await;
    }
    let results = run_or_read(&args, &plan, runner_arg, &args.reasoner).await?;
    let wall = started.elapsed();
    let rows = summarize(&results);
    let title = format!(
        "{} — {} episodes, reasoner {}, {} clock",
        args.suite,
        results.len(),
        results.first().map_or("-", |r| r.reasoner.as_str()),
        args.clock
    );
    let mut md = summary_markdown(&rows, &title);
    md.push_str(&harness::paired::paired_markdown(
        &harness::paired::paired_rows(&results),
    ));
    // Outcomes paired per episode: every planner against the one-step
    // baseline, and the ablations against full ELHPlan.
    md.push_str(&harness::paired::outcome_markdown(
        &harness::paired::outcome_rows(&results, harness::paired::BASELINE, &[]),
    ));
    md.push_str(&harness::paired::outcome_markdown(
        &harness::paired::outcome_rows(&results, "elhplan", &[harness::paired::BASELINE]),
    ));
    md.push_str(&harness::latency::latency_markdown(
        &harness::latency::latency_rows(&results),
    ));
    md.push_str(&harness::fault_table::fault_markdown(
        &harness::fault_table::fault_rows(&results),
    ));
    md.push_str(&footer(wall, plan.jobs));
    shared_types::outfile::write_atomic(&args.out.join("summary.md"), md.as_bytes())?;
    println!("{md}");
    let figs = args.out.join("figures");
    std::fs::create_dir_all(&figs)?;
    let drew = (|| -> Result<(), Box<dyn std::error::Error>> {
        figures::stage_bars(&rows, &figs.join("stages.svg"))?;
        figures::scaling(&rows, &figs.join("scaling.svg"))?;
        if let Some(r) = plan.robots.first() {
            figures::ablation(&rows, *r, &figs.join("ablation.svg"))?;
        }
        Ok(())
    })();
    if let Err(e) = drew {
        eprintln!("figures: {e}");
    }
    let mut per_planner = Vec::new();
    for mode in &plan.planners {
        if let Some(ep) = plan
            .episodes()
            .into_iter()
            .find(|e| e.planner.mode == *mode)
        {
            per_planner.push((mode.to_string(), ep.out_dir));
        }
    }
    figures::trajectories(&results, &per_planner, &figs)?;
    println!(
        "results: {}  figures: {}",
        args.out.join("results.jsonl").display(),
        figs.display()
    );
    Ok(())
}
