//! The HAL provider's side of the protocol, written once for every provider
//! (the simulator, `elhplan-bridge`, a ROS 2 or a replaying provider), so
//! each gets the brief's latch and re-send, the deadman and the operator
//! stop for free and none of them can get them subtly different.
//!
//! [`HalKit`] owns a run's HAL ports, the brief, the shared
//! [`crate::deadman::Guard`] and the operator-stop latch; a provider adds
//! only its world: the simulator steps physics between
//! [`HalKit::drain_motor`] and [`HalKit::publish_status`], a relay
//! ([`relay::HalProvider`]) forwards frames and commands to a far side.
//! The protocol itself is `shared-types/wire/protocol.md` (WIRE.md).
//! Nothing here allocates per tick.

pub mod inbox;
pub mod relay;

use crate::bus::{Bus, BusError, HAL_NODE, HalPorts, RunId};
use crate::deadman::{Guard, Planar, Verdict};
use crate::estop::{Applied, StopLatch};
use crate::physical::MOTOR_COMMAND_TTL_FRAMES;
use crate::validate::Validate;
use crate::{
    ClockMode, EpisodeStatus, Header, Limits, MotionMode, MotorCommand, OperatorStop, SensorFrame,
    TaskBrief, WireError, monotonic_ns,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{FileDescriptorBased, Service};
use std::os::fd::RawFd;
use std::time::{Duration, Instant};

/// How often a provider re-sends the brief in wall time, so a robot or
/// planner that joins late waits at most this long for it (iceoryx2 hands
/// its history to a late subscriber only when the publisher sends again).
pub const BRIEF_PERIOD: Duration = Duration::from_millis(200);

/// Why the kit refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum HalError {
    /// The bus refused a port or a send.
    #[error("bus: {0}")]
    Bus(#[from] BusError),
    /// The brief (or a message from the far side) failed validation.
    #[error("invalid {what}: {err}")]
    Invalid {
        /// Which message.
        what: &'static str,
        /// Why.
        err: WireError,
    },
    /// Waiting on the link and the agents' wake-up failed.
    #[error("wait: {0}")]
    Wait(#[from] std::io::Error),
    /// A frame for a robot the brief does not have, or an older tick.
    #[error("frame for robot {robot} at tick {tick} refused: {why}")]
    Frame {
        /// Robot named by the frame.
        robot: u8,
        /// Its tick.
        tick: u64,
        /// Why.
        why: &'static str,
    },
}

/// Every counter of a HAL provider, in one place (the simulator's lockstep
/// counters, stalls and stale commands, are its own: only it has a tick
/// barrier).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HalStats {
    /// Frames published.
    pub frames: u64,
    /// Frames refused (invalid, unknown robot, old tick; relays only).
    pub rejected_frames: u64,
    /// Valid motor commands read from agents (relays only).
    pub commands: u64,
    /// Motor commands refused by validation (relays only).
    pub rejected_commands: u64,
    /// Statuses published.
    pub statuses: u64,
    /// Steps at which the deadman or the operator stop replaced a command
    /// by a ramp down.
    pub ramp_downs: u64,
    /// Deadman expiries (a robot's command went stale).
    pub expiries: u64,
    /// Brief sends (the first included).
    pub briefs: u64,
    /// Operator-stop messages refused by validation (either path).
    pub rejected_estops: u64,
    /// Operator-stop messages that arrived on the provider's own socket.
    pub direct_estops: u64,
}

/// What one [`HalKit::wait_with`] found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Ready {
    /// The far side's descriptor is readable (or failed): read it.
    pub link: bool,
    /// An agent fired the HAL's wake-up (`sim/wake`, sent after each motor
    /// command); it was consumed, so poll the commands now.
    pub commands: bool,
}

/// One run's HAL provider core: the ports, the brief, the deadman and the
/// operator stop.
pub struct HalKit<S: Service> {
    bus: Bus<S>,
    ports: HalPorts<S>,
    brief: TaskBrief,
    limits: Limits,
    clock: ClockMode,
    brief_at: Instant,
    guard: Guard,
    latch: StopLatch,
    /// The operator stop's path that no writer limit can refuse (`None`
    /// when it could not be made: the service still carries stops).
    inbox: Option<inbox::StopInbox>,
    /// The operator whose refused release was last logged (an `estop`
    /// command re-publishes 20 times a second: one line, not forty).
    kept_logged: Option<u32>,
    stats: HalStats,
}

impl<S: Service> std::fmt::Debug for HalKit<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HalKit")
            .field("run", self.bus.run())
            .field("robots", &self.brief.robots)
            .field("estop", &self.guard.estop())
            .finish()
    }
}

impl<S: Service> HalKit<S> {
    /// Validates `brief`, joins the run as the HAL node ([`HAL_NODE`], the
    /// name agents watch), opens the HAL ports for the brief's team and
    /// publishes the brief. The clock mode is the brief's: the provider
    /// owns it, everyone else follows it.
    pub fn open(run: &RunId, brief: TaskBrief) -> Result<HalKit<S>, HalError> {
        brief
            .validate(&Limits::MAX)
            .map_err(|err| HalError::Invalid { what: "brief", err })?;
        let clock = brief
            .clock()
            .map_err(|err| HalError::Invalid { what: "brief", err })?;
        let bus = Bus::<S>::join(run, HAL_NODE)?;
        let n = brief.robots as usize;
        let ports = HalPorts::open(&bus, n)?;
        let inbox = match inbox::StopInbox::open(run) {
            Ok(i) => Some(i),
            Err(e) => {
                tracing::warn!(
                    "{e}: operator stops reach this provider only over the estop service"
                );
                None
            }
        };
        let mut kit = HalKit {
            bus,
            ports,
            limits: brief.limits(),
            brief,
            clock,
            brief_at: Instant::now(),
            guard: Guard::new(n),
            latch: StopLatch::default(),
            inbox,
            kept_logged: None,
            stats: HalStats::default(),
        };
        kit.republish_brief()?;
        Ok(kit)
    }

    /// The run served.
    pub fn run(&self) -> &RunId {
        self.bus.run()
    }

    /// The run's clock mode, from the brief.
    pub fn clock(&self) -> ClockMode {
        self.clock
    }

    /// The brief as published.
    pub fn brief(&self) -> &TaskBrief {
        &self.brief
    }

    /// The brief's limits, which frames, commands and statuses must keep.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Robots in the team.
    pub fn robots(&self) -> usize {
        self.ports.sensors.len()
    }

    /// Counters so far.
    pub fn stats(&self) -> HalStats {
        self.stats
    }

    /// The deadman and operator-stop state.
    pub fn guard(&self) -> &Guard {
        &self.guard
    }

    /// Whether the operator stop is engaged (latched).
    pub fn estop(&self) -> bool {
        self.guard.estop()
    }

    /// The operators whose stop holds.
    pub fn stop_holders(&self) -> &[u32] {
        self.latch.holders()
    }

    /// Whether [`BRIEF_PERIOD`] has passed since the brief was last sent.
    pub fn brief_due(&self) -> bool {
        self.brief_at.elapsed() >= BRIEF_PERIOD
    }

    /// Wall time since the brief was last sent.
    pub fn since_brief(&self) -> Duration {
        self.brief_at.elapsed()
    }

    /// Publishes the brief again (iceoryx2 gives history to a late
    /// subscriber only when the publisher sends again). The re-send clock
    /// restarts even when the send failed, so a broken port is not retried
    /// in a busy loop.
    pub fn republish_brief(&mut self) -> Result<(), BusError> {
        let brief = &self.brief;
        let sent = self.ports.brief.publish(|slot, seq| {
            slot.clone_from(brief);
            slot.header.seq = seq;
            slot.header.stamp_ns = monotonic_ns();
        });
        self.brief_at = Instant::now();
        sent?;
        self.stats.briefs += 1;
        Ok(())
    }

    /// Applies every operator-stop message that arrived, on the provider's
    /// own socket and on the `estop` service, to the latch (the stop holds
    /// while any operator's engagement does) and logs each change with the
    /// provider's `tick`. Returns the new state when it changed.
    pub fn poll_estop(&mut self, tick: u64) -> Result<Option<bool>, BusError> {
        let was = self.guard.estop();
        let (latch, kept_logged, mut rejected) = (&mut self.latch, &mut self.kept_logged, 0);
        let mut apply = |m: &OperatorStop| {
            let applied = latch.apply(m);
            let who = m.header.source;
            match applied {
                Applied::Kept if *kept_logged == Some(who) => return,
                Applied::Kept => *kept_logged = Some(who),
                Applied::Engaged | Applied::Released => *kept_logged = None,
                Applied::StillEngaged | Applied::Idle => {}
            }
            log_stop(tick, m, applied, latch);
        };
        if let Some(inbox) = &mut self.inbox {
            let before = inbox.rejected;
            let mut direct = 0;
            if let Err(e) = inbox.drain(|m| {
                direct += 1;
                apply(m)
            }) {
                tracing::warn!("{e}");
            }
            self.stats.direct_estops += direct;
            rejected += inbox.rejected - before;
        }
        let drained = self.ports.estop.drain(|m| match m.validate(&Limits::MAX) {
            Ok(()) => apply(m),
            Err(_) => rejected += 1,
        });
        self.stats.rejected_estops += rejected;
        let now = self.latch.engaged();
        self.guard.set_estop(now);
        drained?;
        Ok((now != was).then_some(now))
    }

    /// Publishes robot `frame.robot`'s frame with the provider's safety
    /// flags and deadman stops added (a far side may report its own), this
    /// host's seq and clock, and wakes its agent. The caller checked that
    /// the robot is in the team.
    pub fn publish_frame(&mut self, frame: &SensorFrame) -> Result<(), BusError> {
        let r = frame.robot as usize;
        let (safety, stops) = (self.guard.flags(r), self.guard.stops(r));
        let Some(port) = self.ports.sensors.get_mut(r) else {
            return Ok(());
        };
        port.publish(|slot, seq| {
            slot.clone_from(frame);
            slot.safety |= safety;
            slot.deadman_stops = slot.deadman_stops.saturating_add(stops);
            slot.header.seq = seq;
            slot.header.stamp_ns = monotonic_ns();
        })?;
        self.stats.frames += 1;
        self.ports.wake_robots[r].wake()
    }

    /// Hands every motor command waiting from robot `r`'s agent to `f`,
    /// oldest first, unfiltered: what counts as the tick's command (and
    /// what validation a provider applies) is the provider's protocol.
    pub fn drain_motor(&mut self, r: usize, f: impl FnMut(&MotorCommand)) -> Result<(), BusError> {
        match self.ports.motors.get(r) {
            Some(port) => port.drain(f).map(|_| ()),
            None => Ok(()),
        }
    }

    /// Robot `r`'s command that arrived at provider tick `tick` is fresh.
    pub fn received(&mut self, r: usize, tick: u64) {
        self.guard.received(r, tick);
    }

    /// Before the step of `tick`: replaces robot `r`'s command by a ramp
    /// down when it expired or the operator stop holds; `pos` is where the
    /// robot stands now. Each expiry is logged once and counted.
    pub fn filter(&mut self, r: usize, tick: u64, pos: Planar, cmd: &mut MotorCommand) -> Verdict {
        let verdict = self.guard.filter(r, tick, pos, cmd);
        match verdict {
            Verdict::Pass => {}
            Verdict::RampDown => self.stats.ramp_downs += 1,
            Verdict::Expired => {
                self.stats.ramp_downs += 1;
                self.stats.expiries += 1;
                tracing::warn!(
                    robot = r,
                    tick,
                    "motor command expired ({MOTOR_COMMAND_TTL_FRAMES} frames): stopping the robot"
                );
            }
        }
        verdict
    }

    /// After the step: robot `r` now stands at `pos` (its measured velocity
    /// is what a ramp down starts from).
    pub fn moved(&mut self, r: usize, pos: Planar) {
        self.guard.moved(r, pos);
    }

    /// As [`Self::moved`] when `frames` steps passed (a far side's frames
    /// can be missing): the mean velocity over them.
    pub fn moved_over(&mut self, r: usize, pos: Planar, frames: u64) {
        self.guard.moved_over(r, pos, frames);
    }

    /// Validates and publishes a status (the world's, the far side's, or
    /// [`Self::status_without_ground_truth`]) and wakes the coordinator.
    pub fn publish_status(&mut self, status: &EpisodeStatus) -> Result<(), HalError> {
        status
            .validate(&self.limits)
            .map_err(|err| HalError::Invalid {
                what: "status",
                err,
            })?;
        self.ports.status.publish(|slot, seq| {
            *slot = *status;
            slot.header.seq = seq;
            slot.header.stamp_ns = monotonic_ns();
        })?;
        self.stats.statuses += 1;
        self.ports.wake_coordinator.wake()?;
        Ok(())
    }

    /// The status protocol.md prescribes for a provider without ground
    /// truth: nothing satisfied of nothing, done at the horizon.
    pub fn status_without_ground_truth(&self, tick: u64) -> EpisodeStatus {
        EpisodeStatus {
            header: Header::new(u32::MAX, 0, tick),
            horizon: self.brief.horizon,
            satisfied: 0,
            total: 0,
            done: u8::from(tick >= u64::from(self.brief.horizon)),
            robots: self.brief.robots,
            finished_tick: u32::MAX,
            ..EpisodeStatus::default()
        }
    }

    /// Wakes every agent (at the end, so those waiting for a frame or a
    /// command see the final status now, not at their next poll).
    pub fn wake_agents(&self) {
        for w in &self.ports.wake_robots {
            let _ = w.wake();
        }
    }

    /// Waits up to `timeout` for an agent's wake-up (sent after each motor
    /// command). `true` when one came.
    pub fn wait_commands(&self, timeout: Duration) -> Result<bool, BusError> {
        self.ports.wake_me.wait(timeout)
    }
}

impl<S: Service> HalKit<S>
where
    Listener<S>: FileDescriptorBased,
{
    /// Waits up to `timeout` for either side: input on a far side's
    /// `link_fd` or an agent's wake-up, in one `ppoll`, so a command is
    /// forwarded the moment it is out instead of at the next turn of a
    /// polling loop. The wake-up is consumed here (before the caller drains
    /// the motor services, so a command sent after the drain wakes the next
    /// wait); `timeout` bounds how late the caller's periodic duties (the
    /// brief, the operator stop, heartbeats) run.
    pub fn wait_with(&self, link_fd: RawFd, timeout: Duration) -> Result<Ready, HalError> {
        use crate::rt::{poll_readable, readable};
        let wake = &self.ports.wake_me;
        let mut fds = [readable(link_fd), readable(wake.raw_fd())];
        poll_readable(&mut fds, timeout)?;
        // Consumed on every wait, ready or not: a notification that raced a
        // consume can leave the event marked pending with its socket empty,
        // and only a consume clears that (then the next one wakes the poll).
        let woken = wake.try_consume()?;
        Ok(Ready {
            link: fds[0].revents != 0,
            commands: woken || fds[1].revents != 0,
        })
    }
}

/// Logs what one operator-stop message did to the latch.
fn log_stop(tick: u64, m: &OperatorStop, applied: Applied, latch: &StopLatch) {
    let (operator, holders) = (m.header.source, latch.holders().len());
    match applied {
        Applied::Engaged => {
            tracing::warn!(tick, operator, reason = %m.reason(), "operator stop engaged: all robots stop")
        }
        Applied::Released => {
            tracing::info!(tick, operator, reason = %m.reason(), "operator stop released: robots may move")
        }
        Applied::Kept => tracing::warn!(
            tick,
            operator,
            holders,
            sticky = latch.sticky(),
            "operator stop release by an operator who does not hold it alone: the stop holds for \
             the others (`elhplan estop --resume --all` lifts every one)"
        ),
        Applied::StillEngaged | Applied::Idle => {}
    }
}

/// The stop command a provider applies for robot `robot` at `tick` when
/// its agent sent nothing for it (before it first spoke, or silent): a
/// valid command, so the world does not count it as invalid.
pub fn hold_still(robot: u8, tick: u64) -> MotorCommand {
    MotorCommand {
        header: Header::new(u32::MAX, 0, tick),
        robot,
        mode: MotionMode::Stop.tag(),
        ..MotorCommand::default()
    }
}

#[cfg(test)]
mod tests;
