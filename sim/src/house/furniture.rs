//! Furniture by room kind, placed against the walls (tables free-standing)
//! with gaps a robot can pass and door gaps kept clear.

use super::resolve::lookup;
use super::{Door, ObjKind, ObjectSpec, Room, Start};
use crate::grid::Rect;
use glam::{Vec2, Vec3};
use shared_types::MAX_FURNITURE;
use shared_types::catalog::{RoomKind, role};
use shared_types::physical::{DOOR_WIDTH_M, WALL_THICKNESS_M};

/// Gap kept between furniture pieces so a robot can pass between them.
const FURNITURE_GAP_M: f32 = 0.75;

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

/// Places every room's furniture; `None` if a piece found no spot (the
/// caller then tries another layout) or the house has too many pieces.
pub(super) fn furnish(
    rng: &mut fastrand::Rng,
    rooms: &[Room],
    doors: &[Door],
) -> Option<Vec<ObjectSpec>> {
    let t = WALL_THICKNESS_M / 2.0;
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
    Some(objects)
}
