//! The control loop over the bus, generic over the iceoryx2 service type so
//! an in-process driver can use `local::Service` and processes `ipc::Service`.
//!
//! * lockstep: one iteration per sim tick, following docs/architecture.md (wait
//!   for the frame; report every tick; with nothing to run, wait for a newer
//!   command before sending the motor command of that tick).
//! * realtime: a fixed-rate loop (sleep, then spin to the deadline) on the
//!   latest frame; never waits on the coordinator; reports on change plus a
//!   heartbeat; holds still when frames stop.
//!
//! Safe by construction: the robot is sent a hold-still before every
//! blocking wait (the brief, a lockstep command wait) and on every way out
//! (shutdown, the end of the episode, an error, a panic: `Drop`), and it
//! holds still while the HAL reports an operator stop. The HAL's deadman
//! stops it anyway if this process freezes.
//!
//! Steady-state iterations do not allocate and make no blocking call: the
//! report publisher discards instead of waiting when the coordinator lags.

use crate::agent::Agent;
use crate::map::MapError;
use crate::stats::{PeriodStats, Summary};
use iceoryx2::prelude::*;
use shared_types::bus::{AgentPorts, Bus, BusError};
use shared_types::{Limits, MotionMode, MotorCommand, RobotId, SensorFrame, Validate};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

pub use crate::config::RuntimeConfig;
pub use lockstep::LockstepHalf;

mod lockstep;
pub use shared_types::ClockMode;

/// Keepalive period while a lockstep robot waits for its next command.
const KEEPALIVE: Duration = Duration::from_millis(100);

/// How long an agent stays after the episode ended: the coordinator and the
/// launcher read the final status first, so this exit is never "early".
const EXIT_LINGER: Duration = Duration::from_millis(300);

/// Why the runtime cannot start or go on.
#[derive(Debug, Error)]
pub enum RuntimeError {
    /// Opening a service or port failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The brief does not make a map.
    #[error(transparent)]
    Map(#[from] MapError),
    /// No task brief arrived in time.
    #[error("no task brief within {0:?}")]
    NoBrief(Duration),
    /// The HAL provider runs another clock than this agent was started for.
    #[error(
        "the run's clock is {run} (announced in the task brief), this agent was started for {agent}"
    )]
    ClockMismatch {
        /// What the brief says.
        run: String,
        /// What this agent's config says.
        agent: ClockMode,
    },
    /// The rate is not a positive number.
    #[error("invalid loop rate {0} Hz")]
    BadRate(f64),
}

/// What one lockstep step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOutcome {
    /// Handled the frame of this tick.
    Stepped {
        /// The tick.
        tick: u64,
    },
    /// The frame of this tick failed `validate()`: dropped, Stop sent.
    Dropped {
        /// The tick.
        tick: u64,
    },
    /// No frame within one poll interval.
    NoFrame,
    /// Shutdown was requested; a Stop was sent.
    Shutdown,
    /// The HAL's status says the episode is over; a Stop was sent.
    EpisodeOver,
}

/// Send-side counters of the loop.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopCounters {
    /// Motor commands sent.
    pub motor_sent: u64,
    /// Reports sent.
    pub reports_sent: u64,
    /// Sends or wake-ups that failed (never fatal).
    pub send_errors: u64,
    /// Receives that failed (never fatal).
    pub receive_errors: u64,
    /// Iterations that held still because frames stopped (realtime).
    pub stale_frame_stops: u64,
    /// Lockstep waits for a command that ran out.
    pub command_wait_timeouts: u64,
    /// Lockstep: polls spent holding a frame for the coordinator's tick mark.
    pub tick_mark_waits: u64,
    /// Iterations that held still because an operator stop is engaged.
    pub estop_holds: u64,
    /// Iterations that held still because the coordinator fell silent (realtime).
    pub coordinator_holds: u64,
}

/// One robot's runtime on the bus.
pub struct AgentRuntime<S: Service> {
    bus: Bus<S>,
    robot: RobotId,
    config: RuntimeConfig,
    agent: Agent,
    ports: AgentPorts<S>,
    frame: SensorFrame,
    last_tick: Option<u64>,
    stats: PeriodStats,
    counters: LoopCounters,
    shutdown: Arc<AtomicBool>,
    /// The last motor command sent was a hold-still (nothing to undo on exit).
    holding: bool,
    /// When the coordinator was last heard (a heartbeat or a command);
    /// `None` until it is heard at all.
    coordinator_at: Option<Instant>,
    /// When the last unasked full state went out (realtime).
    full_state_at: Instant,
}

impl<S: Service> std::fmt::Debug for AgentRuntime<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AgentRuntime")
            .field("robot", &self.robot)
            .field("clock", &self.config.clock)
            .field("last_tick", &self.last_tick)
            .finish()
    }
}

impl<S: Service> AgentRuntime<S> {
    /// Opens the robot's ports, waits for the latched task brief and builds
    /// the map (allocation is fine here). Uses the process-wide shutdown
    /// flag (SIGINT/SIGTERM).
    pub fn new(
        bus: Bus<S>,
        robot: RobotId,
        config: RuntimeConfig,
    ) -> Result<AgentRuntime<S>, RuntimeError> {
        Self::with_shutdown(bus, robot, config, shared_types::bus::shutdown_flag())
    }

    /// Like [`AgentRuntime::new`] with an explicit stop flag (tests, benches).
    pub fn with_shutdown(
        bus: Bus<S>,
        robot: RobotId,
        config: RuntimeConfig,
        shutdown: Arc<AtomicBool>,
    ) -> Result<AgentRuntime<S>, RuntimeError> {
        let mut nap = || std::thread::sleep(Duration::from_millis(1));
        Self::join_with(bus, robot, config, shutdown, &mut nap)
    }

    /// Like [`AgentRuntime::with_shutdown`], running `between_polls` while
    /// the brief has not come (instead of a 1 ms nap): a driver that owns
    /// the HAL on the same thread republishes the brief there.
    pub fn join_with(
        bus: Bus<S>,
        robot: RobotId,
        config: RuntimeConfig,
        shutdown: Arc<AtomicBool>,
        between_polls: &mut dyn FnMut(),
    ) -> Result<AgentRuntime<S>, RuntimeError> {
        if !(config.rate_hz.is_finite() && config.rate_hz > 0.0) {
            return Err(RuntimeError::BadRate(config.rate_hz));
        }
        let mut ports = AgentPorts::open(&bus, robot)?;
        if config.clock == ClockMode::Realtime {
            // A restarted agent's robot may still run its predecessor's last
            // command: hold it still while the brief comes (the HAL takes a
            // keepalive as a stop in realtime; a lockstep HAL does not step
            // without this robot, so nothing needs sending there).
            let mut stop = MotorCommand {
                header: shared_types::Header::new(robot.0 as u32, 1, 0),
                robot: robot.0,
                mode: MotionMode::Stop.tag(),
                ..MotorCommand::default()
            };
            stop.flags |= shared_types::motor_flags::KEEPALIVE;
            let sent = ports.motor.publish(|slot, seq| {
                *slot = stop;
                slot.header.seq = seq;
            });
            if sent.is_err() {
                tracing::warn!(robot = robot.0, "could not send the stop before the brief");
            }
        }
        let t0 = Instant::now();
        let brief = loop {
            if let Some(b) = ports.brief.latest()? {
                break b;
            }
            if t0.elapsed() > config.brief_timeout || shutdown.load(Ordering::Relaxed) {
                return Err(RuntimeError::NoBrief(config.brief_timeout));
            }
            // the sim repeats the brief every 2 ms while robots join
            between_polls();
        };
        match brief.clock() {
            Ok(clock) if clock == config.clock => {}
            Ok(clock) => {
                return Err(RuntimeError::ClockMismatch {
                    run: clock.to_string(),
                    agent: config.clock,
                });
            }
            Err(e) => {
                return Err(RuntimeError::ClockMismatch {
                    run: e.to_string(),
                    agent: config.clock,
                });
            }
        }
        let agent = Agent::new(robot, &brief, config.agent.clone())?;
        tracing::info!(
            robot = robot.0,
            rooms = agent.map().rooms().len(),
            map_digest = brief.map_digest,
            "task brief received, map built"
        );
        Ok(AgentRuntime {
            bus,
            robot,
            config,
            agent,
            ports,
            frame: SensorFrame::default(),
            last_tick: None,
            stats: PeriodStats::new(),
            counters: LoopCounters::default(),
            shutdown,
            holding: false,
            coordinator_at: None,
            full_state_at: Instant::now(),
        })
    }

    /// The agent core (status, counters, map).
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    /// Send-side counters.
    pub fn counters(&self) -> LoopCounters {
        self.counters
    }

    /// Period statistics of the realtime loop so far.
    pub fn period_stats(&self) -> Summary {
        self.stats.summary()
    }

    /// Forgets period statistics (after warm-up).
    pub fn reset_stats(&mut self) {
        self.stats.reset();
    }

    /// The bus this runtime is on.
    pub fn bus(&self) -> &Bus<S> {
        &self.bus
    }

    fn stopping(&self) -> bool {
        self.shutdown.load(Ordering::Relaxed)
    }

    /// Copies the newest frame with a tick above the last one; `true` if one came.
    fn poll_frame(&mut self) -> bool {
        let last = self.last_tick;
        let frame = &mut self.frame;
        let mut fresh = false;
        let r = self.ports.sensor.drain(|f| {
            if last.is_none_or(|t| f.header.tick > t) {
                frame.clone_from(f);
                fresh = true;
            }
        });
        if r.is_err() {
            self.counters.receive_errors += 1;
        }
        fresh
    }

    /// Offers every waiting command to the agent in order; `true` if one pre-empted.
    fn poll_actions(&mut self) -> bool {
        let agent = &mut self.agent;
        let mut accepted = false;
        let mut heard = false;
        let r = self.ports.actions.drain(|c| {
            let verdict = agent.offer_command(c);
            accepted |= verdict == crate::executor::Verdict::Accepted;
            heard |= verdict != crate::executor::Verdict::Invalid;
        });
        if r.is_err() {
            self.counters.receive_errors += 1;
        }
        if heard {
            self.coordinator_at = Some(Instant::now());
        }
        accepted
    }

    fn send_motor(&mut self, cmd: &MotorCommand, wake: bool) {
        let ok = self
            .ports
            .motor
            .publish(|slot, seq| {
                *slot = *cmd;
                slot.header.seq = seq;
            })
            .is_ok();
        if ok {
            self.holding = cmd.mode == MotionMode::Stop.tag();
            self.counters.motor_sent += 1;
        } else {
            self.counters.send_errors += 1;
        }
        if wake && self.ports.wake_hal.wake().is_err() {
            self.counters.send_errors += 1;
        }
    }

    fn send_report(&mut self, tick: u64) {
        self.publish_report(tick, true);
    }

    /// Publishes this tick's report; wakes the coordinator when `wake` (see
    /// [`RuntimeConfig::wake_on_every_report`]: the coordinator handles whole
    /// ticks only and drains every report when woken).
    fn publish_report(&mut self, tick: u64, wake: bool) {
        let agent = &mut self.agent;
        let sent = self.ports.report.publish(|slot, seq| {
            agent.fill_report(tick, slot);
            slot.header.seq = seq;
        });
        if sent.is_ok() {
            self.counters.reports_sent += 1;
        } else {
            self.counters.send_errors += 1;
        }
        if wake && self.ports.wake_coordinator.wake().is_err() {
            self.counters.send_errors += 1;
        }
    }

    /// Sends a hold-still command for the last tick and a final report.
    pub fn stop_robot(&mut self) {
        let tick = self.last_tick.unwrap_or(0);
        let stop = self.agent.stop_command(tick);
        self.send_motor(&stop, true);
        self.send_report(tick);
    }

    /// Whether the HAL's status says the episode is over (a status that
    /// fails validation is ignored).
    fn episode_over(&mut self) -> bool {
        match self.ports.status.latest() {
            Ok(Some(s)) => s.done == 1 && s.validate(&Limits::MAX).is_ok(),
            Ok(None) => false,
            Err(_) => {
                self.counters.receive_errors += 1;
                false
            }
        }
    }

    /// At the end of the episode: hold still, then linger briefly so the
    /// planner and the launcher act on the final status before this
    /// process is gone.
    fn finish_episode(&mut self) {
        self.stop_robot();
        tracing::info!(robot = self.robot.0, "episode over: robot stopped, exiting");
        // Linger, but not past a shutdown: the in-process runner joins this
        // thread right after the final status, and a launcher's SIGTERM
        // should not wait either.
        let t0 = Instant::now();
        while t0.elapsed() < EXIT_LINGER && !self.stopping() {
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// The motor command for the current frame: the executor's, or a
    /// hold-still while the HAL reports an operator stop (the executor is
    /// not stepped, so its action resumes where it was).
    fn drive(&mut self, tick: u64) -> MotorCommand {
        if self.frame.safety & shared_types::safety_flags::ESTOP != 0 {
            self.counters.estop_holds += 1;
            self.agent.stop_command(tick)
        } else {
            self.agent.step()
        }
    }

    /// One realtime iteration at `now`: newest frame in, one motor command
    /// out (Stop when frames are stale), a report when something changed or
    /// the heartbeat is due. Never blocks.
    pub fn tick_realtime(
        &mut self,
        now: Instant,
        last_frame_at: &mut Option<Instant>,
        last_report_at: &mut Instant,
    ) {
        if self.poll_frame() {
            self.last_tick = Some(self.frame.header.tick);
            if self.agent.ingest(&self.frame).is_ok() {
                *last_frame_at = Some(now);
            }
        }
        self.poll_actions();
        let fresh =
            last_frame_at.is_some_and(|t| now.duration_since(t) <= self.config.frame_timeout);
        let tick = self.last_tick.unwrap_or(0);
        // A coordinator that was heard and fell silent: hold still (the
        // executor is not stepped, so the action resumes when it is back).
        let orphaned = self
            .coordinator_at
            .is_some_and(|t| now.duration_since(t) > self.config.coordinator_timeout);
        if let Some(every) = self.config.full_state_every
            && now.duration_since(self.full_state_at) >= every
        {
            self.full_state_at = now;
            self.agent.request_full_state();
        }
        let motor = if orphaned {
            self.counters.coordinator_holds += 1;
            self.agent.stop_command(tick)
        } else if fresh {
            self.drive(tick)
        } else {
            self.counters.stale_frame_stops += 1;
            self.agent.stop_command(tick)
        };
        self.send_motor(&motor, self.config.wake_sim_realtime);
        let heartbeat = Duration::from_secs_f64(1.0 / self.config.heartbeat_hz.max(0.01));
        if self.agent.report_due() || now.duration_since(*last_report_at) >= heartbeat {
            self.send_report(tick);
            *last_report_at = now;
        }
    }

    /// The realtime loop until shutdown or until `stop()` says so; records
    /// period statistics (start error against the schedule, overruns).
    pub fn run_realtime_until(&mut self, stop: impl FnMut() -> bool) {
        self.run_realtime_inner(stop);
    }

    /// The realtime loop; `true` when it ended because the episode is over.
    fn run_realtime_inner(&mut self, mut stop: impl FnMut() -> bool) -> bool {
        if let Some(priority) = self.config.realtime_priority {
            match crate::rt::enter_realtime(priority) {
                Ok(()) => {
                    tracing::info!(priority, "control loop runs SCHED_FIFO with locked memory")
                }
                Err(e) => {
                    tracing::warn!("no realtime scheduling ({e}); running with default priority")
                }
            }
        }
        let period = Duration::from_secs_f64(1.0 / self.config.rate_hz);
        let mut next = Instant::now() + period;
        let mut last_frame_at = None;
        let mut last_report_at = Instant::now();
        while !self.stopping() && !stop() {
            wait_until(next, self.config.spin_margin);
            let now = Instant::now();
            let late = now.saturating_duration_since(next);
            self.stats.record(late.as_nanos() as u64);
            if late >= period {
                self.stats.overrun();
                next = now + period;
            } else {
                next += period;
            }
            self.tick_realtime(now, &mut last_frame_at, &mut last_report_at);
            if self.episode_over() {
                self.finish_episode();
                return true;
            }
        }
        self.stop_robot();
        false
    }

    /// Runs in the configured clock mode until shutdown.
    pub fn run(&mut self) -> Result<(), RuntimeError> {
        match self.config.clock {
            ClockMode::Realtime => {
                self.run_realtime_inner(|| false);
                tracing::info!(robot = self.robot.0, stats = %self.stats.summary(), "realtime loop stopped");
                Ok(())
            }
            ClockMode::Lockstep => loop {
                if matches!(
                    self.step_lockstep()?,
                    StepOutcome::Shutdown | StepOutcome::EpisodeOver
                ) {
                    return Ok(());
                }
            },
        }
    }
}

impl<S: Service> Drop for AgentRuntime<S> {
    /// Every way out (an error, a panic, a caller that just drops the
    /// runtime) leaves the robot told to hold still.
    fn drop(&mut self) {
        if !self.holding {
            self.stop_robot();
        }
    }
}

/// Sleeps until `spin_margin` before `deadline`, then spins to it: sleep
/// wake-up latency on a shared VM is far above the 200 µs jitter goal.
pub fn wait_until(deadline: Instant, spin_margin: Duration) {
    let now = Instant::now();
    if deadline > now + spin_margin {
        std::thread::sleep(deadline - now - spin_margin);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}
