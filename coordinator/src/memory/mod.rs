//! ELHPlan's Memory Module: the task goal, per-robot observation history,
//! the shared state estimate ŝ_t, and few-shot case retrieval.

pub mod cases;
pub mod state;
pub mod update;

pub use cases::{Case, CaseLibrary};
pub use state::*;
pub use update::{ReportDelta, StateError};
