//! ELHPlan as a real-time coordinator: memory, Action Chains, validation and
//! refinement, reasoners, and the event loop that connects them to the bus.

pub mod bench;
pub mod episode;
pub mod figures;
pub mod heuristic;
pub mod launch;
pub mod llm;
pub mod memory;
pub mod metrics;
pub mod planner;
pub mod prompt;
pub mod reasoner;
pub mod runtime;
pub mod space;
pub mod tokens;
