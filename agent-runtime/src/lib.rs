//! ELHPlan agent runtime: one process per robot, between the HAL (the
//! simulator or a hardware bridge, seen only through `shared_types` messages)
//! and the coordinator. The control loop keeps its rate whatever the
//! coordinator and the LLM are doing.
//!
//! Layers, innermost first: the shared grid (`floorplan::grid`, used directly)
//! and [`nav`] (A* from `floorplan`, smoothing, follower),
//! [`executor`] (pure per-action state machine), [`agent::Agent`] (bus-free
//! core an in-process driver calls per tick), [`runtime::AgentRuntime`] (the
//! loop over the iceoryx2 bus, lockstep or realtime).

#![warn(missing_docs, unreachable_pub)]

pub mod agent;
pub mod config;
pub mod executor;
pub mod explore;
pub mod map;
pub mod nav;
/// Real-time scheduling (shared with the bridge).
pub use shared_types::rt;
pub mod runtime;
pub mod sightings;
pub mod stats;
#[cfg(any(test, feature = "testing"))]
pub mod testkit;

pub use agent::{Agent, AgentConfig, Counters};
pub use executor::{ExecConfig, Motion, Verdict};
pub use runtime::{
    AgentRuntime, ClockMode, LockstepHalf, RuntimeConfig, RuntimeError, StepOutcome,
};
pub use stats::{PeriodStats, Summary};
