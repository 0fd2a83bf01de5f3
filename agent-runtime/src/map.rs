//! The building map as the executor needs it: the inflated grid plus the
//! rooms and static furniture of the brief, copied into fixed-size tables.

use floorplan::grid::{Grid, GridError};
use shared_types::messages::{FurnitureInfo, RoomInfo};
use shared_types::validate::{Limits, Validate, WireError};
use shared_types::{MAX_FURNITURE, MAX_ROOMS, TaskBrief};
use thiserror::Error;

/// Why a brief cannot become a map.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MapError {
    /// The brief failed `validate()`.
    #[error("invalid task brief: {0}")]
    Invalid(#[from] WireError),
    /// The grid could not be built.
    #[error(transparent)]
    Grid(#[from] GridError),
}

/// Grid + rooms + furniture of one house. Built once at start-up.
#[derive(Debug, Clone)]
pub struct Map {
    /// Inflated occupancy grid.
    pub grid: Grid,
    rooms: heapless::Vec<RoomInfo, MAX_ROOMS>,
    furniture: heapless::Vec<FurnitureInfo, MAX_FURNITURE>,
    limits: Limits,
}

impl Map {
    /// Validates the brief and builds the grid (`res` m cells, obstacles
    /// inflated by the robot radius plus `clearance_m`).
    pub fn from_brief(brief: &TaskBrief, res: f32, clearance_m: f32) -> Result<Map, MapError> {
        brief.validate(&Limits::MAX)?;
        let grid = Grid::from_brief(brief, res, clearance_m)?;
        let mut rooms = heapless::Vec::new();
        for r in brief.rooms.iter() {
            let _ = rooms.push(*r);
        }
        let mut furniture = heapless::Vec::new();
        for f in brief.furniture.iter() {
            let _ = furniture.push(*f);
        }
        Ok(Map {
            grid,
            rooms,
            furniture,
            limits: brief.limits(),
        })
    }

    /// The id ranges every message of this run is validated against.
    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// A room by id.
    pub fn room(&self, id: u8) -> Option<&RoomInfo> {
        self.rooms.get(id as usize)
    }

    /// Every room.
    pub fn rooms(&self) -> &[RoomInfo] {
        &self.rooms
    }

    /// The static furniture piece or closed container with this id.
    pub fn furniture(&self, id: u16) -> Option<&FurnitureInfo> {
        self.furniture.iter().find(|f| f.id == id)
    }

    /// The room containing a point (first match; rooms tile the house).
    pub fn room_at(&self, x: f32, y: f32) -> Option<u8> {
        self.rooms
            .iter()
            .find(|r| x >= r.min_x && x <= r.max_x && y >= r.min_y && y <= r.max_y)
            .map(|r| r.id)
    }
}
