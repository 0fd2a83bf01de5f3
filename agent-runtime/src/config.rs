//! The agent loop's tunables: rates, timeouts and the scheduling class a
//! deployment sets on the command line and a test or bench sets in code.

use crate::agent::AgentConfig;
use shared_types::ClockMode;
use std::time::Duration;

/// Tunables of the loop (not `Copy`: the agent's site map rides along).
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeConfig {
    /// Lockstep or realtime.
    pub clock: ClockMode,
    /// Loop rate in realtime mode.
    pub rate_hz: f64,
    /// Report rate when nothing changes (realtime).
    pub heartbeat_hz: f64,
    /// Frames older than this make the robot hold still (realtime).
    pub frame_timeout: Duration,
    /// How long `new` waits for the latched task brief.
    pub brief_timeout: Duration,
    /// Granularity of blocking waits (checks the shutdown flag in between).
    pub poll: Duration,
    /// Lockstep: longest wait for a command before sending Stop for the tick.
    pub command_wait_timeout: Duration,
    /// Realtime: the last part of each period is spun, not slept.
    pub spin_margin: Duration,
    /// Realtime: also wake the sim after each motor command.
    pub wake_sim_realtime: bool,
    /// Realtime: ask the OS for `SCHED_FIFO` at this priority (1-99) and lock
    /// memory, so a loaded core cannot preempt the loop; `None` keeps the
    /// default scheduler. Refusal (no privilege) is logged, not fatal.
    pub realtime_priority: Option<i32>,
    /// Realtime: send the full known state this often (a coordinator that
    /// missed deltas catches up even if it never asks); `None`: only when a
    /// coordinator asks. Lockstep never sends one unasked (determinism).
    pub full_state_every: Option<Duration>,
    /// Realtime: hold still while a coordinator that was heard has been
    /// silent this long (no heartbeat, no command).
    pub coordinator_timeout: Duration,
    /// Lockstep: wake the coordinator with every report (`true`), or only
    /// when this robot waits for a command and leave the rest to the sim's
    /// status after the step. The in-process runner, which paces the sim on
    /// the ticks the coordinator handled, saves the wake-ups; processes keep
    /// them, so a coordinator starved of CPU still hears each robot promptly.
    pub wake_on_every_report: bool,
    /// Agent core tunables.
    pub agent: AgentConfig,
}

impl Default for RuntimeConfig {
    fn default() -> Self {
        RuntimeConfig {
            clock: ClockMode::Realtime,
            rate_hz: 100.0,
            heartbeat_hz: 5.0,
            frame_timeout: Duration::from_millis(500),
            brief_timeout: Duration::from_secs(30),
            poll: Duration::from_millis(50),
            command_wait_timeout: Duration::from_secs(3600),
            spin_margin: Duration::from_micros(1500),
            wake_sim_realtime: true,
            realtime_priority: None,
            full_state_every: Some(Duration::from_secs(10)),
            coordinator_timeout: Duration::from_millis(
                shared_types::command_flags::COORDINATOR_TIMEOUT_MS,
            ),
            wake_on_every_report: true,
            agent: AgentConfig::default(),
        }
    }
}
