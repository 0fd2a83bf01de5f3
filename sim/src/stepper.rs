//! What a [`crate::server::SimServer`] steps: the simulated [`World`], or
//! anything else that turns each tick's motor commands into the next
//! frames (a recording played back, `elhplan replay`). The server keeps
//! the protocol (lockstep barrier, realtime pacing, brief, deadman,
//! operator stop) in one place for all of them.

use crate::world::World;
use shared_types::{EpisodeStatus, Limits, MotorCommand, SensorFrame, TaskBrief};

/// One world the HAL server serves.
pub trait Stepper {
    /// Robots in the world.
    fn robot_count(&self) -> usize;
    /// The task as everyone may know it (the server sets its clock).
    fn brief(&self) -> TaskBrief;
    /// The tick the current frames describe.
    fn tick(&self) -> u64;
    /// Every robot's frame for the current tick.
    fn frames(&self) -> &[SensorFrame];
    /// Validation limits of this world's messages.
    fn limits(&self) -> Limits;
    /// Robot `r`'s planar position, metres (for the deadman).
    fn position(&self, r: usize) -> [f32; 2];
    /// Applies one command per robot (after the safety layer) and advances
    /// one tick.
    fn step(&mut self, commands: &[MotorCommand]);
    /// Progress after the last step.
    fn status(&self) -> &EpisodeStatus;
    /// Whether the episode is over.
    fn done(&self) -> bool;
}

impl Stepper for World {
    fn robot_count(&self) -> usize {
        World::robot_count(self)
    }

    fn brief(&self) -> TaskBrief {
        self.house().brief()
    }

    fn tick(&self) -> u64 {
        World::tick(self)
    }

    fn frames(&self) -> &[SensorFrame] {
        World::frames(self)
    }

    fn limits(&self) -> Limits {
        World::limits(self)
    }

    fn position(&self, r: usize) -> [f32; 2] {
        self.robots()[r].pos.to_array()
    }

    fn step(&mut self, commands: &[MotorCommand]) {
        World::step(self, commands);
    }

    fn status(&self) -> &EpisodeStatus {
        World::status(self)
    }

    fn done(&self) -> bool {
        World::done(self)
    }
}
