//! One episode end to end: start the simulator and one agent per robot on a
//! fresh run, coordinate until the sim says done, stop everything, remove
//! the run's shared memory, and return the episode's numbers.

use crate::launch::{Binaries, Children};
use coordinator::reasoner::Reasoner;
use coordinator::runtime::{
    ClockMode, CoordinatorConfig, EpisodeOutcome, Progress, run_coordinator,
};
use iceoryx2::prelude::{ipc, local};
use shared_types::bus::{self, RunId};
use std::sync::Arc;
use std::time::Duration;

pub(crate) use crate::coordinator_task::{AbortOnDrop, coordinator_ready};
pub use crate::result::{EpisodeResult, Inconsistency, SeenOutcome, TokenTotals};
pub use crate::spec::{EpisodeSpec, TaskRef, version};

/// How an episode's components are run.
#[derive(Clone, Debug)]
pub enum Runner {
    /// The sim and one agent per robot as child processes over
    /// `ipc::Service`, the coordinator in this process: what a deployment does.
    Processes(Binaries),
    /// Everything as threads of this process over `local::Service`
    /// (benchmarks; same results in lockstep).
    InProcess,
}

impl Runner {
    /// Runs one episode with this runner on a fresh run id.
    pub async fn run(
        &self,
        spec: &EpisodeSpec,
        reasoner: Arc<dyn Reasoner>,
        progress: Option<tokio::sync::watch::Sender<Progress>>,
    ) -> EpisodeResult {
        self.run_as(spec, fresh_run_id(spec), reasoner, progress)
            .await
    }

    /// Runs one episode on the run id given (a caller that prints it first).
    pub async fn run_as(
        &self,
        spec: &EpisodeSpec,
        run: RunId,
        reasoner: Arc<dyn Reasoner>,
        progress: Option<tokio::sync::watch::Sender<Progress>>,
    ) -> EpisodeResult {
        // What the server serves, asked once; then every exchange recorded.
        reasoner.prepare().await;
        // `--record`: started before anything publishes, on the runner's bus
        let started = match self {
            Runner::Processes(_) => crate::recording::start::<ipc::Service>(spec, &run),
            Runner::InProcess => crate::recording::start::<local::Service>(spec, &run),
        };
        let recorder =
            record_exchanges(spec, &reasoner, crate::recording::exchange_mirror(&started));
        let answering = recorder.as_ref().map_or_else(
            |_| reasoner.clone(),
            |r| Arc::new(r.clone()) as Arc<dyn Reasoner>,
        );
        let mut result = self
            .run_recorded(spec, run, answering, progress, started)
            .await;
        let mut provenance = coordinator::provenance::Provenance::of(reasoner.as_ref());
        match &recorder {
            Ok(r) => {
                provenance.exchanges = Some(coordinator::exchange::FILE_NAME.into());
                provenance.recording_error = r.finish();
                if r.dropped() > 0 {
                    let dropped =
                        format!("{} exchanges dropped: the writer was behind", r.dropped());
                    provenance.recording_error = Some(match provenance.recording_error.take() {
                        Some(e) => format!("{e}; {dropped}"),
                        None => dropped,
                    });
                }
            }
            Err(e) => provenance.recording_error = Some(e.clone()),
        }
        result.provenance = Some(provenance);
        result
    }

    async fn run_recorded(
        &self,
        spec: &EpisodeSpec,
        run: RunId,
        reasoner: Arc<dyn Reasoner>,
        progress: Option<tokio::sync::watch::Sender<Progress>>,
        started: crate::recording::Started,
    ) -> EpisodeResult {
        match self {
            Runner::Processes(bins) => {
                run_episode_with(spec, bins, &run, reasoner, progress, started).await
            }
            Runner::InProcess if !spec.faults.is_empty() => {
                let mut r = EpisodeResult::failed(
                    spec,
                    &reasoner.name(),
                    "faults need the process runner (they kill, pause and restart processes)"
                        .into(),
                );
                r.recording = crate::recording::finish(started);
                r
            }
            Runner::InProcess => {
                crate::inproc::run_episode_inproc(spec, &run, reasoner, progress, started).await
            }
        }
    }
}

/// A recorder of `reasoner`'s exchanges into the episode folder
/// (`exchanges.jsonl`); why not, if the folder or file cannot be made (the
/// episode then runs unrecorded and its results say so).
fn record_exchanges(
    spec: &EpisodeSpec,
    reasoner: &Arc<dyn Reasoner>,
    mirror: Option<coordinator::exchange::Mirror>,
) -> Result<coordinator::exchange::Recorder, String> {
    std::fs::create_dir_all(&spec.out_dir)
        .map_err(|e| format!("{}: {e}", spec.out_dir.display()))?;
    let path = spec.out_dir.join(coordinator::exchange::FILE_NAME);
    coordinator::exchange::Recorder::create_mirrored(reasoner.clone(), &path, mirror)
        .map_err(|e| e.to_string())
}

/// A new run id for an episode of `spec` (its task label as the prefix).
pub fn fresh_run_id(spec: &EpisodeSpec) -> RunId {
    RunId::fresh(&spec.task.label().replace(['-', '_'], ""))
}

/// Runs one episode; failures come back as a result with `error` set, so a
/// benchmark records them and goes on.
pub async fn run_episode(
    spec: &EpisodeSpec,
    bins: &Binaries,
    reasoner: Arc<dyn Reasoner>,
    progress: Option<tokio::sync::watch::Sender<Progress>>,
) -> EpisodeResult {
    run_episode_as(spec, bins, &fresh_run_id(spec), reasoner, progress).await
}

/// [`run_episode`] on a given run id (recorded when the spec says so).
pub async fn run_episode_as(
    spec: &EpisodeSpec,
    bins: &Binaries,
    run: &RunId,
    reasoner: Arc<dyn Reasoner>,
    progress: Option<tokio::sync::watch::Sender<Progress>>,
) -> EpisodeResult {
    let started = crate::recording::start::<ipc::Service>(spec, run);
    run_episode_with(spec, bins, run, reasoner, progress, started).await
}

async fn run_episode_with(
    spec: &EpisodeSpec,
    bins: &Binaries,
    run: &RunId,
    reasoner: Arc<dyn Reasoner>,
    progress: Option<tokio::sync::watch::Sender<Progress>>,
    mut started: crate::recording::Started,
) -> EpisodeResult {
    let name = reasoner.name();
    // asked again when the episode is over: by then it knows what answered
    let labeller = Arc::clone(&reasoner);
    let run = run.clone();
    // Nothing starts (and nothing is written) for a task the sim would refuse.
    let checked = {
        let spec = spec.clone();
        tokio::task::spawn_blocking(move || crate::prepare::check_spec(&spec)).await
    };
    let early = |e: String, started: &mut crate::recording::Started| {
        let mut r = EpisodeResult::failed(spec, &name, e);
        r.recording = crate::recording::finish(started.take());
        r
    };
    let (task, _) = match checked {
        Ok(Ok(t)) => t,
        Ok(Err(e)) => return early(e.to_string(), &mut started),
        Err(e) => return early(format!("checking the task: {e}"), &mut started),
    };
    if let Err(e) = crate::faults::check_faults(&spec.faults, spec.robots) {
        return early(e.to_string(), &mut started);
    }
    let (mut faults, reasoner) = crate::faults::FaultState::new(
        &spec.faults,
        fault_seed(spec, task.house.seed),
        task.horizon,
        spec.robots,
        reasoner,
    );
    // The run's first node is the launcher's own, made before any child
    // shows the run id on its command line (readable by every user in
    // /proc): the node counter, the one file whose name follows from the id
    // alone, is then this user's before anyone else can learn the name. A
    // bus that cannot be made fails here, in its own words, before any
    // child starts.
    let holder = match bus::Bus::<ipc::Service>::join(&run, "launcher") {
        Ok(b) => b,
        Err(e) => return early(format!("cannot join the run's bus: {e}"), &mut started),
    };
    let mut children = Children::default();
    let mut restarts = std::collections::BTreeMap::new();
    let events = crate::recording::planner_tap(&started);
    let result = run_inner(
        spec,
        bins,
        reasoner,
        progress,
        &run,
        &mut children,
        &mut restarts,
        &mut faults,
        events,
    )
    .await;
    // A paused agent is continued first, so it can stop as the others do.
    faults.resume_due(&mut children, true);
    // Every path stops the children (SIGTERM, SIGKILL after 2 s) before
    // the run's files go; agents write their counters on the way out.
    children.stop_all(Duration::from_secs(2)).await;
    // the recorder leaves the run before its files go
    let recording = crate::recording::finish(started.take());
    drop(holder);
    // An aborted coordinator's bus thread notices within a poll period; let
    // it drop its node before the files go (files of a run with a live node
    // are never removed; the next `run` or `elhplan clean` takes them).
    let start = std::time::Instant::now();
    while bus::run_is_live(&run) && start.elapsed() < Duration::from_secs(1) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    bus::remove_run_files(&run);
    let mut r = match result {
        Ok(outcome) => {
            faults.finish(&outcome.lost, &outcome.rejoined);
            let label = crate::result::reasoner_label(labeller.as_ref());
            let mut r = EpisodeResult::from_outcome(spec, &label, &outcome);
            r.check_against_hal(&spec.out_dir, spec.robots);
            r.note_sustained(spec);
            r
        }
        Err(e) => {
            faults.finish(&[], &[]);
            EpisodeResult::failed_with_partial(spec, &name, format!("{e:#}"))
        }
    };
    r.run_id = run.to_string();
    r.restarts = restarts;
    r.faults = faults.records;
    r.recording = recording;
    r
}

/// The seed random fault ticks are drawn from: the house seed and the
/// trial, so the same episode gets the same faults and trials differ.
fn fault_seed(spec: &EpisodeSpec, house_seed: u64) -> u64 {
    house_seed ^ (u64::from(spec.trial) << 32) ^ u64::from(spec.robots)
}

#[allow(clippy::too_many_arguments)]
async fn run_inner(
    spec: &EpisodeSpec,
    bins: &Binaries,
    reasoner: Arc<dyn Reasoner>,
    progress: Option<tokio::sync::watch::Sender<Progress>>,
    run: &RunId,
    children: &mut Children,
    restarts: &mut std::collections::BTreeMap<String, u32>,
    faults: &mut crate::faults::FaultState,
    events: Option<coordinator::runtime::PlannerTap>,
) -> anyhow::Result<EpisodeOutcome> {
    crate::prepare::check_writable(&spec.out_dir)?;
    // A metrics file left by an earlier episode in the same directory must
    // not vouch for this one.
    let _ = std::fs::remove_file(spec.out_dir.join("sim-metrics.json"));
    for r in 0..spec.robots {
        let _ = std::fs::remove_file(crate::hal_check::agent_metrics_path(&spec.out_dir, r));
    }
    let mut sim_args = vec![
        "--run-id".to_string(),
        run.to_string(),
        "--robots".into(),
        spec.robots.to_string(),
        "--clock".into(),
        spec.clock.to_string(),
        "--svg".into(),
        spec.out_dir.join("trajectories.svg").display().to_string(),
        "--metrics".into(),
        spec.out_dir.join("sim-metrics.json").display().to_string(),
        // The coordinator has read the final status when it stops waiting.
        "--grace-ms".into(),
        "50".into(),
    ];
    sim_args.extend(spec.task.sim_args());
    sim_args.extend(spec.extra_sim_args.iter().cloned());
    if let Some(seed) = spec.seed {
        sim_args.extend(["--seed".into(), seed.to_string()]);
    }
    if let Some(h) = spec.horizon {
        sim_args.extend(["--horizon".into(), h.to_string()]);
    }
    if spec.clock == ClockMode::Realtime {
        sim_args.extend(["--speedup".into(), spec.speedup.to_string()]);
    }
    children
        .spawn(
            "sim",
            &bins.sim,
            &sim_args,
            Some(&spec.out_dir.join("sim.log")),
        )
        .await?;
    let config = CoordinatorConfig {
        run: run.clone(),
        clock: spec.clock,
        planner: spec.planner.clone(),
        brief_timeout: Duration::from_secs(30),
        silence_timeout: Duration::from_secs(30),
        handled_tick: None,
        events,
    };
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
    let mut coordinator = tokio::spawn(run_coordinator(
        config.clone(),
        reasoner.clone(),
        progress,
        Some(ready_tx),
    ));
    let mut abort_on_exit = AbortOnDrop(coordinator.abort_handle());
    // Agents start once the coordinator listens on every robot's services;
    // a sim that dies first is reported at once, in its own words.
    {
        let ready = coordinator_ready(
            &mut coordinator,
            ready_rx,
            " (did the sim start? see sim.log)",
        );
        tokio::pin!(ready);
        let mut poll = tokio::time::interval(Duration::from_millis(50));
        loop {
            tokio::select! {
                r = &mut ready => break r?,
                _ = poll.tick() => {
                    if let Some(msg) = children.exited_early(&spec.out_dir, false) {
                        anyhow::bail!("{msg}");
                    }
                }
            }
        }
    }
    for r in 0..spec.robots {
        let mut args = vec![
            "--run-id".to_string(),
            run.to_string(),
            "--robot".into(),
            r.to_string(),
            "--clock".into(),
            spec.clock.to_string(),
            "--metrics".into(),
            crate::hal_check::agent_metrics_path(&spec.out_dir, r)
                .display()
                .to_string(),
        ];
        args.extend(spec.task.agent_args());
        match spec.agent_motion {
            agent_runtime::Motion::Velocity => {}
            agent_runtime::Motion::Waypoint => args.extend(["--motion".into(), "waypoint".into()]),
        }
        let log = spec.out_dir.join(format!("agent{r}.log"));
        children
            .spawn(&format!("agent{r}"), &bins.agent, &args, Some(&log))
            .await?;
    }
    faults.arm(run);
    let deadline = tokio::time::sleep(spec.timeout);
    tokio::pin!(deadline);
    // iceoryx2 creates some files group/world writable; tighten this run's
    // once its services exist (docs/architecture.md, safety).
    let mut restrict_at = Some(std::time::Instant::now() + Duration::from_millis(500));
    let mut poll = tokio::time::interval(Duration::from_millis(50));
    let mut supervisor = crate::supervise::Supervisor::new(spec.supervision, spec.robots, run);
    let mut sim_done: Option<std::time::Instant> = None;
    let outcome = loop {
        let ended = tokio::select! {
            r = &mut coordinator => Some(r),
            _ = &mut deadline => anyhow::bail!("episode exceeded {:?}", spec.timeout),
            _ = poll.tick() => {
                if restrict_at.is_some_and(|t| std::time::Instant::now() >= t) {
                    restrict_at = None;
                    bus::restrict_run_files(run);
                }
                match children.status_of("sim") {
                    Some(status) if !status.success() => {
                        anyhow::bail!("{}", crate::launch::describe_exit(&spec.out_dir, "sim", status));
                    }
                    // The episode is over: agents now exit on their own.
                    // The coordinator normally ends first, having read the
                    // final status; one being restarted just then never
                    // will, and its result cannot be had.
                    Some(_) => {
                        let since = *sim_done.get_or_insert_with(std::time::Instant::now);
                        if since.elapsed() > Duration::from_secs(3) {
                            anyhow::bail!(
                                "the episode ended while the coordinator was down or restarting: \
                                 no coordinator read the final status (TR/SS below are the simulator's)"
                            );
                        }
                    }
                    None => {
                        faults.resume_due(children, false);
                        supervisor.tend(children, &spec.out_dir, restarts).await?;
                    }
                }
                None
            }
            (i, tick) = faults.next_due() => {
                if let crate::faults::Action::AbortCoordinator = faults.fire(i, tick, children) {
                    coordinator.abort();
                }
                None
            }
        };
        let Some(ended) = ended else { continue };
        let e = match ended {
            Ok(Ok(outcome)) => break outcome,
            Ok(Err(e)) if crate::supervise::restartable(&e) => e.to_string(),
            Ok(Err(e)) => return Err(e.into()),
            Err(j) if j.is_cancelled() && faults.coordinator_killed => {
                faults.coordinator_killed = false;
                "killed by an injected fault".to_string()
            }
            Err(e) => anyhow::bail!("coordinator task: {e}"),
        };
        // The coordinator failed: restart it if the policy says so.
        let n = restarts.get("coordinator").copied().unwrap_or(0);
        let Some(delay) = spec.supervision.restart_after(false, n) else {
            anyhow::bail!(
                "coordinator failed ({e}); the restart policy ({:?}, {n} restarts so far) keeps it down",
                spec.supervision.policy
            );
        };
        tracing::warn!("coordinator failed ({e}); restarting it in {delay:?}");
        tokio::time::sleep(delay).await;
        restarts.insert("coordinator".into(), n + 1);
        coordinator = tokio::spawn(run_coordinator(
            config.clone(),
            reasoner.clone(),
            None,
            None,
        ));
        abort_on_exit = AbortOnDrop(coordinator.abort_handle());
    };
    drop(abort_on_exit);
    // The sim writes its SVG and metrics after `done`, then exits.
    children.wait_for("sim", Duration::from_secs(10)).await;
    Ok(outcome)
}
