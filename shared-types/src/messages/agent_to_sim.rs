//! What one robot's runtime asks of its base and arms each tick.

use crate::header::Header;
use crate::validate::{self, Limits, Validate, WireError};
use crate::wire_enum;
#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Fastest base speed the HAL accepts, m/s: the robot's physical limit
/// (`physical::ROBOT_SPEED_MPS`); a faster command (beyond 1 % for rounding)
/// is rejected as implausible, not clamped, so a foreign or broken writer
/// shows up in the rejection counters.
pub const MAX_SPEED: f32 = crate::physical::ROBOT_SPEED_MPS;

wire_enum!(
    /// How `MotorCommand`'s motion fields are read.
    MotionMode {
        /// Hold still.
        Stop = 0,
        /// `vx, vy` are a world-frame velocity, `wz` a yaw rate.
        Velocity = 1,
        /// `vx, vy` are a world-frame waypoint; the base drives there at max speed.
        Waypoint = 2,
    }
);

wire_enum!(
    /// Manipulation requests.
    SkillKind {
        /// No request this tick.
        None = 0,
        /// Pick up `target` into a free hand.
        Grasp = 1,
        /// Place held `object` on furniture `target`.
        PutOn = 2,
        /// Place held `object` inside open container `target`.
        PutIn = 3,
        /// Put held `object` into the carry-container `target` held in the other hand.
        PutIntoHeld = 4,
        /// Open container `target`.
        Open = 5,
    }
);

/// Flags of a [`MotorCommand`].
pub mod motor_flags {
    /// Not a command: "alive, still waiting for my planner". Lockstep sims
    /// keep waiting for a robot that sends these instead of declaring it dead.
    pub const KEEPALIVE: u8 = 1 << 0;
}

/// A skill request: repeated every tick until the frame reports its `seq`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[repr(C)]
pub struct SkillRequest {
    /// Increases with each new request; the sim runs a request once.
    pub seq: u32,
    /// [`SkillKind`] tag.
    pub kind: u8,
    /// Padding, zero.
    pub _pad: u8,
    /// The object acted on (grasp/open) or the destination (put).
    pub target: u16,
    /// The held object to place, for puts; `u16::MAX` = any held target.
    pub object: u16,
    /// Padding, zero.
    pub _pad2: u16,
}

impl Default for SkillRequest {
    fn default() -> Self {
        SkillRequest {
            seq: 0,
            kind: SkillKind::None as u8,
            _pad: 0,
            target: u16::MAX,
            object: u16::MAX,
            _pad2: 0,
        }
    }
}

/// One robot's actuator command for one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[cfg_attr(feature = "std", type_name("elhplan::MotorCommand/v1"))]
#[repr(C)]
pub struct MotorCommand {
    /// Common header; `tick` is the sim tick this command is for.
    pub header: Header,
    /// Robot commanding.
    pub robot: u8,
    /// [`MotionMode`] tag.
    pub mode: u8,
    /// [`motor_flags`] bits.
    pub flags: u8,
    /// Padding, zero.
    pub _pad: u8,
    /// Velocity x (m/s) or waypoint x (m).
    pub vx: f32,
    /// Velocity y (m/s) or waypoint y (m).
    pub vy: f32,
    /// Yaw rate, rad/s.
    pub wz: f32,
    /// Manipulation request.
    pub skill: SkillRequest,
}

impl MotorCommand {
    /// Typed motion mode.
    pub fn mode(&self) -> Result<MotionMode, WireError> {
        MotionMode::from_tag(self.mode).ok_or(WireError::UnknownTag {
            field: "mode",
            tag: self.mode,
        })
    }

    /// Typed skill kind.
    pub fn skill_kind(&self) -> Result<SkillKind, WireError> {
        SkillKind::from_tag(self.skill.kind).ok_or(WireError::UnknownTag {
            field: "skill.kind",
            tag: self.skill.kind,
        })
    }
}

impl Validate for MotorCommand {
    fn validate(&self, limits: &Limits) -> Result<(), WireError> {
        validate::header(&self.header)?;
        validate::robot("robot", self.robot, limits)?;
        let mode = self.mode()?;
        validate::finite("velocity", &[self.vx, self.vy, self.wz])?;
        if mode == MotionMode::Velocity
            && (self.vx * self.vx + self.vy * self.vy > (MAX_SPEED * 1.01) * (MAX_SPEED * 1.01)
                || self.wz.abs() > 10.0)
        {
            return Err(WireError::OutOfRange("velocity"));
        }
        let kind = self.skill_kind()?;
        if kind != SkillKind::None {
            validate::object("skill.target", self.skill.target, limits, false)?;
            validate::object("skill.object", self.skill.object, limits, true)?;
        }
        Ok(())
    }
}
