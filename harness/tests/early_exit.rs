//! The launcher's early-exit path: a simulator that dies before the run is
//! ready is reported within a second, in its own words, not after the
//! 30 s brief timeout; the failed result keeps no colour codes.
#![allow(clippy::unwrap_used)]

use coordinator::heuristic::HeuristicReasoner;
use coordinator::planner::{PlannerConfig, PlannerMode};
use coordinator::runtime::ClockMode;
use harness::episode::{EpisodeSpec, TaskRef, run_episode};
use harness::launch::Binaries;
use shared_types::task::Suite;
use std::os::unix::fs::PermissionsExt;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_child_that_dies_before_ready_is_reported_at_once_with_its_message() {
    let dir = std::env::temp_dir().join(format!("elh-early-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // stands in for elhplan-sim: complains (in colour) and exits
    let fake = dir.join("fake-sim");
    std::fs::write(
        &fake,
        "#!/bin/sh\nprintf '\\033[31mERROR\\033[0m the HAL cannot open /dev/imaginary\\n' >&2\nexit 3\n",
    )
    .unwrap();
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let bins = Binaries {
        sim: fake.clone(),
        agent: fake.clone(),
    };
    let spec = EpisodeSpec {
        task: TaskRef::Suite {
            suite: Suite::Transport,
            index: 0,
        },
        robots: 2,
        seed: None,
        horizon: None,
        trial: 0,
        planner: PlannerConfig::for_mode(PlannerMode::Elhplan),
        clock: ClockMode::Lockstep,
        out_dir: dir.join("out"),
        timeout: Duration::from_secs(60),
        speedup: 1.0,
        extra_sim_args: Vec::new(),
        supervision: Default::default(),
        faults: Vec::new(),
        record: None,
        replay: None,
        agent_motion: Default::default(),
    };
    let t0 = Instant::now();
    let r = run_episode(&spec, &bins, Arc::new(HeuristicReasoner::default()), None).await;
    let took = t0.elapsed();
    let e = r.error.clone().unwrap_or_default();
    assert!(r.failed, "{r:?}");
    assert!(e.contains("sim exited early"), "{e}");
    assert!(e.contains("cannot open /dev/imaginary"), "{e}");
    assert!(!e.contains('\u{1b}'), "ANSI in {e:?}");
    assert!(
        // the task check (a debug-build house) and the fork come first; on
        // an idle machine the whole call takes ~0.25 s, the exit is seen
        // within one 50 ms poll
        took < Duration::from_secs(3),
        "reported after {took:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
