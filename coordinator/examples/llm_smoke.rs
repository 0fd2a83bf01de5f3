//! Smoke test of the LLM reasoner against a real server (not run by CI):
//!
//! ```sh
//! scripts/serve-local-llm.sh --port 8080
//! OPENAI_BASE_URL=http://127.0.0.1:8080/v1 ELHPLAN_LLM_MODEL=smollm2-135m \
//!     cargo run -p coordinator --example llm_smoke
//! ```
//!
//! Sends one request of each kind on a small hand-built ŝ_t through the
//! core's prompts and prints latency, tokens and the repair/fallback notes.

#[path = "../tests/llm_common/mod.rs"]
mod llm_common;

use coordinator::llm::{LlmConfig, LlmReasoner};
use coordinator::reasoner::{Reasoner, ReasonerRequest, RequestKind};
use shared_types::{Action, ActionChain, RobotId, SubGoal};

#[tokio::main(flavor = "current_thread")]
async fn main() -> anyhow::Result<()> {
    shared_types::logging::init_logging("warn");
    let cfg = LlmConfig::default();
    println!("config: {cfg:?}");
    let r = LlmReasoner::with_core(cfg)?;
    let base = llm_common::construct(1);
    let chain = ActionChain::new("explore", SubGoal::default(), vec![Action::Replan], 1);
    let reqs = vec![
        base.clone(),
        ReasonerRequest {
            id: 2,
            kind: RequestKind::Insert {
                robot: RobotId(0),
                chain,
            },
            ..base.clone()
        },
        ReasonerRequest {
            id: 3,
            kind: RequestKind::NextAction { robot: RobotId(1) },
            ..base
        },
    ];
    for req in reqs {
        let stage = req.kind.stage();
        let ans = r.call(req).await?;
        println!(
            "{:<12} latency {:>6} ms  prompt {:>5}  completion {:>4}  cached {:>5}  calls {}  retries {}  json_valid {}  repaired {}  fell_back {}",
            stage.name(),
            ans.latency.as_millis(),
            ans.usage.prompt_tokens,
            ans.usage.completion_tokens,
            ans.usage.cached_prompt_tokens,
            ans.notes.calls,
            ans.notes.retries,
            ans.notes.json_valid,
            ans.notes.repaired,
            ans.notes.fell_back,
        );
        for p in &ans.proposals {
            println!(
                "    robot {}: {:?}  ({})",
                p.robot.0, p.actions, p.intention
            );
        }
    }
    Ok(())
}
