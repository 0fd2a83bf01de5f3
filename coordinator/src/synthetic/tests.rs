//! The mistake model: each kind at its rate, seeded, the `none` rates
//! answer exactly like the heuristic, and a repair costs tokens.

use super::*;
use crate::planner::testkit::{self, Rep, seen};
use crate::reasoner::RequestKind;
use shared_types::{Action, ActionChain, ObjectId, RobotId, SubGoal, SuiteKind};

fn request(id: u64) -> ReasonerRequest {
    let mut s = StateEstimate::from_brief(&testkit::brief(SuiteKind::Household, 2, 2, 1)).unwrap();
    let sights = [
        seen(10, "apple", 0, 1.0, 1.0),
        seen(11, "apple", 0, 3.0, 1.0),
    ];
    s.apply_report(&Rep::new(0, 1, 0, 1.0, 2.0).sees(&sights).explored(0).0)
        .unwrap();
    s.apply_report(&Rep::new(1, 1, 1, 7.0, 2.0).0).unwrap();
    let grab = Action::Grab {
        object: ObjectId(11),
        class: testkit::cls("apple"),
    };
    let teammate = ActionChain::new("fetch", SubGoal::default(), vec![grab], 1);
    ReasonerRequest {
        id,
        kind: RequestKind::Construct {
            robots: vec![RobotId(0), RobotId(1)],
        },
        state: Arc::new(s),
        chains: vec![None, Some(teammate)],
        with_intention: true,
    }
}

#[test]
fn none_answers_exactly_like_the_heuristic() {
    let syn = SyntheticReasoner::new(MistakeRates::none(), 7);
    let heu = HeuristicReasoner::new();
    for id in 1..20 {
        let req = request(id);
        let (a, b) = (syn.answer_now(&req), heu.answer_now(&req));
        assert_eq!(a.proposals, b.proposals);
        assert_eq!(a.usage, b.usage);
        assert!(a.notes.json_valid && !a.notes.repaired && !a.notes.fell_back);
    }
}

#[test]
fn each_kind_appears_at_its_rate() {
    let rate = 0.3;
    let rates = MistakeRates {
        rates: [rate; 8],
        label: "test".into(),
    };
    let syn = SyntheticReasoner::new(rates, 42);
    let n = 3000;
    for id in 1..=n {
        syn.answer_now(&request(id));
    }
    let c = syn.counts();
    for k in MistakeKind::ALL {
        let i = k.index();
        let chances = c.chances[i] as f64;
        let per = if k.per_proposal() { 2 * n } else { n };
        assert_eq!(
            c.chances[i],
            per,
            "{}: one chance per {}",
            k.name(),
            if k.per_proposal() {
                "proposal"
            } else {
                "answer"
            }
        );
        let got = c.drawn[i] as f64 / chances;
        assert!(
            (got - rate).abs() < 0.03,
            "{}: drawn {got:.3}, want {rate}",
            k.name()
        );
        assert!(c.applied[i] > 0, "{}: never applied", k.name());
    }
}

#[test]
fn mistakes_are_seeded_and_repairs_cost_tokens() {
    let high = MistakeRates::preset("high").unwrap();
    let run = |seed| {
        let syn = SyntheticReasoner::new(high.clone(), seed);
        (1..60)
            .map(|id| syn.answer_now(&request(id)))
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (run(1), run(1), run(2));
    assert_eq!(a, b, "same seed, same answers");
    assert_ne!(a, c, "another seed, other mistakes");
    let heu = HeuristicReasoner::new().answer_now(&request(1)).usage;
    let repaired: Vec<&ReasonerAnswer> = a.iter().filter(|x| x.notes.repaired).collect();
    assert!(!repaired.is_empty());
    for x in &repaired {
        assert_eq!(x.notes.calls, 2);
        assert!(
            x.usage.prompt_tokens > 2 * heu.prompt_tokens,
            "{:?}",
            x.usage
        );
    }
    for x in a.iter().filter(|x| !x.notes.repaired) {
        assert_eq!(x.usage, heu, "no repair: the heuristic's estimate exactly");
    }
}

#[test]
fn invented_ids_and_cut_json_go_through_repair() {
    let only = |k: MistakeKind| {
        let mut r = MistakeRates::none();
        r.rates[k.index()] = 1.0;
        r.label = k.name().into();
        SyntheticReasoner::new(r, 3)
    };
    for k in [MistakeKind::InvalidId, MistakeKind::MalformedJson] {
        let a = only(k).answer_now(&request(5));
        assert!(
            a.notes.repaired && !a.notes.json_valid || k == MistakeKind::InvalidId,
            "{}",
            k.name()
        );
        assert!(a.notes.repaired, "{}", k.name());
        // Only that mistake was made, and the repair fixed it: clean.
        assert_eq!(
            a.proposals,
            HeuristicReasoner::new().answer_now(&request(5)).proposals
        );
    }
    // Told its JSON is broken, the model fixes the JSON, not its judgement:
    // the repaired answer still carries the infeasible action.
    let mut r = MistakeRates::none();
    r.rates[MistakeKind::MalformedJson.index()] = 1.0;
    r.rates[MistakeKind::Infeasible.index()] = 1.0;
    r.label = "cut+infeasible".into();
    let clean = HeuristicReasoner::new().answer_now(&request(5)).proposals;
    let mut kept = 0;
    for seed in 0..20 {
        let a = SyntheticReasoner::new(r.clone(), seed).answer_now(&request(5));
        assert!(!a.notes.fell_back, "seed {seed}: {a:?}");
        if a.notes.repaired && a.proposals != clean {
            kept += 1;
        }
    }
    assert!(
        kept >= 10,
        "the content mistake survived {kept} of 20 repairs"
    );
    // Precondition mistakes pass the codec: validation must catch them.
    let req = request(5);
    let a = only(MistakeKind::Infeasible).answer_now(&req);
    assert!(!a.notes.repaired);
    let acts = &a.proposals[0].actions;
    assert!(
        crate::space::feasible(&req.state, RobotId(0), &acts[0]).is_err(),
        "{:?}",
        a.proposals[0]
    );
}

/// The LLM's fallback (`HeuristicReasoner::unpriced`) answers with the same
/// chains as the heuristic but renders and tokenizes no prompt: its usage,
/// which the LLM reasoner would discard, is zero.
#[test]
fn the_unpriced_heuristic_plans_the_same_and_counts_no_tokens() {
    for id in 1..20 {
        let priced = HeuristicReasoner::new().answer_now(&request(id));
        let unpriced = HeuristicReasoner::unpriced().answer_now(&request(id));
        assert_eq!(priced.proposals, unpriced.proposals);
        assert_eq!(priced.reason, unpriced.reason);
        assert!(priced.usage.prompt_tokens > 0);
        assert_eq!(unpriced.usage, crate::reasoner::Usage::default());
    }
}
