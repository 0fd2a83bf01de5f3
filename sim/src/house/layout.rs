//! One layout attempt: floor plan, furniture, the generator's occupancy grid,
//! and the check that a robot starting in room 0 can reach every room and
//! every static piece.

use super::furniture::furnish;
use super::rooms::floor_plan;
use super::{Door, ObjectSpec, Room};
use crate::grid::{OccGrid, Rect};
use shared_types::catalog::RoomKind;
use shared_types::physical::{REACH_M, ROBOT_RADIUS_M};

/// A house in progress: the layout, then objects added by `objects`.
pub(super) struct Plan {
    /// Rooms in plan order.
    pub(super) rooms: Vec<Room>,
    /// Door gaps.
    pub(super) doors: Vec<Door>,
    /// Wall pieces.
    pub(super) walls: Vec<Rect>,
    /// Statics first, then the objects placed so far.
    pub(super) objects: Vec<ObjectSpec>,
    /// Outer bounds.
    pub(super) bounds: Rect,
    /// Free space for a robot centre among walls and furniture.
    pub(super) grid: OccGrid,
    /// Cells reachable from the centre of room 0.
    pub(super) reach: Vec<bool>,
}

/// Builds rooms, doors, walls and furniture; `None` if the furniture did not
/// fit or left a room or a piece unreachable.
pub(super) fn layout(rng: &mut fastrand::Rng, kinds: &[RoomKind], family: u8) -> Option<Plan> {
    let plan = floor_plan(rng, kinds, family);
    let objects = furnish(rng, &plan.rooms, &plan.doors)?;
    let (rooms, doors, walls, bounds) = (plan.rooms, plan.doors, plan.walls, plan.bounds);
    let mut obstacles = walls.clone();
    obstacles.extend(objects.iter().map(|o| o.footprint()));
    let grid = OccGrid::build(bounds, &obstacles, ROBOT_RADIUS_M + 0.03);
    // start in room 0, near its centre
    let start_room = rooms[0].rect;
    let reach = grid.reachable_from(start_room.centre());
    // every room and every static piece must be reachable
    for room in &rooms {
        let inner = room.rect.inflate(-0.3);
        let ok = (0..grid.len()).any(|c| reach[c] && inner.contains(grid.point(c)));
        if !ok {
            return None;
        }
    }
    for o in &objects {
        let fp = o.footprint();
        if !grid.any_within(&reach, fp.centre(), REACH_M - 0.1 + fp.half().length()) {
            return None;
        }
        let inner = rooms[o.room as usize].rect.inflate(-0.15);
        let ok = (0..grid.len()).any(|c| {
            reach[c] && inner.contains(grid.point(c)) && fp.distance(grid.point(c)) <= REACH_M - 0.2
        });
        if !ok {
            return None;
        }
    }
    Some(Plan {
        rooms,
        doors,
        walls,
        objects,
        bounds,
        grid,
        reach,
    })
}
