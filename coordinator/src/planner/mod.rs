//! The ELHPlan cycle as a deterministic, I/O-free state machine. The shell
//! feeds it reports and reasoner answers and publishes what `poll` returns;
//! the planner never sees a clock (ticks only), a socket or a thread.
//!
//! Per robot: Construction (no chain, or exhausted) -> Validation of the next
//! action (`replan` -> Insert; precondition false -> Refine; same target as
//! another robot -> Resolve) -> Execution (Dispatch). While a robot executes,
//! new observations re-validate the rest of its chain and a background Refine
//! fixes it before the robot gets there (proactive replanning). Nothing is
//! dispatched that did not pass [`space::feasible`](crate::space::feasible)
//! just before.
//!
//! One file per job: [`mode`] (what each baseline/ablation switches),
//! `free_work` (snapshots of unclaimed work), `effects` (what a report
//! does), `answer` (what an answer does, and the fallback), `validate` (the
//! checks before a dispatch), `proactive` (background re-validation, search
//! rounds), `stall` (frames the whole team waited while work was known),
//! `faults` (lost, rejoined and adopted robots).
//! This file holds the state, requests and dispatches, and `poll`.

mod answer;
mod defaults;
mod early;
mod effects;
mod faults;
mod free_work;
mod intention;
pub mod mode;
mod proactive;
mod stall;
mod trim;
mod validate;

pub use mode::{PlannerConfig, PlannerMode, UnknownMode};
pub use proactive::SEARCH_ROUND_TICKS;

use crate::memory::{StateError, StateEstimate};
use crate::metrics::PlannerMetrics;
use crate::reasoner::rules::Rules;
use crate::reasoner::{Fallback, ReasonerRequest, RequestKind, Stage};
use crate::space::feasible;
use free_work::FreeWork;
use shared_types::{Action, ActionChain, ActionStatus, RobotId, RoomId, TaskBrief};
use std::collections::BTreeMap;
use std::sync::Arc;
use thiserror::Error;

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
    /// What validation decided without a call (only with
    /// [`Planner::verdicts`] on: a recording's planner events).
    Verdict {
        /// Robot decided for.
        robot: RobotId,
        /// What was decided.
        verdict: Verdict,
    },
}

/// A validation verdict that needed no reasoner call: the decisions a
/// recording shows beside the calls, so "why did it not ask?" has an answer.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict {
    /// A search step passed over: a teammate served or holds its target.
    Served(Action),
    /// A `replan` passed over: nothing new since the chain was planned.
    NothingNew,
    /// A wait-only chain stands: no work was freed since it was planned.
    WaitStands,
    /// The built-in rules decided after this many asks without a dispatch.
    FellBack(u32),
    /// The next action conflicts with this teammate, whose plan is in
    /// flight: wait for it rather than ask.
    AwaitsTeammate(RobotId),
    /// A safe default while the robot's own call is in flight (realtime).
    Default(Action),
}

impl Verdict {
    /// Short name, as a recording's event counts show it.
    pub fn kind(&self) -> &'static str {
        match self {
            Verdict::Served(_) => "served",
            Verdict::NothingNew => "nothing-new",
            Verdict::WaitStands => "wait-stands",
            Verdict::FellBack(_) => "fell-back",
            Verdict::AwaitsTeammate(_) => "awaits-teammate",
            Verdict::Default(_) => "default",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Verdict::Served(a) => write!(f, "{a} passed over: a teammate served or holds it"),
            Verdict::NothingNew => f.write_str("`replan` passed over: nothing new to plan for"),
            Verdict::WaitStands => f.write_str("the wait stands: no work was freed"),
            Verdict::FellBack(n) => write!(f, "the built-in rules decide after {n} asks"),
            Verdict::AwaitsTeammate(o) => {
                write!(
                    f,
                    "conflicts with robot {}, whose plan is in flight: waits for it",
                    o.0
                )
            }
            Verdict::Default(a) => write!(f, "{a} as a default while its call is in flight"),
        }
    }
}

/// Where a robot is in the cycle.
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
    /// Silent past the heartbeat timeout: no chain, no claims, planned for
    /// by nobody until it reports again (`faults.rs`).
    Lost,
}

/// The planner's bookkeeping for one robot.
#[derive(Clone, Debug)]
struct Slot {
    phase: Phase,
    /// `command_seq` of the newest command dispatched (0: none yet).
    seq: u32,
    /// The last (seq, status) acted on, so a repeated report is ignored.
    handled: Option<(u32, ActionStatus)>,
    /// Bumped whenever the chain changes; an answer asked under an older
    /// version is stale.
    version: u64,
    /// Requests since the last dispatch; at `max_attempts` the fallback decides.
    attempts: u32,
    /// The request this robot waits on.
    in_flight: Option<u64>,
    /// The last proactive refinement asked (version, cursor, action), so the
    /// same prediction is not asked about twice.
    last_proactive: Option<(u64, usize, Action)>,
    /// The free work known when the robot's chain was last planned.
    known: Option<FreeWork>,
    /// On a default while it waits for an answer, since this tick
    /// (`defaults.rs`).
    on_default: Option<u64>,
    /// Per [`validate::Advice`], the chain version under which that
    /// refinement was asked, so it is asked once per version.
    advised: [Option<u64>; validate::Advice::ALL.len()],
    /// The step last advised against as [`validate::Advice::Cheaper`]: an
    /// answer that keeps it after hearing why is not asked again.
    cost_advised: Option<Action>,
    /// What [`validate::Advice::OffIntention`] last said the chain lacked
    /// (or a repair that restated the intention still lacks): an answer that
    /// still lacks it after hearing why is followed.
    intention_advised: Option<intention::Named>,
    /// Off-intention refinements asked since the chain's last construction
    /// or insertion: at most [`validate::MAX_OFF_INTENTION_ASKS`], so repairs
    /// cannot ping-pong between two things an intention names.
    intention_asks: u8,
    /// The teammate whose plan this robot waits for, once said (a
    /// [`Verdict::AwaitsTeammate`] is said once per wait, not every poll).
    awaits: Option<RobotId>,
}

impl Slot {
    /// A construction or insertion states a new intention: what the
    /// off-intention advice said about the old one no longer holds.
    fn new_intention(&mut self) {
        self.intention_advised = None;
        self.intention_asks = 0;
    }
}

/// A request in flight and what its answer must still match.
#[derive(Clone, Debug)]
struct Pending {
    req: ReasonerRequest,
    /// Robots the answer is for.
    robots: Vec<RobotId>,
    /// Each robot's (slot version, chain cursor) when asked.
    marks: Vec<(u64, usize)>,
    /// Planning iteration the answer's chains are numbered with.
    iteration: u32,
    /// The chain index a Refine fixes (single-action ablation).
    fix_index: Option<usize>,
    /// An early Chain Insertion, asked when the action before a `replan`
    /// started, on the state predicted for its end (realtime).
    early: bool,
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
    /// The team's current stall, if every robot waits while work is known.
    stall: stall::Stall,
    /// Decides for a robot without a call (answer unusable, too many asks).
    fallback: Arc<dyn Fallback>,
    /// The clock is realtime: robots waiting on a call may take defaults.
    realtime: bool,
    /// Emit [`PlannerOutput::Verdict`]s.
    verdicts: bool,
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
                    on_default: None,
                    advised: [None; validate::Advice::ALL.len()],
                    cost_advised: None,
                    intention_advised: None,
                    intention_asks: 0,
                    awaits: None,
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
            fallback: Arc::new(Rules),
            search_round_at: 0,
            stall: None,
            realtime: false,
            verdicts: false,
        })
    }

    /// The same planner, also saying what it decided without a call
    /// ([`PlannerOutput::Verdict`]); decisions are the same either way.
    pub fn verdicts(mut self, on: bool) -> Planner {
        self.verdicts = on;
        self
    }

    fn verdict(&self, robot: RobotId, verdict: Verdict, out: &mut Vec<PlannerOutput>) {
        if self.verdicts {
            out.push(PlannerOutput::Verdict { robot, verdict });
        }
    }

    /// The same planner for a realtime clock, where a robot waiting on a
    /// call costs robot time (and may take a default, if configured).
    pub fn realtime(mut self, realtime: bool) -> Planner {
        self.realtime = realtime;
        self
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

    /// The same planner with another fallback (the built-in rules by
    /// default), so the shell or a test can decide what a robot does when
    /// no usable answer comes.
    pub fn with_fallback(mut self, fallback: Arc<dyn Fallback>) -> Planner {
        self.fallback = fallback;
        self
    }

    /// Starts a reasoner call: counts it, snapshots ŝ_t and the chains into
    /// the request, and marks the robots it serves so a stale answer is seen.
    fn ask(
        &mut self,
        kind: RequestKind,
        robots: Vec<RobotId>,
        fix_index: Option<usize>,
    ) -> PlannerOutput {
        let state = self.state.clone();
        self.ask_on(kind, robots, fix_index, state, false)
    }

    /// [`Planner::ask`] on a given ŝ (a predicted one for an early
    /// insertion).
    fn ask_on(
        &mut self,
        kind: RequestKind,
        robots: Vec<RobotId>,
        fix_index: Option<usize>,
        state: StateEstimate,
        early: bool,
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
            state: Arc::new(state),
            chains: self.chains.clone(),
            with_intention: self.config.mode.with_intention(),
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
                early,
            },
        );
        PlannerOutput::Ask(req)
    }

    /// Where ŝ_t believes an action's target is (sent with the command).
    fn hint(&self, a: &Action) -> Option<(RoomId, f32, f32)> {
        if let Action::Explore { room, .. } = a {
            let (x, y) = self.state.room_center(*room)?;
            return Some((*room, x, y));
        }
        let (room, x, y) = self.state.locate(a.object()?)?;
        Some((room.unwrap_or(RoomId::NONE), x, y))
    }

    /// Sends a validated action: advances the chain past it, numbers the
    /// command and marks the robot busy.
    fn dispatch(&mut self, r: RobotId, action: Action, out: &mut Vec<PlannerOutput>) {
        self.slots[r.index()].awaits = None;
        if feasible(&self.state, r, &action).is_err() {
            debug_assert!(false, "dispatching infeasible {action}");
            self.metrics.dispatched_infeasible += 1;
        }
        let (iteration, from_chain) = match self.chains[r.index()].as_mut() {
            Some(c) if c.next() == Some(&action) => {
                c.advance();
                (c.iteration, true)
            }
            Some(c) => (c.iteration, false),
            None => (0, false),
        };
        if crate::reasoner::rules::container_missed(&self.state, &self.chains, r, &action) {
            self.metrics.containers_missed += 1;
        }
        self.end_default(r);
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
        if from_chain {
            self.maybe_insert_early(r, &action, out);
        }
    }

    /// Runs the cycle: returns the commands to publish, the reasoner calls
    /// to start and the calls to cancel.
    pub fn poll(&mut self, tick: u64) -> Vec<PlannerOutput> {
        self.account_stall(tick);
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
            if self.slots[i].phase != Phase::Busy {
                self.end_default(r);
            }
            if self.needs_action(r) && self.slots[i].in_flight.is_none() {
                self.step_robot(r, &mut out, &mut construct);
            }
        }
        if !construct.is_empty() && self.construct_in_flight.is_none() {
            let robots = construct.clone();
            out.push(self.ask(RequestKind::Construct { robots }, construct, None));
        }
        self.dispatch_defaults(&mut out);
        self.observe_stall(self.tick);
        out
    }

    /// Last tick seen by `poll`.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Each robot's phase, call and chain position in one line, for a
    /// diagnostic when something waits too long (not for parsing).
    pub fn describe_slots(&self) -> String {
        let mut out = String::new();
        for (i, s) in self.slots.iter().enumerate() {
            let next = self.chains[i]
                .as_ref()
                .and_then(|c| c.next())
                .map_or("-".to_string(), |a| a.to_string());
            let call = s.in_flight.map_or("-".to_string(), |id| {
                let known = if self.pending.contains_key(&id) {
                    ""
                } else {
                    " (not pending!)"
                };
                format!("{id}{known}")
            });
            out.push_str(&format!(
                "r{i}: {:?} seq {} call {call} next {next}; ",
                s.phase, s.seq
            ));
        }
        out.push_str(&format!("pending calls {}", self.pending.len()));
        out
    }

    /// The stage a pending request serves (for the shell's logs).
    pub fn pending_stage(&self, id: u64) -> Option<Stage> {
        self.pending.get(&id).map(|p| p.req.kind.stage())
    }
}

#[cfg(test)]
mod fuzz_tests;
#[cfg(test)]
pub(crate) mod testkit;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod world_tests;
