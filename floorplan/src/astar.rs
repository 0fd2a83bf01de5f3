//! Grid A* from a point into a goal *region* (within reach of a point or a
//! footprint, optionally inside a room), moved here from `agent-runtime`'s
//! navigation unchanged. Allocates; run it when a goal is set, never per tick.

use crate::grid::{BLOCKED, Cell, Grid, HARD};
use pathfinding::directed::astar::astar;
use shared_types::physical::ROOM_INSET_M;
use thiserror::Error;

/// Why a path could not be planned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum NavError {
    /// The robot stands outside the grid or walled in.
    #[error("start is outside the free space")]
    BadStart,
    /// No free cell of the goal region is connected to the start.
    #[error("no path to the goal region")]
    Unreachable,
}

/// Where the robot should end up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GoalRegion {
    /// Within `tol` metres of a point.
    Point {
        /// Target x.
        x: f32,
        /// Target y.
        y: f32,
        /// Acceptance radius.
        tol: f32,
        /// Bounds `[min_x, min_y, max_x, max_y]` the robot must stand in
        /// (the target's room: the HAL refuses skills through walls).
        room: Option<[f32; 4]>,
    },
    /// Within `tol` metres of the nearest point of a rectangle.
    Rect {
        /// Min x.
        min_x: f32,
        /// Min y.
        min_y: f32,
        /// Max x.
        max_x: f32,
        /// Max y.
        max_y: f32,
        /// Acceptance distance.
        tol: f32,
        /// Bounds the robot must stand in, as for `Point`.
        room: Option<[f32; 4]>,
    },
}

impl GoalRegion {
    /// Planar distance from a point to the region's target (0 inside a rect).
    pub fn distance(&self, px: f32, py: f32) -> f32 {
        match *self {
            GoalRegion::Point { x, y, .. } => (px - x).hypot(py - y),
            GoalRegion::Rect {
                min_x,
                min_y,
                max_x,
                max_y,
                ..
            } => {
                let dx = (min_x - px).max(0.0).max(px - max_x);
                let dy = (min_y - py).max(0.0).max(py - max_y);
                dx.hypot(dy)
            }
        }
    }

    /// Acceptance distance.
    pub fn tol(&self) -> f32 {
        match *self {
            GoalRegion::Point { tol, .. } | GoalRegion::Rect { tol, .. } => tol,
        }
    }

    /// The room bounds a goal is restricted to, if any.
    pub fn room(&self) -> Option<[f32; 4]> {
        match *self {
            GoalRegion::Point { room, .. } | GoalRegion::Rect { room, .. } => room,
        }
    }

    /// Whether a point is inside the region (with `slack` extra metres) and,
    /// for a room-bound goal, inside that room clear of its walls.
    /// The room margin shrinks with `slack` but never below
    /// [`ROOM_INSET_M`] + 0.02: the HAL must agree the robot is in the room.
    pub fn contains(&self, px: f32, py: f32, slack: f32) -> bool {
        let in_room = self.room().is_none_or(|[x0, y0, x1, y1]| {
            let m = (ROOM_MARGIN_M - slack).max(ROOM_INSET_M + 0.02);
            px > x0 + m && px < x1 - m && py > y0 + m && py < y1 - m
        });
        in_room && self.distance(px, py) <= self.tol() + slack
    }
}

/// How deep inside its room a room-bound goal lies: deeper than the HAL's
/// [`ROOM_INSET_M`] (a robot in a door gap is in no room and skills there
/// use its previous room), with room for the follower's arrival radius.
pub const ROOM_MARGIN_M: f32 = ROOM_INSET_M + 0.12;

const STRAIGHT: u32 = 10;
const DIAGONAL: u32 = 14;
/// Extra cost per step inside an inflated cell (only allowed while escaping one).
const ESCAPE_PENALTY: u32 = 30;

/// Plans a path of cell centres from `start` into `goal`. A start on an
/// inflated cell (pushed against a wall) may move through inflated cells,
/// never through hard obstacles, at a penalty, so the robot can back out.
pub fn plan(
    grid: &Grid,
    start: (f32, f32),
    goal: &GoalRegion,
) -> Result<Vec<(f32, f32)>, NavError> {
    let s = grid.cell_of(start.0, start.1).ok_or(NavError::BadStart)?;
    if grid.flags(s) & HARD != 0 && grid.nearest_free(s, 4).is_none() {
        return Err(NavError::BadStart);
    }
    let res = grid.resolution();
    let succ = |c: &Cell| {
        let here_free = grid.is_free(*c);
        let mut out: heapless::Vec<(Cell, u32), 8> = heapless::Vec::new();
        for (dx, dy) in [
            (-1i32, -1i32),
            (0, -1),
            (1, -1),
            (-1, 0),
            (1, 0),
            (-1, 1),
            (0, 1),
            (1, 1),
        ] {
            let (x, y) = (c.0 as i32 + dx, c.1 as i32 + dy);
            if x < 0 || y < 0 || x > u16::MAX as i32 || y > u16::MAX as i32 {
                continue;
            }
            let n = (x as u16, y as u16);
            let nf = grid.flags(n);
            let diag = dx != 0 && dy != 0;
            // No corner cutting: both orthogonal neighbours must be passable.
            let passable = |cell: Cell| {
                let f = grid.flags(cell);
                if here_free {
                    f & BLOCKED == 0
                } else {
                    f & HARD == 0
                }
            };
            if !passable(n) {
                continue;
            }
            if diag && !(passable((n.0, c.1)) && passable((c.0, n.1))) {
                continue;
            }
            let mut cost = if diag { DIAGONAL } else { STRAIGHT };
            if nf & BLOCKED != 0 {
                cost += ESCAPE_PENALTY;
            }
            // Once free, stay free: never step back into an inflated cell.
            if here_free && nf & BLOCKED != 0 {
                continue;
            }
            let _ = out.push((n, cost));
        }
        out
    };
    let heur = |c: &Cell| {
        let (x, y) = grid.centre(*c);
        let d = (goal.distance(x, y) - goal.tol()).max(0.0);
        (d / res * STRAIGHT as f32) as u32
    };
    let success = |c: &Cell| {
        let (x, y) = grid.centre(*c);
        // A goal tighter than a cell still has a cell: the nearest centres.
        grid.is_free(*c) && goal.contains(x, y, (res * 0.75 - goal.tol()).max(0.0))
    };
    let (cells, _) = astar(&s, succ, heur, success).ok_or(NavError::Unreachable)?;
    Ok(cells.into_iter().map(|c| grid.centre(c)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testmaps::two_rooms;

    fn far_side() -> GoalRegion {
        GoalRegion::Point {
            x: 8.0,
            y: 1.0,
            tol: 0.1,
            room: None,
        }
    }

    #[test]
    fn the_path_goes_through_the_door() {
        let g = Grid::from_brief(&two_rooms(true), 0.1, 0.02).unwrap();
        let path = plan(&g, (1.0, 1.0), &far_side()).unwrap();
        assert!(path.iter().all(|&(x, y)| g.flags_at(x, y) & BLOCKED == 0));
        let crossing = path
            .windows(2)
            .find(|w| w[0].0 < 5.0 && w[1].0 >= 5.0)
            .unwrap();
        assert!((crossing[0].1 - 2.0).abs() < 0.6, "crossed at {crossing:?}");
    }

    #[test]
    fn a_wall_without_a_door_has_no_path() {
        let g = Grid::from_brief(&two_rooms(false), 0.1, 0.02).unwrap();
        assert_eq!(
            plan(&g, (1.0, 1.0), &far_side()),
            Err(NavError::Unreachable)
        );
        assert_eq!(plan(&g, (-20.0, 1.0), &far_side()), Err(NavError::BadStart));
    }
}
