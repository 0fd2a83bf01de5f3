//! `[goexplore] <kind> (room)`: go into the room and look around until it
//! is covered.
//!
//! Phases: `Begin` -> `Go` (room centre) -> `Dwell` 1 frame -> `Go` (nearest
//! uncovered spot) -> `Dwell` ... until the coverage reaches
//! `explore_coverage` (checked every tick inside the room, even en route) or
//! `max_viewpoints` viewpoints were visited; an unreachable viewpoint is
//! given up (up to 3 tried per dwell). Success sets `explored_room`.
//!
//! Budget: `explore_budget_frames`. Fails: `UnknownTarget` (room not in the
//! map), `Unreachable` (no path to the centre), `Stuck`, `Timeout`.

use super::ExecConfig;
use super::ExecOutput;
use super::base::Base;
use super::base::{ActionMachine, Inputs};
use crate::explore::Coverage;
use crate::nav::GoalRegion;
use shared_types::{ActionStatus, FailReason, RoomId};
use std::ops::ControlFlow;

/// State of one explore action.
#[derive(Debug)]
pub(super) struct Explore {
    /// The room to cover.
    room: RoomId,
    /// What of it has been in view (reset at `Begin`).
    coverage: Coverage,
    /// Viewpoints reached so far.
    viewpoints: u32,
}

impl Explore {
    /// A fresh explore of `room`.
    pub(super) fn new(room: RoomId) -> Explore {
        Explore {
            room,
            coverage: Coverage::default(),
            viewpoints: 0,
        }
    }

    /// Ends the action successfully, reporting the room as explored.
    fn done(&self, base: &mut Base) -> ExecOutput {
        base.explored_room = self.room.0;
        base.succeed()
    }
}

impl ActionMachine for Explore {
    fn budget(&self, config: &ExecConfig) -> u64 {
        config.explore_budget_frames
    }

    fn observe(&mut self, i: Inputs<'_>) {
        if i.frame.room == self.room.0 {
            self.coverage.update(
                &i.map.grid,
                i.frame.pose.x,
                i.frame.pose.y,
                i.frame.header.tick,
            );
        }
    }

    fn begin(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        let (map, frame) = (i.map, i.frame);
        let Some(r) = map.room(self.room.0) else {
            return Some(base.fail(FailReason::UnknownTarget));
        };
        self.coverage.reset(&map.grid, r);
        if frame.room == self.room.0 {
            self.coverage
                .update(&map.grid, frame.pose.x, frame.pose.y, frame.header.tick);
        }
        let (cx, cy) = ((r.min_x + r.max_x) * 0.5, (r.min_y + r.max_y) * 0.5);
        let half = ((r.max_x - r.min_x).min(r.max_y - r.min_y) * 0.5 - 0.4).max(0.2);
        let goal = GoalRegion::Point {
            x: cx,
            y: cy,
            tol: half.min(1.0),
            room: None,
        };
        base.navigate(goal, map, frame)
    }

    fn en_route(
        &mut self,
        base: &mut Base,
        _goal: GoalRegion,
        i: Inputs<'_>,
    ) -> ControlFlow<Option<ExecOutput>> {
        if i.frame.room == self.room.0 && self.coverage.fraction() >= base.config.explore_coverage {
            return ControlFlow::Break(Some(self.done(base)));
        }
        ControlFlow::Continue(())
    }

    fn arrived(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        self.viewpoints += 1;
        Some(base.dwell(1, i.frame))
    }

    fn dwell_done(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        let (map, frame) = (i.map, i.frame);
        if self.coverage.fraction() >= base.config.explore_coverage
            || self.viewpoints >= base.config.max_viewpoints
        {
            return Some(self.done(base));
        }
        // Next viewpoint: the nearest uncovered free spot of the room.
        for _ in 0..3 {
            let Some((x, y)) =
                self.coverage
                    .nearest_uncovered(&map.grid, frame.pose.x, frame.pose.y)
            else {
                break;
            };
            let goal = GoalRegion::Point {
                x,
                y,
                tol: 0.5,
                room: None,
            };
            match base.navigate(goal, map, frame) {
                None => return None,
                Some(_) => {
                    // Unreachable spot: forget it and try another.
                    base.status = ActionStatus::Running;
                    base.reason = FailReason::None;
                    self.coverage.give_up(x, y);
                }
            }
        }
        Some(self.done(base))
    }
}
