//! The coordinator's I/O shell: one iceoryx2 thread that owns every port
//! (they are `!Send`), one tokio event loop with one handler per event kind,
//! and reasoner calls as spawned tasks whose answers come back as events.
//! Nothing slow is awaited inline, and no iceoryx2 call waits for an LLM.
//! While an operator stop is engaged the shell still takes in reports and
//! answers, but asks no reasoner and sends no command; it resumes on release.

use crate::metrics::PlannerMetrics;
use crate::planner::{Planner, PlannerConfig, PlannerOutput};
use crate::reasoner::{Reasoner, ReasonerAnswer, ReasonerError};
use iceoryx2::prelude::{Service, ipc};
use serde::{Deserialize, Serialize};
use shared_types::bus::{self, Bus, BusError, CommandPorts, PlannerPorts, RunId};
use shared_types::{
    ActionCommand, ActionStatus, AgentReport, EpisodeStatus, Header, Limits, RobotId, TaskBrief,
    Validate,
};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};
use thiserror::Error;
use tokio::sync::mpsc;
use tokio::task::AbortHandle;

pub use shared_types::ClockMode;

mod events;
mod outputs;
mod ports;
mod robot;
mod shell;

use ports::{Beat, BusIn, BusOut, bus_thread};

/// Realtime: a robot silent this long (agents report at least every 200 ms)
/// is lost: its claims are released and teammates take its work.
pub const LOST_AFTER_REALTIME: Duration = Duration::from_millis(600);

/// Lockstep: a robot silent this long while a teammate reported two ticks
/// past it is lost. A live robot is never two ticks behind (the HAL steps
/// only with its command), so this fires only after the HAL's stall timeout
/// held a dead robot still (`elhplan-sim --stall-timeout-s`, 2 s by default).
pub const LOST_AFTER_LOCKSTEP: Duration = Duration::from_secs(1);

/// Lockstep: a robot silent this long while a teammate reported one tick
/// past it is lost. It died (or froze) after the tick's frames went out and
/// before it reported: its teammates wait for their commands, the commands
/// wait for its report, the HAL waits for the teammates, and nothing would
/// ever step. A live agent reports each frame within milliseconds and
/// repeats its report every 100 ms while it waits, so 2 s of silence is
/// 20 missed repeats (and the HAL's own stall timeout).
pub const LOST_BEHIND_LOCKSTEP: Duration = Duration::from_secs(2);

/// A robot never heard from at all is lost after this, once a teammate has
/// worked two ticks (an agent that died while starting).
pub const LOST_IF_NEVER_HEARD: Duration = Duration::from_secs(10);

/// A robot declared lost or back, for results and fault benchmarks.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct RobotEvent {
    /// The robot.
    pub robot: u8,
    /// The coordinator's tick then.
    pub tick: u64,
    /// Wall clock, milliseconds since the Unix epoch (comparable across
    /// processes: a test or a fault injector knows when it killed).
    pub unix_ms: u64,
    /// A lost robot: what ŝ_t says it held then (`class#id`, hands and
    /// carry-container), which the team cannot deliver unless it rejoins.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub held: Vec<String>,
}

impl RobotEvent {
    fn now(robot: usize, tick: u64) -> RobotEvent {
        RobotEvent {
            robot: robot as u8,
            tick,
            unix_ms: shared_types::header::unix_ms(),
            held: Vec::new(),
        }
    }
}
use robot::RobotRecord;
use shell::Shell;

/// Settings of one coordinator instance.
#[derive(Clone, Debug)]
pub struct CoordinatorConfig {
    /// The run to join.
    pub run: RunId,
    /// Clock mode (must match the sim's).
    pub clock: ClockMode,
    /// Planner settings (mode, chain length...).
    pub planner: PlannerConfig,
    /// How long to wait for the task brief.
    pub brief_timeout: Duration,
    /// Give up when nothing at all arrives for this long.
    pub silence_timeout: Duration,
    /// Where the planner publishes the newest lockstep tick it has handled:
    /// a driver that steps the sim and the agents on its own thread paces
    /// itself on it, so it never runs further ahead than the report buffers
    /// hold (the in-process runner). `None` everywhere else.
    pub handled_tick: Option<Arc<std::sync::atomic::AtomicU64>>,
    /// Where the planner's events go as they happen (a run's recording):
    /// each dispatch with the robot's chain and intention and when it was
    /// on the bus, each reasoner call asked and why, each cancelled call,
    /// each verdict reached without a call, robots lost and rejoined; one
    /// JSON object each (`runtime/events.rs`).
    pub events: Option<PlannerTap>,
}

/// A receiver of the planner's events (JSON text). Called on the
/// coordinator's event loop after the command it describes was handed to
/// the outbound thread, so a dispatch is never later for it; it must not
/// block (a recording's tap drops and counts).
#[derive(Clone)]
pub struct PlannerTap(pub Arc<dyn Fn(String) + Send + Sync>);

impl std::fmt::Debug for PlannerTap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PlannerTap")
    }
}

/// Why the coordinator stopped without a finished episode.
#[derive(Debug, Error)]
pub enum RuntimeError {
    /// The bus could not be opened.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// No task brief arrived.
    #[error("no task brief within {0:?}: is the simulator (or bridge) running on this run id?")]
    NoBrief(Duration),
    /// The brief failed validation.
    #[error("invalid task brief: {0}")]
    BadBrief(String),
    /// The planner refused the task.
    #[error("planner: {0}")]
    Planner(String),
    /// Nothing arrived for too long.
    #[error("no message for {0:?}: a process died or stalled")]
    Silence(Duration),
    /// Shutdown was requested (SIGINT/SIGTERM).
    #[error("interrupted")]
    Interrupted,
    /// The bus thread ended unexpectedly.
    #[error("bus thread: {0}")]
    BusThread(String),
    /// The reasoner cannot work as configured (an LLM server refusing the
    /// key, model or URL): failing fast beats a silent heuristic-only run.
    #[error("reasoner: {0}")]
    Reasoner(String),
}

/// Live numbers for a progress display.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Progress {
    /// Latest sim tick seen.
    pub tick: u64,
    /// Horizon.
    pub horizon: u32,
    /// Goal units satisfied (ground truth, from EpisodeStatus).
    pub satisfied: u16,
    /// Goal units in total.
    pub total: u16,
    /// Reasoner calls so far.
    pub calls: u64,
}

/// What the reasoner reported about its answers for one stage: how often
/// the LLM's JSON was valid, needed a repair, or fell back to the heuristic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct AnswerTotals {
    /// Answers received.
    pub answers: u64,
    /// HTTP calls made for them (retries and repairs included).
    pub http_calls: u64,
    /// Answers whose first JSON was valid and of the right shape.
    pub json_valid: u64,
    /// Answers that needed a repair call.
    pub repaired: u64,
    /// Answers the heuristic gave instead of the LLM.
    pub fell_back: u64,
    /// Transport retries.
    pub retries: u64,
    /// Requests that ended in an error.
    pub errors: u64,
}

/// Everything the coordinator measured in one episode.
#[derive(Clone, Debug)]
pub struct EpisodeOutcome {
    /// The task as briefed.
    pub brief: TaskBrief,
    /// The final ground-truth status.
    pub status: EpisodeStatus,
    /// Planner counters (calls, tokens, rejections per stage).
    pub metrics: PlannerMetrics,
    /// Sum of reasoner call latencies.
    pub it_sum: Duration,
    /// Wall time with at least one reasoner call in flight.
    pub it_wall: Duration,
    /// Wall time of the episode.
    pub wall: Duration,
    /// Frames each robot spent waiting for a command: zero in lockstep (the
    /// sim waits), robot time lost to planning latency in realtime.
    pub idle_frames: Vec<u64>,
    /// Messages dropped by validate(), by reason.
    pub rejected_messages: BTreeMap<String, u64>,
    /// Commands published.
    pub commands: u64,
    /// Commands sent again because the robot never took them up.
    pub resent_commands: u64,
    /// Answer bookkeeping per stage (LLM validity, repairs, fallbacks).
    pub answers: BTreeMap<crate::reasoner::Stage, AnswerTotals>,
    /// Coordinator CPU time per handled tick (lockstep) or report (realtime):
    /// applying reports, validating and dispatching, reasoner calls excluded.
    pub tick_cost: Percentiles,
    /// Latency of one reasoner request as seen from the event loop.
    pub call_latency: Percentiles,
    /// From the event that decided a dispatch (a reasoner answer, a report)
    /// arriving in the event loop to its `ActionCommand` being on the bus and
    /// the robot woken: validation, queueing and the outbound thread.
    pub dispatch_latency: Percentiles,
    /// Wall time from the coordinator's start until every robot had
    /// reported once (the team at work); `None` if one never did.
    pub startup: Option<Duration>,
    /// Robots declared lost, in order.
    pub lost: Vec<RobotEvent>,
    /// Robots that came back (after being lost, or a restarted agent).
    pub rejoined: Vec<RobotEvent>,
    /// Full states received (answers to this coordinator's `RESYNC`, and
    /// the agents' periodic ones in realtime).
    pub full_states: u64,
}

impl EpisodeOutcome {
    /// One line for a terminal: where the episode ended and what it cost.
    pub fn summary(&self) -> String {
        let usage = self.metrics.total_usage();
        format!(
            "episode done at tick {}: {}/{} goal units, {} reasoner calls, {} tokens{}, {} commands",
            self.status.header.tick,
            self.status.satisfied,
            self.status.total,
            self.metrics.total_calls(),
            usage.total(),
            if usage.estimated { " (estimated)" } else { "" },
            self.commands
        )
    }
}

pub use shared_types::percentiles::Percentiles;

/// Runs the coordinator of one episode until the sim reports `done`.
///
/// `ready` fires once the coordinator listens on every robot's services: a
/// launcher starts the agents after it, so no early report is lost.
pub async fn run_coordinator(
    config: CoordinatorConfig,
    reasoner: Arc<dyn Reasoner>,
    progress: Option<tokio::sync::watch::Sender<Progress>>,
    ready: Option<tokio::sync::oneshot::Sender<()>>,
) -> Result<EpisodeOutcome, RuntimeError> {
    run_coordinator_on::<ipc::Service>(config, reasoner, progress, ready).await
}

/// [`run_coordinator`] on any iceoryx2 service type: `ipc::Service` between
/// processes, `local::Service` when the HAL provider and the agents are
/// threads of this process (the harness's in-process runner).
pub async fn run_coordinator_on<S: Service>(
    config: CoordinatorConfig,
    reasoner: Arc<dyn Reasoner>,
    progress: Option<tokio::sync::watch::Sender<Progress>>,
    ready: Option<tokio::sync::oneshot::Sender<()>>,
) -> Result<EpisodeOutcome, RuntimeError> {
    let mut ready = ready;
    let started = Instant::now();
    let (to_loop, mut from_bus) = mpsc::channel::<BusIn>(4096);
    let (out_tx, out_rx) = std::sync::mpsc::channel::<BusOut>();
    let run = config.run.clone();
    let clock = config.clock;
    let brief_timeout = config.brief_timeout;
    let beat = Arc::new(Beat::default());
    let beat_out = beat.clone();
    let bus = std::thread::Builder::new()
        .name("coordinator-bus".into())
        .spawn(move || bus_thread::<S>(run, clock, brief_timeout, to_loop, out_rx, beat_out))
        .map_err(|e| RuntimeError::BusThread(e.to_string()))?;

    // Wait for the brief.
    let brief = loop {
        match tokio::time::timeout(
            config.brief_timeout + Duration::from_secs(1),
            from_bus.recv(),
        )
        .await
        {
            Ok(Some(BusIn::Brief(b))) => break *b,
            Ok(Some(BusIn::Failed(e))) => {
                return Err(if e.starts_with("no task brief") {
                    RuntimeError::NoBrief(config.brief_timeout)
                } else {
                    RuntimeError::BadBrief(e)
                });
            }
            Ok(Some(_)) => continue,
            Ok(None) => return Err(RuntimeError::BusThread("ended before the brief".into())),
            Err(_) => return Err(RuntimeError::NoBrief(config.brief_timeout)),
        }
    };
    let planner = Planner::new(&brief, config.planner.clone())
        .map_err(|e| RuntimeError::Planner(e.to_string()))?
        .realtime(config.clock == ClockMode::Realtime)
        .verdicts(config.events.is_some());
    let robots = brief.robots as usize;
    let (answers_tx, mut answers_rx) = mpsc::channel(256);
    let mut shell = Shell {
        clock: config.clock,
        planner,
        reasoner,
        robots,
        out: out_tx,
        answers_tx,
        in_flight: BTreeMap::new(),
        answered: BTreeMap::new(),
        answer_totals: BTreeMap::new(),
        inflight_since: None,
        calls_back_at: None,
        it_wall: Duration::ZERO,
        it_sum: Duration::ZERO,
        team: vec![RobotRecord::default(); robots],
        tick: 0,
        commands: 0,
        resent: 0,
        rejected: BTreeMap::new(),
        status: EpisodeStatus::default(),
        tick_ns: Vec::with_capacity(4096),
        call_ns: Vec::new(),
        dispatch_ns: Vec::with_capacity(256),
        event_at: Instant::now(),
        estop: false,
        fatal: None,
        beat,
        handled_tick: config.handled_tick.clone(),
        events: config.events.clone(),
        lost_events: Vec::new(),
        rejoined: Vec::new(),
        full_states: 0,
        started,
        late: false,
        tick_seen: (0, Instant::now(), false),
        marked: 0,
        handled_any: false,
    };
    let mut shown = Progress {
        horizon: brief.horizon,
        ..Progress::default()
    };
    let mut reported = vec![false; robots];
    // The watchdog (re-sends, silence) on its own clock: a `sleep` arm of the
    // select would be re-armed by every event and never fire while reports
    // flow.
    let mut watchdog = tokio::time::interval(Duration::from_millis(250));
    watchdog.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // Lost robots on a faster clock of their own: noticed within
    // LOST_AFTER_REALTIME + 0.1 s; the check touches the planner only when
    // a robot is declared lost.
    let mut lost_check = tokio::time::interval(Duration::from_millis(100));
    lost_check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut startup = None;
    let result = loop {
        if bus::shutdown_requested() {
            break Err(RuntimeError::Interrupted);
        }
        tokio::select! {
            ev = from_bus.recv() => { shell.event_at = Instant::now(); match ev {
                Some(BusIn::Report(r)) => {
                    if startup.is_none() {
                        if let Some(seen) = reported.get_mut(r.robot as usize) {
                            *seen = true;
                        }
                        if reported.iter().all(|s| *s) {
                            startup = Some(started.elapsed());
                        }
                    }
                    shell.on_report(*r)
                }
                Some(BusIn::Status(s)) => {
                    shell.status = s;
                    if s.done == 1 {
                        break Ok(());
                    }
                }
                Some(BusIn::Estop(engaged, reason)) => shell.on_estop(engaged, &reason),
                Some(BusIn::Published { robot, seq, ns }) => {
                    shell.dispatch_ns.push(ns);
                    if let Some(tap) = &shell.events {
                        (tap.0)(events::published_event(shell.tick, robot, seq, ns));
                    }
                }
                Some(BusIn::Rejected(reason)) => {
                    let n = shell.rejected.entry(reason.to_string()).or_default();
                    if *n == 0 {
                        // Once per kind: a flood of forgeries must not flood the log.
                        tracing::warn!("dropped an invalid message: {reason} (logged once per kind; all are counted in the results)");
                    }
                    *n += 1;
                }
                Some(BusIn::Brief(_)) => {}
                Some(BusIn::Ready) => {
                    if let Some(tx) = ready.take() {
                        let _ = tx.send(());
                    }
                }
                Some(BusIn::Failed(e)) => break Err(RuntimeError::BusThread(e)),
                None if bus::shutdown_requested() => break Err(RuntimeError::Interrupted),
                None => break Err(RuntimeError::BusThread("ended".into())),
            }},
            Some((id, result)) = answers_rx.recv() => {
                shell.event_at = Instant::now();
                shell.on_answer(id, result);
                if let Some(e) = shell.fatal.take() {
                    break Err(RuntimeError::Reasoner(e));
                }
            }
            _ = watchdog.tick() => {
                // Silence only counts while no reasoner call is pending: a
                // slow LLM is not a dead process.
                if shell.in_flight.is_empty() && shell.event_at.elapsed() > config.silence_timeout {
                    break Err(RuntimeError::Silence(config.silence_timeout));
                }
                shell.watchdog();
            }
            _ = lost_check.tick() => shell.check_lost(),
        }
        if let Some(tx) = &progress {
            let p = Progress {
                tick: shell.status.header.tick,
                horizon: brief.horizon,
                satisfied: shell.status.satisfied,
                total: shell.status.total,
                calls: shell.planner.metrics().total_calls(),
            };
            if p != shown {
                shown = p;
                let _ = tx.send(p);
            }
        }
    };
    for (_, (h, _)) in std::mem::take(&mut shell.in_flight) {
        h.abort();
    }
    shell.close_inflight_window();
    drop(shell.out);
    drop(from_bus);
    let _ = tokio::task::spawn_blocking(move || bus.join()).await;
    result?;
    Ok(EpisodeOutcome {
        brief,
        status: shell.status,
        metrics: shell.planner.metrics().clone(),
        it_sum: shell.it_sum,
        it_wall: shell.it_wall,
        wall: started.elapsed(),
        idle_frames: shell.team.iter().map(|t| t.idle_frames).collect(),
        rejected_messages: shell.rejected,
        commands: shell.commands,
        resent_commands: shell.resent,
        answers: shell.answer_totals,
        tick_cost: Percentiles::of(&mut shell.tick_ns),
        call_latency: Percentiles::of(&mut shell.call_ns),
        dispatch_latency: Percentiles::of(&mut shell.dispatch_ns),
        startup,
        lost: shell.lost_events,
        rejoined: shell.rejoined,
        full_states: shell.full_states,
    })
}
