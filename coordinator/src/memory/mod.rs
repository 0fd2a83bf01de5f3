//! ELHPlan's Memory Module: the task goal, per-robot observation history
//! and the shared state estimate ŝ_t. (Few-shot case retrieval moved to
//! `prompt::cases`: it decides what a prompt shows, not what ŝ_t holds.)

pub mod state;
pub mod update;

pub use state::*;
pub use update::{ReportDelta, StateError};
