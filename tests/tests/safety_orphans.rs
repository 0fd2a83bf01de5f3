//! Safe by construction: a SIGKILLed launcher leaves no process and (after
//! `elhplan clean`) no file, a live parallel run keeps its files, the run's
//! files are owner-only, and forged messages from a stray local process
//! neither take a robot out of the team nor make a result claim success.
#![allow(clippy::unwrap_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::PlannerMode;
use elhplan_tests::{bin_path, binaries, scratch, spec};
use harness::episode::{EpisodeResult, run_episode};
use iceoryx2::prelude::ipc;
use shared_types::bus::{self, Bus, RunId, Topic};
use shared_types::task::Suite;
use shared_types::{ActionCommand, EpisodeStatus, RobotId, SensorFrame};
use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// `(pid, program, run id)` of every process whose command line has a
/// `--run-id` containing `needle`.
fn run_processes(needle: &str) -> Vec<(u32, String, String)> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in entries.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(raw) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = raw
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        if let Some(i) = args.iter().position(|a| a == "--run-id")
            && let Some(id) = args.get(i + 1)
            && id.contains(needle)
        {
            let prog = args[0].rsplit('/').next().unwrap_or_default().to_string();
            out.push((pid, prog, id.clone()));
        }
    }
    out
}

#[test]
fn a_sigkilled_launcher_leaves_no_process_and_clean_leaves_no_file() {
    let out = scratch("orphans");
    let elhplan = bin_path("elhplan");
    let dir = elhplan.parent().unwrap().to_path_buf();
    let mut launcher = Command::new(&elhplan)
        .args([
            "run",
            "--suite",
            "household",
            "--index",
            "2",
            "--robots",
            "2",
            // Realtime: the episode is still running when the launcher dies.
            "--clock",
            "realtime",
            "--quiet",
            "--timeout-s",
            "120",
            "--out",
        ])
        .arg(&out)
        .env("ELHPLAN_NO_BUILD", "1")
        .env("ELHPLAN_BIN_DIR", &dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The launcher's run ids carry its pid in hex.
    let needle = format!("-{:x}-", launcher.id());
    let start = Instant::now();
    let procs = loop {
        let p = run_processes(&needle);
        let agents = p
            .iter()
            .filter(|(_, prog, _)| prog == "elhplan-agent")
            .count();
        if agents == 2 && p.iter().any(|(_, prog, _)| prog == "elhplan-sim") {
            break p;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the run did not start: {p:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let run = RunId::new(&procs[0].2).unwrap();
    // Let the launcher tighten the run's files (it does 0.5 s in).
    std::thread::sleep(Duration::from_millis(1200));
    let files = bus::run_files(&run);
    assert!(!files.is_empty(), "a live run has files");
    let mut loose = Vec::new();
    for f in &files {
        let mode = std::fs::metadata(f)
            .map(|m| m.permissions().mode() & 0o777)
            .unwrap_or(0);
        eprintln!("{mode:o} {}", f.display());
        if mode & 0o077 != 0 {
            loose.push(format!("{mode:o} {}", f.display()));
        }
    }
    assert!(loose.is_empty(), "files open to others: {loose:?}");

    launcher.kill().unwrap(); // SIGKILL: no handler, no cleanup in the launcher
    launcher.wait().unwrap();
    let killed = Instant::now();
    let gone = loop {
        let left = run_processes(&needle);
        if left.is_empty() {
            break killed.elapsed();
        }
        assert!(
            killed.elapsed() < Duration::from_secs(1),
            "alive 1 s after the launcher's SIGKILL: {left:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    eprintln!(
        "no process of the run alive {} ms after SIGKILL; {} files left before clean",
        gone.as_millis(),
        bus::count_run_files(&run)
    );

    // A second, live run: a node of this test with a publisher.
    let live = RunId::fresh("live");
    let bus = Bus::<ipc::Service>::join(&live, "holder").unwrap();
    let _tx = bus
        .publisher::<SensorFrame>(Topic::Sensor(RobotId(0)))
        .unwrap();
    let live_files = bus::count_run_files(&live);
    assert!(live_files > 0);

    // Children stopped by their death signal may still be removing their
    // node files; clean is for dead runs, so give them a moment.
    std::thread::sleep(Duration::from_millis(200));
    let clean = Command::new(&elhplan).arg("clean").output().unwrap();
    assert!(clean.status.success(), "{clean:?}");
    eprintln!("clean: {}", String::from_utf8_lossy(&clean.stdout).trim());
    let left = bus::run_files(&run);
    assert!(left.is_empty(), "files of the dead run left: {left:?}");
    assert_eq!(
        bus::count_run_files(&live),
        live_files,
        "clean touched a live run"
    );
    drop(_tx);
    drop(bus);
    bus::remove_run_files(&live);
    assert_eq!(bus::count_run_files(&live), 0);
}

/// Finds the run id of the episode this process started for `tag` (run
/// ids carry the tag and this process's pid).
fn find_run(tag: &str, stop: &AtomicBool) -> Option<RunId> {
    let needle = format!("{tag}-{:x}-", std::process::id());
    while !stop.load(Ordering::Relaxed) {
        if let Some((_, _, id)) = run_processes(&needle).into_iter().next() {
            return RunId::new(&id).ok();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

async fn episode(index: usize, tag: &str) -> EpisodeResult {
    let out = scratch(tag);
    run_episode(
        &spec(Suite::Transport, index, 2, PlannerMode::Elhplan, &out),
        &binaries(),
        Arc::new(HeuristicReasoner::new()),
        None,
    )
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_forged_command_seq_does_not_take_a_robot_out_of_the_team() {
    let reference = episode(1, "seqref").await;
    assert!(reference.error.is_none(), "{:?}", reference.error);

    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = Arc::clone(&stop);
    let forger = std::thread::spawn(move || -> u32 {
        let Some(run) = find_run("transpor", &stop2) else {
            return 0;
        };
        let bus = Bus::<ipc::Service>::join(&run, "forger").unwrap();
        // Take the relay's writer slot and copy a genuine command.
        let rx = bus
            .subscriber::<ActionCommand>(Topic::Action(RobotId(0)))
            .unwrap();
        let mut tx = bus
            .publisher::<ActionCommand>(Topic::Action(RobotId(0)))
            .unwrap();
        let mut sent = 0;
        while !stop2.load(Ordering::Relaxed) && sent < 5 {
            if let Ok(Some(mut c)) = rx.latest() {
                c.command_seq = 0xFFFF_FF00;
                if tx.send(&c).is_ok() {
                    sent += 1;
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        sent
    });
    let forged = episode(1, "seqforged").await;
    stop.store(true, Ordering::Relaxed);
    let sent = forger.join().unwrap();
    assert!(sent > 0, "the forger found no command to copy");
    assert!(forged.error.is_none(), "{:?}", forged.error);
    assert_eq!(
        (forged.tr, forged.ss, forged.finished, forged.commands),
        (
            reference.tr,
            reference.ss,
            reference.finished,
            reference.commands
        ),
        "the forgery changed the episode"
    );
    let dropped = forged
        .rejected
        .get("agent0/commands-implausible")
        .copied()
        .unwrap_or(0);
    assert!(dropped > 0, "not counted: {:?}", forged.rejected);
    assert!(forged.rejected_messages >= dropped);
    assert!(forged.inconsistent.is_none(), "{:?}", forged.inconsistent);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_forged_final_status_does_not_yield_a_success() {
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = Arc::clone(&stop);
    let forger = std::thread::spawn(move || -> (bool, bool) {
        let Some(run) = find_run("househol", &stop2) else {
            return (false, false);
        };
        let bus = Bus::<ipc::Service>::join(&run, "forger").unwrap();
        let rx = bus.subscriber::<EpisodeStatus>(Topic::Status).unwrap();
        // Wait for the sim's own statuses (its publisher exists then).
        let mut genuine = loop {
            if let Ok(Some(s)) = rx.latest()
                && s.header.tick > 20
            {
                break s;
            }
            if stop2.load(Ordering::Relaxed) {
                return (false, false);
            }
            std::thread::sleep(Duration::from_millis(2));
        };
        // The status service admits the HAL and one relay: the forger gets
        // the relay's slot, a second forged publisher is refused.
        let Ok(mut tx) = bus.publisher::<EpisodeStatus>(Topic::Status) else {
            return (false, false);
        };
        let second_refused = bus.publisher::<EpisodeStatus>(Topic::Status).is_err();
        genuine.done = 1;
        genuine.satisfied = genuine.total;
        genuine.finished_tick = genuine.header.tick as u32;
        let sent = tx.send(&genuine).is_ok();
        if let Ok(w) = bus.waker(Topic::WakeCoordinator) {
            let _ = w.wake();
        }
        // Hold the ports until the episode is over.
        while !stop2.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(10));
        }
        (sent, second_refused)
    });
    let out = scratch("statusforged");
    let r = run_episode(
        &spec(Suite::Household, 3, 2, PlannerMode::Elhplan, &out),
        &binaries(),
        Arc::new(HeuristicReasoner::new()),
        None,
    )
    .await;
    stop.store(true, Ordering::Relaxed);
    let (sent, second_refused) = forger.join().unwrap();
    assert!(sent, "the forger could not publish");
    assert!(second_refused, "a third status writer was admitted");
    assert!(r.error.is_none(), "{:?}", r.error);
    let inc = r.inconsistent.expect("the cross-check saw nothing");
    assert!(inc.coordinator.finished_frame.is_some(), "{inc:?}");
    assert_ne!(Some(inc.coordinator), inc.sim, "{inc:?}");
    assert!(!r.finished, "a forged status made the result claim success");
}
