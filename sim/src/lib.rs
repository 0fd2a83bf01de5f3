//! The ELHPlan household simulator: a rapier3d world (rooms, walls with door
//! gaps, furniture, containers, objects, kinematic robots), the procedural
//! house and task-suite generator, perception, skills, goal checks, SVG
//! pictures, and the server that offers all of it as the robot HAL over
//! iceoryx2 (lockstep or realtime).

#![warn(missing_docs, unreachable_pub)]

pub mod error;
pub mod goals;
pub mod grid;
pub mod house;
pub mod perception;
pub mod skills;
pub mod world;

pub use error::{SimError, TaskError};
pub use house::House;
pub mod metrics;
pub mod server;
pub mod stepper;
pub mod suite;
pub mod svg;

pub use world::{World, WorldConfig};

pub use metrics::EpisodeMetrics;
pub use server::{ClockMode, ServerConfig, SimServer};
pub use stepper::Stepper;
pub use suite::{TaskOverrides, TaskSource, load_task, parse_speedup, prepare_task, suite_tasks};
#[cfg(any(test, feature = "testing"))]
pub mod scripted;
