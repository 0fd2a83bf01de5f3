//! Helpers for end-to-end tests: fresh run ids, child processes that are
//! always reaped, and cleanup of a run's shared memory.

use shared_types::bus::{self, RunId};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A child process killed and reaped on drop, so a failing test leaves no orphans.
pub struct Proc {
    /// The child.
    pub child: Child,
    /// Label for messages.
    pub name: String,
}

impl Proc {
    /// Spawns `cmd` with piped stdout.
    pub fn spawn(name: &str, mut cmd: Command) -> anyhow::Result<Proc> {
        let child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()?;
        Ok(Proc {
            child,
            name: name.to_string(),
        })
    }

    /// Waits for exit up to `timeout`; kills on timeout.
    pub fn wait_timeout(&mut self, timeout: Duration) -> anyhow::Result<std::process::ExitStatus> {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Ok(status);
            }
            if start.elapsed() > timeout {
                let _ = self.child.kill();
                anyhow::bail!("{} did not exit within {timeout:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// A run id unique to this test, with its files removed when dropped.
pub struct TestRun {
    /// The id.
    pub id: RunId,
}

impl TestRun {
    /// A fresh run for test `tag`.
    pub fn new(tag: &str) -> TestRun {
        TestRun {
            id: RunId::fresh(tag),
        }
    }
}

impl Drop for TestRun {
    fn drop(&mut self) {
        bus::remove_run_files(&self.id);
    }
}

/// Reads lines from a child's stdout until one starts with `prefix`.
pub fn wait_for_line(child: &mut Child, prefix: &str, timeout: Duration) -> anyhow::Result<String> {
    use std::io::{BufRead, BufReader};
    let out = child
        .stdout
        .take()
        .ok_or_else(|| anyhow::anyhow!("no stdout"))?;
    let (tx, rx) = std::sync::mpsc::channel();
    let prefix = prefix.to_string();
    std::thread::spawn(move || {
        let reader = BufReader::new(out);
        for line in reader.lines().map_while(Result::ok) {
            if line.starts_with(&prefix) {
                let _ = tx.send(line);
                return;
            }
        }
    });
    Ok(rx.recv_timeout(timeout)?)
}

/// Path of a workspace binary (built by `cargo test --workspace`, which
/// builds every member's binaries next to the test executables).
pub fn bin_path(name: &str) -> std::path::PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    let mut dir = exe
        .parent()
        .map(std::path::Path::to_path_buf)
        .unwrap_or_default();
    if dir.ends_with("deps") {
        dir.pop();
    }
    let p = dir.join(name);
    assert!(
        p.is_file(),
        "{} is missing: run `cargo test --workspace` (or `cargo build -p sim -p agent-runtime`) first",
        p.display()
    );
    p
}

/// The `elhplan` binary of this build, told not to build anything: a test
/// inherits cargo's `CARGO` variable, under which `elhplan run` would first
/// rebuild the sim and agent with another feature set (minutes on a clean
/// clone: CI once spent a recording test's whole 90 s budget in that build).
pub fn elhplan_command() -> Command {
    let mut cmd = Command::new(bin_path("elhplan"));
    cmd.env("ELHPLAN_NO_BUILD", "1");
    cmd
}

/// The sim and agent binaries of this build, for `harness::episode`.
pub fn binaries() -> harness::launch::Binaries {
    harness::launch::Binaries {
        sim: bin_path("elhplan-sim"),
        agent: bin_path("elhplan-agent"),
    }
}

/// A lockstep episode spec with the heuristic planner in `mode`.
pub fn spec(
    suite: shared_types::task::Suite,
    index: usize,
    robots: u8,
    mode: coordinator::planner::PlannerMode,
    out: &std::path::Path,
) -> harness::episode::EpisodeSpec {
    harness::episode::EpisodeSpec {
        task: harness::episode::TaskRef::Suite { suite, index },
        robots,
        seed: None,
        horizon: None,
        trial: 0,
        planner: coordinator::planner::PlannerConfig::for_mode(mode),
        clock: coordinator::runtime::ClockMode::Lockstep,
        out_dir: out.to_path_buf(),
        timeout: Duration::from_secs(240),
        speedup: 1.0,
        extra_sim_args: Vec::new(),
        supervision: Default::default(),
        faults: Vec::new(),
        record: None,
        replay: None,
        agent_motion: Default::default(),
    }
}

/// A scratch directory under the target dir, emptied first.
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir()
        .join("elhplan-tests")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::create_dir_all(&dir);
    dir
}

/// One robot's frames in tick order, each with the wall time it was read.
pub type Track = Vec<(Instant, shared_types::SensorFrame)>;

/// Appends the frames waiting on `rx` that are newer than the last one kept.
pub fn read_new(
    rx: &bus::Rx<iceoryx2::prelude::ipc::Service, shared_types::SensorFrame>,
    track: &mut Track,
) -> Result<(), bus::BusError> {
    rx.drain(|f| {
        if track
            .last()
            .is_none_or(|(_, l)| f.header.tick > l.header.tick)
        {
            track.push((Instant::now(), f.clone()));
        }
    })
    .map(|_| ())
}

/// Planar speed between two frames of one robot, m/s (from their ticks).
pub fn speed(a: &shared_types::SensorFrame, b: &shared_types::SensorFrame) -> f32 {
    let dt = (b.header.tick.saturating_sub(a.header.tick)).max(1) as f32
        * shared_types::physical::FRAME_DT_S;
    b.pose.dist_xy(a.pose.x, a.pose.y) / dt
}

/// Wall clock in milliseconds since the Unix epoch (what the coordinator
/// stamps on lost and rejoined robots).
pub use shared_types::header::unix_ms;

/// `(pid, argv)` of every process this user can see, from `/proc`.
pub fn process_cmdlines() -> Vec<(u32, Vec<String>)> {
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
        let argv = raw
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        out.push((pid, argv));
    }
    out
}

/// The parent of process `pid`, from `/proc/<pid>/stat` (run ids carry no
/// pid, so a test finds its run's processes by who started them).
pub fn parent_pid(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // `pid (comm) state ppid ...`: comm may hold spaces, so split after ')'
    stat.rsplit_once(')')?
        .1
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// [`pids_of_run`], waited for up to `timeout` (agents start once the
/// coordinator is ready); empty if none appeared in time.
pub fn wait_for_pids(run: &RunId, args: &[&str], timeout: Duration) -> Vec<u32> {
    let t = std::time::Instant::now();
    loop {
        let p = pids_of_run(run, args);
        if !p.is_empty() || t.elapsed() > timeout {
            return p;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Pids of the processes whose command line has `--run-id <run>` and every
/// one of `args` (e.g. `["--robot", "0"]` in that order).
pub fn pids_of_run(run: &RunId, args: &[&str]) -> Vec<u32> {
    let id = run.to_string();
    process_cmdlines()
        .into_iter()
        .filter(|(_, argv)| {
            let has = |seq: &[&str]| {
                argv.windows(seq.len())
                    .any(|w| w.iter().zip(seq).all(|(a, b)| a == b))
            };
            has(&["--run-id", id.as_str()]) && (args.is_empty() || has(args))
        })
        .map(|(pid, _)| pid)
        .collect()
}

/// SIGKILL to `pid` (a process this test started, directly or through the
/// launcher under test).
pub fn sigkill(pid: u32) {
    let _ = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status();
}

/// Blocks until the run's `EpisodeStatus` reaches `tick` (an observer
/// subscriber); `false` on timeout or when the episode ended first.
pub fn wait_for_tick(run: &RunId, tick: u64, timeout: Duration) -> bool {
    status_at_tick(run, tick, timeout).is_some()
}

/// The run's first `EpisodeStatus` at or past `tick`; `None` on timeout or
/// when the episode ended first.
pub fn status_at_tick(
    run: &RunId,
    tick: u64,
    timeout: Duration,
) -> Option<shared_types::EpisodeStatus> {
    use iceoryx2::prelude::ipc;
    let start = Instant::now();
    let bus = loop {
        match bus::Bus::<ipc::Service>::join(run, "fault-probe") {
            Ok(b) => break b,
            Err(_) if start.elapsed() < timeout => std::thread::sleep(Duration::from_millis(20)),
            Err(_) => return None,
        }
    };
    let status = bus
        .subscriber::<shared_types::EpisodeStatus>(bus::Topic::Status)
        .ok()?;
    while start.elapsed() < timeout {
        if let Ok(Some(s)) = status.latest() {
            if s.done == 1 {
                return None;
            }
            if s.header.tick >= tick {
                return Some(s);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

/// Reads `sim-metrics.json` under `dir`: (satisfied, total, finished frame).
pub fn sim_outcome(dir: &std::path::Path) -> Option<(u64, u64, Option<u64>)> {
    let text = std::fs::read_to_string(dir.join("sim-metrics.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some((
        v["satisfied"].as_u64()?,
        v["total"].as_u64()?,
        v["finished_frame"].as_u64(),
    ))
}
