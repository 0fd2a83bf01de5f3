//! The built-in planning rules: a chain per robot from a request's state
//! snapshot, written as action *text* like an LLM answer, so it goes through
//! the same parser and validator. [`HeuristicReasoner`] answers with them
//! (adding a token estimate), and the planner falls back to them through
//! [`Fallback`] when an answer is unusable, without a call.
//!
//! Rules, in order: put a held target into a held carry-container; grab the
//! nearest unclaimed target still needed (fetching a carry-container first
//! when a transport trip pays for it; not while holding targets when the
//! detour would reach the goal location past the horizon); deliver when
//! hands are full or nothing more is known; otherwise explore the nearest unexplored room or
//! check the nearest unchecked closed container, followed by `replan`.
//!
//! [`HeuristicReasoner`]: crate::heuristic::HeuristicReasoner

use super::trips;
use super::{ChainProposal, Fallback, ReasonerRequest, RequestKind};
use crate::memory::StateEstimate;
use crate::space::{self, feasible};
use shared_types::catalog::{self, role};
use shared_types::chain::until_replan;
use shared_types::physical::CONTAINER_CAPACITY;
use shared_types::{Action, ClassId, ObjectId, RobotId, RoomId};
use std::collections::BTreeSet;

mod claims;
mod containers;
mod cost;
mod deadline;
mod search;
mod team;
use claims::{Claims, need, plan_of};
pub use containers::container_missed;
use containers::container_worth;
pub use cost::{MIN_GAIN_M, Worse, cheaper_step};
pub use deadline::deliver_first;
use deadline::{fetch_too_late, leg_m, look_on_the_way};
use search::{first_pickup_m, place_of, search_options, walk};
use team::first_not_followed;
pub use team::teammate_gets_there_first;

/// Default longest chain the rules write.
pub const DEFAULT_CHAIN_LEN: usize = 10;

fn has_role(class: ClassId, r: u8) -> bool {
    catalog::class(class).is_some_and(|c| c.has(r))
}

/// Goal location for an object class (first goal of that class with room left).
fn location_for(s: &StateEstimate, class: ClassId) -> Option<ObjectId> {
    s.goals
        .iter()
        .find(|g| g.class == class && g.done.len() < g.count as usize)
        .or_else(|| s.goals.iter().find(|g| g.class == class))
        .map(|g| g.location)
}

/// One robot's chain, planned on a private copy of ŝ_t.
fn plan_robot(
    state: &StateEstimate,
    robot: RobotId,
    claims: &Claims,
    max_len: usize,
) -> (String, Vec<Action>) {
    let mut s = state.clone();
    // Metres the plan walks so far, the current action's included.
    let mut prev = s.robots.get(robot.index()).map(|rb| (rb.pose.x, rb.pose.y));
    let mut spent = 0.0f32;
    if let Some(d) = s.robots.get(robot.index()).and_then(|rb| rb.doing) {
        space::predict(&mut s, robot, &d);
    }
    let mut actions: Vec<Action> = Vec::new();
    let mut intention: Vec<String> = Vec::new();
    let mut explored_here: BTreeSet<RoomId> = BTreeSet::new();
    let mut delivery_barred = false;
    // Pickups left to free teammates nearer to them (each counted once).
    let mut team = claims.team.clone();
    let mut left_to_team: BTreeSet<ObjectId> = BTreeSet::new();
    let max_len = max_len.max(2);
    while actions.len() + 2 <= max_len {
        let Some(rb) = s.robots.get(robot.index()).cloned() else {
            break;
        };
        let here = (rb.pose.x, rb.pose.y);
        spent += prev.map_or(0.0, |p| leg_m(&s, p, here));
        prev = Some(here);
        let hands: Vec<ObjectId> = rb.held.iter().flatten().copied().collect();
        let container = hands.iter().copied().find(|h| {
            s.objects
                .get(h)
                .is_some_and(|o| has_role(o.class, role::CARRY))
                && !is_target(&s, *h)
        });
        let targets_held: Vec<ObjectId> = hands
            .iter()
            .copied()
            .filter(|h| Some(*h) != container)
            .chain(rb.carried.iter().copied())
            .collect();
        // 1. Load the held container.
        if let Some(c) = container {
            let loose = hands.iter().any(|h| *h != c);
            if loose && rb.carried.len() < CONTAINER_CAPACITY {
                let a = Action::PutIn {
                    object: c,
                    class: s.objects.get(&c).map_or(ClassId(0), |o| o.class),
                };
                if feasible(&s, robot, &a).is_ok() {
                    push(&mut s, robot, &mut actions, a);
                    continue;
                }
            }
        }
        let dest = targets_held
            .first()
            .and_then(|t| s.objects.get(t))
            .and_then(|o| location_for(&s, o.class));
        let can_take = hands.len() < 2;
        // 2. Grab the nearest needed target.
        let n = need(&s, claims);
        let mut avail = grabbable_nearest_first(&s, robot, here, |o| {
            n.get(&o.class).copied().unwrap_or(0) > 0
                && !claims.objects.contains(&o.id)
                && !left_to_team.contains(&o.id)
                && (dest.is_none() || location_for(&s, o.class) == dest)
        });
        // A free teammate nearer to a pickup than this plan gets there
        // takes it in its own plan.
        while let Some(&(_, id, _)) = avail.first() {
            let Some((_, x, y)) = s.locate(id) else { break };
            if !team.leave_pickup(&s, robot, (x, y), spent + leg_m(&s, here, (x, y))) {
                break;
            }
            left_to_team.insert(id);
            avail.remove(0);
        }
        // What is held counts only once delivered: no detour for one more
        // target that would leave no time to reach the goal location.
        let late = |id: ObjectId| {
            !targets_held.is_empty() && dest.is_some_and(|d| fetch_too_late(&s, here, spent, id, d))
        };
        if can_take
            && let Some(&(_, id, class)) = avail.first()
            && !late(id)
        {
            // Fetch a carry-container first when the trip model says it pays.
            if s.transport
                && hands.is_empty()
                && container.is_none()
                && let Some((bid, bclass, _)) = container_worth(&s, robot, here, claims, &avail)
            {
                intention.push(format!(
                    "carry several targets in {} ({bid})",
                    catalog::class_name(bclass)
                ));
                push(
                    &mut s,
                    robot,
                    &mut actions,
                    Action::Grab {
                        object: bid,
                        class: bclass,
                    },
                );
                continue;
            }
            let a = Action::Grab { object: id, class };
            if feasible(&s, robot, &a).is_ok() {
                intention.push(format!("fetch {} ({id})", catalog::class_name(class)));
                push(&mut s, robot, &mut actions, a);
                continue;
            }
        }
        // 3. Deliver what is held, unless room is left and the room to
        // search next lies nearer than the goal location (look there first).
        // The search options worked out here serve step 4 as well: nothing
        // in between changes the state they rest on.
        let room_left = !targets_held.is_empty()
            && (can_take || container.is_some_and(|_| rb.carried.len() < CONTAINER_CAPACITY));
        let wanted = dest.filter(|d| {
            n.iter()
                .any(|(c, v)| *v > 0 && location_for(&s, *c) == Some(*d))
        });
        let mut options = None;
        let look_first = if let (true, Some(d)) = (room_left, wanted) {
            let o = options.insert(search_options(&s, here, claims, &explored_here));
            first_not_followed(o, &team, spent, true).is_some_and(|a| match a {
                Action::Explore { room, .. } => s
                    .room_center(room)
                    .is_some_and(|c| look_on_the_way(&s, here, spent, c, d)),
                _ => false,
            })
        } else {
            false
        };
        if !targets_held.is_empty() && !look_first {
            let Some(loc) = dest.and_then(|d| s.fixtures.get(&d).cloned()) else {
                break;
            };
            let a = if s.transport {
                Action::Transport {
                    object: loc.id,
                    class: loc.class,
                }
            } else {
                Action::Put {
                    object: loc.id,
                    class: loc.class,
                }
            };
            // Delivery failed just now: search meanwhile, deliver later.
            if s.is_barred(robot, &a) {
                delivery_barred = true;
            } else {
                if loc.is_container && !loc.open {
                    push(
                        &mut s,
                        robot,
                        &mut actions,
                        Action::Check {
                            object: loc.id,
                            class: loc.class,
                        },
                    );
                }
                intention.push(format!(
                    "deliver to {} ({})",
                    catalog::class_name(loc.class),
                    loc.id
                ));
                push(&mut s, robot, &mut actions, a);
                continue;
            }
        }
        // 4. Every goal unit left is someone's: take over a teammate's
        // pickup when that ends the pair's work sooner, else nothing to do.
        if n.values().all(|v| *v == 0) {
            if actions.is_empty()
                && hands.is_empty()
                && let Some((t, a)) = takeover(&s, robot, here, claims)
            {
                intention.push(format!(
                    "take over {} ({}) from robot {t}",
                    catalog::class_name(class_of(&a)),
                    a.object().map_or(0, |o| o.0)
                ));
                push(&mut s, robot, &mut actions, a);
                continue;
            }
            break;
        }
        let options = options.unwrap_or_else(|| search_options(&s, here, claims, &explored_here));
        if let Some(a) = first_not_followed(&options, &team, spent, true) {
            // An exploration ends the chain: it leaves the robot wherever
            // covering the room took it, and what the room holds decides
            // what comes next.
            let search_on = match a {
                Action::Explore { room, kind } => {
                    explored_here.insert(room);
                    intention.push(format!("explore {kind} ({room}) to find targets"));
                    false
                }
                other => {
                    intention.push(format!(
                        "look inside {} ({})",
                        catalog::class_name(class_of(&other)),
                        other.object().map_or(0, |o| o.0)
                    ));
                    true
                }
            };
            let mut walked = spent + place_of(&s, &a).map_or(0.0, |p| s.travel_m(here, p));
            let mut at = place_of(&s, &a).unwrap_or(here);
            space::predict(&mut s, robot, &a);
            actions.push(a);
            actions.push(Action::Replan);
            // After a check, what the rule would choose next if it turns up
            // nothing new is written down now, each step followed by
            // `replan` (passed over when nothing new was seen). Only the
            // first step is held against teammates (`ActionChain::committed`):
            // a later one a teammate serves first is passed over.
            // A step a teammate's route reaches sooner is left to it.
            while search_on && actions.len() + 2 <= max_len {
                let next = search_options(&s, at, claims, &explored_here);
                let Some(c) = first_not_followed(&next, &team, walked, false) else {
                    break;
                };
                if let Action::Explore { room, .. } = c {
                    explored_here.insert(room);
                }
                walked += place_of(&s, &c).map_or(0.0, |p| s.travel_m(at, p));
                at = place_of(&s, &c).unwrap_or(at);
                space::predict(&mut s, robot, &c);
                actions.push(c);
                actions.push(Action::Replan);
            }
        }
        break;
    }
    if actions.is_empty() {
        actions.push(Action::Wait);
        intention.push(if delivery_barred {
            "delivery failed just now; wait, then try again".into()
        } else {
            "nothing useful is known; wait for teammates' observations".into()
        });
    }
    (intention.join(", then "), actions)
}

/// A target grab in a teammate's plan (not the one it executes) that
/// `robot`, with nothing left to do, takes over: the one after which the
/// later of the two walks (the teammate's plan without it; this robot's
/// walk to it and on to its goal location) ends soonest, if that is sooner
/// than the teammate's whole plan.
fn takeover(
    s: &StateEstimate,
    robot: RobotId,
    here: (f32, f32),
    claims: &Claims,
) -> Option<(RobotId, Action)> {
    let mut best: Option<(f32, RobotId, Action)> = None;
    for (&t, plan) in claims.plans.iter().filter(|(t, _)| **t != robot) {
        let Some(rb) = s.robots.get(t.index()) else {
            continue;
        };
        let start = (rb.pose.x, rb.pose.y);
        let whole = walk(s, start, plan.iter());
        let skip = usize::from(rb.doing.is_some());
        for (i, a) in plan.iter().enumerate().skip(skip) {
            let Action::Grab { object, class } = *a else {
                continue;
            };
            let goal = location_for(s, class).and_then(|d| s.locate(d));
            let (Some(p), Some((_, gx, gy))) = (place_of(s, a), goal) else {
                continue;
            };
            if !is_target(s, object) || feasible(s, robot, a).is_err() {
                continue;
            }
            // Their plan without the grab and the [putin] that loads it.
            let loads = |j: usize, b: &Action| j == i + 1 && matches!(b, Action::PutIn { .. });
            let theirs = walk(
                s,
                start,
                plan.iter()
                    .enumerate()
                    .filter(|&(j, b)| j != i && !loads(j, b))
                    .map(|(_, b)| b),
            );
            let mine = s.travel_m(here, p) + s.travel_m(p, (gx, gy));
            let team = mine.max(theirs);
            if team < whole && best.is_none_or(|b| team < b.0) {
                best = Some((team, t, *a));
            }
        }
    }
    best.map(|b| (b.1, b.2))
}

fn class_of(a: &Action) -> ClassId {
    ClassId(a.to_wire().2)
}

fn is_target(s: &StateEstimate, id: ObjectId) -> bool {
    s.objects
        .get(&id)
        .is_some_and(|o| s.goals.iter().any(|g| g.class == o.class))
}

fn push(s: &mut StateEstimate, robot: RobotId, actions: &mut Vec<Action>, a: Action) {
    space::predict(s, robot, &a);
    actions.push(a);
}

fn proposal(
    robot: RobotId,
    intention: String,
    actions: &[Action],
    with_intention: bool,
) -> ChainProposal {
    ChainProposal {
        robot,
        intention: if with_intention {
            intention
        } else {
            String::new()
        },
        actions: actions.to_vec(),
    }
}

/// Answers `req` by rule: one proposal per robot asked about, and a short reason.
pub fn plan_request(req: &ReasonerRequest, max_len: usize) -> (Vec<ChainProposal>, String) {
    let s = &req.state;
    match &req.kind {
        RequestKind::Construct { robots } => {
            let mut claims = Claims::of_others(req, robots);
            let mut out = Vec::new();
            for &r in robots {
                let (i, a) = plan_robot(s, r, &claims, max_len);
                claims.add_actions(s, a.iter());
                claims.team.add_route(s, r, &a);
                out.push(proposal(r, i, &a, req.with_intention));
            }
            (
                out,
                "nearest needed targets first; unexplored rooms split between robots".into(),
            )
        }
        RequestKind::Refine { robot, .. } | RequestKind::Insert { robot, .. } => {
            let claims = Claims::of_others(req, &[*robot]);
            let (i, a) = plan_robot(s, *robot, &claims, max_len);
            (
                vec![proposal(*robot, i, &a, req.with_intention)],
                "replanned from what is known now".into(),
            )
        }
        RequestKind::Resolve { robots, .. } => {
            let mut claims = Claims::of_others(req, robots);
            // What the robots are executing stays theirs whatever the order.
            for r in robots {
                if let Some(d) = s.robots.get(r.index()).and_then(|rb| rb.doing) {
                    claims.add_actions(s, std::iter::once(&d));
                }
            }
            let base = claims.clone();
            // The contested things go to whoever is nearer: each round plans
            // every robot left and keeps the plan whose first pickup is the
            // shortest walk (search-only plans last, ties in request order).
            // A later robot may take a pickup over from an earlier plan.
            let mut left = robots.to_vec();
            let mut planned: Vec<(RobotId, String, Vec<Action>)> = Vec::new();
            while !left.is_empty() {
                let Some((k, (i, a))) = left
                    .iter()
                    .map(|&r| plan_robot(s, r, &claims, max_len))
                    .enumerate()
                    .min_by(|x, y| {
                        let cost = |r: RobotId, a: &[Action]| first_pickup_m(s, r, a);
                        cost(left[x.0], &x.1.1).total_cmp(&cost(left[y.0], &y.1.1))
                    })
                else {
                    break;
                };
                let r = left.remove(k);
                claims.add_actions(s, a.iter());
                claims.team.add_route(s, r, &a);
                claims.plans.insert(r, plan_of(s, r, until_replan(&a)));
                planned.push((r, i, a));
            }
            // A plan that lost a pickup to a later one is made again without it.
            let grabs = |a: &[Action]| -> BTreeSet<ObjectId> {
                a.iter()
                    .filter(|x| matches!(x, Action::Grab { .. }))
                    .filter_map(Action::object)
                    .collect()
            };
            for j in 0..planned.len() {
                let mine = grabs(&planned[j].2);
                let lost = planned
                    .iter()
                    .skip(j + 1)
                    .any(|p| !grabs(&p.2).is_disjoint(&mine));
                if lost {
                    let mut c = base.clone();
                    for (_, p) in planned.iter().enumerate().filter(|(k, _)| *k != j) {
                        c.add_actions(s, p.2.iter());
                    }
                    let (i, a) = plan_robot(s, planned[j].0, &c, max_len);
                    planned[j].1 = i;
                    planned[j].2 = a;
                }
            }
            let mut out: Vec<ChainProposal> = planned
                .iter()
                .map(|(r, i, a)| proposal(*r, i.clone(), a, req.with_intention))
                .collect();
            out.sort_by_key(|p| robots.iter().position(|r| *r == p.robot));
            (
                out,
                "each object and room is claimed by one robot only, pickups by the nearer robot"
                    .into(),
            )
        }
        RequestKind::NextAction { robot } => {
            let claims = Claims::of_others(req, &[*robot]);
            let (i, a) = plan_robot(s, *robot, &claims, max_len);
            (
                vec![proposal(
                    *robot,
                    i,
                    &a[..1.min(a.len())],
                    req.with_intention,
                )],
                "first step of the rule-based plan".into(),
            )
        }
    }
}

/// The rules as the planner's fallback: the default of every `Planner`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Rules;

impl Fallback for Rules {
    fn propose(&self, req: &ReasonerRequest, max_len: usize) -> Vec<ChainProposal> {
        plan_request(req, max_len).0
    }
}

/// Objects `keep` accepts that `robot` may grab now, with their distance
/// from `here`, nearest first (ties by id, so plans are deterministic).
fn grabbable_nearest_first(
    s: &StateEstimate,
    robot: RobotId,
    here: (f32, f32),
    keep: impl Fn(&crate::memory::ObjectBelief) -> bool,
) -> Vec<(f32, ObjectId, ClassId)> {
    let mut v: Vec<(f32, ObjectId, ClassId)> = s
        .objects
        .values()
        .filter(|o| keep(o))
        .filter(|o| {
            feasible(
                s,
                robot,
                &Action::Grab {
                    object: o.id,
                    class: o.class,
                },
            )
            .is_ok()
        })
        .filter_map(|o| {
            let (_, x, y) = s.locate(o.id)?;
            Some((s.travel_m(here, (x, y)), o.id, o.class))
        })
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::testkit;
    use shared_types::{ActionChain, SuiteKind};
    #[test]
    fn a_search_chain_after_a_check_searches_on_and_an_exploration_ends_it() {
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Household, 1, 1, 0)).unwrap();
        for r in &mut s.rooms {
            r.explored = true;
        }
        let (_, a) = plan_robot(&s, RobotId(0), &Claims::default(), DEFAULT_CHAIN_LEN);
        let checks: Vec<_> = a
            .iter()
            .filter(|x| matches!(x, Action::Check { .. }))
            .collect();
        let closed = s
            .fixtures
            .values()
            .filter(|f| f.is_container && !f.open && !f.checked)
            .count();
        assert_eq!(checks.len(), closed.min(DEFAULT_CHAIN_LEN / 2), "{a:?}");
        assert!(a.chunks(2).all(|p| p.len() == 2 && p[1] == Action::Replan));
        let s = StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 1, 1, 0)).unwrap();
        let (_, a) = plan_robot(&s, RobotId(0), &Claims::default(), DEFAULT_CHAIN_LEN);
        assert_eq!(a.len(), 2, "one room, then replan: {a:?}");
        assert!(matches!(a[0], Action::Explore { .. }));
    }

    /// Conflict Resolution gives the contested target to the robot with the
    /// shorter walk to it, whichever the request names first.
    #[test]
    fn resolve_gives_the_pickup_to_the_nearer_robot() {
        use crate::planner::testkit::{Rep, seen};
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 1, 0)).unwrap();
        let apple = seen(10, "apple", 0, 4.5, 2.5);
        s.apply_report(&Rep::new(0, 0, 0, 1.0, 2.0).sees(&[apple]).0)
            .unwrap();
        s.apply_report(&Rep::new(1, 0, 0, 4.0, 2.0).0).unwrap();
        let grab = Action::Grab {
            object: ObjectId(10),
            class: testkit::cls("apple"),
        };
        let chain = ActionChain::new("fetch", shared_types::SubGoal::default(), vec![grab], 1);
        let req = ReasonerRequest {
            id: 1,
            kind: RequestKind::Resolve {
                robots: [RobotId(0), RobotId(1)],
                chains: [chain.clone(), chain.clone()],
                conflict: "both robots' next actions target the apple (10)".into(),
            },
            state: std::sync::Arc::new(s),
            chains: vec![Some(chain.clone()), Some(chain)],
            with_intention: true,
        };
        let (props, _) = plan_request(&req, DEFAULT_CHAIN_LEN);
        let first = |r: u8| {
            props
                .iter()
                .find(|p| p.robot == RobotId(r))
                .and_then(|p| p.action_texts().first().cloned())
        };
        assert_eq!(
            first(1).as_deref(),
            Some("[gograb] <apple> (10)"),
            "{props:?}"
        );
        assert!(
            props[0].action_texts().iter().all(|a| !a.contains("(10)")),
            "{props:?}"
        );
    }

    /// All in the bedroom (no doors to cross): robot 1 at (10.5, 0.5), apple
    /// 10 beside it at (11, 1), apple 11 in the far corner; the goal, the
    /// bed, at the centre. Two apples wanted.
    fn bedroom_pair(robot0: (f32, f32)) -> StateEstimate {
        use crate::planner::testkit::{Rep, seen};
        let mut s =
            StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 2, 0)).unwrap();
        let apples = [
            seen(10, "apple", 2, 11.0, 1.0),
            seen(11, "apple", 2, 14.5, 4.5),
        ];
        s.apply_report(&Rep::new(1, 0, 2, 10.5, 0.5).sees(&apples).0)
            .unwrap();
        s.apply_report(&Rep::new(0, 0, 2, robot0.0, robot0.1).0)
            .unwrap();
        s
    }

    fn apple(id: u16) -> Action {
        Action::Grab {
            object: ObjectId(id),
            class: testkit::cls("apple"),
        }
    }

    /// A robot with nothing left takes over a teammate's later pickup when
    /// the pair then finishes sooner (~3.3 m against ~8.5 m for robot 1's
    /// whole plan), and waits when it is too far for that to hold.
    #[test]
    fn an_idle_robot_takes_over_a_pickup_only_when_the_pair_ends_sooner() {
        let bed = Action::Transport {
            object: ObjectId(0),
            class: testkit::cls("bed"),
        };
        let theirs = ActionChain::new(
            "fetch both",
            shared_types::SubGoal::default(),
            vec![apple(10), apple(11), bed],
            1,
        );
        let first = |robot0: (f32, f32)| {
            let req = ReasonerRequest {
                id: 1,
                kind: RequestKind::Construct {
                    robots: vec![RobotId(0)],
                },
                state: std::sync::Arc::new(bedroom_pair(robot0)),
                chains: vec![None, Some(theirs.clone())],
                with_intention: true,
            };
            let (props, _) = plan_request(&req, DEFAULT_CHAIN_LEN);
            props[0].action_texts()
        };
        let near = first((14.5, 4.0));
        assert_eq!(near[0], "[gograb] <apple> (11)", "{near:?}");
        assert_eq!(near[1], "[transport] <bed> (0)", "{near:?}");
        // From the door-side corner: 6.4 + 2.8 m, more than robot 1's plan.
        assert_eq!(first((10.0, 0.0)), ["[wait]"]);
    }

    /// In Conflict Resolution the robot planned second takes a pickup over
    /// from the first plan, and that plan is made again without it.
    #[test]
    fn resolve_hands_a_pickup_over_and_replans_the_robot_that_lost_it() {
        let both = ActionChain::new(
            "fetch",
            shared_types::SubGoal::default(),
            vec![apple(10), apple(11)],
            1,
        );
        let req = ReasonerRequest {
            id: 1,
            kind: RequestKind::Resolve {
                robots: [RobotId(0), RobotId(1)],
                chains: [both.clone(), both.clone()],
                conflict: "both robots' next actions target the apple (10)".into(),
            },
            state: std::sync::Arc::new(bedroom_pair((14.5, 4.0))),
            chains: vec![Some(both.clone()), Some(both)],
            with_intention: true,
        };
        let (props, _) = plan_request(&req, DEFAULT_CHAIN_LEN);
        let of = |r: u8| {
            props
                .iter()
                .find(|p| p.robot == RobotId(r))
                .unwrap()
                .action_texts()
        };
        assert_eq!(of(1)[0], "[gograb] <apple> (10)", "{props:?}");
        assert!(of(0).iter().all(|a| !a.contains("(10)")), "{props:?}");
        assert_eq!(of(0)[0], "[gograb] <apple> (11)", "{props:?}");
    }

    /// A pickup a free teammate stands nearer to is left to it in a joint
    /// construction: robot 0, beside apple 11, takes that one and leaves
    /// apple 10 (beside robot 1) to robot 1, instead of planning both.
    #[test]
    fn a_joint_construction_leaves_a_pickup_to_the_free_teammate_nearer_to_it() {
        let req = ReasonerRequest {
            id: 1,
            kind: RequestKind::Construct {
                robots: vec![RobotId(0), RobotId(1)],
            },
            state: std::sync::Arc::new(bedroom_pair((14.5, 4.0))),
            chains: vec![None, None],
            with_intention: true,
        };
        let (props, _) = plan_request(&req, DEFAULT_CHAIN_LEN);
        assert_eq!(
            props[0].action_texts()[0],
            "[gograb] <apple> (11)",
            "{props:?}"
        );
        assert!(
            props[0].action_texts().iter().all(|a| !a.contains("(10)")),
            "{props:?}"
        );
        assert_eq!(
            props[1].action_texts()[0],
            "[gograb] <apple> (10)",
            "{props:?}"
        );
    }

    /// The livingroom and kitchen searches, and robot 1's chain that does
    /// both, the livingroom first, robot 0 without one.
    fn searching_teammate() -> (Action, Action, Vec<Option<ActionChain>>) {
        use shared_types::catalog::RoomKind;
        let living = Action::Explore {
            room: RoomId(0),
            kind: RoomKind::Livingroom,
        };
        let kitchen = Action::Explore {
            room: RoomId(1),
            kind: RoomKind::Kitchen,
        };
        let theirs = ActionChain::new(
            "search",
            shared_types::SubGoal::default(),
            vec![living, Action::Replan, kitchen, Action::Replan],
            1,
        );
        (living, kitchen, vec![None, Some(theirs)])
    }

    /// A search step is left to a teammate whose route reaches it at least
    /// `LEAVE_MARGIN_M` sooner: robot 1's chain explores the livingroom
    /// (1.5 m away) and then the kitchen (6.5 m along its route). From the
    /// bedroom robot 0 reaches the livingroom far later, so robot 1 gets
    /// there first; the kitchen it reaches as soon (6.5 m) or sooner.
    #[test]
    fn a_search_step_a_teammate_reaches_sooner_is_left_to_it() {
        use crate::planner::testkit::Rep;
        let (living, kitchen, chains) = searching_teammate();
        let at = |x: f32| {
            let mut s =
                StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 2, 1, 0)).unwrap();
            s.apply_report(&Rep::new(0, 0, 2, x, 2.5).0).unwrap();
            s.apply_report(&Rep::new(1, 0, 0, 1.0, 2.5).0).unwrap();
            s
        };
        assert!(teammate_gets_there_first(
            &at(14.0),
            &chains,
            RobotId(0),
            &living
        ));
        assert!(!teammate_gets_there_first(
            &at(14.0),
            &chains,
            RobotId(0),
            &kitchen
        ));
        assert!(!teammate_gets_there_first(
            &at(9.0),
            &chains,
            RobotId(0),
            &kitchen
        ));
        // Without a chain to follow, robot 1 reaches nothing.
        assert!(!teammate_gets_there_first(
            &at(14.0),
            &[None, None],
            RobotId(0),
            &living
        ));
    }

    /// A search step whose place a teammate's plan reaches first is worse
    /// even when nothing is 2 m nearer (the walk would be wasted): robot 1's
    /// chain explores the livingroom 1.5 m from where it stands; robot 0,
    /// in the kitchen by the door (y = 4.5), would walk 3.7 m there, and the
    /// kitchen's centre (2.8 m, on robot 1's route only after 7.9 m) is
    /// offered instead. Without robot 1's chain the step stands.
    #[test]
    fn a_search_step_a_teammate_reaches_first_is_worse_and_names_another() {
        use crate::planner::testkit::Rep;
        let (living, kitchen, chains) = searching_teammate();
        let brief = testkit::with_doors(testkit::brief(SuiteKind::Transport, 2, 1, 0));
        let mut s = StateEstimate::from_brief(&brief).unwrap();
        s.apply_report(&Rep::new(0, 0, 1, 5.5, 4.5).0).unwrap();
        s.apply_report(&Rep::new(1, 0, 0, 1.0, 2.5).0).unwrap();
        let got = cheaper_step(&s, &chains, RobotId(0), &living, 10);
        let Some(Worse::Followed { step, mine, first }) = got else {
            panic!("robot 1 explores the livingroom first: {got:?}");
        };
        assert_eq!(step, kitchen);
        assert!(
            (mine - 3.7).abs() < 0.2 && (first - 1.5).abs() < 0.1,
            "{mine} {first}"
        );
        assert_eq!(
            cheaper_step(&s, &[None, None], RobotId(0), &living, 10),
            None
        );
        // A teammate that gets there less than LEAVE_MARGIN_M sooner leaves
        // the step alone: the gain would not pay for the call.
        s.apply_report(&Rep::new(1, 0, 0, 0.4, 0.6).0).unwrap();
        assert_eq!((s.robots[1].pose.x, s.robots[1].pose.y), (0.4, 0.6));
        let got = cheaper_step(&s, &chains, RobotId(0), &living, 10);
        assert_eq!(got, None, "robot 1 is barely nearer: {got:?}");
    }

    /// What the rules would do first is offered as a cheaper step only for
    /// the same purpose and a gain of at least `MIN_GAIN_M`.
    #[test]
    fn a_cheaper_step_needs_the_same_purpose_and_a_real_gain() {
        use crate::planner::testkit::{Rep, seen};
        let at = |p: (f32, f32)| {
            let mut s =
                StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 1, 2, 0)).unwrap();
            let apples = [
                seen(10, "apple", 2, 11.0, 1.0),
                seen(11, "apple", 2, 14.5, 4.5),
            ];
            s.apply_report(&Rep::new(0, 0, 2, p.0, p.1).sees(&apples).0)
                .unwrap();
            s
        };
        let far = cheaper_step(&at((10.5, 0.5)), &[None], RobotId(0), &apple(11), 10);
        let Some(Worse::Nearer {
            step: b,
            mine,
            theirs,
        }) = far
        else {
            panic!("apple 10 is 4.6 m nearer: {far:?}");
        };
        assert_eq!(b, apple(10));
        assert!(mine - theirs >= MIN_GAIN_M, "{mine} {theirs}");
        assert_eq!(
            cheaper_step(&at((12.6, 2.6)), &[None], RobotId(0), &apple(11), 10),
            None
        );
        // A search step is not compared with a pickup.
        let explore = Action::Explore {
            room: RoomId(0),
            kind: shared_types::catalog::RoomKind::Livingroom,
        };
        assert_eq!(
            cheaper_step(&at((10.5, 0.5)), &[None], RobotId(0), &explore, 10),
            None
        );
    }

    /// Holding one apple beside the bed, with the other in the bedroom's far
    /// corner (~3.3 m, then ~0.9 m back to the bed's nearest side): with
    /// time to spare the robot fetches it first; with 2 m of walking left
    /// before the horizon it delivers the one it holds.
    #[test]
    fn a_robot_delivers_what_it_holds_when_one_more_target_would_miss_the_horizon() {
        use crate::planner::testkit::{Rep, seen};
        let first = |tick: u64| {
            let mut s =
                StateEstimate::from_brief(&testkit::brief(SuiteKind::Transport, 1, 2, 0)).unwrap();
            let apples = [
                seen(10, "apple", 2, 10.6, 2.6),
                seen(11, "apple", 2, 14.5, 4.5),
            ];
            s.apply_report(&Rep::new(0, 0, 2, 10.5, 2.5).sees(&apples).0)
                .unwrap();
            s.apply_report(&Rep::new(0, tick, 2, 10.5, 2.5).held(Some(10), None).0)
                .unwrap();
            let (_, a) = plan_robot(&s, RobotId(0), &Claims::default(), DEFAULT_CHAIN_LEN);
            (a, deliver_first(&s, RobotId(0), &apple(11)))
        };
        let bed = Action::Transport {
            object: ObjectId(0),
            class: testkit::cls("bed"),
        };
        let (early, refine) = first(30);
        assert_eq!(early[..2], [apple(11), bed], "{early:?}");
        assert!(!refine);
        // 3000-frame horizon: 40 frames left, 2 m at 0.5 m/s.
        let (late, refine) = first(2960);
        assert_eq!(late[0], bed, "{late:?}");
        assert!(refine, "the validator asks for the same");
    }

    /// Holding one of two apples wanted, with a hand free and the kitchen
    /// unexplored (doors at the rooms' top corners, y = 4.5): from the
    /// livingroom the kitchen's centre (5.7 m) is nearer than the bed's
    /// side (8.8 m), so the robot looks there on its way; beside the bed,
    /// or with too little time for the way round (9.5 m left: 10.2 m via
    /// the kitchen against 8.8 m straight), it delivers first.
    #[test]
    fn a_robot_with_a_hand_free_explores_a_room_on_its_way_to_the_goal() {
        use crate::planner::testkit::{Rep, seen};
        let first = |at: (f32, f32), room: u8, tick: u64| {
            let brief = testkit::with_doors(testkit::brief(SuiteKind::Transport, 1, 2, 0));
            let mut s = StateEstimate::from_brief(&brief).unwrap();
            s.rooms[0].explored = true;
            s.rooms[2].explored = true;
            let held = [seen(10, "apple", room, at.0, at.1)];
            s.apply_report(&Rep::new(0, 0, room, at.0, at.1).sees(&held).0)
                .unwrap();
            s.apply_report(&Rep::new(0, tick, room, at.0, at.1).held(Some(10), None).0)
                .unwrap();
            plan_robot(&s, RobotId(0), &Claims::default(), DEFAULT_CHAIN_LEN).1
        };
        let kitchen = Action::Explore {
            room: RoomId(1),
            kind: shared_types::catalog::RoomKind::Kitchen,
        };
        let bed = Action::Transport {
            object: ObjectId(0),
            class: testkit::cls("bed"),
        };
        assert_eq!(first((2.5, 4.5), 0, 30), [kitchen, Action::Replan]);
        assert_eq!(first((14.5, 2.5), 2, 30)[0], bed);
        // 3000-frame horizon: 190 frames left, 9.5 m at 0.5 m/s.
        assert_eq!(first((2.5, 4.5), 0, 2810)[0], bed);
    }
}
