//! What one robot's runtime tells the coordinator.

use super::{Pose, SeenObject, check_items};
use crate::header::Header;
use crate::validate::{self, Limits, Validate, WireError};
use crate::vec::StaticVec;
use crate::{MAX_CARRIED, MAX_SEEN, wire_enum};
#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

wire_enum!(
    /// Where the robot stands with its current action.
    ActionStatus {
        /// No action yet (or the last one was acknowledged): needs a command.
        Idle = 0,
        /// Executing `command_seq`.
        Running = 1,
        /// `command_seq` finished successfully; the robot waits for the next.
        Succeeded = 2,
        /// `command_seq` failed with `reason`; the robot holds still.
        Failed = 3,
    }
);

wire_enum!(
    /// Why an action failed, so the coordinator can refine the right thing.
    FailReason {
        /// Not failed.
        None = 0,
        /// The object was not where the robot expected it.
        NotFound = 1,
        /// Both hands are full.
        HandsFull = 2,
        /// The container is closed (and could not be opened).
        ContainerClosed = 3,
        /// No path exists to the target.
        Unreachable = 4,
        /// The base stopped making progress.
        Stuck = 5,
        /// The action did not finish within its time bound.
        Timeout = 6,
        /// The HAL refused a skill with this result.
        SkillRejected = 7,
        /// Another robot holds the object.
        HeldByOther = 8,
        /// Nothing held that the action needs.
        NothingHeld = 9,
        /// The command named an object or room this robot does not know.
        UnknownTarget = 10,
        /// A newer command pre-empted this one.
        Preempted = 11,
        /// The carry-container has no room left.
        ContainerFull = 12,
    }
);

/// Change flags of an [`AgentReport`].
pub mod report_flags {
    /// Action status changed since the last report.
    pub const STATUS: u8 = 1 << 0;
    /// New or changed sightings are attached.
    pub const SIGHTINGS: u8 = 1 << 1;
    /// The robot entered another room.
    pub const ROOM: u8 = 1 << 2;
    /// Holdings changed.
    pub const HOLDINGS: u8 = 1 << 3;
    /// Periodic heartbeat, nothing changed.
    pub const HEARTBEAT: u8 = 1 << 4;
    /// The first report of a full state: every known sighting follows (in
    /// this and the next reports), sent on a coordinator's `RESYNC` and
    /// periodically in realtime.
    pub const FULL: u8 = 1 << 5;
}

// `AgentReport::explored` has a bit per room.
const _: () = assert!(crate::MAX_ROOMS <= 16);

/// A robot's status, pose, holdings and new sightings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[cfg_attr(feature = "std", type_name("elhplan::AgentReport/v2"))]
#[repr(C)]
pub struct AgentReport {
    /// Common header; `tick` is the sim tick the report describes.
    pub header: Header,
    /// Reporting robot.
    pub robot: u8,
    /// [`ActionStatus`] tag.
    pub status: u8,
    /// [`FailReason`] tag.
    pub reason: u8,
    /// Room the robot is in, or `u8::MAX`.
    pub room: u8,
    /// Command the status is about (0 = none yet).
    pub command_seq: u32,
    /// Room fully explored by the action that just succeeded, or `u8::MAX`.
    pub explored_room: u8,
    /// [`report_flags`] bits.
    pub flags: u8,
    /// In the first report of a full state (`report_flags::FULL`): every
    /// room this robot has explored, bit `r` for room `r`, so a coordinator
    /// that lost reports does not send it to explore them again; 0 in
    /// every other report. (v2: was padding in v1.)
    pub explored: u16,
    /// Base pose.
    pub pose: Pose,
    /// Objects in the hands (`u16::MAX` = empty).
    pub held: [u16; 2],
    /// Contents of a held carry-container.
    pub carried: [u16; MAX_CARRIED],
    /// Padding, zero.
    pub _pad2: u16,
    /// Cumulative planar distance moved, metres.
    pub distance_m: f32,
    /// Objects seen anew or changed since the previous report.
    pub sightings: StaticVec<SeenObject, MAX_SEEN>,
}

impl AgentReport {
    /// Typed status.
    pub fn status(&self) -> Result<ActionStatus, WireError> {
        ActionStatus::from_tag(self.status).ok_or(WireError::UnknownTag {
            field: "status",
            tag: self.status,
        })
    }

    /// Typed failure reason.
    pub fn reason(&self) -> Result<FailReason, WireError> {
        FailReason::from_tag(self.reason).ok_or(WireError::UnknownTag {
            field: "reason",
            tag: self.reason,
        })
    }
}

impl Validate for AgentReport {
    fn validate(&self, limits: &Limits) -> Result<(), WireError> {
        validate::header(&self.header)?;
        validate::robot("robot", self.robot, limits)?;
        self.status()?;
        self.reason()?;
        validate::room("room", self.room, limits, true)?;
        validate::room("explored_room", self.explored_room, limits, true)?;
        if u32::from(self.explored) >> limits.rooms.min(16) != 0 {
            return Err(WireError::UnknownId {
                field: "explored",
                id: u32::from(self.explored),
            });
        }
        self.pose.check("pose")?;
        validate::finite("distance_m", &[self.distance_m])?;
        for h in self.held {
            validate::object("held", h, limits, true)?;
        }
        for c in self.carried {
            validate::object("carried", c, limits, true)?;
        }
        check_items("sightings", &self.sightings, limits)
    }
}
