//! The executor: one state machine per high-level action. Pure: each call
//! takes the map, the sightings and one validated frame, and returns what
//! the base and arms should do. No bus, no clock; time is the frame tick.
//!
//! Every action ends in `Succeeded` or `Failed(reason)` within a frame
//! budget. A newer `command_seq` pre-empts; stale and duplicate commands are
//! ignored. Skill requests carry a fresh `seq` and are repeated until the
//! frame echoes it in `skill_seq`.
//!
//! Layout: this file is the public face and the tick loop; `base` runs the
//! phases every action shares (go with stuck detection, skill, dwell);
//! `machine` is the per-kind hook trait and its one dispatch; one file per
//! action kind (`explore`, `check`, `grab`, `put` for put and
//! transport, `put_in`, `wait`, `replan`) holds that action's phases,
//! preconditions, budget and failure reasons; `common` the helpers they
//! share.

mod base;
mod check;
mod common;
mod explore;
mod grab;
mod machine;
mod put;
mod put_in;
mod replan;
mod wait;

pub use common::fail_reason;

use crate::map::Map;
use crate::nav::Velocity;
use crate::sightings::Sightings;
use base::{Base, Hint, Inputs, Phase};
use machine::Machine;
use shared_types::{
    Action, ActionCommand, ActionStatus, FailReason, MotionMode, SensorFrame, SkillRequest,
};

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
    /// How the base is driven: velocities each frame, or the next waypoint
    /// of the path (a robot whose own navigation, Nav2, drives there).
    pub motion: Motion,
}

/// How the executor drives the base along a planned path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Motion {
    /// A world-frame velocity every frame (`MotionMode::Velocity`).
    #[default]
    Velocity,
    /// The path's next waypoint every frame (`MotionMode::Waypoint`): the
    /// HAL (or the robot's navigation stack) drives there itself.
    Waypoint,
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
            motion: Motion::Velocity,
        }
    }
}

/// What the executor wants this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecOutput {
    /// Stop, velocity or waypoint.
    pub mode: MotionMode,
    /// World-frame velocity (`Velocity`), or the waypoint in `vx, vy`
    /// (`Waypoint`); zero when stopped.
    pub vel: Velocity,
    /// Skill request (kind `None` when there is none).
    pub skill: SkillRequest,
}

impl ExecOutput {
    /// Stand still, no skill: what every phase but `Go` outputs.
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

/// The state machine of the current action.
#[derive(Debug)]
pub struct Executor {
    command_seq: u32,
    action: Option<Action>,
    /// State every action shares (status, phase, navigation).
    base: Base,
    /// The current action kind's own state.
    machine: Machine,
    stale: u64,
    accepted: u64,
}

impl Executor {
    /// An idle executor.
    pub fn new(config: ExecConfig) -> Executor {
        Executor {
            command_seq: 0,
            action: None,
            base: Base::new(config),
            machine: Machine::Idle,
            stale: 0,
            accepted: 0,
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
        self.machine = Machine::new(action);
        self.base.start(Hint {
            room: cmd.hint_room,
            x: cmd.hint_x,
            y: cmd.hint_y,
        });
        Verdict::Accepted
    }

    /// Status of the current command.
    pub fn status(&self) -> ActionStatus {
        self.base.status
    }

    /// Failure reason (`None` unless failed).
    pub fn reason(&self) -> FailReason {
        self.base.reason
    }

    /// The command the status is about (0 = none yet).
    pub fn command_seq(&self) -> u32 {
        self.command_seq
    }

    /// Room explored by the action that just succeeded, or `u8::MAX`.
    pub fn explored_room(&self) -> u8 {
        self.base.explored_room
    }

    /// The current action, if any.
    pub fn action(&self) -> Option<Action> {
        self.action
    }

    /// Whether the robot needs a new command (idle, succeeded or failed).
    pub fn needs_command(&self) -> bool {
        self.base.status != ActionStatus::Running
    }

    /// Stale or duplicate commands ignored so far.
    pub fn stale_commands(&self) -> u64 {
        self.stale
    }

    /// Replans made so far (stuck or moved target).
    pub fn replans(&self) -> u64 {
        self.base.nav_replans
    }

    /// The path being followed, for debugging and pictures.
    pub fn path(&self) -> &[(f32, f32)] {
        self.base.follower.waypoints()
    }

    /// One tick on a validated frame.
    pub fn step(&mut self, map: &Map, seen: &Sightings, frame: &SensorFrame) -> ExecOutput {
        let tick = frame.header.tick;
        let base = &mut self.base;
        if base.status != ActionStatus::Running {
            return ExecOutput::stop();
        }
        let Some(machine) = self.machine.get() else {
            return ExecOutput::stop();
        };
        let i = Inputs { map, seen, frame };
        let start = *base.start_tick.get_or_insert(tick);
        if tick.saturating_sub(start) > machine.budget(&base.config) {
            return base.fail(FailReason::Timeout);
        }
        machine.observe(i);
        // A phase change may need another pass in the same tick (arrive ->
        // skill); bounded so a logic slip cannot spin.
        for _ in 0..4 {
            let out = match base.phase {
                Phase::Finished => return ExecOutput::stop(),
                Phase::Begin => machine.begin(base, i),
                Phase::Go { goal } => base.go(machine, goal, i),
                Phase::Skill { req, sent_at } => base.skill(machine, req, sent_at, i),
                Phase::Dwell { until } => {
                    if tick < until {
                        return ExecOutput::stop();
                    }
                    machine.dwell_done(base, i)
                }
            };
            if let Some(out) = out {
                return out;
            }
        }
        ExecOutput::stop()
    }
}
