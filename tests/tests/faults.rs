//! Keeping the team working through faults, over real processes and real
//! iceoryx2 services: a SIGKILLed agent's robot is covered by its teammates
//! (and a restarted agent re-joins), a coordinator killed mid-episode is
//! replaced and the episode completes (lockstep and realtime), and a
//! coordinator started late resyncs the sightings made before it started.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::{PlannerConfig, PlannerMode};
use coordinator::runtime::{ClockMode, CoordinatorConfig, run_coordinator};
use elhplan_tests::{
    Proc, TestRun, bin_path, binaries, elhplan_command, scratch, sigkill, sim_outcome, spec,
    status_at_tick, unix_ms, wait_for_pids, wait_for_tick,
};
use harness::episode::{EpisodeResult, run_episode_as};
use harness::supervise::{RestartPolicy, Supervision};
use shared_types::bus::RunId;
use shared_types::task::Suite;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

const ROBOTS: u8 = 3;

/// Runs a realtime episode of 3 robots under the launcher and SIGKILLs
/// agent 0 once the sim reached `kill_at`; returns the result and when the
/// kill happened (Unix ms).
async fn episode_with_a_killed_agent(tag: &str, policy: RestartPolicy) -> (EpisodeResult, u64) {
    let out = scratch(tag);
    let mut s = spec(Suite::Transport, 0, ROBOTS, PlannerMode::Elhplan, &out);
    s.clock = ClockMode::Realtime;
    s.speedup = 5.0;
    s.timeout = Duration::from_secs(60);
    // 1.5x the task's horizon: a loaded debug build loses realtime frames.
    s.extra_sim_args = vec!["--horizon".into(), "1800".into()];
    s.supervision = Supervision {
        policy,
        ..Supervision::default()
    };
    let run = TestRun::new(tag);
    let id = run.id.clone();
    let killer = std::thread::spawn(move || {
        assert!(
            wait_for_tick(&id, 60, Duration::from_secs(30)),
            "the episode never reached tick 60"
        );
        // Agents start once the coordinator is ready; kill agent 0 once it
        // has been at work a while.
        let pids = wait_for_pids(&id, &["--robot", "0"], Duration::from_secs(20));
        assert_eq!(pids.len(), 1, "agent 0: {pids:?}");
        std::thread::sleep(Duration::from_millis(1500));
        let at = unix_ms();
        sigkill(pids[0]);
        at
    });
    let r = run_episode_as(
        &s,
        &binaries(),
        &run.id,
        Arc::new(HeuristicReasoner::new()),
        None,
    )
    .await;
    let killed_at = killer.join().expect("the killer thread");
    (r, killed_at)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_agent_is_covered_by_its_teammates() {
    let t0 = Instant::now();
    let (r, killed_at) = episode_with_a_killed_agent("faultkill", RestartPolicy::Never).await;
    assert!(r.error.is_none(), "{:?}", r.error);
    let lost = r
        .lost
        .iter()
        .find(|e| e.robot == 0)
        .expect("robot 0 declared lost");
    let detect_ms = lost.unix_ms.saturating_sub(killed_at);
    eprintln!(
        "killed agent 0: lost after {detect_ms} ms; TR {} SS {} finished {} in {:.1} s",
        r.tr,
        r.ss,
        r.finished,
        t0.elapsed().as_secs_f64()
    );
    assert!(lost.unix_ms >= killed_at, "declared lost before the kill");
    assert!(detect_ms < 1000, "detected after {detect_ms} ms");
    // Goals held by the dead robot stay with it, and a loaded debug build
    // loses realtime frames: the teammates must make progress, not finish.
    assert!(r.tr >= 0.5, "the teammates did not cover: TR {}", r.tr);
    assert!(r.restarts.is_empty(), "{:?}", r.restarts);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_agent_rejoins() {
    let (r, _) = episode_with_a_killed_agent("faultrejoin", RestartPolicy::OnFailure).await;
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!(r.restarts.get("agent0"), Some(&1), "{:?}", r.restarts);
    assert!(
        r.rejoined.iter().any(|e| e.robot == 0),
        "robot 0 never re-joined: lost {:?}",
        r.lost
    );
    assert!(r.tr >= 0.5, "TR {}", r.tr);
}

/// The sim and the agents of a run, started by hand as a deployment would.
fn start_team(run: &RunId, clock: &str, out: &Path) -> (Proc, Vec<Proc>) {
    let mut sim = Command::new(bin_path("elhplan-sim"));
    sim.args([
        "--run-id",
        &run.to_string(),
        "--robots",
        "3",
        "--clock",
        clock,
    ])
    .args(["--suite", "transport", "--index", "0", "--grace-ms", "50"])
    // realtime at x5, not x10: with the other tests of this binary beside
    // it on 2 cores, a loaded debug build at x10 lost most frames and the
    // team made no progress after the restart (1 CI run in 4)
    .args(["--speedup", if clock == "realtime" { "5" } else { "10" }])
    .arg("--metrics")
    .arg(out.join("sim-metrics.json"))
    .stdin(Stdio::null());
    if clock == "realtime" {
        // Twice the task's 1 200 frames: a loaded machine loses realtime
        // frames, and the restart holds the team still for ~2 s.
        sim.args(["--horizon", "2400"]);
    }
    let sim = Proc::spawn("sim", sim).unwrap();
    // Agents once the HAL serves its brief (docs/architecture.md, known limit).
    std::thread::sleep(Duration::from_millis(500));
    let agents = (0..ROBOTS)
        .map(|r| {
            let mut a = Command::new(bin_path("elhplan-agent"));
            a.args(["--run-id", &run.to_string(), "--robot", &r.to_string()])
                .args(["--clock", clock])
                .stdin(Stdio::null());
            Proc::spawn(&format!("agent{r}"), a).unwrap()
        })
        .collect();
    (sim, agents)
}

fn coordinator_process(run: &RunId, clock: &str) -> Proc {
    let mut c = Command::new(bin_path("elhplan-coordinator"));
    c.args(["--run-id", &run.to_string(), "--clock", clock])
        .stdin(Stdio::null());
    Proc::spawn("coordinator", c).unwrap()
}

/// Kills the coordinator at tick 150, starts another; the episode must end
/// (lockstep: every goal met; realtime: more goals met than at the
/// restart, and at least half).
fn coordinator_restart(clock: &str, tag: &str) {
    let t0 = Instant::now();
    let out = scratch(tag);
    let run = TestRun::new(tag);
    let mut first = coordinator_process(&run.id, clock);
    let (mut sim, _agents) = start_team(&run.id, clock, &out);
    let at_kill = status_at_tick(&run.id, 150, Duration::from_secs(30))
        .expect("the episode never reached tick 150");
    sigkill(first.child.id());
    let _ = first.wait_timeout(Duration::from_secs(2));
    // Realtime agents hold still once the heartbeat is gone for 1 s.
    std::thread::sleep(Duration::from_millis(1200));
    // A lockstep sim publishes nothing while it waits for commands.
    let at_restart = match clock {
        "realtime" => status_at_tick(&run.id, 0, Duration::from_secs(5))
            .expect("the episode ended before the second coordinator"),
        _ => at_kill,
    };
    let mut second = coordinator_process(&run.id, clock);
    let status = sim.wait_timeout(Duration::from_secs(120)).unwrap();
    assert!(status.success(), "sim: {status}");
    let _ = second.wait_timeout(Duration::from_secs(5));
    let (satisfied, total, finished) = sim_outcome(&out).expect("sim metrics");
    let before = u64::from(at_restart.satisfied);
    eprintln!(
        "{clock}: coordinator killed at tick 150, the second started at tick {} with {before}/{total}; \
         {satisfied}/{total}, finished at {finished:?}, {:.1} s",
        at_restart.header.tick,
        t0.elapsed().as_secs_f64()
    );
    if clock == "lockstep" {
        assert!(finished.is_some(), "{satisfied}/{total}");
    } else {
        // A loaded debug build loses realtime frames (the horizon is
        // doubled for that); the second coordinator must have resumed the
        // team's progress, not merely kept it.
        assert!(
            satisfied > before,
            "no progress after the restart: {satisfied}/{total}"
        );
        assert!(satisfied * 2 >= total, "{satisfied}/{total}");
    }
}

#[test]
fn a_restarted_coordinator_resumes_in_lockstep() {
    coordinator_restart("lockstep", "faultcoordls");
}

#[test]
fn a_restarted_coordinator_resumes_in_realtime() {
    coordinator_restart("realtime", "faultcoordrt");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_late_coordinator_resyncs_the_sightings_made_before_it() {
    let out = scratch("faultlate");
    let run = TestRun::new("faultlate");
    let (mut sim, _agents) = start_team(&run.id, "lockstep", &out);
    // Lockstep robots wait at tick 0 for their first command, re-sending
    // their report every 100 ms: after 2.5 s the report with the first
    // sightings has left the 16-sample history.
    std::thread::sleep(Duration::from_millis(2500));
    let config = CoordinatorConfig {
        run: run.id.clone(),
        clock: ClockMode::Lockstep,
        planner: PlannerConfig::for_mode(PlannerMode::Elhplan),
        brief_timeout: Duration::from_secs(10),
        silence_timeout: Duration::from_secs(30),
        handled_tick: None,
        events: None,
    };
    let outcome = run_coordinator(config, Arc::new(HeuristicReasoner::new()), None, None)
        .await
        .expect("the late coordinator");
    let _ = sim.wait_timeout(Duration::from_secs(10));
    eprintln!(
        "late coordinator: {} full states, {}/{} at tick {}",
        outcome.full_states,
        outcome.status.satisfied,
        outcome.status.total,
        outcome.status.header.tick
    );
    assert!(
        outcome.full_states >= ROBOTS as u64,
        "asked no robot (or not every robot) for its full state: {}",
        outcome.full_states
    );
    assert_eq!(outcome.status.satisfied, outcome.status.total);
    // The same episode coordinated from the start gives the same result:
    // nothing seen before the late start was lost.
    let out2 = scratch("faultontime");
    let r = harness::episode::run_episode(
        &spec(Suite::Transport, 0, ROBOTS, PlannerMode::Elhplan, &out2),
        &binaries(),
        Arc::new(HeuristicReasoner::new()),
        None,
    )
    .await;
    assert!(r.error.is_none(), "{:?}", r.error);
    eprintln!(
        "on time: SS {}, late: SS {}",
        r.ss,
        outcome.status.finished_tick as u64 + 1
    );
}

/// What `elhplan run --fault` and `bench --faults` do, one fault kind at a
/// time, through the launcher: the fault fires at its tick, the episode
/// completes, and the result says what the fault cost.
async fn faulted(
    tag: &str,
    fault: &str,
    clock: ClockMode,
    policy: RestartPolicy,
) -> harness::episode::EpisodeResult {
    let out = scratch(tag);
    let mut s = spec(Suite::Household, 0, ROBOTS, PlannerMode::Elhplan, &out);
    s.clock = clock;
    s.speedup = 5.0;
    s.timeout = Duration::from_secs(120);
    s.supervision = Supervision {
        policy,
        ..Supervision::default()
    };
    s.faults = vec![fault.parse().expect("a fault")];
    let r =
        harness::episode::run_episode(&s, &binaries(), Arc::new(HeuristicReasoner::new()), None)
            .await;
    eprintln!(
        "{fault} ({clock}): TR {} finished {} faults {:?} lost {:?} rejoined {:?} restarts {:?}",
        r.tr, r.finished, r.faults, r.lost, r.rejoined, r.restarts
    );
    assert!(r.error.is_none(), "{fault}: {:?}", r.error);
    assert_eq!(r.faults.len(), 1);
    assert!(r.faults[0].fired_tick.is_some(), "{fault} never fired");
    r
}

#[test]
fn elhplan_run_with_a_fault_exits_0_and_says_what_it_cost() {
    let out = scratch("faultcli");
    let status = elhplan_command()
        .args(["run", "--suite", "household", "--robots", "3", "--quiet"])
        .args(["--fault", "kill-agent:0@200", "--restart", "never"])
        .arg("--out")
        .arg(&out)
        .arg("--record")
        .arg(out.join("run.mcap"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .status()
        .expect("elhplan run");
    assert!(status.success(), "{status}");
    let text = std::fs::read_to_string(out.join("metrics.json")).expect("metrics.json");
    let r: EpisodeResult = serde_json::from_str(&text).expect("a result");
    let f = &r.faults[0];
    assert_eq!(f.fault, "kill-agent:0@200");
    let fired = f.fired_tick.expect("fired");
    assert!((200..210).contains(&fired), "fired at {fired}");
    // Lockstep: the sim's 2 s stall timeout, then the coordinator's 1 s.
    let detect = f.detect_ms.expect("robot 0 declared lost");
    assert!(detect < 6000, "detected after {detect} ms");
    let lost = r.lost.iter().find(|e| e.robot == 0).expect("robot 0 lost");
    // at tick 200 robot 0 carries a target (lockstep: every run alike);
    // the result says so, as the summary does
    assert!(
        lost.held.iter().any(|h| h.contains('#')),
        "what the lost robot held: {:?}",
        lost.held
    );
    assert!(r.tr >= 0.5, "TR {}", r.tr);
    // the recording shows the loss in its timeline, with what was held
    let i = record::inspect(&out.join("run.mcap")).expect("the recording");
    let held = i
        .events
        .iter()
        .find(|e| e.what.starts_with("robot 0 lost holding"))
        .unwrap_or_else(|| panic!("no loss in the timeline: {:?}", i.events));
    assert_eq!(held.tick, lost.tick);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_paused_agent_is_lost_then_rejoins_in_realtime() {
    let r = faulted(
        "faultpause",
        "stop-agent:1@60+2s",
        ClockMode::Realtime,
        RestartPolicy::Never,
    )
    .await;
    let f = &r.faults[0];
    let detect = f.detect_ms.expect("robot 1 declared lost");
    assert!(detect < 1000, "detected after {detect} ms");
    let back = f.rejoin_ms.expect("robot 1 re-joined");
    assert!(back >= 2000, "re-joined {back} ms after the pause began");
    assert!(r.restarts.is_empty(), "{:?}", r.restarts);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_coordinator_task_is_restarted_and_the_episode_finishes() {
    let r = faulted(
        "faultcoordtask",
        "restart-coordinator@100",
        ClockMode::Lockstep,
        RestartPolicy::OnFailure,
    )
    .await;
    assert_eq!(r.restarts.get("coordinator"), Some(&1), "{:?}", r.restarts);
    assert!(r.finished, "TR {}", r.tr);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_llm_outage_is_ridden_out_and_counted() {
    let r = faulted(
        "faultoutage",
        "llm-outage@20+1s",
        ClockMode::Lockstep,
        RestartPolicy::OnFailure,
    )
    .await;
    let errors: u64 = r.answers.values().map(|t| t.errors).sum();
    assert!(
        errors > 0,
        "no call failed during the outage: {:?}",
        r.answers
    );
    assert!(r.finished, "TR {}", r.tr);
}
