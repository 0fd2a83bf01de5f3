//! The experiment harness around the deployable planner: one episode end to
//! end (processes, ordering, teardown, results), many episodes as a
//! benchmark, and the figures made from them. It may link the simulator;
//! the `coordinator` crate, which deployments link, never does.

#![warn(missing_docs, unreachable_pub)]

pub mod bagplay;
pub mod bench;
mod coordinator_task;
pub mod episode;
pub mod estop_watch;
pub mod fault_table;
pub mod faults;
pub mod figures;
mod hal_check;
pub mod inproc;
pub mod latency;
pub mod launch;
pub mod paired;
pub mod prepare;
pub mod recording;
pub mod result;
pub mod robustness;
pub mod spec;
pub mod supervise;
