//! The two task suites, generated deterministically from seeds and
//! committed as JSON task files under `sim/suites/<suite>/` (with the
//! generated variety and [`unseen`] suites), plus loading and checking of
//! (hand-written) task files.

use crate::error::{SimError, TaskError};
use crate::house;
use shared_types::catalog::{self, RoomKind, role};
use shared_types::task::{GoalPredicateSpec, HouseSpec, RelationSpec, Suite, TaskSpec};
use std::path::{Path, PathBuf};

pub mod unseen;
pub use unseen::{UNSEEN, UNSEEN_TASKS, unseen_dir, unseen_task, unseen_tasks};

/// Horizon of transport tasks, frames (120 s at `FRAME_DT_S`). Kept as it
/// was set (not refitted to any planner since): chosen with
/// `ROBOT_SPEED_MPS` = 0.5 so that the then 2-robot heuristic team reached a
/// mean TR of about 0.85 and left most tasks unfinished (the paper's planners
/// reach 55-88 %), i.e. a budget in which the task cannot be finished by
/// walking alone; 3000 let that heuristic finish every task by ~2300.
pub const TRANSPORT_HORIZON: u32 = 1200;
/// Horizon of household tasks, frames (the heuristic team finishes 9 of 10
/// at 0.5 m/s, mean SS ~950).
pub const HOUSEHOLD_HORIZON: u32 = 1500;
/// Targets per transport task.
pub const TRANSPORT_TARGETS: u16 = 10;
/// Default team size of the suites.
pub const SUITE_ROBOTS: u8 = 2;

/// Where a suite's committed files live in this source tree.
pub fn suite_dir(suite: Suite) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("suites")
        .join(suite.name())
}

fn classes_with(mask: u8) -> Vec<&'static str> {
    catalog::CLASSES
        .iter()
        .filter(|c| c.has(mask))
        .map(|c| c.name)
        .collect()
}

fn on(class: &str, count: u16, location: &str) -> GoalPredicateSpec {
    GoalPredicateSpec {
        relation: RelationSpec::On,
        class: class.into(),
        count,
        location: location.into(),
    }
}

fn inside(class: &str, count: u16, location: &str) -> GoalPredicateSpec {
    GoalPredicateSpec {
        relation: RelationSpec::Inside,
        ..on(class, count, location)
    }
}

/// A transport goal: `n` targets drawn from the food or the stuff classes,
/// all to the bed. Draws `n` numbers from `rng`, in this order, so every
/// suite built on it keeps its houses for its seeds.
fn targets_to_bed(rng: &mut fastrand::Rng, stuff: bool, n: u16) -> Vec<GoalPredicateSpec> {
    let pool = classes_with(if stuff { role::STUFF } else { role::FOOD });
    let mut counts = vec![0u16; pool.len()];
    for _ in 0..n {
        counts[rng.usize(..pool.len())] += 1;
    }
    pool.iter()
        .zip(&counts)
        .filter(|(_, n)| **n > 0)
        .map(|(c, n)| on(c, *n, "bed"))
        .collect()
}

fn transport_task(index: usize) -> TaskSpec {
    // index bits: family (2) x layout seed (3) x containers (2) x targets (2)
    let stuff = index % 2 == 1;
    let rare = (index / 2) % 2 == 1;
    let layout = (index / 4) % 3;
    let family = (index / 12) as u8;
    let seed = 1000 + family as u64 * 100 + layout as u64;
    let mut rng = fastrand::Rng::with_seed(seed);
    let rooms = house::choose_rooms(&mut rng, &[RoomKind::Bedroom]);
    let mut trng = fastrand::Rng::with_seed(seed * 7 + stuff as u64);
    let goal = targets_to_bed(&mut trng, stuff, TRANSPORT_TARGETS);
    let mut carry = classes_with(role::CARRY);
    trng.shuffle(&mut carry);
    let n_carry = if rare { 2 } else { 5 };
    TaskSpec {
        name: format!(
            "transport-{index:02}-f{family}-s{layout}-{}-{}",
            if rare { "rare" } else { "enough" },
            if stuff { "stuff" } else { "food" }
        ),
        suite: Suite::Transport,
        house: HouseSpec {
            seed,
            rooms: Some(rooms),
            family,
        },
        goal,
        distractors: Vec::new(),
        carry_containers: carry.into_iter().take(n_carry).map(String::from).collect(),
        placement: None,
        inside_closed: 0.0,
        robots: SUITE_ROBOTS,
        horizon: TRANSPORT_HORIZON,
    }
}

fn household_task(index: usize) -> TaskSpec {
    let kind = index / 2;
    let variant = index % 2;
    let (title, goal): (&str, Vec<GoalPredicateSpec>) = match (kind, variant) {
        (0, 0) => (
            "afternoon-tea",
            vec![
                on("cupcake", 1, "coffeetable"),
                on("pudding", 1, "coffeetable"),
                on("coffeepot", 1, "coffeetable"),
                on("juice", 1, "coffeetable"),
            ],
        ),
        (0, _) => (
            "afternoon-tea",
            vec![
                on("cupcake", 2, "coffeetable"),
                on("poundcake", 1, "coffeetable"),
                on("coffeepot", 1, "coffeetable"),
            ],
        ),
        (1, 0) => (
            "wash-dishes",
            vec![
                inside("plate", 2, "dishwasher"),
                inside("cutleryfork", 2, "dishwasher"),
                inside("coffeepot", 1, "dishwasher"),
            ],
        ),
        (1, _) => (
            "wash-dishes",
            vec![
                inside("plate", 2, "dishwasher"),
                inside("cutleryfork", 1, "dishwasher"),
                inside("coffeepot", 1, "dishwasher"),
            ],
        ),
        (2, 0) => (
            "prepare-meal",
            vec![
                on("pancake", 1, "dinnertable"),
                on("poundcake", 1, "dinnertable"),
                on("apple", 1, "dinnertable"),
                on("juice", 1, "dinnertable"),
            ],
        ),
        (2, _) => (
            "prepare-meal",
            vec![
                on("pancake", 2, "dinnertable"),
                on("pudding", 1, "dinnertable"),
                on("wine", 1, "dinnertable"),
            ],
        ),
        (3, 0) => (
            "put-groceries",
            vec![
                inside("apple", 2, "fridge"),
                inside("juice", 1, "fridge"),
                inside("wine", 1, "fridge"),
                inside("pudding", 1, "fridge"),
            ],
        ),
        (3, _) => (
            "put-groceries",
            vec![
                inside("apple", 1, "fridge"),
                inside("juice", 1, "fridge"),
                inside("pudding", 1, "fridge"),
                inside("cupcake", 1, "fridge"),
            ],
        ),
        (_, 0) => (
            "setup-dinner-table",
            vec![
                on("plate", 2, "dinnertable"),
                on("cutleryfork", 2, "dinnertable"),
                on("wine", 1, "dinnertable"),
            ],
        ),
        _ => (
            "setup-dinner-table",
            vec![
                on("plate", 1, "dinnertable"),
                on("cutleryfork", 2, "dinnertable"),
                on("juice", 1, "dinnertable"),
                on("wine", 1, "dinnertable"),
            ],
        ),
    };
    let seed = 2000 + kind as u64 * 10 + variant as u64;
    let mut rng = fastrand::Rng::with_seed(seed);
    let needed: Vec<RoomKind> = goal
        .iter()
        .filter_map(|g| house::room_holding(&g.location))
        .chain([RoomKind::Kitchen, RoomKind::Diningroom])
        .collect();
    let rooms = house::choose_rooms(&mut rng, &needed);
    let mut pool: Vec<&str> = classes_with(role::HOUSEHOLD)
        .into_iter()
        .filter(|c| !goal.iter().any(|g| g.class == *c))
        .collect();
    rng.shuffle(&mut pool);
    TaskSpec {
        name: format!("household-{index:02}-{title}"),
        suite: Suite::Household,
        house: HouseSpec {
            seed,
            rooms: Some(rooms),
            family: variant as u8,
        },
        goal,
        distractors: pool.into_iter().take(3).map(String::from).collect(),
        carry_containers: vec!["wicker_basket".into(), "tea_tray".into()],
        placement: None,
        inside_closed: 0.4,
        robots: SUITE_ROBOTS,
        horizon: HOUSEHOLD_HORIZON,
    }
}

/// Tasks in the variety suite (`sim/suites/variety/`).
pub const VARIETY_TASKS: usize = 100;
/// Name of the variety suite's directory and of the harness's `--suite variety`.
pub const VARIETY: &str = "variety";

/// Room kinds for a variety house: `needed` first, then random kinds up to
/// 4-8 rooms, shuffled (`choose_rooms` stays as it is for the built-in
/// suites, whose houses are frozen; it draws 5-8).
fn variety_rooms(rng: &mut fastrand::Rng, needed: &[RoomKind]) -> Vec<RoomKind> {
    let n = rng.usize(4..=8);
    let mut rooms: Vec<RoomKind> = Vec::new();
    for k in needed {
        if !rooms.contains(k) {
            rooms.push(*k);
        }
    }
    while rooms.len() < n {
        rooms.push(RoomKind::ALL[rng.usize(..RoomKind::ALL.len())]);
    }
    rng.shuffle(&mut rooms);
    rooms
}

/// Task `index` of the variety suite, a pure function of the index: the
/// family alternates (even 0, odd 1); three of every four pairs are transport
/// tasks (food or stuff, 8-12 targets, 2 or 5 carry-containers), the fourth a
/// household task of one of the five types; 4-8 rooms; house seeds of their
/// own (50 000 + index), none shared with the built-in suites.
pub fn variety_task(index: usize) -> TaskSpec {
    let family = (index % 2) as u8;
    let seed = 50_000 + index as u64;
    let mut rng = fastrand::Rng::with_seed(seed ^ 0x5eed_7a51);
    let household = (index / 2) % 4 == 3;
    if household {
        let mut t = household_task(rng.usize(..10));
        let needed: Vec<RoomKind> = t
            .goal
            .iter()
            .filter_map(|g| house::room_holding(&g.location))
            .chain([RoomKind::Kitchen, RoomKind::Diningroom])
            .collect();
        let rooms = variety_rooms(&mut rng, &needed);
        let title = t
            .name
            .splitn(3, '-')
            .nth(2)
            .unwrap_or("household")
            .to_string();
        t.name = format!("variety-{index:03}-f{family}-r{}-{title}", rooms.len());
        t.house = HouseSpec {
            seed,
            rooms: Some(rooms),
            family,
        };
        return t;
    }
    let stuff = rng.bool();
    let rare = rng.bool();
    let rooms = variety_rooms(&mut rng, &[RoomKind::Bedroom]);
    let targets = rng.u16(8..=12);
    let goal = targets_to_bed(&mut rng, stuff, targets);
    let mut carry = classes_with(role::CARRY);
    rng.shuffle(&mut carry);
    let n_carry = if rare { 2 } else { 5 };
    TaskSpec {
        name: format!(
            "variety-{index:03}-f{family}-r{}-{}-{}",
            rooms.len(),
            if rare { "rare" } else { "enough" },
            if stuff { "stuff" } else { "food" }
        ),
        suite: Suite::Transport,
        house: HouseSpec {
            seed,
            rooms: Some(rooms),
            family,
        },
        goal,
        distractors: Vec::new(),
        carry_containers: carry.into_iter().take(n_carry).map(String::from).collect(),
        placement: None,
        inside_closed: 0.0,
        robots: SUITE_ROBOTS,
        horizon: TRANSPORT_HORIZON,
    }
}

/// The variety suite: [`VARIETY_TASKS`] tasks from [`variety_task`]; the
/// committed files under `sim/suites/variety/` are exactly this (a test checks).
pub fn variety_tasks() -> Vec<TaskSpec> {
    (0..VARIETY_TASKS).map(variety_task).collect()
}

/// Where the variety suite's committed files live in this source tree.
pub fn variety_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("suites")
        .join(VARIETY)
}

/// Every task of a suite, generated from fixed seeds: the committed files
/// under [`suite_dir`] are exactly this (a test checks it).
pub fn suite_tasks(suite: Suite) -> Vec<TaskSpec> {
    match suite {
        Suite::Transport => (0..24).map(transport_task).collect(),
        Suite::Household => (0..10).map(household_task).collect(),
    }
}

/// The canonical JSON text of a task file.
pub fn task_json(spec: &TaskSpec) -> String {
    // Serialising a plain struct of strings and numbers cannot fail.
    serde_json::to_string_pretty(spec).unwrap_or_default() + "\n"
}

/// File name of a task inside its suite directory.
pub fn task_file_name(spec: &TaskSpec) -> String {
    format!("{}.json", spec.name)
}

/// Writes every suite's task files under `dir/<suite>/` (and the variety
/// and unseen suites' under `dir/variety/` and `dir/unseen/`), returning
/// the paths.
pub fn write_suites(dir: &Path) -> Result<Vec<PathBuf>, SimError> {
    let mut out = Vec::new();
    let suites = [
        (Suite::Transport.name(), suite_tasks(Suite::Transport)),
        (Suite::Household.name(), suite_tasks(Suite::Household)),
        (VARIETY, variety_tasks()),
        (UNSEEN, unseen_tasks()),
    ];
    for (name, tasks) in suites {
        let sdir = dir.join(name);
        std::fs::create_dir_all(&sdir).map_err(|source| SimError::Io {
            path: sdir.display().to_string(),
            source,
        })?;
        for spec in tasks {
            let path = sdir.join(task_file_name(&spec));
            std::fs::write(&path, task_json(&spec)).map_err(|source| SimError::Io {
                path: path.display().to_string(),
                source,
            })?;
            out.push(path);
        }
    }
    Ok(out)
}

/// Parses and checks a task from JSON text; `origin` names it in errors.
/// Unknown room types and classes are reported with the field path.
pub fn parse_task(text: &str, origin: &str) -> Result<TaskSpec, TaskError> {
    let json_err = |source| TaskError::Json {
        path: origin.to_string(),
        source,
    };
    let value: serde_json::Value = serde_json::from_str(text).map_err(json_err)?;
    check_room_names(&value)?;
    let spec = typed(value, origin)?;
    // Building the house checks every class, role, count and capacity.
    house::build(&spec)?;
    Ok(spec)
}

fn check_room_names(value: &serde_json::Value) -> Result<(), TaskError> {
    let unknown = |field: String, v: &serde_json::Value| -> Result<(), TaskError> {
        match v.as_str() {
            Some(s) if serde_json::from_value::<RoomKind>(v.clone()).is_ok() => {
                let _ = s;
                Ok(())
            }
            _ => Err(TaskError::UnknownRoom {
                field,
                name: v.as_str().map_or_else(|| v.to_string(), String::from),
            }),
        }
    };
    if let Some(rooms) = value.pointer("/house/rooms").and_then(|r| r.as_array()) {
        for (i, r) in rooms.iter().enumerate() {
            unknown(format!("house.rooms[{i}]"), r)?;
        }
    }
    if let Some(places) = value.get("placement").and_then(|p| p.as_array()) {
        for (i, p) in places.iter().enumerate() {
            if let Some(r) = p.get("room") {
                unknown(format!("placement[{i}].room"), r)?;
            }
        }
    }
    Ok(())
}

/// Where a task comes from: a file or an entry of a built-in suite.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TaskSource<'a> {
    /// A task file (JSON).
    File(&'a Path),
    /// Task `index` of a built-in suite.
    Suite(Suite, usize),
    /// A site (`elhplan-site`): a real building and its goals.
    Site(&'a Path),
}

/// A site's horizon when none is given: TDW-MAT's 3 000 frames.
pub const DEFAULT_SITE_HORIZON: u32 = 3000;

/// Command-line overrides of a task's own values (`None` keeps the task's).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TaskOverrides {
    /// Team size (`--robots`).
    pub robots: Option<u8>,
    /// House seed (`--seed`).
    pub seed: Option<u64>,
    /// Horizon in frames (`--horizon`).
    pub horizon: Option<u32>,
}

/// The one validator of a task as a run will use it: loads the file or the
/// suite entry, applies the overrides, and builds the house (which checks
/// every field). The simulator and the launcher both call it, so a launcher
/// refuses before starting anything exactly what the sim would refuse.
pub fn prepare_task(
    source: &TaskSource<'_>,
    overrides: TaskOverrides,
) -> Result<(TaskSpec, house::House), TaskError> {
    let mut spec = match source {
        TaskSource::Site(path) => {
            let site = elhplan_site::check(path).map_err(|e| TaskError::Flag {
                flag: "--site",
                reason: e.to_string(),
            })?;
            let horizon = overrides.horizon.unwrap_or(DEFAULT_SITE_HORIZON);
            return house::site::house_of_site(&site, overrides.robots, horizon);
        }
        TaskSource::File(path) => read_task(path)?,
        TaskSource::Suite(suite, index) => {
            let tasks = suite_tasks(*suite);
            let n = tasks.len();
            tasks
                .into_iter()
                .nth(*index)
                .ok_or_else(|| TaskError::Flag {
                    flag: "--index",
                    reason: format!(
                        "{index} is out of range: suite {} has {n} tasks (0-{})",
                        suite.name(),
                        n.saturating_sub(1)
                    ),
                })?
        }
    };
    if let Some(r) = overrides.robots {
        if r == 0 || r as usize > shared_types::MAX_ROBOTS {
            return Err(TaskError::Flag {
                flag: "--robots",
                reason: format!("{r} robots; a team has 1-{}", shared_types::MAX_ROBOTS),
            });
        }
        spec.robots = r;
    }
    if let Some(s) = overrides.seed {
        spec.house.seed = s;
    }
    if let Some(h) = overrides.horizon {
        spec.horizon = h;
    }
    let built = house::build(&spec)?;
    Ok((spec, built))
}

/// Parses a realtime speed-up factor (`--speedup`): finite and above 0.
pub fn parse_speedup(s: &str) -> Result<f32, String> {
    let v: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !v.is_finite() || v <= 0.0 {
        return Err(format!(
            "`{s}`: must be a finite factor above 0 (e.g. 0.25, 1, 4)"
        ));
    }
    Ok(v)
}

fn read_task(path: &Path) -> Result<TaskSpec, TaskError> {
    let text = std::fs::read_to_string(path).map_err(|source| TaskError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let origin = path.display().to_string();
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|source| TaskError::Json {
            path: origin.clone(),
            source,
        })?;
    check_room_names(&value)?;
    typed(value, &origin)
}

/// The task spec in `value`, a bad value's error naming its field.
fn typed(value: serde_json::Value, origin: &str) -> Result<TaskSpec, TaskError> {
    serde_path_to_error::deserialize(value).map_err(|e| TaskError::Field {
        path: origin.to_string(),
        field: e.path().to_string(),
        source: e.into_inner(),
    })
}

/// Reads and checks a task file.
pub fn load_task(path: &Path) -> Result<TaskSpec, TaskError> {
    let text = std::fs::read_to_string(path).map_err(|source| TaskError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_task(&text, &path.display().to_string())
}
