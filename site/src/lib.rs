//! One job: a site (a real building) as the rest of the system sees it.
//! [`semantic`] reads and checks the semantic file against its
//! [`map`] (a ROS `map_server` occupancy grid); [`brief`] turns a checked
//! site into the `TaskBrief` the agents and the coordinator plan on, with
//! the object ids a ROS 2 provider gives what its detector sees.

pub mod brief;
pub mod map;
pub mod semantic;

pub use brief::SiteIds;
pub use semantic::{Site, SiteError, SiteFile, check};
