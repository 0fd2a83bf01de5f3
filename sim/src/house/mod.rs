//! The procedural house generator: floor plan (two layout families), walls
//! with door gaps, furniture by room type, containers and objects, robot
//! starts, all from a [`TaskSpec`] and its seed. Pure data:
//! [`crate::world::World`] builds the physics from it.
//!
//! Order of work (each step draws from the seeded RNG in this order, so a
//! seed always gives the same house): [`resolve`] checks the task,
//! [`rooms`] lays out rooms, doors and walls, [`furniture`] furnishes them,
//! [`layout`] checks reachability, [`objects`] scatters containers and
//! targets, [`starts`] picks robot starts; [`brief`] exports the map.

mod brief;
mod furniture;
mod layout;
mod objects;
mod resolve;
mod rooms;
pub mod site;
mod starts;

use crate::error::TaskError;
use crate::grid::{OccGrid, Rect};
use glam::{Vec2, Vec3};
use shared_types::catalog::{self, RoomKind};
use shared_types::task::{Suite, TaskSpec};
use shared_types::{ClassId, Relation};

pub use furniture::{furniture_for, room_holding};
pub use objects::CLOSED_START_CAPACITY;
pub(crate) use rooms::choose_rooms;

/// Wall height, metres (walls block sight and motion).
pub const WALL_HEIGHT_M: f32 = 2.4;
/// Most targets plus distractors in one task.
pub const MAX_TARGETS: usize = 60;
/// Most carry-containers in one task.
pub const MAX_CARRY: usize = 20;

/// What part an object plays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObjKind {
    /// Static furniture with a surface.
    Furniture,
    /// Static container with a door.
    Closed,
    /// Dynamic container a robot can carry.
    Carry,
    /// Dynamic target (or distractor).
    Target,
}

/// Where an object starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// Static: part of the building.
    Fixed,
    /// On the floor.
    Floor,
    /// On this furniture's top.
    On(u16),
    /// Inside this closed container.
    InClosed(u16),
}

/// One room of the plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Room {
    /// Kind of room.
    pub kind: RoomKind,
    /// Boundary rectangle (walls are centred on it).
    pub rect: Rect,
}

/// A door gap between two rooms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Door {
    /// The rooms it connects.
    pub rooms: [u8; 2],
    /// 0: the wall runs along x; 1: along y (the wire convention of `DoorInfo`).
    pub axis: u8,
    /// Centre of the gap.
    pub centre: Vec2,
}

/// One physical thing of the house.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectSpec {
    /// Object id (index in [`House::objects`]).
    pub id: u16,
    /// Catalogue class.
    pub class: ClassId,
    /// Role in the house.
    pub kind: ObjKind,
    /// Room it starts in.
    pub room: u8,
    /// Half extents in world axes (furniture against a side wall is turned).
    pub half: Vec3,
    /// Centre at the start.
    pub pos: Vec3,
    /// Where it starts.
    pub start: Start,
}

impl ObjectSpec {
    /// Planar footprint.
    pub fn footprint(&self) -> Rect {
        Rect::centred(self.pos.truncate(), self.half.truncate())
    }

    /// Height of the top surface.
    pub fn top(&self) -> f32 {
        self.pos.z + self.half.z
    }
}

/// One goal predicate resolved against the house.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Goal {
    /// On or inside.
    pub relation: Relation,
    /// Class of objects to place.
    pub class: ClassId,
    /// How many.
    pub count: u16,
    /// Object id of the location.
    pub location: u16,
}

/// A generated house with its task: everything the world needs to start.
#[derive(Clone, Debug)]
pub struct House {
    /// Task name.
    pub name: String,
    /// Suite.
    pub suite: Suite,
    /// Seed it was built from.
    pub seed: u64,
    /// Layout family (0: 2xN ring, 1: L-shaped chain).
    pub family: u8,
    /// Rooms in plan order.
    pub rooms: Vec<Room>,
    /// Door gaps.
    pub doors: Vec<Door>,
    /// Wall pieces (planar rectangles, `WALL_HEIGHT_M` tall).
    pub walls: Vec<Rect>,
    /// Every object; furniture and closed containers first (low ids).
    pub objects: Vec<ObjectSpec>,
    /// Goals.
    pub goals: Vec<Goal>,
    /// Robot start positions.
    pub robot_starts: Vec<Vec2>,
    /// Episode horizon, frames.
    pub horizon: u32,
    /// Outer bounds of the plan.
    pub bounds: Rect,
    /// Free space for a robot centre (static obstacles only).
    pub grid: OccGrid,
    /// The brief's `map_digest`: 0 for a generated house (the brief is the
    /// whole map), the site's occupancy-map digest for a site, whose agents
    /// must overlay that map.
    pub map_digest: u32,
}

impl House {
    /// Number of static objects (their ids are `0..statics()`).
    pub fn statics(&self) -> usize {
        self.objects
            .iter()
            .take_while(|o| matches!(o.kind, ObjKind::Furniture | ObjKind::Closed))
            .count()
    }

    /// The room whose rectangle contains `p` (shrunk by `inset`), if any.
    pub fn room_at(&self, p: Vec2, inset: f32) -> Option<u8> {
        self.rooms
            .iter()
            .position(|r| r.rect.inflate(-inset).contains(p))
            .map(|i| i as u8)
    }
}

/// Builds the house and task of a spec. Deterministic in the spec.
pub fn build(spec: &TaskSpec) -> Result<House, TaskError> {
    let res = resolve::resolve(spec)?;
    let mut rng = fastrand::Rng::with_seed(spec.house.seed ^ 0x05ee_d0f4_005e);
    let needed: Vec<RoomKind> = res.goals.iter().filter_map(|g| room_holding(g.3)).collect();
    let kinds = match &spec.house.rooms {
        Some(r) => r.clone(),
        None => choose_rooms(&mut rng, &needed),
    };
    for (i, g) in res.goals.iter().enumerate() {
        let present = kinds.iter().any(|k| furniture_for(*k).contains(&g.3));
        if !present {
            return Err(TaskError::MissingLocation {
                field: format!("goal[{i}].location"),
                name: g.3.to_string(),
            });
        }
    }
    let mut plan = (0..40)
        .find_map(|_attempt| layout::layout(&mut rng, &kinds, spec.house.family))
        .ok_or_else(|| resolve::out_of_range("house", "no layout fits these rooms"))?;
    let mut orng =
        fastrand::Rng::with_seed(spec.house.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0xab);
    objects::place_objects(&mut orng, &mut plan, spec, &res)?;
    let robot_starts = starts::robot_starts(&plan, spec.robots as usize)?;
    let goals = res
        .goals
        .iter()
        .map(|&(relation, class, count, loc)| {
            let location = plan
                .objects
                .iter()
                .find(|o| catalog::class_name(o.class) == loc)
                .map_or(0, |o| o.id);
            Goal {
                relation,
                class,
                count,
                location,
            }
        })
        .collect();
    Ok(House {
        name: spec.name.clone(),
        suite: spec.suite,
        seed: spec.house.seed,
        family: spec.house.family,
        rooms: plan.rooms,
        doors: plan.doors,
        walls: plan.walls,
        objects: plan.objects,
        goals,
        robot_starts,
        horizon: spec.horizon,
        bounds: plan.bounds,
        grid: plan.grid,
        map_digest: 0,
    })
}
