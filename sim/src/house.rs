//! The procedural house generator: floor plan (two layout families), walls
//! with door gaps, furniture by room type, containers and objects, all from
//! a [`TaskSpec`] and its seed. Pure data: [`crate::world::World`] builds
//! the physics from it.

use crate::error::TaskError;
use crate::grid::{OccGrid, Rect};
use glam::{Vec2, Vec3};
use shared_types::catalog::{self, ClassInfo, RoomKind, role};
use shared_types::physical::{DOOR_WIDTH_M, REACH_M, ROBOT_RADIUS_M, WALL_THICKNESS_M};
use shared_types::task::{RelationSpec, Suite, TaskSpec};
use shared_types::{ClassId, MAX_FURNITURE, MAX_GOALS, MAX_OBJECTS, MAX_ROBOTS, Relation};

/// Wall height, metres (walls block sight and motion).
pub const WALL_HEIGHT_M: f32 = 2.4;
/// Gap kept between furniture pieces so a robot can pass between them.
const FURNITURE_GAP_M: f32 = 0.75;
/// Most objects a closed container starts with.
const CLOSED_START_CAPACITY: usize = 4;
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

/// The furniture a room of this kind gets, in placement order.
pub fn furniture_for(kind: RoomKind) -> &'static [&'static str] {
    match kind {
        RoomKind::Bedroom => &["bed", "cabinet"],
        RoomKind::Kitchen => &[
            "fridge",
            "kitchencounter",
            "kitchencabinet",
            "stove",
            "dishwasher",
            "microwave",
        ],
        RoomKind::Livingroom => &["sofa", "coffeetable", "tvstand", "cabinet"],
        RoomKind::Office => &["desk", "bookshelf"],
        RoomKind::Bathroom => &["bathroomcabinet"],
        RoomKind::Diningroom => &["dinnertable"],
    }
}

/// The room kind whose furniture includes `class`, if any.
pub fn room_holding(class: &str) -> Option<RoomKind> {
    RoomKind::ALL
        .into_iter()
        .find(|k| furniture_for(*k).contains(&class))
}

fn lookup(field: String, name: &str) -> Result<(ClassId, &'static ClassInfo), TaskError> {
    let id = catalog::class_id(name).ok_or_else(|| TaskError::UnknownClass {
        field: field.clone(),
        name: name.to_string(),
    })?;
    let info = catalog::class(id).ok_or(TaskError::UnknownClass {
        field,
        name: name.to_string(),
    })?;
    Ok((id, info))
}

fn out_of_range(field: &str, reason: impl Into<String>) -> TaskError {
    TaskError::OutOfRange {
        field: field.to_string(),
        reason: reason.into(),
    }
}

/// Checked, resolved task inputs.
struct Resolved {
    goals: Vec<(Relation, ClassId, u16, &'static str)>,
    targets: Vec<ClassId>,
    carries: Vec<ClassId>,
}

fn resolve(spec: &TaskSpec) -> Result<Resolved, TaskError> {
    if spec.robots == 0 || spec.robots as usize > MAX_ROBOTS {
        return Err(out_of_range("robots", format!("must be 1-{MAX_ROBOTS}")));
    }
    if spec.horizon == 0 {
        return Err(out_of_range("horizon", "must be at least 1 frame"));
    }
    if spec.house.family > 1 {
        return Err(out_of_range("house.family", "must be 0 or 1"));
    }
    if let Some(rooms) = &spec.house.rooms
        && !(4..=8).contains(&rooms.len())
    {
        return Err(out_of_range("house.rooms", "a house has 4-8 rooms"));
    }
    if !(0.0..=1.0).contains(&spec.inside_closed) {
        return Err(out_of_range("inside-closed", "must be a fraction 0-1"));
    }
    if spec.goal.is_empty() {
        return Err(out_of_range("goal", "needs at least one predicate"));
    }
    if spec.goal.len() > MAX_GOALS {
        return Err(TaskError::TooMany {
            field: "goal".into(),
            requested: spec.goal.len(),
            capacity: MAX_GOALS,
        });
    }
    let mut goals = Vec::new();
    let mut targets = Vec::new();
    for (i, g) in spec.goal.iter().enumerate() {
        let (class, info) = lookup(format!("goal[{i}].class"), &g.class)?;
        if info.roles & (role::FURNITURE | role::CLOSED) != 0 {
            return Err(TaskError::WrongRole {
                field: format!("goal[{i}].class"),
                name: g.class.clone(),
                expected: "a movable object",
            });
        }
        let (_, loc) = lookup(format!("goal[{i}].location"), &g.location)?;
        let (relation, need, expected) = match g.relation {
            RelationSpec::On => (Relation::On, role::FURNITURE, "furniture with a surface"),
            RelationSpec::Inside => (Relation::Inside, role::CLOSED, "a closed container"),
        };
        if !loc.has(need) {
            return Err(TaskError::WrongRole {
                field: format!("goal[{i}].location"),
                name: g.location.clone(),
                expected,
            });
        }
        if g.count == 0 {
            return Err(out_of_range(
                &format!("goal[{i}].count"),
                "must be at least 1",
            ));
        }
        goals.push((relation, class, g.count, loc.name));
        targets.extend(std::iter::repeat_n(class, g.count as usize));
    }
    for (i, d) in spec.distractors.iter().enumerate() {
        let (class, info) = lookup(format!("distractors[{i}]"), d)?;
        if info.roles & (role::FURNITURE | role::CLOSED) != 0 {
            return Err(TaskError::WrongRole {
                field: format!("distractors[{i}]"),
                name: d.clone(),
                expected: "a movable object",
            });
        }
        targets.push(class);
    }
    if targets.len() > MAX_TARGETS {
        return Err(TaskError::TooMany {
            field: "goal".into(),
            requested: targets.len(),
            capacity: MAX_TARGETS,
        });
    }
    let mut carries = Vec::new();
    for (i, c) in spec.carry_containers.iter().enumerate() {
        let (class, info) = lookup(format!("carry-containers[{i}]"), c)?;
        if !info.has(role::CARRY) {
            return Err(TaskError::WrongRole {
                field: format!("carry-containers[{i}]"),
                name: c.clone(),
                expected: "a carry-container",
            });
        }
        carries.push(class);
    }
    if carries.len() > MAX_CARRY {
        return Err(TaskError::TooMany {
            field: "carry-containers".into(),
            requested: carries.len(),
            capacity: MAX_CARRY,
        });
    }
    if let Some(p) = &spec.placement {
        let t: usize = p.iter().map(|p| p.targets as usize).sum();
        let c: usize = p.iter().map(|p| p.containers as usize).sum();
        if t > targets.len() {
            return Err(TaskError::TooMany {
                field: "placement.targets".into(),
                requested: t,
                capacity: targets.len(),
            });
        }
        if c > carries.len() {
            return Err(TaskError::TooMany {
                field: "placement.containers".into(),
                requested: c,
                capacity: carries.len(),
            });
        }
    }
    Ok(Resolved {
        goals,
        targets,
        carries,
    })
}

/// Room kinds a seed picks when the file leaves them open: always the rooms
/// the goal needs, a bedroom, kitchen and living room, then random others.
pub(crate) fn choose_rooms(rng: &mut fastrand::Rng, needed: &[RoomKind]) -> Vec<RoomKind> {
    let n = rng.usize(5..=8);
    let mut rooms: Vec<RoomKind> = Vec::new();
    for k in
        needed
            .iter()
            .copied()
            .chain([RoomKind::Bedroom, RoomKind::Kitchen, RoomKind::Livingroom])
    {
        if !rooms.contains(&k) {
            rooms.push(k);
        }
    }
    while rooms.len() < n {
        rooms.push(RoomKind::ALL[rng.usize(..RoomKind::ALL.len())]);
    }
    rng.shuffle(&mut rooms);
    rooms
}

/// Builds the house and task of a spec. Deterministic in the spec.
pub fn build(spec: &TaskSpec) -> Result<House, TaskError> {
    let res = resolve(spec)?;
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
    let mut last = None;
    for _attempt in 0..40 {
        match layout(&mut rng, &kinds, spec.house.family) {
            Some(house) => {
                last = Some(house);
                break;
            }
            None => continue,
        }
    }
    let mut plan = last.ok_or_else(|| out_of_range("house", "no layout fits these rooms"))?;
    plan.robots = spec.robots as usize;
    let mut orng =
        fastrand::Rng::with_seed(spec.house.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0xab);
    place_objects(&mut orng, &mut plan, spec, &res)?;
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
        robot_starts: plan.starts,
        horizon: spec.horizon,
        bounds: plan.bounds,
        grid: plan.grid,
    })
}

/// A floor plan in progress.
struct Plan {
    rooms: Vec<Room>,
    doors: Vec<Door>,
    walls: Vec<Rect>,
    objects: Vec<ObjectSpec>,
    bounds: Rect,
    grid: OccGrid,
    reach: Vec<bool>,
    starts: Vec<Vec2>,
    robots: usize,
}

fn sizes(rng: &mut fastrand::Rng, n: usize, lo: f32, hi: f32, total: (f32, f32)) -> Vec<f32> {
    let mut v: Vec<f32> = (0..n).map(|_| lo + rng.f32() * (hi - lo)).collect();
    let sum: f32 = v.iter().sum();
    let scale = if sum < total.0 {
        total.0 / sum
    } else if sum > total.1 {
        total.1 / sum
    } else {
        1.0
    };
    for s in &mut v {
        *s = (*s * scale * 10.0).round() / 10.0;
    }
    v
}

fn prefix(v: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0];
    let mut acc = 0.0;
    for s in v {
        acc += s;
        out.push(acc);
    }
    out
}

/// A grid cell of the plan: (column, row).
type Cell = (usize, usize);

/// Builds rooms, doors, walls and furniture; `None` if the furniture did not fit.
fn layout(rng: &mut fastrand::Rng, kinds: &[RoomKind], family: u8) -> Option<Plan> {
    let n = kinds.len();
    // cells: (col, row) per room, and door pairs
    let (cells, links, cols, rows): (Vec<Cell>, Vec<(usize, usize)>, usize, usize) = if family == 0
    {
        let nc = n.div_ceil(2);
        let top = n - nc;
        let mut cells: Vec<(usize, usize)> = (0..nc).map(|c| (c, 0)).collect();
        cells.extend((0..top).map(|c| (c, 1)));
        let mut links: Vec<(usize, usize)> = (0..nc - 1).map(|c| (c, c + 1)).collect();
        links.extend((0..top.saturating_sub(1)).map(|c| (nc + c, nc + c + 1)));
        links.push((0, nc));
        if top > 1 {
            links.push((top - 1, nc + top - 1));
        }
        (cells, links, nc, 2)
    } else {
        let k = n.div_ceil(2);
        let up = n - k;
        let mut cells: Vec<(usize, usize)> = (0..k).map(|c| (c, 0)).collect();
        cells.extend((1..=up).map(|r| (0, r)));
        let mut links: Vec<(usize, usize)> = (0..k - 1).map(|c| (c, c + 1)).collect();
        links.push((0, k));
        links.extend((0..up.saturating_sub(1)).map(|r| (k + r, k + r + 1)));
        (cells, links, k, up + 1)
    };
    let xs = prefix(&sizes(rng, cols, 4.6, 7.0, (16.0, 24.0)));
    let ys = prefix(&sizes(
        rng,
        rows,
        4.6,
        6.4,
        if rows > 2 { (12.0, 24.0) } else { (9.0, 13.0) },
    ));
    let rect = |(c, r): (usize, usize)| Rect {
        min: Vec2::new(xs[c], ys[r]),
        max: Vec2::new(xs[c + 1], ys[r + 1]),
    };
    let rooms: Vec<Room> = kinds
        .iter()
        .zip(&cells)
        .map(|(&kind, &cell)| Room {
            kind,
            rect: rect(cell),
        })
        .collect();
    let index_of = |cell: (usize, usize)| cells.iter().position(|&c| c == cell);
    let mut doors = Vec::new();
    for &(a, b) in &links {
        let (ca, cb) = (cells[a], cells[b]);
        let (ra, rb) = (rooms[a].rect, rooms[b].rect);
        let margin = 0.9 + DOOR_WIDTH_M / 2.0;
        let (axis, centre) = if ca.1 == cb.1 {
            // side by side: the wall runs along y at x = shared edge
            let x = ra.max.x.min(rb.max.x).max(ra.min.x.max(rb.min.x));
            let (lo, hi) = (
                ra.min.y.max(rb.min.y) + margin,
                ra.max.y.min(rb.max.y) - margin,
            );
            (1u8, Vec2::new(x, lo + rng.f32() * (hi - lo)))
        } else {
            let y = if ca.1 < cb.1 { ra.max.y } else { rb.max.y };
            let (lo, hi) = (
                ra.min.x.max(rb.min.x) + margin,
                ra.max.x.min(rb.max.x) - margin,
            );
            (0u8, Vec2::new(lo + rng.f32() * (hi - lo), y))
        };
        doors.push(Door {
            rooms: [a as u8, b as u8],
            axis,
            centre,
        });
    }
    // walls: every cell side; interior ones once (right and top sides).
    let t = WALL_THICKNESS_M / 2.0;
    let mut walls = Vec::new();
    let add_segment =
        |walls: &mut Vec<Rect>, vertical: bool, at: f32, a: f32, b: f32, gap: Option<f32>| {
            let mut pieces = vec![(a - t, b + t)];
            if let Some(g) = gap {
                pieces = vec![
                    (a - t, g - DOOR_WIDTH_M / 2.0),
                    (g + DOOR_WIDTH_M / 2.0, b + t),
                ];
            }
            for (lo, hi) in pieces {
                if hi - lo < 1e-3 {
                    continue;
                }
                walls.push(if vertical {
                    Rect {
                        min: Vec2::new(at - t, lo),
                        max: Vec2::new(at + t, hi),
                    }
                } else {
                    Rect {
                        min: Vec2::new(lo, at - t),
                        max: Vec2::new(hi, at + t),
                    }
                });
            }
        };
    let door_between = |a: usize, b: usize| {
        doors
            .iter()
            .find(|d| {
                (d.rooms[0] as usize == a && d.rooms[1] as usize == b)
                    || (d.rooms[0] as usize == b && d.rooms[1] as usize == a)
            })
            .map(|d| d.centre)
    };
    for (i, &(c, r)) in cells.iter().enumerate() {
        let rr = rooms[i].rect;
        // left
        if c == 0 || index_of((c - 1, r)).is_none() {
            add_segment(&mut walls, true, rr.min.x, rr.min.y, rr.max.y, None);
        }
        // right
        match index_of((c + 1, r)) {
            Some(j) => {
                let gap = door_between(i, j).map(|d| d.y);
                add_segment(&mut walls, true, rr.max.x, rr.min.y, rr.max.y, gap);
            }
            None => add_segment(&mut walls, true, rr.max.x, rr.min.y, rr.max.y, None),
        }
        // bottom
        if r == 0 || index_of((c, r - 1)).is_none() {
            add_segment(&mut walls, false, rr.min.y, rr.min.x, rr.max.x, None);
        }
        // top
        match index_of((c, r + 1)) {
            Some(j) => {
                let gap = door_between(i, j).map(|d| d.x);
                add_segment(&mut walls, false, rr.max.y, rr.min.x, rr.max.x, gap);
            }
            None => add_segment(&mut walls, false, rr.max.y, rr.min.x, rr.max.x, None),
        }
    }
    let bounds = Rect {
        min: Vec2::new(xs[0], ys[0]),
        max: Vec2::new(xs[cols], ys[rows]),
    }
    .inflate(0.5);
    // door keep-out zones: the gap extended into both rooms
    let door_zones: Vec<Rect> = doors
        .iter()
        .map(|d| {
            let half = if d.axis == 1 {
                Vec2::new(1.1, DOOR_WIDTH_M / 2.0 + 0.2)
            } else {
                Vec2::new(DOOR_WIDTH_M / 2.0 + 0.2, 1.1)
            };
            Rect::centred(d.centre, half)
        })
        .collect();
    let mut objects: Vec<ObjectSpec> = Vec::new();
    for (ri, room) in rooms.iter().enumerate() {
        for name in furniture_for(room.kind) {
            let (class, info) = lookup(String::new(), name).ok()?;
            let kind = if info.has(role::CLOSED) {
                ObjKind::Closed
            } else {
                ObjKind::Furniture
            };
            let free_standing = matches!(*name, "coffeetable" | "dinnertable");
            let inner = room.rect.inflate(-(t + 0.02));
            let mut placed = None;
            for _ in 0..150 {
                let he = Vec3::from(info.half_extents);
                let (half, centre) = if free_standing {
                    let half = if rng.bool() {
                        he.truncate()
                    } else {
                        Vec2::new(he.y, he.x)
                    };
                    let area = inner.inflate(-(1.0 + half.max_element()));
                    if area.min.x >= area.max.x || area.min.y >= area.max.y {
                        continue;
                    }
                    let c = Vec2::new(
                        area.min.x + rng.f32() * (area.max.x - area.min.x),
                        area.min.y + rng.f32() * (area.max.y - area.min.y),
                    );
                    (half, c)
                } else {
                    let side = rng.usize(..4);
                    let half = if side < 2 {
                        he.truncate()
                    } else {
                        Vec2::new(he.y, he.x)
                    };
                    let span_x = (inner.min.x + half.x, inner.max.x - half.x);
                    let span_y = (inner.min.y + half.y, inner.max.y - half.y);
                    if span_x.0 >= span_x.1 || span_y.0 >= span_y.1 {
                        continue;
                    }
                    let along_x = span_x.0 + rng.f32() * (span_x.1 - span_x.0);
                    let along_y = span_y.0 + rng.f32() * (span_y.1 - span_y.0);
                    let c = match side {
                        0 => Vec2::new(along_x, span_y.0),
                        1 => Vec2::new(along_x, span_y.1),
                        2 => Vec2::new(span_x.0, along_y),
                        _ => Vec2::new(span_x.1, along_y),
                    };
                    (half, c)
                };
                let fp = Rect::centred(centre, half);
                let clash = objects
                    .iter()
                    .any(|o| o.footprint().inflate(FURNITURE_GAP_M).overlaps(&fp))
                    || door_zones.iter().any(|z| z.overlaps(&fp));
                if !clash {
                    placed = Some((half, centre));
                    break;
                }
            }
            let (half, centre) = placed?;
            let id = objects.len() as u16;
            objects.push(ObjectSpec {
                id,
                class,
                kind,
                room: ri as u8,
                half: half.extend(info.half_extents[2]),
                pos: centre.extend(info.half_extents[2]),
                start: Start::Fixed,
            });
        }
    }
    if objects.len() > MAX_FURNITURE {
        return None;
    }
    let mut obstacles = walls.clone();
    obstacles.extend(objects.iter().map(|o| o.footprint()));
    let grid = OccGrid::build(bounds, &obstacles, ROBOT_RADIUS_M + 0.03);
    // start in room 0, near its centre
    let start_room = rooms[0].rect;
    let reach = grid.reachable_from(start_room.centre());
    // every room and every static piece must be reachable
    for room in &rooms {
        let inner = room.rect.inflate(-0.3);
        let ok = (0..grid.len()).any(|c| reach[c] && inner.contains(grid.point(c)));
        if !ok {
            return None;
        }
    }
    for o in &objects {
        let fp = o.footprint();
        if !grid.any_within(&reach, fp.centre(), REACH_M - 0.1 + fp.half().length()) {
            return None;
        }
        let inner = rooms[o.room as usize].rect.inflate(-0.15);
        let ok = (0..grid.len()).any(|c| {
            reach[c] && inner.contains(grid.point(c)) && fp.distance(grid.point(c)) <= REACH_M - 0.2
        });
        if !ok {
            return None;
        }
    }
    Some(Plan {
        rooms,
        doors,
        walls,
        objects,
        bounds,
        grid,
        reach,
        starts: Vec::new(),
        robots: 0,
    })
}

fn pick_room(rng: &mut fastrand::Rng, plan: &Plan, avoid: &[u8]) -> u8 {
    let choices: Vec<u8> = (0..plan.rooms.len() as u8)
        .filter(|r| !avoid.contains(r))
        .collect();
    if choices.is_empty() {
        rng.u8(..plan.rooms.len() as u8)
    } else {
        choices[rng.usize(..choices.len())]
    }
}

/// Scatters carry-containers and targets, then picks robot starts.
fn place_objects(
    rng: &mut fastrand::Rng,
    plan: &mut Plan,
    spec: &TaskSpec,
    res: &Resolved,
) -> Result<(), TaskError> {
    let total = plan.objects.len() + res.targets.len() + res.carries.len();
    if total > MAX_OBJECTS {
        return Err(TaskError::TooMany {
            field: "goal".into(),
            requested: total,
            capacity: MAX_OBJECTS,
        });
    }
    // goal rooms: transport targets start elsewhere so they must be carried
    let goal_rooms: Vec<u8> = if spec.suite == Suite::Transport {
        res.goals
            .iter()
            .filter_map(|g| {
                plan.objects
                    .iter()
                    .find(|o| catalog::class_name(o.class) == g.3)
                    .map(|o| o.room)
            })
            .collect()
    } else {
        Vec::new()
    };
    // room of each target / container
    let mut target_rooms: Vec<u8> = Vec::new();
    let mut carry_rooms: Vec<u8> = Vec::new();
    if let Some(places) = &spec.placement {
        for (i, p) in places.iter().enumerate() {
            let rooms: Vec<u8> = plan
                .rooms
                .iter()
                .enumerate()
                .filter(|(_, r)| r.kind == p.room)
                .map(|(j, _)| j as u8)
                .collect();
            if rooms.is_empty() && (p.targets > 0 || p.containers > 0) {
                return Err(TaskError::MissingLocation {
                    field: format!("placement[{i}].room"),
                    name: p.room.name().to_string(),
                });
            }
            for k in 0..p.targets as usize {
                target_rooms.push(rooms[k % rooms.len()]);
            }
            for k in 0..p.containers as usize {
                carry_rooms.push(rooms[k % rooms.len()]);
            }
        }
    }
    while target_rooms.len() < res.targets.len() {
        target_rooms.push(pick_room(rng, plan, &goal_rooms));
    }
    while carry_rooms.len() < res.carries.len() {
        carry_rooms.push(pick_room(rng, plan, &[]));
    }
    let mut order: Vec<(ClassId, ObjKind, u8)> = res
        .targets
        .iter()
        .zip(&target_rooms)
        .map(|(&c, &r)| (c, ObjKind::Target, r))
        .collect();
    order.extend(
        res.carries
            .iter()
            .zip(&carry_rooms)
            .map(|(&c, &r)| (c, ObjKind::Carry, r)),
    );
    for (i, &(class, kind, room)) in order.iter().enumerate() {
        let obj = place_one(rng, plan, class, kind, room, spec.inside_closed).ok_or_else(|| {
            TaskError::TooMany {
                field: if spec.placement.is_some() {
                    "placement".into()
                } else {
                    "goal".into()
                },
                requested: order.len(),
                capacity: i,
            }
        })?;
        plan.objects.push(obj);
    }
    // robot starts: free reachable cells of room 0 near its centre, spaced out
    let centre = plan.rooms[0].rect.centre();
    let inner = plan.rooms[0].rect.inflate(-0.5);
    let mut cands: Vec<usize> = (0..plan.grid.len())
        .filter(|&c| plan.reach[c] && inner.contains(plan.grid.point(c)))
        .collect();
    cands.sort_by(|&a, &b| {
        plan.grid
            .point(a)
            .distance(centre)
            .total_cmp(&plan.grid.point(b).distance(centre))
            .then(a.cmp(&b))
    });
    let mut starts: Vec<Vec2> = Vec::new();
    for c in cands {
        let p = plan.grid.point(c);
        let clear = plan
            .objects
            .iter()
            .filter(|o| o.kind != ObjKind::Furniture && o.kind != ObjKind::Closed)
            .all(|o| o.pos.truncate().distance(p) > 0.4);
        if clear && starts.iter().all(|s| s.distance(p) >= 0.9) {
            starts.push(p);
            if starts.len() == plan.robots {
                break;
            }
        }
    }
    if starts.len() < plan.robots {
        return Err(TaskError::TooMany {
            field: "robots".into(),
            requested: plan.robots,
            capacity: starts.len(),
        });
    }
    plan.starts = starts;
    Ok(())
}

fn place_one(
    rng: &mut fastrand::Rng,
    plan: &Plan,
    class: ClassId,
    kind: ObjKind,
    room: u8,
    inside_closed: f32,
) -> Option<ObjectSpec> {
    let info = catalog::class(class)?;
    let half = Vec3::from(info.half_extents);
    let id = plan.objects.len() as u16;
    let rr = plan.rooms[room as usize].rect;
    let in_room = |k: ObjKind| -> Vec<&ObjectSpec> {
        plan.objects
            .iter()
            .filter(|o| o.room == room && o.kind == k)
            .collect()
    };
    let closed = in_room(ObjKind::Closed);
    let surfaces = in_room(ObjKind::Furniture);
    let inner = rr.inflate(-0.15);
    let reachable = |p: Vec2| {
        plan.grid.any_within(&plan.reach, p, REACH_M - 0.2)
            && (0..plan.grid.len()).any(|c| {
                plan.reach[c]
                    && inner.contains(plan.grid.point(c))
                    && plan.grid.point(c).distance(p) <= REACH_M - 0.2
            })
    };
    for attempt in 0..200 {
        let roll = rng.f32();
        if kind == ObjKind::Target && roll < inside_closed && !closed.is_empty() {
            let c = closed[rng.usize(..closed.len())];
            let used = plan
                .objects
                .iter()
                .filter(|o| o.start == Start::InClosed(c.id))
                .count();
            if used >= CLOSED_START_CAPACITY || !reachable(c.pos.truncate()) {
                continue;
            }
            let p =
                c.pos.truncate() + Vec2::new(rng.f32() - 0.5, rng.f32() - 0.5) * c.half.truncate();
            return Some(ObjectSpec {
                id,
                class,
                kind,
                room,
                half,
                pos: p.extend(c.pos.z - c.half.z + half.z + 0.02),
                start: Start::InClosed(c.id),
            });
        }
        let on_surface = !surfaces.is_empty() && (rng.f32() < 0.65 || attempt > 150);
        let (p, z, start) = if on_surface {
            let s = surfaces[rng.usize(..surfaces.len())];
            let area = s.footprint().inflate(-(half.x.max(half.y) + 0.03));
            if area.min.x >= area.max.x || area.min.y >= area.max.y {
                continue;
            }
            let p = Vec2::new(
                area.min.x + rng.f32() * (area.max.x - area.min.x),
                area.min.y + rng.f32() * (area.max.y - area.min.y),
            );
            (p, s.top() + half.z + 0.002, Start::On(s.id))
        } else {
            let area = rr.inflate(-(WALL_THICKNESS_M / 2.0 + 0.3));
            let p = Vec2::new(
                area.min.x + rng.f32() * (area.max.x - area.min.x),
                area.min.y + rng.f32() * (area.max.y - area.min.y),
            );
            let fp = Rect::centred(p, half.truncate()).inflate(0.05);
            let blocked = plan.walls.iter().any(|w| w.overlaps(&fp))
                || plan.objects[..]
                    .iter()
                    .filter(|o| matches!(o.kind, ObjKind::Furniture | ObjKind::Closed))
                    .any(|o| o.footprint().inflate(0.1).overlaps(&fp))
                || plan
                    .doors
                    .iter()
                    .any(|d| d.centre.distance(p) < DOOR_WIDTH_M);
            if blocked {
                continue;
            }
            (p, half.z + 0.002, Start::Floor)
        };
        let fp = Rect::centred(p, half.truncate()).inflate(0.03);
        let overlap = plan.objects.iter().any(|o| {
            matches!(o.kind, ObjKind::Target | ObjKind::Carry)
                && o.start == start
                && o.footprint().overlaps(&fp)
        });
        if overlap || !reachable(p) {
            continue;
        }
        return Some(ObjectSpec {
            id,
            class,
            kind,
            room,
            half,
            pos: p.extend(z),
            start,
        });
    }
    None
}

impl House {
    /// The building map and goal as every participant may know it: rooms,
    /// doors, static furniture and closed containers, goals. Nothing movable.
    pub fn brief(&self) -> shared_types::TaskBrief {
        use iceoryx2_bb_container::vector::Vector as _;
        use shared_types::{DoorInfo, FurnitureInfo, GoalInfo, Header, RoomInfo, SuiteKind};
        let mut b = shared_types::TaskBrief {
            header: Header::new(u32::MAX, 0, 0),
            suite: match self.suite {
                Suite::Transport => SuiteKind::Transport.tag(),
                Suite::Household => SuiteKind::Household.tag(),
            },
            robots: self.robot_starts.len() as u8,
            objects: self.objects.len() as u16,
            horizon: self.horizon,
            seed: self.seed,
            ..Default::default()
        };
        // Capacities are checked by the generator (rooms <= 8, statics <= MAX_FURNITURE).
        for (i, r) in self.rooms.iter().enumerate() {
            let _ = b.rooms.push(RoomInfo {
                id: i as u8,
                kind: r.kind as u8,
                _pad: 0,
                min_x: r.rect.min.x,
                min_y: r.rect.min.y,
                max_x: r.rect.max.x,
                max_y: r.rect.max.y,
            });
        }
        for d in &self.doors {
            let _ = b.doors.push(DoorInfo {
                rooms: d.rooms,
                axis: d.axis,
                _pad: 0,
                x: d.centre.x,
                y: d.centre.y,
                width: DOOR_WIDTH_M,
            });
        }
        for o in self.objects.iter().take(self.statics()) {
            let fp = o.footprint();
            let _ = b.furniture.push(FurnitureInfo {
                id: o.id,
                class: o.class.0,
                room: o.room,
                _pad: [0; 3],
                min_x: fp.min.x,
                min_y: fp.min.y,
                max_x: fp.max.x,
                max_y: fp.max.y,
                top_z: o.top(),
            });
        }
        for g in &self.goals {
            let _ = b.goals.push(GoalInfo {
                relation: g.relation.tag(),
                _pad: 0,
                class: g.class.0,
                count: g.count,
                location: g.location,
            });
        }
        b
    }
}
