//! What the simulator (or a hardware bridge) tells one robot every tick.

use super::{Pose, SeenObject, check_items};
use crate::header::Header;
use crate::validate::{self, Limits, Validate, WireError};
use crate::vec::StaticVec;
use crate::{MAX_CARRIED, MAX_SEEN, wire_enum};
#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

wire_enum!(
    /// Outcome of the latest skill request, reported in the next frame.
    SkillResult {
        /// No skill request processed yet.
        None = 0,
        /// Done.
        Ok = 1,
        /// Target farther than reach distance.
        OutOfReach = 2,
        /// Both hands hold something.
        HandsFull = 3,
        /// The object to place is not in hand.
        NotHeld = 4,
        /// The container is closed.
        ContainerClosed = 5,
        /// The container has no room left.
        ContainerFull = 6,
        /// Another robot holds the object.
        HeldByOther = 7,
        /// No such object in this house.
        UnknownObject = 8,
        /// The target cannot take this skill (grasping a fridge, opening an apple).
        WrongTarget = 9,
        /// The request itself was malformed.
        InvalidRequest = 10,
    }
);

/// Flags of a [`SensorFrame`]'s `safety` field: why the HAL overrides the
/// robot's own commands, so the agent (and an observer) can tell.
pub mod safety_flags {
    /// The robot's motor command expired (deadman): it is being stopped.
    pub const DEADMAN: u8 = 1 << 0;
    /// An operator stop is engaged: every robot stops, skills are refused.
    pub const ESTOP: u8 = 1 << 1;
}

/// One robot's sensor reading for one tick: proprioception plus what its
/// sensors see. Nothing beyond what is seen leaks through here.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[cfg_attr(feature = "std", type_name("elhplan::SensorFrame/v2"))]
#[repr(C)]
pub struct SensorFrame {
    /// Common header; `tick` is the sim tick this frame describes.
    pub header: Header,
    /// Robot the frame is for.
    pub robot: u8,
    /// Room the robot stands in, or `u8::MAX` (in a doorway).
    pub room: u8,
    /// Tag of the [`SkillResult`] of request `skill_seq`.
    pub skill_result: u8,
    /// [`safety_flags`] bits in force this tick.
    pub safety: u8,
    /// Sequence number of the last skill request the sim processed.
    pub skill_seq: u32,
    /// Base pose.
    pub pose: Pose,
    /// Objects in the hands (`u16::MAX` = empty hand).
    pub held: [u16; 2],
    /// Contents of a held carry-container (`u16::MAX` = empty slot).
    pub carried: [u16; MAX_CARRIED],
    /// Padding, zero.
    pub _pad2: u16,
    /// Cumulative planar distance the base moved this episode, metres.
    pub distance_m: f32,
    /// Times this episode the robot's motor command expired and the HAL
    /// stopped it (deadman), counted per robot.
    pub deadman_stops: u32,
    /// Padding, zero.
    pub _pad3: u32,
    /// What the sensors see this tick.
    pub visible: StaticVec<SeenObject, MAX_SEEN>,
}

impl SensorFrame {
    /// Typed skill result.
    pub fn skill_result(&self) -> Result<SkillResult, WireError> {
        SkillResult::from_tag(self.skill_result).ok_or(WireError::UnknownTag {
            field: "skill_result",
            tag: self.skill_result,
        })
    }
}

impl Validate for SensorFrame {
    fn validate(&self, limits: &Limits) -> Result<(), WireError> {
        validate::header(&self.header)?;
        validate::robot("robot", self.robot, limits)?;
        validate::room("room", self.room, limits, true)?;
        validate::tag("skill_result", self.skill_result, SkillResult::COUNT)?;
        self.pose.check("pose")?;
        validate::finite("distance_m", &[self.distance_m])?;
        for h in self.held {
            validate::object("held", h, limits, true)?;
        }
        for c in self.carried {
            validate::object("carried", c, limits, true)?;
        }
        check_items("visible", &self.visible, limits)
    }
}
