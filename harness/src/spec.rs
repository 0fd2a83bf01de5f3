//! What defines an episode, as data: the task ([`TaskRef`]), the
//! [`EpisodeSpec`] a runner executes, and the version string results carry.
//! Kept apart from the runners so results, checks and preparation can name
//! an episode without depending on how it is run.

use coordinator::planner::PlannerConfig;
use coordinator::runtime::ClockMode;
use serde::{Deserialize, Serialize};
use shared_types::task::Suite;
use std::path::PathBuf;
use std::time::Duration;

/// Which task to run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskRef {
    /// A task file (JSON, see the README).
    File(PathBuf),
    /// Task `index` of a built-in suite.
    Suite {
        /// The suite.
        suite: Suite,
        /// Index in it.
        index: usize,
    },
    /// A site (a ROS map plus a semantic file): a real building, rehearsed.
    Site(PathBuf),
}

impl TaskRef {
    /// Short label for reports.
    pub fn label(&self) -> String {
        match self {
            TaskRef::File(p) => p.file_stem().map_or_else(
                || p.display().to_string(),
                |s| s.to_string_lossy().into_owned(),
            ),
            TaskRef::Suite { suite, index } => format!("{}-{index:02}", suite.name()),
            TaskRef::Site(p) => format!(
                "site-{}",
                p.parent()
                    .and_then(|d| d.file_name())
                    .map_or_else(|| "site".into(), |s| s.to_string_lossy().into_owned())
            ),
        }
    }

    /// The site file of a site task: the HAL provider serves it and every
    /// agent lays its occupancy map over the brief's grid.
    pub fn site(&self) -> Option<&std::path::Path> {
        match self {
            TaskRef::Site(p) => Some(p),
            TaskRef::File(_) | TaskRef::Suite { .. } => None,
        }
    }

    /// What each agent process is told of the task: `--site FILE` on a site
    /// (the brief carries its map's digest, and the agent refuses without
    /// the map), nothing for a generated house.
    pub(crate) fn agent_args(&self) -> Vec<String> {
        self.site()
            .map(|p| vec!["--site".into(), p.display().to_string()])
            .unwrap_or_default()
    }

    pub(crate) fn sim_args(&self) -> Vec<String> {
        match self {
            TaskRef::File(p) => vec!["--task".into(), p.display().to_string()],
            TaskRef::Site(p) => vec!["--site".into(), p.display().to_string()],
            TaskRef::Suite { suite, index } => {
                vec![
                    "--suite".into(),
                    suite.name().into(),
                    "--index".into(),
                    index.to_string(),
                ]
            }
        }
    }
}

/// Everything that defines one episode.
#[derive(Clone, Debug)]
pub struct EpisodeSpec {
    /// The task.
    pub task: TaskRef,
    /// Team size.
    pub robots: u8,
    /// Seed override (trials vary it); `None` keeps the task's.
    pub seed: Option<u64>,
    /// Horizon override in frames (`--horizon`); `None` keeps the task's.
    pub horizon: Option<u32>,
    /// Trial number (for reports).
    pub trial: u32,
    /// Planner settings.
    pub planner: PlannerConfig,
    /// Clock mode.
    pub clock: ClockMode,
    /// Directory for this episode's files (logs, SVG, sim metrics).
    pub out_dir: PathBuf,
    /// Wall-clock limit for the whole episode.
    pub timeout: Duration,
    /// Realtime speed-up factor passed to the sim.
    pub speedup: f32,
    /// More flags for the sim (e.g. `--stall-timeout-s 0.5`).
    pub extra_sim_args: Vec<String>,
    /// What happens to an agent (or the coordinator) that ends before the
    /// episode does (process runner only).
    pub supervision: crate::supervise::Supervision,
    /// Faults to inject (process runner only; see [`crate::faults`]).
    pub faults: Vec<crate::faults::Fault>,
    /// Record every sample of the run into this MCAP file (`--record`).
    pub record: Option<PathBuf>,
    /// Serve this recording's frames instead of simulating (`elhplan
    /// replay`; in-process runner only).
    pub replay: Option<std::sync::Arc<record::Recorded>>,
    /// How the agents drive their bases (`--agent-motion`): velocities, or
    /// waypoints the HAL drives to (rehearsing robots whose own navigation,
    /// Nav2, will drive them).
    pub agent_motion: agent_runtime::Motion,
}

/// Version string written into every result.
pub fn version() -> String {
    format!(
        "elhplan-rs {}, schema {}",
        env!("CARGO_PKG_VERSION"),
        shared_types::SCHEMA_VERSION
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_site_task_hands_its_agents_the_site() {
        let site = TaskRef::Site(PathBuf::from("sites/example/site.json"));
        assert_eq!(site.agent_args(), ["--site", "sites/example/site.json"]);
        assert_eq!(site.agent_args()[1], site.sim_args()[1]);
        let suite = TaskRef::Suite {
            suite: Suite::Household,
            index: 0,
        };
        assert!(suite.agent_args().is_empty() && suite.site().is_none());
        assert!(
            TaskRef::File(PathBuf::from("t.json"))
                .agent_args()
                .is_empty()
        );
    }
}
