//! ELHPlan as a real-time coordinator: memory, Action Chains, validation and
//! refinement, reasoners, and the event loop that connects them to the bus.

pub mod memory;
pub mod reasoner;
