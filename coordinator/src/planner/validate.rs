//! Validation of a robot's next action before dispatch: `replan` -> Insert,
//! precondition false -> Refine, same target as a teammate -> Resolve, and
//! the shortcuts that need no reasoner call (a served search step, a
//! `replan` with nothing new to plan for, a wait-only chain that still
//! stands), and [`Advice`] on a feasible action (a carry-container that pays
//! now, a delivery the horizon calls for first). Stepwise mode asks for one
//! next action instead of each of these.

use super::free_work::{FreeWork, claimed_by_others, target};
use super::intention;
use super::{Phase, Planner, PlannerOutput, Verdict};
use crate::reasoner::{RequestKind, rules};
use crate::space::{Infeasible, feasible};
use shared_types::{Action, RobotId, SubGoal};

impl Planner {
    /// Actions another robot is committed to now: what it executes, and its
    /// next action if it is waiting for a command. Stepwise keeps no chains,
    /// so there only what a robot executes commits it: two waiting robots
    /// with the same proposal would otherwise block each other forever (the
    /// household-06 livelock); the first one validated takes it.
    fn committed(&self, o: RobotId) -> Vec<Action> {
        let mut v: Vec<Action> = self.state.robots[o.index()].doing.into_iter().collect();
        if self.needs_action(o)
            && !self.config.mode.stepwise()
            && let Some(a) = self.chains[o.index()].as_ref().and_then(|c| c.next())
        {
            v.push(*a);
        }
        v
    }

    /// What a robot's current action and, with `chain`, the rest of its
    /// chain bind it to (up to its next `replan`, see
    /// [`shared_types::ActionChain::committed`]). A goal location binds
    /// nothing ([`crate::memory::StateEstimate::is_goal_location`]); a
    /// second check of it, once open, is passed over.
    fn live_binding(&self, r: RobotId, chain: bool) -> SubGoal {
        let mut acts: Vec<Action> = self.state.robots[r.index()].doing.into_iter().collect();
        if let Some(c) = &self.chains[r.index()]
            && chain
        {
            acts.extend(c.committed().iter().copied());
        }
        let mut sg = SubGoal::from_actions(&acts, Vec::new());
        sg.objects.retain(|o| !self.state.is_goal_location(*o));
        sg
    }

    /// A robot `r`'s next action `a` conflicts with another robot's commitment.
    pub(super) fn conflict(&self, r: RobotId, a: &Action) -> Option<(RobotId, String)> {
        let mine = self.live_binding(r, true);
        for o in (0..self.slots.len()).map(|i| RobotId(i as u8)) {
            if o == r {
                continue;
            }
            if let Some(t) = target(a)
                && !a.object().is_some_and(|x| self.state.is_goal_location(x))
                && self.committed(o).iter().any(|b| target(b) == Some(t))
            {
                return Some((o, format!("both robots' next actions target {a}")));
            }
            if !self.config.mode.with_intention() {
                continue;
            }
            // Stepwise: a teammate's unsent proposal binds nothing (see
            // `committed`).
            let theirs = self.live_binding(o, !self.config.mode.stepwise());
            if let Some(x) = mine.objects.iter().find(|x| theirs.objects.contains(x)) {
                return Some((o, format!("both chains claim object ({x})")));
            }
            if let Some(x) = mine.rooms.iter().find(|x| theirs.rooms.contains(x)) {
                return Some((o, format!("both chains explore room ({x})")));
            }
        }
        None
    }

    /// Validates a waiting robot's next action and acts: dispatch it, ask
    /// the stage that fixes it, queue the robot for construction, or let the
    /// fallback decide after too many asks.
    pub(super) fn step_robot(
        &mut self,
        r: RobotId,
        out: &mut Vec<PlannerOutput>,
        construct: &mut Vec<RobotId>,
    ) {
        let stepwise = self.config.mode.stepwise();
        if self.slots[r.index()].attempts >= self.config.max_attempts {
            self.metrics.fallbacks += 1;
            self.verdict(r, Verdict::FellBack(self.slots[r.index()].attempts), out);
            self.slots[r.index()].phase = Phase::Ready;
            self.fall_back(r);
            let next = self.chains[r.index()]
                .as_ref()
                .and_then(|c| c.next())
                .copied();
            let a = next
                .filter(|a| feasible(&self.state, r, a).is_ok() && self.conflict(r, a).is_none())
                .unwrap_or(Action::Wait);
            self.dispatch(r, a, out);
            return;
        }
        if let Phase::Failed(reason) = self.slots[r.index()].phase.clone() {
            self.slots[r.index()].phase = Phase::Ready;
            if stepwise {
                self.chains[r.index()] = None;
            }
            let chain = self.chains[r.index()].clone();
            match chain
                .as_ref()
                .and_then(|c| c.next().copied().map(|n| (c, n)))
            {
                Some((c, failed)) if !stepwise => {
                    let fix = Some(c.cursor);
                    let kind = RequestKind::Refine {
                        robot: r,
                        chain: c.clone(),
                        failed,
                        reason: format!("the robot reported failure: {reason}"),
                    };
                    out.push(self.ask(kind, vec![r], fix));
                    return;
                }
                _ => {}
            }
        }
        if !stepwise && self.settled(r, out) {
            return;
        }
        let chain = self.chains[r.index()].clone();
        let next = chain.as_ref().and_then(|c| c.next()).copied();
        let Some(a) = next else {
            if stepwise {
                out.push(self.ask(RequestKind::NextAction { robot: r }, vec![r], None));
            } else {
                construct.push(r);
            }
            return;
        };
        let Some(c) = chain else { return };
        if a == Action::Replan {
            if stepwise {
                out.push(self.ask(RequestKind::NextAction { robot: r }, vec![r], None));
            } else {
                out.push(self.ask(RequestKind::Insert { robot: r, chain: c }, vec![r], None));
            }
            return;
        }
        if let Err(e) = feasible(&self.state, r, &a) {
            self.metrics.reject(format!("infeasible:{}", e.kind()));
            if stepwise {
                out.push(self.ask(RequestKind::NextAction { robot: r }, vec![r], None));
            } else {
                let fix = Some(c.cursor);
                let kind = RequestKind::Refine {
                    robot: r,
                    chain: c,
                    failed: a,
                    reason: e.to_string(),
                };
                out.push(self.ask(kind, vec![r], fix));
            }
            return;
        }
        if let Some((o, what)) = self.conflict(r, &a) {
            if stepwise {
                out.push(self.ask(RequestKind::NextAction { robot: r }, vec![r], None));
                return;
            }
            if self.slots[o.index()].in_flight.is_some() {
                // wait for the other robot's plan to land
                if self.slots[r.index()].awaits != Some(o) {
                    self.slots[r.index()].awaits = Some(o);
                    self.verdict(r, Verdict::AwaitsTeammate(o), out);
                }
                return;
            }
            let oc = self.chains[o.index()].clone().unwrap_or_default();
            let kind = RequestKind::Resolve {
                robots: [r, o],
                chains: [c, oc],
                conflict: what,
            };
            out.push(self.ask(kind, vec![r, o], None));
            return;
        }
        // Advice on a feasible action, asked once per chain version.
        let version = self.slots[r.index()].version;
        if !stepwise
            && let Some((adv, (reason, metric))) = Advice::ALL.into_iter().find_map(|adv| {
                if self.slots[r.index()].advised[adv as usize] == Some(version) {
                    return None;
                }
                adv.applies(self, r, &a).map(|why| (adv, why))
            })
        {
            self.slots[r.index()].advised[adv as usize] = Some(version);
            match adv {
                Advice::Cheaper => self.slots[r.index()].cost_advised = Some(a),
                Advice::OffIntention => {
                    let slot = &mut self.slots[r.index()];
                    slot.intention_asks = slot.intention_asks.saturating_add(1);
                    slot.intention_advised = self.chains[r.index()]
                        .as_ref()
                        .and_then(|c| intention::first_unserved(&self.state, c));
                }
                _ => {}
            }
            self.metrics.reject(metric);
            let fix = Some(c.cursor);
            let kind = RequestKind::Refine {
                robot: r,
                chain: c,
                failed: a,
                reason,
            };
            out.push(self.ask(kind, vec![r], fix));
            return;
        }
        self.dispatch(r, a, out);
    }

    /// Validation shortcuts that need no reasoner call, applied to a robot's
    /// chain before its next action is validated:
    /// * a search action whose purpose a teammate already served (room
    ///   explored, container checked) or holds now (its current action or
    ///   committed chain) is passed over, and so is a step written after a
    ///   passed `replan` that a teammate's chain reaches sooner; a check of
    ///   a goal location stays until it is open (the delivery behind it
    ///   needs it so);
    /// * a `replan` followed by more actions is passed over when no new
    ///   target became known since the chain was planned: nothing the
    ///   placeholder waited for was learned, so the rest of the chain stands;
    /// * a wait-only chain that is done is repeated (one `[wait]` dispatched)
    ///   while no work was freed since it was planned.
    ///
    /// Returns true when it dispatched.
    fn settled(&mut self, r: RobotId, out: &mut Vec<PlannerOutput>) -> bool {
        let held = claimed_by_others(&self.state, &self.chains, r);
        let now = FreeWork::left_by(&self.state, r, &held);
        let Some(before) = self.slots[r.index()].known.clone() else {
            return false;
        };
        // Taken out while it advances, so the teammates' chains can be read.
        let Some(mut c) = self.chains[r.index()].take() else {
            return false;
        };
        let mut passed: Vec<Verdict> = Vec::new();
        loop {
            let rest = c.remaining();
            // Written after a `replan` the robot has passed: a step the
            // chain only foresaw, held against nobody.
            let foreseen = c.cursor > 0 && c.actions.get(c.cursor - 1) == Some(&Action::Replan);
            match rest.first() {
                Some(a @ (Action::Explore { .. } | Action::Check { .. }))
                    if (matches!(
                        feasible(&self.state, r, a),
                        Err(Infeasible::AlreadyExplored(_) | Infeasible::AlreadyChecked(_))
                    ) || ((target(a).is_some_and(|t| held.contains(&t))
                        || (foreseen
                            && rules::teammate_gets_there_first(
                                &self.state,
                                &self.chains,
                                r,
                                a,
                            )))
                        && !a.object().is_some_and(|o| self.state.is_goal_location(o))))
                        && rest.len() > 1 =>
                {
                    if self.verdicts {
                        passed.push(Verdict::Served(*a));
                    }
                    c.advance();
                }
                Some(Action::Replan) if rest.len() > 1 && !now.new_targets(&before) => {
                    if self.verdicts {
                        passed.push(Verdict::NothingNew);
                    }
                    c.advance();
                }
                _ => break,
            }
        }
        let wait_only = c.is_exhausted()
            && !c.actions.is_empty()
            && c.actions.iter().all(|a| *a == Action::Wait);
        self.chains[r.index()] = Some(c);
        for v in passed {
            self.verdict(r, v, out);
        }
        if wait_only && !now.gained(&before) {
            self.verdict(r, Verdict::WaitStands, out);
            self.dispatch(r, Action::Wait, out);
            return true;
        }
        false
    }
}

/// Off-intention refinements per construction or insertion: the second
/// serves a repair that fixed one named thing and dropped another; more
/// would let two things an intention names ping-pong without end.
pub(super) const MAX_OFF_INTENTION_ASKS: u8 = 2;

/// What validation may advise about a feasible action: a refinement the
/// chain did not foresee, because what it rests on became known later.
#[derive(Clone, Copy, Debug)]
pub(super) enum Advice {
    /// The chain's intention names a pickup, container or room still to do
    /// that no action of the chain does ([`super::intention`]): the actions
    /// left what they were written for. Chains with intentions only.
    OffIntention,
    /// A target grab with empty hands while the trip model says a known
    /// carry-container would save travel (known or freed since planning).
    ContainerPays,
    /// A target grab, targets in hand, that would reach the goal location
    /// only past the horizon: what is held counts once delivered.
    DeliverFirst,
    /// A pickup or search step for which what is known now offers one of
    /// the same purpose at least [`rules::MIN_GAIN_M`] nearer, or whose
    /// place a teammate's plan reaches first ([`rules::Worse`]): the
    /// commitment is revised when the world made it worse, once per step
    /// (an answer that keeps the step after hearing why is followed).
    Cheaper,
}

impl Advice {
    /// In the order they are checked.
    pub(super) const ALL: [Advice; 4] = [
        Advice::OffIntention,
        Advice::ContainerPays,
        Advice::DeliverFirst,
        Advice::Cheaper,
    ];

    /// Why it applies to `a`, as the refinement request says it, and the
    /// rejected-actions key it counts under; `None` when it does not.
    fn applies(self, p: &Planner, r: RobotId, a: &Action) -> Option<(String, &'static str)> {
        match self {
            Advice::OffIntention => {
                let c = p.chains[r.index()].as_ref()?;
                if !p.config.mode.with_intention() {
                    return None;
                }
                let slot = &p.slots[r.index()];
                if slot.intention_asks >= MAX_OFF_INTENTION_ASKS {
                    return None;
                }
                let first = intention::first_unserved(&p.state, c)?;
                if slot.intention_advised == Some(first) {
                    return None;
                }
                Some((
                    format!(
                        "its intention \"{}\" names {} but no action of the chain does it: give \
                         actions that serve the intention, or an intention for what they do",
                        c.intention,
                        intention::unserved_names(&p.state, c)
                    ),
                    "refined:off-intention",
                ))
            }
            Advice::ContainerPays => {
                rules::container_missed(&p.state, &p.chains, r, a).then(|| {
                    (
                        "a carry-container known now would save trips: fetch it before the targets"
                            .into(),
                        "refined:container-pays",
                    )
                })
            }
            Advice::DeliverFirst => rules::deliver_first(&p.state, r, a).then(|| {
                (
                    "fetching it now reaches the goal location only after the episode ends: \
                     deliver what is held first"
                        .into(),
                    "refined:deliver-first",
                )
            }),
            Advice::Cheaper => {
                if p.slots[r.index()].cost_advised == Some(*a) {
                    return None;
                }
                match rules::cheaper_step(&p.state, &p.chains, r, a, p.config.max_chain_len)? {
                    rules::Worse::Nearer { step, mine, theirs } => Some((
                        format!(
                            "{step} serves the same purpose and is nearer now: {theirs:.1} m of \
                             walking instead of {mine:.1} m"
                        ),
                        "refined:cheaper",
                    )),
                    rules::Worse::Followed { step, mine, first } => Some((
                        format!(
                            "a teammate's plan gets there first ({first:.1} m from now, yours \
                             {mine:.1} m), so the walk would be wasted: {step} serves the same \
                             purpose and no teammate's plan gets there sooner"
                        ),
                        "refined:followed",
                    )),
                }
            }
        }
    }
}
