//! The in-process episode runner: the simulator, one agent runtime per robot
//! and the coordinator in this process over iceoryx2's `local` service. Same
//! components, same ports and the same lockstep protocol as the process mode
//! (`episode.rs`), without process start-up; a test checks both give
//! identical lockstep results. In lockstep a team of up to 8 robots shares
//! one thread with the sim and is stepped in turn (`lockstep_team`): the
//! protocol orders them anyway, and this saves four cross-thread wake-ups
//! per tick with two robots. The coordinator keeps its own threads (its reasoner
//! calls are asynchronous). Realtime runs one thread per component, as
//! processes would.

use crate::coordinator_task::{AbortOnDrop, coordinator_ready};
use crate::hal_check::agent_metrics_path;
use crate::result::EpisodeResult;
use crate::spec::EpisodeSpec;
use agent_runtime::{AgentConfig, AgentRuntime, ClockMode, RuntimeConfig};
use coordinator::reasoner::Reasoner;
use coordinator::runtime::{CoordinatorConfig, EpisodeOutcome, Progress, run_coordinator_on};
use iceoryx2::prelude::local;
use shared_types::RobotId;
use shared_types::bus::{self, Bus, RunId};
use shared_types::task::TaskSpec;
use sim::server::{ServerConfig, SimServer};
use sim::{World, WorldConfig};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// How long the sim stays up after its final status (as `episode.rs` asks
/// of the sim process), so the coordinator reads it.
const GRACE: Duration = Duration::from_millis(50);

/// The task file or suite entry of a spec, with the spec's overrides applied
/// exactly as `elhplan-sim` applies its flags (the same validator).
pub fn resolve_task(spec: &EpisodeSpec) -> anyhow::Result<TaskSpec> {
    Ok(crate::prepare::check_spec(spec)?.0)
}

/// Runs one episode in this process; failures come back as a result with
/// `error` set, as from [`crate::episode::run_episode`].
pub async fn run_episode_inproc(
    spec: &EpisodeSpec,
    run: &RunId,
    reasoner: Arc<dyn Reasoner>,
    progress: Option<tokio::sync::watch::Sender<Progress>>,
    started: crate::recording::Started,
) -> EpisodeResult {
    let name = reasoner.name();
    let labeller = Arc::clone(&reasoner);
    let stop = Arc::new(AtomicBool::new(false));
    let events = crate::recording::planner_tap(&started);
    let result = run_inner(spec, reasoner, progress, run, &stop, events).await;
    stop.store(true, Ordering::Relaxed);
    // the recorder leaves the run before its files go
    let recording = crate::recording::finish(started);
    bus::remove_run_files(run);
    let mut r = match result {
        Ok(outcome) => {
            let label = crate::result::reasoner_label(labeller.as_ref());
            let mut r = EpisodeResult::from_outcome(spec, &label, &outcome);
            // the sim thread wrote `sim-metrics.json` as the sim process does
            r.check_against_hal(&spec.out_dir, spec.robots);
            r.note_sustained(spec);
            r
        }
        Err(e) => EpisodeResult::failed_with_partial(spec, &name, format!("{e:#}")),
    };
    r.run_id = run.to_string();
    r.recording = recording;
    r
}

/// Threads of one episode; on drop every loop is told to stop and joined.
struct Threads {
    stop: Arc<AtomicBool>,
    handles: Vec<(String, JoinHandle<anyhow::Result<()>>)>,
}

impl Threads {
    fn spawn(
        &mut self,
        name: String,
        f: impl FnOnce() -> anyhow::Result<()> + Send + 'static,
    ) -> anyhow::Result<()> {
        let handle = std::thread::Builder::new().name(name.clone()).spawn(f)?;
        self.handles.push((name, handle));
        Ok(())
    }

    /// The first thread that ended with an error, with its message.
    fn failed(&mut self) -> Option<String> {
        let i = self.handles.iter().position(|(_, h)| h.is_finished())?;
        let (name, handle) = self.handles.swap_remove(i);
        match handle.join() {
            Ok(Ok(())) => None,
            Ok(Err(e)) => Some(format!("{name}: {e:#}")),
            Err(_) => Some(format!("{name} panicked")),
        }
    }

    /// Waits for one named thread (the sim writes its files at the end).
    fn join(&mut self, name: &str) -> Option<anyhow::Result<()>> {
        let i = self.handles.iter().position(|(n, _)| n == name)?;
        let (_, handle) = self.handles.swap_remove(i);
        Some(
            handle
                .join()
                .unwrap_or_else(|_| Err(anyhow::anyhow!("{name} panicked"))),
        )
    }
}

impl Drop for Threads {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for (_, h) in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

async fn run_inner(
    spec: &EpisodeSpec,
    reasoner: Arc<dyn Reasoner>,
    progress: Option<tokio::sync::watch::Sender<Progress>>,
    run: &RunId,
    stop: &Arc<AtomicBool>,
    events: Option<coordinator::runtime::PlannerTap>,
) -> anyhow::Result<EpisodeOutcome> {
    let t0 = std::time::Instant::now();
    // the sim's validator, on a blocking thread (it generates the house),
    // before anything is written; on a site, the agents' map overlay too
    // (as `elhplan-agent --site` reads it)
    let checked = spec.clone();
    let (house, agent_config) = tokio::task::spawn_blocking(move || {
        let (_, house) = crate::prepare::check_spec(&checked)?;
        let mut agent = AgentConfig::with_site(checked.task.site())?;
        agent.exec.motion = checked.agent_motion;
        anyhow::Ok((house, agent))
    })
    .await??;
    crate::prepare::check_writable(&spec.out_dir)?;
    // a file left by an earlier episode in this folder must not be checked
    let _ = std::fs::remove_file(spec.out_dir.join("sim-metrics.json"));
    for r in 0..spec.robots {
        let _ = std::fs::remove_file(agent_metrics_path(&spec.out_dir, r));
    }
    let mut threads = Threads {
        stop: Arc::clone(stop),
        handles: Vec::new(),
    };
    let server_cfg = ServerConfig {
        clock: spec.clock,
        speedup: spec.speedup,
        grace: GRACE,
        ..ServerConfig::default()
    };
    let (sim_ready_tx, sim_ready_rx) = std::sync::mpsc::channel::<anyhow::Result<()>>();
    // Lockstep: the agents join the sim's thread once the coordinator is ready.
    let cooperative = spec.clock == ClockMode::Lockstep && spec.robots <= COOPERATIVE_MAX_ROBOTS;
    let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
    let handled = Arc::new(AtomicU64::new(0));
    {
        let handled = Arc::clone(&handled);
        let run = run.clone();
        let stop = Arc::clone(stop);
        let svg = spec.out_dir.join("trajectories.svg");
        let metrics_path = spec.out_dir.join("sim-metrics.json");
        let out_dir = spec.out_dir.clone();
        let robots = spec.robots;
        let replay = spec.replay.clone();
        let agent_config = agent_config.clone();
        threads.spawn("sim".into(), move || {
            if let Some(rec) = replay {
                // bag play: the recorded frames, through the same server
                let out = Arc::new(std::sync::Mutex::new(crate::bagplay::Comparison::default()));
                let world = crate::bagplay::ReplayWorld::new((*rec).clone(), Arc::clone(&out));
                let mut server = open_server(&run, world, server_cfg, &sim_ready_tx)?;
                if cooperative {
                    let config = &agent_config;
                    lockstep_team(&mut server, &run, robots, config, &stop, &go_rx, &handled)?;
                } else {
                    server.serve(&stop)?;
                }
                // what the recorded world reached, where the sim writes its
                // metrics, so the episode's result is checked against it
                let end = *sim::Stepper::status(server.world());
                let finished = (end.finished_tick != u32::MAX).then(|| end.finished_tick + 1);
                let metrics = serde_json::json!({
                    "satisfied": end.satisfied,
                    "total": end.total,
                    "finished_frame": finished,
                    "horizon": end.horizon,
                    "total_distance_m": end.distance_m.iter().sum::<f32>(),
                    "replayed": true,
                });
                shared_types::outfile::write_atomic(
                    &metrics_path,
                    (serde_json::to_string_pretty(&metrics)? + "\n").as_bytes(),
                )?;
                let compared = out.lock().map(|c| c.clone()).unwrap_or_default();
                shared_types::outfile::write_atomic(
                    &out_dir.join(crate::bagplay::FILE_NAME),
                    (serde_json::to_string_pretty(&compared)? + "\n").as_bytes(),
                )?;
                return Ok(());
            }
            // building the physics world is blocking work: it runs here,
            // not on a tokio worker another episode needs
            let world = World::new(house, WorldConfig::default());
            let mut server = open_server(&run, world, server_cfg, &sim_ready_tx)?;
            let metrics = if cooperative {
                let config = &agent_config;
                let agents =
                    lockstep_team(&mut server, &run, robots, config, &stop, &go_rx, &handled)?;
                for (r, a) in (0..).zip(&agents) {
                    std::fs::write(
                        agent_metrics_path(&out_dir, r),
                        a.agent().counters().to_json(),
                    )?;
                }
                server.metrics()
            } else {
                server.run(&stop)?
            };
            shared_types::outfile::write_atomic(
                &metrics_path,
                (serde_json::to_string_pretty(&metrics)? + "\n").as_bytes(),
            )?;
            sim::svg::write_svg(server.world(), &svg)?;
            Ok(())
        })?;
    }
    // The sim's ports (and the latched brief) exist before anyone joins.
    tokio::task::spawn_blocking(move || sim_ready_rx.recv_timeout(Duration::from_secs(30)))
        .await?
        .map_err(|_| anyhow::anyhow!("the simulator did not start within 30 s"))??;
    tracing::debug!(run = %run, ms = t0.elapsed().as_secs_f64() * 1e3, "phase: sim ready");

    let config = CoordinatorConfig {
        run: run.clone(),
        clock: spec.clock,
        planner: spec.planner.clone(),
        brief_timeout: Duration::from_secs(30),
        silence_timeout: Duration::from_secs(30),
        handled_tick: cooperative.then(|| Arc::clone(&handled)),
        events,
    };
    let (ready_tx, ready_rx) = tokio::sync::oneshot::channel();
    let mut coordinator = tokio::spawn(run_coordinator_on::<local::Service>(
        config,
        reasoner,
        progress,
        Some(ready_tx),
    ));
    let _abort = AbortOnDrop(coordinator.abort_handle());
    coordinator_ready(&mut coordinator, ready_rx, "").await?;
    tracing::debug!(run = %run, ms = t0.elapsed().as_secs_f64() * 1e3, "phase: coordinator ready");
    if cooperative {
        // a sim thread that already failed is reported by `threads.failed`
        let _ = go_tx.send(());
    }
    for r in (0..spec.robots).filter(|_| !cooperative) {
        let run = run.clone();
        let stop = Arc::clone(stop);
        let clock = spec.clock;
        let metrics_path = agent_metrics_path(&spec.out_dir, r);
        let agent = agent_config.clone();
        threads.spawn(format!("agent{r}"), move || {
            let bus = Bus::<local::Service>::join(&run, &format!("agent{r}"))?;
            let config = RuntimeConfig {
                clock,
                // threads of a benchmark process keep the normal scheduler
                realtime_priority: None,
                agent,
                ..RuntimeConfig::default()
            };
            let mut rt = AgentRuntime::with_shutdown(bus, RobotId(r), config, stop)?;
            rt.run()?;
            // the counters an agent process writes with `--metrics`
            shared_types::outfile::write_atomic(
                &metrics_path,
                rt.agent().counters().to_json().as_bytes(),
            )?;
            Ok(())
        })?;
    }
    let coordinator = async {
        match coordinator.await {
            Ok(r) => r.map_err(anyhow::Error::from),
            Err(e) => Err(anyhow::anyhow!("coordinator task: {e}")),
        }
    };
    tokio::pin!(coordinator);
    let deadline = tokio::time::sleep(spec.timeout);
    tokio::pin!(deadline);
    let mut check = tokio::time::interval(Duration::from_millis(200));
    let outcome = loop {
        tokio::select! {
            r = &mut coordinator => break r?,
            _ = &mut deadline => anyhow::bail!("episode exceeded {:?}", spec.timeout),
            _ = check.tick() => {
                if let Some(e) = threads.failed() {
                    anyhow::bail!("{e}");
                }
            }
        }
    };
    tracing::debug!(run = %run, ms = t0.elapsed().as_secs_f64() * 1e3, "phase: episode over");
    // The sim writes its SVG and metrics after `done`, then returns.
    // The coordinator has read the final status, so nobody needs the sim's
    // grace period or the agents' linger: stop them now.
    threads.stop.store(true, Ordering::Relaxed);
    let joined = tokio::task::spawn_blocking(move || {
        let sim = threads.join("sim");
        let sim_at = t0.elapsed();
        drop(threads);
        (sim, sim_at)
    })
    .await?;
    let (joined, sim_at) = joined;
    tracing::debug!(
        run = %run,
        sim_ms = sim_at.as_secs_f64() * 1e3,
        ms = t0.elapsed().as_secs_f64() * 1e3,
        "phase: threads joined"
    );
    if let Some(Err(e)) = joined {
        anyhow::bail!("sim: {e:#}");
    }
    Ok(outcome)
}

/// Opens the run's HAL server over `world` and tells the waiting episode
/// whether it could (its ports and latched brief exist before anyone joins).
fn open_server<W: sim::Stepper>(
    run: &RunId,
    world: W,
    cfg: ServerConfig,
    ready: &std::sync::mpsc::Sender<anyhow::Result<()>>,
) -> anyhow::Result<SimServer<local::Service, W>> {
    match SimServer::<local::Service, W>::new(run, world, cfg) {
        Ok(s) => {
            let _ = ready.send(Ok(()));
            Ok(s)
        }
        Err(e) => {
            let msg = e.to_string();
            let _ = ready.send(Err(anyhow::anyhow!("{msg}")));
            anyhow::bail!("{msg}")
        }
    }
}

/// Largest lockstep team stepped on the sim's thread. Larger teams get a
/// thread per agent: their agents' own work (path planning, perception
/// updates) then dominates the wake-ups saved, and spreads over the cores.
/// Measured (transport, `--jobs 2`, release, 2 cores): 5 robots one thread
/// 3.70 s vs threads 4.18 s; 16 robots 5.94 s vs 4.46 s.
const COOPERATIVE_MAX_ROBOTS: u8 = 8;

/// How many ticks the sim's thread may run ahead of the newest tick the
/// coordinator handled: well inside the 64 reports a robot's report service
/// buffers (a report the coordinator never reads would be lost, and with it
/// the determinism of lockstep).
const MAX_LEAD_TICKS: u64 = 24;

/// Lockstep on the sim's thread: waits for the coordinator (repeating the
/// brief), joins every agent runtime over the same `local` ports, then per
/// tick publishes the frames, runs every robot's report half, then every
/// motor half (an idle robot blocks there until the coordinator, which now
/// holds every report, sends its command), and steps; never more than
/// [`MAX_LEAD_TICKS`] ahead of the coordinator. Every agent gets `agent`
/// (on a site, its map overlay). Returns the agents so their counters can
/// be written.
fn lockstep_team<W: sim::Stepper>(
    server: &mut SimServer<local::Service, W>,
    run: &RunId,
    robots: u8,
    agent: &AgentConfig,
    stop: &Arc<AtomicBool>,
    go: &std::sync::mpsc::Receiver<()>,
    handled: &AtomicU64,
) -> anyhow::Result<Vec<AgentRuntime<local::Service>>> {
    use std::sync::mpsc::RecvTimeoutError;
    loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(Vec::new());
        }
        server.republish_brief();
        match go.recv_timeout(Duration::from_millis(2)) {
            Ok(()) => break,
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                anyhow::bail!("the runner went away before the coordinator was ready")
            }
        }
    }
    let mut agents = Vec::with_capacity(robots as usize);
    for r in 0..robots {
        let bus = Bus::<local::Service>::join(run, &format!("agent{r}"))?;
        let config = RuntimeConfig {
            clock: ClockMode::Lockstep,
            realtime_priority: None,
            // the sim's status wakes the coordinator after every step
            wake_on_every_report: false,
            agent: agent.clone(),
            ..RuntimeConfig::default()
        };
        let mut republish = || {
            server.republish_brief();
            std::thread::sleep(Duration::from_micros(200));
        };
        let agent =
            AgentRuntime::join_with(bus, RobotId(r), config, Arc::clone(stop), &mut republish)?;
        agents.push(agent);
    }
    let mut halves = Vec::with_capacity(agents.len());
    loop {
        server.begin_tick();
        halves.clear();
        for a in agents.iter_mut() {
            halves.push(a.lockstep_report()?);
        }
        for (a, half) in agents.iter_mut().zip(halves.drain(..)) {
            a.lockstep_motor(half)?;
        }
        match server.tick_once(stop)? {
            Some(false) => {}
            Some(true) | None => break,
        }
        let mut spins = 0u32;
        while server.world().tick() > handled.load(Ordering::Acquire) + MAX_LEAD_TICKS
            && !stop.load(Ordering::Relaxed)
        {
            spins += 1;
            if spins < 64 {
                std::thread::yield_now();
            } else {
                std::thread::sleep(Duration::from_micros(50));
            }
        }
    }
    server.end_episode(stop);
    Ok(agents)
}
