//! The simulator as a HAL provider: world step + [`HalKit`]. The kit does
//! the protocol every provider shares (the brief latched and re-sent,
//! frames and status out, motor commands in, the deadman and the operator
//! stop); this file adds only what a simulator has and a relay does not:
//! the lockstep tick barrier of docs/architecture.md (wait for every robot's
//! command of the tick, or its stall), or ticking on the wall clock in
//! realtime mode. Every command passes the kit's safety filter before the
//! world sees it: expired commands and the operator stop ramp robots down.

use crate::error::SimError;
use crate::metrics::EpisodeMetrics;
use crate::stepper::Stepper;
use crate::world::World;
use iceoryx2::prelude::Service;
use shared_types::MotorCommand;
use shared_types::bus::RunId;
use shared_types::deadman::Guard;
use shared_types::hal::{HalKit, hold_still};
use shared_types::physical::FRAME_DT_S;
use shared_types::validate::Validate;
use std::sync::atomic::{AtomicBool, Ordering};

/// How often a lockstep server repeats the brief and the frames of tick 0
/// while robots and the coordinator join.
const JOIN_REPEAT: Duration = Duration::from_millis(2);

use std::time::{Duration, Instant};

pub use shared_types::ClockMode;

/// How long a robot that has not spoken yet is waited for (process start-up).
const JOIN_TIMEOUT: Duration = Duration::from_secs(60);

/// Server knobs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServerConfig {
    /// Clock mode.
    pub clock: ClockMode,
    /// Realtime speed-up factor.
    pub speedup: f32,
    /// A robot silent this long (wall) in lockstep is held still and counted.
    pub stall_timeout: Duration,
    /// Time the server stays up after the final status, so subscribers read it.
    pub grace: Duration,
}

/// Lockstep: how long a robot that sends nothing at all is waited for
/// before the tick steps without it (held still). Live agents send a
/// keepalive every 100 ms while they wait for their command, so this is 20
/// missed keepalives: a dead agent costs its team 2 s, not 10.
pub const DEFAULT_STALL_TIMEOUT: Duration = Duration::from_secs(2);

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            clock: ClockMode::Lockstep,
            speedup: 1.0,
            stall_timeout: DEFAULT_STALL_TIMEOUT,
            grace: Duration::from_millis(500),
        }
    }
}

/// Counters of the bus side.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ServerStats {
    /// Ticks on which at least one robot stalled past the timeout.
    pub stalls: u64,
    /// Commands dropped for naming an older tick.
    pub stale_commands: u64,
    /// Commands dropped for naming a future tick or failing validation on receipt.
    pub rejected_commands: u64,
    /// Publish or wake failures (logged, never fatal).
    pub send_errors: u64,
    /// Ticks simulated with the operator stop engaged.
    pub estop_ticks: u64,
    /// Operator-stop messages dropped by `validate()` (the kit's count).
    pub rejected_estops: u64,
}

/// The simulator as a HAL server on one run's bus; `W` is what it steps
/// (the physics world, or a recording played back).
pub struct SimServer<S: Service, W: Stepper = World> {
    world: W,
    kit: HalKit<S>,
    cfg: ServerConfig,
    commands: Vec<MotorCommand>,
    /// What the world is given this tick: `commands` after the deadman and
    /// the operator stop (presized, so the tick allocates nothing).
    applied: Vec<MotorCommand>,
    have: Vec<bool>,
    absent: Vec<bool>,
    /// Last time anything (a keepalive included) came from a robot; `None`
    /// until it first spoke.
    last_heard: Vec<Option<Instant>>,
    frames_out_at: Option<Instant>,
    stats: ServerStats,
    started: Instant,
}

impl<S: Service, W: Stepper> std::fmt::Debug for SimServer<S, W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimServer")
            .field("run", self.kit.run())
            .field("tick", &self.world.tick())
            .finish()
    }
}

/// What one [`SimServer::try_finish_tick`] call found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TickOutcome {
    /// Still waiting for commands of the current tick.
    Waiting,
    /// The tick was simulated; `done` says whether the episode is over.
    Stepped {
        /// Episode over (all goals or horizon).
        done: bool,
    },
}

impl<S: Service, W: Stepper> SimServer<S, W> {
    /// Opens the run as its HAL provider (node `sim`, every port) and
    /// publishes the world's task brief (latched, so late subscribers get it).
    pub fn new(run: &RunId, world: W, cfg: ServerConfig) -> Result<SimServer<S, W>, SimError> {
        let n = world.robot_count();
        let mut brief = world.brief();
        // The HAL provider owns the clock; everyone else reads it here.
        brief.clock = cfg.clock.tag();
        let kit = HalKit::open(run, brief)?;
        Ok(SimServer {
            commands: (0..n).map(|r| hold_still(r as u8, 0)).collect(),
            applied: (0..n).map(|r| hold_still(r as u8, 0)).collect(),
            have: vec![false; n],
            absent: vec![false; n],
            last_heard: vec![None; n],
            world,
            kit,
            cfg,
            frames_out_at: None,
            stats: ServerStats::default(),
            started: Instant::now(),
        })
    }

    /// The world it steps.
    pub fn world(&self) -> &W {
        &self.world
    }

    /// Bus counters.
    pub fn stats(&self) -> ServerStats {
        ServerStats {
            rejected_estops: self.kit.stats().rejected_estops,
            ..self.stats
        }
    }

    /// The deadman and operator-stop state.
    pub fn guard(&self) -> &Guard {
        self.kit.guard()
    }

    /// The HAL kit underneath (its counters, the brief as published).
    pub fn kit(&self) -> &HalKit<S> {
        &self.kit
    }

    /// The run this server belongs to.
    pub fn run_id(&self) -> &RunId {
        self.kit.run()
    }

    /// Publishes the brief again. iceoryx2 hands its history to a late
    /// subscriber only when the publisher next sends, so the server repeats
    /// the brief at tick 0, every 100 ticks, while it waits for robots
    /// (lockstep), and every [`shared_types::hal::BRIEF_PERIOD`] of wall time (realtime, where
    /// 100 ticks are 10 s at speed-up 1 and 40 s at 0.25).
    pub fn republish_brief(&mut self) {
        if let Err(e) = self.kit.republish_brief() {
            self.send_error(&e);
        }
    }

    /// Lockstep phase 1: publishes `SensorFrame{tick=t}` to every robot and
    /// wakes each. Idempotent within a tick.
    pub fn begin_tick(&mut self) {
        if self.frames_out_at.is_some() {
            return;
        }
        if self.world.tick().is_multiple_of(100)
            || (self.cfg.clock == ClockMode::Realtime && self.kit.brief_due())
        {
            self.republish_brief();
        }
        for r in 0..self.have.len() {
            self.publish_frame(r);
        }
        self.have.iter_mut().for_each(|h| *h = false);
        self.frames_out_at = Some(Instant::now());
    }

    /// Publishes the current frame again to robots whose command for this
    /// tick has not arrived.
    fn resend_frames_to_silent(&mut self) {
        for r in 0..self.have.len() {
            if !self.have[r] {
                self.publish_frame(r);
            }
        }
    }

    /// Robot `r`'s current frame through the kit (safety flags added, its
    /// agent woken); a failure is counted, never fatal.
    fn publish_frame(&mut self, r: usize) {
        if let Err(e) = self.kit.publish_frame(&self.world.frames()[r]) {
            self.send_error(&e);
        }
    }

    fn send_error(&mut self, e: &dyn std::fmt::Display) {
        self.stats.send_errors += 1;
        if self.stats.send_errors <= 10 {
            tracing::warn!("{e}");
        }
    }

    /// Reads waiting motor commands: keeps those for the current tick (or,
    /// in realtime, the newest), drops older ticks and invalid ones.
    fn drain_commands(&mut self, realtime: bool) {
        let t = self.world.tick();
        let limits = self.world.limits();
        for r in 0..self.have.len() {
            let mut stale = 0;
            let mut rejected = 0;
            let mut got: Option<MotorCommand> = None;
            let mut heard = false;
            let res = self.kit.drain_motor(r, |c| {
                heard = true;
                if c.flags & shared_types::motor_flags::KEEPALIVE != 0 && !realtime {
                    // alive, still waiting for its planner: not a command
                    // for this tick (in realtime it is what it says: a stop)
                } else if c.header.tick < t && !realtime {
                    stale += 1;
                } else if c.header.tick > t && !realtime {
                    rejected += 1;
                } else {
                    // Invalid content is passed on: the world counts it,
                    // holds the robot still and answers InvalidRequest.
                    got = Some(*c);
                }
            });
            if let Err(e) = res {
                self.send_error(&e);
            }
            if heard {
                // Anything, a keepalive included, proves the robot is alive.
                self.last_heard[r] = Some(Instant::now());
            }
            self.stats.stale_commands += stale;
            self.stats.rejected_commands += rejected;
            if let Some(c) = got {
                if c.validate(&limits).is_err() {
                    tracing::debug!(robot = r, "received an invalid motor command");
                }
                self.commands[r] = c;
                self.kit.received(r, t);
                self.have[r] = true;
                self.absent[r] = false;
            }
        }
    }

    /// Lockstep phase 2, non-blocking: collects commands; once every robot
    /// answered (or the stall timeout passed) applies them, steps, checks
    /// goals, publishes `EpisodeStatus{tick=t}` and wakes the coordinator.
    pub fn try_finish_tick(&mut self) -> TickOutcome {
        self.begin_tick();
        self.drain_commands(false);
        let all = self.have.iter().zip(&self.absent).all(|(h, a)| *h || *a);
        let out_at = self.frames_out_at.unwrap_or_else(Instant::now);
        // Silent = nothing at all heard since the frames went out for the
        // stall timeout. A robot that keeps sending keepalives while its
        // planner thinks is waited for, however long that takes.
        // A robot that never spoke is still starting: it gets JOIN_TIMEOUT.
        let any_alive_missing = (0..self.have.len()).any(|r| {
            !self.have[r]
                && !self.absent[r]
                && match self.last_heard[r] {
                    Some(t) => t.max(out_at).elapsed() < self.cfg.stall_timeout,
                    None => out_at.elapsed() < JOIN_TIMEOUT.max(self.cfg.stall_timeout),
                }
        });
        if !all && any_alive_missing {
            return TickOutcome::Waiting;
        }
        if !all {
            self.stats.stalls += 1;
            for r in 0..self.have.len() {
                if !self.have[r] && !self.absent[r] {
                    tracing::warn!(
                        robot = r,
                        tick = self.world.tick(),
                        "robot silent for {:?}: held still until it speaks again",
                        self.cfg.stall_timeout
                    );
                    self.absent[r] = true;
                }
            }
        }
        self.finish_tick()
    }

    fn finish_tick(&mut self) -> TickOutcome {
        if let Err(e) = self.kit.poll_estop(self.world.tick()) {
            self.send_error(&e);
        }
        let tick = self.world.tick();
        if self.kit.estop() {
            self.stats.estop_ticks += 1;
        }
        for r in 0..self.commands.len() {
            if !self.have[r] {
                // hold still: an unknown-robot command would count as invalid,
                // so send an explicit stop for this robot.
                self.commands[r] = hold_still(r as u8, tick);
            }
            // The safety layer comes first: an expired command or an engaged
            // operator stop ramps the robot down instead.
            self.applied[r] = self.commands[r];
            let pos = self.world.position(r);
            self.kit.filter(r, tick, pos, &mut self.applied[r]);
        }
        self.world.step(&self.applied);
        for r in 0..self.applied.len() {
            self.kit.moved(r, self.world.position(r));
        }
        let status = *self.world.status();
        if let Err(e) = self.kit.publish_status(&status) {
            self.send_error(&e);
        }
        self.frames_out_at = None;
        TickOutcome::Stepped {
            done: status.done == 1,
        }
    }

    /// One whole lockstep tick, blocking on `WakeSim` until every robot's
    /// command for this tick arrived (or stalls). `Ok(None)` on shutdown.
    pub fn tick_once(&mut self, shutdown: &AtomicBool) -> Result<Option<bool>, SimError> {
        self.begin_tick();
        loop {
            if let TickOutcome::Stepped { done } = self.try_finish_tick() {
                return Ok(Some(done));
            }
            if shutdown.load(Ordering::Relaxed) {
                return Ok(None);
            }
            // While robots are missing, repeat quickly: a joining agent needs
            // the brief and then this tick's frame before it can answer.
            // Tick 0 is when everyone joins (agents and the coordinator,
            // whose first commands end it): repeat every 2 ms there, so no
            // joiner waits on this loop's cadence; later, every 20 ms.
            let (repeat, longest_wait) = if self.world.tick() == 0 {
                (JOIN_REPEAT, JOIN_REPEAT)
            } else {
                (Duration::from_millis(20), Duration::from_millis(50))
            };
            if self.kit.since_brief() > repeat {
                self.republish_brief();
                // A robot that joined after this tick's frames went out has
                // none to answer: send the current frame again to every robot
                // still silent (agents ignore frames of ticks they handled).
                self.resend_frames_to_silent();
            }
            let waited = self.frames_out_at.map_or(Duration::ZERO, |t| t.elapsed());
            let left = self.cfg.stall_timeout.saturating_sub(waited);
            self.kit
                .wait_commands(left.min(longest_wait).max(Duration::from_micros(100)))?;
            // An operator stop is latched while the tick waits too (its
            // socket queue and the service's buffer are finite; the stop
            // itself is applied in finish_tick, so lockstep results do not
            // depend on when it was read).
            if let Err(e) = self.kit.poll_estop(self.world.tick()) {
                self.send_error(&e);
            }
        }
    }

    /// One realtime tick: newest command of each robot (robots that sent
    /// none keep their previous one, skills run once per seq), step,
    /// publish status and the new frames.
    pub fn tick_realtime(&mut self) -> bool {
        self.have.iter_mut().for_each(|h| *h = false);
        self.drain_commands(true);
        for r in 0..self.commands.len() {
            self.commands[r].header.tick = self.world.tick();
            self.have[r] = true;
        }
        let done = matches!(self.finish_tick(), TickOutcome::Stepped { done: true });
        self.begin_tick();
        self.frames_out_at = None;
        done
    }

    /// Runs the episode to the end (or shutdown), then publishes the final
    /// status once more and waits the grace period.
    pub fn serve(&mut self, shutdown: &AtomicBool) -> Result<(), SimError> {
        self.started = Instant::now();
        match self.cfg.clock {
            ClockMode::Lockstep => {
                while let Some(done) = self.tick_once(shutdown)? {
                    if done {
                        break;
                    }
                }
            }
            ClockMode::Realtime => {
                let period =
                    Duration::from_secs_f64(FRAME_DT_S as f64 / self.cfg.speedup.max(1e-3) as f64);
                self.begin_tick();
                self.frames_out_at = None;
                let mut next = Instant::now() + period;
                while !shutdown.load(Ordering::Relaxed) {
                    let now = Instant::now();
                    if now < next {
                        if self.kit.brief_due() {
                            self.republish_brief();
                        }
                        std::thread::sleep((next - now).min(Duration::from_millis(20)));
                        continue;
                    }
                    next += period;
                    if self.tick_realtime() {
                        break;
                    }
                }
            }
        }
        self.end_episode(shutdown);
        Ok(())
    }

    /// After the last tick: the final status again (a coordinator that
    /// missed it reads it now), every participant woken, then the grace
    /// period so they act on it while the ports still exist.
    pub fn end_episode(&mut self, shutdown: &AtomicBool) {
        if self.world.done() {
            let status = *self.world.status();
            let _ = self.kit.publish_status(&status);
            // Agents waiting for a frame or a command see the end now, not
            // at their next poll.
            self.kit.wake_agents();
            let end = Instant::now() + self.cfg.grace;
            while Instant::now() < end && !shutdown.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

impl<S: Service> SimServer<S, World> {
    /// [`SimServer::serve`], then the episode's metrics.
    pub fn run(&mut self, shutdown: &AtomicBool) -> Result<EpisodeMetrics, SimError> {
        self.serve(shutdown)?;
        Ok(self.metrics())
    }

    /// Metrics so far, with the bus counters.
    pub fn metrics(&self) -> EpisodeMetrics {
        let mut m = EpisodeMetrics::from_world(&self.world, self.started.elapsed().as_secs_f64());
        m.stalls = self.stats.stalls;
        m.stale_commands = self.stats.stale_commands;
        m.deadman_stops = self.kit.guard().expirations();
        m.estop_ticks = self.stats.estop_ticks;
        m
    }
}
