//! A checked site as a `TaskBrief`: rooms, doors and furniture as the
//! generated houses publish them, object ids as the simulator numbers them
//! (furniture first, in the file's order, then the movable objects), so
//! the agents and the coordinator cannot tell a site from a house.

use crate::semantic::Site;
use iceoryx2_bb_container::vector::Vector as _;
use shared_types::catalog::{RoomKind, class_id};
use shared_types::{
    ClockMode, DoorInfo, FurnitureInfo, GoalInfo, Header, Relation, RoomInfo, SuiteKind, TaskBrief,
};

/// Header `source` of a brief built from a site (as the simulator's).
pub const SOURCE: u32 = u32::MAX;

/// The object ids of a site's names: what a provider's detections and
/// skill goals are translated through.
#[derive(Clone, Debug)]
pub struct SiteIds {
    names: Vec<String>,
    classes: Vec<u16>,
    furniture: usize,
}

impl SiteIds {
    /// Ids of every furniture piece and object of `site`.
    pub fn of(site: &Site) -> SiteIds {
        let f = &site.file;
        let class = |c: &str| class_id(c).map_or(0, |c| c.0);
        SiteIds {
            names: f
                .furniture
                .iter()
                .map(|x| x.name.clone())
                .chain(f.objects.iter().map(|o| o.name.clone()))
                .collect(),
            classes: f
                .furniture
                .iter()
                .map(|x| class(&x.class))
                .chain(f.objects.iter().map(|o| class(&o.class)))
                .collect(),
            furniture: f.furniture.len(),
        }
    }

    /// The id of a name, if the site has it.
    pub fn id(&self, name: &str) -> Option<u16> {
        self.names.iter().position(|n| n == name).map(|i| i as u16)
    }

    /// The name of an id.
    pub fn name(&self, id: u16) -> Option<&str> {
        self.names.get(usize::from(id)).map(String::as_str)
    }

    /// The class of an id.
    pub fn class(&self, id: u16) -> Option<u16> {
        self.classes.get(usize::from(id)).copied()
    }

    /// Whether `id` is a piece of furniture (static, in the brief).
    pub fn is_furniture(&self, id: u16) -> bool {
        usize::from(id) < self.furniture
    }

    /// Every id, in order.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether the site names nothing.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

impl Site {
    /// The robots' ROS namespaces (`/robot0`), in robot order.
    pub fn namespaces(&self) -> Vec<String> {
        self.file
            .robots
            .iter()
            .map(|r| r.namespace.clone())
            .collect()
    }

    /// Where each movable object is expected at the start, in the site's
    /// order: `[x, y, z]`, z the top of what it stands on (0: the floor).
    pub fn object_starts(&self) -> Vec<[f32; 3]> {
        self.file
            .objects
            .iter()
            .map(|o| {
                let z =
                    o.on.as_ref()
                        .and_then(|n| self.file.furniture.iter().find(|f| &f.name == n))
                        .map_or(0.0, |f| f.top_z);
                [o.x as f32, o.y as f32, z as f32]
            })
            .collect()
    }

    /// The run's brief on this site: realtime or lockstep `clock`, the
    /// episode `horizon` in frames. Only a checked site gets here, so every
    /// count fits the brief's capacities.
    pub fn brief(&self, clock: ClockMode, horizon: u32) -> TaskBrief {
        let f = &self.file;
        let ids = SiteIds::of(self);
        let mut b = TaskBrief {
            header: Header::new(SOURCE, 0, 0),
            suite: SuiteKind::Household.tag(),
            robots: f.robots.len() as u8,
            clock: clock.tag(),
            objects: ids.len() as u16,
            horizon,
            // every agent must overlay this very map (`elhplan-agent --site`)
            map_digest: self.map.digest(),
            seed: 0,
            ..TaskBrief::default()
        };
        for r in &f.rooms {
            let [min_x, min_y, max_x, max_y] = r.rects[0].map(|v| v as f32);
            let _ = b.rooms.push(RoomInfo {
                id: r.id,
                kind: RoomKind::from_name(&r.kind).map_or(0, |k| k as u8),
                _pad: 0,
                min_x,
                min_y,
                max_x,
                max_y,
            });
        }
        for d in &f.doors {
            let (a, c) = (
                f.rooms[usize::from(d.rooms[0])].rects[0],
                f.rooms[usize::from(d.rooms[1])].rects[0],
            );
            // side by side in x: the wall between them runs along y
            let side_by_side = (a[2] - c[0]).abs().min((c[2] - a[0]).abs()) < 0.5;
            let _ = b.doors.push(DoorInfo {
                rooms: d.rooms,
                axis: u8::from(side_by_side),
                _pad: 0,
                x: d.x as f32,
                y: d.y as f32,
                width: d.width as f32,
            });
        }
        for (i, fu) in f.furniture.iter().enumerate() {
            let [min_x, min_y, max_x, max_y] = fu.footprint.map(|v| v as f32);
            let _ = b.furniture.push(FurnitureInfo {
                id: i as u16,
                class: ids.class(i as u16).unwrap_or(0),
                room: fu.room,
                _pad: [0; 3],
                min_x,
                min_y,
                max_x,
                max_y,
                top_z: fu.top_z as f32,
            });
        }
        for g in &f.goals {
            let _ = b.goals.push(GoalInfo {
                relation: if g.relation == "inside" {
                    Relation::Inside.tag()
                } else {
                    Relation::On.tag()
                },
                _pad: 0,
                class: class_id(&g.class).map_or(0, |c| c.0),
                count: g.count,
                location: ids.id(&g.location).unwrap_or(u16::MAX),
            });
        }
        b
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use shared_types::{Limits, Validate};
    use std::path::PathBuf;

    fn example() -> Site {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../sites/example/site.json");
        crate::check(&p).unwrap()
    }

    #[test]
    fn the_example_site_makes_a_valid_brief_with_furniture_ids_first() {
        let site = example();
        let b = site.brief(ClockMode::Realtime, 3000);
        assert_eq!(b.validate(&Limits::MAX), Ok(()));
        assert_eq!(b.validate(&b.limits()), Ok(()));
        assert_eq!((b.rooms.len(), b.doors.len(), b.furniture.len()), (2, 1, 3));
        assert_eq!(b.objects, 5);
        // the door between the living room (x < 4) and the kitchen (x > 4)
        // is crossed in x: its wall runs along y
        assert_eq!(b.doors[0].axis, 1);
        let ids = SiteIds::of(&site);
        assert_eq!(ids.id("table-1"), Some(2));
        assert_eq!(ids.id("apple-1"), Some(3));
        assert!(ids.is_furniture(2) && !ids.is_furniture(3));
        assert_eq!(b.goals.len(), 1);
        assert_eq!(b.goals[0].location, 2);
        assert_eq!(b.goals[0].class, class_id("bread").unwrap().0);
        // the occupancy map's digest, so an agent without it refuses
        assert_ne!(b.map_digest, 0);
        assert_eq!(b.map_digest, site.map.digest());
    }
}
