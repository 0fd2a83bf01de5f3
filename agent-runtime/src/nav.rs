//! Navigation: grid A* to a goal *region* (within reach of a point or a
//! footprint), line-of-sight smoothing, and an allocation-free path follower.
//!
//! A* and smoothing allocate and run only when a goal is set or a replan is
//! needed; that is outside the steady-state tick. Following a path (one call
//! per tick) never allocates: waypoints live in a presized buffer.

use floorplan::grid::{BLOCKED, Grid};
use shared_types::physical::{FRAME_DT_S, ROBOT_SPEED_MPS};

/// A* and its goal regions live in the shared `floorplan` crate (the planner
/// uses them too); re-exported so the executor's paths stay as they were.
pub use floorplan::astar::{GoalRegion, NavError, ROOM_MARGIN_M, plan};

/// Most waypoints a smoothed path keeps; longer paths are cut and replanned.
pub const MAX_WAYPOINTS: usize = 256;

/// Slack with which an executor accepts arrival: more than the follower's
/// arrival radius, so a robot that reached the last waypoint of a path
/// into the region is inside it.
pub const ARRIVE_SLACK_M: f32 = ARRIVE_RADIUS_M + 0.04;

/// Line-of-sight shortcutting: keeps a point only where the straight line
/// from the previous kept point would cross a blocked cell. Points in an
/// inflated start zone are kept as they are.
pub fn smooth(grid: &Grid, path: &[(f32, f32)], out: &mut Vec<(f32, f32)>) {
    out.clear();
    let Some(&first) = path.first() else {
        return;
    };
    let push = |out: &mut Vec<(f32, f32)>, p| {
        if out.len() < MAX_WAYPOINTS {
            out.push(p);
        }
    };
    push(out, first);
    let mut i = 0;
    // Escape part: keep every point until the path reaches free space.
    while i + 1 < path.len() && grid.flags_at(path[i].0, path[i].1) & BLOCKED != 0 {
        i += 1;
        push(out, path[i]);
    }
    while i + 1 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 && !grid.segment_clear(path[i], path[j], BLOCKED) {
            j -= 1;
        }
        push(out, path[j]);
        i = j;
    }
}

/// One tick of motion: a world-frame velocity and yaw rate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Velocity {
    /// m/s along x.
    pub vx: f32,
    /// m/s along y.
    pub vy: f32,
    /// rad/s.
    pub wz: f32,
}

/// Follows a smoothed path; presized, so `step` never allocates.
#[derive(Debug, Clone)]
pub struct Follower {
    waypoints: Vec<(f32, f32)>,
    next: usize,
}

impl Default for Follower {
    fn default() -> Self {
        Follower::new()
    }
}

/// Distance at which an intermediate waypoint counts as passed.
const PASS_RADIUS_M: f32 = 0.25;
/// Distance at which the final waypoint counts as reached.
const ARRIVE_RADIUS_M: f32 = 0.06;
/// Largest yaw rate commanded while turning to face the motion.
const MAX_YAW_RATE: f32 = 2.0;

impl Follower {
    /// An empty follower with room for [`MAX_WAYPOINTS`].
    pub fn new() -> Follower {
        Follower {
            waypoints: Vec::with_capacity(MAX_WAYPOINTS),
            next: 0,
        }
    }

    /// Plans and smooths a path to `goal` and starts following it.
    /// Allocates (A*): call only when a goal is set or on a replan.
    pub fn set_goal(
        &mut self,
        grid: &Grid,
        from: (f32, f32),
        goal: &GoalRegion,
    ) -> Result<(), NavError> {
        let raw = plan(grid, from, goal)?;
        smooth(grid, &raw, &mut self.waypoints);
        self.next = usize::from(self.waypoints.len() > 1);
        Ok(())
    }

    /// Drops the path.
    pub fn clear(&mut self) {
        self.waypoints.clear();
        self.next = 0;
    }

    /// The smoothed waypoints.
    pub fn waypoints(&self) -> &[(f32, f32)] {
        &self.waypoints
    }

    /// Whether the last waypoint has been reached (or there is none).
    pub fn done(&self) -> bool {
        self.next >= self.waypoints.len()
    }

    /// The waypoint to head for from `(x, y)`, passing those already
    /// reached; `None` once done. What a waypoint-driven base is sent.
    pub fn target(&mut self, x: f32, y: f32) -> Option<(f32, f32)> {
        loop {
            let &(tx, ty) = self.waypoints.get(self.next)?;
            let last = self.next + 1 == self.waypoints.len();
            let radius = if last { ARRIVE_RADIUS_M } else { PASS_RADIUS_M };
            if (tx - x).hypot(ty - y) <= radius {
                self.next += 1;
                continue;
            }
            return Some((tx, ty));
        }
    }

    /// Velocity towards the next waypoint from `pose`; `None` once done.
    /// Slows down so the final waypoint is not overshot in one frame.
    pub fn step(&mut self, x: f32, y: f32, yaw: f32) -> Option<Velocity> {
        let (tx, ty) = self.target(x, y)?;
        let last = self.next + 1 == self.waypoints.len();
        let d = (tx - x).hypot(ty - y);
        let speed = if last {
            ROBOT_SPEED_MPS.min(d / FRAME_DT_S)
        } else {
            ROBOT_SPEED_MPS
        };
        let (vx, vy) = ((tx - x) / d * speed, (ty - y) / d * speed);
        let heading = (ty - y).atan2(tx - x);
        let err = wrap_angle(heading - yaw);
        let wz = (err / FRAME_DT_S).clamp(-MAX_YAW_RATE, MAX_YAW_RATE);
        Some(Velocity { vx, vy, wz })
    }
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_angle(a: f32) -> f32 {
    let mut a = a % core::f32::consts::TAU;
    if a > core::f32::consts::PI {
        a -= core::f32::consts::TAU;
    } else if a <= -core::f32::consts::PI {
        a += core::f32::consts::TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::{closed_wall_brief, two_room_brief};
    use floorplan::grid::HARD;
    use shared_types::physical::ROOM_INSET_M;

    fn grid() -> Grid {
        Grid::from_brief(&two_room_brief(), 0.1, 0.02).unwrap()
    }

    #[test]
    fn astar_goes_through_the_door() {
        let g = grid();
        let goal = GoalRegion::Point {
            x: 8.0,
            y: 1.0,
            tol: 0.1,
            room: None,
        };
        let path = plan(&g, (1.0, 1.0), &goal).unwrap();
        assert!(path.iter().all(|&(x, y)| g.flags_at(x, y) & BLOCKED == 0));
        // It must cross x = 5 near the door (y in 1.4..2.6).
        let crossing = path
            .windows(2)
            .find(|w| w[0].0 < 5.0 && w[1].0 >= 5.0)
            .unwrap();
        assert!((crossing[0].1 - 2.0).abs() < 0.6, "crossed at {crossing:?}");
        let last = path.last().unwrap();
        assert!(goal.contains(last.0, last.1, 0.0));
    }

    #[test]
    fn smoothing_keeps_line_of_sight() {
        let g = grid();
        let goal = GoalRegion::Point {
            x: 8.0,
            y: 1.0,
            tol: 0.1,
            room: None,
        };
        let path = plan(&g, (1.0, 1.0), &goal).unwrap();
        let mut out = Vec::with_capacity(MAX_WAYPOINTS);
        smooth(&g, &path, &mut out);
        assert!(
            out.len() >= 3 && out.len() < path.len() / 4,
            "{} of {}",
            out.len(),
            path.len()
        );
        for w in out.windows(2) {
            assert!(
                g.segment_clear(w[0], w[1], BLOCKED),
                "segment {w:?} blocked"
            );
        }
        assert_eq!(out.first(), path.first());
        assert_eq!(out.last(), path.last());
    }

    #[test]
    fn same_room_is_one_segment() {
        let g = grid();
        let mut f = Follower::new();
        f.set_goal(
            &g,
            (1.0, 1.0),
            &GoalRegion::Point {
                x: 3.5,
                y: 3.0,
                tol: 0.05,
                room: None,
            },
        )
        .unwrap();
        assert_eq!(f.waypoints().len(), 2);
    }

    #[test]
    fn unreachable_without_door() {
        let g = Grid::from_brief(&closed_wall_brief(), 0.1, 0.02).unwrap();
        let goal = GoalRegion::Point {
            x: 8.0,
            y: 1.0,
            tol: 0.3,
            room: None,
        };
        assert_eq!(plan(&g, (1.0, 1.0), &goal), Err(NavError::Unreachable));
        assert_eq!(plan(&g, (-20.0, 1.0), &goal), Err(NavError::BadStart));
    }

    #[test]
    fn rect_goal_within_reach() {
        let g = grid();
        let goal = GoalRegion::Rect {
            min_x: 7.0,
            min_y: 3.0,
            max_x: 8.0,
            max_y: 3.5,
            tol: 1.0,
            room: None,
        };
        let path = plan(&g, (1.0, 1.0), &goal).unwrap();
        let (x, y) = *path.last().unwrap();
        assert!(goal.distance(x, y) <= 1.0);
    }

    #[test]
    fn escape_from_inflated_start() {
        let g = grid();
        // 0.15 m from the west wall: inflated, not hard.
        assert!(!g.is_free(g.cell_of(0.15, 2.0).unwrap()));
        let path = plan(
            &g,
            (0.15, 2.0),
            &GoalRegion::Point {
                x: 2.0,
                y: 2.0,
                tol: 0.1,
                room: None,
            },
        )
        .unwrap();
        assert!(path.len() > 2);
    }

    #[test]
    fn follower_reaches_the_goal() {
        let g = grid();
        let mut f = Follower::new();
        let goal = GoalRegion::Point {
            x: 8.0,
            y: 1.0,
            tol: 0.1,
            room: None,
        };
        f.set_goal(&g, (1.0, 1.0), &goal).unwrap();
        let (mut x, mut y, mut yaw) = (1.0f32, 1.0f32, 0.0f32);
        for _ in 0..400 {
            match f.step(x, y, yaw) {
                Some(v) => {
                    x += v.vx * FRAME_DT_S;
                    y += v.vy * FRAME_DT_S;
                    yaw += v.wz * FRAME_DT_S;
                    assert!(g.flags_at(x, y) & HARD == 0, "hit an obstacle at {x},{y}");
                }
                None => break,
            }
        }
        assert!(f.done());
        assert!(goal.contains(x, y, 0.1), "ended at {x},{y}");
    }

    /// Regression (transport-09): a goal bound to a room accepted spots in a
    /// door gap 0.125 m inside the room, where the HAL (inset 0.15 m) puts the
    /// robot in no room and refuses skills as out of reach, forever.
    #[test]
    fn room_goal_lies_deeper_than_hal_room_inset() {
        let goal = GoalRegion::Point {
            x: 5.5,
            y: 2.0,
            tol: 1.08,
            room: Some([5.0, 0.0, 10.0, 4.0]),
        };
        for slack in [0.0, 0.05, ARRIVE_SLACK_M, 1.0] {
            assert!(!goal.contains(5.0 + ROOM_INSET_M + 0.01, 2.0, slack));
        }
        assert!(goal.contains(5.0 + ROOM_MARGIN_M + 0.01, 2.0, 0.0));
        // A* still finds a standing spot for it from the other room.
        let path = plan(&grid(), (1.0, 2.0), &goal).unwrap();
        let (x, y) = *path.last().unwrap();
        assert!(goal.contains(x, y, 0.0) && x > 5.0 + ROOM_MARGIN_M);
    }

    /// Regression (transport-01/07): the follower stops within 0.06 m of the
    /// last waypoint but arrival was checked with 0.05 m slack, so a robot
    /// at the end of a path into the region replanned a one-cell path until
    /// it failed `Stuck`, every 3 ticks.
    #[test]
    fn arrival_slack_covers_follower_radius() {
        let goal = GoalRegion::Rect {
            min_x: 7.0,
            min_y: 1.0,
            max_x: 8.0,
            max_y: 2.0,
            tol: 1.08,
            room: Some([5.0, 0.0, 10.0, 4.0]),
        };
        let path = plan(&grid(), (1.0, 2.0), &goal).unwrap();
        let (x, y) = *path.last().unwrap();
        for k in 0..16 {
            let a = k as f32 * core::f32::consts::TAU / 16.0;
            let (px, py) = (x + a.cos() * ARRIVE_RADIUS_M, y + a.sin() * ARRIVE_RADIUS_M);
            assert!(goal.contains(px, py, ARRIVE_SLACK_M), "{px},{py}");
        }
    }

    #[test]
    fn wrap() {
        assert!((wrap_angle(3.0 * core::f32::consts::PI) - core::f32::consts::PI).abs() < 1e-5);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-6);
    }
}
