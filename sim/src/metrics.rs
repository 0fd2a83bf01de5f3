//! Per-episode metrics, written as JSON at the end of a run.

use crate::world::World;
use serde::Serialize;
use shared_types::task::Suite;

/// What one episode achieved; TR for transport, SS (frames to finish) for household.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    /// Task name.
    pub task: String,
    /// Suite name.
    pub suite: &'static str,
    /// House seed.
    pub seed: u64,
    /// Team size.
    pub robots: usize,
    /// Horizon, frames.
    pub horizon: u32,
    /// Frames simulated.
    pub frames: u64,
    /// Goal units satisfied at the end.
    pub satisfied: u16,
    /// Goal units in total.
    pub total: u16,
    /// Transport rate: satisfied / total (transported / targets for transport).
    pub transport_rate: f32,
    /// Frame at which every goal first held (`None` if never): SS.
    pub finished_frame: Option<u32>,
    /// Metres moved per robot.
    pub distance_m: Vec<f32>,
    /// Metres moved, all robots (MD).
    pub total_distance_m: f32,
    /// Skill requests run.
    pub skills_run: u64,
    /// Skill requests that succeeded.
    pub skills_ok: u64,
    /// Motor commands rejected by `validate()`.
    pub invalid_commands: u64,
    /// Robot-ticks without a command (stalls and late robots, held still).
    pub missing_commands: u64,
    /// Ticks on which some robot stalled past the timeout (server only).
    pub stalls: u64,
    /// Commands dropped because they were for an older tick (server only).
    pub stale_commands: u64,
    /// Motor commands that expired and stopped their robot (deadman), all
    /// robots (server only; zero in a healthy lockstep episode).
    pub deadman_stops: u64,
    /// Ticks simulated while an operator stop was engaged (server only).
    pub estop_ticks: u64,
    /// Wall-clock seconds of the episode.
    pub wall_s: f64,
}

impl EpisodeMetrics {
    /// Metrics of the world as it stands now.
    pub fn from_world(world: &World, wall_s: f64) -> EpisodeMetrics {
        let st = world.status();
        let house = world.house();
        let distance_m: Vec<f32> = world.robots().iter().map(|r| r.distance).collect();
        let stats = world.stats();
        EpisodeMetrics {
            task: house.name.clone(),
            suite: match house.suite {
                Suite::Transport => "transport",
                Suite::Household => "household",
            },
            seed: house.seed,
            robots: world.robot_count(),
            horizon: house.horizon,
            frames: world.tick(),
            satisfied: st.satisfied,
            total: st.total,
            transport_rate: if st.total == 0 {
                0.0
            } else {
                st.satisfied as f32 / st.total as f32
            },
            finished_frame: (st.finished_tick != u32::MAX).then(|| st.finished_tick + 1),
            total_distance_m: distance_m.iter().sum(),
            distance_m,
            skills_run: stats.skills_run,
            skills_ok: stats.skills_ok,
            invalid_commands: stats.invalid_commands,
            missing_commands: stats.missing_commands,
            stalls: 0,
            stale_commands: 0,
            deadman_stops: 0,
            estop_ticks: 0,
            wall_s,
        }
    }
}
