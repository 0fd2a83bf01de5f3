//! The `elhplan` binary as a user meets it: help, and bad values refused at
//! once with the flag's name. (Also makes `cargo test` build the binary the
//! end-to-end tests start.)
#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::{Duration, Instant};

fn elhplan(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_elhplan"))
        .args(args)
        .env("ELHPLAN_NO_BUILD", "1")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn inspect_refuses_what_is_not_a_recording_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("elhplan-cli-inspect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not a bag at all").unwrap();
    let (code, text) = elhplan(&["inspect", junk.to_str().unwrap()]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("is not an MCAP file"), "{text}");
    let absent = dir.join("absent.mcap");
    let (code, text) = elhplan(&["inspect", absent.to_str().unwrap()]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("absent.mcap"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn help_lists_every_subcommand() {
    let (code, text) = elhplan(&["--help"]);
    assert_eq!(code, 0, "{text}");
    for sub in ["run", "bench", "coordinate", "estop", "clean", "inspect"] {
        assert!(text.contains(sub), "{sub} missing from: {text}");
    }
}

#[test]
fn bad_values_are_refused_at_once_naming_the_flag() {
    for (args, flag) in [
        (&["bench", "--trials", "0"][..], "--trials"),
        (&["bench", "--robots", "17"][..], "--robots"),
        (&["bench", "--planner", "fast"][..], "--planner"),
        (&["bench", "--tasks", "5-2"][..], "--tasks"),
        (
            &["bench", "--suite", "unseen", "--tasks", "48"][..],
            "the suite has 48 tasks",
        ),
        (&["run", "--clock", "wallclock"][..], "--clock"),
        (
            &["run", "--clock", "realtime", "--speedup", "100"][..],
            "--speedup 100: at most 20 in realtime",
        ),
        (
            &["run", "--clock", "realtime", "--speedup", "1e6"][..],
            "at most 20 in realtime",
        ),
        (&["run", "--suite", "kitchen"][..], "--suite"),
        (
            &["run", "--fault", "explode@10"][..],
            "unknown fault `explode`",
        ),
        (&["run", "--fault", "kill-agent:0"][..], "--fault"),
        (
            &["run", "--fault", "kill-agent:5@10"][..],
            "robot 5 is not in the team of 2",
        ),
        (
            &[
                "run",
                "--fault",
                "kill-agent:0@10",
                "--runner",
                "in-process",
            ][..],
            "--runner process",
        ),
        (&["bench", "--faults", "stop-agent:1@10+x"][..], "--fault"),
        (
            &["bench", "--mistake-levels", "none,medium"][..],
            "--mistake-levels needs --reasoner synthetic",
        ),
        (
            &[
                "bench",
                "--reasoner",
                "synthetic",
                "--mistake-levels",
                "none,awful",
            ][..],
            "--mistake-levels",
        ),
        (
            &[
                "bench",
                "--reasoner",
                "synthetic",
                "--mistakes",
                "low",
                "--mistake-levels",
                "none,high",
            ][..],
            "not both",
        ),
        (
            &[
                "bench",
                "--faults",
                "kill-agent:0@10",
                "--runner",
                "in-process",
            ][..],
            "--runner process",
        ),
    ] {
        let t0 = Instant::now();
        let (code, text) = elhplan(args);
        assert_ne!(code, 0, "{args:?} accepted: {text}");
        assert!(text.contains(flag), "{args:?}: {text}");
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "{args:?} took {:?}",
            t0.elapsed()
        );
    }
}

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("elh-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The README's task example, exactly as written there.
fn readme_task() -> String {
    let readme = include_str!("../../README.md");
    let start = readme.find("```json\n{\n  \"name\": \"my-tea\"").unwrap() + "```json\n".len();
    let len = readme[start..].find("```").unwrap();
    readme[start..start + len].to_string()
}

#[test]
fn bad_task_files_and_values_exit_2_at_once_naming_the_field_leaving_nothing() {
    let dir = scratch("bad");
    let task = readme_task();
    let write = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let class = write("class.json", task.replace("\"cupcake\"", "\"spaceship\""));
    let room = write("room.json", task.replace("\"bedroom\"", "\"garage\""));
    let robots = write(
        "robots.json",
        task.replace("\"robots\": 2", "\"robots\": 0"),
    );
    let count = write("count.json", task.replace("\"count\": 2", "\"count\": 0"));
    let json = write("json.json", task.replace("\"goal\"", "\"gaol\""));
    let missing = dir.join("missing.json").display().to_string();
    let out = dir.join("out");
    let out_s = out.display().to_string();
    for (args, needle) in [
        (vec!["--task", &class], "goal[0].class"),
        (vec!["--task", &room], "house.rooms[2]"),
        (vec!["--task", &robots], "robots"),
        (vec!["--task", &count], "goal[0].count"),
        (vec!["--task", &json], "gaol"),
        (vec!["--task", &missing], "missing.json"),
        (vec!["--index", "99"], "--index"),
        (vec!["--speedup=-1"], "--speedup"),
        (vec!["--speedup=inf"], "--speedup"),
        (vec!["--speedup=0"], "--speedup"),
        (vec!["--robots", "17"], "--robots"),
        (vec!["--task", &class, "--robots", "3"], "goal[0].class"),
    ] {
        let mut all = vec!["run", "--quiet", "--out", &out_s];
        all.extend(args.iter().copied());
        let t0 = Instant::now();
        let (code, text) = elhplan(&all);
        let took = t0.elapsed();
        assert_eq!(code, 2, "{args:?}: {text}");
        assert!(
            text.contains(needle),
            "{args:?} should name {needle}: {text}"
        );
        assert!(took < Duration::from_secs(3), "{args:?} took {took:?}");
        assert!(!out.exists(), "{args:?} left {}", out.display());
        assert!(!text.contains('\u{1b}'), "{args:?}: ANSI in {text:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_readme_task_runs_as_written_with_its_own_team_size() {
    let dir = scratch("readme");
    // the example as written (lower-case room kinds), with 3 robots to show
    // the file's value holds without --robots
    let task = readme_task().replace("\"robots\": 2", "\"robots\": 3");
    let path = dir.join("my-tea.json");
    std::fs::write(&path, task).unwrap();
    let out = dir.join("out/run");
    let (p, o) = (path.display().to_string(), out.display().to_string());
    let args = [
        "run",
        "--task",
        &p,
        "--out",
        &o,
        "--quiet",
        "--runner",
        "in-process",
    ];
    let (code, text) = elhplan(&args);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("run id: "), "{text}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["robots"], 3, "{m}");
    assert_eq!(m["failed"], false, "{m}");
    assert!(m["startup-s"].as_f64().unwrap() > 0.0, "{m}");
    assert!(text.contains(m["run-id"].as_str().unwrap()), "{text}");
    // the lock is gone, so the same command runs again into the same folder
    assert!(!out.join(".elhplan.lock").exists());
    let (code, text) = elhplan(&args);
    assert_eq!(code, 0, "{text}");
    // a live run's lock (pid 1 always lives) is refused, naming the folder
    std::fs::write(out.join(".elhplan.lock"), "1\n").unwrap();
    let t0 = Instant::now();
    let (code, text) = elhplan(&args);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("in use") && text.contains(&o), "{text}");
    assert!(t0.elapsed() < Duration::from_secs(3));
    // a dead run's lock is taken over
    std::fs::write(out.join(".elhplan.lock"), format!("{}\n", u32::MAX - 1)).unwrap();
    let (code, text) = elhplan(&args);
    assert_eq!(code, 0, "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn realtime_starts_without_the_brief_gap_even_at_quarter_speed() {
    let dir = scratch("rt");
    // 20 frames at 0.25: 8 s of wall time; the brief used to come every 100
    // ticks (40 s here), so the robots never started
    let task = readme_task().replace("\"horizon\": 1500", "\"horizon\": 20");
    let path = dir.join("short.json");
    std::fs::write(&path, task).unwrap();
    let out = dir.join("out");
    let (p, o) = (path.display().to_string(), out.display().to_string());
    let (code, text) = elhplan(&[
        "run",
        "--task",
        &p,
        "--out",
        &o,
        "--quiet",
        "--runner",
        "in-process",
        "--clock",
        "realtime",
        "--speedup",
        "0.25",
    ]);
    assert_eq!(code, 0, "{text}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let startup = m["startup-s"].as_f64().unwrap();
    assert!(startup > 0.0 && startup < 3.0, "start-up {startup} s: {m}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mistake_levels_give_a_robustness_table_a_figure_and_a_folder_per_level() {
    let out = scratch("levels");
    let (code, text) = elhplan(&[
        "bench",
        "--suite",
        "household",
        "--tasks",
        "0",
        "--planner",
        "elhplan,stepwise",
        "--robots",
        "2",
        "--reasoner",
        "synthetic",
        "--mistake-levels",
        "none,high",
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{text}");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    for want in [
        "## Robustness",
        "| elhplan | 2 | none |",
        "| elhplan | 2 | high |",
        "| stepwise | 2 | high |",
        "paired per episode",
        "Mechanisms (mean per episode)",
    ] {
        assert!(summary.contains(want), "{want} missing from:\n{summary}");
    }
    assert!(out.join("figures/robustness.svg").is_file());
    let lines = |level: &str| -> Vec<serde_json::Value> {
        std::fs::read_to_string(out.join(format!("mistakes-{level}/results.jsonl")))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let (none, high) = (lines("none"), lines("high"));
    assert_eq!((none.len(), high.len()), (2, 2));
    let count = |rs: &[serde_json::Value], key: &str| -> u64 {
        rs.iter()
            .map(|r| match &r["metrics"][key] {
                serde_json::Value::Object(m) => m.values().filter_map(|v| v.as_u64()).sum(),
                v => v.as_u64().unwrap_or(0),
            })
            .sum()
    };
    // The mechanism ran: mistakes were made and refused, none reached a robot.
    assert_eq!(count(&none, "rejected-actions"), 0);
    assert!(count(&high, "rejected-actions") > 0, "{summary}");
    assert_eq!(count(&high, "dispatched-infeasible"), 0);
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn an_estop_for_a_run_that_is_not_live_is_refused_and_leaves_nothing() {
    let id = "nosuchrun-1234";
    let (code, text) = elhplan(&["estop", "--run-id", id, "--hold-s", "0"]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("no live run `nosuchrun-1234`"), "{text}");
    assert!(text.contains("nothing was stopped"), "{text}");
    assert!(!text.contains("estop engaged"), "{text}");
    let run = shared_types::bus::RunId::new(id).unwrap();
    assert_eq!(
        shared_types::bus::count_run_files(&run),
        0,
        "files left behind"
    );
    // releasing every operator's stop must be asked for explicitly
    let (code, text) = elhplan(&["estop", "--run-id", id, "--all"]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("--resume"), "{text}");
    let (code, text) = elhplan(&["estop", "--run-id", id, "--hold-s", "1e9"]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("hold-s"), "{text}");
}

#[test]
fn timeouts_urls_and_latencies_are_refused_before_anything_runs() {
    let out = std::env::temp_dir().join(format!("elhplan-cli-refuse-{}", std::process::id()));
    let o = out.to_string_lossy().to_string();
    for (args, needle) in [
        (vec!["run", "--timeout-s", "0", "--out", &o], "--timeout-s"),
        (
            vec!["bench", "--timeout-s", "0", "--out", &o],
            "--timeout-s",
        ),
        (
            vec![
                "run",
                "--reasoner",
                "llm",
                "--llm-base-url",
                "not a url",
                "--out",
                &o,
            ],
            "llm-base-url",
        ),
        (
            vec![
                "run",
                "--reasoner",
                "llm",
                "--llm-base-url",
                "ftp://host/v1",
                "--out",
                &o,
            ],
            "llm-base-url",
        ),
        (
            vec!["run", "--reasoner-latency", "1e9s", "--out", &o],
            "--reasoner-latency",
        ),
    ] {
        let t0 = Instant::now();
        let (code, text) = elhplan(&args);
        assert_eq!(code, 2, "{args:?}: {text}");
        assert!(text.contains(needle), "{args:?}: {text}");
        assert!(t0.elapsed() < Duration::from_secs(10), "{args:?} took long");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

/// The committed example site.
const EXAMPLE_SITE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../sites/example/site.json");

/// `elhplan run --site` of the example site on `runner` with `extra`
/// flags, which must exit 0: its folder and its metrics.
fn rehearse_site(runner: &str, extra: &[&str]) -> (std::path::PathBuf, serde_json::Value) {
    let out = scratch(&format!("site-{runner}{}", extra.join("")));
    let o = out.display().to_string();
    let mut args = vec![
        "run",
        "--site",
        EXAMPLE_SITE,
        "--out",
        &o,
        "--quiet",
        "--runner",
        runner,
    ];
    args.extend_from_slice(extra);
    let (code, text) = elhplan(&args);
    assert_eq!(code, 0, "{runner} {extra:?}: {text}");
    let m =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    (out, m)
}

/// `elhplan run --site`: a real building rehearsed in the simulator before
/// its robots are switched on, the site's own goal met, by both runners
/// (the process runner hands the sim `--site`); a team larger than the
/// site's starts is refused naming the flag.
#[test]
fn a_site_is_rehearsed_in_the_simulator_to_its_goal() {
    for runner in ["in-process", "process"] {
        let (out, m) = rehearse_site(runner, &[]);
        assert_eq!(m["task"], "site-example", "{m}");
        assert_eq!(
            (m["robots"].as_u64(), m["tr"].as_f64()),
            (Some(2), Some(1.0)),
            "{runner}: {m}"
        );
        assert_eq!(m["failed"], false, "{m}");
        std::fs::remove_dir_all(&out).unwrap();
    }
    let out = scratch("site-too-many");
    let (code, text) = elhplan(&[
        "run",
        "--site",
        EXAMPLE_SITE,
        "--robots",
        "3",
        "--out",
        &out.display().to_string(),
    ]);
    assert_eq!(code, 2, "{text}");
    assert!(
        text.contains("--robots") && text.contains("starts for 1-2"),
        "{text}"
    );
    assert!(!out.join("metrics.json").exists());
}

/// `elhplan run --agent-motion waypoint`: the agents send their paths'
/// waypoints and the simulator drives to them (a rehearsal of robots whose
/// Nav2 `elhplan-ros2 --waypoints nav2` will drive); the site's goal is met
/// by both runners, and the process runner's agents say how they drive.
#[test]
fn a_site_is_rehearsed_with_waypoint_driven_agents() {
    for runner in ["in-process", "process"] {
        let (out, m) = rehearse_site(runner, &["--agent-motion", "waypoint"]);
        assert_eq!(m["tr"].as_f64(), Some(1.0), "{runner}: {m}");
        if runner == "process" {
            let log = std::fs::read_to_string(out.join("agent0.log")).unwrap();
            assert!(log.contains("motion=Waypoint"), "{log}");
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
}

#[test]
fn a_run_whose_bus_cannot_be_made_fails_at_once_in_its_own_words_and_starts_nothing() {
    use std::os::unix::fs::PermissionsExt;
    // A bus root other users may write in: whoever can write there can
    // break or impersonate the run's nodes, so nothing may start on it.
    let dir = scratch("openroot");
    let root = dir.join("root");
    std::fs::create_dir(&root).unwrap();
    std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o777)).unwrap();
    let out_dir = dir.join("out");
    let t = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_elhplan"))
        .args(["run", "--out", &out_dir.display().to_string()])
        .env("ELHPLAN_NO_BUILD", "1")
        .env("ELHPLAN_BUS_ROOT", &root)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
    assert_ne!(out.status.code(), Some(0), "{text}");
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "took {:?}",
        t.elapsed()
    );
    assert!(
        text.contains(&root.display().to_string()) && text.contains("0777"),
        "names the root and why: {text}"
    );
    assert!(!out_dir.join("sim.log").exists(), "no child was started");
    assert_eq!(
        std::fs::read_dir(&root).unwrap().count(),
        0,
        "nothing was created in the refused root"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The parent pid and the arguments of process `pid`, from /proc.
fn proc_args(pid: &str) -> Option<(u32, Vec<String>)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // `pid (comm) state ppid ...`: comm may hold spaces, so split after ')'
    let ppid = stat
        .rsplit_once(')')?
        .1
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    let raw = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let args = raw
        .split(|b| *b == 0)
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect();
    Some((ppid, args))
}

#[test]
fn the_run_id_a_child_shows_in_proc_comes_too_late_to_squat_the_run() {
    use shared_types::bus::{Bus, RunId, remove_run_files, run_files};
    // The node counter's name after the prefix, learnt from a probe run.
    let probe = RunId::fresh("probe");
    let bus = Bus::<iceoryx2::prelude::ipc::Service>::join(&probe, "probe").unwrap();
    let suffix = run_files(&probe)
        .iter()
        .filter_map(|p| p.file_name()?.to_str().map(str::to_string))
        .find(|n| n.ends_with("global_mgmt"))
        .and_then(|n| n.strip_prefix(&probe.prefix()).map(str::to_string))
        .unwrap();
    drop(bus);
    remove_run_files(&probe);
    let dir = scratch("squat");
    let child = Command::new(env!("CARGO_BIN_EXE_elhplan"))
        .args(["run", "--runner", "process", "--quiet"])
        .args(["--out", &dir.join("out").display().to_string()])
        .env("ELHPLAN_NO_BUILD", "1")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // A stranger watches /proc as any user may: the moment a child of the
    // launcher shows `--run-id X`, it tries to create X's node counter.
    let launcher = child.id();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut tried = None;
    while tried.is_none() && Instant::now() < deadline {
        for entry in std::fs::read_dir("/proc").unwrap().flatten() {
            let pid = entry.file_name().to_string_lossy().into_owned();
            let Some((ppid, args)) = proc_args(&pid) else {
                continue;
            };
            let Some(i) = args.iter().position(|a| a == "--run-id") else {
                continue;
            };
            if ppid != launcher {
                continue;
            }
            let run = RunId::new(&args[i + 1]).unwrap();
            let path = std::path::Path::new("/dev/shm").join(format!("{}{suffix}", run.prefix()));
            let squat = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path);
            if squat.is_ok() {
                let _ = std::fs::remove_file(&path);
            }
            tried = Some(squat.map(|_| ()).map_err(|e| e.kind()));
            break;
        }
    }
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(
        tried,
        Some(Err(std::io::ErrorKind::AlreadyExists)),
        "the counter must exist before any child shows the id"
    );
    assert_eq!(out.status.code(), Some(0), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}
