//! The executor: one state machine per high-level action. Pure: each call
//! takes the map, the sightings and one validated frame, and returns what
//! the base and arms should do. No bus, no clock; time is the frame tick.
//!
//! Every action ends in `Succeeded` or `Failed(reason)` within a frame
//! budget. A newer `command_seq` pre-empts; stale and duplicate commands are
//! ignored. Skill requests carry a fresh `seq` and are repeated until the
//! frame echoes it in `skill_seq`.

use crate::explore::Coverage;
use crate::map::Map;
use crate::nav::{ARRIVE_SLACK_M, Follower, GoalRegion, NavError, Velocity};
use crate::sightings::Sightings;
use shared_types::catalog::{self, role};
use shared_types::messages::seen_flags;
use shared_types::physical::{REACH_M, WAIT_FRAMES};
use shared_types::{
    Action, ActionCommand, ActionStatus, ClassId, FailReason, MotionMode, SensorFrame, SkillKind,
    SkillRequest, SkillResult,
};

/// How close a robot walks up to a grab target it could not see from where
/// it first stopped, before it reports `NotFound`.
const CLOSE_LOOK_M: f32 = 0.6;

/// Tunables of the executor, in frames and metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecConfig {
    /// Frame budget of a navigation action (grab, check, put, transport).
    pub action_budget_frames: u64,
    /// Frame budget of an explore action.
    pub explore_budget_frames: u64,
    /// Frames to wait for the HAL to echo a skill request.
    pub skill_timeout_frames: u64,
    /// Window over which the base must make progress.
    pub stuck_window_frames: u64,
    /// Minimum progress over the window, metres.
    pub stuck_min_progress_m: f32,
    /// Replans allowed after getting stuck before failing with `Stuck`.
    pub max_replans: u32,
    /// Safety margin inside `REACH_M` when choosing where to stand.
    pub reach_margin_m: f32,
    /// Fraction of a room that counts as explored.
    pub explore_coverage: f32,
    /// Most viewpoints visited per room.
    pub max_viewpoints: u32,
}

impl Default for ExecConfig {
    fn default() -> Self {
        ExecConfig {
            action_budget_frames: 1500,
            explore_budget_frames: 2500,
            skill_timeout_frames: 30,
            stuck_window_frames: 20,
            stuck_min_progress_m: 0.15,
            max_replans: 3,
            reach_margin_m: 0.12,
            explore_coverage: 0.9,
            max_viewpoints: 5,
        }
    }
}

/// What the executor wants this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecOutput {
    /// Stop or velocity.
    pub mode: MotionMode,
    /// World-frame velocity (zero unless `mode` is `Velocity`).
    pub vel: Velocity,
    /// Skill request (kind `None` when there is none).
    pub skill: SkillRequest,
}

impl ExecOutput {
    fn stop() -> ExecOutput {
        ExecOutput {
            mode: MotionMode::Stop,
            vel: Velocity::default(),
            skill: SkillRequest::default(),
        }
    }
}

/// What became of an offered command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Newer than the current one: it pre-empts.
    Accepted,
    /// Same or older `command_seq`: ignored.
    Stale,
    /// Wire fields do not make an action.
    Invalid,
}

/// Where the coordinator believes the target is.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Hint {
    room: u8,
    x: f32,
    y: f32,
}

impl Hint {
    fn position(&self) -> Option<(f32, f32)> {
        (self.room != u8::MAX || self.x != 0.0 || self.y != 0.0).then_some((self.x, self.y))
    }
}

/// Why the robot is navigating, i.e. what arrival means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Purpose {
    Viewpoint,
    Target,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Begin,
    Go { goal: GoalRegion, purpose: Purpose },
    Skill { req: SkillRequest, sent_at: u64 },
    Dwell { until: u64 },
    Finished,
}

/// How a put is made at the destination.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PutMode {
    On,
    In,
}

/// The state machine of the current action.
#[derive(Debug)]
pub struct Executor {
    config: ExecConfig,
    command_seq: u32,
    action: Option<Action>,
    hint: Hint,
    status: ActionStatus,
    reason: FailReason,
    explored_room: u8,
    phase: Phase,
    start_tick: Option<u64>,
    follower: Follower,
    checkpoint: (u64, f32, f32),
    replans: u32,
    retargets: u32,
    skill_seq: u32,
    /// Objects still to put down (put/transport), in order.
    put_queue: heapless::Vec<u16, 5>,
    opened: bool,
    viewpoints: u32,
    coverage: Coverage,
    stale: u64,
    accepted: u64,
    nav_replans: u64,
}

impl Executor {
    /// An idle executor.
    pub fn new(config: ExecConfig) -> Executor {
        Executor {
            config,
            command_seq: 0,
            action: None,
            hint: Hint {
                room: u8::MAX,
                x: 0.0,
                y: 0.0,
            },
            status: ActionStatus::Idle,
            reason: FailReason::None,
            explored_room: u8::MAX,
            phase: Phase::Finished,
            start_tick: None,
            follower: Follower::new(),
            checkpoint: (0, 0.0, 0.0),
            replans: 0,
            retargets: 0,
            skill_seq: 0,
            put_queue: heapless::Vec::new(),
            opened: false,
            viewpoints: 0,
            coverage: Coverage::default(),
            stale: 0,
            accepted: 0,
            nav_replans: 0,
        }
    }

    /// Offers a (validated) command: a higher `command_seq` pre-empts the
    /// current action, anything else is stale.
    pub fn offer(&mut self, cmd: &ActionCommand) -> Verdict {
        if cmd.command_seq <= self.command_seq {
            self.stale += 1;
            return Verdict::Stale;
        }
        let Ok(action) = cmd.action() else {
            return Verdict::Invalid;
        };
        self.accepted += 1;
        self.command_seq = cmd.command_seq;
        self.action = Some(action);
        self.hint = Hint {
            room: cmd.hint_room,
            x: cmd.hint_x,
            y: cmd.hint_y,
        };
        self.status = ActionStatus::Running;
        self.reason = FailReason::None;
        self.explored_room = u8::MAX;
        self.phase = Phase::Begin;
        self.start_tick = None;
        self.follower.clear();
        self.replans = 0;
        self.retargets = 0;
        self.put_queue.clear();
        self.opened = false;
        self.viewpoints = 0;
        Verdict::Accepted
    }

    /// Status of the current command.
    pub fn status(&self) -> ActionStatus {
        self.status
    }

    /// Failure reason (`None` unless failed).
    pub fn reason(&self) -> FailReason {
        self.reason
    }

    /// The command the status is about (0 = none yet).
    pub fn command_seq(&self) -> u32 {
        self.command_seq
    }

    /// Room explored by the action that just succeeded, or `u8::MAX`.
    pub fn explored_room(&self) -> u8 {
        self.explored_room
    }

    /// The current action, if any.
    pub fn action(&self) -> Option<Action> {
        self.action
    }

    /// Whether the robot needs a new command (idle, succeeded or failed).
    pub fn needs_command(&self) -> bool {
        self.status != ActionStatus::Running
    }

    /// Stale or duplicate commands ignored so far.
    pub fn stale_commands(&self) -> u64 {
        self.stale
    }

    /// Replans made so far (stuck or moved target).
    pub fn replans(&self) -> u64 {
        self.nav_replans
    }

    /// The path being followed, for debugging and pictures.
    pub fn path(&self) -> &[(f32, f32)] {
        self.follower.waypoints()
    }

    /// One tick on a validated frame.
    pub fn step(&mut self, map: &Map, seen: &Sightings, frame: &SensorFrame) -> ExecOutput {
        let tick = frame.header.tick;
        if self.status != ActionStatus::Running {
            return ExecOutput::stop();
        }
        let Some(action) = self.action else {
            return ExecOutput::stop();
        };
        let start = *self.start_tick.get_or_insert(tick);
        let budget = match action {
            Action::Explore { .. } => self.config.explore_budget_frames,
            Action::Wait => WAIT_FRAMES as u64 + self.config.skill_timeout_frames,
            _ => self.config.action_budget_frames,
        };
        if tick.saturating_sub(start) > budget {
            return self.fail(FailReason::Timeout);
        }
        if let Action::Explore { room, .. } = action
            && frame.room == room.0
        {
            self.coverage
                .update(&map.grid, frame.pose.x, frame.pose.y, tick);
        }
        // A phase change may need another pass in the same tick (arrive ->
        // skill); bounded so a logic slip cannot spin.
        for _ in 0..4 {
            match self.phase {
                Phase::Finished => return ExecOutput::stop(),
                Phase::Begin => {
                    if let Some(out) = self.begin(action, map, seen, frame) {
                        return out;
                    }
                }
                Phase::Go { goal, purpose } => {
                    if let Some(out) = self.go(action, goal, purpose, map, seen, frame) {
                        return out;
                    }
                }
                Phase::Skill { req, sent_at } => {
                    if frame.skill_seq != req.seq {
                        if tick.saturating_sub(sent_at) > self.config.skill_timeout_frames {
                            return self.fail(FailReason::Timeout);
                        }
                        return ExecOutput {
                            skill: req,
                            ..ExecOutput::stop()
                        };
                    }
                    let result = frame.skill_result().unwrap_or(SkillResult::InvalidRequest);
                    if let Some(out) = self.skill_done(action, req, result, map, seen, frame) {
                        return out;
                    }
                }
                Phase::Dwell { until } => {
                    if tick < until {
                        return ExecOutput::stop();
                    }
                    if let Some(out) = self.dwell_done(action, map, seen, frame) {
                        return out;
                    }
                }
            }
        }
        ExecOutput::stop()
    }

    fn fail(&mut self, reason: FailReason) -> ExecOutput {
        self.status = ActionStatus::Failed;
        self.reason = reason;
        self.phase = Phase::Finished;
        self.follower.clear();
        ExecOutput::stop()
    }

    fn succeed(&mut self) -> ExecOutput {
        self.status = ActionStatus::Succeeded;
        self.reason = FailReason::None;
        self.phase = Phase::Finished;
        self.follower.clear();
        ExecOutput::stop()
    }

    fn request(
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

    fn dwell(&mut self, frames: u64, frame: &SensorFrame) -> ExecOutput {
        self.phase = Phase::Dwell {
            until: frame.header.tick + frames,
        };
        ExecOutput::stop()
    }

    /// Starts navigating; `None` means "already there, re-run the phase".
    fn navigate(
        &mut self,
        goal: GoalRegion,
        purpose: Purpose,
        map: &Map,
        frame: &SensorFrame,
    ) -> Option<ExecOutput> {
        self.phase = Phase::Go { goal, purpose };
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
    fn reach_region(&self, x: f32, y: f32, map: &Map) -> GoalRegion {
        GoalRegion::Point {
            x,
            y,
            tol: REACH_M - self.config.reach_margin_m,
            room: map.room_at(x, y).and_then(|r| room_bounds(map, r)),
        }
    }

    fn location_region(&self, id: u16, map: &Map, seen: &Sightings) -> Option<GoalRegion> {
        let tol = REACH_M - self.config.reach_margin_m;
        if let Some(f) = map.furniture(id) {
            return Some(GoalRegion::Rect {
                min_x: f.min_x,
                min_y: f.min_y,
                max_x: f.max_x,
                max_y: f.max_y,
                tol,
                room: room_bounds(map, f.room),
            });
        }
        if let Some(s) = seen.get(id) {
            return Some(self.reach_region(s.x, s.y, map));
        }
        self.hint
            .position()
            .map(|(x, y)| self.reach_region(x, y, map))
    }

    fn begin(
        &mut self,
        action: Action,
        map: &Map,
        seen: &Sightings,
        frame: &SensorFrame,
    ) -> Option<ExecOutput> {
        match action {
            Action::Replan => Some(self.fail(FailReason::UnknownTarget)),
            Action::Wait => Some(self.dwell(WAIT_FRAMES as u64, frame)),
            Action::Explore { room, .. } => {
                let Some(r) = map.room(room.0) else {
                    return Some(self.fail(FailReason::UnknownTarget));
                };
                self.coverage.reset(&map.grid, r);
                if frame.room == room.0 {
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
                self.navigate(goal, Purpose::Viewpoint, map, frame)
            }
            Action::Check { object, .. } => {
                let Some(f) = map.furniture(object.0) else {
                    return Some(self.fail(FailReason::UnknownTarget));
                };
                let tol = REACH_M - self.config.reach_margin_m;
                let goal = GoalRegion::Rect {
                    min_x: f.min_x,
                    min_y: f.min_y,
                    max_x: f.max_x,
                    max_y: f.max_y,
                    tol,
                    room: room_bounds(map, f.room),
                };
                self.navigate(goal, Purpose::Target, map, frame)
            }
            Action::Grab { object, .. } => {
                if frame.held.contains(&object.0) {
                    return Some(self.succeed());
                }
                if frame.held.iter().all(|&h| h != u16::MAX) {
                    return Some(self.fail(FailReason::HandsFull));
                }
                let pos = match seen.get(object.0) {
                    Some(s) if s.flags & seen_flags::HELD_BY_OTHER != 0 => {
                        return Some(self.fail(FailReason::HeldByOther));
                    }
                    Some(s) => Some((s.x, s.y)),
                    None => self.hint.position(),
                };
                let Some((x, y)) = pos else {
                    return Some(self.fail(FailReason::UnknownTarget));
                };
                let goal = self.reach_region(x, y, map);
                self.navigate(goal, Purpose::Target, map, frame)
            }
            Action::Put { object, class } | Action::Transport { object, class } => {
                if fill_put_queue(&mut self.put_queue, frame, seen) == 0 {
                    return Some(self.fail(FailReason::NothingHeld));
                }
                let _ = class;
                let Some(goal) = self.location_region(object.0, map, seen) else {
                    return Some(self.fail(FailReason::UnknownTarget));
                };
                self.navigate(goal, Purpose::Target, map, frame)
            }
            Action::PutIn { object, .. } => {
                let Some(hand) = frame.held.iter().position(|&h| h == object.0) else {
                    return Some(self.fail(FailReason::NothingHeld));
                };
                let other = frame.held[1 - hand];
                if other == u16::MAX {
                    return Some(self.fail(FailReason::NothingHeld));
                }
                if frame.carried.iter().all(|&c| c != u16::MAX) {
                    return Some(self.fail(FailReason::ContainerFull));
                }
                Some(self.request(SkillKind::PutIntoHeld, object.0, other, frame))
            }
        }
    }

    fn go(
        &mut self,
        action: Action,
        goal: GoalRegion,
        purpose: Purpose,
        map: &Map,
        seen: &Sightings,
        frame: &SensorFrame,
    ) -> Option<ExecOutput> {
        let (x, y, tick) = (frame.pose.x, frame.pose.y, frame.header.tick);
        if let Action::Explore { room, .. } = action
            && frame.room == room.0
            && self.coverage.fraction() >= self.config.explore_coverage
        {
            self.explored_room = room.0;
            return Some(self.succeed());
        }
        if let Action::Grab { object, .. } = action {
            if frame.held.contains(&object.0) {
                return Some(self.succeed());
            }
            // Retarget when the object turns out elsewhere than planned.
            if let Some(s) = frame.visible.iter().find(|s| s.id == object.0) {
                if s.flags & seen_flags::HELD_BY_OTHER != 0 {
                    return Some(self.fail(FailReason::HeldByOther));
                }
                let planned = match goal {
                    GoalRegion::Point { x, y, .. } => (x, y),
                    GoalRegion::Rect { min_x, min_y, .. } => (min_x, min_y),
                };
                if (s.x - planned.0).hypot(s.y - planned.1) > 0.5 && self.retargets < 3 {
                    self.retargets += 1;
                    self.nav_replans += 1;
                    let g = self.reach_region(s.x, s.y, map);
                    return self.navigate(g, purpose, map, frame);
                }
            }
        }
        if goal.contains(x, y, ARRIVE_SLACK_M) {
            self.follower.clear();
            return self.arrived(action, purpose, map, seen, frame);
        }
        // Stuck detection over a window of frames.
        let (t0, x0, y0) = self.checkpoint;
        if tick.saturating_sub(t0) >= self.config.stuck_window_frames {
            if (x - x0).hypot(y - y0) < self.config.stuck_min_progress_m {
                return Some(self.replan(goal, purpose, map, frame));
            }
            self.checkpoint = (tick, x, y);
        }
        match self.follower.step(x, y, frame.pose.yaw) {
            Some(v) => Some(ExecOutput {
                mode: MotionMode::Velocity,
                vel: v,
                skill: SkillRequest::default(),
            }),
            // Path ended outside the region (cut path, drift): plan again.
            None => Some(self.replan(goal, purpose, map, frame)),
        }
    }

    fn replan(
        &mut self,
        goal: GoalRegion,
        purpose: Purpose,
        map: &Map,
        frame: &SensorFrame,
    ) -> ExecOutput {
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
        match self.navigate(goal, purpose, map, frame) {
            Some(out) => out,
            None => ExecOutput::stop(),
        }
    }

    fn arrived(
        &mut self,
        action: Action,
        purpose: Purpose,
        map: &Map,
        seen: &Sightings,
        frame: &SensorFrame,
    ) -> Option<ExecOutput> {
        match action {
            Action::Explore { .. } => {
                let _ = purpose;
                self.viewpoints += 1;
                Some(self.dwell(1, frame))
            }
            Action::Check { object, .. } => {
                if seen
                    .get(object.0)
                    .is_some_and(|s| s.flags & seen_flags::OPEN != 0)
                {
                    return Some(self.dwell(1, frame));
                }
                Some(self.request(SkillKind::Open, object.0, u16::MAX, frame))
            }
            Action::Grab { object, .. } => {
                let Some(s) = frame.visible.iter().find(|s| s.id == object.0) else {
                    // Out of sight from here (furniture or a teammate in the
                    // line of sight): look again from close by first.
                    let last = seen
                        .get(object.0)
                        .map(|s| (s.x, s.y))
                        .or_else(|| self.hint.position());
                    if let Some((x, y)) = last
                        && self.retargets < 2
                        && frame.pose.dist_xy(x, y) > CLOSE_LOOK_M + 0.1
                    {
                        self.retargets += 1;
                        let goal = GoalRegion::Point {
                            x,
                            y,
                            tol: CLOSE_LOOK_M,
                            room: map.room_at(x, y).and_then(|r| room_bounds(map, r)),
                        };
                        return self.navigate(goal, Purpose::Target, map, frame);
                    }
                    tracing::debug!(
                        tick = frame.header.tick,
                        x = frame.pose.x,
                        y = frame.pose.y,
                        room = frame.room,
                        object = object.0,
                        last_seen = ?seen.get(object.0).map(|s| (s.x, s.y, s.z, s.room, s.flags)),
                        visible = frame.visible.len(),
                        "grab target not in sight on arrival"
                    );
                    return Some(self.fail(FailReason::NotFound));
                };
                if s.flags & seen_flags::HELD_BY_OTHER != 0 {
                    return Some(self.fail(FailReason::HeldByOther));
                }
                if frame.pose.dist_xy(s.x, s.y) > REACH_M - 0.02 {
                    if self.retargets >= 3 {
                        return Some(self.fail(FailReason::Unreachable));
                    }
                    self.retargets += 1;
                    let g = self.reach_region(s.x, s.y, map);
                    return self.navigate(g, Purpose::Target, map, frame);
                }
                Some(self.request(SkillKind::Grasp, object.0, u16::MAX, frame))
            }
            Action::Put { object, class } | Action::Transport { object, class } => {
                fill_put_queue(&mut self.put_queue, frame, seen);
                let mode = put_mode(object.0, class, map, seen);
                let closed = map
                    .furniture(object.0)
                    .and_then(|f| catalog::class(ClassId(f.class)))
                    .is_some_and(|c| c.has(role::CLOSED));
                let known_open = seen
                    .get(object.0)
                    .is_some_and(|s| s.flags & seen_flags::OPEN != 0);
                if mode == PutMode::In && closed && !known_open && !self.opened {
                    return Some(self.request(SkillKind::Open, object.0, u16::MAX, frame));
                }
                self.next_put(object.0, mode, frame)
            }
            // PutIn, Wait and Replan never navigate.
            Action::PutIn { .. } | Action::Wait | Action::Replan => {
                Some(self.fail(FailReason::UnknownTarget))
            }
        }
    }

    fn next_put(
        &mut self,
        location: u16,
        mode: PutMode,
        frame: &SensorFrame,
    ) -> Option<ExecOutput> {
        // Skip anything no longer held (dropped, or put by an earlier request).
        while let Some(&id) = self.put_queue.first() {
            let held = frame.held.contains(&id) || frame.carried.contains(&id);
            if held {
                let kind = if mode == PutMode::On {
                    SkillKind::PutOn
                } else {
                    SkillKind::PutIn
                };
                return Some(self.request(kind, location, id, frame));
            }
            self.put_queue.remove(0);
        }
        Some(self.succeed())
    }

    fn skill_done(
        &mut self,
        action: Action,
        req: SkillRequest,
        result: SkillResult,
        map: &Map,
        seen: &Sightings,
        frame: &SensorFrame,
    ) -> Option<ExecOutput> {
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
        match (action, kind) {
            (Action::Check { object, .. }, SkillKind::Open) => {
                let open = seen
                    .get(object.0)
                    .is_some_and(|s| s.flags & seen_flags::OPEN != 0);
                if result == SkillResult::Ok || open {
                    // Look inside: one more frame so the contents are seen.
                    Some(self.dwell(1, frame))
                } else {
                    Some(self.fail(fail_reason(result)))
                }
            }
            (Action::Grab { object, .. }, SkillKind::Grasp) => {
                if result == SkillResult::Ok || frame.held.contains(&object.0) {
                    Some(self.succeed())
                } else {
                    Some(self.fail(fail_reason(result)))
                }
            }
            (Action::PutIn { .. }, _) => {
                if result == SkillResult::Ok {
                    Some(self.succeed())
                } else {
                    Some(self.fail(fail_reason(result)))
                }
            }
            (
                Action::Put { object, class } | Action::Transport { object, class },
                SkillKind::Open,
            ) => {
                if result != SkillResult::Ok {
                    return Some(self.fail(fail_reason(result)));
                }
                self.opened = true;
                let mode = put_mode(object.0, class, map, seen);
                self.next_put(object.0, mode, frame)
            }
            (Action::Put { object, class } | Action::Transport { object, class }, _) => {
                if result != SkillResult::Ok {
                    return Some(self.fail(fail_reason(result)));
                }
                if !self.put_queue.is_empty() {
                    self.put_queue.remove(0);
                }
                let mode = put_mode(object.0, class, map, seen);
                self.next_put(object.0, mode, frame)
            }
            _ => Some(self.fail(FailReason::SkillRejected)),
        }
    }

    fn dwell_done(
        &mut self,
        action: Action,
        map: &Map,
        seen: &Sightings,
        frame: &SensorFrame,
    ) -> Option<ExecOutput> {
        let _ = seen;
        match action {
            Action::Explore { room, .. } => {
                if self.coverage.fraction() >= self.config.explore_coverage
                    || self.viewpoints >= self.config.max_viewpoints
                {
                    self.explored_room = room.0;
                    return Some(self.succeed());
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
                    match self.navigate(goal, Purpose::Viewpoint, map, frame) {
                        None => return None,
                        Some(_) => {
                            // Unreachable spot: forget it and try another.
                            self.status = ActionStatus::Running;
                            self.reason = FailReason::None;
                            self.coverage.give_up(x, y);
                        }
                    }
                }
                self.explored_room = room.0;
                Some(self.succeed())
            }
            _ => Some(self.succeed()),
        }
    }
}

/// How to put onto/into a location, from its class roles.
fn put_mode(location: u16, class: ClassId, map: &Map, seen: &Sightings) -> PutMode {
    let class = map
        .furniture(location)
        .map(|f| ClassId(f.class))
        .or_else(|| seen.get(location).map(|s| ClassId(s.class)))
        .unwrap_or(class);
    match catalog::class(class) {
        Some(c) if c.has(role::CLOSED) || c.has(role::CARRY) => PutMode::In,
        _ => PutMode::On,
    }
}

/// Every held target plus the contents of a held carry-container; the
/// container itself stays in hand. Returns how many.
fn fill_put_queue(q: &mut heapless::Vec<u16, 5>, frame: &SensorFrame, seen: &Sightings) -> usize {
    q.clear();
    for &h in &frame.held {
        let carry = seen
            .get(h)
            .and_then(|s| catalog::class(ClassId(s.class)))
            .is_some_and(|c| c.has(role::CARRY));
        if h != u16::MAX && !carry {
            let _ = q.push(h);
        }
    }
    for &c in &frame.carried {
        if c != u16::MAX {
            let _ = q.push(c);
        }
    }
    // An empty carry-class object is itself something to deliver (a plate
    // is a household target and a carry-container).
    if frame.carried.iter().all(|&c| c == u16::MAX) {
        for &h in &frame.held {
            if h != u16::MAX && !q.contains(&h) {
                let _ = q.push(h);
            }
        }
    }
    q.len()
}

/// Bounds of room `id` as a goal restriction.
fn room_bounds(map: &Map, id: u8) -> Option<[f32; 4]> {
    map.room(id).map(|r| [r.min_x, r.min_y, r.max_x, r.max_y])
}

/// Maps a refused skill onto the reason the coordinator refines on.
pub fn fail_reason(r: SkillResult) -> FailReason {
    match r {
        SkillResult::HandsFull => FailReason::HandsFull,
        SkillResult::NotHeld => FailReason::NothingHeld,
        SkillResult::ContainerClosed => FailReason::ContainerClosed,
        SkillResult::ContainerFull => FailReason::ContainerFull,
        SkillResult::HeldByOther => FailReason::HeldByOther,
        SkillResult::UnknownObject => FailReason::UnknownTarget,
        SkillResult::OutOfReach => FailReason::Unreachable,
        SkillResult::Ok
        | SkillResult::None
        | SkillResult::WrongTarget
        | SkillResult::InvalidRequest => FailReason::SkillRejected,
    }
}
