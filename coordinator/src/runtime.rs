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
use shared_types::bus::{self, Bus, BusError, PlannerPorts, RunId};
use shared_types::{
    ActionCommand, ActionStatus, AgentReport, EpisodeStatus, Header, Limits, RobotId, TaskBrief,
    Validate,
};
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::time::{Duration, Instant};
use thiserror::Error;
use tokio::sync::mpsc;
use tokio::task::AbortHandle;

pub use shared_types::ClockMode;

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
}

/// Median, tail and maximum of a set of durations, in microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct Percentiles {
    /// How many samples.
    pub samples: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest, µs.
    pub max_us: f64,
}

impl Percentiles {
    /// From raw samples in nanoseconds (sorted in place).
    pub fn of(samples: &mut [u64]) -> Percentiles {
        if samples.is_empty() {
            return Percentiles::default();
        }
        samples.sort_unstable();
        let at = |q: f64| {
            let i = ((samples.len() - 1) as f64 * q).round() as usize;
            samples[i.min(samples.len() - 1)] as f64 / 1000.0
        };
        Percentiles {
            samples: samples.len() as u64,
            p50_us: at(0.5),
            p99_us: at(0.99),
            max_us: at(1.0),
        }
    }
}

enum BusIn {
    Brief(Box<TaskBrief>),
    /// Every per-robot port exists: agents may start now without losing a report.
    Ready,
    Report(Box<AgentReport>),
    Status(EpisodeStatus),
    /// The operator stop changed: engaged (`true`) or released, and why.
    Estop(bool, String),
    Rejected(&'static str),
    Failed(String),
}

enum BusOut {
    Command(ActionCommand),
}

/// The iceoryx2 side: joins the run, waits for the brief, then forwards
/// validated reports and statuses and publishes commands. Runs until the
/// outgoing channel closes or a shutdown is requested.
fn bus_thread<S: Service>(
    run: RunId,
    clock: ClockMode,
    brief_timeout: Duration,
    to_loop: mpsc::Sender<BusIn>,
    from_loop: std::sync::mpsc::Receiver<BusOut>,
) {
    let fail = |e: String| {
        let _ = to_loop.blocking_send(BusIn::Failed(e));
    };
    // One coordinator per run: a second one (even a SIGSTOPped first one is
    // alive) would double every command.
    let bus = match Bus::<S>::join_unique(&run, "coordinator") {
        Ok(b) => b,
        Err(e) => return fail(e.to_string()),
    };
    let mut ports = match PlannerPorts::open(&bus) {
        Ok(p) => p,
        Err(e) => return fail(e.to_string()),
    };
    // 1. The brief (latched: a late subscriber still gets it).
    let start = Instant::now();
    let brief = loop {
        match ports.brief.latest() {
            Ok(Some(b)) => break b,
            Ok(None) => {}
            Err(e) => return fail(e.to_string()),
        }
        if start.elapsed() > brief_timeout || bus::shutdown_requested() {
            return fail(format!("no task brief within {brief_timeout:?}"));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    if let Err(e) = brief.validate(&Limits::MAX) {
        return fail(format!("invalid task brief: {e}"));
    }
    match brief.clock() {
        Ok(c) if c == clock => {}
        Ok(c) => {
            return fail(format!(
                "the run's clock is {c} (announced in the task brief), this coordinator was started for {clock}"
            ));
        }
        Err(e) => return fail(format!("invalid task brief: {e}")),
    }
    let limits = brief.limits();
    let robots = brief.robots;
    tracing::debug!(robots, rooms = brief.rooms.len(), "task brief received");
    if to_loop
        .blocking_send(BusIn::Brief(Box::new(brief)))
        .is_err()
    {
        return;
    }
    // 2. Per-robot ports.
    if let Err(e) = ports.open_team(&bus, robots as usize) {
        return fail(e.to_string());
    }
    if to_loop.blocking_send(BusIn::Ready).is_err() {
        return;
    }
    // Outgoing commands are picked up at least this often.
    let poll = match clock {
        ClockMode::Lockstep => Duration::from_micros(200),
        ClockMode::Realtime => Duration::from_millis(1),
    };
    let mut estop = false;
    loop {
        if bus::shutdown_requested() {
            return;
        }
        if let Err(e) = ports.wake_me.wait(poll) {
            return fail(e.to_string());
        }
        // The operator stop first: it is latched here and passed on on change.
        let mut newest = None;
        let mut bad = 0u32;
        let drained = ports.estop.drain(|m| match m.validate(&Limits::MAX) {
            Ok(()) => newest = Some((m.is_engaged(), m.reason())),
            Err(_) => bad += 1,
        });
        if let Err(e) = drained {
            return fail(e.to_string());
        }
        for _ in 0..bad {
            if to_loop
                .blocking_send(BusIn::Rejected("operator stop"))
                .is_err()
            {
                return;
            }
        }
        if let Some((engaged, reason)) = newest
            && engaged != estop
        {
            estop = engaged;
            if to_loop
                .blocking_send(BusIn::Estop(engaged, reason))
                .is_err()
            {
                return;
            }
        }
        for rx in &ports.reports {
            let mut out = Vec::new();
            let drained = rx.drain(|m| match m.validate(&limits) {
                Ok(()) => out.push(BusIn::Report(Box::new(m.clone()))),
                Err(e) => out.push(BusIn::Rejected(e.label())),
            });
            if let Err(e) = drained {
                return fail(e.to_string());
            }
            for ev in out {
                if to_loop.blocking_send(ev).is_err() {
                    return;
                }
            }
        }
        let mut statuses = Vec::new();
        let drained = ports.status.drain(|s| match s.validate(&limits) {
            Ok(()) => statuses.push(BusIn::Status(*s)),
            Err(e) => statuses.push(BusIn::Rejected(e.label())),
        });
        if let Err(e) = drained {
            return fail(e.to_string());
        }
        for ev in statuses {
            if to_loop.blocking_send(ev).is_err() {
                return;
            }
        }
        loop {
            match from_loop.try_recv() {
                Ok(BusOut::Command(cmd)) => {
                    let r = cmd.robot as usize;
                    let (Some(tx), Some(waker)) =
                        (ports.actions.get_mut(r), ports.wake_robots.get(r))
                    else {
                        continue;
                    };
                    if let Err(e) = tx.publish(|slot, seq| {
                        *slot = cmd;
                        slot.header.seq = seq;
                    }) {
                        return fail(e.to_string());
                    }
                    if let Err(e) = waker.wake() {
                        tracing::warn!("cannot wake robot {r}: {e}");
                    }
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => return,
            }
        }
    }
}

/// The event loop's state.
struct Shell {
    clock: ClockMode,
    planner: Planner,
    reasoner: Arc<dyn Reasoner>,
    robots: usize,
    out: std::sync::mpsc::Sender<BusOut>,
    answers_tx: mpsc::Sender<(u64, Result<ReasonerAnswer, ReasonerError>)>,
    in_flight: BTreeMap<u64, (AbortHandle, Instant)>,
    /// Lockstep: answers held until every call of the tick is back, then
    /// applied in request order, so arrival order cannot change the episode.
    answered: BTreeMap<u64, Result<ReasonerAnswer, ReasonerError>>,
    answer_totals: BTreeMap<crate::reasoner::Stage, AnswerTotals>,
    inflight_since: Option<Instant>,
    it_wall: Duration,
    it_sum: Duration,
    /// Lockstep: reports not yet handled, per robot, in arrival (= tick) order.
    pending: Vec<VecDeque<AgentReport>>,
    last_tick: Vec<Option<u64>>,
    tick: u64,
    commands: u64,
    idle_frames: Vec<u64>,
    idle_since: Vec<Option<u64>>,
    waiting_since: Vec<Option<Instant>>,
    /// The newest command sent to each robot, and when: re-sent while the
    /// robot's reports show it never took it up.
    last_command: Vec<Option<(ActionCommand, Instant)>>,
    /// Commands re-sent because a robot kept reporting an older one.
    resent: u64,
    rejected: BTreeMap<String, u64>,
    status: EpisodeStatus,
    /// Nanoseconds spent per handled tick (see [`EpisodeOutcome::tick_cost`]).
    tick_ns: Vec<u64>,
    /// Nanoseconds per reasoner request.
    call_ns: Vec<u64>,
    /// An operator stop is engaged: nothing is asked or dispatched.
    estop: bool,
}

impl Shell {
    fn handle_outputs(&mut self, outputs: Vec<PlannerOutput>) {
        for out in outputs {
            match out {
                PlannerOutput::Dispatch {
                    robot,
                    action,
                    chain_iteration,
                    hint,
                    command_seq,
                } => {
                    let r = robot.index();
                    if let Some(since) = self.idle_since.get_mut(r).and_then(Option::take) {
                        self.idle_frames[r] += self.tick.saturating_sub(since);
                    }
                    let mut cmd = ActionCommand::new(
                        Header::new(u32::MAX, 0, self.tick),
                        robot.0,
                        command_seq,
                        chain_iteration,
                        &action,
                    );
                    if let Some((room, x, y)) = hint {
                        cmd = cmd.with_hint(room.0, x, y);
                    }
                    tracing::debug!(robot = r, tick = self.tick, "dispatch {action}");
                    self.commands += 1;
                    let _ = self.out.send(BusOut::Command(cmd));
                    if let Some(last) = self.last_command.get_mut(r) {
                        *last = Some((cmd, Instant::now()));
                    }
                }
                PlannerOutput::Ask(req) => {
                    let id = req.id;
                    let fut = self.reasoner.call(req);
                    let tx = self.answers_tx.clone();
                    // The call runs in its own task; a supervisor turns a panic
                    // into an error answer, so a broken reasoner can never
                    // leave a request in flight forever (lockstep would stall).
                    let call = tokio::spawn(fut);
                    let abort = call.abort_handle();
                    tokio::spawn(async move {
                        let result = match call.await {
                            Ok(r) => r,
                            Err(e) if e.is_cancelled() => return,
                            Err(e) => Err(ReasonerError::Unusable(format!(
                                "reasoner task failed: {e}"
                            ))),
                        };
                        let _ = tx.send((id, result)).await;
                    });

                    if self.in_flight.is_empty() {
                        self.inflight_since = Some(Instant::now());
                    }
                    self.in_flight.insert(id, (abort, Instant::now()));
                }
                PlannerOutput::Cancel(id) => {
                    if let Some((h, _)) = self.in_flight.remove(&id) {
                        h.abort();
                        self.close_inflight_window();
                    }
                }
            }
        }
    }

    fn close_inflight_window(&mut self) {
        if self.in_flight.is_empty()
            && let Some(since) = self.inflight_since.take()
        {
            self.it_wall += since.elapsed();
        }
    }

    fn poll(&mut self) {
        if self.estop {
            return;
        }
        let outputs = self.planner.poll(self.tick);
        self.handle_outputs(outputs);
    }

    /// A robot that reports an older command than the newest one sent to it,
    /// and is not busy with it, never received it: send it again (same
    /// `command_seq`, so a robot that did get it ignores the copy).
    fn resend_lost_command(&mut self, report: &AgentReport) {
        if self.estop {
            return;
        }
        let r = report.robot as usize;
        let Some(Some((cmd, sent_at))) = self.last_command.get(r).copied() else {
            return;
        };
        let idle = matches!(
            report.status(),
            Ok(ActionStatus::Idle | ActionStatus::Succeeded | ActionStatus::Failed)
        );
        if idle
            && report.command_seq < cmd.command_seq
            && sent_at.elapsed() > Duration::from_millis(500)
        {
            tracing::warn!(
                robot = r,
                sent = cmd.command_seq,
                reported = report.command_seq,
                "robot never took up its command: sending it again"
            );
            self.resent += 1;
            let _ = self.out.send(BusOut::Command(cmd));
            self.last_command[r] = Some((cmd, Instant::now()));
        }
    }

    fn on_report(&mut self, report: AgentReport) {
        let r = report.robot as usize;
        if r < self.robots {
            self.resend_lost_command(&report);
        }
        tracing::trace!(
            robot = r,
            tick = report.header.tick,
            status = report.status,
            "report"
        );
        if report.status == ActionStatus::Failed as u8 {
            tracing::debug!(robot = r, tick = report.header.tick, reason = ?report.reason(), seq = report.command_seq, "action failed");
        }
        if r >= self.robots {
            return;
        }
        match self.clock {
            ClockMode::Realtime => {
                self.mark_idle(&report);
                let t0 = Instant::now();
                self.tick = self.tick.max(report.header.tick);
                self.planner.on_report(&report);
                self.poll();
                self.tick_ns.push(t0.elapsed().as_nanos() as u64);
            }
            ClockMode::Lockstep => {
                self.last_tick[r] = Some(report.header.tick);
                self.pending[r].push_back(report);
                self.pump_lockstep();
            }
        }
    }

    /// A robot is idle from the first report that says it needs a command
    /// until a command goes out (counted at dispatch). In lockstep this runs
    /// when the report is applied in tick order, not when it arrives, so the
    /// figure does not depend on arrival order.
    fn mark_idle(&mut self, report: &AgentReport) {
        let r = report.robot as usize;
        // A report about an older command than the newest one sent is not
        // idleness: that command is on its way (whether it arrived before
        // this report was written is a race between processes).
        let newest = self
            .last_command
            .get(r)
            .copied()
            .flatten()
            .is_none_or(|(cmd, _)| report.command_seq >= cmd.command_seq);
        if r < self.robots
            && newest
            && matches!(
                report.status(),
                Ok(ActionStatus::Idle | ActionStatus::Succeeded | ActionStatus::Failed)
            )
            && self.idle_since[r].is_none()
        {
            self.idle_since[r] = Some(report.header.tick);
        }
    }

    /// Handles complete ticks in order, robot by robot, never while a
    /// reasoner call is in flight: that is what makes lockstep deterministic.
    fn pump_lockstep(&mut self) {
        while self.in_flight.is_empty() {
            if !self.answered.is_empty() {
                for (id, result) in std::mem::take(&mut self.answered) {
                    self.planner.on_answer(id, result);
                }
                self.poll();
                continue;
            }
            let Some(complete) = self.last_tick.iter().copied().min().flatten() else {
                return;
            };
            let Some(next) = self
                .pending
                .iter()
                .filter_map(|q| q.front().map(|m| m.header.tick))
                .min()
            else {
                return;
            };
            if next > complete {
                return;
            }
            let t0 = Instant::now();
            self.tick = next;
            for r in 0..self.robots {
                while self.pending[r]
                    .front()
                    .is_some_and(|m| m.header.tick == next)
                {
                    if let Some(m) = self.pending[r].pop_front() {
                        self.mark_idle(&m);
                        self.planner.on_report(&m);
                    }
                }
            }
            self.poll();
            self.tick_ns.push(t0.elapsed().as_nanos() as u64);
        }
    }

    /// Runs on the idle timer: finishes any lockstep work that is ready
    /// (nothing should be, but a stalled sim costs more than a re-check) and
    /// reports a robot that has waited for a command for a long time.
    fn watchdog(&mut self) {
        if self.clock == ClockMode::Lockstep {
            self.pump_lockstep();
        } else {
            self.poll();
        }
        let now = Instant::now();
        for r in 0..self.robots {
            // Waiting = the robot says it needs a command, whatever the
            // planner believes; the log line tells which side is stuck.
            let waiting = self.idle_since[r].is_some();
            match (waiting, self.waiting_since[r]) {
                (true, None) => self.waiting_since[r] = Some(now),
                (true, Some(t)) if now.duration_since(t) > Duration::from_secs(10) => {
                    tracing::warn!(
                        robot = r,
                        tick = self.tick,
                        in_flight = self.in_flight.len(),
                        pending = self.pending.get(r).map_or(0, VecDeque::len),
                        planner_needs_action = self.planner.needs_action(RobotId(r as u8)),
                        last_sent = self.last_command[r].map_or(0, |(c, _)| c.command_seq),
                        "robot has waited 10 s for a command"
                    );
                    self.waiting_since[r] = Some(now);
                }
                (false, _) => self.waiting_since[r] = None,
                _ => {}
            }
        }
    }

    /// The operator stop changed: hold every dispatch, or resume planning.
    fn on_estop(&mut self, engaged: bool, reason: &str) {
        self.estop = engaged;
        if engaged {
            tracing::warn!(
                tick = self.tick,
                reason,
                "operator stop engaged: dispatching nothing"
            );
        } else {
            tracing::info!(
                tick = self.tick,
                reason,
                "operator stop released: planning resumes"
            );
            if self.clock == ClockMode::Lockstep {
                self.pump_lockstep();
            }
            self.poll();
        }
    }

    fn on_answer(&mut self, id: u64, result: Result<ReasonerAnswer, ReasonerError>) {
        let Some((_, asked)) = self.in_flight.remove(&id) else {
            return; // cancelled meanwhile
        };
        // IT counts what the call cost as seen from here, for every reasoner.
        self.it_sum += asked.elapsed();
        self.call_ns.push(asked.elapsed().as_nanos() as u64);
        if let Some(stage) = self.planner.pending_stage(id) {
            let t = self.answer_totals.entry(stage).or_default();
            match &result {
                Ok(a) => {
                    t.answers += 1;
                    t.http_calls += a.notes.calls as u64;
                    t.json_valid += a.notes.json_valid as u64;
                    t.repaired += a.notes.repaired as u64;
                    t.fell_back += a.notes.fell_back as u64;
                    t.retries += a.notes.retries as u64;
                }
                Err(_) => t.errors += 1,
            }
        }
        self.close_inflight_window();
        match self.clock {
            ClockMode::Realtime => {
                self.planner.on_answer(id, result);
                self.poll();
            }
            ClockMode::Lockstep => {
                self.answered.insert(id, result);
                self.pump_lockstep();
            }
        }
    }
}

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
    let bus = std::thread::Builder::new()
        .name("coordinator-bus".into())
        .spawn(move || bus_thread::<S>(run, clock, brief_timeout, to_loop, out_rx))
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
        .map_err(|e| RuntimeError::Planner(e.to_string()))?;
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
        it_wall: Duration::ZERO,
        it_sum: Duration::ZERO,
        pending: vec![VecDeque::new(); robots],
        last_tick: vec![None; robots],
        tick: 0,
        commands: 0,
        idle_frames: vec![0; robots],
        idle_since: vec![None; robots],
        waiting_since: vec![None; robots],
        last_command: vec![None; robots],
        resent: 0,
        rejected: BTreeMap::new(),
        status: EpisodeStatus::default(),
        tick_ns: Vec::with_capacity(4096),
        call_ns: Vec::new(),
        estop: false,
    };
    let mut shown = Progress {
        horizon: brief.horizon,
        ..Progress::default()
    };
    let mut last_event = Instant::now();
    let result = loop {
        if bus::shutdown_requested() {
            break Err(RuntimeError::Interrupted);
        }
        tokio::select! {
            ev = from_bus.recv() => { last_event = Instant::now(); match ev {
                Some(BusIn::Report(r)) => shell.on_report(*r),
                Some(BusIn::Status(s)) => {
                    shell.status = s;
                    if s.done == 1 {
                        break Ok(());
                    }
                }
                Some(BusIn::Estop(engaged, reason)) => shell.on_estop(engaged, &reason),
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
                last_event = Instant::now();
                shell.on_answer(id, result);
            }
            _ = tokio::time::sleep(Duration::from_millis(250)) => {
                // Silence only counts while no reasoner call is pending: a
                // slow LLM is not a dead process.
                if shell.in_flight.is_empty() && last_event.elapsed() > config.silence_timeout {
                    break Err(RuntimeError::Silence(config.silence_timeout));
                }
                shell.watchdog();
            }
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
        idle_frames: shell.idle_frames,
        rejected_messages: shell.rejected,
        commands: shell.commands,
        resent_commands: shell.resent,
        answers: shell.answer_totals,
        tick_cost: Percentiles::of(&mut shell.tick_ns),
        call_latency: Percentiles::of(&mut shell.call_ns),
    })
}
