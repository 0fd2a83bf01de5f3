//! The constrained schema holds exactly A(ŝ_t): on random states (objects
//! seen, held by a robot or a teammate, rooms explored, containers open)
//! and every request kind, each first-position enum member parses with the
//! project's parser and is feasible for that robot now, the first-position
//! enum is A(ŝ_t) plus `replan`, later members parse with ids of ŝ_t, the
//! robot id enum is the robots asked, and the static prompt is unchanged.

use super::{constrained_schema, offered};
use crate::llm::asked_robots;
use crate::memory::StateEstimate;
use crate::planner::testkit::{Rep, brief, seen};
use crate::prompt::{CaseLibrary, render};
use crate::reasoner::{ReasonerRequest, RequestKind};
use crate::space::{action_space, feasible, resolve_lenient};
use proptest::prelude::*;
use shared_types::{Action, ActionChain, RobotId, SuiteKind};
use std::sync::Arc;

const CLASSES: [&str; 4] = ["apple", "pen", "wicker_basket", "apple"];

/// A state from drawn sightings: `(class, room, held_by)` per object
/// (held_by 0..robots: that robot; robots: a teammate flag; else lying).
fn state(
    robots: u8,
    objects: &[(usize, u8, u8)],
    explored: &[bool],
    fridge_open: bool,
) -> StateEstimate {
    let mut s = StateEstimate::from_brief(&brief(SuiteKind::Household, robots, 2, 1)).unwrap();
    let mut held: Vec<Vec<u16>> = vec![Vec::new(); robots as usize];
    let mut sights = Vec::new();
    for (i, (c, room, by)) in objects.iter().enumerate() {
        let id = 10 + i as u16;
        let mut o = seen(id, CLASSES[*c], *room % 3, 1.0 + i as f32, 1.0);
        if (*by as usize) < held.len() && held[*by as usize].len() < 2 {
            held[*by as usize].push(id);
        } else if *by == robots {
            o.flags = shared_types::seen_flags::HELD_BY_OTHER;
        }
        sights.push(o);
    }
    s.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).sees(&sights).0)
        .unwrap();
    for (r, h) in held.iter().enumerate() {
        let rep = Rep::new(r as u8, 2, 0, 1.0, 2.0).held(h.first().copied(), h.get(1).copied());
        s.apply_report(&rep.0).unwrap();
    }
    for (room, e) in explored.iter().enumerate() {
        if *e {
            s.apply_report(&Rep::new(0, 3, room as u8, 1.0, 2.0).explored(room as u8).0)
                .unwrap();
        }
    }
    if let Some(f) = s.fixtures.get_mut(&shared_types::ObjectId(1)) {
        f.open = fridge_open;
    }
    s
}

fn requests(s: StateEstimate, robots: u8) -> Vec<ReasonerRequest> {
    let state = Arc::new(s);
    let all: Vec<RobotId> = (0..robots).map(RobotId).collect();
    let chain = ActionChain::new(String::new(), Default::default(), vec![Action::Replan], 0);
    let kinds = vec![
        RequestKind::Construct {
            robots: all.clone(),
        },
        RequestKind::Insert {
            robot: all[robots as usize - 1],
            chain: chain.clone(),
        },
        RequestKind::Refine {
            robot: all[0],
            chain: chain.clone(),
            failed: Action::Wait,
            reason: "test".into(),
        },
        RequestKind::Resolve {
            robots: [all[0], all[robots as usize - 1]],
            chains: [chain.clone(), chain],
            conflict: "test".into(),
        },
        RequestKind::NextAction { robot: all[0] },
    ];
    kinds
        .into_iter()
        .enumerate()
        .map(|(i, kind)| ReasonerRequest {
            id: i as u64,
            kind,
            state: Arc::clone(&state),
            chains: vec![None; robots as usize],
            with_intention: true,
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn every_enum_member_parses_and_is_feasible_now(
        robots in 2u8..=3,
        objects in proptest::collection::vec((0usize..4, 0u8..3, 0u8..6), 0..10),
        explored in proptest::collection::vec(any::<bool>(), 3),
        fridge_open in any::<bool>(),
    ) {
        let s = state(robots, &objects, &explored, fridge_open);
        let names = s.name_table();
        for req in requests(s.clone(), robots) {
            let asked = asked_robots(&req.kind);
            let schema = constrained_schema(&req, &asked);
            let (firsts, later) = offered(&schema);
            // one first-position enum per robot asked (robot ids from the
            // construction branches, positions for the others)
            prop_assert_eq!(firsts.len(), asked.len());
            for (i, (id, members)) in firsts.iter().enumerate() {
                let robot = id.map_or(asked[i], |id| RobotId(id as u8));
                prop_assert_eq!(robot, asked[i], "robot id enum = robots asked, in order");
                let stepwise = matches!(req.kind, RequestKind::NextAction { .. } | RequestKind::Insert { .. });
                let mut expected: Vec<String> =
                    action_space(&s, robot).iter().map(ToString::to_string).collect();
                if !stepwise {
                    expected.push(Action::Replan.to_string());
                }
                prop_assert_eq!(members, &expected, "first position = A(ŝ_t) (+ replan but for stepwise and insertion)");
                for m in members {
                    let a = shared_types::parse_action(m, &names)
                        .map_err(|e| TestCaseError::fail(format!("{m}: {e}")))?;
                    prop_assert_eq!(&a.to_string(), m, "canonical text");
                    if !matches!(a, Action::Wait | Action::Replan) {
                        prop_assert!(feasible(&s, robot, &a).is_ok(), "{} for robot {}", m, robot.0);
                    }
                }
            }
            let (_, errs) = resolve_lenient(&s, &later);
            prop_assert!(errs.is_empty(), "later positions parse: {:?}", errs);
            // the prompt itself is what it was: the enum lives in the schema
            let p = render(&req, &CaseLibrary::load());
            prop_assert_eq!(p.schema, crate::prompt::schema(req.kind.stage()));
        }
    }
}

#[test]
fn construction_robot_ids_are_an_enum_of_the_robots_asked() {
    let s = state(3, &[(0, 0, 9)], &[false; 3], false);
    let req = &requests(s, 3)[0];
    let schema = constrained_schema(req, &asked_robots(&req.kind));
    let pairs = &schema["properties"]["robot_id_task_pairs"];
    assert_eq!(pairs["minItems"], 3);
    assert_eq!(pairs["maxItems"], 3);
    let ids: Vec<u64> = pairs["items"]["anyOf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["properties"]["robot_id"]["enum"][0].as_u64().unwrap())
        .collect();
    assert_eq!(ids, vec![0, 1, 2]);
}

/// The token cap: a constrained schema is cut down until its largest answer
/// fits (shorter chains, shorter text), every stage keeps a first-position
/// enum, and a cap it already fits leaves it as it was.
#[test]
fn constrained_schemas_are_fitted_to_the_token_cap() {
    use crate::prompt::budget::{fit_to_budget, worst_case_tokens};
    let s = state(
        2,
        &[(0, 1, 9), (1, 2, 9)],
        &[true, false, false, true],
        false,
    );
    let chain = ActionChain::default();
    let kinds = [
        RequestKind::Construct {
            robots: vec![RobotId(0), RobotId(1)],
        },
        RequestKind::Insert {
            robot: RobotId(0),
            chain: chain.clone(),
        },
        RequestKind::Resolve {
            robots: [RobotId(0), RobotId(1)],
            chains: [chain.clone(), chain],
            conflict: "both grab apple".into(),
        },
    ];
    for kind in kinds {
        let req = ReasonerRequest {
            id: 1,
            kind,
            state: Arc::new(s.clone()),
            chains: vec![None, None],
            with_intention: true,
        };
        let full = constrained_schema(&req, &asked_robots(&req.kind));
        assert!(worst_case_tokens(&full) > 326, "{:?}", req.kind);
        let fitted = fit_to_budget(full.clone(), 384);
        assert!(
            worst_case_tokens(&fitted) <= (384.0 * 0.85) as u64,
            "{:?}: {}",
            req.kind,
            worst_case_tokens(&fitted)
        );
        let (firsts, _) = offered(&fitted);
        assert_eq!(firsts, offered(&full).0, "first positions unchanged");
        assert_eq!(
            fit_to_budget(full.clone(), 100_000),
            full,
            "fits: unchanged"
        );
    }
}

/// A proactive refinement of a busy robot: it holds a wicker basket and is
/// grabbing apple 10, so when the refined part starts both hands are full.
/// The first position offers what is feasible then (putting the apple in
/// the basket), not what is feasible now (a grab of apple 11 with the free
/// hand, which the validator would refuse again and again), and the
/// prompt's action space and the recorded answer check agree with it.
#[test]
fn a_busy_robot_is_offered_what_is_feasible_when_its_refined_part_starts() {
    use crate::exchange::AnswerCheck;
    use crate::reasoner::ChainProposal;
    let mut s = StateEstimate::from_brief(&brief(SuiteKind::Transport, 1, 2, 0)).unwrap();
    let sights = [
        seen(10, "apple", 0, 1.5, 2.0),
        seen(11, "apple", 0, 3.0, 2.0),
        seen(12, "wicker_basket", 0, 1.0, 2.0),
    ];
    s.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).sees(&sights).0)
        .unwrap();
    s.apply_report(&Rep::new(0, 2, 0, 1.0, 2.0).held(Some(12), None).0)
        .unwrap();
    let grab = |id: u16| Action::Grab {
        object: shared_types::ObjectId(id),
        class: crate::planner::testkit::cls("apple"),
    };
    s.robots[0].doing = Some(grab(10));
    let mut chain = ActionChain::new(
        String::new(),
        Default::default(),
        vec![grab(10), grab(11), Action::Replan],
        0,
    );
    chain.cursor = 1;
    let req = ReasonerRequest {
        id: 1,
        kind: RequestKind::Refine {
            robot: RobotId(0),
            chain: chain.clone(),
            failed: grab(11),
            reason: "predicted when the robot gets there: both hands are full".into(),
        },
        state: Arc::new(s.clone()),
        chains: vec![Some(chain)],
        with_intention: true,
    };
    let schema = constrained_schema(&req, &asked_robots(&req.kind));
    let (firsts, _) = offered(&schema);
    let members = &firsts[0].1;
    let putin = "[putin] <wicker_basket> (12)".to_string();
    assert!(members.contains(&putin), "{members:?}");
    assert!(!members.contains(&grab(11).to_string()), "{members:?}");
    assert!(!members.contains(&grab(10).to_string()), "{members:?}");
    // Now, with a hand free, the grab is feasible: the enum used to offer it.
    assert!(feasible(&s, RobotId(0), &grab(11)).is_ok());
    let p = render(&req, &CaseLibrary::load());
    let space = p
        .user
        .lines()
        .skip_while(|l| !l.starts_with("## Action space of robot 0"))
        .nth(1)
        .unwrap_or_default()
        .to_string();
    assert!(space.contains(&putin), "{space}");
    assert!(!space.contains("[gograb] <apple> (11)"), "{space}");
    let answer = |a: &Action| ChainProposal {
        robot: RobotId(0),
        intention: String::new(),
        actions: vec![*a],
    };
    let check = AnswerCheck::of(&req, &[answer(&grab(11))]);
    assert_eq!(check.first_feasible, vec![false]);
}
