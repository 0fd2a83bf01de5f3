//! A HAL provider whose world is somewhere else (a hardware bridge, a relay
//! to a remote controller, a ROS 2 graph): frames arrive from the far side
//! with its own ticks, motor commands go out to it. On [`HalKit`], so the
//! deadman runs on the far side's frame clock and the operator stop is the
//! same latch the simulator obeys.

use super::{HalError, HalKit, HalStats, Ready, hold_still};
use crate::bus::RunId;
use crate::deadman::Verdict;
use crate::validate::Validate;
use crate::{ClockMode, EpisodeStatus, MotorCommand, SensorFrame, TaskBrief};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{FileDescriptorBased, Service};
use std::os::fd::RawFd;
use std::time::Duration;

/// One run's relaying HAL provider: the kit plus, per robot, the newest
/// valid command and the tick of the last frame published.
pub struct HalProvider<S: Service> {
    kit: HalKit<S>,
    latest: Vec<MotorCommand>,
    tick: Vec<Option<u64>>,
}

impl<S: Service> std::fmt::Debug for HalProvider<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HalProvider")
            .field("kit", &self.kit)
            .finish()
    }
}

impl<S: Service> HalProvider<S> {
    /// Opens the run as its HAL provider ([`HalKit::open`]).
    pub fn open(run: &RunId, brief: TaskBrief) -> Result<HalProvider<S>, HalError> {
        let kit = HalKit::open(run, brief)?;
        let n = kit.robots();
        Ok(HalProvider {
            kit,
            latest: (0..n).map(|r| hold_still(r as u8, 0)).collect(),
            tick: vec![None; n],
        })
    }

    /// The kit underneath (brief, guard, ports' counters).
    pub fn kit(&self) -> &HalKit<S> {
        &self.kit
    }

    /// The run's clock mode, from the brief.
    pub fn clock(&self) -> ClockMode {
        self.kit.clock()
    }

    /// The brief as published.
    pub fn brief(&self) -> &TaskBrief {
        self.kit.brief()
    }

    /// Counters so far.
    pub fn stats(&self) -> HalStats {
        self.kit.stats()
    }

    /// Whether the operator stop is engaged (latched).
    pub fn estop(&self) -> bool {
        self.kit.estop()
    }

    /// Publishes the brief again now.
    pub fn republish_brief(&mut self) -> Result<(), HalError> {
        Ok(self.kit.republish_brief()?)
    }

    /// Periodic duties: re-sends the brief when due and latches the newest
    /// valid operator stop. Returns the stop's state when it changed.
    pub fn maintain(&mut self) -> Result<Option<bool>, HalError> {
        if self.kit.brief_due() {
            self.kit.republish_brief()?;
        }
        let tick = self.tick.iter().flatten().copied().max().unwrap_or(0);
        Ok(self.kit.poll_estop(tick)?)
    }

    /// Publishes the far side's frame of one robot (validated, tick strictly
    /// increasing, restamped with this host's seq and clock, the deadman's
    /// flags added) and wakes its agent. Returns the command to send the
    /// robot instead of its own when the provider-side deadman or the
    /// operator stop ramps it down.
    pub fn publish_frame(&mut self, frame: &SensorFrame) -> Result<Option<MotorCommand>, HalError> {
        let r = frame.robot as usize;
        let refuse = |why| HalError::Frame {
            robot: frame.robot,
            tick: frame.header.tick,
            why,
        };
        let Some(last) = self.tick.get(r).copied() else {
            self.kit.stats.rejected_frames += 1;
            return Err(refuse("no such robot in the brief"));
        };
        if let Err(err) = frame.validate(self.kit.limits()) {
            self.kit.stats.rejected_frames += 1;
            return Err(HalError::Invalid { what: "frame", err });
        }
        if last.is_some_and(|t| frame.header.tick <= t) {
            self.kit.stats.rejected_frames += 1;
            return Err(refuse("tick not newer than the last frame's"));
        }
        let tick = frame.header.tick;
        let pos = [frame.pose.x, frame.pose.y];
        if let Some(last) = last {
            // frames can be missing (a lost datagram, a blackout): the
            // deadman's velocity is the mean over the ticks that passed
            self.kit.moved_over(r, pos, tick - last);
        }
        let mut cmd = self.latest[r];
        let verdict = self.kit.filter(r, tick, pos, &mut cmd);
        self.kit.publish_frame(frame)?;
        self.tick[r] = Some(tick);
        if verdict == Verdict::Pass {
            return Ok(None);
        }
        cmd.header.tick = tick;
        Ok(Some(cmd))
    }

    /// Publishes a status (the far side's, or
    /// [`HalKit::status_without_ground_truth`]) and wakes the coordinator.
    pub fn publish_status(&mut self, status: &EpisodeStatus) -> Result<(), HalError> {
        self.kit.publish_status(status)
    }

    /// The status for a provider without ground truth at `tick`.
    pub fn status_without_ground_truth(&self, tick: u64) -> EpisodeStatus {
        self.kit.status_without_ground_truth(tick)
    }

    /// Reads every robot's new motor commands; each valid one becomes the
    /// robot's newest (fresh for the deadman) and is handed to `forward`
    /// unless the operator stop holds. Invalid ones are counted and dropped.
    pub fn poll_commands(
        &mut self,
        mut forward: impl FnMut(usize, &MotorCommand),
    ) -> Result<(), HalError> {
        let estop = self.kit.estop();
        for r in 0..self.latest.len() {
            let (limits, mut got, mut bad) = (*self.kit.limits(), None, 0);
            self.kit.drain_motor(r, |c| match c.validate(&limits) {
                Ok(()) if c.robot as usize == r => got = Some(*c),
                _ => bad += 1,
            })?;
            self.kit.stats.rejected_commands += bad;
            if let Some(c) = got {
                self.kit.stats.commands += 1;
                self.latest[r] = c;
                self.kit.received(r, self.tick[r].unwrap_or(0));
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
    /// Waits up to `timeout` for the far side's `link_fd` or an agent's
    /// wake-up ([`HalKit::wait_with`]).
    pub fn wait(&self, link_fd: RawFd, timeout: Duration) -> Result<Ready, HalError> {
        self.kit.wait_with(link_fd, timeout)
    }
}
