//! Refinement by choice: when validation refuses a chain's next action, a
//! reasoner may answer with the one action that takes its place
//! (`{"choice": "<action>"}`), the rest of the chain kept, instead of
//! writing the chain out; a chain written out is still accepted. The repairs
//! offered are the robot's action space, which the prompt already lists (no
//! second list costs prompt tokens); under constrained decoding they are the
//! choice's enum. The prompt says so, the codec expands a choice, and the
//! heuristic (so also the synthetic reasoner) answers by choice whenever its
//! own chain has that form; all derive the repairs from the request with
//! [`offered`], so they cannot disagree.

use super::{ReasonerRequest, RequestKind};
use crate::space::action_space;
use shared_types::chain::until_replan;
use shared_types::{Action, RobotId, parse_action};
use thiserror::Error;

/// A choice that names no repair of the request.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum ChoiceError {
    /// The request offers no repairs (not a refinement of the next action).
    #[error("this request offers no repairs to choose from: give the refined chain")]
    NoneOffered,
    /// The choice is not a feasible action for the robot now.
    #[error("choice `{0}` is not in the robot's action space now")]
    NotOffered(String),
}

/// The refined robot, its chain's actions from the refused action on, and
/// the refused action, when the request refines the chain's next action
/// (a background refinement of a later step offers no choice: what is
/// feasible there is a prediction).
fn refined(req: &ReasonerRequest) -> Option<(RobotId, &[Action], Action)> {
    let RequestKind::Refine {
        robot,
        chain,
        failed,
        ..
    } = &req.kind
    else {
        return None;
    };
    let rest = chain.remaining();
    (rest.first() == Some(failed)).then_some((*robot, rest, *failed))
}

/// The repairs `req` offers: the robot's feasible actions (its action
/// space, `[wait]` included) but the refused one. Empty unless the request
/// refines the chain's next action.
pub fn offered(req: &ReasonerRequest) -> Vec<Action> {
    let Some((robot, _, failed)) = refined(req) else {
        return Vec::new();
    };
    let mut v = action_space(&req.start_state(robot), robot);
    v.retain(|a| *a != failed);
    v
}

/// The chain a choice of `req` stands for: the chosen action (its text, as
/// the action space writes it), then the rest of the chain after the
/// refused action.
pub fn chosen(req: &ReasonerRequest, choice: &str) -> Result<Vec<Action>, ChoiceError> {
    let (_, rest, _) = refined(req).ok_or(ChoiceError::NoneOffered)?;
    let a = parse_action(choice, &req.state.name_table())
        .ok()
        .filter(|a| offered(req).contains(a))
        .ok_or_else(|| ChoiceError::NotOffered(choice.to_string()))?;
    Ok(kept(a, rest))
}

/// `a` in place of the refused action (`rest[0]`), then the rest.
fn kept(a: Action, rest: &[Action]) -> Vec<Action> {
    let mut out = vec![a];
    out.extend_from_slice(&rest[1..]);
    out
}

/// The choice a reasoner that means `actions` answers `req` with, if any:
/// they start with an offered repair and then commit to what the chain's
/// rest commits to (the same actions up to the next `replan`; what a chain
/// only foresees after it is the kept rest's). Returns the chosen action
/// and the chain the choice stands for ([`chosen`]'s, not `actions`).
pub fn as_choice(req: &ReasonerRequest, actions: &[Action]) -> Option<(Action, Vec<Action>)> {
    let (_, rest, _) = refined(req)?;
    let (first, tail) = actions.split_first()?;
    if until_replan(tail) != until_replan(&rest[1..]) || !offered(req).contains(first) {
        return None;
    }
    Some((*first, kept(*first, rest)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::heuristic::HeuristicReasoner;
    use crate::llm::{CoreCodec, DecodeError, PromptCodec};
    use crate::memory::StateEstimate;
    use crate::planner::testkit::{self, Rep, cls, seen};
    use crate::prompt::CaseLibrary;
    use serde_json::json;
    use shared_types::{ActionChain, ObjectId, SuiteKind};
    use std::sync::Arc;

    fn grab(id: u16) -> Action {
        Action::Grab {
            object: ObjectId(id),
            class: cls("apple"),
        }
    }
    fn bed() -> Action {
        Action::Transport {
            object: ObjectId(0),
            class: cls("bed"),
        }
    }

    /// Robot 0 in the bedroom beside apple 10; its chain's next action grabs
    /// apple 11, which validation refused (say, a teammate took it).
    fn refine(next_is_failed: bool) -> ReasonerRequest {
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 1, 1, 0)).unwrap();
        let apples = [
            seen(10, "apple", 2, 11.0, 1.0),
            seen(11, "apple", 2, 14.5, 4.5),
        ];
        s.apply_report(&Rep::new(0, 0, 2, 10.5, 0.5).sees(&apples).0)
            .unwrap();
        let mut chain = ActionChain::new(
            "fetch an apple",
            Default::default(),
            vec![Action::Wait, grab(11), bed()],
            1,
        );
        if next_is_failed {
            chain.advance();
        }
        ReasonerRequest {
            id: 1,
            kind: RequestKind::Refine {
                robot: RobotId(0),
                chain,
                failed: grab(11),
                reason: "object 11 is held by another robot".into(),
            },
            state: Arc::new(s),
            chains: vec![None],
            with_intention: true,
        }
    }

    #[test]
    fn a_choice_puts_a_feasible_action_in_the_refused_ones_place_and_keeps_the_rest() {
        let req = refine(true);
        assert!(offered(&req).contains(&grab(10)));
        assert!(!offered(&req).contains(&grab(11)), "not the refused action");
        assert_eq!(
            chosen(&req, "[gograb] <apple> (10)"),
            Ok(vec![grab(10), bed()])
        );
        // Not feasible now (nothing held), or not an action at all.
        assert!(matches!(
            chosen(&req, "[transport] <bed> (0)"),
            Err(ChoiceError::NotOffered(_))
        ));
        assert!(matches!(
            chosen(&req, "fly away"),
            Err(ChoiceError::NotOffered(_))
        ));
        // A chain that keeps the rest is that choice; one that changes what
        // the rest commits to is not.
        assert_eq!(
            as_choice(&req, &[grab(10), bed()]),
            Some((grab(10), vec![grab(10), bed()]))
        );
        assert_eq!(as_choice(&req, &[grab(10)]), None);
    }

    #[test]
    fn a_background_refinement_of_a_later_step_offers_no_choice() {
        let req = refine(false);
        assert!(offered(&req).is_empty());
        assert_eq!(
            chosen(&req, "[gograb] <apple> (10)"),
            Err(ChoiceError::NoneOffered)
        );
    }

    #[test]
    fn the_codec_expands_a_choice_and_asks_again_for_one_not_offered() {
        let req = refine(true);
        let codec = CoreCodec::new(Arc::new(CaseLibrary::load()));
        let d = codec
            .decode(&req, &json!({"choice": "[gograb] <apple> (10)"}))
            .expect("a feasible choice");
        assert_eq!(
            d.proposals[0].action_texts(),
            ["[gograb] <apple> (10)", "[transport] <bed> (0)"]
        );
        assert_eq!(d.proposals[0].intention, "fetch an apple");
        let e = codec
            .decode(&req, &json!({"choice": "[gograb] <apple> (99)"}))
            .unwrap_err();
        assert!(
            matches!(&e, DecodeError::Actions(m) if m[0].contains("(99)")),
            "{e:?}"
        );
        let e = codec.decode(&req, &json!({"choice": 3})).unwrap_err();
        assert!(matches!(e, DecodeError::Shape(_)), "{e:?}");
        // The prompt says how to answer by choice, and the constrained
        // schema offers the action space as the choice's enum.
        let p = codec.render(&req);
        assert!(p.user.contains("{\"choice\": \"<action>\"}"), "{}", p.user);
        let schema = p.schema.expect("schema").constrained.expect("constrained");
        let e = &schema["anyOf"][0]["properties"]["choice"]["enum"];
        assert!(
            e.as_array()
                .is_some_and(|a| a.contains(&json!("[gograb] <apple> (10)")))
        );
    }

    #[test]
    fn the_heuristic_answers_by_choice_when_its_chain_keeps_the_rest() {
        let req = refine(true);
        let a = HeuristicReasoner::new().answer_now(&req);
        assert_eq!(
            a.proposals[0].action_texts(),
            ["[gograb] <apple> (10)", "[transport] <bed> (0)"]
        );
        // `{"choice":"[gograb] <apple> (10)"}` against a whole chain.
        assert!(a.usage.completion_tokens < 20, "{:?}", a.usage);
    }
}
