//! The planner's path costs: door-aware travel metres between any two points
//! of the house, answered without a search. Built once per map from the
//! brief: door-to-door legs are measured on the grid by [`TravelCache`]
//! (around furniture, through door gaps) and closed over by Floyd-Warshall;
//! a query adds the straight legs from each point to the doors of its room.
//!
//! Straight legs inside a room ignore the furniture between a point and a
//! door (rooms are rectangles, so they never cross a wall); what matters for
//! the planner's choices is that a walk to the next room goes through a door,
//! not through the wall.

use crate::distance::TravelCache;
use crate::grid::GridError;
use shared_types::TaskBrief;

/// Cell size (m) of the grid the door-to-door legs are measured on: the
/// agents' navigation resolution.
pub const DOOR_GRID_RES_M: f32 = 0.1;
/// Extra clearance (m) beyond the robot radius for those legs, as the agents use.
pub const DOOR_GRID_CLEARANCE_M: f32 = 0.02;

/// A room rectangle `[min_x, min_y, max_x, max_y]` with its id.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RoomRect {
    id: u8,
    b: [f32; 4],
}

impl RoomRect {
    /// Distance from `p` to the rectangle (0 inside).
    fn gap(&self, p: (f32, f32)) -> f32 {
        let dx = (self.b[0] - p.0).max(0.0).max(p.0 - self.b[2]);
        let dy = (self.b[1] - p.1).max(0.0).max(p.1 - self.b[3]);
        dx.hypot(dy)
    }
}

/// Door-aware travel distances of one floor plan (see the module doc).
/// Queries allocate nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct DoorGraph {
    rooms: Vec<RoomRect>,
    /// Door centres.
    doors: Vec<(f32, f32)>,
    /// The two rooms each door joins.
    door_rooms: Vec<[u8; 2]>,
    /// `between[i * n + j]`: shortest metres from door `i` to door `j`
    /// (infinite when no path joins them).
    between: Vec<f32>,
}

fn euclid(a: (f32, f32), b: (f32, f32)) -> f32 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

impl DoorGraph {
    /// Builds the graph of a brief: one grid, one A* per pair of doors of
    /// the same room, then all pairs by Floyd-Warshall.
    pub fn from_brief(brief: &TaskBrief) -> Result<DoorGraph, GridError> {
        let mut cache = TravelCache::from_brief(brief, DOOR_GRID_RES_M, DOOR_GRID_CLEARANCE_M)?;
        let rooms = brief
            .rooms
            .iter()
            .map(|r| RoomRect {
                id: r.id,
                b: [r.min_x, r.min_y, r.max_x, r.max_y],
            })
            .collect();
        let doors: Vec<(f32, f32)> = brief.doors.iter().map(|d| (d.x, d.y)).collect();
        let door_rooms: Vec<[u8; 2]> = brief.doors.iter().map(|d| d.rooms).collect();
        let n = doors.len();
        let mut between = vec![f32::INFINITY; n * n];
        for i in 0..n {
            between[i * n + i] = 0.0;
            for j in i + 1..n {
                let shares = door_rooms[i].iter().any(|r| door_rooms[j].contains(r));
                if !shares {
                    continue;
                }
                // A door centre the grid cannot place (outside free space)
                // still gets its straight leg: it lies on the shared room's edge.
                let d = cache
                    .between(doors[i], doors[j])
                    .unwrap_or_else(|| euclid(doors[i], doors[j]));
                between[i * n + j] = d;
                between[j * n + i] = d;
            }
        }
        for k in 0..n {
            for i in 0..n {
                for j in 0..n {
                    let via = between[i * n + k] + between[k * n + j];
                    if via < between[i * n + j] {
                        between[i * n + j] = via;
                    }
                }
            }
        }
        Ok(DoorGraph {
            rooms,
            doors,
            door_rooms,
            between,
        })
    }

    /// The room `p` lies in, or the nearest one within half a metre (a
    /// point in a door gap or on a wall); `None` outside the house.
    pub fn room_of(&self, p: (f32, f32)) -> Option<u8> {
        self.rooms
            .iter()
            .map(|r| (r.gap(p), r.id))
            .filter(|(g, _)| *g <= 0.5)
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
            .map(|(_, id)| id)
    }

    /// Metres a robot walks from `a` to `b`: the straight line inside one
    /// room, else the cheapest route through the doors. Infinite when no
    /// door route joins the two rooms; the straight line for a point outside
    /// every room (the graph cannot say better).
    pub fn distance(&self, a: (f32, f32), b: (f32, f32)) -> f32 {
        let (Some(ra), Some(rb)) = (self.room_of(a), self.room_of(b)) else {
            return euclid(a, b);
        };
        self.distance_in(a, ra, b, rb)
    }

    /// As [`DoorGraph::distance`], with the rooms of the two points given.
    pub fn distance_in(&self, a: (f32, f32), ra: u8, b: (f32, f32), rb: u8) -> f32 {
        if ra == rb {
            return euclid(a, b);
        }
        let n = self.doors.len();
        let mut best = f32::INFINITY;
        for i in (0..n).filter(|&i| self.door_rooms[i].contains(&ra)) {
            let leg_a = euclid(a, self.doors[i]);
            for j in (0..n).filter(|&j| self.door_rooms[j].contains(&rb)) {
                let d = leg_a + self.between[i * n + j] + euclid(self.doors[j], b);
                if d < best {
                    best = d;
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testmaps::{three_rooms, two_rooms};

    #[test]
    fn through_the_door_not_through_the_wall() {
        let g = DoorGraph::from_brief(&two_rooms(true)).unwrap();
        // (1, 1) -> door (5, 2) -> (9, 1): two legs of hypot(4, 1).
        let hand = 2.0 * 4.0f32.hypot(1.0);
        let d = g.distance((1.0, 1.0), (9.0, 1.0));
        assert!((d - hand).abs() < 1e-4, "{d} vs {hand}");
        assert!(d > 8.0, "not the 8 m straight through the wall");
        assert_eq!(g.distance((9.0, 1.0), (1.0, 1.0)), d);
        // Within one room: the straight line.
        assert!((g.distance((1.0, 1.0), (4.0, 3.0)) - 3.0f32.hypot(2.0)).abs() < 1e-5);
    }

    #[test]
    fn no_door_no_route() {
        let g = DoorGraph::from_brief(&two_rooms(false)).unwrap();
        assert_eq!(g.distance((1.0, 1.0), (9.0, 1.0)), f32::INFINITY);
        assert_eq!(g.room_of((-5.0, 1.0)), None);
    }

    #[test]
    fn two_doors_in_a_row_add_the_door_to_door_leg() {
        // Rooms x 0..5, 5..10, 10..15 (y 0..4); doors at (5, 2) and (10, 2).
        let g = DoorGraph::from_brief(&three_rooms()).unwrap();
        // (1, 2) -> (5, 2) -> (10, 2) -> (14, 2): 4 + 5 (on the grid, one
        // straight line through both gaps) + 4.
        let d = g.distance((1.0, 2.0), (14.0, 2.0));
        assert!((d - 13.0).abs() <= 0.2, "{d}");
        // From a door gap itself.
        assert_eq!(g.room_of((5.0, 2.0)).map(|r| r < 2), Some(true));
    }
}
