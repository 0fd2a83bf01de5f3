//! The ELHPlan cycle as a deterministic, I/O-free state machine. The shell
//! feeds it reports and reasoner answers and publishes what `poll` returns;
//! the planner never sees a clock (ticks only), a socket or a thread.
//!
//! Per robot: Construction (no chain, or exhausted) -> Validation of the next
//! action (`replan` -> Insert; precondition false -> Refine; same target as
//! another robot -> Resolve) -> Execution (Dispatch). While a robot executes,
//! new observations re-validate the rest of its chain and a background Refine
//! fixes it before the robot gets there (proactive replanning). Nothing is
//! dispatched that did not pass [`space::feasible`] just before.

use crate::heuristic;
use crate::memory::{StateError, StateEstimate};
use crate::metrics::PlannerMetrics;
use crate::reasoner::{ReasonerAnswer, ReasonerError, ReasonerRequest, RequestKind, Stage, Usage};
use crate::space::{self, Infeasible, feasible};
use serde::{Deserialize, Serialize};
use shared_types::{
    Action, ActionChain, ActionStatus, AgentReport, FailReason, ObjectId, RobotId, RoomId, SubGoal,
    TaskBrief,
};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;
use thiserror::Error;

/// Which planner runs: ELHPlan or one of the paper's baselines/ablations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlannerMode {
    /// Full ELHPlan.
    #[default]
    Elhplan,
    /// One reasoner call per action ("w/o Action Chain").
    Stepwise,
    /// Chains without intentions: conflicts only on identical next actions.
    NoIntention,
    /// Refinement replaces only the infeasible action.
    SingleActionRefine,
    /// No background re-validation of busy robots' chains.
    NoProactive,
}

impl PlannerMode {
    /// Every mode, in report order.
    pub const ALL: [PlannerMode; 5] = [
        PlannerMode::Elhplan,
        PlannerMode::Stepwise,
        PlannerMode::NoIntention,
        PlannerMode::SingleActionRefine,
        PlannerMode::NoProactive,
    ];

    /// Kebab-case name (CLI and reports).
    pub const fn name(self) -> &'static str {
        match self {
            PlannerMode::Elhplan => "elhplan",
            PlannerMode::Stepwise => "stepwise",
            PlannerMode::NoIntention => "no-intention",
            PlannerMode::SingleActionRefine => "single-action-refine",
            PlannerMode::NoProactive => "no-proactive",
        }
    }

    fn proactive(self) -> bool {
        !matches!(self, PlannerMode::Stepwise | PlannerMode::NoProactive)
    }
}

impl std::fmt::Display for PlannerMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown mode name.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error(
    "unknown planner mode `{0}` (elhplan, stepwise, no-intention, single-action-refine, no-proactive)"
)]
pub struct UnknownMode(pub String);

impl std::str::FromStr for PlannerMode {
    type Err = UnknownMode;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let norm = s.trim().to_ascii_lowercase().replace('_', "-");
        PlannerMode::ALL
            .into_iter()
            .find(|m| m.name() == norm)
            .ok_or_else(|| UnknownMode(s.to_string()))
    }
}

/// Planner knobs (few on purpose).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, rename_all = "kebab-case")]
pub struct PlannerConfig {
    /// Baseline / ablation.
    pub mode: PlannerMode,
    /// Longest chain kept from an answer (and written by the fallback rules).
    pub max_chain_len: usize,
    /// Reasoner requests for one robot without a dispatch before the
    /// built-in rules decide for it (guarantees progress in lockstep).
    pub max_attempts: u32,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            mode: PlannerMode::Elhplan,
            max_chain_len: heuristic::DEFAULT_CHAIN_LEN,
            max_attempts: 3,
        }
    }
}

/// Why a planner cannot be built.
#[derive(Debug, Error)]
pub enum PlannerError {
    /// The brief does not make a state estimate.
    #[error("task brief: {0}")]
    Brief(#[from] StateError),
    /// A team of zero robots.
    #[error("the brief names no robots")]
    NoRobots,
}

/// What the shell must do.
// `Ask` is the large variant; outputs are few per poll, so no boxing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum PlannerOutput {
    /// Publish this action as an `ActionCommand` with exactly this `command_seq`.
    Dispatch {
        /// Robot addressed.
        robot: RobotId,
        /// Validated action.
        action: Action,
        /// Planning call that produced it (provenance).
        chain_iteration: u16,
        /// Where ŝ_t believes the target is.
        hint: Option<(RoomId, f32, f32)>,
        /// Per-robot command number (1, 2, ...); reports refer to it.
        command_seq: u32,
    },
    /// Start this reasoner call; hand its result to [`Planner::on_answer`].
    Ask(ReasonerRequest),
    /// The call with this id is no longer needed; its answer will be ignored.
    Cancel(u64),
}

#[derive(Clone, Debug, PartialEq)]
enum Phase {
    /// No report yet.
    Starting,
    /// Executing a dispatched command.
    Busy,
    /// Needs its next action.
    Ready,
    /// Its command failed; refine with this reason.
    Failed(String),
}

#[derive(Clone, Debug)]
struct Slot {
    phase: Phase,
    seq: u32,
    handled: Option<(u32, ActionStatus)>,
    version: u64,
    attempts: u32,
    in_flight: Option<u64>,
    last_proactive: Option<(u64, usize, Action)>,
    /// The free work known when the robot's chain was last planned.
    known: Option<FreeWork>,
}

/// Work no other robot claims, as known in ŝ_t: a `replan` placeholder or a
/// wait-only chain needs a new plan only when this gained something since
/// the chain was written (otherwise the reasoner would see nothing new).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct FreeWork {
    /// Targets that can be grabbed now (goal class still open, not held,
    /// not at a goal, position known), unclaimed by other robots.
    targets: std::collections::BTreeSet<ObjectId>,
    /// Unexplored rooms and unchecked closed containers, unclaimed.
    search: std::collections::BTreeSet<(u8, u32)>,
    /// Actions barred for the robot now.
    barred: usize,
}

impl FreeWork {
    /// What `state` and the other robots' chains leave to `robot`.
    pub(crate) fn of(
        state: &StateEstimate,
        chains: &[Option<ActionChain>],
        robot: RobotId,
    ) -> FreeWork {
        let mut claimed: Vec<Target> = Vec::new();
        for (i, c) in chains.iter().enumerate() {
            if i == robot.index() {
                continue;
            }
            if let Some(c) = c {
                claimed.extend(c.remaining().iter().filter_map(target));
            }
            if let Some(d) = state.robots.get(i).and_then(|rb| rb.doing.as_ref()) {
                claimed.extend(target(d));
            }
        }
        let targets = state
            .objects
            .values()
            .filter(|o| o.held_by.is_none() && !o.at_goal && !o.lost)
            .filter(|o| state.hidden_in(o.id).is_none())
            .filter(|o| {
                !state.open_goals_for(o.class).is_empty()
                    || (state.transport
                        && shared_types::catalog::class(o.class)
                            .is_some_and(|c| c.has(shared_types::catalog::role::CARRY)))
            })
            .filter(|o| !claimed.contains(&Target::Obj(o.id)))
            .map(|o| o.id)
            .collect();
        let mut search: std::collections::BTreeSet<(u8, u32)> = state
            .rooms
            .iter()
            .filter(|r| !r.explored && !claimed.contains(&Target::Room(r.id)))
            .map(|r| (0, u32::from(r.id.0)))
            .collect();
        search.extend(
            state
                .fixtures
                .values()
                .filter(|f| f.is_container && !f.open && !f.checked)
                .filter(|f| !claimed.contains(&Target::Obj(f.id)))
                .map(|f| (1, u32::from(f.id.0))),
        );
        let barred = state
            .barred
            .iter()
            .filter(|b| b.robot == robot && state.tick < b.until)
            .count();
        FreeWork {
            targets,
            search,
            barred,
        }
    }

    /// Targets known now that were not known (or were claimed) before.
    fn new_targets(&self, before: &FreeWork) -> bool {
        !self.targets.is_subset(&before.targets)
    }

    /// Anything gained: targets, places to search, or a bar expired.
    fn gained(&self, before: &FreeWork) -> bool {
        self.new_targets(before)
            || !self.search.is_subset(&before.search)
            || self.barred < before.barred
    }
}

#[derive(Clone, Debug)]
struct Pending {
    req: ReasonerRequest,
    robots: Vec<RobotId>,
    marks: Vec<(u64, usize)>,
    iteration: u32,
    fix_index: Option<usize>,
}

/// The ELHPlan planner.
#[derive(Debug)]
pub struct Planner {
    config: PlannerConfig,
    state: StateEstimate,
    chains: Vec<Option<ActionChain>>,
    slots: Vec<Slot>,
    pending: BTreeMap<u64, Pending>,
    construct_in_flight: Option<u64>,
    next_id: u64,
    iteration: u32,
    dirty: bool,
    tick: u64,
    outbox: Vec<PlannerOutput>,
    metrics: PlannerMetrics,
    search_round_at: u64,
}

/// Shortest spacing of two search rounds, ticks.
pub const SEARCH_ROUND_TICKS: u64 = 300;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Target {
    Obj(ObjectId),
    Room(RoomId),
}

fn target(a: &Action) -> Option<Target> {
    match *a {
        Action::Grab { object, .. } | Action::Check { object, .. } => Some(Target::Obj(object)),
        Action::Explore { room, .. } => Some(Target::Room(room)),
        _ => None,
    }
}

impl Planner {
    /// A planner for the task in `brief`; robots get chains once they report.
    pub fn new(brief: &TaskBrief, config: PlannerConfig) -> Result<Planner, PlannerError> {
        let state = StateEstimate::from_brief(brief)?;
        let n = state.robots.len();
        if n == 0 {
            return Err(PlannerError::NoRobots);
        }
        Ok(Planner {
            config,
            state,
            chains: vec![None; n],
            slots: vec![
                Slot {
                    phase: Phase::Starting,
                    seq: 0,
                    handled: None,
                    version: 0,
                    attempts: 0,
                    in_flight: None,
                    last_proactive: None,
                    known: None,
                };
                n
            ],
            pending: BTreeMap::new(),
            construct_in_flight: None,
            next_id: 1,
            iteration: 0,
            dirty: false,
            tick: 0,
            outbox: Vec::new(),
            metrics: PlannerMetrics::default(),
            search_round_at: 0,
        })
    }

    /// ŝ_t.
    pub fn state(&self) -> &StateEstimate {
        &self.state
    }

    /// Every robot's chain (index = robot id).
    pub fn chains(&self) -> &[Option<ActionChain>] {
        &self.chains
    }

    /// What was counted so far.
    pub fn metrics(&self) -> &PlannerMetrics {
        &self.metrics
    }

    /// The configuration in use.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Reasoner calls asked and not yet answered.
    pub fn in_flight(&self) -> usize {
        self.pending.len()
    }

    /// The robot waits for its next command.
    pub fn needs_action(&self, robot: RobotId) -> bool {
        self.slots
            .get(robot.index())
            .is_some_and(|s| matches!(s.phase, Phase::Ready | Phase::Failed(_)))
    }

    /// Merges a report; a terminal status of the current command advances
    /// the chain (success) or schedules a refinement (failure).
    pub fn on_report(&mut self, report: &AgentReport) {
        let delta = match self.state.apply_report(report) {
            Ok(d) => d,
            Err(_) => {
                self.metrics.bad_reports += 1;
                return;
            }
        };
        self.dirty |= delta.changed();
        let r = report.robot as usize;
        let Ok(status) = report.status() else { return };
        let slot = &mut self.slots[r];
        if report.command_seq != slot.seq || slot.handled == Some((slot.seq, status)) {
            return;
        }
        slot.handled = Some((slot.seq, status));
        match status {
            ActionStatus::Idle => {
                if slot.seq == 0 && slot.phase == Phase::Starting {
                    slot.phase = Phase::Ready;
                }
            }
            ActionStatus::Running => {}
            ActionStatus::Succeeded => {
                if slot.phase == Phase::Busy {
                    slot.phase = Phase::Ready;
                    let done = self.state.robots[r].doing.take();
                    match done {
                        Some(Action::Check { object, .. }) => {
                            if let Some(f) = self.state.fixtures.get_mut(&object) {
                                f.checked = true;
                                f.open = true;
                            }
                        }
                        Some(Action::Explore { room, .. }) => {
                            if let Some(x) = self.state.rooms.get_mut(room.index()) {
                                x.explored = true;
                            }
                        }
                        _ => {}
                    }
                    self.dirty = true;
                }
            }
            ActionStatus::Failed => {
                if slot.phase == Phase::Busy {
                    let reason = report.reason().unwrap_or(FailReason::None);
                    self.on_failure(RobotId(r as u8), reason);
                }
            }
        }
    }

    fn on_failure(&mut self, robot: RobotId, reason: FailReason) {
        let r = robot.index();
        self.metrics.action_failures += 1;
        let failed = self.state.robots[r].doing.take();
        use FailReason as F;
        // Never the same action again at once for this robot; longer after
        // repeated failures. Other robots may still take it.
        // (A closed container or a teammate's hold changes ŝ_t instead.)
        if let Some(a) = failed
            && !matches!(a, Action::Wait | Action::Replan)
            && !matches!(reason, F::ContainerClosed | F::HeldByOther)
        {
            self.state.bar(robot, a);
        }
        match (failed, reason) {
            // Not where it was seen: lost, and its room is searched again.
            (Some(Action::Grab { object, .. }), F::NotFound | F::UnknownTarget) => {
                let room = self.state.objects.get(&object).and_then(|o| o.room);
                self.state.mark_lost(object);
                if let Some(x) = room.and_then(|rm| self.state.rooms.get_mut(rm.index())) {
                    x.explored = false;
                }
            }
            // Could not get there: the position is still good; the bar keeps
            // this robot away for a while and leaves it to the others.
            (Some(Action::Grab { object, .. }), F::HeldByOther) => {
                if let Some(o) = self.state.objects.get_mut(&object) {
                    o.held_by.get_or_insert(RobotId::NONE);
                }
            }
            (Some(Action::Grab { object, .. }), F::ContainerClosed) => {
                if let Some(c) = self.state.objects.get(&object).and_then(|o| o.inside)
                    && let Some(f) = self.state.fixtures.get_mut(&c)
                {
                    f.open = false;
                    f.checked = false;
                }
            }
            (
                Some(Action::Put { object, .. } | Action::Transport { object, .. }),
                F::ContainerClosed,
            ) => {
                if let Some(f) = self.state.fixtures.get_mut(&object) {
                    f.open = false;
                    f.checked = false;
                }
            }
            (Some(Action::Explore { room, .. }), F::Unreachable | F::Stuck | F::Timeout) => {
                if let Some(x) = self.state.rooms.get_mut(room.index()) {
                    x.explored = true;
                }
            }
            (Some(Action::Check { object, .. }), _) => {
                if let Some(f) = self.state.fixtures.get_mut(&object) {
                    f.checked = true;
                }
            }
            _ => {}
        }
        self.cancel_for(robot);
        if let (Some(c), Some(f)) = (self.chains[r].as_mut(), failed)
            && c.cursor > 0
            && c.actions.get(c.cursor - 1) == Some(&f)
        {
            c.cursor -= 1;
        }
        let slot = &mut self.slots[r];
        slot.version += 1;
        slot.phase = Phase::Failed(crate::memory::update::fail_text(reason).replace('-', " "));
        self.dirty = true;
    }

    /// Cancels the request a robot is part of (it is no longer needed).
    fn cancel_for(&mut self, robot: RobotId) {
        if let Some(id) = self.slots[robot.index()].in_flight
            && let Some(p) = self.pending.remove(&id)
        {
            for r in &p.robots {
                self.slots[r.index()].in_flight = None;
            }
            if self.construct_in_flight == Some(id) {
                self.construct_in_flight = None;
            }
            self.metrics.cancelled += 1;
            self.outbox.push(PlannerOutput::Cancel(id));
        }
    }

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
            let mut actions = Vec::new();
            if let Some(prop) = prop {
                let (ok, errs) = space::resolve_lenient(&self.state, &prop.actions);
                for e in &errs {
                    self.metrics.reject(e.kind());
                }
                actions = ok;
            }
            if resolve_busy
                && let (Some(d), Some(first)) =
                    (self.state.robots[r.index()].doing, actions.first())
                && d == *first
            {
                actions.remove(0);
            }
            actions.truncate(self.config.max_chain_len.max(1));
            if actions.is_empty() {
                self.metrics.fallbacks += 1;
                self.fallback(r);
                continue;
            }
            let known = FreeWork::of(&p.req.state, &p.req.chains, r);
            let intention = match (prop, p.req.with_intention) {
                (Some(x), true) => x.intention.clone(),
                _ => String::new(),
            };
            match (&p.req.kind, p.fix_index) {
                (RequestKind::Refine { .. }, Some(fix))
                    if self.config.mode == PlannerMode::SingleActionRefine =>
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
                            self.fallback(r);
                        }
                    }
                }
                (RequestKind::Construct { .. } | RequestKind::NextAction { .. }, _) => {
                    self.install(r, actions, intention, p.iteration, false, known);
                }
                _ => self.install(r, actions, intention, p.iteration, true, known),
            }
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
        let chain = match (self.chains[r.index()].take(), keep_prefix) {
            (Some(mut c), true) => {
                c.replace_remaining(actions, iteration);
                if !intention.is_empty() || self.config.mode == PlannerMode::NoIntention {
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
        self.chains[r.index()] = Some(chain);
        self.slots[r.index()].version += 1;
        self.slots[r.index()].known = Some(known);
    }

    /// Decides for a robot with the built-in rules, now (no reasoner call).
    fn fallback(&mut self, r: RobotId) {
        self.iteration += 1;
        let req = ReasonerRequest {
            id: 0,
            kind: RequestKind::Construct { robots: vec![r] },
            state: Arc::new(self.state.clone()),
            chains: self.chains.clone(),
            with_intention: self.config.mode != PlannerMode::NoIntention,
        };
        let (props, _) = heuristic::plan_request(&req, self.config.max_chain_len);
        let texts = props.into_iter().next().map(|p| (p.intention, p.actions));
        let (intention, texts) = texts.unwrap_or_default();
        let (actions, _) = space::resolve_lenient(&self.state, &texts);
        let actions = if actions.is_empty() {
            vec![Action::Wait]
        } else {
            actions
        };
        let keep = self.chains[r.index()]
            .as_ref()
            .is_some_and(|c| !c.is_exhausted());
        let known = FreeWork::of(&self.state, &self.chains, r);
        self.install(r, actions, intention, self.iteration, keep, known);
    }

    fn ask(
        &mut self,
        kind: RequestKind,
        robots: Vec<RobotId>,
        fix_index: Option<usize>,
    ) -> PlannerOutput {
        self.iteration += 1;
        let id = self.next_id;
        self.next_id += 1;
        match &kind {
            RequestKind::Construct { .. } => {
                self.metrics.constructions += 1;
                self.construct_in_flight = Some(id);
            }
            RequestKind::Refine { .. } => self.metrics.refinements += 1,
            RequestKind::Insert { .. } => self.metrics.insertions += 1,
            RequestKind::Resolve { .. } => self.metrics.conflicts += 1,
            RequestKind::NextAction { .. } => self.metrics.next_actions += 1,
        }
        self.metrics.requests += 1;
        let req = ReasonerRequest {
            id,
            kind,
            state: Arc::new(self.state.clone()),
            chains: self.chains.clone(),
            with_intention: self.config.mode != PlannerMode::NoIntention,
        };
        let marks = robots
            .iter()
            .map(|r| {
                let s = &mut self.slots[r.index()];
                s.in_flight = Some(id);
                if matches!(s.phase, Phase::Ready | Phase::Failed(_)) {
                    s.attempts += 1;
                }
                (
                    s.version,
                    self.chains[r.index()].as_ref().map_or(0, |c| c.cursor),
                )
            })
            .collect();
        self.pending.insert(
            id,
            Pending {
                req: req.clone(),
                robots,
                marks,
                iteration: self.iteration,
                fix_index,
            },
        );
        PlannerOutput::Ask(req)
    }

    fn hint(&self, a: &Action) -> Option<(RoomId, f32, f32)> {
        if let Action::Explore { room, .. } = a {
            let (x, y) = self.state.room_center(*room)?;
            return Some((*room, x, y));
        }
        let (room, x, y) = self.state.locate(a.object()?)?;
        Some((room.unwrap_or(RoomId::NONE), x, y))
    }

    fn dispatch(&mut self, r: RobotId, action: Action, out: &mut Vec<PlannerOutput>) {
        debug_assert!(feasible(&self.state, r, &action).is_ok());
        let iteration = match self.chains[r.index()].as_mut() {
            Some(c) if c.next() == Some(&action) => {
                c.advance();
                c.iteration
            }
            Some(c) => c.iteration,
            None => 0,
        };
        let slot = &mut self.slots[r.index()];
        slot.seq += 1;
        slot.phase = Phase::Busy;
        slot.attempts = 0;
        self.state.robots[r.index()].doing = Some(action);
        self.metrics.dispatched += 1;
        if action == Action::Wait {
            self.metrics.waits += 1;
        }
        out.push(PlannerOutput::Dispatch {
            robot: r,
            action,
            chain_iteration: u16::try_from(iteration).unwrap_or(u16::MAX),
            hint: self.hint(&action),
            command_seq: self.slots[r.index()].seq,
        });
    }

    /// Actions another robot is committed to now: what it executes, and its
    /// next action if it is waiting for a command.
    fn committed(&self, o: RobotId) -> Vec<Action> {
        let mut v: Vec<Action> = self.state.robots[o.index()].doing.into_iter().collect();
        if self.needs_action(o)
            && let Some(a) = self.chains[o.index()].as_ref().and_then(|c| c.next())
        {
            v.push(*a);
        }
        v
    }

    fn live_binding(&self, r: RobotId) -> SubGoal {
        let mut acts: Vec<Action> = self.state.robots[r.index()].doing.into_iter().collect();
        if let Some(c) = &self.chains[r.index()] {
            acts.extend(c.remaining().iter().copied());
        }
        SubGoal::from_actions(&acts, Vec::new())
    }

    /// A robot `r`'s next action `a` conflicts with another robot's commitment.
    fn conflict(&self, r: RobotId, a: &Action) -> Option<(RobotId, String)> {
        let mine = self.live_binding(r);
        for o in (0..self.slots.len()).map(|i| RobotId(i as u8)) {
            if o == r {
                continue;
            }
            if let Some(t) = target(a)
                && self.committed(o).iter().any(|b| target(b) == Some(t))
            {
                return Some((o, format!("both robots' next actions target {a}")));
            }
            if self.config.mode == PlannerMode::NoIntention {
                continue;
            }
            let theirs = self.live_binding(o);
            if let Some(x) = mine.objects.iter().find(|x| theirs.objects.contains(x)) {
                return Some((o, format!("both chains claim object ({x})")));
            }
            if let Some(x) = mine.rooms.iter().find(|x| theirs.rooms.contains(x)) {
                return Some((o, format!("both chains explore room ({x})")));
            }
        }
        None
    }

    fn step_robot(
        &mut self,
        r: RobotId,
        out: &mut Vec<PlannerOutput>,
        construct: &mut Vec<RobotId>,
    ) {
        let stepwise = self.config.mode == PlannerMode::Stepwise;
        if self.slots[r.index()].attempts >= self.config.max_attempts {
            self.metrics.fallbacks += 1;
            self.slots[r.index()].phase = Phase::Ready;
            self.fallback(r);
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
                return; // wait for the other robot's plan to land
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
        self.dispatch(r, a, out);
    }

    /// Validation shortcuts that need no reasoner call, applied to a robot's
    /// chain before its next action is validated:
    /// * a search action whose purpose a teammate already served (room
    ///   explored, container checked) is passed over;
    /// * a `replan` followed by more actions is passed over when no new
    ///   target became known since the chain was planned: nothing the
    ///   placeholder waited for was learned, so the rest of the chain stands;
    /// * a wait-only chain that is done is repeated (one `[wait]` dispatched)
    ///   while no work was freed since it was planned.
    ///
    /// Returns true when it dispatched.
    fn settled(&mut self, r: RobotId, out: &mut Vec<PlannerOutput>) -> bool {
        let now = FreeWork::of(&self.state, &self.chains, r);
        let Some(before) = self.slots[r.index()].known.clone() else {
            return false;
        };
        let Some(c) = self.chains[r.index()].as_mut() else {
            return false;
        };
        loop {
            let rest = c.remaining();
            match rest.first() {
                Some(a @ (Action::Explore { .. } | Action::Check { .. }))
                    if matches!(
                        feasible(&self.state, r, a),
                        Err(Infeasible::AlreadyExplored(_) | Infeasible::AlreadyChecked(_))
                    ) && rest.len() > 1 =>
                {
                    c.advance();
                }
                Some(Action::Replan) if rest.len() > 1 && !now.new_targets(&before) => {
                    c.advance();
                }
                _ => break,
            }
        }
        let wait_only = c.is_exhausted()
            && !c.actions.is_empty()
            && c.actions.iter().all(|a| *a == Action::Wait);
        if wait_only && !now.gained(&before) {
            self.dispatch(r, Action::Wait, out);
            return true;
        }
        false
    }

    /// Re-validates the rest of every busy robot's chain against new
    /// observations and refines it in the background.
    fn proactive(&mut self, out: &mut Vec<PlannerOutput>) {
        for i in 0..self.slots.len() {
            let r = RobotId(i as u8);
            let slot = &self.slots[i];
            if slot.phase != Phase::Busy || slot.in_flight.is_some() {
                continue;
            }
            let Some(c) = self.chains[i].clone() else {
                continue;
            };
            let mut s = self.state.clone();
            if let Some(d) = s.robots[i].doing {
                space::predict(&mut s, r, &d);
            }
            for (k, a) in c.remaining().iter().enumerate() {
                if *a == Action::Replan {
                    break;
                }
                if let Err(e) = feasible(&s, r, a) {
                    // A teammate already served this search step: the
                    // robot passes over it when it gets there.
                    if matches!(
                        e,
                        Infeasible::AlreadyExplored(_) | Infeasible::AlreadyChecked(_)
                    ) && k + 1 < c.remaining().len()
                    {
                        continue;
                    }
                    let key = (slot.version, c.cursor, *a);
                    if slot.last_proactive == Some(key) {
                        break;
                    }
                    self.slots[i].last_proactive = Some(key);
                    self.metrics.proactive_refinements += 1;
                    let fix = Some(c.cursor + k);
                    let kind = RequestKind::Refine {
                        robot: r,
                        chain: c.clone(),
                        failed: *a,
                        reason: format!("predicted when the robot gets there: {e}"),
                    };
                    out.push(self.ask(kind, vec![r], fix));
                    break;
                }
                space::predict(&mut s, r, a);
            }
        }
    }

    /// When goals remain open, a robot idles (`[wait]`), and every room is
    /// explored and every closed container checked, starts a new search
    /// round: rooms count as unexplored again (at most every
    /// [`SEARCH_ROUND_TICKS`]). Explore coverage is not perfect, and targets
    /// can be moved by teammates.
    fn maybe_new_search_round(&mut self) {
        let s = &self.state;
        if self.tick < self.search_round_at + SEARCH_ROUND_TICKS {
            return;
        }
        let open = s.goals.iter().any(|g| g.done.len() < g.count as usize);
        let idle = s.robots.iter().any(|rb| rb.doing == Some(Action::Wait));
        let unexplored = s.rooms.iter().any(|r| !r.explored);
        let unchecked = s
            .fixtures
            .values()
            .any(|f| f.is_container && !f.open && !f.checked);
        if !open || !idle || unexplored || unchecked {
            return;
        }
        self.search_round_at = self.tick;
        for r in &mut self.state.rooms {
            r.explored = false;
        }
        self.dirty = true;
    }

    /// Runs the cycle: returns the commands to publish, the reasoner calls
    /// to start and the calls to cancel.
    pub fn poll(&mut self, tick: u64) -> Vec<PlannerOutput> {
        self.tick = self.tick.max(tick);
        self.maybe_new_search_round();
        let mut out = std::mem::take(&mut self.outbox);
        if self.dirty && self.config.mode.proactive() {
            self.proactive(&mut out);
        }
        self.dirty = false;
        let mut construct = Vec::new();
        for i in 0..self.slots.len() {
            let r = RobotId(i as u8);
            if self.needs_action(r) && self.slots[i].in_flight.is_none() {
                self.step_robot(r, &mut out, &mut construct);
            }
        }
        if !construct.is_empty() && self.construct_in_flight.is_none() {
            let robots = construct.clone();
            out.push(self.ask(RequestKind::Construct { robots }, construct, None));
        }
        out
    }

    /// Last tick seen by `poll`.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// The stage a pending request serves (for the shell's logs).
    pub fn pending_stage(&self, id: u64) -> Option<Stage> {
        self.pending.get(&id).map(|p| p.req.kind.stage())
    }
}

#[cfg(test)]
pub(crate) mod testkit;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod world_tests;
