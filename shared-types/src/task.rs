//! Task specifications: what a task file says. Seeds fill in whatever a file
//! leaves open, so a suite is a list of small, readable JSON files.

use crate::catalog::RoomKind;
use serde::{Deserialize, Serialize};

/// Which benchmark family (JSON: `"transport"` / `"household"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Suite {
    /// TDW-MAT-like.
    Transport,
    /// C-WAH-like.
    Household,
}

impl Suite {
    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Suite::Transport => "transport",
            Suite::Household => "household",
        }
    }
}

/// Goal relation in a task file (`"on"` / `"inside"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RelationSpec {
    /// On a furniture surface.
    On,
    /// Inside a container.
    Inside,
}

/// One goal predicate: `count` objects of `class` `relation` a `location` class.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct GoalPredicateSpec {
    /// `on` or `inside`.
    pub relation: RelationSpec,
    /// Object class to place (catalogue name).
    pub class: String,
    /// How many.
    pub count: u16,
    /// Class of the goal location (e.g. `bed`, `fridge`); the first such in the house.
    pub location: String,
}

/// How many targets and carry-containers to scatter in rooms of one kind.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct PlacementSpec {
    /// Room kind these numbers apply to (each room of that kind gets a share).
    pub room: RoomKind,
    /// Target objects placed there.
    #[serde(default)]
    pub targets: u16,
    /// Carry-containers placed there.
    #[serde(default)]
    pub containers: u16,
}

/// The house: a seed, and optionally the room kinds in order.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", default, deny_unknown_fields)]
pub struct HouseSpec {
    /// Seed for everything the file leaves open.
    pub seed: u64,
    /// Room kinds, in plan order (4-8); `None` lets the seed choose.
    pub rooms: Option<Vec<RoomKind>>,
    /// Layout family (0 or 1): the shape of the floor plan.
    pub family: u8,
}

/// A whole task, as written in a task file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct TaskSpec {
    /// Human-readable name, e.g. `transport-03`.
    pub name: String,
    /// Suite it belongs to.
    pub suite: Suite,
    /// The house.
    #[serde(default)]
    pub house: HouseSpec,
    /// Goal predicates.
    pub goal: Vec<GoalPredicateSpec>,
    /// Extra target classes scattered as distractors (not in the goal).
    #[serde(default)]
    pub distractors: Vec<String>,
    /// Carry-container classes placed in the house.
    #[serde(default)]
    pub carry_containers: Vec<String>,
    /// Where targets and containers go; `None` lets the seed choose.
    #[serde(default)]
    pub placement: Option<Vec<PlacementSpec>>,
    /// Fraction (0-1) of targets placed inside closed containers.
    #[serde(default)]
    pub inside_closed: f32,
    /// Robots in the team.
    pub robots: u8,
    /// Horizon in frames.
    pub horizon: u32,
}

impl TaskSpec {
    /// Reads a task file (JSON).
    pub fn from_json(text: &str) -> Result<TaskSpec, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// Total goal units (sum of counts).
    pub fn goal_units(&self) -> u32 {
        self.goal.iter().map(|g| g.count as u32).sum()
    }
}
