//! Tiny hand-built briefs for the unit tests.

use iceoryx2_bb_container::vector::Vector;
use shared_types::messages::{DoorInfo, RoomInfo};
use shared_types::{Header, TaskBrief};

/// Two empty 5 x 4 m rooms side by side (x 0..5 and 5..10); with `door`, a
/// 1.2 m door gap in the shared wall at (5, 2).
pub(crate) fn two_rooms(door: bool) -> TaskBrief {
    let mut b = TaskBrief {
        header: Header::new(u32::MAX, 1, 0),
        robots: 1,
        objects: 0,
        horizon: 100,
        ..TaskBrief::default()
    };
    for (id, x0) in [(0u8, 0.0f32), (1, 5.0)] {
        let _ = b.rooms.push(RoomInfo {
            id,
            kind: id,
            min_x: x0,
            min_y: 0.0,
            max_x: x0 + 5.0,
            max_y: 4.0,
            ..RoomInfo::default()
        });
    }
    if door {
        let _ = b.doors.push(DoorInfo {
            rooms: [0, 1],
            axis: 1,
            x: 5.0,
            y: 2.0,
            width: 1.2,
            ..DoorInfo::default()
        });
    }
    b
}

/// Three empty 5 x 4 m rooms in a row (x 0..5, 5..10, 10..15), joined by
/// 1.2 m doors at (5, 2) and (10, 2).
pub(crate) fn three_rooms() -> TaskBrief {
    let mut b = two_rooms(true);
    let _ = b.rooms.push(RoomInfo {
        id: 2,
        kind: 2,
        min_x: 10.0,
        min_y: 0.0,
        max_x: 15.0,
        max_y: 4.0,
        ..RoomInfo::default()
    });
    let _ = b.doors.push(DoorInfo {
        rooms: [1, 2],
        axis: 1,
        x: 10.0,
        y: 2.0,
        width: 1.2,
        ..DoorInfo::default()
    });
    b
}
