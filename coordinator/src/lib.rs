//! ELHPlan as a real-time coordinator: memory, Action Chains, validation and
//! refinement, reasoners, and the event loop that connects them to the bus.
//!
//! This is the deployable planner (`elhplan-coordinator`): it holds no
//! launcher, plotting or benchmark code; those live in the `harness` crate.

#![warn(missing_docs, unreachable_pub)]

pub mod exchange;
pub mod heuristic;
pub mod llm;
pub mod memory;
pub mod metrics;
pub mod planner;
pub mod prompt;
pub mod provenance;
pub mod reasoner;
pub mod runtime;
pub mod setup;
pub mod space;
pub mod synthetic;
pub mod tokens;
