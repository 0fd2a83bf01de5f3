//! Whole episodes against a toy kinematic world (robots teleport after the
//! travel time at 1 m/s; perception = everything in the robot's room that is
//! not inside a closed container), driven in lockstep like the real shell.

use super::testkit::{Rep, cls, seen};
use super::*;
use crate::heuristic::HeuristicReasoner;
use shared_types::physical::{FRAME_DT_S, ROBOT_SPEED_MPS, WAIT_FRAMES};
use shared_types::{AgentReport, FailReason, ObjectId, SeenObject, SuiteKind, seen_flags};

#[derive(Clone, Debug)]
struct WObj {
    class: &'static str,
    room: u8,
    x: f32,
    y: f32,
    inside: Option<u16>,
    on: Option<u16>,
    held_by: Option<usize>,
}

#[derive(Clone, Debug)]
struct WRobot {
    x: f32,
    y: f32,
    held: [Option<u16>; 2],
    carried: Vec<u16>,
    seq: u32,
    status: ActionStatus,
    reason: FailReason,
    job: Option<(Action, u64)>,
    explored: Option<u8>,
    dist: f32,
}

pub(super) struct World {
    brief: TaskBrief,
    objs: BTreeMap<u16, WObj>,
    open: Vec<u16>,
    robots: Vec<WRobot>,
    /// (robot, target id, reason): that robot's actions on that target always fail.
    jam: Option<(usize, u16, FailReason)>,
}

fn room_of(x: f32) -> u8 {
    ((x / 5.0).floor() as i32).clamp(0, 2) as u8
}

impl World {
    fn new(brief: TaskBrief, objs: Vec<(u16, WObj)>, starts: &[(f32, f32)]) -> World {
        World {
            brief,
            objs: objs.into_iter().collect(),
            open: Vec::new(),
            robots: starts
                .iter()
                .map(|&(x, y)| WRobot {
                    x,
                    y,
                    held: [None; 2],
                    carried: Vec::new(),
                    seq: 0,
                    status: ActionStatus::Idle,
                    reason: FailReason::None,
                    job: None,
                    explored: None,
                    dist: 0.0,
                })
                .collect(),
            jam: None,
        }
    }

    fn fixture_xy(&self, id: u16) -> Option<(f32, f32, u8)> {
        self.brief
            .furniture
            .iter()
            .find(|f| f.id == id)
            .map(|f| ((f.min_x + f.max_x) / 2.0, (f.min_y + f.max_y) / 2.0, f.room))
    }

    fn target_xy(&self, a: &Action) -> Option<(f32, f32)> {
        match *a {
            Action::Explore { room, .. } => Some((5.0 * room.0 as f32 + 2.5, 2.5)),
            Action::Grab { object, .. } => self.objs.get(&object.0).map(|o| (o.x, o.y)),
            Action::Check { object, .. }
            | Action::Put { object, .. }
            | Action::Transport { object, .. } => self.fixture_xy(object.0).map(|(x, y, _)| (x, y)),
            _ => None,
        }
    }

    fn command(&mut self, robot: usize, action: Action, seq: u32, tick: u64) {
        let r = &self.robots[robot];
        let d = self
            .target_xy(&action)
            .map_or(0.0, |(x, y)| ((x - r.x).powi(2) + (y - r.y).powi(2)).sqrt());
        let mut frames = (d / ROBOT_SPEED_MPS / FRAME_DT_S).ceil() as u64 + 5;
        match action {
            Action::Explore { .. } => frames += 40,
            Action::Wait => frames = WAIT_FRAMES as u64,
            _ => {}
        }
        let r = &mut self.robots[robot];
        r.seq = seq;
        r.status = ActionStatus::Running;
        r.job = Some((action, tick + frames));
    }

    fn finish(&mut self, i: usize, a: Action) -> Result<(), FailReason> {
        if let Some((r, id, reason)) = self.jam
            && r == i
            && a.object() == Some(ObjectId(id))
        {
            return Err(reason);
        }
        if let Some((x, y)) = self.target_xy(&a) {
            let r = &mut self.robots[i];
            r.dist += ((x - r.x).powi(2) + (y - r.y).powi(2)).sqrt();
            r.x = x;
            r.y = y;
        }
        match a {
            Action::Explore { room, .. } => {
                self.robots[i].explored = Some(room.0);
                Ok(())
            }
            Action::Check { object, .. } => {
                self.open.push(object.0);
                Ok(())
            }
            Action::Grab { object, .. } => {
                let o = self.objs.get(&object.0).ok_or(FailReason::NotFound)?;
                if o.held_by.is_some() {
                    return Err(FailReason::HeldByOther);
                }
                if o.inside.is_some_and(|c| !self.open.contains(&c)) {
                    return Err(FailReason::ContainerClosed);
                }
                let r = &mut self.robots[i];
                let slot = r
                    .held
                    .iter_mut()
                    .find(|h| h.is_none())
                    .ok_or(FailReason::HandsFull)?;
                *slot = Some(object.0);
                if let Some(o) = self.objs.get_mut(&object.0) {
                    o.held_by = Some(i);
                }
                Ok(())
            }
            Action::PutIn { object, .. } => {
                let r = &mut self.robots[i];
                let k = r
                    .held
                    .iter()
                    .position(|h| h.is_some_and(|h| h != object.0))
                    .ok_or(FailReason::NothingHeld)?;
                if r.carried.len() >= 3 {
                    return Err(FailReason::ContainerFull);
                }
                if let Some(h) = r.held[k].take() {
                    r.carried.push(h);
                }
                Ok(())
            }
            Action::Put { object, .. } | Action::Transport { object, .. } => {
                let (x, y, room) = self.fixture_xy(object.0).ok_or(FailReason::UnknownTarget)?;
                let r = &mut self.robots[i];
                let all: Vec<u16> = r
                    .held
                    .iter()
                    .flatten()
                    .copied()
                    .chain(r.carried.drain(..))
                    .collect();
                if all.is_empty() {
                    return Err(FailReason::NothingHeld);
                }
                r.held = [None; 2];
                for id in all {
                    if let Some(o) = self.objs.get_mut(&id) {
                        o.held_by = None;
                        o.on = Some(object.0);
                        o.inside = None;
                        (o.x, o.y, o.room) = (x, y, room);
                    }
                }
                Ok(())
            }
            Action::Wait | Action::Replan => Ok(()),
        }
    }

    fn step(&mut self, tick: u64) {
        for i in 0..self.robots.len() {
            if let Some((a, due)) = self.robots[i].job
                && due <= tick
            {
                self.robots[i].job = None;
                match self.finish(i, a) {
                    Ok(()) => self.robots[i].status = ActionStatus::Succeeded,
                    Err(e) => {
                        self.robots[i].status = ActionStatus::Failed;
                        self.robots[i].reason = e;
                    }
                }
            }
        }
    }

    fn satisfied(&self) -> (usize, usize) {
        let mut done = 0;
        let mut total = 0;
        for g in self.brief.goals.iter() {
            total += g.count as usize;
            let n = self
                .objs
                .values()
                .filter(|o| {
                    cls(o.class).0 == g.class && o.on == Some(g.location) && o.held_by.is_none()
                })
                .count();
            done += n.min(g.count as usize);
        }
        (done, total)
    }

    fn report(&mut self, i: usize, tick: u64) -> AgentReport {
        let r = self.robots[i].clone();
        let room = room_of(r.x);
        let mut sights: Vec<SeenObject> = Vec::new();
        for (id, o) in &self.objs {
            let visible = o.held_by.is_none()
                && o.room == room
                && o.inside.is_none_or(|c| self.open.contains(&c));
            if visible && sights.len() < 40 {
                let mut s = seen(*id, o.class, o.room, o.x, o.y);
                s.inside = o.inside.unwrap_or(u16::MAX);
                s.on = o.on.unwrap_or(u16::MAX);
                sights.push(s);
            } else if o.held_by.is_some_and(|h| h != i) && sights.len() < 40 {
                let mut s = seen(*id, o.class, u8::MAX, o.x, o.y);
                s.flags = seen_flags::HELD_BY_OTHER;
                sights.push(s);
            }
        }
        for f in self.brief.furniture.iter().filter(|f| f.room == room) {
            let mut s = SeenObject {
                id: f.id,
                class: f.class,
                room,
                ..SeenObject::default()
            };
            if self.open.contains(&f.id) {
                s.flags = seen_flags::OPEN;
            }
            sights.push(s);
        }
        let mut rep = Rep::new(i as u8, tick, room, r.x, r.y)
            .status(r.seq, r.status, r.reason)
            .held(r.held[0], r.held[1])
            .sees(&sights);
        for (k, c) in r.carried.iter().enumerate() {
            rep.0.carried[k] = *c;
        }
        if let Some(e) = r.explored
            && r.status == ActionStatus::Succeeded
        {
            rep = rep.explored(e);
        }
        rep.0.distance_m = r.dist;
        rep.0
    }
}

pub(super) struct Outcome {
    pub(super) ticks: u64,
    pub(super) done: usize,
    pub(super) total: usize,
    pub(super) metrics: PlannerMetrics,
}

/// Runs one lockstep episode with the heuristic reasoner; asserts that
/// every dispatched action was feasible and no robot is left without a command.
fn run(world: World, mode: PlannerMode, horizon: u64) -> Outcome {
    let reasoner = HeuristicReasoner::new();
    run_with(world, mode, horizon, &|req| reasoner.answer_now(req))
}

/// [`run`] with any synchronous answerer in place of the heuristic.
pub(super) fn run_with(
    mut world: World,
    mode: PlannerMode,
    horizon: u64,
    answer: &dyn Fn(&crate::reasoner::ReasonerRequest) -> crate::reasoner::ReasonerAnswer,
) -> Outcome {
    let config = PlannerConfig {
        mode,
        ..PlannerConfig::default()
    };
    let mut p = Planner::new(&world.brief, config).expect("planner");
    let n = world.robots.len();
    let mut ticks = horizon;
    for tick in 0..horizon {
        for i in 0..n {
            let rep = world.report(i, tick);
            p.on_report(&rep);
        }
        for _round in 0..20 {
            let outs = p.poll(tick);
            if outs.is_empty() {
                break;
            }
            let mut answers = Vec::new();
            for o in outs {
                match o {
                    PlannerOutput::Dispatch {
                        robot,
                        action,
                        command_seq,
                        ..
                    } => {
                        assert!(
                            feasible(p.state(), robot, &action).is_ok(),
                            "dispatched infeasible {action} to {robot}"
                        );
                        world.command(robot.index(), action, command_seq, tick);
                    }
                    PlannerOutput::Ask(req) => answers.push((req.id, answer(&req))),
                    PlannerOutput::Cancel(_) | PlannerOutput::Verdict { .. } => {}
                }
            }
            for (id, a) in answers {
                p.on_answer(id, Ok(a));
            }
        }
        assert_eq!(p.in_flight(), 0);
        for i in 0..n {
            assert!(
                !p.needs_action(RobotId(i as u8)),
                "robot {i} left without a command at {tick}"
            );
        }
        world.step(tick);
        let (d, t) = world.satisfied();
        if d == t {
            ticks = tick;
            break;
        }
    }
    let (done, total) = world.satisfied();
    Outcome {
        ticks,
        done,
        total,
        metrics: p.metrics().clone(),
    }
}

fn obj(class: &'static str, room: u8, x: f32, y: f32) -> WObj {
    WObj {
        class,
        room,
        x,
        y,
        inside: None,
        on: None,
        held_by: None,
    }
}

pub(super) fn transport_world(robots: usize) -> World {
    let objs = vec![
        (10, obj("apple", 0, 1.0, 1.0)),
        (11, obj("apple", 0, 4.0, 4.0)),
        (12, obj("apple", 1, 6.0, 1.0)),
        (13, obj("pen", 1, 9.0, 4.5)),
        (14, obj("pen", 1, 8.0, 1.0)),
        (15, obj("pen", 0, 2.0, 4.0)),
        (16, obj("apple", 2, 11.0, 4.0)),
        (17, obj("pen", 2, 14.0, 1.0)),
        (18, obj("banana", 0, 3.0, 3.0)),
        (20, obj("wicker_basket", 0, 1.5, 2.0)),
    ];
    let starts = [(1.0, 2.5), (7.5, 2.5)];
    World::new(
        testkit::brief(SuiteKind::Transport, robots as u8, 4, 4),
        objs,
        &starts[..robots],
    )
}

#[test]
fn heuristic_team_completes_transport_task() {
    let out = run(transport_world(2), PlannerMode::Elhplan, 3000);
    let tr = out.done as f32 / out.total as f32;
    assert!(tr >= 0.7, "TR {tr} ({}/{})", out.done, out.total);
    assert_eq!(
        out.done, out.total,
        "finished {} of {} by {}",
        out.done, out.total, out.ticks
    );
    assert!(out.metrics.dispatched > 0);
    assert!(out.metrics.estimated);
    assert!(out.metrics.stages[&Stage::Construction].prompt_tokens > 0);
}

#[test]
fn heuristic_handles_household_hidden_objects() {
    let mut objs = vec![
        (10, obj("apple", 1, 7.5, 4.0)),
        (11, obj("apple", 0, 1.0, 1.0)),
        (15, obj("pen", 2, 11.0, 1.0)),
    ];
    objs[0].1.inside = Some(1); // in the closed fridge
    let world = World::new(
        testkit::brief(SuiteKind::Household, 2, 2, 1),
        objs,
        &[(1.0, 2.5), (7.5, 2.5)],
    );
    let out = run(world, PlannerMode::Elhplan, 3000);
    assert_eq!(
        out.done, out.total,
        "household: {}/{} by tick {}",
        out.done, out.total, out.ticks
    );
    assert!(out.ticks < 1500, "took {} ticks", out.ticks);
}

#[test]
fn every_mode_completes_and_stepwise_asks_once_per_action() {
    for mode in PlannerMode::ALL {
        let out = run(transport_world(2), mode, 4000);
        assert_eq!(out.done, out.total, "{mode}: {}/{}", out.done, out.total);
        assert_eq!(out.metrics.stalled_frames, 0, "{mode}: stalled");
        if mode == PlannerMode::Stepwise {
            // Parallel asks may pick the same target once in a while: re-asked.
            assert!(out.metrics.next_actions >= out.metrics.dispatched);
            assert!(
                out.metrics.next_actions <= out.metrics.dispatched + out.metrics.dispatched / 5
            );
            assert_eq!(out.metrics.constructions, 0);
        }
    }
}

#[test]
fn stepwise_makes_one_next_action_per_dispatch() {
    let out = run(transport_world(1), PlannerMode::Stepwise, 4000);
    assert_eq!(out.done, out.total);
    assert_eq!(out.metrics.next_actions, out.metrics.dispatched);
    assert_eq!(
        out.metrics.stages[&Stage::Stepwise].calls,
        out.metrics.dispatched
    );
}

#[test]
fn single_robot_episode_is_deterministic() {
    let a = run(transport_world(1), PlannerMode::Elhplan, 4000);
    let b = run(transport_world(1), PlannerMode::Elhplan, 4000);
    assert_eq!((a.ticks, a.done), (b.ticks, b.done));
    assert_eq!(a.metrics, b.metrics);
}

/// Regression (transport-07): a robot failing `Stuck` at the same delivery
/// was re-dispatched the same action every 3 ticks (~170 failures) while its
/// teammate waited. Now a failed action is barred for that robot (longer
/// after each failure) and the failures stay few.
#[test]
fn repeated_delivery_failure_is_not_redispatched_at_once() {
    let mut world = transport_world(2);
    world.jam = Some((0, 0, FailReason::Stuck)); // robot 0 never reaches the bed
    let out = run(world, PlannerMode::Elhplan, 3000);
    assert!(
        out.metrics.action_failures <= 6,
        "{} failures",
        out.metrics.action_failures
    );
    assert!(
        out.done >= 1,
        "robot 1 still delivers: {}/{}",
        out.done,
        out.total
    );
}

/// Regression (transport-08/09): a grab the robot cannot get to marked the
/// object lost for the whole team; now only that robot is barred from it
/// and the teammate fetches it.
#[test]
fn grab_one_robot_cannot_reach_goes_to_the_other() {
    let mut world = transport_world(2);
    world.jam = Some((0, 10, FailReason::Unreachable));
    let out = run(world, PlannerMode::Elhplan, 3000);
    assert_eq!(
        out.done, out.total,
        "{}/{} by {}",
        out.done, out.total, out.ticks
    );
    assert!(
        out.metrics.action_failures <= 4,
        "{}",
        out.metrics.action_failures
    );
}

/// The stall detector on a scripted livelock: a reasoner that tells every
/// robot `[wait]` whatever it is asked, while targets lie in plain sight.
/// Every frame after the first answers is a stalled frame, in every mode.
#[test]
fn stall_detector_fires_on_a_scripted_livelock() {
    use crate::reasoner::{ChainProposal, ReasonerAnswer, RequestKind};
    let wait_forever = |req: &crate::reasoner::ReasonerRequest| {
        let robots: Vec<RobotId> = match &req.kind {
            RequestKind::Construct { robots } => robots.clone(),
            RequestKind::Resolve { robots, .. } => robots.to_vec(),
            RequestKind::Refine { robot, .. }
            | RequestKind::Insert { robot, .. }
            | RequestKind::NextAction { robot } => vec![*robot],
        };
        ReasonerAnswer {
            proposals: robots
                .into_iter()
                .map(|robot| ChainProposal {
                    robot,
                    intention: "wait".into(),
                    actions: vec![Action::Wait],
                })
                .collect(),
            ..ReasonerAnswer::default()
        }
    };
    for mode in PlannerMode::ALL {
        let out = run_with(transport_world(2), mode, 600, &wait_forever);
        assert_eq!(out.done, 0, "{mode}");
        assert!(
            out.metrics.stalled_frames >= 550 && out.metrics.longest_stall_frames >= 550,
            "{mode}: {} stalled, longest {}",
            out.metrics.stalled_frames,
            out.metrics.longest_stall_frames
        );
    }
}

/// With the synthetic reasoner at `high`, every mode still finishes the
/// scripted world's episode without error, and no corrupted action reaches
/// a robot (`run_with` asserts `feasible` on every dispatch; the planner's
/// own counter agrees), while the mechanisms get work to do.
#[test]
fn every_mode_survives_high_mistakes_and_nothing_infeasible_is_dispatched() {
    use crate::synthetic::{MistakeRates, SyntheticReasoner};
    let mut refinements = 0;
    for mode in PlannerMode::ALL {
        let syn = SyntheticReasoner::new(MistakeRates::preset("high").expect("preset"), 11);
        let out = run_with(transport_world(2), mode, 4000, &|req| syn.answer_now(req));
        assert_eq!(out.metrics.dispatched_infeasible, 0, "{mode}");
        assert!(out.done > 0, "{mode}: {}/{}", out.done, out.total);
        refinements += out.metrics.refinements;
    }
    // Whether one seed's few chain requests draw a false precondition (the
    // kind decoding cannot catch, so it reaches validation) is chance: the
    // mechanism must run over a handful of seeds, not on one.
    for seed in 12..=17 {
        let syn = SyntheticReasoner::new(MistakeRates::preset("high").expect("preset"), seed);
        let out = run_with(transport_world(2), PlannerMode::Elhplan, 4000, &|req| {
            syn.answer_now(req)
        });
        assert_eq!(out.metrics.dispatched_infeasible, 0, "seed {seed}");
        refinements += out.metrics.refinements;
    }
    assert!(
        refinements > 0,
        "mistakes caught at validation go to refinement"
    );
}

/// FNV-1a, 64 bit: a hash that no Rust release changes.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The scripted-world episodes of every mode, seed for seed: ticks, goals
/// done and every planner counter (calls, tokens, rejections, fallbacks).
/// Recorded before the planner was split into files by job; change it only
/// for a planner or prompt change made on purpose. Re-recorded for the
/// stall counters and the stepwise livelock fix (stepwise only: 767 -> 412
/// ticks, 32 -> 18 calls; every other mode's line is unchanged), and
/// again for the `dispatched-infeasible` counter (all 0, nothing else moved),
/// and for path costs with the trip model, the `containers-missed` counter
/// and the longer common prompt (every mode moves: merged fingerprint),
/// and for the team's routes in the rules (issue 28: a search step or a
/// pickup a teammate reaches sooner is left to it; every chain mode
/// 989 -> 710 ticks, 4 -> 3 calls; stepwise unchanged).
#[test]
fn every_mode_episode_matches_the_recorded_fingerprint() {
    let mut all = String::new();
    for mode in PlannerMode::ALL {
        let out = run(transport_world(2), mode, 4000);
        all.push_str(&format!(
            "{mode}: {} {}/{} {:?}\n",
            out.ticks, out.done, out.total, out.metrics
        ));
    }
    // The fault counters (issue 12) are zero without faults; left out, the
    // recorded fingerprint shows that no episode moved.
    // So are the realtime defaults' and early insertions' counters
    // (lockstep never takes one).
    let all = all
        .replace(", early_insertions: 0", "")
        .replace(
            ", robots_lost: 0, robots_rejoined: 0, robots_adopted: 0",
            "",
        )
        .replace(
            ", default_dispatches: 0, default_preemptions: 0, default_ticks: 0",
            "",
        );
    assert_eq!(
        (fnv1a(all.as_bytes()), all.len()),
        (17_272_295_850_823_580_204, 3465),
        "episodes changed:\n{all}"
    );
}
