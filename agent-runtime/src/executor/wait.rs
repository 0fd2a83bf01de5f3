//! `[wait]`: hold still for a while (nothing useful to do now).
//!
//! Phases: `Begin` -> `Dwell` `WAIT_FRAMES` -> `Succeeded`.
//!
//! Budget: `WAIT_FRAMES + skill_timeout_frames`, so the dwell always ends
//! first. Fails: never, short of a bug (`Timeout`).

use super::ExecConfig;
use super::ExecOutput;
use super::base::Base;
use super::base::{ActionMachine, Inputs};
use shared_types::physical::WAIT_FRAMES;

/// The wait action (no state of its own).
#[derive(Debug)]
pub(super) struct Wait;

impl ActionMachine for Wait {
    fn budget(&self, config: &ExecConfig) -> u64 {
        WAIT_FRAMES as u64 + config.skill_timeout_frames
    }

    fn begin(&mut self, base: &mut Base, i: Inputs<'_>) -> Option<ExecOutput> {
        Some(base.dwell(WAIT_FRAMES as u64, i.frame))
    }
}
