//! What an answer does: proposals are parsed against ŝ_t, invalid actions
//! dropped and counted, and the rest installed as the robot's chain (or, in
//! the single-action ablation, as the one refined action). An unusable
//! answer, or none, hands the robot to the fallback rules.

use super::Planner;
use super::free_work::FreeWork;
use crate::reasoner::{ReasonerAnswer, ReasonerError, ReasonerRequest, RequestKind, Usage};
use crate::space;
use shared_types::{Action, ActionChain, RobotId, SubGoal};
use std::sync::Arc;
use std::time::Duration;

impl Planner {
    /// Handles a reasoner's result: proposals are parsed against ŝ_t, invalid
    /// actions dropped and counted; a failed or unusable answer falls back to
    /// the built-in rules, so no robot stalls.
    pub fn on_answer(&mut self, id: u64, result: Result<ReasonerAnswer, ReasonerError>) {
        let Some(p) = self.pending.remove(&id) else {
            self.metrics.stale_answers += 1;
            return;
        };
        for r in &p.robots {
            if self.slots[r.index()].in_flight == Some(id) {
                self.slots[r.index()].in_flight = None;
            }
        }
        if self.construct_in_flight == Some(id) {
            self.construct_in_flight = None;
        }
        let stage = p.req.kind.stage();
        let proposals = match result {
            Ok(ans) => {
                self.metrics.record_call(stage, &ans.usage, ans.latency);
                if ans.notes.fell_back {
                    self.metrics.fallbacks += 1;
                }
                Some(ans.proposals)
            }
            Err(ReasonerError::Cancelled) => return,
            Err(_) => {
                self.metrics.reasoner_errors += 1;
                self.metrics
                    .record_call(stage, &Usage::default(), Duration::ZERO);
                None
            }
        };
        let resolve_busy = matches!(p.req.kind, RequestKind::Resolve { .. });
        for (k, &r) in p.robots.iter().enumerate() {
            let cursor = self.chains[r.index()].as_ref().map_or(0, |c| c.cursor);
            if (self.slots[r.index()].version, cursor) != p.marks[k] {
                self.metrics.stale_answers += 1;
                continue;
            }
            let prop = proposals
                .as_ref()
                .and_then(|ps| ps.iter().find(|x| x.robot == r));
            let mut actions = prop.map_or_else(Vec::new, |p| p.actions.clone());
            if resolve_busy
                && let (Some(d), Some(first)) =
                    (self.state.robots[r.index()].doing, actions.first())
                && d == *first
            {
                actions.remove(0);
            }
            actions.truncate(self.config.max_chain_len.max(1));
            let one_action_refine = matches!(p.req.kind, RequestKind::Refine { .. })
                && self.config.mode.refines_single_action();
            let chain_stage = !self.config.mode.stepwise() && !p.early && !one_action_refine;
            if chain_stage
                && let Some(e) = super::trim::trim_self_contradictions(&self.state, r, &mut actions)
            {
                self.metrics.reject(format!("trimmed:{}", e.kind()));
            }
            // The refinement starts with the very action the validator just
            // refused, and it is still infeasible when the refined part
            // starts: asking again would loop (a small model does), so the
            // rules decide instead.
            if let RequestKind::Refine { failed, .. } = &p.req.kind
                && actions.first() == Some(failed)
                && space::feasible(&p.req.start_state(r), r, failed).is_err()
            {
                self.metrics.reject("refused-again");
                actions.clear();
            }
            if actions.is_empty() {
                self.metrics.fallbacks += 1;
                self.fall_back(r);
                self.preempt_default(r);
                continue;
            }
            let known = FreeWork::of(&p.req.state, &p.req.chains, r);
            let intention = match (prop, p.req.with_intention) {
                (Some(x), true) => x.intention.clone(),
                _ => String::new(),
            };
            // A construction or an insertion is a new intention, checked
            // afresh; a refinement answers advice and keeps the chain's mark.
            if !matches!(p.req.kind, RequestKind::Refine { .. }) {
                self.slots[r.index()].new_intention();
            }
            match (&p.req.kind, p.fix_index) {
                (RequestKind::Refine { .. }, Some(fix))
                    if self.config.mode.refines_single_action() =>
                {
                    let one = actions.iter().copied().find(|a| *a != Action::Replan);
                    match (one, self.chains[r.index()].as_mut()) {
                        (Some(a), Some(c)) if fix < c.actions.len() => {
                            c.actions[fix] = a;
                            c.iteration = p.iteration;
                            self.slots[r.index()].version += 1;
                            self.slots[r.index()].known = Some(known);
                        }
                        _ => {
                            self.metrics.fallbacks += 1;
                            self.fall_back(r);
                        }
                    }
                }
                (RequestKind::Construct { .. } | RequestKind::NextAction { .. }, _) => {
                    self.install(r, actions, intention, p.iteration, false, known);
                }
                // Planned before the robot saw what its action would find:
                // kept behind a `replan` that is passed over when nothing new
                // became known since the (predicted) state it was asked on,
                // and asked again when something did.
                (RequestKind::Insert { .. }, _) if p.early => {
                    let mut held = vec![Action::Replan];
                    held.extend(actions);
                    self.install(r, held, intention, p.iteration, true, known);
                }
                _ => self.install(r, actions, intention, p.iteration, true, known),
            }
            self.preempt_default(r);
        }
    }

    /// Installs a chain: a fresh one, or the new remainder of the current one.
    fn install(
        &mut self,
        r: RobotId,
        actions: Vec<Action>,
        intention: String,
        iteration: u32,
        keep_prefix: bool,
        known: FreeWork,
    ) {
        let goals: Vec<usize> = self
            .state
            .goals
            .iter()
            .enumerate()
            .filter(|(_, g)| {
                actions.iter().any(|a| match a {
                    Action::Grab { class, .. } => *class == g.class,
                    Action::Put { object, .. } | Action::Transport { object, .. } => {
                        *object == g.location
                    }
                    _ => false,
                })
            })
            .map(|(i, _)| i)
            .collect();
        // A repair that keeps the chain's intention (a choice, a model that
        // restates it) leaves it naming what the validator just refused:
        // that mismatch is the repair's doing, not the answer's.
        let restated = keep_prefix
            && self.chains[r.index()]
                .as_ref()
                .is_some_and(|c| intention.is_empty() || c.intention == intention);
        let chain = match (self.chains[r.index()].take(), keep_prefix) {
            (Some(mut c), true) => {
                c.replace_remaining(actions, iteration);
                if !intention.is_empty() || !self.config.mode.with_intention() {
                    c.intention = intention;
                }
                c.sub_goal = SubGoal::from_actions(&c.actions, goals);
                c
            }
            _ => ActionChain::new(
                intention,
                SubGoal::from_actions(&actions, goals),
                actions,
                iteration,
            ),
        };
        if restated {
            self.slots[r.index()].intention_advised =
                super::intention::first_unserved(&self.state, &chain);
        }
        self.chains[r.index()] = Some(chain);
        self.slots[r.index()].version += 1;
        self.slots[r.index()].known = Some(known);
    }

    /// Decides for a robot now, without a reasoner call: the fallback
    /// (by default the built-in rules) plans it as a one-robot construction.
    pub(super) fn fall_back(&mut self, r: RobotId) {
        self.iteration += 1;
        let req = ReasonerRequest {
            id: 0,
            kind: RequestKind::Construct { robots: vec![r] },
            state: Arc::new(self.state.clone()),
            chains: self.chains.clone(),
            with_intention: self.config.mode.with_intention(),
        };
        let props = self.fallback.propose(&req, self.config.max_chain_len);
        let planned = props.into_iter().next().map(|p| (p.intention, p.actions));
        let (intention, mut actions) = planned.unwrap_or_default();
        if self.config.mode.stepwise() {
            // The stepwise baseline keeps no chains: the rules decide one step.
            actions.truncate(1);
        }
        let actions = if actions.is_empty() {
            vec![Action::Wait]
        } else {
            actions
        };
        let keep = self.chains[r.index()]
            .as_ref()
            .is_some_and(|c| !c.is_exhausted());
        if !keep {
            // A fresh chain of the rules' is a new intention.
            self.slots[r.index()].new_intention();
        }
        let known = FreeWork::of(&self.state, &self.chains, r);
        self.install(r, actions, intention, self.iteration, keep, known);
    }
}
