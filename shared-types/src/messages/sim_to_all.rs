//! What the simulator (or hardware bridge) publishes to everyone: the task
//! brief (floor plan, furniture, goal; latched) and the episode status.

use crate::header::Header;
use crate::validate::{self, Limits, Validate, WireError};
use crate::vec::{StaticVec, Vector};
use crate::{MAX_DOORS, MAX_FURNITURE, MAX_GOALS, MAX_ROBOTS, MAX_ROOMS, wire_enum};
#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

wire_enum!(
    /// Goal relation.
    Relation {
        /// The object lies on the location (furniture).
        On = 0,
        /// The object lies inside the location (a container).
        Inside = 1,
    }
);

wire_enum!(
    /// Which benchmark family a task belongs to.
    SuiteKind {
        /// TDW-MAT-like: bring targets to one goal; metric TR.
        Transport = 0,
        /// C-WAH-like: goal predicates with counts; metric SS.
        Household = 1,
    }
);

/// One room of the floor plan: an axis-aligned rectangle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[repr(C)]
pub struct RoomInfo {
    /// Room id (index in the plan).
    pub id: u8,
    /// [`crate::catalog::RoomKind`] tag.
    pub kind: u8,
    /// Padding, zero.
    pub _pad: u16,
    /// Min corner x, metres.
    pub min_x: f32,
    /// Min corner y, metres.
    pub min_y: f32,
    /// Max corner x, metres.
    pub max_x: f32,
    /// Max corner y, metres.
    pub max_y: f32,
}

/// A door gap between two rooms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[repr(C)]
pub struct DoorInfo {
    /// The two rooms it connects.
    pub rooms: [u8; 2],
    /// 0: the wall runs along x (the door is crossed in y); 1: along y.
    pub axis: u8,
    /// Padding, zero.
    pub _pad: u8,
    /// Door centre x, metres.
    pub x: f32,
    /// Door centre y, metres.
    pub y: f32,
    /// Gap width, metres.
    pub width: f32,
}

/// A static piece of furniture or a closed container: part of the building
/// map. Its contents and door state are not: those are seen, not known.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[repr(C)]
pub struct FurnitureInfo {
    /// Object id.
    pub id: u16,
    /// Class id.
    pub class: u16,
    /// Room it stands in.
    pub room: u8,
    /// Padding, zero.
    pub _pad: [u8; 3],
    /// Footprint min x.
    pub min_x: f32,
    /// Footprint min y.
    pub min_y: f32,
    /// Footprint max x.
    pub max_x: f32,
    /// Footprint max y.
    pub max_y: f32,
    /// Height of the top surface.
    pub top_z: f32,
}

/// One goal predicate: `count` objects of `class` `relation` `location`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[repr(C)]
pub struct GoalInfo {
    /// [`Relation`] tag.
    pub relation: u8,
    /// Padding, zero.
    pub _pad: u8,
    /// Class of the objects to place.
    pub class: u16,
    /// How many are needed.
    pub count: u16,
    /// Object id of the goal location (furniture or container).
    pub location: u16,
}

impl GoalInfo {
    /// Typed relation.
    pub fn relation(&self) -> Result<Relation, WireError> {
        Relation::from_tag(self.relation).ok_or(WireError::UnknownTag {
            field: "goal.relation",
            tag: self.relation,
        })
    }
}

/// The task as every participant may know it: building map, goal, horizon.
/// Published once with history, so late subscribers get it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[cfg_attr(feature = "std", type_name("elhplan::TaskBrief/v2"))]
#[repr(C)]
pub struct TaskBrief {
    /// Common header.
    pub header: Header,
    /// [`SuiteKind`] tag.
    pub suite: u8,
    /// Robots in the team.
    pub robots: u8,
    /// [`crate::ClockMode`] tag: the HAL provider's clock, which every
    /// participant follows.
    pub clock: u8,
    /// Padding, zero.
    pub _pad: u8,
    /// Number of object ids in the house (`0..objects`).
    pub objects: u16,
    /// Padding, zero.
    pub _pad2: u16,
    /// Episode horizon, frames.
    pub horizon: u32,
    /// 0: the brief's rooms, doors and furniture are the whole map (a
    /// generated house). Otherwise the digest of the site's occupancy map
    /// (FNV-1a 32, never 0), which every agent must read from the same site
    /// file and overlay on the brief's grid: obstacles the brief cannot
    /// carry (a wall off a room edge, a pillar) are in that map only.
    pub map_digest: u32,
    /// Seed the house was built from (for logs).
    pub seed: u64,
    /// Floor plan.
    pub rooms: StaticVec<RoomInfo, MAX_ROOMS>,
    /// Door gaps.
    pub doors: StaticVec<DoorInfo, MAX_DOORS>,
    /// Static furniture and closed containers.
    pub furniture: StaticVec<FurnitureInfo, MAX_FURNITURE>,
    /// Goal predicates.
    pub goals: StaticVec<GoalInfo, MAX_GOALS>,
}

impl TaskBrief {
    /// The id ranges that every other message of this run is checked against.
    pub fn limits(&self) -> Limits {
        Limits {
            robots: self.robots,
            objects: self.objects,
            rooms: self.rooms.len() as u8,
        }
    }

    /// Typed clock mode.
    pub fn clock(&self) -> Result<crate::ClockMode, WireError> {
        crate::ClockMode::from_tag(self.clock).ok_or(WireError::UnknownTag {
            field: "clock",
            tag: self.clock,
        })
    }

    /// Typed suite.
    pub fn suite(&self) -> Result<SuiteKind, WireError> {
        SuiteKind::from_tag(self.suite).ok_or(WireError::UnknownTag {
            field: "suite",
            tag: self.suite,
        })
    }
}

impl Validate for TaskBrief {
    fn validate(&self, _limits: &Limits) -> Result<(), WireError> {
        validate::header(&self.header)?;
        self.suite()?;
        self.clock()?;
        validate::capacity("rooms", self.rooms.len(), MAX_ROOMS)?;
        validate::capacity("doors", self.doors.len(), MAX_DOORS)?;
        validate::capacity("furniture", self.furniture.len(), MAX_FURNITURE)?;
        validate::capacity("goals", self.goals.len(), MAX_GOALS)?;
        if self.robots == 0 || self.robots as usize > MAX_ROBOTS {
            return Err(WireError::OutOfRange("robots"));
        }
        if self.objects as usize > crate::MAX_OBJECTS {
            return Err(WireError::OutOfRange("objects"));
        }
        let own = self.limits();
        for (i, r) in self.rooms.iter().enumerate() {
            if r.id as usize != i {
                return Err(WireError::UnknownId {
                    field: "rooms.id",
                    id: r.id as u32,
                });
            }
            validate::tag(
                "rooms.kind",
                r.kind,
                crate::catalog::RoomKind::ALL.len() as u8,
            )?;
            validate::finite("rooms.bounds", &[r.min_x, r.min_y, r.max_x, r.max_y])?;
            if r.min_x >= r.max_x || r.min_y >= r.max_y {
                return Err(WireError::OutOfRange("rooms.bounds"));
            }
        }
        for d in self.doors.iter() {
            validate::room("doors.rooms", d.rooms[0], &own, false)?;
            validate::room("doors.rooms", d.rooms[1], &own, false)?;
            validate::tag("doors.axis", d.axis, 2)?;
            validate::finite("doors.position", &[d.x, d.y, d.width])?;
        }
        for f in self.furniture.iter() {
            validate::object("furniture.id", f.id, &own, false)?;
            validate::class("furniture.class", f.class)?;
            validate::room("furniture.room", f.room, &own, false)?;
            validate::finite(
                "furniture.bounds",
                &[f.min_x, f.min_y, f.max_x, f.max_y, f.top_z],
            )?;
        }
        for g in self.goals.iter() {
            g.relation()?;
            validate::class("goals.class", g.class)?;
            validate::object("goals.location", g.location, &own, false)?;
        }
        Ok(())
    }
}

/// Ground-truth progress, for metrics only: planners never read it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[cfg_attr(feature = "std", type_name("elhplan::EpisodeStatus/v2"))]
#[repr(C)]
pub struct EpisodeStatus {
    /// Common header; `tick` is the tick just simulated.
    pub header: Header,
    /// Episode horizon, frames.
    pub horizon: u32,
    /// Goal units satisfied (sum over predicates, capped at each count).
    pub satisfied: u16,
    /// Goal units in total.
    pub total: u16,
    /// 1 when every goal holds or the horizon is reached.
    pub done: u8,
    /// Robots in the team.
    pub robots: u8,
    /// Padding, zero.
    pub _pad: u16,
    /// Tick at which every goal first held, or `u32::MAX`.
    pub finished_tick: u32,
    /// Metres moved per robot.
    pub distance_m: [f32; MAX_ROBOTS],
}

impl Validate for EpisodeStatus {
    fn validate(&self, _limits: &Limits) -> Result<(), WireError> {
        validate::header(&self.header)?;
        validate::finite("distance_m", &self.distance_m)?;
        if self.satisfied > self.total {
            return Err(WireError::OutOfRange("satisfied"));
        }
        if self.robots as usize > MAX_ROBOTS {
            return Err(WireError::OutOfRange("robots"));
        }
        validate::tag("done", self.done, 2)
    }
}
