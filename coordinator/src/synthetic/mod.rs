//! The synthetic fallible reasoner (`--reasoner synthetic`): answers every
//! request like the heuristic, then corrupts the answer with a seeded
//! mistake model ([`mistakes`]; rates and their sources in `MISTAKES.md`),
//! and emits the answer as JSON *text* that goes through the LLM path's
//! extraction, codec ([`CoreCodec`]: shape and action-space parsing), repair
//! and fallback. Deterministic in lockstep: each request draws from an RNG
//! seeded by (seed, request id), and the stale-view history is kept in call
//! order.
//!
//! Token usage: the first call costs exactly the heuristic's estimate; each
//! repair call adds the prompt again plus the bad answer and the repair
//! message (prompt tokens) and the corrected answer (completion tokens).
//! A repair fixes what the repair message names (the JSON, unknown ids)
//! and keeps the answer's other mistakes, which validation must catch.

pub mod mistakes;

use crate::heuristic::HeuristicReasoner;
use crate::llm::{CoreCodec, DecodeError, PromptCodec, extract_json, repair_message};
use crate::memory::StateEstimate;
use crate::prompt::{self, CaseLibrary};
use crate::reasoner::{
    BoxFuture, ChainProposal, Reasoner, ReasonerAnswer, ReasonerError, ReasonerRequest, Usage,
};
use crate::tokens;
pub use mistakes::{MistakeKind, MistakeRates, MistakeSpecError};
use shared_types::Action;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

/// How many requests back a stale view looks.
const STALE_BY: usize = 3;

/// Draws and applications per kind (a drawn mistake may find no candidate).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MistakeCounts {
    /// Times the kind was drawn, per [`MistakeKind::index`].
    pub drawn: [u64; 8],
    /// Times it changed the answer.
    pub applied: [u64; 8],
    /// Chances to draw it (proposals or answers).
    pub chances: [u64; 8],
}

/// The fallible reasoner over the heuristic.
#[derive(Clone)]
pub struct SyntheticReasoner {
    inner: HeuristicReasoner,
    codec: Arc<CoreCodec>,
    rates: MistakeRates,
    seed: u64,
    max_repairs: u32,
    history: Arc<Mutex<VecDeque<Arc<StateEstimate>>>>,
    counts: Arc<Mutex<MistakeCounts>>,
}

impl SyntheticReasoner {
    /// A synthetic reasoner with `rates`, seeded with `seed`; one repair
    /// call per answer, as the LLM client's default.
    pub fn new(rates: MistakeRates, seed: u64) -> SyntheticReasoner {
        let cases = Arc::new(CaseLibrary::load());
        SyntheticReasoner {
            inner: HeuristicReasoner::new(),
            codec: Arc::new(CoreCodec::new(cases)),
            rates,
            seed,
            max_repairs: 1,
            history: Arc::new(Mutex::new(VecDeque::new())),
            counts: Arc::new(Mutex::new(MistakeCounts::default())),
        }
    }

    /// What was drawn and applied so far.
    pub fn counts(&self) -> MistakeCounts {
        self.counts.lock().map(|c| *c).unwrap_or_default()
    }

    /// The rates in use.
    pub fn rates(&self) -> &MistakeRates {
        &self.rates
    }

    fn draw(&self, kind: MistakeKind, rng: &mut fastrand::Rng, c: &mut MistakeCounts) -> bool {
        let r = self.rates.rate(kind);
        c.chances[kind.index()] += 1;
        let hit = r > 0.0 && rng.f64() < r;
        if hit {
            c.drawn[kind.index()] += 1;
        }
        hit
    }

    /// The answer text the "model" writes for `req` (mistakes applied), and
    /// the text it writes when asked to repair: told its JSON is broken or
    /// an id is unknown, it fixes that and keeps its other mistakes (the
    /// unavailable, infeasible, double-claimed, stale or left-out actions
    /// go on to validation, as an LLM's would).
    fn texts(
        &self,
        req: &ReasonerRequest,
        clean: &ReasonerAnswer,
        stale: Option<Arc<StateEstimate>>,
    ) -> (String, String) {
        let clean_text = prompt::answer_for(req, &clean.proposals, &clean.reason).to_string();
        if !self.rates.any() {
            return (clean_text.clone(), clean_text);
        }
        let mut rng = fastrand::Rng::with_seed(
            self.seed ^ req.id.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17),
        );
        let mut c = MistakeCounts::default();
        let mut proposals = clean.proposals.clone();
        if self.draw(MistakeKind::StaleView, &mut rng, &mut c)
            && let Some(old) = stale
        {
            let mut old_req = req.clone();
            old_req.state = old;
            proposals = self.inner.answer_now(&old_req).proposals;
            c.applied[MistakeKind::StaleView.index()] += 1;
        }
        let mut repaired = proposals.clone();
        for (p, fixed) in proposals.iter_mut().zip(repaired.iter_mut()) {
            *fixed = self.corrupt_proposal(req, p, &mut rng, &mut c);
        }
        if proposals.len() >= 2 && self.draw(MistakeKind::RobotLeftOut, &mut rng, &mut c) {
            let i = rng.usize(..proposals.len());
            proposals.remove(i);
            repaired.remove(i);
            c.applied[MistakeKind::RobotLeftOut.index()] += 1;
        }
        let repair_text = prompt::answer_for(req, &repaired, &clean.reason).to_string();
        let mut text = prompt::answer_for(req, &proposals, &clean.reason).to_string();
        if self.draw(MistakeKind::MalformedJson, &mut rng, &mut c) && text.len() > 2 {
            let cuts: Vec<usize> = text.char_indices().map(|(i, _)| i).skip(1).collect();
            let at = cuts[rng.usize(..cuts.len().saturating_sub(1).max(1))];
            text.truncate(at);
            c.applied[MistakeKind::MalformedJson.index()] += 1;
        }
        if let Ok(mut all) = self.counts.lock() {
            for k in 0..8 {
                all.drawn[k] += c.drawn[k];
                all.applied[k] += c.applied[k];
                all.chances[k] += c.chances[k];
            }
        }
        (text, repair_text)
    }

    /// Applies the per-proposal mistakes to `p`; returns the proposal as a
    /// repair would write it (the invented ids put back, the rest kept).
    fn corrupt_proposal(
        &self,
        req: &ReasonerRequest,
        p: &mut ChainProposal,
        rng: &mut fastrand::Rng,
        c: &mut MistakeCounts,
    ) -> ChainProposal {
        let s = &req.state;
        let mut acts = p.actions.clone();
        let mut changed = false;
        let mut invented: Vec<(Action, Action)> = Vec::new();
        for kind in MistakeKind::ALL.into_iter().filter(|k| k.per_proposal()) {
            if !self.draw(kind, rng, c) {
                continue;
            }
            let applied = match kind {
                MistakeKind::InvalidId => match mistakes::invalid_id(s, &mut acts, rng) {
                    Some((i, was)) => {
                        invented.push((was, acts[i]));
                        true
                    }
                    None => false,
                },
                MistakeKind::Unavailable => mistakes::unavailable(s, p.robot, &mut acts, rng),
                MistakeKind::Infeasible => mistakes::infeasible(s, p.robot, &mut acts, rng),
                MistakeKind::DoubleClaim => mistakes::double_claim(req, p.robot, &mut acts, rng),
                MistakeKind::MissingReplan => mistakes::missing_replan(&mut acts),
                _ => false,
            };
            if applied {
                c.applied[kind.index()] += 1;
                changed = true;
            }
        }
        let mut fixed = p.clone();
        if changed {
            p.actions = acts.clone();
            // Later mistakes may have shifted or replaced the invented
            // action: put it back wherever it still is.
            for (was, bad) in invented {
                if let Some(j) = acts.iter().position(|a| *a == bad) {
                    acts[j] = was;
                }
            }
            fixed.actions = acts;
        }
        fixed
    }

    /// Extraction and the codec's checks, as the LLM client does them.
    fn check(&self, req: &ReasonerRequest, text: &str) -> Result<crate::llm::Decoded, DecodeError> {
        let value = extract_json(text).map_err(|e| DecodeError::Shape(vec![e.to_string()]))?;
        self.codec.decode(req, &value)
    }

    /// Records `req`'s ŝ_t in the call-order history and returns the view
    /// `STALE_BY` requests back (cheap: done in `call`, so the order is
    /// the planner's).
    fn remember(&self, req: &ReasonerRequest) -> Option<Arc<StateEstimate>> {
        let mut h = match self.history.lock() {
            Ok(h) => h,
            Err(p) => p.into_inner(),
        };
        let old = (h.len() >= STALE_BY).then(|| h[h.len() - STALE_BY].clone());
        h.push_back(req.state.clone());
        while h.len() > STALE_BY {
            h.pop_front();
        }
        old
    }

    /// Answers synchronously (what `call`'s future does; also for tests).
    pub fn answer_now(&self, req: &ReasonerRequest) -> ReasonerAnswer {
        let stale = self.remember(req);
        self.answer_with(req, stale)
    }

    fn answer_with(
        &self,
        req: &ReasonerRequest,
        stale: Option<Arc<StateEstimate>>,
    ) -> ReasonerAnswer {
        let clean = self.inner.answer_now(req);
        let (text, repair_text) = self.texts(req, &clean, stale);
        let mut usage = clean.usage;
        let mut notes = clean.notes;
        notes.calls = 1;
        let mut reply = text;
        let mut attempt = 0u32;
        loop {
            match self.check(req, &reply) {
                Ok(d) => {
                    if attempt == 0 {
                        notes.json_valid = true;
                    }
                    notes.repaired = attempt > 0;
                    return ReasonerAnswer {
                        proposals: d.proposals,
                        reason: d.reason,
                        usage,
                        latency: clean.latency,
                        notes,
                    };
                }
                Err(e) => {
                    if attempt == 0 {
                        notes.json_valid = matches!(e, DecodeError::Actions(_));
                    }
                    if attempt >= self.max_repairs {
                        break;
                    }
                    attempt += 1;
                    notes.repaired = true;
                    notes.calls += 1;
                    usage.add(&Usage {
                        prompt_tokens: clean.usage.prompt_tokens
                            + tokens::count(&reply)
                            + tokens::count(&repair_message(&e)),
                        completion_tokens: tokens::count(&repair_text),
                        cached_prompt_tokens: 0,
                        estimated: true,
                    });
                    reply = repair_text.clone();
                }
            }
        }
        // Repair failed too: the heuristic answers, as the LLM path's fallback.
        notes.fell_back = true;
        ReasonerAnswer {
            proposals: clean.proposals,
            reason: format!("fallback to heuristic: {}", clean.reason),
            usage,
            latency: clean.latency,
            notes,
        }
    }
}

impl Reasoner for SyntheticReasoner {
    fn name(&self) -> String {
        format!("synthetic:{}", self.rates)
    }

    fn call(&self, req: ReasonerRequest) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>> {
        // The history is kept in call order, so lockstep episodes repeat;
        // the draws depend on (seed, request id) only; the work runs in the
        // future, as the heuristic's does.
        let stale = self.remember(&req);
        let me = self.clone();
        Box::pin(async move { Ok(me.answer_with(&req, stale)) })
    }

    fn for_episode(&self) -> Option<Arc<dyn Reasoner>> {
        let mut fresh = self.clone();
        fresh.history = Arc::new(Mutex::new(VecDeque::new()));
        fresh.counts = Arc::new(Mutex::new(MistakeCounts::default()));
        Some(Arc::new(fresh))
    }
}

#[cfg(test)]
mod tests;
