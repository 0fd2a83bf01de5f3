//! Safe by construction: a SIGKILLed launcher leaves no process and (after
//! `elhplan clean`) no file, a live parallel run keeps its files, and the
//! run's files are owner-only. (Forgeries: a stray process gets no writer
//! slot at all, `safety_writers.rs`; the `command_seq` bound is tested on
//! the agent, `agent-runtime/tests/plausibility.rs`.)
#![allow(clippy::unwrap_used)]

use elhplan_tests::{bin_path, elhplan_command, scratch};
use iceoryx2::prelude::ipc;
use shared_types::bus::{self, Bus, RunId, Topic};
use shared_types::{RobotId, SensorFrame};
use std::os::unix::fs::PermissionsExt;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// `(pid, program, run id)` of every process whose command line has a
/// `--run-id` containing `needle`.
fn run_processes(needle: &str) -> Vec<(u32, String, String)> {
    elhplan_tests::process_cmdlines()
        .into_iter()
        .filter_map(|(pid, args)| {
            let i = args.iter().position(|a| a == "--run-id")?;
            let id = args.get(i + 1).filter(|id| id.contains(needle))?;
            let prog = args[0].rsplit('/').next().unwrap_or_default().to_string();
            Some((pid, prog, id.clone()))
        })
        .collect()
}

#[test]
fn a_sigkilled_launcher_leaves_no_process_and_clean_leaves_no_file() {
    let out = scratch("orphans");
    let elhplan = bin_path("elhplan");
    let dir = elhplan.parent().unwrap().to_path_buf();
    let mut launcher = elhplan_command()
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
        .env("ELHPLAN_BIN_DIR", &dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The run id, from a child of the launcher (ids carry no pid).
    let start = Instant::now();
    let needle = loop {
        let child = elhplan_tests::process_cmdlines()
            .into_iter()
            .filter(|(pid, _)| elhplan_tests::parent_pid(*pid) == Some(launcher.id()))
            .find_map(|(_, args)| {
                let i = args.iter().position(|a| a == "--run-id")?;
                args.get(i + 1).cloned()
            });
        if let Some(id) = child {
            break id;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the launcher started no child"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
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
    let before = bus::count_run_files(&run);
    eprintln!(
        "no process of the run alive {} ms after SIGKILL; {before} files left before clean",
        gone.as_millis(),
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
    let clean = elhplan_command().arg("clean").output().unwrap();
    assert!(clean.status.success(), "{clean:?}");
    let said = String::from_utf8_lossy(&clean.stdout).trim().to_string();
    eprintln!("clean: {said}");
    // it counts what went, iceoryx2's own dead-node cleanup included (it
    // said "removed 1 files" after 161 went)
    let removed: usize = said
        .strip_prefix("removed ")
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .expect("clean says how many files it removed");
    assert!(
        removed >= before,
        "clean said {removed}, the run had {before}"
    );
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
