//! One lockstep iteration, in two halves: the report half (frame in,
//! executor stepped, report out) and the motor half (wait for a command if
//! idle, motor command out, sim woken). A process runs both back to back
//! ([`AgentRuntime::step_lockstep`]); a driver that steps the sim and every
//! agent on one thread runs every robot's report half before any motor half,
//! since the coordinator handles a tick only once it holds every report.

use super::{AgentRuntime, KEEPALIVE, RuntimeError, StepOutcome};
use iceoryx2::prelude::*;
use shared_types::MotorCommand;
use std::time::Instant;

/// What the report half of a lockstep iteration leaves for the motor half.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LockstepHalf {
    /// The iteration is over (shutdown, no frame, episode over, a dropped
    /// frame answered with a stop): nothing is left to send.
    Done(StepOutcome),
    /// The report of `tick` is out; the motor command is still to send.
    Motor {
        /// The tick handled.
        tick: u64,
        /// The executor's command for it (replaced after a wait).
        motor: MotorCommand,
        /// The robot has no action: wait for a newer command first.
        waits: bool,
    },
}

impl<S: Service> AgentRuntime<S> {
    /// Tells the sim the robot is alive while it waits (a KEEPALIVE-flagged
    /// stop for `tick`, never taken as the tick's command); `wake` wakes it.
    fn send_keepalive(&mut self, tick: u64, wake: bool) {
        let mut alive = self.agent.stop_command(tick);
        alive.flags |= shared_types::motor_flags::KEEPALIVE;
        self.send_motor(&alive, wake);
    }

    /// Holds frame `tick` until the coordinator has handled the tick before
    /// it (its `TICK_DONE` mark), as TDW-MAT's frames wait for the planner:
    /// what a reasoner call decides lands at the next tick whatever its
    /// latency or the host's load. Meanwhile the sim is told the robot is
    /// alive (keepalive-flagged stops), and a coordinator that restarted
    /// gets the last tick's report again (then the full state it asks for);
    /// nothing else is re-sent, so the number of waits changes nothing.
    /// `Some` ends the iteration (shutdown, episode over).
    fn wait_for_tick_mark(&mut self, tick: u64) -> Option<StepOutcome> {
        if tick == 0 {
            return None;
        }
        self.poll_actions();
        let (t0, mut keepalive_at) = (Instant::now(), Instant::now());
        while !self.agent.coordinator_done(tick) {
            if t0.elapsed() > self.config.command_wait_timeout {
                self.counters.command_wait_timeouts += 1;
                break;
            }
            if self.stopping() {
                self.stop_robot();
                return Some(StepOutcome::Shutdown);
            }
            if self.episode_over() {
                self.finish_episode();
                return Some(StepOutcome::EpisodeOver);
            }
            if keepalive_at.elapsed() >= KEEPALIVE {
                keepalive_at = Instant::now();
                self.send_keepalive(tick, true);
            }
            // A restarted coordinator hears of this robot only when it
            // reports (then it asks for the full state, which goes out too).
            if (self.agent.take_coordinator_restart() || self.agent.full_state_pending())
                && let Some(last) = self.last_tick
            {
                self.send_report(last);
            }
            if self.ports.wake_me.wait(self.config.poll).is_err() {
                self.counters.receive_errors += 1;
            }
            self.poll_actions();
            self.counters.tick_mark_waits += 1;
        }
        None
    }

    /// One lockstep iteration: waits (one poll interval at most) for the next
    /// frame, steps, reports, waits for a command if idle, sends the motor
    /// command for that tick and wakes the sim.
    pub fn step_lockstep(&mut self) -> Result<StepOutcome, RuntimeError> {
        match self.lockstep_report()? {
            LockstepHalf::Done(outcome) => Ok(outcome),
            half => self.lockstep_motor(half),
        }
    }

    /// The report half: the frame (waiting one poll interval at most), the
    /// executor stepped, this tick's report published. A robot with nothing
    /// to run wakes the coordinator and sends a keepalive hold-still.
    pub fn lockstep_report(&mut self) -> Result<LockstepHalf, RuntimeError> {
        if self.stopping() {
            self.stop_robot();
            return Ok(LockstepHalf::Done(StepOutcome::Shutdown));
        }
        if !self.poll_frame() {
            if self.ports.wake_me.wait(self.config.poll).is_err() {
                self.counters.receive_errors += 1;
            }
            if !self.poll_frame() {
                if self.episode_over() {
                    self.finish_episode();
                    return Ok(LockstepHalf::Done(StepOutcome::EpisodeOver));
                }
                return Ok(LockstepHalf::Done(StepOutcome::NoFrame));
            }
        }
        let tick = self.frame.header.tick;
        if let Some(outcome) = self.wait_for_tick_mark(tick) {
            return Ok(LockstepHalf::Done(outcome));
        }
        self.last_tick = Some(tick);
        self.poll_actions();
        if self.agent.ingest(&self.frame).is_err() {
            // Dropped: keep the sim from stalling on us, hold still.
            let stop = self.agent.stop_command(tick);
            self.send_report(tick);
            self.send_motor(&stop, true);
            return Ok(LockstepHalf::Done(StepOutcome::Dropped { tick }));
        }
        let motor = self.drive(tick);
        let waits = self.agent.needs_command();
        self.publish_report(tick, waits || self.config.wake_on_every_report);
        if waits {
            // A hold-still (keepalive-flagged: not this tick's command) goes
            // out before the wait; the report was just sent.
            self.send_keepalive(tick, false);
        }
        Ok(LockstepHalf::Motor { tick, motor, waits })
    }

    /// The motor half: waits for a newer command when the report half says
    /// so, then sends this tick's motor command and wakes the sim.
    pub fn lockstep_motor(&mut self, half: LockstepHalf) -> Result<StepOutcome, RuntimeError> {
        let (tick, mut motor, waits) = match half {
            LockstepHalf::Done(outcome) => return Ok(outcome),
            LockstepHalf::Motor { tick, motor, waits } => (tick, motor, waits),
        };
        if waits {
            let t0 = Instant::now();
            let mut keepalive_at = Instant::now();
            loop {
                // While the planner thinks: tell the sim we are alive (a
                // KEEPALIVE-flagged stop, never taken as the tick's command)
                // and repeat the report, so a late coordinator still gets it.
                if keepalive_at.elapsed() >= KEEPALIVE {
                    keepalive_at = Instant::now();
                    self.send_keepalive(tick, true);
                    self.send_report(tick);
                }
                if self.stopping() {
                    self.stop_robot();
                    return Ok(StepOutcome::Shutdown);
                }
                // A command alone is not enough: every command of this tick
                // must be in (the mark for the next tick), or the robot would
                // start on the first of two, by timing.
                self.poll_actions();
                if !self.agent.needs_command() && self.agent.coordinator_done(tick + 1) {
                    motor = self.drive(tick);
                    break;
                }
                if self.episode_over() {
                    self.finish_episode();
                    return Ok(StepOutcome::EpisodeOver);
                }
                if t0.elapsed() > self.config.command_wait_timeout {
                    self.counters.command_wait_timeouts += 1;
                    break;
                }
                if self.ports.wake_me.wait(self.config.poll).is_err() {
                    self.counters.receive_errors += 1;
                }
            }
        }
        self.send_motor(&motor, true);
        Ok(StepOutcome::Stepped { tick })
    }
}
