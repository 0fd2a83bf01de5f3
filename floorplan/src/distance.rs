//! Door-aware travel distance: the metres a robot's centre covers between two
//! points of the floor plan, along the A* grid path through the door gaps,
//! shortened by line of sight (so a straight walk in a room costs its
//! straight length, not the 8-connected staircase). [`TravelCache`] keeps
//! room-to-room and point-to-point answers for the planner's path costs.

use crate::astar::{GoalRegion, plan};
use crate::grid::{BLOCKED, Cell, Grid, GridError};
use shared_types::TaskBrief;
use std::collections::HashMap;

/// How far (metres) a query point may lie from free space: a point on a
/// piece of furniture or against a wall is moved to the nearest free cell.
pub const SNAP_RADIUS_M: f32 = 1.0;

/// The free cell nearest `p` within [`SNAP_RADIUS_M`], if any.
fn snap(grid: &Grid, p: (f32, f32)) -> Option<Cell> {
    let c = grid.cell_of(p.0, p.1)?;
    let r = (SNAP_RADIUS_M / grid.resolution())
        .ceil()
        .min(u16::MAX as f32) as u16;
    grid.nearest_free(c, r)
}

/// Metres along the shortest grid path between the free cells nearest `a`
/// and `b` (through door gaps, around furniture), or `None` when either point
/// is far from free space or no door connects them. Allocates (A*).
pub fn travel_distance(grid: &Grid, a: (f32, f32), b: (f32, f32)) -> Option<f32> {
    let (sa, sb) = (snap(grid, a)?, snap(grid, b)?);
    cell_distance(grid, sa, sb)
}

/// Travel distance between two free cells' centres.
fn cell_distance(grid: &Grid, from: Cell, to: Cell) -> Option<f32> {
    if from == to {
        return Some(0.0);
    }
    let (tx, ty) = grid.centre(to);
    // Tolerance 0: A* accepts the goal cell itself (the nearest centre).
    let goal = GoalRegion::Point {
        x: tx,
        y: ty,
        tol: 0.0,
        room: None,
    };
    let path = plan(grid, grid.centre(from), &goal).ok()?;
    Some(shortcut_length(grid, &path))
}

/// Length of the path after greedy line-of-sight shortcutting (each kept
/// point sees the next one through free cells only).
fn shortcut_length(grid: &Grid, path: &[(f32, f32)]) -> f32 {
    let dist = |p: (f32, f32), q: (f32, f32)| (p.0 - q.0).hypot(p.1 - q.1);
    let mut total = 0.0;
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 && !grid.segment_clear(path[i], path[j], BLOCKED) {
            j -= 1;
        }
        total += dist(path[i], path[j]);
        i = j;
    }
    total
}

/// Travel distances on one floor plan, computed on first use and kept:
/// between rooms (from a free spot near each room's centre) and between
/// arbitrary points (keyed by their snapped cells). Symmetric by
/// construction: a query and its reverse give the same number.
#[derive(Debug, Clone)]
pub struct TravelCache {
    grid: Grid,
    /// Per room id: the free cell nearest its centre, inside the room.
    anchors: Vec<Option<Cell>>,
    /// `rooms[a * n + b]`: `None` = not computed yet.
    rooms: Vec<Option<Option<f32>>>,
    points: HashMap<(Cell, Cell), Option<f32>>,
}

impl TravelCache {
    /// Builds the grid of a brief (as [`Grid::from_brief`]) and an empty cache.
    pub fn from_brief(
        brief: &TaskBrief,
        res: f32,
        clearance_m: f32,
    ) -> Result<TravelCache, GridError> {
        Ok(TravelCache::new(
            Grid::from_brief(brief, res, clearance_m)?,
            brief,
        ))
    }

    /// A cache over an existing grid of `brief` (the rooms come from the brief).
    pub fn new(grid: Grid, brief: &TaskBrief) -> TravelCache {
        let n = brief
            .rooms
            .iter()
            .map(|r| r.id as usize + 1)
            .max()
            .unwrap_or(0);
        let mut anchors = vec![None; n];
        for r in brief.rooms.iter() {
            let centre = ((r.min_x + r.max_x) * 0.5, (r.min_y + r.max_y) * 0.5);
            let inside = |c: Cell| {
                let (x, y) = grid.centre(c);
                x > r.min_x && x < r.max_x && y > r.min_y && y < r.max_y
            };
            anchors[r.id as usize] = snap(&grid, centre).filter(|&c| inside(c));
        }
        TravelCache {
            grid,
            anchors,
            rooms: vec![None; n * n],
            points: HashMap::new(),
        }
    }

    /// The grid the distances are measured on.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The spot room distances are measured from: a free point near the
    /// room's centre, `None` for an unknown room or one with no free centre.
    pub fn anchor(&self, room: u8) -> Option<(f32, f32)> {
        let c = (*self.anchors.get(room as usize)?)?;
        Some(self.grid.centre(c))
    }

    /// Metres between the anchors of two rooms (0 for the same room);
    /// `None` if either room is unknown or no door path joins them.
    pub fn room_to_room(&mut self, a: u8, b: u8) -> Option<f32> {
        let n = self.anchors.len();
        let (a, b) = (a.min(b) as usize, a.max(b) as usize);
        if b >= n {
            return None;
        }
        if let Some(d) = self.rooms[a * n + b] {
            return d;
        }
        let d = match (self.anchors[a], self.anchors[b]) {
            (Some(ca), Some(cb)) => cell_distance(&self.grid, ca, cb),
            _ => None,
        };
        self.rooms[a * n + b] = Some(d);
        self.rooms[b * n + a] = Some(d);
        d
    }

    /// Metres between two points, as [`travel_distance`], cached.
    pub fn between(&mut self, a: (f32, f32), b: (f32, f32)) -> Option<f32> {
        let (sa, sb) = (snap(&self.grid, a)?, snap(&self.grid, b)?);
        let key = (sa.min(sb), sa.max(sb));
        if let Some(&d) = self.points.get(&key) {
            return d;
        }
        let d = cell_distance(&self.grid, key.0, key.1);
        self.points.insert(key, d);
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testmaps::two_rooms;
    use shared_types::physical::{ROBOT_RADIUS_M, WALL_THICKNESS_M};

    const CLEARANCE: f32 = 0.02;

    fn grid(door: bool) -> Grid {
        Grid::from_brief(&two_rooms(door), 0.1, CLEARANCE).unwrap()
    }

    /// Two cells: the slack the discretisation is allowed.
    const TWO_CELLS: f32 = 0.2;

    #[test]
    fn distance_through_the_door_is_the_hand_computed_length() {
        // (1, 1) to (9, 1): both below the door gap (y 1.4..2.6), so the
        // path bends round the lower jamb, inflated by radius + clearance:
        // the robot's centre passes the wall at y = 1.4 + r, and the path
        // is two straight legs of hypot(4, 0.4 + r) each (the jamb is only
        // a wall thickness long).
        let r = ROBOT_RADIUS_M + CLEARANCE;
        let hand = 2.0 * 4.0f32.hypot(0.4 + r) + WALL_THICKNESS_M;
        let d = travel_distance(&grid(true), (1.0, 1.0), (9.0, 1.0)).unwrap();
        assert!((d - hand).abs() <= TWO_CELLS, "{d} vs {hand}");
        // Clearly longer than the straight line through the wall.
        assert!(d > 8.05);
    }

    #[test]
    fn distance_within_a_room_is_the_straight_line() {
        let d = travel_distance(&grid(true), (1.0, 1.0), (4.0, 3.0)).unwrap();
        assert!((d - 3.0f32.hypot(2.0)).abs() <= TWO_CELLS, "{d}");
    }

    #[test]
    fn a_wall_without_a_door_gives_no_path() {
        assert_eq!(travel_distance(&grid(false), (1.0, 1.0), (9.0, 1.0)), None);
        let mut cache = TravelCache::from_brief(&two_rooms(false), 0.1, CLEARANCE).unwrap();
        assert_eq!(cache.room_to_room(0, 1), None);
        assert_eq!(cache.room_to_room(1, 1), Some(0.0));
    }

    #[test]
    fn the_cache_answers_rooms_and_points_symmetrically() {
        let mut cache = TravelCache::from_brief(&two_rooms(true), 0.1, CLEARANCE).unwrap();
        // Room centres (2.5, 2) and (7.5, 2) face each other through the door.
        let d = cache.room_to_room(0, 1).unwrap();
        assert!((d - 5.0).abs() <= TWO_CELLS, "{d}");
        assert_eq!(cache.room_to_room(1, 0), Some(d));
        assert_eq!(cache.room_to_room(0, 7), None);
        let p = cache.between((1.0, 1.0), (9.0, 1.0)).unwrap();
        assert_eq!(cache.between((9.0, 1.0), (1.0, 1.0)), Some(p));
        assert_eq!(
            Some(p),
            travel_distance(cache.grid(), (1.0, 1.0), (9.0, 1.0))
        );
        // Far outside the house: no answer, no panic.
        assert_eq!(cache.between((-50.0, 1.0), (1.0, 1.0)), None);
    }
}
