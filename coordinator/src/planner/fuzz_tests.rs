//! Fuzzing of reasoner answers, the one input an LLM controls. Answers are
//! the heuristic's own JSON, mutated the ways a small model garbles text
//! (cut, wrapped in prose, wrong ids, wrong verbs, unknown names, broken
//! quoting) or replaced by noise, then run through the real decode path
//! (`extract_json` + [`CoreCodec`]). Nothing may panic; an answer the codec
//! accepts must resolve against ŝ_t without one error and name only robots
//! that were asked; and whole episodes fed such answers dispatch nothing
//! infeasible (`run_with` asserts it on every dispatch).
//!
//! The short pass runs in CI (`ELHPLAN_FUZZ_CASES`, default 20 000 texts);
//! `cargo test -p coordinator --release fuzz -- --ignored` runs a million.

use super::world_tests::{run_with, transport_world};
use super::*;
use crate::heuristic::HeuristicReasoner;
use crate::llm::{CoreCodec, PromptCodec, asked_robots, extract_json};
use crate::prompt::CaseLibrary;
use crate::reasoner::{ReasonerAnswer, ReasonerRequest};
use std::cell::RefCell;

/// Requests of real (toy-world) episodes in every mode, with the heuristic's
/// clean answer text for each.
fn corpus() -> Vec<(ReasonerRequest, String)> {
    let h = HeuristicReasoner::new();
    let seen = RefCell::new(Vec::new());
    for mode in PlannerMode::ALL {
        run_with(transport_world(2), mode, 4000, &|req| {
            let a = h.answer_now(req);
            let text = answer_text(req, &a);
            let mut s = seen.borrow_mut();
            if s.len() < 400 {
                s.push((req.clone(), text));
            }
            a
        });
    }
    seen.into_inner()
}

/// An answer as the JSON text an LLM would send (the synthetic reasoner's
/// rendering of it).
fn answer_text(req: &ReasonerRequest, a: &ReasonerAnswer) -> String {
    crate::prompt::answer_json(req.kind.stage(), &a.proposals, &a.reason).to_string()
}

const VERBS: [&str; 8] = [
    "[gograb]",
    "[goput]",
    "[goexplore]",
    "[goopen]",
    "[replan]",
    "[wait]",
    "[fly]",
    "[]",
];
const NUMBERS: [&str; 9] = [
    "0",
    "1",
    "2",
    "-1",
    "7",
    "65535",
    "4294967296",
    "1e308",
    "NaN",
];
const NAMES: [&str; 6] = [
    "<apple>",
    "<bed>",
    "<robot>",
    "<>",
    "<\u{1F916}>",
    "<fridge",
];
const WRAPS: [(&str, &str); 5] = [
    (
        "Sure! Here is the plan:\n```json\n",
        "\n```\nHope this helps.",
    ),
    ("", "}"),
    ("{\"answer\": ", "}"),
    ("\"", "\""),
    ("<think>hmm</think>", ""),
];

/// One garbled answer from a clean one.
fn garble(rng: &mut fastrand::Rng, clean: &str) -> String {
    if rng.u8(0..20) == 0 {
        // noise, half of it printable
        let n = rng.usize(0..200);
        return (0..n)
            .map(|_| {
                if rng.bool() {
                    rng.alphanumeric()
                } else {
                    char::from_u32(rng.u32(0..0x2_0000)).unwrap_or('?')
                }
            })
            .collect();
    }
    let mut s = clean.to_string();
    for _ in 0..rng.usize(1..4) {
        let cuts: Vec<usize> = s.char_indices().map(|(i, _)| i).collect();
        let at = if cuts.is_empty() {
            0
        } else {
            cuts[rng.usize(0..cuts.len())]
        };
        match rng.u8(0..9) {
            0 => s.truncate(at),
            1 => {
                let (a, b) = WRAPS[rng.usize(0..WRAPS.len())];
                s = format!("{a}{s}{b}");
            }
            2 => swap_token(&mut s, rng, &VERBS, '[', ']'),
            3 => swap_token(&mut s, rng, &NAMES, '<', '>'),
            4 => swap_number(&mut s, rng),
            5 => s.insert(
                at,
                ['"', ',', '{', '}', '[', ']', ':', '\\'][rng.usize(0..8)],
            ),
            6 => {
                // duplicate a slice (repeated keys, doubled chains)
                let end = cuts
                    .get(rng.usize(0..cuts.len().max(1)))
                    .copied()
                    .unwrap_or(at);
                let (lo, hi) = (at.min(end), at.max(end));
                let piece = s[lo..hi].to_string();
                s.insert_str(hi, &piece);
            }
            7 => {
                s = s.replace(
                    "robot_id",
                    ["agent", "Robot_ID", "id", "robot"][rng.usize(0..4)],
                )
            }
            _ => {
                if !s.is_empty() && at < s.len() {
                    s.remove(at);
                }
            }
        }
    }
    s
}

/// Replaces one `open..close` token of `s` with a pick from `pool`.
fn swap_token(s: &mut String, rng: &mut fastrand::Rng, pool: &[&str], open: char, close: char) {
    let starts: Vec<usize> = s.match_indices(open).map(|(i, _)| i).collect();
    if starts.is_empty() {
        return;
    }
    let a = starts[rng.usize(0..starts.len())];
    if let Some(len) = s[a..].find(close) {
        s.replace_range(a..a + len + 1, pool[rng.usize(0..pool.len())]);
    }
}

/// Replaces one run of digits with a pick from [`NUMBERS`].
fn swap_number(s: &mut String, rng: &mut fastrand::Rng) {
    let digits: Vec<usize> = s
        .char_indices()
        .filter(|(_, c)| c.is_ascii_digit())
        .map(|(i, _)| i)
        .collect();
    if digits.is_empty() {
        return;
    }
    let a = digits[rng.usize(0..digits.len())];
    let len = s[a..]
        .find(|c: char| !c.is_ascii_digit())
        .unwrap_or(s.len() - a);
    s.replace_range(a..a + len, NUMBERS[rng.usize(0..NUMBERS.len())]);
}

#[derive(Default)]
struct Tally {
    json: u64,
    accepted: u64,
}

/// Decodes one text; panics (with the text) if an accepted answer breaks
/// the codec's promise.
fn check(codec: &CoreCodec, req: &ReasonerRequest, text: &str, tally: &mut Tally) {
    let Ok(value) = extract_json(text) else {
        return;
    };
    tally.json += 1;
    let Ok(decoded) = codec.decode(req, &value) else {
        return;
    };
    tally.accepted += 1;
    let asked = asked_robots(&req.kind);
    for p in &decoded.proposals {
        assert!(
            asked.contains(&p.robot),
            "accepted a chain for robot {} that was not asked: {text}",
            p.robot
        );
        let (ok, errs) = crate::space::resolve_lenient(&req.state, &p.action_texts());
        assert!(
            errs.is_empty() && ok == p.actions,
            "accepted an answer that does not resolve against ŝ_t ({errs:?}): {text}"
        );
    }
}

fn fuzz_texts(n: u64) {
    let corpus = corpus();
    assert!(corpus.len() >= 20, "too few requests: {}", corpus.len());
    let codec = CoreCodec::new(std::sync::Arc::new(CaseLibrary::load()));
    let mut rng = fastrand::Rng::with_seed(fuzz_seed());
    let mut tally = Tally::default();
    for _ in 0..n {
        let (req, clean) = &corpus[rng.usize(0..corpus.len())];
        let text = garble(&mut rng, clean);
        check(&codec, req, &text, &mut tally);
    }
    println!(
        "{n} garbled answers: {} parsed as JSON, {} accepted by the codec",
        tally.json, tally.accepted
    );
    // both sides exercised: garbling that always breaks the JSON would test
    // only the extractor, garbling that never does only the happy path
    assert!(tally.json > n / 10, "only {} parsed", tally.json);
    assert!(tally.accepted > n / 100, "only {} accepted", tally.accepted);
    assert!(tally.accepted < n, "every garbled answer was accepted");
}

/// Whole episodes whose every answer is garbled first; a text the codec
/// refuses becomes an empty answer (what a failed call leaves the planner
/// with: its rules fall back).
fn fuzz_episodes(n: u64) {
    let codec = CoreCodec::new(std::sync::Arc::new(CaseLibrary::load()));
    let h = HeuristicReasoner::new();
    for e in 0..n {
        let mode = PlannerMode::ALL[(e as usize) % PlannerMode::ALL.len()];
        let rng = RefCell::new(fastrand::Rng::with_seed(fuzz_seed() ^ e));
        let out = run_with(transport_world(2), mode, 4000, &|req| {
            let clean = h.answer_now(req);
            let text = garble(&mut rng.borrow_mut(), &answer_text(req, &clean));
            let proposals = extract_json(&text)
                .ok()
                .and_then(|v| codec.decode(req, &v).ok())
                .map(|d| d.proposals)
                .unwrap_or_default();
            ReasonerAnswer { proposals, ..clean }
        });
        assert_eq!(out.metrics.dispatched_infeasible, 0, "episode {e} ({mode})");
    }
}

fn fuzz_seed() -> u64 {
    std::env::var("ELHPLAN_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0xa115_ea5e)
}

fn cases(default: u64) -> u64 {
    std::env::var("ELHPLAN_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

#[test]
fn fuzz_answers_short() {
    fuzz_texts(cases(20_000));
    fuzz_episodes(PlannerMode::ALL.len() as u64);
}

#[test]
#[ignore = "long: a million garbled answers and 500 episodes; run in release"]
fn fuzz_answers_million() {
    fuzz_texts(cases(1_000_000));
    fuzz_episodes(500);
}
