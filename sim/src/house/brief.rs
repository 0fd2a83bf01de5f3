//! The export of a house for everyone else: the latched `TaskBrief`.

use super::House;
use shared_types::physical::DOOR_WIDTH_M;
use shared_types::task::Suite;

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
            map_digest: self.map_digest,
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
