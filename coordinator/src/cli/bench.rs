//! `elhplan bench`: many episodes, results as JSON lines, a summary table
//! in the paper's layout, and figures.

use crate::{ReasonerArgs, make_reasoner, parse_clock, parse_mode, parse_suite};
use clap::Args;
use coordinator::bench::{BenchPlan, read_results, run_bench, summarize, summary_markdown};
use coordinator::episode::TaskRef;
use coordinator::figures;
use coordinator::launch::locate_binaries;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Flags of `bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// `transport`, `household`, or a task file (repeatable, comma-separated).
    #[arg(long, default_value = "transport")]
    pub suite: String,
    /// Only these task indices of the suite, e.g. `0,3,5` or `0-3`.
    #[arg(long)]
    pub tasks: Option<String>,
    /// Planner modes, comma-separated.
    #[arg(long, default_value = "elhplan")]
    pub planner: String,
    #[command(flatten)]
    pub reasoner: ReasonerArgs,
    /// Team sizes, comma-separated.
    #[arg(long, default_value = "2")]
    pub robots: String,
    /// Trials per configuration (the house seed varies per trial).
    #[arg(long, default_value_t = 1)]
    pub trials: u32,
    /// Episodes in parallel (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Clock mode.
    #[arg(long, default_value = "lockstep")]
    pub clock: String,
    /// Output directory.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Wall limit per episode, seconds.
    #[arg(long, default_value_t = 600)]
    pub timeout_s: u64,
    /// Only re-summarise an existing results.jsonl in --out.
    #[arg(long)]
    pub summarize_only: bool,
}

fn parse_list<T>(s: &str, f: impl Fn(&str) -> anyhow::Result<T>) -> anyhow::Result<Vec<T>> {
    s.split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(f)
        .collect()
}

fn parse_indices(s: &str, n: usize) -> anyhow::Result<Vec<usize>> {
    let mut v = Vec::new();
    for part in s.split(',').map(str::trim).filter(|x| !x.is_empty()) {
        if let Some((a, b)) = part.split_once('-') {
            let (a, b): (usize, usize) = (a.parse()?, b.parse()?);
            v.extend(a..=b);
        } else {
            v.push(part.parse()?);
        }
    }
    if let Some(bad) = v.iter().find(|i| **i >= n) {
        anyhow::bail!("task index {bad} out of range (suite has {n})");
    }
    Ok(v)
}

/// Tasks in a built-in suite, counted from its committed files.
fn suite_len(suite: shared_types::task::Suite) -> usize {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../sim/suites")
        .join(suite.name());
    match std::fs::read_dir(&dir) {
        Ok(entries) => entries
            .flatten()
            .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
            .count(),
        Err(_) => match suite {
            shared_types::task::Suite::Transport => 24,
            shared_types::task::Suite::Household => 10,
        },
    }
}

fn tasks(args: &BenchArgs) -> anyhow::Result<Vec<TaskRef>> {
    let mut out = Vec::new();
    for item in args.suite.split(',').map(str::trim) {
        match parse_suite(item) {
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

/// Runs the benchmark and writes results, summary and figures.
pub async fn cmd_bench(args: BenchArgs) -> anyhow::Result<()> {
    let plan = BenchPlan {
        tasks: tasks(&args)?,
        planners: parse_list(&args.planner, parse_mode)?,
        robots: parse_list(&args.robots, |s| Ok(s.parse::<u8>()?))?,
        trials: args.trials.max(1),
        jobs: args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get())),
        out: args.out.clone(),
        clock: parse_clock(&args.clock)?,
        timeout: Duration::from_secs(args.timeout_s),
    };
    let started = Instant::now();
    let results = if args.summarize_only {
        let (r, bad) = read_results(&args.out.join("results.jsonl"))?;
        if bad > 0 {
            eprintln!("skipped {bad} unreadable lines");
        }
        r
    } else {
        let reasoner = make_reasoner(&args.reasoner)?;
        let bins = locate_binaries()?;
        let total = plan.episodes().len() as u64;
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} episodes [{elapsed} < {eta}] {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        let b = bar.clone();
        let results = run_bench(&plan, &bins, reasoner, move |r| {
            b.inc(1);
            if let Some(e) = &r.error {
                b.println(format!(
                    "FAILED {} {} r{} t{}: {e}",
                    r.planner, r.task, r.robots, r.trial
                ));
            }
        })
        .await?;
        bar.finish_and_clear();
        results
    };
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
    md.push_str(&format!(
        "\nWall time {:.1} s with {} jobs. Command: `elhplan bench {}`\n",
        wall.as_secs_f64(),
        plan.jobs,
        std::env::args().skip(2).collect::<Vec<_>>().join(" ")
    ));
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(args.out.join("summary.md"), &md)?;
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
