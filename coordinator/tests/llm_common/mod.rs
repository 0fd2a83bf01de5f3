//! Helpers shared by the LLM tests: a small hand-built ŝ_t, requests, a
//! fixed fallback reasoner, and a fast-retrying config for a mock server.
#![allow(dead_code)]

use coordinator::llm::{CoreCodec, LlmConfig, LlmReasoner, StructuredOutput};
use coordinator::memory::{
    FixtureBelief, GoalBelief, ObjectBelief, RobotBelief, RoomBelief, StateEstimate,
};
use coordinator::prompt::CaseLibrary;
use coordinator::reasoner::{
    BoxFuture, ChainProposal, Reasoner, ReasonerAnswer, ReasonerError, ReasonerRequest,
    RequestKind, Usage,
};
use shared_types::catalog::{RoomKind, class_id};
use shared_types::{ObjectId, RobotId, RoomId};
use std::sync::Arc;

pub fn class(name: &str) -> shared_types::ClassId {
    class_id(name).unwrap_or_else(|| panic!("class {name} in catalogue"))
}

/// Kitchen (0) with fridge 5 and apple 23; living room (1) with dinner table 7;
/// goal: the apple on the dinner table.
pub fn state() -> StateEstimate {
    let mut s = StateEstimate {
        tick: 10,
        horizon: 3000,
        ..StateEstimate::default()
    };
    s.rooms = vec![
        RoomBelief {
            id: RoomId(0),
            kind: RoomKind::Kitchen,
            bounds: [0.0, 0.0, 4.0, 4.0],
            explored: true,
        },
        RoomBelief {
            id: RoomId(1),
            kind: RoomKind::Livingroom,
            bounds: [4.0, 0.0, 8.0, 4.0],
            explored: false,
        },
    ];
    s.fixtures.insert(
        ObjectId(5),
        FixtureBelief {
            id: ObjectId(5),
            class: class("fridge"),
            room: RoomId(0),
            bounds: [0.0, 0.0, 0.5, 0.5],
            is_container: true,
            open: false,
            checked: false,
        },
    );
    s.fixtures.insert(
        ObjectId(7),
        FixtureBelief {
            id: ObjectId(7),
            class: class("dinnertable"),
            room: RoomId(1),
            bounds: [5.0, 1.0, 6.0, 2.0],
            is_container: false,
            open: false,
            checked: false,
        },
    );
    s.objects.insert(
        ObjectId(23),
        ObjectBelief {
            id: ObjectId(23),
            class: class("apple"),
            room: Some(RoomId(0)),
            pos: [1.0, 1.0, 0.9],
            inside: None,
            on: None,
            held_by: None,
            at_goal: false,
            last_seen: 9,
            lost: false,
        },
    );
    s.goals = vec![GoalBelief {
        inside: false,
        class: class("apple"),
        count: 1,
        location: ObjectId(7),
        done: Vec::new(),
    }];
    s.robots = vec![
        RobotBelief {
            id: RobotId(0),
            ..RobotBelief::default()
        },
        RobotBelief {
            id: RobotId(1),
            ..RobotBelief::default()
        },
    ];
    s
}

/// A construction request for robots 0 and 1.
pub fn construct(id: u64) -> ReasonerRequest {
    ReasonerRequest {
        id,
        kind: RequestKind::Construct {
            robots: vec![RobotId(0), RobotId(1)],
        },
        state: Arc::new(state()),
        chains: vec![None, None],
        with_intention: true,
    }
}

/// A valid Template-1 answer for [`construct`].
pub fn valid_construction() -> String {
    serde_json::json!({
        "reason": "robot 0 fetches the apple, robot 1 explores",
        "robot_id_task_pairs": [
            {"robot_id": "0", "intention": "put the apple on the table",
             "action_chain": ["[gograb] <apple> (23)", "[goput] <dinnertable> (7)"]},
            {"robot_id": "1", "intention": "explore the living room",
             "action_chain": ["[goexplore] <livingroom> (1)", "replan"]}
        ]
    })
    .to_string()
}

/// The same answer with a hallucinated id and a verb outside the grammar.
pub fn hallucinated_construction() -> String {
    serde_json::json!({
        "reason": "oops",
        "robot_id_task_pairs": [
            {"robot_id": "0", "intention": "grab",
             "action_chain": ["[gograb] <apple> (99)"]},
            {"robot_id": "1", "intention": "fly",
             "action_chain": ["[teleport] <moon> (1)"]}
        ]
    })
    .to_string()
}

/// Always answers "robot r waits"; stands in for the heuristic fallback.
pub struct WaitReasoner;

impl Reasoner for WaitReasoner {
    fn name(&self) -> String {
        "wait".into()
    }

    fn call(&self, req: ReasonerRequest) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>> {
        Box::pin(async move {
            let robots = match &req.kind {
                RequestKind::Construct { robots } => robots.clone(),
                RequestKind::Resolve { robots, .. } => robots.to_vec(),
                RequestKind::Refine { robot, .. }
                | RequestKind::Insert { robot, .. }
                | RequestKind::NextAction { robot } => vec![*robot],
            };
            Ok(ReasonerAnswer {
                proposals: robots
                    .into_iter()
                    .map(|robot| ChainProposal {
                        robot,
                        intention: "wait for news".into(),
                        actions: vec![shared_types::Action::Wait],
                    })
                    .collect(),
                reason: "fallback".into(),
                usage: Usage {
                    prompt_tokens: 1000,
                    completion_tokens: 10,
                    cached_prompt_tokens: 0,
                    estimated: true,
                },
                ..ReasonerAnswer::default()
            })
        })
    }
}

/// A config for a mock at `base_url`: short timeout, fast backoff, no key.
pub fn config(base_url: &str) -> LlmConfig {
    LlmConfig {
        api_key: None,
        timeout_ms: 2_000,
        backoff_base_ms: 5,
        backoff_cap_ms: 20,
        structured_output: StructuredOutput::JsonSchema,
        ..LlmConfig::for_server(base_url, "mock-model")
    }
}

/// An LLM reasoner on the core's codec with [`WaitReasoner`] as fallback.
pub fn reasoner(cfg: LlmConfig) -> LlmReasoner {
    match LlmReasoner::new(
        cfg,
        Arc::new(CoreCodec::new(Arc::new(CaseLibrary::load()))),
        Some(Arc::new(WaitReasoner)),
    ) {
        Ok(r) => r,
        Err(e) => panic!("reasoner: {e}"),
    }
}
