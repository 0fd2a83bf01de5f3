//! The benchmark harness: many episodes (tasks × planners × team sizes ×
//! trials) run in parallel, each on its own run prefix; results as JSON
//! lines, a summary in the paper's layout, and figures.

use crate::episode::{EpisodeResult, EpisodeSpec, Runner, TaskRef};
use coordinator::planner::PlannerConfig;
use coordinator::planner::PlannerMode;
use coordinator::reasoner::{Reasoner, Stage};
use coordinator::runtime::ClockMode;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// What to run.
#[derive(Clone, Debug)]
pub struct BenchPlan {
    /// Tasks to run.
    pub tasks: Vec<TaskRef>,
    /// Planner modes to compare.
    pub planners: Vec<PlannerMode>,
    /// Team sizes.
    pub robots: Vec<u8>,
    /// Trials per configuration; trial `k > 0` varies the house seed.
    pub trials: u32,
    /// Horizon override for every task, frames (`None`: each task's own).
    pub horizon: Option<u32>,
    /// Episodes in parallel.
    pub jobs: usize,
    /// Output directory.
    pub out: PathBuf,
    /// Clock mode.
    pub clock: ClockMode,
    /// Wall limit per episode.
    pub timeout: Duration,
    /// Realtime speed-up factor.
    pub speedup: f32,
    /// Restart policy for agents and the coordinator (process runner).
    pub supervision: crate::supervise::Supervision,
    /// More flags for the sim.
    pub extra_sim_args: Vec<String>,
    /// Faults injected in every episode; each episode then also runs
    /// without them (the baseline its losses are measured against).
    pub faults: Vec<crate::faults::Fault>,
    /// Record each episode into `recording.mcap` in its folder (`--record`).
    pub record: bool,
    /// Realtime: defaults for robots waiting on a call (see
    /// `PlannerConfig::wait_defaults`).
    pub wait_defaults: bool,
    /// Realtime: early Chain Insertion (see
    /// `PlannerConfig::early_insertion`).
    pub early_insertion: bool,
}

impl BenchPlan {
    /// Every episode of the plan, in a stable order.
    pub fn episodes(&self) -> Vec<EpisodeSpec> {
        let mut v = Vec::new();
        // Two task files with the same name (`a/t.json`, `b/t.json`) must
        // not share a folder: a repeated label gets the task's position.
        let labels: Vec<String> = self
            .tasks
            .iter()
            .enumerate()
            .map(|(ti, t)| {
                let l = t.label();
                if self.tasks.iter().filter(|o| o.label() == l).count() > 1 {
                    format!("{l}-{ti}")
                } else {
                    l
                }
            })
            .collect();
        for &mode in &self.planners {
            for &robots in &self.robots {
                for (ti, task) in self.tasks.iter().enumerate() {
                    for trial in 0..self.trials {
                        let seed = trial_seed(task, trial);
                        let name = format!("{}-{}-r{robots}-t{trial}", mode, labels[ti]);
                        let variants: &[(&str, bool)] = if self.faults.is_empty() {
                            &[("", false)]
                        } else {
                            &[("-nofault", false), ("-fault", true)]
                        };
                        for (suffix, faulted) in variants {
                            v.push(EpisodeSpec {
                                task: task.clone(),
                                robots,
                                seed,
                                horizon: self.horizon,
                                trial,
                                planner: PlannerConfig {
                                    wait_defaults: self.wait_defaults,
                                    early_insertion: self.early_insertion,
                                    ..PlannerConfig::for_mode(mode)
                                },
                                clock: self.clock,
                                out_dir: self.out.join("episodes").join(format!("{name}{suffix}")),
                                timeout: self.timeout,
                                speedup: self.speedup,
                                extra_sim_args: self.extra_sim_args.clone(),
                                supervision: self.supervision,
                                faults: if *faulted {
                                    self.faults.clone()
                                } else {
                                    Vec::new()
                                },
                                record: self.record.then(|| {
                                    self.out
                                        .join("episodes")
                                        .join(format!("{name}{suffix}"))
                                        .join(crate::recording::FILE_NAME)
                                }),
                                replay: None,
                                agent_motion: agent_runtime::Motion::Velocity,
                            });
                        }
                    }
                }
            }
        }
        v
    }
}

/// The house seed of `trial` of `task`: `None` (the task's own) for trial
/// 0, else a function of the task and the trial alone, so a subset of a
/// suite (`--tasks 12-23`) re-runs the very episodes the full suite ran. A
/// suite task is keyed by its index in the suite, a task file by a stable
/// hash (FNV-1a) of its file stem.
pub fn trial_seed(task: &TaskRef, trial: u32) -> Option<u64> {
    let key = match task {
        TaskRef::Suite { index, .. } => *index as u64,
        TaskRef::File(_) | TaskRef::Site(_) => {
            task.label()
                .bytes()
                .fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
                    (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
                })
                % 1_000_003
        }
    };
    (trial > 0).then(|| 1_000_003 * u64::from(trial) + 7919 * key)
}

/// Runs every episode, `jobs` at a time, appending each result to
/// `out/results.jsonl` as soon as it is known. A failed episode is recorded
/// with its reason and the run goes on.
pub async fn run_bench(
    plan: &BenchPlan,
    runner: &Runner,
    reasoner: Arc<dyn Reasoner>,
    on_done: impl Fn(&EpisodeResult) + Send + Sync + 'static,
) -> std::io::Result<Vec<EpisodeResult>> {
    let path = plan.out.join("results.jsonl");
    let named =
        |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    std::fs::create_dir_all(&plan.out).map_err(named)?;
    let file = Arc::new(std::sync::Mutex::new(
        shared_types::outfile::create_private(&path, false).map_err(named)?,
    ));
    let sem = Arc::new(tokio::sync::Semaphore::new(plan.jobs.max(1)));
    let on_done = Arc::new(on_done);
    let mut handles = Vec::new();
    for (i, spec) in plan.episodes().into_iter().enumerate() {
        let sem = Arc::clone(&sem);
        let runner = runner.clone();
        // Per-episode state (the synthetic reasoner's) must not leak
        // between episodes running side by side.
        let reasoner = reasoner
            .for_episode()
            .unwrap_or_else(|| Arc::clone(&reasoner));
        let file = Arc::clone(&file);
        let results_path = path.clone();
        let on_done = Arc::clone(&on_done);
        handles.push(tokio::spawn(async move {
            let _permit = sem.acquire_owned().await;
            let result = runner.run(&spec, reasoner, None).await;
            // one write per line, so parallel episodes never interleave
            if let Ok(line) = serde_json::to_string(&result)
                && let Ok(mut f) = file.lock()
                && let Err(e) = f.write_all(format!("{line}\n").as_bytes())
            {
                tracing::error!("appending to {}: {e}", results_path.display());
            }
            on_done(&result);
            (i, result)
        }));
    }
    let mut results = Vec::with_capacity(handles.len());
    for h in handles {
        match h.await {
            Ok(r) => results.push(r),
            Err(e) => tracing::error!("episode task panicked: {e}"),
        }
    }
    results.sort_by_key(|(i, _)| *i);
    Ok(results.into_iter().map(|(_, r)| r).collect())
}

/// Mean and sample standard deviation.
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = if xs.len() > 1 {
        xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// One row of the summary: a planner at a team size.
#[derive(Clone, Debug, PartialEq)]
pub struct SummaryRow {
    /// Planner mode.
    pub planner: String,
    /// Team size.
    pub robots: u8,
    /// Episodes that completed.
    pub episodes: usize,
    /// Episodes that failed.
    pub failed: usize,
    /// (mean, std) per metric name: tr, ss, md, tc, it, calls.
    pub metrics: BTreeMap<&'static str, (f64, f64)>,
    /// Mean calls per stage.
    pub stage_calls: BTreeMap<Stage, f64>,
    /// Mean tokens per stage.
    pub stage_tokens: BTreeMap<Stage, f64>,
    /// Mean share of answers with valid first JSON.
    pub json_validity: f64,
    /// Mean repairs per episode.
    pub repaired: f64,
    /// Mean heuristic fallbacks per episode.
    pub fell_back: f64,
    /// Mean per episode of what each mechanism did ([`MECHANISMS`]), so an
    /// ablation shows which mechanism it removed, not only its totals.
    pub mechanisms: BTreeMap<&'static str, f64>,
}

/// A mechanism column: key, header, and its value in one episode.
pub type Mechanism = (&'static str, &'static str, fn(&EpisodeResult) -> f64);

/// What the mechanisms did, per episode: (key, column header, value).
/// Refinement/conflict calls show the mechanism ran; `rejected` counts
/// actions validation refused before a robot got them; `infeasible
/// dispatched` must be 0 in every mode; `failed on robot` is what reached a
/// robot and failed there (what proactive re-validation is judged on).
pub const MECHANISMS: [Mechanism; 9] = [
    ("refinements", "refinements", |r| {
        r.metrics.refinements as f64
    }),
    ("proactive", "of them proactive", |r| {
        r.metrics.proactive_refinements as f64
    }),
    ("conflicts", "conflicts resolved", |r| {
        r.metrics.conflicts as f64
    }),
    ("rejected", "rejected at validation", |r| {
        r.metrics.rejected_total() as f64
    }),
    ("infeasible", "infeasible dispatched", |r| {
        r.metrics.dispatched_infeasible as f64
    }),
    ("failed", "failed on robot", |r| {
        r.metrics.action_failures as f64
    }),
    ("fallbacks", "fallbacks", |r| r.metrics.fallbacks as f64),
    ("stalled", "stalled frames", |r| r.stalled_frames as f64),
    ("idle", "idle robot-s", |r| r.idle_s),
];

/// The metrics a summary reports, with their column headers.
pub const COLUMNS: [(&str, &str); 6] = [
    ("tr", "TR ↑"),
    ("ss", "SS (frames) ↓"),
    ("md", "MD (m) ↓"),
    ("tc", "TC (tokens) ↓"),
    ("it", "IT (s) ↓"),
    ("calls", "calls ↓"),
];

/// Groups results by (planner, robots) and averages over tasks and trials.
pub fn summarize(results: &[EpisodeResult]) -> Vec<SummaryRow> {
    let mut groups: BTreeMap<(String, u8), Vec<&EpisodeResult>> = BTreeMap::new();
    for r in results {
        // Faulted episodes are their own rows (their losses: `fault_table`).
        let planner = if r.faults.is_empty() {
            r.planner.clone()
        } else {
            format!("{} (faulted)", r.planner)
        };
        groups.entry((planner, r.robots)).or_default().push(r);
    }
    groups
        .into_iter()
        .map(|((planner, robots), rs)| {
            let ok: Vec<&EpisodeResult> =
                rs.iter().copied().filter(|r| r.error.is_none()).collect();
            let col = |f: &dyn Fn(&EpisodeResult) -> f64| {
                mean_std(&ok.iter().map(|r| f(r)).collect::<Vec<_>>())
            };
            let mut metrics = BTreeMap::new();
            metrics.insert("tr", col(&|r| r.tr));
            metrics.insert("ss", col(&|r| r.ss as f64));
            metrics.insert("md", col(&|r| r.md));
            metrics.insert("tc", col(&|r| r.tc.total as f64));
            metrics.insert("it", col(&|r| r.it_sum_s));
            metrics.insert("calls", col(&|r| r.calls as f64));
            let mut stage_calls = BTreeMap::new();
            let mut stage_tokens = BTreeMap::new();
            for stage in Stage::ALL {
                let calls: Vec<f64> = ok
                    .iter()
                    .map(|r| r.metrics.stages.get(&stage).map_or(0.0, |s| s.calls as f64))
                    .collect();
                let tokens: Vec<f64> = ok
                    .iter()
                    .map(|r| {
                        r.metrics
                            .stages
                            .get(&stage)
                            .map_or(0.0, |s| (s.prompt_tokens + s.completion_tokens) as f64)
                    })
                    .collect();
                stage_calls.insert(stage, mean_std(&calls).0);
                stage_tokens.insert(stage, mean_std(&tokens).0);
            }
            let answers = |f: &dyn Fn(&coordinator::runtime::AnswerTotals) -> u64| {
                mean_std(
                    &ok.iter()
                        .map(|r| r.answers.values().map(f).sum::<u64>() as f64)
                        .collect::<Vec<_>>(),
                )
                .0
            };
            let mechanisms = MECHANISMS
                .iter()
                .map(|(k, _, f)| (*k, mean_std(&ok.iter().map(|r| f(r)).collect::<Vec<_>>()).0))
                .collect();
            SummaryRow {
                mechanisms,
                json_validity: mean_std(&ok.iter().map(|r| r.json_validity).collect::<Vec<_>>()).0,
                repaired: answers(&|t| t.repaired),
                fell_back: answers(&|t| t.fell_back),
                planner,
                robots,
                episodes: ok.len(),
                failed: rs.len() - ok.len(),
                metrics,
                stage_calls,
                stage_tokens,
            }
        })
        .collect()
}

fn fmt_cell(key: &str, (m, s): (f64, f64)) -> String {
    if m.is_nan() {
        return "–".into();
    }
    match key {
        "tr" => format!("{:.3} ± {:.3}", m, s),
        "it" => format!("{:.3} ± {:.3}", m, s),
        _ => format!("{:.0} ± {:.0}", m, s),
    }
}

/// A markdown table's header and separator lines: the `lead` columns,
/// then one per `rest`.
fn table_head<'a>(lead: &[&'a str], rest: impl Iterator<Item = &'a str>) -> String {
    let cols: Vec<&str> = lead.iter().copied().chain(rest).collect();
    format!("| {} |\n|{}\n", cols.join(" | "), "---|".repeat(cols.len()))
}

/// The summary as markdown: one table of the paper's metrics, one of calls
/// and tokens per stage.
pub fn summary_markdown(rows: &[SummaryRow], title: &str) -> String {
    let mut s = format!("## {title}\n\n");
    s.push_str(&table_head(
        &["planner", "robots", "episodes"],
        COLUMNS.iter().map(|(_, h)| *h),
    ));
    for r in rows {
        let failed = if r.failed > 0 {
            format!(" ({} failed)", r.failed)
        } else {
            String::new()
        };
        s.push_str(&format!(
            "| {} | {} | {}{failed} |",
            r.planner, r.robots, r.episodes
        ));
        for (k, _) in COLUMNS {
            s.push_str(&format!(" {} |", fmt_cell(k, r.metrics[k])));
        }
        s.push('\n');
    }
    s.push_str("\nMean calls / tokens per stage:\n\n");
    s.push_str(&table_head(
        &["planner", "robots"],
        Stage::ALL.iter().map(|st| st.name()),
    ));
    for r in rows {
        s.push_str(&format!("| {} | {} |", r.planner, r.robots));
        for st in Stage::ALL {
            s.push_str(&format!(
                " {:.1} / {:.0} |",
                r.stage_calls[&st], r.stage_tokens[&st]
            ));
        }
        s.push('\n');
    }
    s.push_str("\nReasoner answers (mean per episode):\n\n| planner | robots | JSON valid | repaired | fell back |\n|---|---|---|---|---|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {:.0} % | {:.1} | {:.1} |\n",
            r.planner,
            r.robots,
            r.json_validity * 100.0,
            r.repaired,
            r.fell_back
        ));
    }
    s.push_str("\nMechanisms (mean per episode):\n\n");
    s.push_str(&table_head(
        &["planner", "robots"],
        MECHANISMS.iter().map(|(_, h, _)| *h),
    ));
    for r in rows {
        s.push_str(&format!("| {} | {} |", r.planner, r.robots));
        for (k, _, _) in MECHANISMS {
            let v = r.mechanisms.get(k).copied().unwrap_or(f64::NAN);
            if v.is_nan() {
                s.push_str(" – |");
            } else {
                s.push_str(&format!(" {v:.1} |"));
            }
        }
        s.push('\n');
    }
    s
}

/// Reads a results file back (one JSON object per line; bad lines are skipped
/// and counted).
pub fn read_results(path: &Path) -> std::io::Result<(Vec<EpisodeResult>, usize)> {
    let text = std::fs::read_to_string(path)?;
    let mut ok = Vec::new();
    let mut bad = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        match serde_json::from_str(line) {
            Ok(r) => ok.push(r),
            Err(_) => bad += 1,
        }
    }
    Ok((ok, bad))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(planner: &str, robots: u8, tr: f64, tc: u64, error: Option<&str>) -> EpisodeResult {
        let mut r = EpisodeResult {
            planner: planner.into(),
            robots,
            tr,
            ss: 100,
            error: error.map(str::to_string),
            ..EpisodeResult::default()
        };
        r.tc.total = tc;
        r
    }

    #[test]
    fn means_and_failures() {
        let rs = vec![
            result("elhplan", 2, 0.5, 100, None),
            result("elhplan", 2, 1.0, 300, None),
            result("elhplan", 2, 0.0, 0, Some("boom")),
            result("stepwise", 2, 0.8, 1000, None),
        ];
        let rows = summarize(&rs);
        assert_eq!(rows.len(), 2);
        let e = &rows[0];
        assert_eq!(
            (e.planner.as_str(), e.episodes, e.failed),
            ("elhplan", 2, 1)
        );
        assert_eq!(e.metrics["tr"].0, 0.75);
        assert_eq!(e.metrics["tc"].0, 200.0);
        assert!((e.metrics["tc"].1 - 141.421).abs() < 0.01);
        let md = summary_markdown(&rows, "t");
        assert!(md.contains("| elhplan | 2 | 2 (1 failed) |"), "{md}");
        assert!(mean_std(&[]).0.is_nan());
    }

    /// One planner, 2 robots, one trial of `tasks`, lockstep.
    fn test_plan(tasks: Vec<TaskRef>) -> BenchPlan {
        BenchPlan {
            tasks,
            planners: vec![PlannerMode::Elhplan],
            robots: vec![2],
            trials: 1,
            horizon: None,
            jobs: 1,
            out: PathBuf::from("/tmp/x"),
            clock: ClockMode::Lockstep,
            timeout: Duration::from_secs(1),
            speedup: 1.0,
            supervision: Default::default(),
            extra_sim_args: Vec::new(),
            faults: Vec::new(),
            record: false,
            wait_defaults: true,
            early_insertion: false,
        }
    }

    #[test]
    fn episodes_vary_seed_by_trial_and_get_own_dirs() {
        let plan = BenchPlan {
            planners: vec![PlannerMode::Elhplan, PlannerMode::Stepwise],
            robots: vec![2, 3],
            trials: 2,
            ..test_plan(vec![TaskRef::Suite {
                suite: shared_types::task::Suite::Household,
                index: 0,
            }])
        };
        let eps = plan.episodes();
        assert_eq!(eps.len(), 8);
        assert_eq!(eps[0].seed, None);
        assert!(eps[1].seed.is_some());
        let dirs: std::collections::BTreeSet<_> = eps.iter().map(|e| e.out_dir.clone()).collect();
        assert_eq!(dirs.len(), 8);
    }

    #[test]
    fn a_trials_seed_depends_on_the_task_and_trial_not_the_selection() {
        let suite = shared_types::task::Suite::Transport;
        let full: Vec<TaskRef> = (0..24)
            .map(|index| TaskRef::Suite { suite, index })
            .collect();
        let part: Vec<TaskRef> = (12..24)
            .map(|index| TaskRef::Suite { suite, index })
            .collect();
        let plan = |tasks: Vec<TaskRef>| BenchPlan {
            trials: 3,
            ..test_plan(tasks)
        };
        let seeds = |p: BenchPlan| -> BTreeMap<(String, u32), Option<u64>> {
            p.episodes()
                .into_iter()
                .map(|e| ((e.task.label(), e.trial), e.seed))
                .collect()
        };
        let (full, part) = (seeds(plan(full)), seeds(plan(part)));
        for (k, s) in &part {
            assert_eq!(full.get(k), Some(s), "{k:?}");
        }
        // (transport-12, trial 1) was 1000003 in a `--tasks 12-23` run
        let key = ("transport-12".to_string(), 1);
        assert_eq!(part[&key], Some(1_000_003 + 7919 * 12));
        // task files: by name, wherever they sit in the selection
        let f = TaskRef::File(PathBuf::from("a/variety-003-x.json"));
        let g = TaskRef::File(PathBuf::from("b/variety-003-x.json"));
        assert_eq!(trial_seed(&f, 1), trial_seed(&g, 1));
        assert_ne!(trial_seed(&f, 1), trial_seed(&f, 2));
        assert_eq!(trial_seed(&f, 0), None);
    }

    #[test]
    fn task_files_with_the_same_name_get_their_own_folders() {
        let plan = test_plan(vec![
            TaskRef::File(PathBuf::from("a/tea.json")),
            TaskRef::File(PathBuf::from("b/tea.json")),
            TaskRef::File(PathBuf::from("c/other.json")),
        ]);
        let dirs: std::collections::BTreeSet<_> =
            plan.episodes().iter().map(|e| e.out_dir.clone()).collect();
        assert_eq!(dirs.len(), 3, "{dirs:?}");
        assert!(dirs.contains(&PathBuf::from("/tmp/x/episodes/elhplan-other-r2-t0")));
    }
}
