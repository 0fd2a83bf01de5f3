//! Helpers more than one action uses: how a put is made at a location, what
//! is to be put down, room bounds as a goal restriction, and the mapping of
//! refused skills onto the reasons the coordinator refines on.

use crate::map::Map;
use crate::sightings::Sightings;
use shared_types::catalog::{self, role};
use shared_types::{ClassId, FailReason, SensorFrame, SkillResult};

/// How a put is made at the destination: decides `PutOn` or `PutIn`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum PutMode {
    /// Onto furniture.
    On,
    /// Into a closed container or a carry-container.
    In,
}

/// How to put onto/into a location, from its class roles: the map's class
/// first, then the sighting's, then the class the command named.
pub(super) fn put_mode(location: u16, class: ClassId, map: &Map, seen: &Sightings) -> PutMode {
    let class = map
        .furniture(location)
        .map(|f| ClassId(f.class))
        .or_else(|| seen.get(location).map(|s| ClassId(s.class)))
        .unwrap_or(class);
    match catalog::class(class) {
        Some(c) if c.has(role::CLOSED) || c.has(role::CARRY) => PutMode::In,
        _ => PutMode::On,
    }
}

/// Every held target plus the contents of a held carry-container; the
/// container itself stays in hand. Returns how many.
pub(super) fn fill_put_queue(
    q: &mut heapless::Vec<u16, 5>,
    frame: &SensorFrame,
    seen: &Sightings,
) -> usize {
    q.clear();
    for &h in &frame.held {
        let carry = seen
            .get(h)
            .and_then(|s| catalog::class(ClassId(s.class)))
            .is_some_and(|c| c.has(role::CARRY));
        if h != u16::MAX && !carry {
            let _ = q.push(h);
        }
    }
    for &c in &frame.carried {
        if c != u16::MAX {
            let _ = q.push(c);
        }
    }
    // An empty carry-class object is itself something to deliver (a plate
    // is a household target and a carry-container).
    if frame.carried.iter().all(|&c| c == u16::MAX) {
        for &h in &frame.held {
            if h != u16::MAX && !q.contains(&h) {
                let _ = q.push(h);
            }
        }
    }
    q.len()
}

/// Bounds of room `id` as a goal restriction: the HAL refuses skills
/// through walls, so the robot must stand in the target's room.
pub(super) fn room_bounds(map: &Map, id: u8) -> Option<[f32; 4]> {
    map.room(id).map(|r| [r.min_x, r.min_y, r.max_x, r.max_y])
}

/// Maps a refused skill onto the reason the coordinator refines on.
pub fn fail_reason(r: SkillResult) -> FailReason {
    match r {
        SkillResult::HandsFull => FailReason::HandsFull,
        SkillResult::NotHeld => FailReason::NothingHeld,
        SkillResult::ContainerClosed => FailReason::ContainerClosed,
        SkillResult::ContainerFull => FailReason::ContainerFull,
        SkillResult::HeldByOther => FailReason::HeldByOther,
        SkillResult::UnknownObject => FailReason::UnknownTarget,
        SkillResult::OutOfReach => FailReason::Unreachable,
        SkillResult::Ok
        | SkillResult::None
        | SkillResult::WrongTarget
        | SkillResult::InvalidRequest => FailReason::SkillRejected,
    }
}
