//! `elhplan replay FILE.mcap`: bag play of a recording (see
//! `harness::bagplay`), in-process, on a fresh run id: a lockstep recording
//! tick by tick, a realtime one at its recorded timing.

use crate::parse_mode;
use crate::report;
use clap::Args;
use coordinator::planner::{PlannerConfig, PlannerMode};
use coordinator::runtime::ClockMode;
use coordinator::setup::ReasonerArgs;
use harness::bagplay::{Comparison, FILE_NAME};
use harness::episode::{EpisodeSpec, Runner, TaskRef, fresh_run_id};
use harness::prepare::{BadInput, OutLock};
use shared_types::task::Suite;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

#[derive(Args)]
pub struct ReplayArgs {
    /// The recording (`--record`) to play back.
    file: PathBuf,
    /// Planner mode (default: the recorded one); another mode shows what it
    /// would have commanded, while the recorded world does not react.
    #[arg(long, value_parser = parse_mode)]
    planner: Option<PlannerMode>,
    #[command(flatten)]
    reasoner: ReasonerArgs,
    /// Output directory (metrics, the comparison `replay.json`).
    #[arg(long, default_value = "out/replay")]
    out: PathBuf,
    /// Record the replay too.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// A realtime recording's playback speed against simulated time
    /// (default: the recorded timing, from the frames' stamps).
    #[arg(long, value_parser = sim::parse_speedup)]
    speedup: Option<f32>,
    /// Wall-clock limit, seconds.
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u64).range(1..))]
    timeout_s: u64,
}

/// The task a recording names (`household-00`, or its task file).
fn recorded_task(p: &std::collections::BTreeMap<String, String>) -> Option<TaskRef> {
    if let Some(f) = p.get("task_file") {
        return Some(TaskRef::File(PathBuf::from(f)));
    }
    let (suite, index) = p.get("task")?.rsplit_once('-')?;
    let suite = [Suite::Transport, Suite::Household]
        .into_iter()
        .find(|s| s.name() == suite)?;
    Some(TaskRef::Suite {
        suite,
        index: index.parse().ok()?,
    })
}

pub async fn cmd_replay(args: ReplayArgs) -> anyhow::Result<()> {
    let rec = record::read_recorded(&args.file).map_err(|e| BadInput(e.to_string()))?;
    if let Some(why) = &rec.cut {
        eprintln!(
            "warning: {} is incomplete ({why}); replaying what it holds",
            args.file.display()
        );
    }
    let clock = match rec.brief.clock() {
        Ok(shared_types::ClockMode::Lockstep) => ClockMode::Lockstep,
        Ok(shared_types::ClockMode::Realtime) => ClockMode::Realtime,
        Err(e) => {
            return Err(
                BadInput(format!("{}: the brief's clock: {e}", args.file.display())).into(),
            );
        }
    };
    let speedup = match clock {
        ClockMode::Lockstep => 1.0,
        ClockMode::Realtime => {
            let s = args
                .speedup
                .map(f64::from)
                .or_else(|| rec.recorded_speedup());
            match s {
                Some(s) if s.is_finite() && s > 0.0 => s as f32,
                _ => {
                    return Err(BadInput(format!(
                        "{}: too few consecutive frames to tell the recorded timing; give --speedup",
                        args.file.display()
                    ))
                    .into());
                }
            }
        }
    };
    let task = recorded_task(&rec.provenance).ok_or_else(|| {
        BadInput(format!(
            "{} does not name its task (elhplan.run metadata `task`)",
            args.file.display()
        ))
    })?;
    let recorded_mode = rec
        .provenance
        .get("planner")
        .and_then(|m| parse_mode(m).ok());
    let mode = args
        .planner
        .or(recorded_mode)
        .unwrap_or(PlannerMode::Elhplan);
    let seed = rec.provenance.get("seed").and_then(|s| s.parse().ok());
    let trial = rec
        .provenance
        .get("trial")
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let spec = EpisodeSpec {
        task,
        robots: rec.brief.robots,
        seed,
        horizon: Some(rec.brief.horizon),
        trial,
        planner: PlannerConfig::for_mode(mode),
        clock,
        out_dir: args.out.clone(),
        timeout: Duration::from_secs(args.timeout_s),
        speedup,
        extra_sim_args: Vec::new(),
        supervision: Default::default(),
        faults: Vec::new(),
        record: args.record.clone(),
        replay: Some(Arc::new(rec)),
        agent_motion: agent_runtime::Motion::Velocity,
    };
    let reasoner = args
        .reasoner
        .make_reasoner()
        .map_err(|e| BadInput(e.to_string()))?;
    let _lock = OutLock::acquire(&args.out)?;
    let run = fresh_run_id(&spec);
    println!(
        "replaying {} on run {run} with {mode} (output: {})",
        args.file.display(),
        args.out.display()
    );
    if clock == ClockMode::Realtime {
        println!(
            "  realtime recording, played at x{speedup:.2}: a realtime planner's commands depend \
             on timing, so they are compared tick by tick but need not all match"
        );
    }
    if recorded_mode.is_some_and(|m| m != mode) {
        println!(
            "  another planner than recorded: the recorded world does not react to its commands"
        );
    }
    let result = Runner::InProcess.run_as(&spec, run, reasoner, None).await;
    let path = args.out.join("metrics.json");
    shared_types::outfile::write_atomic(&path, serde_json::to_string_pretty(&result)?.as_bytes())?;
    report::print_episode(&result);
    let cmp: Comparison = std::fs::read_to_string(args.out.join(FILE_NAME))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    println!(
        "commands: {} of {} robot-ticks as recorded ({} ticks, {} without a recorded command, {} frames held)",
        cmp.equal, cmp.compared, cmp.ticks, cmp.unrecorded, cmp.frames_held
    );
    if let Some((tick, robot, what)) = &cmp.first_difference {
        println!("  first difference: tick {tick}, robot {robot}: {what}");
    }
    if let Some(e) = &result.error {
        anyhow::bail!("replay failed: {e}");
    }
    Ok(())
}
