//! The floor plan as every participant may know it, built from the latched
//! [`shared_types::TaskBrief`] alone (rooms, doors, static furniture), so a
//! robot's runtime and the planner agree on where a robot can go:
//!
//! * [`grid`]: the inflated occupancy grid (walls with door gaps, furniture),
//! * [`astar`]: grid A* from a point into a goal region,
//! * [`distance`]: metres a robot travels between two points or rooms,
//!   through doors, with a cache for the planner's path costs,
//! * [`doors`]: the planner's path costs between any two points, from
//!   door-to-door legs measured once per map.
//!
//! It depends on `shared-types` only, never on the simulator: a hardware
//! bridge that publishes the same brief gives the same floor plan.

#![warn(missing_docs, unreachable_pub)]

pub mod astar;
pub mod distance;
pub mod doors;
pub mod grid;

pub use astar::{GoalRegion, NavError, plan};
pub use distance::{TravelCache, travel_distance};
pub use doors::DoorGraph;
pub use grid::{Grid, GridError};

#[cfg(test)]
pub(crate) mod testmaps;
