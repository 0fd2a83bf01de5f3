//! Movable things: carry-containers and targets (and distractors), each in a
//! room chosen by the task's placement or the seed, on a surface, on the
//! floor or inside a closed container, always within reach of free space.

use super::layout::Plan;
use super::resolve::Resolved;
use super::{ObjKind, ObjectSpec, Start};
use crate::error::TaskError;
use crate::grid::Rect;
use glam::{Vec2, Vec3};
use shared_types::catalog;
use shared_types::physical::{DOOR_WIDTH_M, REACH_M, WALL_THICKNESS_M};
use shared_types::task::{Suite, TaskSpec};
use shared_types::{ClassId, MAX_OBJECTS};

/// Most objects a closed container starts with (the unseen suite's
/// generator keeps room for them in a goal container).
pub const CLOSED_START_CAPACITY: usize = 4;

/// A random room, not one of `avoid` unless every room is to be avoided.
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

/// Scatters carry-containers and targets (robot starts come after, in `starts`).
pub(super) fn place_objects(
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
    Ok(())
}

/// One object of `class` in `room`; `None` after 200 failed tries.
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
