//! The static part of every prompt: the template files of `prompts/`
//! (embedded at build time, each overridable from `ELHPLAN_PROMPTS_DIR`)
//! and the system message of a stage, byte-identical across its calls so a
//! server can cache it.

use crate::reasoner::Stage;
use std::path::PathBuf;
use std::sync::OnceLock;

/// Environment variable naming a directory that overrides embedded prompt files.
pub const PROMPTS_DIR_ENV: &str = "ELHPLAN_PROMPTS_DIR";

/// Reads `rel` (e.g. `cases/x.txt`) from the override directory if set and
/// present, else returns the embedded text.
pub(super) fn prompt_text(rel: &str, embedded: &'static str) -> String {
    std::env::var_os(PROMPTS_DIR_ENV)
        .map(|d| PathBuf::from(d).join(rel))
        .and_then(|p| std::fs::read_to_string(p).ok())
        .unwrap_or_else(|| embedded.to_string())
}

/// Fills the common prompt's physical placeholders from
/// `shared_types::physical` (what the HAL enforces), so the prompt cannot
/// drift from the robots: `{speed_mps}`, `{reach_m}`, `{container_capacity}`.
/// The same text for every stage and planner mode.
pub(super) fn physical_facts(text: &str) -> String {
    use shared_types::physical::{CONTAINER_CAPACITY, REACH_M, ROBOT_SPEED_MPS};
    text.replace("{speed_mps}", &format!("{ROBOT_SPEED_MPS}"))
        .replace("{reach_m}", &format!("{REACH_M}"))
        .replace("{container_capacity}", &CONTAINER_CAPACITY.to_string())
}

struct Templates {
    common: String,
    stages: [String; 5],
}

fn templates() -> &'static Templates {
    static T: OnceLock<Templates> = OnceLock::new();
    T.get_or_init(|| Templates {
        common: physical_facts(&prompt_text(
            "common.txt",
            include_str!("../../../prompts/common.txt"),
        )),
        stages: [
            prompt_text(
                "construction.txt",
                include_str!("../../../prompts/construction.txt"),
            ),
            prompt_text(
                "refinement.txt",
                include_str!("../../../prompts/refinement.txt"),
            ),
            prompt_text(
                "insertion.txt",
                include_str!("../../../prompts/insertion.txt"),
            ),
            prompt_text(
                "conflict.txt",
                include_str!("../../../prompts/conflict.txt"),
            ),
            prompt_text(
                "stepwise.txt",
                include_str!("../../../prompts/stepwise.txt"),
            ),
        ],
    })
}

fn stage_index(stage: Stage) -> usize {
    Stage::ALL.iter().position(|s| *s == stage).unwrap_or(0)
}

/// The static system message of a stage.
pub fn system_text(stage: Stage) -> String {
    let t = templates();
    format!(
        "{}\n{}",
        t.common.trim_end(),
        t.stages[stage_index(stage)].trim_end()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_common_prompt_states_the_physical_constants() {
        let t = system_text(Stage::ALL[0]);
        assert!(t.contains("Robots move at 0.5 m/s"), "{t}");
        assert!(t.contains("within 1.2 m"), "{t}");
        assert!(t.contains("up to 3 more objects"), "{t}");
        assert!(!t.contains('{') || !t.contains("{speed_mps}"), "{t}");
        for stage in Stage::ALL {
            assert!(system_text(stage).starts_with(&templates().common.trim_end().to_string()));
        }
    }
}
