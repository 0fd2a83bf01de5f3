//! `--record`: a recorded lockstep episode is the episode it would have
//! been unrecorded, in both runners; its file holds every channel, each
//! message fits its schema (our reader, and the `mcap` + `jsonschema`
//! packages from PyPI when `.ci/run` provides them; the scene also against
//! Foxglove's published schemas from npm); a run killed with SIGKILL
//! leaves a file that reads to within a second of the kill; a lockstep
//! recording replays to the same commands, tick for tick, and a realtime
//! one at its recorded timing.
#![allow(clippy::unwrap_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::PlannerMode;
use elhplan_tests::{Proc, bin_path, binaries, elhplan_command, scratch, sigkill, spec};
use harness::episode::{EpisodeResult, Runner};
use shared_types::task::Suite;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn key(r: &EpisodeResult) -> impl PartialEq + std::fmt::Debug {
    (
        r.tr,
        r.ss,
        r.md,
        r.finished,
        r.tc,
        r.calls,
        r.commands,
        r.metrics.stages.clone(),
        r.rejected.clone(),
    )
}

async fn episode(runner: &Runner, dir: &Path, record: Option<PathBuf>) -> EpisodeResult {
    let mut s = spec(Suite::Household, 0, 2, PlannerMode::Elhplan, dir);
    s.record = record;
    let r = runner
        .run(&s, Arc::new(HeuristicReasoner::new()), None)
        .await;
    assert!(r.error.is_none(), "{:?}", r.error);
    r
}

/// Runs the Python checker when `.ci/run` made a venv with `mcap` and
/// `jsonschema` (`ELHPLAN_PYTHON_MCAP`); says so otherwise.
fn foreign_reader(file: &Path) {
    let Some(python) = std::env::var_os("ELHPLAN_PYTHON_MCAP") else {
        eprintln!(
            "ELHPLAN_PYTHON_MCAP is not set (a python with mcap, jsonschema and \
             foxglove-schemas-protobuf): foreign reader check not run"
        );
        return;
    };
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../clients/python/check_recording.py");
    let mut cmd = Command::new(python);
    cmd.arg(script).arg(file).args([
        "--min-channels",
        "11",
        "--require",
        "/elhplan/reasoner/exchanges",
        "--require",
        "/tf",
        "--foxglove-protobuf",
    ]);
    // the JSON scene channels against @foxglove/schemas (npm), when fetched
    match std::env::var_os("ELHPLAN_FOXGLOVE_SCHEMAS") {
        Some(dir) => {
            cmd.arg("--foxglove-schemas").arg(dir);
        }
        None => eprintln!(
            "ELHPLAN_FOXGLOVE_SCHEMAS is not set: JSON scene not checked against Foxglove's schemas"
        ),
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "the PyPI mcap reader refused {}:\n{}{}",
        file.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

async fn recorded_equals_unrecorded(runner: Runner, tag: &str) {
    let dir = scratch(&format!("rec-{tag}"));
    let file = dir.join("with").join("run.mcap");
    let plain = episode(&runner, &dir.join("without"), None).await;
    let rec = episode(&runner, &dir.join("with"), Some(file.clone())).await;
    assert_eq!(key(&plain), key(&rec), "recording changed the episode");
    let stats = rec.recording.clone().expect("recording stats");
    assert_eq!(stats.error, None);
    assert!(stats.messages > 1000, "{stats:?}");
    // dropped samples are counted, never silent; on an idle machine none
    assert!(stats.dropped * 100 <= stats.messages, "{stats:?}");

    let i = record::inspect(&file).unwrap();
    assert!(i.complete && i.cut.is_none(), "{:?}", i.cut);
    assert_eq!(i.invalid(), 0, "{}", i.render());
    let total: u64 = i.channels.iter().map(|c| c.count).sum();
    assert_eq!(total, stats.messages);
    assert!(
        i.channels.iter().filter(|c| c.count > 0).count() >= 11,
        "{}",
        i.render()
    );
    assert_eq!(i.provenance["task"], "household-00");
    assert_eq!(i.last_status.map(|s| s.0), Some(true));
    assert!(!i.calls.is_empty(), "exchanges on their channel");
    // every dispatch and every call on the planner's channel
    assert_eq!(
        i.planner.get("dispatch").copied(),
        Some(rec.commands),
        "{:?}",
        i.planner
    );
    let asks: u64 = i
        .planner
        .iter()
        .filter(|(k, _)| k.starts_with("ask"))
        .map(|(_, v)| v)
        .sum();
    assert_eq!(asks, rec.calls, "{:?}", i.planner);
    // the coordinator's dispatch latency, read back: the same samples
    assert_eq!(i.dispatch, rec.dispatch, "inspect's dispatch figure");
    // and what validation decided without a call
    assert!(
        i.planner.keys().any(|k| k.starts_with("verdict ")),
        "{:?}",
        i.planner
    );
    assert_eq!(i.latency.len(), 2);
    foreign_reader(&file);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_episode_is_the_same_episode_in_process() {
    recorded_equals_unrecorded(Runner::InProcess, "inproc").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_episode_is_the_same_episode_with_processes() {
    recorded_equals_unrecorded(Runner::Processes(binaries()), "proc").await;
}

#[test]
fn a_sigkilled_run_leaves_a_recording_readable_to_within_a_second() {
    let dir = scratch("rec-kill");
    let file = dir.join("run.mcap");
    let mut cmd = elhplan_command();
    cmd.args(["run", "--quiet", "--clock", "realtime", "--speedup", "2"]);
    cmd.arg("--out").arg(&dir).arg("--record").arg(&file);
    let mut p = Proc::spawn("elhplan run", cmd).unwrap();
    // well into the episode: the recorder has flushed several times
    let start = Instant::now();
    while std::fs::metadata(&file).map_or(0, |m| m.len()) < 400_000 {
        if let Some(status) = p.child.try_wait().unwrap() {
            panic!("elhplan run ended before the kill: {status}");
        }
        assert!(
            start.elapsed() < Duration::from_secs(90),
            "no 400 kB of recording within 90 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let killed_at = shared_types::monotonic_ns();
    sigkill(p.child.id());
    let _ = p.wait_timeout(Duration::from_secs(5));
    let i = record::inspect(&file).unwrap();
    assert!(i.cut.is_some(), "a killed recording is not finished");
    let last = i.last_log_ns.expect("messages before the kill");
    let behind = killed_at.saturating_sub(last) as f64 / 1e9;
    assert!(behind <= 1.0, "the file ends {behind:.2} s before the kill");
    assert!(
        i.channels
            .iter()
            .any(|c| c.topic == "/elhplan/robot0/sensor" && c.count > 10)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replayed_lockstep_recording_gives_the_same_commands_tick_for_tick() {
    let dir = scratch("rec-replay");
    let file = dir.join("orig").join("run.mcap");
    let orig = episode(&Runner::InProcess, &dir.join("orig"), Some(file.clone())).await;
    let rec = Arc::new(record::read_recorded(&file).unwrap());
    assert_eq!(rec.provenance["task"], "household-00");
    let replay = |mode: PlannerMode, out: PathBuf| {
        let mut s = spec(Suite::Household, 0, 2, mode, &out);
        s.replay = Some(Arc::clone(&rec));
        s
    };
    let same = replay(PlannerMode::Elhplan, dir.join("same"));
    let r = Runner::InProcess
        .run(&same, Arc::new(HeuristicReasoner::new()), None)
        .await;
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!(key(&orig), key(&r), "the replay is the recorded episode");
    let cmp = read_comparison(&same.out_dir);
    assert!(cmp.identical(), "{cmp:?}");
    assert_eq!(cmp.compared, 2 * cmp.ticks);
    assert_eq!(cmp.ticks, orig.ss, "every recorded tick replayed");

    // another planner: what it would have commanded, against a world that
    // does not react
    let other = replay(PlannerMode::Stepwise, dir.join("other"));
    let r = Runner::InProcess
        .run(&other, Arc::new(HeuristicReasoner::new()), None)
        .await;
    assert!(r.error.is_none(), "{:?}", r.error);
    let cmp = read_comparison(&other.out_dir);
    assert!(cmp.compared > 0 && !cmp.identical(), "{cmp:?}");
    assert!(cmp.first_difference.is_some());
}

#[test]
fn a_realtime_recording_replays_at_its_recorded_timing() {
    const SPEEDUP: f64 = 5.0;
    let dir = scratch("rec-rt-replay");
    let file = dir.join("orig").join("run.mcap");
    let status = elhplan_command()
        .args(["run", "--quiet", "--clock", "realtime", "--speedup", "5"])
        .arg("--out")
        .arg(dir.join("orig"))
        .arg("--record")
        .arg(&file)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "elhplan run: {status}");
    let rec = record::read_recorded(&file).unwrap();
    let speedup = rec.recorded_speedup().expect("consecutive frames");
    assert!(
        (speedup / SPEEDUP - 1.0).abs() < 0.25,
        "recorded at x{SPEEDUP}, the frames say x{speedup:.2}"
    );
    let ticks = rec.frames[0].len() as f64;
    let start = Instant::now();
    let out = elhplan_command()
        .arg("replay")
        .arg(&file)
        .arg("--out")
        .arg(dir.join("replay"))
        .output()
        .unwrap();
    let took = start.elapsed().as_secs_f64();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("realtime recording, played at x"), "{text}");
    let cmp = read_comparison(&dir.join("replay"));
    assert!(cmp.ticks as f64 >= ticks * 0.9, "{cmp:?} of {ticks} ticks");
    assert!(cmp.compared > 0, "{cmp:?}");
    // paced as recorded, not as fast as the machine goes
    let paced = ticks * f64::from(shared_types::physical::FRAME_DT_S) / speedup;
    assert!(
        took >= paced * 0.8,
        "replayed {ticks} ticks in {took:.1} s; the recording took {paced:.1} s"
    );
}

fn read_comparison(dir: &Path) -> harness::bagplay::Comparison {
    let text = std::fs::read_to_string(dir.join(harness::bagplay::FILE_NAME)).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn the_sim_and_a_coordinator_started_by_hand_record_the_same_samples() {
    let run = elhplan_tests::TestRun::new("recby");
    let id = run.id.as_str().to_string();
    let dir = scratch("rec-by-hand");
    let (sim_file, coord_file) = (dir.join("sim.mcap"), dir.join("coord.mcap"));
    let mut sim = Command::new(bin_path("elhplan-sim"));
    sim.args([
        "--run-id",
        &id,
        "--suite",
        "household",
        "--index",
        "0",
        "--robots",
        "2",
    ]);
    sim.arg("--record").arg(&sim_file);
    let mut sim = Proc::spawn("sim", sim).unwrap();
    let mut coord = elhplan_command();
    coord.args(["coordinate", "--run-id", &id]);
    coord.arg("--record").arg(&coord_file);
    let mut coord = Proc::spawn("coordinator", coord).unwrap();
    let _agents: Vec<Proc> = (0..2)
        .map(|r| {
            let mut a = Command::new(bin_path("elhplan-agent"));
            a.args(["--run-id", &id, "--robot", &r.to_string()]);
            Proc::spawn(&format!("agent{r}"), a).unwrap()
        })
        .collect();
    assert!(
        coord
            .wait_timeout(Duration::from_secs(180))
            .unwrap()
            .success()
    );
    assert!(sim.wait_timeout(Duration::from_secs(30)).unwrap().success());
    let (a, b) = (
        record::inspect(&sim_file).unwrap(),
        record::inspect(&coord_file).unwrap(),
    );
    for i in [&a, &b] {
        assert!(i.complete, "{}", i.render());
        assert_eq!(i.invalid(), 0, "{}", i.render());
        assert_eq!(i.recorder["dropped"], "0", "{}", i.render());
        assert_eq!(i.last_status.map(|s| s.0), Some(true), "{}", i.render());
    }
    assert_eq!(a.provenance["provider"], "elhplan-sim");
    assert_eq!(b.provenance["planner"], "elhplan");
    // two recorders of one run: the same actions seen, every one of them
    let count = |i: &record::Inspection, t: &str| {
        i.channels
            .iter()
            .find(|c| c.topic == t)
            .map_or(0, |c| c.count)
    };
    for t in ["/elhplan/robot0/action", "/elhplan/robot1/report"] {
        assert_eq!(count(&a, t), count(&b, t), "{t}");
        assert!(count(&a, t) > 0, "{t}");
    }
}
