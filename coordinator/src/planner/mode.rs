//! What a planner mode means, in one place: its name (CLI, reports, serde),
//! its configuration, and the switches the cycle reads. Adding a mode is a
//! variant here plus its answers to the questions below.

use crate::reasoner::rules::DEFAULT_CHAIN_LEN;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Which planner runs: ELHPlan or one of the paper's baselines/ablations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlannerMode {
    /// Full ELHPlan.
    #[default]
    Elhplan,
    /// One reasoner call per action ("w/o Action Chain").
    Stepwise,
    /// Chains without intentions: conflicts only on identical next actions.
    NoIntention,
    /// Refinement replaces only the infeasible action.
    SingleActionRefine,
    /// No background re-validation of busy robots' chains.
    NoProactive,
}

impl PlannerMode {
    /// Every mode, in report order (benchmarks and tests iterate it).
    pub const ALL: [PlannerMode; 5] = [
        PlannerMode::Elhplan,
        PlannerMode::Stepwise,
        PlannerMode::NoIntention,
        PlannerMode::SingleActionRefine,
        PlannerMode::NoProactive,
    ];

    /// Kebab-case name, the one the CLI parses and reports print.
    pub const fn name(self) -> &'static str {
        match self {
            PlannerMode::Elhplan => "elhplan",
            PlannerMode::Stepwise => "stepwise",
            PlannerMode::NoIntention => "no-intention",
            PlannerMode::SingleActionRefine => "single-action-refine",
            PlannerMode::NoProactive => "no-proactive",
        }
    }

    /// The planner settings this mode runs with (the benchmark's defaults).
    pub fn config(self) -> PlannerConfig {
        PlannerConfig {
            mode: self,
            ..PlannerConfig::default()
        }
    }

    /// One reasoner call per action, no chains kept (the stepwise baseline).
    pub const fn stepwise(self) -> bool {
        matches!(self, PlannerMode::Stepwise)
    }

    /// Chains carry intentions, and conflicts are judged on whole chains
    /// (false: only identical next actions conflict).
    pub const fn with_intention(self) -> bool {
        !matches!(self, PlannerMode::NoIntention)
    }

    /// A refinement answer replaces only the infeasible action, not the
    /// rest of the chain.
    pub const fn refines_single_action(self) -> bool {
        matches!(self, PlannerMode::SingleActionRefine)
    }

    /// Busy robots' chains are re-validated in the background.
    pub const fn proactive(self) -> bool {
        !matches!(self, PlannerMode::Stepwise | PlannerMode::NoProactive)
    }
}

impl std::fmt::Display for PlannerMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown mode name; the message lists the names that parse.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("unknown planner mode `{0}` ({names})", names = mode_names())]
pub struct UnknownMode(pub String);

fn mode_names() -> String {
    let names: Vec<&str> = PlannerMode::ALL.iter().map(|m| m.name()).collect();
    names.join(", ")
}

impl std::str::FromStr for PlannerMode {
    type Err = UnknownMode;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let norm = s.trim().to_ascii_lowercase().replace('_', "-");
        PlannerMode::ALL
            .into_iter()
            .find(|m| m.name() == norm)
            .ok_or_else(|| UnknownMode(s.to_string()))
    }
}

/// Planner knobs (few on purpose).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct PlannerConfig {
    /// Baseline / ablation.
    pub mode: PlannerMode,
    /// Longest chain kept from an answer (and written by the fallback rules).
    pub max_chain_len: usize,
    /// Reasoner requests for one robot without a dispatch before the
    /// built-in rules decide for it (guarantees progress in lockstep).
    pub max_attempts: u32,
    /// Realtime only: a robot whose next action waits on a call takes a
    /// safe default (nearest unexplored room, else unchecked container)
    /// that the answer pre-empts (`planner/defaults.rs`). Off in lockstep
    /// whatever this says.
    pub wait_defaults: bool,
    /// Realtime only: a Chain Insertion is asked when the action before a
    /// chain's final `replan` starts, on the state predicted for its end
    /// (`planner/early.rs`). Off by default: measured, it bought little
    /// robot time for +40 % insertion calls (bench/RESULTS.md, round 5).
    /// Off in lockstep whatever this says.
    pub early_insertion: bool,
}

impl PlannerConfig {
    /// The settings `mode` runs with; the same as `mode.config()`.
    pub fn for_mode(mode: PlannerMode) -> PlannerConfig {
        mode.config()
    }
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            mode: PlannerMode::Elhplan,
            max_chain_len: DEFAULT_CHAIN_LEN,
            max_attempts: 3,
            wait_defaults: true,
            early_insertion: false,
        }
    }
}
