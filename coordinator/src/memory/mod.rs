//! ELHPlan's Memory Module: the task goal, per-robot observation history,
//! the shared state estimate ŝ_t, and few-shot case retrieval.

pub mod state;

pub use state::*;
