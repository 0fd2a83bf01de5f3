//! The planner's events as a recording keeps them (see
//! [`super::PlannerTap`]): what was asked of a reasoner, and why.

use crate::planner::Verdict;
use crate::reasoner::{ReasonerRequest, RequestKind};
use shared_types::{Action, ActionChain, ActionCommand, RobotId};

/// A dispatch with the robot's chain (intention, actions, cursor) as it
/// stands once the action left.
pub(super) fn dispatch_event(
    tick: u64,
    cmd: &ActionCommand,
    action: &Action,
    chain: Option<&ActionChain>,
) -> String {
    serde_json::json!({
        "event": "dispatch", "tick": tick, "robot": cmd.robot,
        "action": action.to_string(), "command_seq": cmd.command_seq,
        "iteration": cmd.chain_iteration,
        "intention": chain.map(|c| c.intention.clone()),
        "chain": chain.map(|c| c.actions.iter().map(ToString::to_string).collect::<Vec<_>>()),
        "cursor": chain.map(|c| c.cursor),
    })
    .to_string()
}

/// A decision validation made without a call (see [`crate::planner::Verdict`]).
pub(super) fn verdict_event(tick: u64, robot: RobotId, v: &Verdict) -> String {
    serde_json::json!({
        "event": "verdict", "tick": tick, "robot": robot.0,
        "verdict": v.kind(), "why": v.to_string(),
    })
    .to_string()
}

/// A command on the bus and its robot woken, `ns` after the event that
/// decided it: the sample the run's dispatch latency is made of, so a
/// recording's reader computes the same figure (`elhplan inspect`).
pub(super) fn published_event(tick: u64, robot: u8, seq: u32, ns: u64) -> String {
    serde_json::json!({
        "event": "published", "tick": tick, "robot": robot,
        "command_seq": seq, "dispatch_ns": ns,
    })
    .to_string()
}

/// A robot declared lost (with what it held) or rejoined.
pub(super) fn robot_event(what: &str, e: &super::RobotEvent) -> String {
    serde_json::json!({
        "event": what, "tick": e.tick, "robot": e.robot,
        "unix_ms": e.unix_ms, "held": e.held,
    })
    .to_string()
}

/// A reasoner call no longer needed.
pub(super) fn cancel_event(tick: u64, id: u64) -> String {
    serde_json::json!({"event": "cancel", "tick": tick, "id": id}).to_string()
}

/// A reasoner call as one JSON object: its stage, the robots asked and
/// the reason (the failed action, the conflict, the `replan` reached).
pub(super) fn ask_event(tick: u64, req: &ReasonerRequest) -> String {
    let robots: Vec<u8> = crate::llm::asked_robots(&req.kind)
        .iter()
        .map(|r| r.0)
        .collect();
    let why = match &req.kind {
        RequestKind::Construct { .. } => "no chain".to_string(),
        RequestKind::Refine { failed, reason, .. } => format!("{failed} failed: {reason}"),
        RequestKind::Insert { chain, .. } => format!("`replan` in \"{}\"", chain.intention),
        RequestKind::Resolve { conflict, .. } => conflict.clone(),
        RequestKind::NextAction { .. } => "one step".to_string(),
    };
    serde_json::json!({
        "event": "ask", "tick": tick, "id": req.id,
        "stage": format!("{:?}", req.kind.stage()).to_lowercase(),
        "robots": robots, "why": why,
    })
    .to_string()
}
