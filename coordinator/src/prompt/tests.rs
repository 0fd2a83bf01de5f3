//! Prompt tests: the static prefix, the two views, every answer shape, and
//! the golden hash that proves the rendering byte for byte.

use super::*;
use crate::memory::StateEstimate;
use crate::planner::testkit::{self, Rep, seen};
use crate::reasoner::ChainProposal;
use serde_json::json;
use shared_types::{ActionChain, ObjectId, RoomId, SuiteKind};
use std::sync::Arc;

fn req(kind: RequestKind, sights: &[shared_types::SeenObject]) -> ReasonerRequest {
    let mut s = StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 2, 1)).unwrap();
    s.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).sees(sights).0)
        .unwrap();
    ReasonerRequest {
        id: 1,
        kind,
        state: Arc::new(s),
        chains: vec![None, None],
        with_intention: true,
    }
}

#[test]
fn static_prefix_is_identical_across_states() {
    let lib = CaseLibrary::load();
    let k = RequestKind::Construct {
        robots: vec![RobotId(0), RobotId(1)],
    };
    let a = render(&req(k.clone(), &[]), &lib);
    let b = render(
        &req(
            k,
            &[seen(10, "apple", 0, 1.0, 1.0), seen(11, "pen", 0, 2.0, 2.0)],
        ),
        &lib,
    );
    assert_eq!(a.system, b.system);
    assert_ne!(a.user, b.user);
    assert!(a.system.contains("[gograb] <object> (id)"));
    assert!(a.system.contains("robot_id_task_pairs"));
    assert!(b.user.contains("apple (10)"));
    assert!(b.user.contains("## Action space of robot 0"));
    assert!(
        a.user.contains("## Examples"),
        "unexplored rooms select a case"
    );
    assert_eq!(a.schema["required"][1], "robot_id_task_pairs");
    for st in Stage::ALL {
        assert_eq!(schema(st)["type"], "object");
    }
}

#[test]
fn insertion_renders_the_local_view_with_a_static_prefix() {
    let lib = CaseLibrary::load();
    let k = RequestKind::Insert {
        robot: RobotId(0),
        chain: ActionChain::default(),
    };
    let a = render(&req(k.clone(), &[]), &lib);
    let b = render(&req(k, &[seen(10, "apple", 0, 1.0, 1.0)]), &lib);
    assert_eq!(a.system, b.system);
    assert_eq!(a.system, system_text(Stage::Insertion));
    assert!(b.user.contains("## Robot 0"), "{}", b.user);
    assert!(!b.user.contains("## Robots"), "no team state: {}", b.user);
    assert!(b.user.contains("## Action space of robot 0"));
    assert!(!b.user.contains("## Action space of robot 1"));
    let global = render(
        &req(
            RequestKind::Construct {
                robots: vec![RobotId(0), RobotId(1)],
            },
            &[seen(10, "apple", 0, 1.0, 1.0)],
        ),
        &lib,
    );
    assert!(global.user.contains("## Robots"));
    let state_part = |u: &str| u[u.find("## Goal").unwrap_or(0)..].len();
    assert!(
        state_part(&b.user) < state_part(&global.user),
        "local {} vs global {}",
        b.user.len(),
        global.user.len()
    );
}

/// FNV-1a, 64 bit: a hash that no Rust release changes.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Planner situations from the testkit: a fresh transport team, the same
/// team mid-episode (sightings, chains with intentions, a held object, a
/// barred action, history) and a household team with closed containers.
fn golden_requests() -> Vec<ReasonerRequest> {
    let (r0, r1) = (RobotId(0), RobotId(1));
    let mut fresh =
        StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 2, 1)).unwrap();
    fresh.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).0).unwrap();
    fresh.apply_report(&Rep::new(1, 1, 1, 7.0, 2.0).0).unwrap();
    let mut mid = fresh.clone();
    mid.apply_report(
        &Rep::new(0, 40, 0, 1.5, 1.5)
            .sees(&[
                seen(10, "apple", 0, 1.0, 1.0),
                seen(11, "apple", 0, 4.0, 4.0),
                seen(12, "pen", 0, 2.0, 2.0),
                seen(20, "wicker_basket", 0, 1.5, 2.0),
            ])
            .explored(0)
            .0,
    )
    .unwrap();
    mid.apply_report(&Rep::new(1, 41, 1, 6.0, 1.0).held(Some(12), None).0)
        .unwrap();
    let grab = |id: u16, class: &str| shared_types::Action::Grab {
        object: ObjectId(id),
        class: testkit::cls(class),
    };
    mid.bar(r0, grab(11, "apple"));
    mid.robots[1].doing = Some(grab(12, "pen"));
    let mut household =
        StateEstimate::from_brief(&testkit::brief(SuiteKind::Household, 2, 1, 1)).unwrap();
    household
        .apply_report(
            &Rep::new(0, 5, 1, 7.5, 3.0)
                .sees(&[seen(15, "pen", 1, 6.0, 1.0)])
                .0,
        )
        .unwrap();
    household
        .apply_report(&Rep::new(1, 5, 2, 12.0, 1.0).explored(2).0)
        .unwrap();
    let explore = |room: u8| shared_types::Action::Explore {
        room: RoomId(room),
        kind: fresh.rooms[room as usize].kind,
    };
    let put_bed = shared_types::Action::Put {
        object: ObjectId(0),
        class: testkit::cls("bed"),
    };
    let mut c0 = ActionChain::new(
        "fetch the apples",
        shared_types::SubGoal::default(),
        vec![
            grab(10, "apple"),
            grab(11, "apple"),
            put_bed,
            shared_types::Action::Replan,
        ],
        3,
    );
    c0.advance();
    let c1 = ActionChain::new(
        "search the kitchen",
        shared_types::SubGoal::default(),
        vec![explore(1), shared_types::Action::Replan],
        4,
    );
    let kinds = |c0: &ActionChain, c1: &ActionChain| {
        vec![
            RequestKind::Construct {
                robots: vec![r0, r1],
            },
            RequestKind::Construct { robots: vec![r1] },
            RequestKind::Refine {
                robot: r0,
                chain: c0.clone(),
                failed: grab(11, "apple"),
                reason: "the robot reported failure: not found".into(),
            },
            RequestKind::Insert {
                robot: r1,
                chain: c1.clone(),
            },
            RequestKind::Resolve {
                robots: [r0, r1],
                chains: [c0.clone(), c1.clone()],
                conflict: "both chains explore room (1)".into(),
            },
            RequestKind::NextAction { robot: r1 },
        ]
    };
    let mut out = Vec::new();
    for (state, chains) in [
        (fresh, vec![None, None]),
        (mid, vec![Some(c0.clone()), Some(c1.clone())]),
        (household, vec![None, Some(c1.clone())]),
    ] {
        let state = Arc::new(state);
        for kind in kinds(&c0, &c1) {
            for with_intention in [true, false] {
                out.push(ReasonerRequest {
                    id: out.len() as u64,
                    kind: kind.clone(),
                    state: state.clone(),
                    chains: chains.clone(),
                    with_intention,
                });
            }
        }
    }
    out
}

/// Every stage's prompt for the golden situations, byte for byte: system,
/// user and schema. The hash was recorded before `prompt.rs` was split
/// into `prompt/`; change it only for a prompt change made on purpose
/// (the common prompt states speed, reach and capacity from
/// `shared_types::physical`; last: a refinement of the next action says it
/// may be answered by choice, issue 28 item 4).
/// `ELHPLAN_GOLDEN_DUMP=<file>` writes the rendered text for a diff.
#[test]
fn rendered_prompts_match_the_recorded_golden_hash() {
    let lib = CaseLibrary::load();
    let mut all = String::new();
    for req in golden_requests() {
        let p = render(&req, &lib);
        let _ = write!(
            all,
            "=== request {} ({:?})\n{}\n---\n{}\n---\n{}\n",
            req.id, p.stage, p.system, p.user, p.schema
        );
    }
    if let Some(path) = std::env::var_os("ELHPLAN_GOLDEN_DUMP") {
        std::fs::write(path, &all).unwrap();
    }
    assert_eq!(
        (fnv1a(all.as_bytes()), all.len()),
        (5_871_767_361_155_055_453, 161_392),
        "rendered prompts changed"
    );
}

#[test]
fn parse_answer_reads_every_template_shape() {
    let rs = [RobotId(0), RobotId(1)];
    let t1 = json!({"reason": "r", "robot_id_task_pairs": [
        {"robot_id": "robot 1", "intention": "i1", "action_chain": ["[gograb] <apple> (10)"]},
        {"robot_id": 0, "intention": "i0", "action_chain": "[goexplore] <kitchen> (1), [gograb] <pen> (11)"}
    ]});
    let p = parse_answer(Stage::Construction, &t1, &rs).unwrap();
    assert_eq!(p[0].robot, RobotId(1));
    assert_eq!(
        p[1].actions,
        vec!["[goexplore] <kitchen> (1)", "[gograb] <pen> (11)"]
    );
    for id in [json!("Agent0"), json!("0"), json!("robot_0"), json!(0)] {
        assert_eq!(parse_robot_id(&id), Some(RobotId(0)));
    }
    let bad = json!({"robot_id_task_pairs": [{"robot_id": 5, "action_chain": []}]});
    assert!(matches!(
        parse_answer(Stage::Construction, &bad, &rs),
        Err(AnswerError::UnknownRobot(_))
    ));
    let t2 = json!({"inference_process": "x", "intention": "i", "action_chain": ["replan"]});
    let p = parse_answer(Stage::Refinement, &t2, &rs[..1]).unwrap();
    assert_eq!(
        (p[0].robot, p[0].actions.clone()),
        (RobotId(0), vec!["replan".to_string()])
    );
    let t3 = json!({"Inference_Process": "x", "Intention": "i", "Action_Chain": ["[wait]"]});
    assert_eq!(
        parse_answer(Stage::Insertion, &t3, &rs[1..]).unwrap()[0].robot,
        RobotId(1)
    );
    let t4 = json!({"reason_agent0": "a", "action_chain0": ["[wait]"], "intention0": "i0",
        "reason_agent1": "b", "action_chain_1": ["replan"], "intention1": "i1"});
    let p = parse_answer(Stage::Conflict, &t4, &rs).unwrap();
    assert_eq!((p[1].robot, p[1].intention.as_str()), (RobotId(1), "i1"));
    assert_eq!(answer_reason(Stage::Conflict, &t4), "a | b");
    let sw = json!({"reason": "r", "action": "[wait]"});
    assert_eq!(
        parse_answer(Stage::Stepwise, &sw, &rs[..1]).unwrap()[0].actions,
        vec!["[wait]"]
    );
    assert!(matches!(
        parse_answer(Stage::Refinement, &json!([1]), &rs),
        Err(AnswerError::NotAnObject)
    ));
    assert!(matches!(
        parse_answer(Stage::Refinement, &json!({}), &rs),
        Err(AnswerError::Missing(_))
    ));
    assert!(matches!(
        parse_answer(Stage::Stepwise, &sw, &[]),
        Err(AnswerError::NoRobots)
    ));
}

#[test]
fn answer_json_round_trips_through_parse_answer() {
    let props = vec![
        ChainProposal {
            robot: RobotId(0),
            intention: "a".into(),
            actions: vec![shared_types::Action::Wait],
        },
        ChainProposal {
            robot: RobotId(1),
            intention: "b".into(),
            actions: vec![shared_types::Action::Replan],
        },
    ];
    let rs = [RobotId(0), RobotId(1)];
    for st in [Stage::Construction, Stage::Conflict] {
        assert_eq!(
            parse_answer(st, &answer_json(st, &props, "why"), &rs).unwrap(),
            props
                .iter()
                .map(crate::prompt::WrittenProposal::of)
                .collect::<Vec<_>>(),
            "{st:?}"
        );
    }
}
