//! What the shell knows of one robot of the team: its queued lockstep
//! reports, when it was last heard and how its reports are numbered, the
//! newest command sent to it, and its idle bookkeeping. One record per
//! robot, so nothing about a robot is kept in lists side by side; whether
//! it is lost is the planner's (`Planner::is_lost`), recorded once.

use shared_types::{ActionCommand, AgentReport};
use std::collections::VecDeque;
use std::time::Instant;

/// The shell's record of one robot.
#[derive(Clone, Debug, Default)]
pub(super) struct RobotRecord {
    /// Lockstep: reports not yet handled, in arrival (= tick) order.
    pub(super) pending: VecDeque<AgentReport>,
    /// Lockstep: the tick of its newest report.
    pub(super) last_tick: Option<u64>,
    /// Ticks spent waiting for a command (see `EpisodeOutcome::idle_frames`).
    pub(super) idle_frames: u64,
    /// The tick from which it has been waiting for a command.
    pub(super) idle_since: Option<u64>,
    /// When the shell began to see it waiting (the stuck-robot warning).
    pub(super) waiting_since: Option<Instant>,
    /// The newest command sent to it, and when: re-sent while its reports
    /// show it never took it up.
    pub(super) last_command: Option<(ActionCommand, Instant)>,
    /// When it was last heard.
    pub(super) heard_at: Option<Instant>,
    /// The `header.seq` of its newest report: a first one above 1, or a
    /// jump, means deltas were missed (resync), a drop means its agent
    /// restarted.
    pub(super) report_seq: Option<u64>,
}
