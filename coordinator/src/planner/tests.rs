//! Scripted-reasoner tests of the cycle: answers come from a script, so
//! each test pins one path (refinement, insertion, conflict, fallback, stale).

use super::testkit::{Rep, seen};
use super::*;
use crate::reasoner::{ChainProposal, ReasonerAnswer, ReasonerError};
use shared_types::{FailReason, ObjectId, SuiteKind, seen_flags};

fn answer(props: &[(u8, &[&str])]) -> ReasonerAnswer {
    ReasonerAnswer {
        proposals: props
            .iter()
            .map(|(r, a)| ChainProposal {
                robot: RobotId(*r),
                intention: format!("intention of {r}"),
                actions: a.iter().map(|s| super::testkit::act(s)).collect(),
            })
            .collect(),
        ..ReasonerAnswer::default()
    }
}

fn planner(mode: PlannerMode) -> Planner {
    let config = PlannerConfig {
        mode,
        ..PlannerConfig::default()
    };
    Planner::new(&testkit::brief(SuiteKind::Transport, 2, 2, 1), config).expect("planner")
}

/// Both robots report idle in the livingroom; apple 10 and 11 and pen 12 are seen there.
fn start(p: &mut Planner) {
    let s = [
        seen(10, "apple", 0, 1.0, 1.0),
        seen(11, "apple", 0, 4.0, 4.0),
        seen(12, "pen", 0, 2.0, 2.0),
    ];
    p.on_report(&Rep::new(0, 0, 0, 1.0, 2.0).sees(&s).0);
    p.on_report(&Rep::new(1, 0, 0, 4.0, 2.0).0);
}

fn asks(outs: &[PlannerOutput]) -> Vec<&ReasonerRequest> {
    outs.iter()
        .filter_map(|o| match o {
            PlannerOutput::Ask(r) => Some(r),
            _ => None,
        })
        .collect()
}

fn dispatches(p: &Planner, outs: &[PlannerOutput]) -> Vec<(RobotId, Action, u16, u32)> {
    outs.iter()
        .filter_map(|o| match o {
            PlannerOutput::Dispatch {
                robot,
                action,
                chain_iteration,
                command_seq,
                ..
            } => {
                assert!(
                    feasible(p.state(), *robot, action).is_ok(),
                    "invalid dispatch {action}"
                );
                Some((*robot, *action, *chain_iteration, *command_seq))
            }
            _ => None,
        })
        .collect()
}

/// Whether `outs` asks to refine robot `r`'s grab of `object` for a reason
/// holding every one of `says`.
fn refines_grab(outs: &[PlannerOutput], r: u8, object: u16, says: &[&str]) -> bool {
    asks(outs).iter().any(|q| {
        matches!(&q.kind, RequestKind::Refine { robot, failed, reason, .. }
            if *robot == RobotId(r)
                && matches!(failed, Action::Grab { object: o, .. } if *o == ObjectId(object))
                && says.iter().all(|w| reason.contains(w)))
    })
}

/// Whether `outs` dispatches robot `r`'s grab of `object`.
fn dispatches_grab(p: &Planner, outs: &[PlannerOutput], r: u8, object: u16) -> bool {
    dispatches(p, outs).iter().any(|d| {
        d.0 == RobotId(r) && matches!(d.1, Action::Grab { object: o, .. } if o == ObjectId(object))
    })
}

/// Asks, answers the single request with `ans`, and polls again.
fn answer_one(p: &mut Planner, outs: &[PlannerOutput], ans: ReasonerAnswer) -> Vec<PlannerOutput> {
    let a = asks(outs);
    assert_eq!(a.len(), 1, "expected one request, got {outs:?}");
    let id = a[0].id;
    p.on_answer(id, Ok(ans));
    p.poll(1)
}

#[test]
fn mode_names_round_trip() {
    for m in PlannerMode::ALL {
        assert_eq!(m.to_string().parse::<PlannerMode>(), Ok(m));
        assert_eq!(
            serde_json::to_value(m).unwrap(),
            serde_json::json!(m.name())
        );
    }
    assert!("fast".parse::<PlannerMode>().is_err());
    assert_eq!(
        "Single_Action_Refine".parse(),
        Ok(PlannerMode::SingleActionRefine)
    );
}

#[test]
fn nothing_happens_before_reports() {
    let mut p = planner(PlannerMode::Elhplan);
    assert!(p.poll(0).is_empty());
    assert!(!p.needs_action(RobotId(0)));
}

#[test]
fn one_construction_for_all_robots_then_dispatch_with_provenance() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let a = asks(&outs);
    assert_eq!(a.len(), 1);
    assert_eq!(
        a[0].kind,
        RequestKind::Construct {
            robots: vec![RobotId(0), RobotId(1)]
        }
    );
    assert_eq!(p.in_flight(), 1);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &["[gograb] <apple> (10)", "[transport] <bed> (0)"]),
            (1, &[]),
        ]),
    );
    // Robot 1's chain is empty (text that does not parse never gets past
    // the codec): heuristic fallback.
    let d = dispatches(&p, &outs);
    assert_eq!(d.len(), 2, "{outs:?}");
    assert_eq!(
        d[0],
        (
            RobotId(0),
            Action::Grab {
                object: ObjectId(10),
                class: testkit::cls("apple")
            },
            1,
            1
        )
    );
    assert_eq!(p.metrics().rejected_total(), 0);
    assert_eq!(p.metrics().fallbacks, 1);
    assert_ne!(d[1].1, d[0].1, "fallback must not take robot 0's object");
    assert!(!p.needs_action(RobotId(0)));
    assert_eq!(p.chains()[0].as_ref().map(|c| c.cursor), Some(1));
}

#[test]
fn infeasible_next_action_triggers_refinement() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    // Apple 11 is now held by another robot (as robot 1 sees it).
    let mut held = seen(11, "apple", u8::MAX, 4.0, 4.0);
    held.flags = seen_flags::HELD_BY_OTHER;
    p.on_report(&Rep::new(1, 0, 0, 4.0, 2.0).sees(&[held]).0);
    let outs = p.poll(0);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &["[gograb] <apple> (11)"]),
            (1, &["[gograb] <pen> (12)"]),
        ]),
    );
    let d = dispatches(&p, &outs);
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].0, RobotId(1));
    let a = asks(&outs);
    assert_eq!(a.len(), 1);
    match &a[0].kind {
        RequestKind::Refine {
            robot,
            failed,
            reason,
            ..
        } => {
            assert_eq!(*robot, RobotId(0));
            assert_eq!(failed.object(), Some(ObjectId(11)));
            assert!(reason.contains("held by another robot"), "{reason}");
        }
        k => panic!("expected refine, got {k:?}"),
    }
    assert_eq!(p.metrics().refinements, 1);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[(0, &["[gograb] <apple> (10)", "[transport] <bed> (0)"])]),
    );
    let d = dispatches(&p, &outs);
    assert_eq!(d[0].1.object(), Some(ObjectId(10)));
    assert_eq!(
        d[0].2, 2,
        "refined chain carries the refinement's iteration"
    );
}

#[test]
fn replan_placeholder_triggers_insertion() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &["[goexplore] <kitchen> (1)", "replan"]),
            (1, &["[goexplore] <bedroom> (2)", "replan"]),
        ]),
    );
    assert_eq!(dispatches(&p, &outs).len(), 2);
    p.on_report(
        &Rep::new(0, 50, 1, 7.5, 2.5)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .explored(1)
            .sees(&[seen(20, "pen", 1, 8.0, 1.0)])
            .0,
    );
    assert!(p.needs_action(RobotId(0)));
    let outs = p.poll(50);
    let a = asks(&outs);
    assert!(
        matches!(
            a[0].kind,
            RequestKind::Insert {
                robot: RobotId(0),
                ..
            }
        ),
        "{:?}",
        a[0].kind
    );
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[(0, &["[gograb] <pen> (20)", "[transport] <bed> (0)"])]),
    );
    let d = dispatches(&p, &outs);
    assert_eq!(
        d,
        vec![(
            RobotId(0),
            Action::Grab {
                object: ObjectId(20),
                class: testkit::cls("pen")
            },
            2,
            2
        )]
    );
    let c = p.chains()[0].as_ref().unwrap();
    assert_eq!(
        c.executed().len(),
        2,
        "executed prefix kept: explore, then the grab"
    );
    assert_eq!(p.metrics().insertions, 1);
}

#[test]
fn same_object_next_actions_trigger_conflict_resolution() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &["[gograb] <apple> (10)"]),
            (1, &["[gograb] <apple> (10)"]),
        ]),
    );
    assert!(dispatches(&p, &outs).is_empty());
    let a = asks(&outs);
    match &a[0].kind {
        RequestKind::Resolve {
            robots, conflict, ..
        } => {
            assert_eq!(*robots, [RobotId(0), RobotId(1)]);
            assert!(conflict.contains("(10)"));
        }
        k => panic!("expected resolve, got {k:?}"),
    }
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &["[gograb] <apple> (10)"]),
            (1, &["[gograb] <apple> (11)"]),
        ]),
    );
    let d = dispatches(&p, &outs);
    assert_eq!(d.len(), 2);
    assert_ne!(d[0].1, d[1].1);
    assert_eq!(p.metrics().conflicts, 1);
}

#[test]
fn overlapping_bindings_conflict_except_without_intention() {
    for (mode, expect_conflict) in [
        (PlannerMode::Elhplan, true),
        (PlannerMode::NoIntention, false),
    ] {
        let mut p = planner(mode);
        start(&mut p);
        let outs = p.poll(0);
        let outs = answer_one(
            &mut p,
            &outs,
            answer(&[
                (0, &["[gograb] <apple> (10)", "[gograb] <pen> (12)"]),
                (1, &["[gograb] <apple> (11)", "[gograb] <pen> (12)"]),
            ]),
        );
        let conflict = asks(&outs)
            .iter()
            .any(|r| matches!(r.kind, RequestKind::Resolve { .. }));
        assert_eq!(conflict, expect_conflict, "{mode}");
        if !expect_conflict {
            assert_eq!(dispatches(&p, &outs).len(), 2);
            assert!(asks(&outs).iter().all(|r| !r.with_intention));
        }
    }
}

#[test]
fn failure_refines_with_the_reason_and_forgets_the_object() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &["[gograb] <apple> (10)", "[transport] <bed> (0)"]),
            (1, &["[gograb] <apple> (11)"]),
        ]),
    );
    assert_eq!(dispatches(&p, &outs).len(), 2);
    p.on_report(
        &Rep::new(0, 20, 0, 1.0, 1.0)
            .status(1, ActionStatus::Running, FailReason::None)
            .0,
    );
    assert!(p.poll(20).is_empty());
    let fail = Rep::new(0, 30, 0, 1.0, 1.0)
        .status(1, ActionStatus::Failed, FailReason::NotFound)
        .0;
    p.on_report(&fail);
    p.on_report(&fail); // repeated every lockstep tick: handled once
    assert!(p.state().objects[&ObjectId(10)].lost);
    // Not where it was seen: its room is searched again (transport-06/10
    // ended with both robots waiting while a lost target remained).
    assert!(!p.state().rooms[0].explored);
    let grab10 = Action::Grab {
        object: ObjectId(10),
        class: testkit::cls("apple"),
    };
    assert!(p.state().is_barred(RobotId(0), &grab10));
    assert!(!p.state().is_barred(RobotId(1), &grab10));
    let outs = p.poll(30);
    let a = asks(&outs);
    assert_eq!(a.len(), 1);
    match &a[0].kind {
        RequestKind::Refine {
            failed,
            reason,
            chain,
            ..
        } => {
            assert_eq!(failed.object(), Some(ObjectId(10)));
            assert!(reason.contains("not found"), "{reason}");
            assert_eq!(chain.next(), Some(failed));
        }
        k => panic!("expected refine, got {k:?}"),
    }
    // The reasoner insists on the lost object, the very action refused and
    // still infeasible (it is lost): the rules decide at once, without
    // asking again.
    let mut outs = outs;
    let mut asked = 0;
    for _ in 0..5 {
        let a = asks(&outs);
        if a.is_empty() {
            break;
        }
        asked += 1;
        let id = a[0].id;
        p.on_answer(id, Ok(answer(&[(0, &["[gograb] <apple> (10)"])])));
        outs = p.poll(31);
    }
    assert_eq!(asked, 1, "one refinement, no loop");
    assert_eq!(p.metrics().rejected_actions.get("refused-again"), Some(&1));
    let d = dispatches(&p, &outs);
    assert_eq!(d.len(), 1, "the rules decide");
    assert_ne!(d[0].1.object(), Some(ObjectId(10)));
    assert!(p.metrics().fallbacks >= 1);
    assert_eq!(p.metrics().action_failures, 1);
}

#[test]
fn reasoner_error_falls_back_to_rules() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let id = asks(&outs)[0].id;
    p.on_answer(id, Err(ReasonerError::Transport("connection reset".into())));
    let outs = p.poll(1);
    let d = dispatches(&p, &outs);
    assert_eq!(d.len(), 2);
    assert_ne!(d[0].1, d[1].1);
    assert_eq!(p.metrics().reasoner_errors, 1);
    assert_eq!(p.metrics().fallbacks, 2);
}

#[test]
fn proactive_refinement_runs_while_busy_and_stale_answers_are_dropped() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (
                0,
                &[
                    "[gograb] <apple> (10)",
                    "[gograb] <apple> (11)",
                    "[transport] <bed> (0)",
                ],
            ),
            (1, &["[goexplore] <kitchen> (1)", "replan"]),
        ]),
    );
    assert_eq!(dispatches(&p, &outs).len(), 2);
    // While robot 0 walks to apple 10, apple 11 is taken by someone.
    let mut held = seen(11, "apple", u8::MAX, 4.0, 4.0);
    held.flags = seen_flags::HELD_BY_OTHER;
    p.on_report(
        &Rep::new(0, 5, 0, 1.0, 1.5)
            .status(1, ActionStatus::Running, FailReason::None)
            .sees(&[held])
            .0,
    );
    let outs = p.poll(5);
    let a = asks(&outs);
    assert_eq!(a.len(), 1);
    assert!(matches!(
        a[0].kind,
        RequestKind::Refine {
            robot: RobotId(0),
            ..
        }
    ));
    assert_eq!(p.metrics().proactive_refinements, 1);
    assert!(!p.needs_action(RobotId(0)), "the robot keeps executing");
    let id = a[0].id;
    // The robot fails before the answer: the background request is cancelled.
    p.on_report(
        &Rep::new(0, 6, 0, 1.0, 1.5)
            .status(1, ActionStatus::Failed, FailReason::Stuck)
            .0,
    );
    let outs = p.poll(6);
    assert!(
        outs.iter()
            .any(|o| matches!(o, PlannerOutput::Cancel(x) if *x == id))
    );
    p.on_answer(id, Ok(answer(&[(0, &["[gograb] <pen> (12)"])])));
    assert_eq!(p.metrics().stale_answers, 1);
    assert_eq!(p.metrics().cancelled, 1);
}

#[test]
fn proactive_fix_lands_before_the_robot_gets_there() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (
                0,
                &[
                    "[gograb] <apple> (10)",
                    "[gograb] <apple> (11)",
                    "[transport] <bed> (0)",
                ],
            ),
            (1, &["[goexplore] <kitchen> (1)", "replan"]),
        ]),
    );
    assert_eq!(dispatches(&p, &outs).len(), 2);
    let mut held = seen(11, "apple", u8::MAX, 4.0, 4.0);
    held.flags = seen_flags::HELD_BY_OTHER;
    p.on_report(
        &Rep::new(0, 5, 0, 1.0, 1.5)
            .status(1, ActionStatus::Running, FailReason::None)
            .sees(&[held])
            .0,
    );
    let outs = p.poll(5);
    p.on_answer(
        asks(&outs)[0].id,
        Ok(answer(&[(
            0,
            &["[gograb] <pen> (12)", "[transport] <bed> (0)"],
        )])),
    );
    let c = p.chains()[0].as_ref().unwrap();
    assert_eq!(c.remaining()[0].object(), Some(ObjectId(12)));
    p.on_report(
        &Rep::new(0, 9, 0, 1.0, 1.0)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .held(Some(10), None)
            .0,
    );
    let outs = p.poll(9);
    let d = dispatches(&p, &outs);
    assert_eq!(
        d[0].1.object(),
        Some(ObjectId(12)),
        "the fix was ready: no blocking call"
    );
    assert_eq!(p.in_flight(), 0);
}

#[test]
fn single_action_refine_replaces_only_that_action() {
    let mut p = planner(PlannerMode::SingleActionRefine);
    start(&mut p);
    let mut held = seen(11, "apple", u8::MAX, 4.0, 4.0);
    held.flags = seen_flags::HELD_BY_OTHER;
    p.on_report(&Rep::new(1, 0, 0, 4.0, 2.0).sees(&[held]).0);
    let outs = p.poll(0);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (
                0,
                &[
                    "[gograb] <apple> (11)",
                    "[gograb] <pen> (12)",
                    "[transport] <bed> (0)",
                ],
            ),
            (1, &["[goexplore] <kitchen> (1)", "replan"]),
        ]),
    );
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[(0, &["[gograb] <apple> (10)", "[goexplore] <bedroom> (2)"])]),
    );
    let d = dispatches(&p, &outs);
    assert_eq!(d[0].1.object(), Some(ObjectId(10)));
    let c = p.chains()[0].as_ref().unwrap();
    assert_eq!(
        c.actions.len(),
        3,
        "only the infeasible action was replaced"
    );
    assert_eq!(c.actions[1].object(), Some(ObjectId(12)));
}

#[test]
fn bad_reports_are_counted_not_fatal() {
    let mut p = planner(PlannerMode::Elhplan);
    p.on_report(&Rep::new(7, 0, 0, 1.0, 1.0).0);
    let mut r = Rep::new(0, 0, 0, 1.0, 1.0).0;
    r.status = 99;
    p.on_report(&r);
    assert_eq!(p.metrics().bad_reports, 2);
    p.on_answer(12345, Ok(ReasonerAnswer::default()));
    assert_eq!(p.metrics().stale_answers, 1);
}

/// Regression (transport-06/10): with every room explored and every container
/// checked, a lost target left both robots waiting until the horizon. An
/// idle robot now starts a new search round.
#[test]
fn idle_team_with_open_goals_searches_again() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let _ = p.poll(0);
    for r in 0..3 {
        p.state.rooms[r].explored = true;
    }
    for f in p.state.fixtures.values_mut() {
        f.checked = true;
    }
    p.state.robots[0].doing = Some(Action::Wait);
    p.tick = SEARCH_ROUND_TICKS;
    p.maybe_new_search_round();
    assert!(p.state().rooms.iter().all(|r| !r.explored));
    // Not again right away.
    for r in 0..3 {
        p.state.rooms[r].explored = true;
    }
    p.tick += 10;
    p.maybe_new_search_round();
    assert!(p.state().rooms.iter().all(|r| r.explored));
}

type Batch = Vec<PlannerOutput>;
type Sent = Vec<(RobotId, Action, u16, u32)>;

/// Robot 0 explores the kitchen and meets a `replan` there with nothing
/// new seen; robot 1's wait ends with no work freed. Returns the first
/// answer's dispatches (checked while they are feasible), its outputs and
/// the outputs of the poll after both reports.
fn nothing_new_after_the_kitchen(p: &mut Planner) -> (Sent, Batch, Batch) {
    start(p);
    let outs = p.poll(0);
    let first = answer_one(
        p,
        &outs,
        answer(&[
            (0, &["[goexplore] <kitchen> (1)", "replan", "[wait]"]),
            (1, &["[wait]"]),
        ]),
    );
    let sent = dispatches(p, &first);
    // The kitchen held nothing new: the placeholder is passed over.
    p.on_report(
        &Rep::new(0, 50, 1, 7.5, 2.5)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .explored(1)
            .0,
    );
    // Robot 1's wait ended and no work was freed: it waits again.
    p.on_report(
        &Rep::new(1, 50, 0, 4.0, 2.0)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .0,
    );
    let outs = p.poll(50);
    (sent, first, outs)
}

#[test]
fn replan_with_nothing_new_is_passed_over_and_waits_repeat_without_a_call() {
    let mut p = planner(PlannerMode::Elhplan);
    let (sent, _, outs) = nothing_new_after_the_kitchen(&mut p);
    assert_eq!(sent.len(), 2);
    assert!(asks(&outs).is_empty(), "{outs:?}");
    let d = dispatches(&p, &outs);
    assert_eq!(d.len(), 2);
    assert!(d.iter().all(|x| x.1 == Action::Wait));
    assert_eq!(p.metrics().insertions, 0);
    // A new target is seen: robot 1 gets a new plan when its wait ends.
    p.on_report(
        &Rep::new(1, 70, 0, 4.0, 2.0)
            .status(2, ActionStatus::Succeeded, FailReason::None)
            .sees(&[seen(13, "apple", 0, 3.0, 3.0)])
            .0,
    );
    let outs = p.poll(70);
    let a = asks(&outs);
    assert_eq!(a.len(), 1, "{outs:?}");
    assert!(matches!(a[0].kind, RequestKind::Construct { .. }));
}

/// The scenario above with verdicts on: the same dispatches, and the two
/// decisions that needed no call said as verdicts; off, none are said.
#[test]
fn verdicts_say_why_no_call_was_made_and_change_nothing() {
    let run = |on: bool| {
        let mut p = planner(PlannerMode::Elhplan).verdicts(on);
        let (sent_first, first, outs) = nothing_new_after_the_kitchen(&mut p);
        let verdicts: Vec<(RobotId, Verdict)> = first
            .iter()
            .chain(&outs)
            .filter_map(|o| match o {
                PlannerOutput::Verdict { robot, verdict } => Some((*robot, verdict.clone())),
                _ => None,
            })
            .collect();
        let sent = [sent_first, dispatches(&p, &outs)];
        (sent, verdicts)
    };
    let (off, none) = run(false);
    let (on, said) = run(true);
    assert_eq!(off, on, "verdicts change no decision");
    assert!(none.is_empty(), "{none:?}");
    assert!(
        said.contains(&(RobotId(0), Verdict::NothingNew)),
        "{said:?}"
    );
    assert!(
        said.contains(&(RobotId(1), Verdict::WaitStands)),
        "{said:?}"
    );
    assert!(said.iter().all(|(_, v)| !v.to_string().is_empty()));
}

/// The planner's cycle needs ŝ_t, the action space and the fallback rules,
/// never prompt rendering or token counting (docs/architecture.md); ŝ_t itself
/// knows nothing of reasoners.
#[test]
fn planner_and_memory_do_not_import_the_prompt_side() {
    let planner = [
        ("mod.rs", include_str!("mod.rs")),
        ("mode.rs", include_str!("mode.rs")),
        ("free_work.rs", include_str!("free_work.rs")),
        ("effects.rs", include_str!("effects.rs")),
        ("answer.rs", include_str!("answer.rs")),
        ("validate.rs", include_str!("validate.rs")),
        ("proactive.rs", include_str!("proactive.rs")),
    ];
    // Test modules may use anything; only the code above them counts.
    let code = |text: &'static str| text.split("#[cfg(test)]").next().unwrap_or(text);
    for (file, text) in planner {
        let text = code(text);
        for banned in [
            "crate::heuristic",
            "crate::prompt",
            "crate::tokens",
            "crate::llm",
        ] {
            assert!(!text.contains(banned), "planner/{file} imports {banned}");
        }
    }
    let memory = [
        ("state.rs", include_str!("../memory/state.rs")),
        ("update.rs", include_str!("../memory/update.rs")),
    ];
    for (file, text) in memory {
        let text = code(text);
        for banned in ["crate::reasoner", "crate::prompt", "crate::planner"] {
            assert!(!text.contains(banned), "memory/{file} imports {banned}");
        }
    }
}

/// `PlannerConfig::for_mode` is the default config with the mode set (what
/// the harness's `planner_config` gave), and the unknown-mode message still
/// lists every name the CLI takes.
#[test]
fn a_mode_owns_its_config_and_its_names() {
    for m in PlannerMode::ALL {
        assert_eq!(
            PlannerConfig::for_mode(m),
            PlannerConfig {
                mode: m,
                ..PlannerConfig::default()
            }
        );
        assert_eq!(m.config(), PlannerConfig::for_mode(m));
    }
    assert_eq!(
        "fast".parse::<PlannerMode>().unwrap_err().to_string(),
        "unknown planner mode `fast` (elhplan, stepwise, no-intention, single-action-refine, no-proactive)"
    );
}

/// A robot killed holding the last target: delivering it is no one's work,
/// so the stall detector does not count its teammates' waits as a stall.
#[test]
fn an_object_held_by_a_lost_robot_is_no_ones_work() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let _ = p.poll(0);
    for r in p.state.rooms.iter_mut() {
        r.explored = true;
    }
    for f in p.state.fixtures.values_mut() {
        f.checked = true;
    }
    for (id, o) in p.state.objects.iter_mut() {
        if id.0 == 10 {
            o.held_by = Some(RobotId(0));
        } else {
            o.lost = true;
        }
    }
    p.state.robots[0].held[0] = Some(shared_types::ObjectId(10));
    let lost0 = |r: RobotId| r.0 == 0;
    assert!(super::stall::work_known(&p.state, |_| false));
    assert!(!super::stall::work_known(&p.state, lost0));
}

/// Realtime: robots waiting for their first chain explore the nearest
/// unclaimed rooms meanwhile, and the answer pre-empts those defaults. In
/// lockstep (the default for a planner) nothing is dispatched before it.
#[test]
fn realtime_robots_waiting_on_a_call_take_defaults_the_answer_preempts() {
    let mut p = planner(PlannerMode::Elhplan).realtime(true);
    start(&mut p);
    let outs = p.poll(0);
    assert_eq!(asks(&outs).len(), 1, "{outs:?}");
    let d = dispatches(&p, &outs);
    assert_eq!(d.len(), 2, "{outs:?}");
    assert!(
        d.iter().all(|x| matches!(x.1, Action::Explore { .. })),
        "{d:?}"
    );
    assert_ne!(d[0].1, d[1].1, "two robots sent to the same room");
    assert_eq!(p.metrics().default_dispatches, 2);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &["[gograb] <apple> (10)", "[goput] <fridge> (1)"]),
            (1, &["[gograb] <apple> (11)"]),
        ]),
    );
    let d = dispatches(&p, &outs);
    assert_eq!(d.len(), 2, "the answer did not pre-empt: {outs:?}");
    assert!(
        d.iter().all(|x| matches!(x.1, Action::Grab { .. })),
        "{d:?}"
    );
    assert_eq!(p.metrics().default_preemptions, 2);
    assert!(
        d.iter().all(|x| x.3 == 2),
        "pre-empting commands are numbered 2: {d:?}"
    );
    // Without the realtime clock (lockstep): nothing before the answer.
    let mut q = planner(PlannerMode::Elhplan);
    start(&mut q);
    let outs = q.poll(0);
    assert!(dispatches(&q, &outs).is_empty());
    // Switched off by configuration.
    let config = PlannerConfig {
        wait_defaults: false,
        ..PlannerConfig::default()
    };
    let mut q = Planner::new(&testkit::brief(SuiteKind::Transport, 2, 2, 1), config)
        .expect("planner")
        .realtime(true);
    start(&mut q);
    let outs = q.poll(0);
    assert!(dispatches(&q, &outs).is_empty());
}

/// A default that fails leaves the call it waited on and the chain alone.
#[test]
fn a_failed_default_keeps_the_call_it_waits_on() {
    let mut p = planner(PlannerMode::Elhplan).realtime(true);
    start(&mut p);
    let outs = p.poll(0);
    let id = asks(&outs)[0].id;
    let d = dispatches(&p, &outs);
    let (r0, _, _, seq) = d
        .iter()
        .copied()
        .find(|x| x.0 == RobotId(0))
        .expect("robot 0");
    p.on_report(
        &Rep::new(0, 20, 0, 1.0, 2.0)
            .status(seq, ActionStatus::Failed, FailReason::Unreachable)
            .0,
    );
    assert_eq!(
        p.metrics().cancelled,
        0,
        "the failed default cancelled the call"
    );
    let _ = p.poll(20);
    p.on_answer(id, Ok(answer(&[(0, &["[wait]"]), (1, &["[wait]"])])));
    let outs = p.poll(21);
    let d = dispatches(&p, &outs);
    assert!(d.iter().any(|x| x.0 == r0 && x.1 == Action::Wait), "{d:?}");
}

/// While a robot is lost, an object a teammate failed to grab because
/// "someone holds it" (held by `NONE`: every live robot reports its own
/// holdings) is in the lost robot's gripper: lost to the team, so it is
/// searched for elsewhere instead of waited for.
#[test]
fn an_object_held_by_someone_while_a_robot_is_lost_is_lost_to_the_team() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let _ = p.poll(0);
    let id = ObjectId(10);
    if let Some(o) = p.state.objects.get_mut(&id) {
        o.held_by = Some(RobotId::NONE);
    }
    // nobody lost: held by someone stays as it is
    p.forget_holdings_of_lost();
    assert_eq!(p.state.objects[&id].held_by, Some(RobotId::NONE));
    p.robot_lost(RobotId(0));
    let o = &p.state.objects[&id];
    assert!(o.held_by.is_none() && o.lost, "{o:?}");
    // and again after a report re-marked it
    if let Some(o) = p.state.objects.get_mut(&id) {
        o.held_by = Some(RobotId::NONE);
        o.lost = false;
    }
    p.on_report(&Rep::new(1, 30, 0, 4.0, 2.0).0);
    assert!(p.state.objects[&id].lost);
}

/// Realtime: the insertion behind an explore is asked when the explore
/// starts, on ŝ_t predicted for its end; its answer waits behind the
/// `replan` and is taken at once when the room held nothing new, and asked
/// again when it did. Lockstep never asks early.
#[test]
fn early_insertion_is_asked_when_the_action_before_replan_starts() {
    let run = |new_pen: bool, realtime: bool| {
        let config = PlannerConfig {
            wait_defaults: false,
            early_insertion: true,
            ..PlannerConfig::default()
        };
        let mut p = Planner::new(&testkit::brief(SuiteKind::Transport, 2, 2, 1), config)
            .expect("planner")
            .realtime(realtime);
        start(&mut p);
        let outs = p.poll(0);
        let outs = answer_one(
            &mut p,
            &outs,
            answer(&[
                (0, &["[goexplore] <kitchen> (1)", "replan"]),
                (1, &["[wait]"]),
            ]),
        );
        let d = dispatches(&p, &outs);
        assert!(d.iter().any(|x| matches!(x.1, Action::Explore { .. })));
        let a = asks(&outs);
        if !realtime {
            assert!(a.is_empty(), "lockstep asked early: {outs:?}");
            return (p, Vec::new());
        }
        assert_eq!(a.len(), 1, "{outs:?}");
        assert!(matches!(
            a[0].kind,
            RequestKind::Insert {
                robot: RobotId(0),
                ..
            }
        ));
        assert!(
            a[0].state
                .rooms
                .iter()
                .any(|r| r.id == RoomId(1) && r.explored),
            "asked on the state predicted for the explore's end"
        );
        assert!(
            !p.state
                .rooms
                .iter()
                .any(|r| r.id == RoomId(1) && r.explored)
        );
        let id = a[0].id;
        p.on_answer(id, Ok(answer(&[(0, &["[gograb] <apple> (11)"])])));
        assert!(p.poll(10).is_empty(), "robot 0 is still exploring");
        let mut rep = Rep::new(0, 50, 1, 7.5, 2.5)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .explored(1);
        if new_pen {
            rep = rep.sees(&[seen(20, "pen", 1, 8.0, 1.0)]);
        }
        p.on_report(&rep.0);
        let outs = p.poll(50);
        (p, outs)
    };
    let (p, outs) = run(false, true);
    let d = dispatches(&p, &outs);
    assert!(asks(&outs).is_empty(), "{outs:?}");
    assert_eq!(
        d.iter().map(|x| (x.0, x.1)).collect::<Vec<_>>(),
        vec![(
            RobotId(0),
            Action::Grab {
                object: ObjectId(11),
                class: testkit::cls("apple")
            }
        )],
        "the early answer is taken without a call"
    );
    assert_eq!(
        (p.metrics().insertions, p.metrics().early_insertions),
        (1, 1)
    );
    let (p, outs) = run(true, true);
    assert!(dispatches(&p, &outs).is_empty(), "{outs:?}");
    let a = asks(&outs);
    assert_eq!(a.len(), 1, "a new target: asked again on what was seen");
    assert!(matches!(
        a[0].kind,
        RequestKind::Insert {
            robot: RobotId(0),
            ..
        }
    ));
    assert_eq!(p.metrics().insertions, 2);
    let (p, _) = run(false, false);
    assert_eq!(p.metrics().early_insertions, 0);
}

/// Lockstep: independent calls that arise in the same tick leave in the
/// same poll, so the shell starts them together (they overlap up to the
/// reasoner's slots) instead of one per tick.
#[test]
fn calls_of_one_lockstep_tick_leave_together() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let _ = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &["[goexplore] <kitchen> (1)", "replan"]),
            (1, &["[goexplore] <bedroom> (2)", "replan"]),
        ]),
    );
    p.on_report(
        &Rep::new(0, 50, 1, 7.5, 2.5)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .explored(1)
            .sees(&[seen(20, "pen", 1, 8.0, 1.0)])
            .0,
    );
    p.on_report(
        &Rep::new(1, 50, 2, 2.5, 7.5)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .explored(2)
            .sees(&[seen(21, "apple", 2, 2.0, 8.0)])
            .0,
    );
    let outs = p.poll(50);
    let a = asks(&outs);
    assert_eq!(a.len(), 2, "{outs:?}");
    assert!(
        a.iter()
            .all(|r| matches!(r.kind, RequestKind::Insert { .. }))
    );
}

/// Every delivery into a goal container needs it open: two robots bound for
/// the same one are no conflict (a check of it once open is passed over).
#[test]
fn deliveries_into_one_goal_container_do_not_conflict() {
    let mut b = testkit::brief(SuiteKind::Transport, 2, 2, 1);
    for g in b.goals.iter_mut() {
        g.location = 1; // the fridge
    }
    let config = PlannerConfig {
        mode: PlannerMode::Elhplan,
        ..PlannerConfig::default()
    };
    let mut p = Planner::new(&b, config).expect("planner");
    start(&mut p);
    let outs = p.poll(0);
    let deliver = |apple: &'static str| -> [&'static str; 3] {
        [apple, "[gocheck] <fridge> (1)", "[goput] <fridge> (1)"]
    };
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (0, &deliver("[gograb] <apple> (10)")),
            (1, &deliver("[gograb] <apple> (11)")),
        ]),
    );
    assert!(
        !asks(&outs)
            .iter()
            .any(|r| matches!(r.kind, RequestKind::Resolve { .. })),
        "{outs:?}"
    );
    assert_eq!(dispatches(&p, &outs).len(), 2);
    assert_eq!(p.metrics().conflicts, 0);
    // Robot 0 has its apple; the teammate's chain holds a check of the
    // fridge too, and robot 0's own check of it is still made (passing it
    // over would leave the put facing a closed fridge).
    p.on_report(
        &Rep::new(0, 30, 0, 1.0, 1.0)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .held(Some(10), None)
            .0,
    );
    let outs = p.poll(30);
    let d = dispatches(&p, &outs);
    assert!(
        d.iter().any(|x| x.0 == RobotId(0)
            && matches!(x.1, Action::Check { object, .. } if object == ObjectId(1))),
        "{outs:?}"
    );
    assert_eq!(p.metrics().refinements, 0);
}

/// What a chain lists behind a `replan` is tentative: a teammate may take
/// it without a conflict, and the chain then passes it over.
#[test]
fn steps_behind_a_replan_are_left_to_a_teammate_that_takes_them() {
    let mut p = planner(PlannerMode::Elhplan);
    start(&mut p);
    let outs = p.poll(0);
    let outs = answer_one(
        &mut p,
        &outs,
        answer(&[
            (
                0,
                &[
                    "[goexplore] <kitchen> (1)",
                    "replan",
                    "[goexplore] <bedroom> (2)",
                    "replan",
                ],
            ),
            (1, &["[goexplore] <bedroom> (2)", "replan"]),
        ]),
    );
    assert_eq!(dispatches(&p, &outs).len(), 2, "{outs:?}");
    assert_eq!(p.metrics().conflicts, 0);
    // The kitchen held nothing new, and robot 1 explores the bedroom now.
    p.on_report(
        &Rep::new(0, 50, 1, 7.5, 2.5)
            .status(1, ActionStatus::Succeeded, FailReason::None)
            .explored(1)
            .0,
    );
    let outs = p.poll(50);
    let bedroom = dispatches(&p, &outs)
        .iter()
        .any(|d| d.0 == RobotId(0) && matches!(d.1, Action::Explore { .. }));
    assert!(!bedroom, "robot 0 walked to robot 1's room: {outs:?}");
    assert_eq!(p.metrics().conflicts, 0);
}

/// Holding a target by the goal with too little time left to fetch one
/// more and come back, the chain's next grab is sent back to the reasoner
/// (deliver first); with time to spare it is dispatched.
#[test]
fn a_grab_that_would_deliver_past_the_horizon_is_refined() {
    let run = |tick: u64| {
        let mut p = planner(PlannerMode::Elhplan);
        let apples = [
            seen(10, "apple", 2, 10.6, 2.6),
            seen(11, "apple", 2, 14.5, 4.5),
        ];
        p.on_report(&Rep::new(0, 0, 2, 10.5, 2.5).sees(&apples).0);
        p.on_report(&Rep::new(1, 0, 2, 14.0, 0.5).0);
        let outs = p.poll(0);
        let outs = answer_one(
            &mut p,
            &outs,
            answer(&[
                (
                    0,
                    &[
                        "[gograb] <apple> (10)",
                        "[gograb] <apple> (11)",
                        "[transport] <bed> (0)",
                    ],
                ),
                (1, &["[wait]"]),
            ]),
        );
        assert_eq!(dispatches(&p, &outs).len(), 2, "{outs:?}");
        p.on_report(
            &Rep::new(0, tick, 2, 10.5, 2.5)
                .status(1, ActionStatus::Succeeded, FailReason::None)
                .held(Some(10), None)
                .0,
        );
        let outs = p.poll(tick);
        let refine = refines_grab(&outs, 0, 11, &["deliver what is held first"]);
        (refine, dispatches_grab(&p, &outs, 0, 11))
    };
    assert_eq!(run(30), (false, true));
    // 40 frames before the 3000-frame horizon: 2 m of walking left.
    assert_eq!(run(2960), (true, false));
}

/// A chain's pickup is sent back to the reasoner, with why, when a target
/// of the same purpose is known at least `MIN_GAIN_M` nearer (here apple 10
/// at 0.7 m against apple 11 at 5.7 m); a smaller gain (2.3 m against
/// 2.7 m) is not worth a call, and the grab is dispatched.
#[test]
fn a_pickup_with_a_clearly_nearer_target_known_is_refined_and_a_small_gain_is_not() {
    let run = |at: (f32, f32)| {
        let mut p = planner(PlannerMode::Elhplan);
        let apples = [
            seen(10, "apple", 2, 11.0, 1.0),
            seen(11, "apple", 2, 14.5, 4.5),
        ];
        p.on_report(&Rep::new(0, 0, 2, at.0, at.1).sees(&apples).0);
        p.on_report(&Rep::new(1, 0, 0, 1.0, 2.0).0);
        let outs = p.poll(0);
        let outs = answer_one(
            &mut p,
            &outs,
            answer(&[
                (
                    0,
                    &[
                        "[gograb] <apple> (11)",
                        "[gograb] <apple> (10)",
                        "[transport] <bed> (0)",
                    ],
                ),
                (1, &["[wait]"]),
            ]),
        );
        (
            refines_grab(&outs, 0, 11, &["(10)", "nearer now"]),
            dispatches_grab(&p, &outs, 0, 11),
            p.metrics().rejected_actions.get("refined:cheaper").copied(),
        )
    };
    assert_eq!(run((10.5, 0.5)), (true, false, Some(1)));
    assert_eq!(run((12.6, 2.6)), (false, true, None));
}

/// A chain's first search step that a teammate's plan reaches first, from a
/// step it only foresees, is sent back with why (the walk would be
/// wasted), even with nothing 2 m nearer: robot 1 grabs apple 10 beside it
/// and then, behind its `replan`, explores the livingroom 1.5 m from where
/// it stands; robot 0, by the kitchen's door, would walk 3.7 m there, and
/// the kitchen (2.8 m) is on nobody's route. An answer that keeps the step
/// after hearing why is followed.
#[test]
fn a_search_step_a_teammates_plan_reaches_first_is_refined_once() {
    let brief = testkit::with_doors(testkit::brief(SuiteKind::Transport, 2, 2, 0));
    let mut p = Planner::new(&brief, PlannerMode::Elhplan.config()).expect("planner");
    p.on_report(&Rep::new(0, 0, 1, 5.5, 4.5).0);
    let apple = [seen(10, "apple", 0, 2.5, 3.0)];
    p.on_report(&Rep::new(1, 0, 0, 2.5, 4.0).sees(&apple).0);
    let outs = p.poll(0);
    let chains = answer(&[
        (0, &["[goexplore] <livingroom> (0)", "replan"]),
        (
            1,
            &[
                "[gograb] <apple> (10)",
                "replan",
                "[goexplore] <livingroom> (0)",
                "replan",
            ],
        ),
    ]);
    let outs = answer_one(&mut p, &outs, chains);
    let refine = asks(&outs).into_iter().find_map(|q| match &q.kind {
        RequestKind::Refine { robot, reason, .. } if *robot == RobotId(0) => Some(reason.clone()),
        _ => None,
    });
    let reason = refine.unwrap_or_else(|| panic!("robot 0's walk was not questioned: {outs:?}"));
    assert!(
        reason.contains("gets there first") && reason.contains("kitchen"),
        "{reason}"
    );
    assert_eq!(
        p.metrics()
            .rejected_actions
            .get("refined:followed")
            .copied(),
        Some(1)
    );
    let robot1 = dispatches(&p, &outs);
    assert!(
        robot1.iter().any(|d| d.0 == RobotId(1)),
        "robot 1's grab goes out: {outs:?}"
    );
    // Kept after hearing why: dispatched, not asked again.
    let kept = answer(&[(0, &["[goexplore] <livingroom> (0)", "replan"])]);
    let outs = answer_one(&mut p, &outs, kept);
    let sent = dispatches(&p, &outs);
    assert!(
        sent.iter().any(|d| d.0 == RobotId(0)
            && matches!(d.1, Action::Explore { room, .. } if room == RoomId(0))),
        "{outs:?}"
    );
}

/// Robot 0's first chain explores the kitchen where its intention
/// (`intention`) asks for apple 11; robot 1 takes apple 10. The outputs
/// after the answer.
fn answered_off_its_intention(mode: PlannerMode, intention: &str) -> (Planner, Vec<PlannerOutput>) {
    let mut p = planner(mode);
    start(&mut p);
    let outs = p.poll(0);
    let mut ans = answer(&[
        (0, &["[goexplore] <kitchen> (1)", "[goput] <bed> (0)"]),
        (1, &["[gograb] <apple> (10)", "[goput] <bed> (0)"]),
    ]);
    ans.proposals[0].intention = intention.into();
    let outs = answer_one(&mut p, &outs, ans);
    (p, outs)
}

/// A chain whose intention names a pickup that no action of it does (here
/// a model put robot 1's explore where its own grab of apple 11 was) is
/// sent back once, the pickup named; an answer that still lacks it is
/// followed. Without intentions nothing says what the chain was for, and
/// the same answer is dispatched.
#[test]
fn a_chain_that_lacks_what_its_intention_names_is_refined_once() {
    let run = |mode: PlannerMode| {
        let (p, outs) =
            answered_off_its_intention(mode, "fetch apple (11), then deliver to bed (0)");
        let reason = asks(&outs).into_iter().find_map(|q| match &q.kind {
            RequestKind::Refine { robot, reason, .. } if *robot == RobotId(0) => {
                Some(reason.clone())
            }
            _ => None,
        });
        let sent = dispatches(&p, &outs).iter().any(|d| d.0 == RobotId(0));
        (p, outs, reason, sent)
    };
    let (mut p, outs, reason, sent) = run(PlannerMode::Elhplan);
    let reason = reason.unwrap_or_else(|| panic!("robot 0's chain went out: {outs:?}"));
    assert!(
        reason.contains("apple (11)") && reason.contains("intention"),
        "{reason}"
    );
    assert!(!sent);
    assert_eq!(
        p.metrics()
            .rejected_actions
            .get("refined:off-intention")
            .copied(),
        Some(1)
    );
    let mut again = answer(&[(0, &["[goexplore] <kitchen> (1)", "[goput] <bed> (0)"])]);
    again.proposals[0].intention = "fetch apple (11), then deliver to bed (0)".into();
    let outs = answer_one(&mut p, &outs, again);
    assert!(
        dispatches(&p, &outs)
            .iter()
            .any(|d| d.0 == RobotId(0) && matches!(d.1, Action::Explore { .. })),
        "kept after hearing why: {outs:?}"
    );
    let (p, _, reason, sent) = run(PlannerMode::NoIntention);
    assert_eq!((reason, sent), (None, true));
    assert_eq!(
        p.metrics().rejected_actions.get("refined:off-intention"),
        None
    );
}

/// The off-intention advice is heard at most `MAX_OFF_INTENTION_ASKS`
/// times per construction or insertion: repairs that each serve one named
/// thing and drop the other (reworded, so no restatement) stop ping-ponging
/// there, and the last one goes out.
#[test]
fn repairs_that_swap_what_the_intention_names_are_sent_back_a_bounded_number_of_times() {
    let (mut p, mut outs) = answered_off_its_intention(
        PlannerMode::Elhplan,
        "fetch apple (11), then explore kitchen (1)",
    );
    let off_intention = |outs: &[PlannerOutput]| {
        asks(outs).into_iter().any(|q| match &q.kind {
            RequestKind::Refine { robot, reason, .. } => {
                *robot == RobotId(0) && reason.contains("intention")
            }
            _ => false,
        })
    };
    assert!(
        off_intention(&outs),
        "the first chain lacks apple (11): {outs:?}"
    );
    let repairs: [(&[&str], &str); 2] = [
        (
            &["[gograb] <apple> (11)", "[goput] <bed> (0)"],
            "get apple (11) first, then explore kitchen (1)",
        ),
        (
            &["[goexplore] <kitchen> (1)", "[goput] <bed> (0)"],
            "explore kitchen (1), and later apple (11)",
        ),
    ];
    for (i, (actions, intention)) in repairs.into_iter().enumerate() {
        let mut again = answer(&[(0, actions)]);
        again.proposals[0].intention = intention.into();
        outs = answer_one(&mut p, &outs, again);
        // the second repair is the last one sent back; the cost check may
        // still ask about a nearer target, which is its own advice
        assert_eq!(off_intention(&outs), i == 0, "repair {i}: {outs:?}");
    }
    assert_eq!(
        p.metrics()
            .rejected_actions
            .get("refined:off-intention")
            .copied(),
        Some(u64::from(super::validate::MAX_OFF_INTENTION_ASKS))
    );
}

/// A repair that keeps the chain's intention (a choice: the rest of the
/// chain and its intention stay) is not asked about again for naming what
/// the validator itself refused: the cost check swaps apple 11 for the
/// nearer apple 10, and the grab of 10 goes out.
#[test]
fn a_repair_that_keeps_the_intention_is_not_sent_back_for_it() {
    let mut p = planner(PlannerMode::Elhplan);
    let apples = [
        seen(10, "apple", 2, 11.0, 1.0),
        seen(11, "apple", 2, 14.5, 4.5),
    ];
    p.on_report(&Rep::new(0, 0, 2, 10.5, 0.5).sees(&apples).0);
    p.on_report(&Rep::new(1, 0, 0, 1.0, 2.0).0);
    let outs = p.poll(0);
    let said = "fetch apple (11), then deliver to bed (0)";
    let mut ans = answer(&[
        (0, &["[gograb] <apple> (11)", "[transport] <bed> (0)"]),
        (1, &["[wait]"]),
    ]);
    ans.proposals[0].intention = said.into();
    let outs = answer_one(&mut p, &outs, ans);
    assert!(refines_grab(&outs, 0, 11, &["nearer now"]), "{outs:?}");
    let mut choice = answer(&[(0, &["[gograb] <apple> (10)", "[transport] <bed> (0)"])]);
    choice.proposals[0].intention = said.into();
    let outs = answer_one(&mut p, &outs, choice);
    assert!(dispatches_grab(&p, &outs, 0, 10), "{outs:?}");
    assert_eq!(
        p.metrics().rejected_actions.get("refined:off-intention"),
        None
    );
}
