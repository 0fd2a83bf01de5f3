//! The unseen suite (`sim/suites/unseen/`): generated tasks broader than the
//! variety suite, written after every planner rule, so a planner is measured
//! on houses and goals nobody tuned on.
//!
//! Task `index` is a pure function of the index, with house seeds of its own
//! ([`UNSEEN_SEED_BASE`] + index; the built-in suites use 1000-1102 and
//! 2000-2041, variety 50 000-50 099, bench trials above 1 000 000):
//!
//! * family `index % 2`, team `2 + (index / 2) % 3` (2-4 robots; `elhplan
//!   bench` sets the team with `--robots`, `run --task FILE` takes the file's);
//! * blocks of six: `(index / 6) % 4` is 0 or 1 transport, 2 one of the ten
//!   built-in household goals (`household_task(k)`, k running over all ten),
//!   3 a household goal of its own at locations no built-in task uses;
//! * 4-8 rooms (the most and least `house::build` takes: `resolve` refuses
//!   other counts, see [`UNSEEN_ROOMS`]), filled uniformly (as variety), with
//!   the goal's room kind twice (a second bed, fridge or table that is not
//!   the goal), or from the sparsely furnished kinds only;
//! * transport: food, stuff or both (then to one location or two), 6-14
//!   targets, 0-5 carry-containers, 0-4 distractors, `inside-closed` 0, 0,
//!   0.25 or 0.5, a quarter with half the targets placed in rooms of one
//!   kind, to any surface with a budget of at least 10 or inside any closed
//!   container; household: 2-4 predicates of 1-2 units, 0-5 distractors of
//!   any target class, 0-5 carry-containers, `inside-closed` 0.25, 0.4 or 0.6.
//!
//! Every goal fits its location: see [`location_budget`].

use super::{HOUSEHOLD_HORIZON, TRANSPORT_HORIZON, classes_with, household_task, inside, on};
use crate::house::{self, CLOSED_START_CAPACITY};
use crate::skills::CLOSED_CAPACITY;
use shared_types::catalog::{self, RoomKind, role};
use shared_types::task::{
    GoalPredicateSpec, HouseSpec, PlacementSpec, RelationSpec, Suite, TaskSpec,
};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

/// Tasks in the unseen suite (`sim/suites/unseen/`).
pub const UNSEEN_TASKS: usize = 48;
/// Name of the unseen suite's directory and of the harness's `--suite unseen`.
pub const UNSEEN: &str = "unseen";
/// House seed of task 0; task `i` has `UNSEEN_SEED_BASE + i`, a seed no other
/// suite uses.
pub const UNSEEN_SEED_BASE: u64 = 90_000;
/// Room counts: all that `house::build` accepts (its check refuses a
/// `house.rooms` list outside 4-8, so 3 or 9-12 rooms, which the wire's
/// `MAX_ROOMS` would carry, cannot be generated without changing the house
/// generator itself).
pub const UNSEEN_ROOMS: RangeInclusive<usize> = 4..=8;
/// Team sizes (the task file's `robots`).
pub const UNSEEN_ROBOTS: RangeInclusive<u8> = 2..=4;
/// Targets of a transport task, before the location budget trims them.
pub const UNSEEN_TARGETS: RangeInclusive<u16> = 6..=14;
/// Carry-containers of a task, before the location budget trims them.
pub const UNSEEN_CARRY: RangeInclusive<usize> = 0..=5;

/// Salt of the task RNG (the house RNG is seeded by `house::build`).
const SALT: u64 = 0x05ee_4ed0_5eed;

/// Surfaces and the load each takes, in weight units (see [`weight`]): about
/// three quarters of what `World::put_on` fits when every unit is one of
/// the 0.1 m classes, measured on these footprints (bed 30+, dinner table
/// 28, sofa 21, desk 15, coffee table and kitchen counter 14, TV stand 10,
/// bookshelf 4), so mixed sizes and awkward first placements still fit.
const SURFACE_BUDGET: [(&str, u16); 8] = [
    ("bed", 21),
    ("dinnertable", 21),
    ("sofa", 15),
    ("desk", 11),
    ("coffeetable", 10),
    ("kitchencounter", 10),
    ("tvstand", 7),
    ("bookshelf", 3),
];

/// Locations the built-in suites use (transport: the bed; household: the
/// other four); this suite's own household goals use every other location.
const USUAL: [&str; 5] = ["bed", "coffeetable", "dishwasher", "dinnertable", "fridge"];

/// How much of a surface an object takes: 1 up to 0.1 m half size, 3 up to
/// 0.15 m (loaf of bread, plate, at 0.12 m fits 2-3 times less often than a
/// 0.1 m class on every surface but the bed), 4 above (baskets, tea tray).
pub fn weight(class: &str) -> u16 {
    let h = catalog::class_id(class)
        .and_then(catalog::class)
        .map_or(f32::MAX, |c| c.half_extents[0].max(c.half_extents[1]));
    if h <= 0.1 {
        1
    } else if h <= 0.15 {
        3
    } else {
        4
    }
}

/// What a goal location holds, so every goal the generator writes can be
/// met: a surface its [`SURFACE_BUDGET`] in weight units; a closed container
/// `CLOSED_CAPACITY` (12) objects, less `CLOSED_START_CAPACITY` (4) for a
/// household task, whose targets may start inside it (a transport task's
/// targets start outside the goal rooms, so its container starts empty).
/// Carry-containers count against every surface goal of their task, and a
/// household task's distractors too (they may start on it).
pub fn location_budget(location: &str, relation: RelationSpec, suite: Suite) -> u16 {
    match relation {
        RelationSpec::On => SURFACE_BUDGET
            .iter()
            .find(|(c, _)| *c == location)
            .map_or(0, |(_, b)| *b),
        RelationSpec::Inside => match suite {
            Suite::Transport => CLOSED_CAPACITY as u16,
            Suite::Household => (CLOSED_CAPACITY - CLOSED_START_CAPACITY) as u16,
        },
    }
}

/// The load `class` puts on a location of this relation.
fn load(class: &str, relation: RelationSpec) -> u16 {
    match relation {
        RelationSpec::On => weight(class),
        RelationSpec::Inside => 1,
    }
}

/// Every goal location the catalogue allows: the surfaces (`on`) and the
/// closed containers (`inside`).
fn locations() -> Vec<(RelationSpec, &'static str)> {
    let mut v: Vec<(RelationSpec, &'static str)> = classes_with(role::FURNITURE)
        .into_iter()
        .map(|c| (RelationSpec::On, c))
        .collect();
    v.extend(
        classes_with(role::CLOSED)
            .into_iter()
            .map(|c| (RelationSpec::Inside, c)),
    );
    v
}

/// Movable classes a goal or distractor may use: every target role, no
/// carry-container (a plate distractor would be a second kind of plate).
fn target_classes() -> Vec<&'static str> {
    catalog::CLASSES
        .iter()
        .filter(|c| c.roles & (role::FOOD | role::STUFF | role::HOUSEHOLD) != 0)
        .filter(|c| !c.has(role::CARRY))
        .map(|c| c.name)
        .collect()
}

/// Room kinds with little furniture: a sparse house keeps targets on floors.
const SPARSE: [RoomKind; 3] = [RoomKind::Bathroom, RoomKind::Office, RoomKind::Diningroom];

/// Room kinds for an unseen house: `needed` first; in mode 1 the first
/// needed kind once more; then uniform kinds (mode 0 and 1) or sparse ones
/// (mode 2) up to `n`; shuffled.
fn unseen_rooms(rng: &mut fastrand::Rng, needed: &[RoomKind]) -> Vec<RoomKind> {
    let n = rng.usize(UNSEEN_ROOMS);
    let mode = rng.usize(..3);
    let mut rooms: Vec<RoomKind> = Vec::new();
    for k in needed {
        if !rooms.contains(k) {
            rooms.push(*k);
        }
    }
    if mode == 1
        && let Some(&k) = rooms.first()
    {
        rooms.push(k);
    }
    while rooms.len() < n {
        rooms.push(match mode {
            2 => SPARSE[rng.usize(..SPARSE.len())],
            _ => RoomKind::ALL[rng.usize(..RoomKind::ALL.len())],
        });
    }
    rng.shuffle(&mut rooms);
    rooms
}

/// One goal location with what it still takes.
struct Slot {
    relation: RelationSpec,
    location: &'static str,
    left: u16,
}

impl Slot {
    fn new(relation: RelationSpec, location: &'static str, suite: Suite) -> Slot {
        Slot {
            relation,
            location,
            left: location_budget(location, relation, suite),
        }
    }

    fn fits(&self, class: &str, count: u16) -> bool {
        load(class, self.relation) * count <= self.left
    }

    /// Spends the load of `count` of `class` (the shape test checks that no
    /// task's load exceeds its budget, so saturation never hides one).
    fn take(&mut self, class: &str, count: u16) {
        self.left = self.left.saturating_sub(load(class, self.relation) * count);
    }

    /// Spends room for an object that may start on this location
    /// (carry-containers, household distractors): surfaces only.
    fn take_clutter(&mut self, class: &str) {
        if self.relation == RelationSpec::On {
            self.left = self.left.saturating_sub(weight(class));
        }
    }
}

/// `n` units drawn from `pool` into `slot`, grouped into one predicate per
/// class; a unit whose class no longer fits is drawn again from the classes
/// that still do, and the draw stops when none does.
fn spread(
    rng: &mut fastrand::Rng,
    pool: &[&str],
    n: u16,
    slot: &mut Slot,
) -> Vec<GoalPredicateSpec> {
    let mut counts = vec![0u16; pool.len()];
    for _ in 0..n {
        let mut i = rng.usize(..pool.len());
        if !slot.fits(pool[i], 1) {
            let fit: Vec<usize> = (0..pool.len()).filter(|&j| slot.fits(pool[j], 1)).collect();
            if fit.is_empty() {
                break;
            }
            i = fit[rng.usize(..fit.len())];
        }
        slot.take(pool[i], 1);
        counts[i] += 1;
    }
    pool.iter()
        .zip(&counts)
        .filter(|(_, n)| **n > 0)
        .map(|(c, n)| predicate(slot, c, *n))
        .collect()
}

fn predicate(slot: &Slot, class: &str, count: u16) -> GoalPredicateSpec {
    match slot.relation {
        RelationSpec::On => on(class, count, slot.location),
        RelationSpec::Inside => inside(class, count, slot.location),
    }
}

/// Takes up to `max` of `pool` (shuffled) that every slot can still take.
fn clutter(
    rng: &mut fastrand::Rng,
    mut pool: Vec<&'static str>,
    max: usize,
    slots: &mut [Slot],
) -> Vec<String> {
    rng.shuffle(&mut pool);
    let mut out = Vec::new();
    for c in pool {
        if out.len() == max {
            break;
        }
        let ok = slots
            .iter()
            .all(|s| s.relation == RelationSpec::Inside || weight(c) <= s.left);
        if ok {
            for s in slots.iter_mut() {
                s.take_clutter(c);
            }
            out.push(c.to_string());
        }
    }
    out
}

fn relation_word(r: RelationSpec) -> &'static str {
    match r {
        RelationSpec::On => "on",
        RelationSpec::Inside => "in",
    }
}

/// Distinct room kinds holding the slots' locations, in slot order.
fn needed_rooms(slots: &[Slot]) -> Vec<RoomKind> {
    let mut v = Vec::new();
    for s in slots {
        if let Some(k) = house::room_holding(s.location)
            && !v.contains(&k)
        {
            v.push(k);
        }
    }
    v
}

/// Task `index` of the unseen suite, a pure function of the index (the
/// module documentation lists the settings).
pub fn unseen_task(index: usize) -> TaskSpec {
    let family = (index % 2) as u8;
    let robots = UNSEEN_ROBOTS.start() + ((index / 2) % 3) as u8;
    let seed = UNSEEN_SEED_BASE + index as u64;
    let mut rng = fastrand::Rng::with_seed(seed ^ SALT);
    let mut spec = match (index / 6) % 4 {
        0 | 1 => transport(&mut rng),
        2 => builtin_household(&mut rng, (index / 24) * 6 + index % 6),
        _ => own_household(&mut rng),
    };
    let rooms = spec.house.rooms.as_ref().map_or(0, Vec::len);
    spec.name = format!(
        "unseen-{index:02}-f{family}-r{rooms}-n{robots}-{}",
        spec.name
    );
    spec.house.seed = seed;
    spec.house.family = family;
    spec.robots = robots;
    spec
}

/// A transport task (targets start outside the goal rooms), to one or two
/// locations; its name part, house rooms and all but seed, family and team.
fn transport(rng: &mut fastrand::Rng) -> TaskSpec {
    let places: Vec<(RelationSpec, &'static str)> = locations()
        .into_iter()
        .filter(|(r, c)| location_budget(c, *r, Suite::Transport) >= 10)
        .collect();
    let pick = |rng: &mut fastrand::Rng| {
        let (r, c) = places[rng.usize(..places.len())];
        Slot::new(r, c, Suite::Transport)
    };
    let food = classes_with(role::FOOD);
    let stuff = classes_with(role::STUFF);
    let mix = rng.usize(..3);
    let n = rng.u16(UNSEEN_TARGETS);
    let mut slots = vec![pick(rng)];
    let mut goal = Vec::new();
    let what = match mix {
        0 => {
            goal = spread(rng, &food, n, &mut slots[0]);
            "food"
        }
        1 => {
            goal = spread(rng, &stuff, n, &mut slots[0]);
            "stuff"
        }
        _ => {
            let f = rng.u16(2..=n - 2);
            goal.extend(spread(rng, &food, f, &mut slots[0]));
            // Half the mixed tasks send the stuff elsewhere (a second draw of
            // the same location shares its budget).
            if rng.bool() {
                let second = pick(rng);
                if second.location != slots[0].location {
                    slots.push(second);
                }
            }
            let last = slots.len() - 1;
            goal.extend(spread(rng, &stuff, n - f, &mut slots[last]));
            "mixed"
        }
    };
    let goal_classes: Vec<String> = goal.iter().map(|g| g.class.clone()).collect();
    let mut carry = classes_with(role::CARRY);
    let n_carry = rng.usize(UNSEEN_CARRY);
    // Transport distractors start outside the goal rooms: no load.
    let pool: Vec<&'static str> = target_classes()
        .into_iter()
        .filter(|c| !goal_classes.iter().any(|g| g == c))
        .collect();
    let n_distract = rng.usize(0..=4);
    let distractors = clutter(rng, pool, n_distract, &mut []);
    rng.shuffle(&mut carry);
    let carry_containers = clutter(rng, carry, n_carry, &mut slots);
    let inside_closed = [0.0, 0.0, 0.25, 0.5][rng.usize(..4)];
    let rooms = unseen_rooms(rng, &needed_rooms(&slots));
    let placement = if rng.usize(..4) == 0 {
        let goal_kinds = needed_rooms(&slots);
        let others: Vec<RoomKind> = RoomKind::ALL
            .into_iter()
            .filter(|k| rooms.contains(k) && !goal_kinds.contains(k))
            .collect();
        let units: u16 = goal.iter().map(|g| g.count).sum();
        (!others.is_empty()).then(|| {
            vec![PlacementSpec {
                room: others[rng.usize(..others.len())],
                targets: units / 2,
                containers: 0,
            }]
        })
    } else {
        None
    };
    let at: Vec<String> = slots
        .iter()
        .map(|s| format!("{}-{}", relation_word(s.relation), s.location))
        .collect();
    TaskSpec {
        name: format!(
            "{what}-{}{}",
            at.join("-"),
            if placement.is_some() {
                "-clustered"
            } else {
                ""
            }
        ),
        suite: Suite::Transport,
        house: HouseSpec {
            seed: 0,
            rooms: Some(rooms),
            family: 0,
        },
        goal,
        distractors,
        carry_containers,
        placement,
        inside_closed,
        robots: 0,
        horizon: TRANSPORT_HORIZON,
    }
}

/// A built-in household goal (`household_task(k % 10)`) in an unseen house,
/// with its own clutter and closed-container fraction.
fn builtin_household(rng: &mut fastrand::Rng, k: usize) -> TaskSpec {
    let base = household_task(k % 10);
    let mut slots: Vec<Slot> = Vec::new();
    for g in &base.goal {
        if !slots.iter().any(|s| s.location == g.location) {
            let loc = locations()
                .into_iter()
                .find(|(_, c)| *c == g.location)
                .map_or("", |(_, c)| c);
            slots.push(Slot::new(g.relation, loc, Suite::Household));
        }
        if let Some(s) = slots.iter_mut().find(|s| s.location == g.location) {
            s.take(&g.class, g.count);
        }
    }
    let title = base
        .name
        .splitn(3, '-')
        .nth(2)
        .unwrap_or("household")
        .to_string();
    household_rest(rng, title, base.goal, slots)
}

/// A household goal of its own: 1-2 locations none of the built-in suites
/// use, 2-4 predicates of 1-2 units each (fewer where the budget ends).
fn own_household(rng: &mut fastrand::Rng) -> TaskSpec {
    let places: Vec<(RelationSpec, &'static str)> = locations()
        .into_iter()
        .filter(|(_, c)| !USUAL.contains(c))
        .collect();
    let mut slots = Vec::new();
    let n_loc = 1 + rng.usize(..2);
    while slots.len() < n_loc {
        let (r, c) = places[rng.usize(..places.len())];
        if slots.iter().all(|s: &Slot| s.location != c) {
            slots.push(Slot::new(r, c, Suite::Household));
        }
    }
    let mut pool = classes_with(role::HOUSEHOLD);
    rng.shuffle(&mut pool);
    let n_pred = rng.usize(2..=4);
    let mut goal = Vec::new();
    for class in pool {
        if goal.len() == n_pred {
            break;
        }
        let si = rng.usize(..slots.len());
        let count = rng.u16(1..=2);
        let slot = &mut slots[si];
        let count = if slot.fits(class, count) { count } else { 1 };
        if slot.fits(class, count) {
            slot.take(class, count);
            goal.push(predicate(slot, class, count));
        }
    }
    // A slot no predicate went to is dropped (its room is not needed).
    slots.retain(|s| goal.iter().any(|g| g.location == s.location));
    let at: Vec<String> = slots
        .iter()
        .map(|s| format!("{}-{}", relation_word(s.relation), s.location))
        .collect();
    let title = format!("tidy-{}", at.join("-"));
    household_rest(rng, title, goal, slots)
}

/// Distractors, carry-containers, closed fraction and rooms of a household
/// task whose goal and slots are drawn.
fn household_rest(
    rng: &mut fastrand::Rng,
    title: String,
    goal: Vec<GoalPredicateSpec>,
    mut slots: Vec<Slot>,
) -> TaskSpec {
    let goal_classes: Vec<&str> = goal.iter().map(|g| g.class.as_str()).collect();
    let pool: Vec<&'static str> = target_classes()
        .into_iter()
        .filter(|c| !goal_classes.contains(c))
        .collect();
    let n_distract = rng.usize(0..=5);
    let distractors = clutter(rng, pool, n_distract, &mut slots);
    let carry: Vec<&'static str> = classes_with(role::CARRY)
        .into_iter()
        .filter(|c| !goal_classes.contains(c))
        .collect();
    let n_carry = rng.usize(UNSEEN_CARRY);
    let carry_containers = clutter(rng, carry, n_carry, &mut slots);
    let inside_closed = [0.25, 0.4, 0.6][rng.usize(..3)];
    let rooms = unseen_rooms(rng, &needed_rooms(&slots));
    TaskSpec {
        name: title,
        suite: Suite::Household,
        house: HouseSpec {
            seed: 0,
            rooms: Some(rooms),
            family: 0,
        },
        goal,
        distractors,
        carry_containers,
        placement: None,
        inside_closed,
        robots: 0,
        horizon: HOUSEHOLD_HORIZON,
    }
}

/// The unseen suite: [`UNSEEN_TASKS`] tasks from [`unseen_task`]; the
/// committed files under `sim/suites/unseen/` are exactly this (a test checks).
pub fn unseen_tasks() -> Vec<TaskSpec> {
    (0..UNSEEN_TASKS).map(unseen_task).collect()
}

/// Where the unseen suite's committed files live in this source tree.
pub fn unseen_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("suites")
        .join(UNSEEN)
}
