//! The bridge kit: one run's HAL provider side, for anything that is not
//! the simulator (a hardware bridge, a relay to a remote controller).
//!
//! It follows `shared-types/wire/protocol.md` the way `sim::server` does:
//! the brief is published first and re-sent every [`BRIEF_PERIOD`], frames
//! must have increasing ticks, motor commands are validated and passed
//! through the shared [`shared_types::deadman`] on the far side's frame
//! clock, and the operator stop is latched. Nothing here allocates per tick.

use crate::transport::{poll_readable, readable};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{FileDescriptorBased, Service};
use shared_types::bus::{Bus, BusError, HAL_NODE, HalPorts, RunId};
use shared_types::deadman::{Guard, Verdict};
use shared_types::validate::Validate;
use shared_types::{
    ClockMode, EpisodeStatus, Limits, MotionMode, MotorCommand, SensorFrame, TaskBrief, WireError,
    monotonic_ns,
};
use std::os::fd::RawFd;
use std::time::{Duration, Instant};

/// How often the brief is re-sent, wall time (the realtime sim's period).
pub const BRIEF_PERIOD: Duration = Duration::from_millis(200);

/// Why the kit refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum KitError {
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

/// Counters a bridge reports (and a test checks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KitStats {
    /// Frames published.
    pub frames: u64,
    /// Frames refused (invalid, unknown robot, old tick).
    pub rejected_frames: u64,
    /// Valid motor commands read from agents.
    pub commands: u64,
    /// Motor commands refused by validation.
    pub rejected_commands: u64,
    /// Statuses published.
    pub statuses: u64,
    /// Commands the deadman replaced by a ramp down (bridge side).
    pub ramp_downs: u64,
    /// Deadman expiries (bridge side).
    pub expiries: u64,
    /// Brief re-sends.
    pub briefs: u64,
}

/// What one [`HalProvider::wait`] found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Ready {
    /// The link's descriptor is readable (or failed): read the link.
    pub link: bool,
    /// An agent fired the HAL's wake-up (`sim/wake`, sent after each motor
    /// command); it was consumed, so poll the commands now.
    pub commands: bool,
}

/// One run's HAL provider: the ports, the brief, the deadman.
pub struct HalProvider<S: Service> {
    _bus: Bus<S>,
    ports: HalPorts<S>,
    brief: TaskBrief,
    limits: Limits,
    clock: ClockMode,
    brief_at: Instant,
    guard: Guard,
    /// Per robot: newest valid command, tick of the last frame published.
    latest: Vec<MotorCommand>,
    tick: Vec<Option<u64>>,
    stats: KitStats,
}

impl<S: Service> HalProvider<S> {
    /// Validates `brief`, joins the run as the HAL node ([`HAL_NODE`], the
    /// name agents watch, as the simulator's), opens the HAL ports for the
    /// brief's team and publishes the brief. The clock mode is the brief's:
    /// the provider owns it, everyone else follows it.
    pub fn open(run: &RunId, brief: TaskBrief) -> Result<HalProvider<S>, KitError> {
        brief
            .validate(&Limits::MAX)
            .map_err(|err| KitError::Invalid { what: "brief", err })?;
        let clock = brief
            .clock()
            .map_err(|err| KitError::Invalid { what: "brief", err })?;
        let bus = Bus::<S>::join(run, HAL_NODE)?;
        let n = brief.robots as usize;
        let ports = HalPorts::open(&bus, n)?;
        let mut kit = HalProvider {
            _bus: bus,
            ports,
            limits: brief.limits(),
            brief,
            clock,
            brief_at: Instant::now(),
            guard: Guard::new(n),
            latest: (0..n).map(|r| hold_still(r as u8)).collect(),
            tick: vec![None; n],
            stats: KitStats::default(),
        };
        kit.republish_brief()?;
        Ok(kit)
    }

    /// The run's clock mode, from the brief.
    pub fn clock(&self) -> ClockMode {
        self.clock
    }

    /// The brief as published.
    pub fn brief(&self) -> &TaskBrief {
        &self.brief
    }

    /// Counters so far.
    pub fn stats(&self) -> KitStats {
        self.stats
    }

    /// Whether the operator stop is engaged (latched).
    pub fn estop(&self) -> bool {
        self.guard.estop()
    }

    /// Publishes the brief again (iceoryx2 gives history to a late
    /// subscriber only when the publisher sends again).
    pub fn republish_brief(&mut self) -> Result<(), KitError> {
        let brief = &self.brief;
        self.ports.brief.publish(|slot, seq| {
            slot.clone_from(brief);
            slot.header.seq = seq;
            slot.header.stamp_ns = monotonic_ns();
        })?;
        self.brief_at = Instant::now();
        self.stats.briefs += 1;
        Ok(())
    }

    /// Periodic duties: re-sends the brief when due and latches the newest
    /// valid operator stop. Returns the stop's state when it changed.
    pub fn maintain(&mut self) -> Result<Option<bool>, KitError> {
        if self.brief_at.elapsed() >= BRIEF_PERIOD {
            self.republish_brief()?;
        }
        let mut newest = None;
        self.ports.estop.drain(|m| {
            if m.validate(&Limits::MAX).is_ok() {
                newest = Some(m.is_engaged());
            }
        })?;
        match newest {
            Some(e) if e != self.guard.estop() => {
                self.guard.set_estop(e);
                Ok(Some(e))
            }
            _ => Ok(None),
        }
    }

    /// Publishes the far side's frame of one robot (validated, tick strictly
    /// increasing, restamped with this host's seq and clock, the deadman's
    /// flags added) and wakes its agent. Returns the command to send the
    /// robot instead of its own when the bridge-side deadman or the
    /// operator stop ramps it down.
    pub fn publish_frame(&mut self, frame: &SensorFrame) -> Result<Option<MotorCommand>, KitError> {
        let r = frame.robot as usize;
        let refuse = |why| KitError::Frame {
            robot: frame.robot,
            tick: frame.header.tick,
            why,
        };
        let Some(last) = self.tick.get(r).copied() else {
            self.stats.rejected_frames += 1;
            return Err(refuse("no such robot in the brief"));
        };
        if let Err(err) = frame.validate(&self.limits) {
            self.stats.rejected_frames += 1;
            return Err(KitError::Invalid { what: "frame", err });
        }
        if last.is_some_and(|t| frame.header.tick <= t) {
            self.stats.rejected_frames += 1;
            return Err(refuse("tick not newer than the last frame's"));
        }
        let tick = frame.header.tick;
        let pos = [frame.pose.x, frame.pose.y];
        if let Some(last) = last {
            // frames can be missing (a lost datagram, a blackout): the
            // deadman's velocity is the mean over the ticks that passed
            self.guard.moved_over(r, pos, tick - last);
        }
        let mut cmd = self.latest[r];
        let verdict = self.guard.filter(r, tick, pos, &mut cmd);
        if verdict == Verdict::Expired {
            self.stats.expiries += 1;
            tracing::warn!(
                robot = r,
                tick,
                "motor command expired: the bridge ramps the robot down"
            );
        }
        let safety = self.guard.flags(r);
        self.ports.sensors[r].publish(|slot, seq| {
            slot.clone_from(frame);
            slot.safety |= safety;
            slot.header.seq = seq;
            slot.header.stamp_ns = monotonic_ns();
        })?;
        self.ports.wake_robots[r].wake()?;
        self.tick[r] = Some(tick);
        self.stats.frames += 1;
        if verdict == Verdict::Pass {
            return Ok(None);
        }
        self.stats.ramp_downs += 1;
        cmd.header.tick = tick;
        Ok(Some(cmd))
    }

    /// Publishes a status (the far side's, or [`Self::status_without_ground_truth`])
    /// and wakes the coordinator.
    pub fn publish_status(&mut self, status: &EpisodeStatus) -> Result<(), KitError> {
        status
            .validate(&self.limits)
            .map_err(|err| KitError::Invalid {
                what: "status",
                err,
            })?;
        self.ports.status.publish(|slot, seq| {
            *slot = *status;
            slot.header.seq = seq;
            slot.header.stamp_ns = monotonic_ns();
        })?;
        self.ports.wake_coordinator.wake()?;
        self.stats.statuses += 1;
        Ok(())
    }

    /// The status protocol.md prescribes for a provider without ground
    /// truth: nothing satisfied of nothing, done at the horizon.
    pub fn status_without_ground_truth(&self, tick: u64) -> EpisodeStatus {
        EpisodeStatus {
            header: shared_types::Header::new(u32::MAX, 0, tick),
            horizon: self.brief.horizon,
            satisfied: 0,
            total: 0,
            done: u8::from(tick >= u64::from(self.brief.horizon)),
            robots: self.brief.robots,
            finished_tick: u32::MAX,
            ..EpisodeStatus::default()
        }
    }

    /// Reads every robot's new motor commands; each valid one becomes the
    /// robot's newest (fresh for the deadman) and is handed to `forward`
    /// unless the operator stop holds. Invalid ones are counted and dropped.
    pub fn poll_commands(
        &mut self,
        mut forward: impl FnMut(usize, &MotorCommand),
    ) -> Result<(), KitError> {
        let estop = self.guard.estop();
        for r in 0..self.ports.motors.len() {
            let (limits, mut got, mut bad) = (self.limits, None, 0);
            self.ports.motors[r].drain(|c| match c.validate(&limits) {
                Ok(()) if c.robot as usize == r => got = Some(*c),
                _ => bad += 1,
            })?;
            self.stats.rejected_commands += bad;
            if let Some(c) = got {
                self.stats.commands += 1;
                self.latest[r] = c;
                self.guard.received(r, self.tick[r].unwrap_or(0));
                if !estop {
                    forward(r, &c);
                }
            }
        }
        Ok(())
    }
}

impl<S: Service> HalProvider<S>
where
    Listener<S>: FileDescriptorBased,
{
    /// Waits up to `timeout` for either side: input on the far side's
    /// `link_fd` or an agent's wake-up (every agent fires the HAL's
    /// `sim/wake` event after a motor command), in one `ppoll`, so a
    /// command is forwarded the moment it is out instead of at the next
    /// turn of a polling loop. The wake-up is consumed here (before the
    /// caller drains the motor services, so a command sent after the drain
    /// wakes the next wait); `timeout` bounds how late the caller's periodic
    /// duties (heartbeats, the brief, the operator stop) run.
    pub fn wait(&self, link_fd: RawFd, timeout: Duration) -> Result<Ready, KitError> {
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

/// The stop command a robot gets before its agent said anything.
fn hold_still(robot: u8) -> MotorCommand {
    MotorCommand {
        header: shared_types::Header::new(u32::MAX, 0, 0),
        robot,
        mode: MotionMode::Stop.tag(),
        ..MotorCommand::default()
    }
}
