//! What every action shares: status and failure reason, the primitive phase
//! (`Begin`, `Go`, `Skill`, `Dwell`, `Finished`), navigation with stuck
//! detection, skill request numbering. The action machines
//! ([`super::machine::ActionMachine`]) decide what each phase means; this
//! module runs the mechanics the same way for all of them.

use super::common::room_bounds;
use super::{ExecConfig, ExecOutput, Motion};
use crate::map::Map;
use crate::nav::{ARRIVE_SLACK_M, Follower, GoalRegion, NavError, Velocity};
use crate::sightings::Sightings;
use shared_types::messages::FurnitureInfo;
use shared_types::physical::REACH_M;
use shared_types::{
    ActionStatus, FailReason, MotionMode, SensorFrame, SkillKind, SkillRequest, SkillResult,
};
use std::ops::ControlFlow;

/// Where the coordinator believes the target is: lets a robot go for an
/// object only a teammate has seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Hint {
    /// Room id, `u8::MAX` when the coordinator gave none.
    pub(super) room: u8,
    /// World x, metres.
    pub(super) x: f32,
    /// World y, metres.
    pub(super) y: f32,
}

impl Hint {
    /// No hint: what an idle executor holds.
    pub(super) const NONE: Hint = Hint {
        room: u8::MAX,
        x: 0.0,
        y: 0.0,
    };

    /// The hinted position, unless the command carried no hint at all.
    pub(super) fn position(&self) -> Option<(f32, f32)> {
        (self.room != u8::MAX || self.x != 0.0 || self.y != 0.0).then_some((self.x, self.y))
    }
}

/// The primitive phase of the current action; which action hook runs next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Phase {
    /// Just accepted: the action checks its preconditions and starts.
    Begin,
    /// Following a path into `goal`; arrival calls the action's `arrived`.
    Go {
        /// Where the robot must end up.
        goal: GoalRegion,
    },
    /// Waiting for the HAL to echo `req`; the echo calls `skill_done`.
    Skill {
        /// The request, repeated every tick until echoed.
        req: SkillRequest,
        /// Tick it was first sent, for the skill timeout.
        sent_at: u64,
    },
    /// Holding still until `until`, then `dwell_done`.
    Dwell {
        /// First tick at which the dwell is over.
        until: u64,
    },
    /// Succeeded or failed: stop until the next command.
    Finished,
}

/// Executor state that outlives one action kind's logic: owned by
/// [`super::Executor`], lent to the action machine each tick.
#[derive(Debug)]
pub(super) struct Base {
    /// Tunables.
    pub(super) config: ExecConfig,
    /// Hint of the current command.
    pub(super) hint: Hint,
    /// Status of the current command.
    pub(super) status: ActionStatus,
    /// Failure reason (`None` unless failed).
    pub(super) reason: FailReason,
    /// Room the action that just succeeded explored, or `u8::MAX`.
    pub(super) explored_room: u8,
    /// Primitive phase.
    pub(super) phase: Phase,
    /// Tick of the action's first step, for its frame budget.
    pub(super) start_tick: Option<u64>,
    /// Path follower.
    pub(super) follower: Follower,
    /// (tick, x, y) at the start of the current stuck window.
    pub(super) checkpoint: (u64, f32, f32),
    /// Replans of the current action after getting stuck.
    pub(super) replans: u32,
    /// Last skill request number sent.
    pub(super) skill_seq: u32,
    /// Replans made so far, all actions (stuck or moved target).
    pub(super) nav_replans: u64,
}

impl Base {
    /// Idle state.
    pub(super) fn new(config: ExecConfig) -> Base {
        Base {
            config,
            hint: Hint::NONE,
            status: ActionStatus::Idle,
            reason: FailReason::None,
            explored_room: u8::MAX,
            phase: Phase::Finished,
            start_tick: None,
            follower: Follower::new(),
            checkpoint: (0, 0.0, 0.0),
            replans: 0,
            skill_seq: 0,
            nav_replans: 0,
        }
    }

    /// Resets for a newly accepted command (skill numbering and the replan
    /// counter of all actions carry on).
    pub(super) fn start(&mut self, hint: Hint) {
        self.hint = hint;
        self.status = ActionStatus::Running;
        self.reason = FailReason::None;
        self.explored_room = u8::MAX;
        self.phase = Phase::Begin;
        self.start_tick = None;
        self.follower.clear();
        self.replans = 0;
    }

    /// Ends the action with `reason`.
    pub(super) fn fail(&mut self, reason: FailReason) -> ExecOutput {
        self.status = ActionStatus::Failed;
        self.reason = reason;
        self.phase = Phase::Finished;
        self.follower.clear();
        ExecOutput::stop()
    }

    /// Ends the action successfully.
    pub(super) fn succeed(&mut self) -> ExecOutput {
        self.status = ActionStatus::Succeeded;
        self.reason = FailReason::None;
        self.phase = Phase::Finished;
        self.follower.clear();
        ExecOutput::stop()
    }

    /// Sends a skill request with a fresh `seq` and waits for its echo.
    pub(super) fn request(
        &mut self,
        kind: SkillKind,
        target: u16,
        object: u16,
        frame: &SensorFrame,
    ) -> ExecOutput {
        self.skill_seq = self.skill_seq.max(frame.skill_seq).wrapping_add(1).max(1);
        let req = SkillRequest {
            seq: self.skill_seq,
            kind: kind as u8,
            target,
            object,
            ..SkillRequest::default()
        };
        self.phase = Phase::Skill {
            req,
            sent_at: frame.header.tick,
        };
        ExecOutput {
            skill: req,
            ..ExecOutput::stop()
        }
    }

    /// Holds still for `frames` ticks.
    pub(super) fn dwell(&mut self, frames: u64, frame: &SensorFrame) -> ExecOutput {
        self.phase = Phase::Dwell {
            until: frame.header.tick + frames,
        };
        ExecOutput::stop()
    }

    /// Starts navigating; `None` means "already there, re-run the phase".
    pub(super) fn navigate(
        &mut self,
        goal: GoalRegion,
        map: &Map,
        frame: &SensorFrame,
    ) -> Option<ExecOutput> {
        self.phase = Phase::Go { goal };
        self.checkpoint = (frame.header.tick, frame.pose.x, frame.pose.y);
        if goal.contains(frame.pose.x, frame.pose.y, 0.0) {
            self.follower.clear();
            return None;
        }
        match self
            .follower
            .set_goal(&map.grid, (frame.pose.x, frame.pose.y), &goal)
        {
            Ok(()) => None,
            Err(e @ (NavError::Unreachable | NavError::BadStart)) => {
                tracing::debug!(
                    tick = frame.header.tick,
                    x = frame.pose.x,
                    y = frame.pose.y,
                    room = frame.room,
                    ?goal,
                    error = %e,
                    "no path"
                );
                Some(self.fail(FailReason::Unreachable))
            }
        }
    }

    /// Within reach of a point, standing in the point's room: the HAL
    /// refuses skills through walls, however thin.
    pub(super) fn reach_region(&self, x: f32, y: f32, map: &Map) -> GoalRegion {
        GoalRegion::Point {
            x,
            y,
            tol: REACH_M - self.config.reach_margin_m,
            room: map.room_at(x, y).and_then(|r| room_bounds(map, r)),
        }
    }

    /// Within reach of a piece of furniture's footprint, standing in its room.
    pub(super) fn furniture_region(&self, f: &FurnitureInfo, map: &Map) -> GoalRegion {
        GoalRegion::Rect {
            min_x: f.min_x,
            min_y: f.min_y,
            max_x: f.max_x,
            max_y: f.max_y,
            tol: REACH_M - self.config.reach_margin_m,
            room: room_bounds(map, f.room),
        }
    }

    /// Where to stand for location `id`: furniture from the map, else where
    /// it was last seen, else the command's hint.
    pub(super) fn location_region(
        &self,
        id: u16,
        map: &Map,
        seen: &Sightings,
    ) -> Option<GoalRegion> {
        if let Some(f) = map.furniture(id) {
            return Some(self.furniture_region(f, map));
        }
        if let Some(s) = seen.get(id) {
            return Some(self.reach_region(s.x, s.y, map));
        }
        self.hint
            .position()
            .map(|(x, y)| self.reach_region(x, y, map))
    }

    /// The `Go` phase: the action may end or redirect the trip first, then
    /// arrival, stuck detection and path following.
    pub(super) fn go(
        &mut self,
        machine: &mut dyn ActionMachine,
        goal: GoalRegion,
        i: Inputs<'_>,
    ) -> Option<ExecOutput> {
        let frame = i.frame;
        let (x, y, tick) = (frame.pose.x, frame.pose.y, frame.header.tick);
        if let ControlFlow::Break(out) = machine.en_route(self, goal, i) {
            return out;
        }
        if goal.contains(x, y, ARRIVE_SLACK_M) {
            self.follower.clear();
            return machine.arrived(self, i);
        }
        // Stuck detection over a window of frames.
        let (t0, x0, y0) = self.checkpoint;
        if tick.saturating_sub(t0) >= self.config.stuck_window_frames {
            if (x - x0).hypot(y - y0) < self.config.stuck_min_progress_m {
                return Some(self.replan(goal, i.map, frame));
            }
            self.checkpoint = (tick, x, y);
        }
        let step = match self.config.motion {
            Motion::Velocity => self
                .follower
                .step(x, y, frame.pose.yaw)
                .map(|v| (MotionMode::Velocity, v)),
            Motion::Waypoint => self.follower.target(x, y).map(|(tx, ty)| {
                let v = Velocity {
                    vx: tx,
                    vy: ty,
                    wz: 0.0,
                };
                (MotionMode::Waypoint, v)
            }),
        };
        match step {
            Some((mode, vel)) => Some(ExecOutput {
                mode,
                vel,
                skill: SkillRequest::default(),
            }),
            // Path ended outside the region (cut path, drift): plan again.
            None => Some(self.replan(goal, i.map, frame)),
        }
    }

    /// Plans again after getting stuck; `Failed(Stuck)` once the replans
    /// allowed are used up.
    fn replan(&mut self, goal: GoalRegion, map: &Map, frame: &SensorFrame) -> ExecOutput {
        self.replans += 1;
        self.nav_replans += 1;
        if self.replans > self.config.max_replans {
            tracing::debug!(
                tick = frame.header.tick,
                x = frame.pose.x,
                y = frame.pose.y,
                room = frame.room,
                ?goal,
                path = ?self.follower.waypoints(),
                "stuck: replans exhausted"
            );
            return self.fail(FailReason::Stuck);
        }
        match self.navigate(goal, map, frame) {
            Some(out) => out,
            None => ExecOutput::stop(),
        }
    }

    /// The `Skill` phase: repeat `req` until echoed (or time out), then hand
    /// the result to the action.
    pub(super) fn skill(
        &mut self,
        machine: &mut dyn ActionMachine,
        req: SkillRequest,
        sent_at: u64,
        i: Inputs<'_>,
    ) -> Option<ExecOutput> {
        let frame = i.frame;
        if frame.skill_seq != req.seq {
            if frame.header.tick.saturating_sub(sent_at) > self.config.skill_timeout_frames {
                return Some(self.fail(FailReason::Timeout));
            }
            return Some(ExecOutput {
                skill: req,
                ..ExecOutput::stop()
            });
        }
        let result = frame.skill_result().unwrap_or(SkillResult::InvalidRequest);
        let kind = SkillKind::from_tag(req.kind).unwrap_or(SkillKind::None);
        if result != SkillResult::Ok {
            tracing::debug!(
                tick = frame.header.tick,
                x = frame.pose.x,
                y = frame.pose.y,
                room = frame.room,
                ?kind,
                target = req.target,
                object = req.object,
                ?result,
                "skill refused"
            );
        }
        machine.skill_done(self, kind, result, i)
    }
}

/// What one tick sees: bundled so every hook takes the same three inputs.
#[derive(Debug, Clone, Copy)]
pub(super) struct Inputs<'a> {
    /// The building map.
    pub(super) map: &'a Map,
    /// What the robot has seen so far.
    pub(super) seen: &'a Sightings,
    /// The validated frame of this tick.
    pub(super) frame: &'a SensorFrame,
}

/// One action kind's state machine: the hooks the shared phases call.
///
/// A hook returning `None` has changed the phase and wants another pass in
/// the same tick; `Some(out)` is this tick's output. The defaults are what
/// an action that never navigates, dwells or requests a skill should do if
/// that ever happened anyway.
pub(super) trait ActionMachine {
    /// Frames the action may take before it fails with `Timeout`.
    fn budget(&self, config: &ExecConfig) -> u64 {
        config.action_budget_frames
    }

    /// Every running tick, before the phase passes (after the budget check).
    fn observe(&mut self, _i: Inputs<'_>) {}

    /// `Begin`: check preconditions and start the first phase.
    fn begin(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput>;

    /// `Go`, before arrival is checked: `Break` ends or redirects the trip.
    fn en_route(
        &mut self,
        _base: &mut Base,
        _goal: GoalRegion,
        _i: Inputs<'_>,
    ) -> ControlFlow<Option<ExecOutput>> {
        ControlFlow::Continue(())
    }

    /// `Go` reached its goal region.
    fn arrived(&mut self, base: &mut Base, _i: Inputs<'_>) -> Option<ExecOutput> {
        Some(base.fail(FailReason::UnknownTarget))
    }

    /// `Skill`: the HAL echoed the request of `kind` with `result`.
    fn skill_done(
        &mut self,
        base: &mut Base,
        _kind: SkillKind,
        _result: SkillResult,
        _i: Inputs<'_>,
    ) -> Option<ExecOutput> {
        Some(base.fail(FailReason::SkillRejected))
    }

    /// `Dwell` is over.
    fn dwell_done(&mut self, base: &mut Base, _i: Inputs<'_>) -> Option<ExecOutput> {
        Some(base.succeed())
    }
}
