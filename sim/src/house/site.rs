//! A house from a site (`elhplan-site`) instead of the generator, so a real
//! building can be rehearsed in the simulator before its robots are
//! switched on: rooms, doors, furniture, objects, goals and starts as the
//! site file gives them; the walls are the map's occupied cells (each row's
//! runs of occupied cells, one box each), so the physics bumps into what the
//! robots' map says is solid.

use super::{Door, Goal, House, ObjKind, ObjectSpec, Room, Start};
use crate::error::TaskError;
use crate::grid::{OccGrid, Rect};
use elhplan_site::Site;
use glam::{Vec2, Vec3};
use shared_types::catalog::{self, RoomKind, role};
use shared_types::physical::ROBOT_RADIUS_M;
use shared_types::task::{Suite, TaskSpec};
use shared_types::{ClassId, ClockMode, Relation};

/// The map's occupied cells as wall boxes: per row, each run of occupied
/// cells is one box (`OccupancyMap::occupied_cell_runs`, the runs the
/// agents' overlay is made of).
fn walls_of(site: &Site) -> Vec<Rect> {
    let m = &site.map;
    let res = m.resolution as f32;
    let (ox, oy) = (m.origin[0] as f32, m.origin[1] as f32);
    m.occupied_cell_runs()
        .into_iter()
        .map(|(cy, start, end)| Rect {
            min: Vec2::new(ox + start as f32 * res, oy + cy as f32 * res),
            max: Vec2::new(ox + end as f32 * res, oy + (cy + 1) as f32 * res),
        })
        .collect()
}

fn class_of(name: &str) -> Result<ClassId, TaskError> {
    catalog::class_id(name).ok_or_else(|| TaskError::Flag {
        flag: "--site",
        reason: format!("unknown class `{name}`"),
    })
}

/// The house of a checked site for `robots` (at most the site's) and a
/// horizon of `horizon` frames, with the task spec that names it.
pub fn house_of_site(
    site: &Site,
    robots: Option<u8>,
    horizon: u32,
) -> Result<(TaskSpec, House), TaskError> {
    let f = &site.file;
    let have = f.robots.len();
    let robots = usize::from(robots.unwrap_or(have as u8));
    if robots == 0 || robots > have {
        return Err(TaskError::Flag {
            flag: "--robots",
            reason: format!("{robots} robots; site {} has starts for 1-{have}", f.name),
        });
    }
    let brief = site.brief(ClockMode::Lockstep, horizon);
    let rooms = brief
        .rooms
        .iter()
        .map(|r| Room {
            kind: RoomKind::from_tag(r.kind).unwrap_or(RoomKind::Livingroom),
            rect: Rect {
                min: Vec2::new(r.min_x, r.min_y),
                max: Vec2::new(r.max_x, r.max_y),
            },
        })
        .collect::<Vec<_>>();
    let doors = brief
        .doors
        .iter()
        .map(|d| Door {
            rooms: d.rooms,
            axis: d.axis,
            centre: Vec2::new(d.x, d.y),
        })
        .collect();
    let mut objects = Vec::new();
    for (i, fu) in f.furniture.iter().enumerate() {
        let class = class_of(&fu.class)?;
        let closed = catalog::class(class).is_some_and(|c| c.has(role::CLOSED));
        let [x0, y0, x1, y1] = fu.footprint.map(|v| v as f32);
        let half = Vec3::new((x1 - x0) / 2.0, (y1 - y0) / 2.0, fu.top_z as f32 / 2.0);
        objects.push(ObjectSpec {
            id: i as u16,
            class,
            kind: if closed {
                ObjKind::Closed
            } else {
                ObjKind::Furniture
            },
            room: fu.room,
            half,
            pos: Vec3::new((x0 + x1) / 2.0, (y0 + y1) / 2.0, half.z),
            start: Start::Fixed,
        });
    }
    let statics = objects.len();
    for (k, o) in f.objects.iter().enumerate() {
        let class = class_of(&o.class)?;
        let info = catalog::class(class).ok_or_else(|| TaskError::Flag {
            flag: "--site",
            reason: format!("class `{}` has no catalogue entry", o.class),
        })?;
        let half = Vec3::from(info.half_extents);
        let kind = if info.has(role::CARRY) {
            ObjKind::Carry
        } else {
            ObjKind::Target
        };
        let on =
            o.on.as_ref()
                .and_then(|n| f.furniture.iter().position(|fu| &fu.name == n));
        let (z, start) = match on {
            Some(j) => (
                f.furniture[j].top_z as f32 + half.z + 0.002,
                Start::On(j as u16),
            ),
            None => (half.z + 0.002, Start::Floor),
        };
        let (x, y) = (o.x as f32, o.y as f32);
        let room = brief
            .rooms
            .iter()
            .find(|r| x >= r.min_x && x <= r.max_x && y >= r.min_y && y <= r.max_y)
            .map_or(0, |r| r.id);
        objects.push(ObjectSpec {
            id: (statics + k) as u16,
            class,
            kind,
            room,
            half,
            pos: Vec3::new(x, y, z),
            start,
        });
    }
    let goals = brief
        .goals
        .iter()
        .map(|g| Goal {
            relation: Relation::from_tag(g.relation).unwrap_or(Relation::On),
            class: ClassId(g.class),
            count: g.count,
            location: g.location,
        })
        .collect();
    let walls = walls_of(site);
    let (lo, hi) = site.map.extent();
    let bounds = Rect {
        min: Vec2::new(lo[0] as f32, lo[1] as f32),
        max: Vec2::new(hi[0] as f32, hi[1] as f32),
    };
    let mut obstacles = walls.clone();
    obstacles.extend(objects.iter().take(statics).map(ObjectSpec::footprint));
    let grid = OccGrid::build(bounds, &obstacles, ROBOT_RADIUS_M + 0.03);
    let house = House {
        name: f.name.clone(),
        suite: Suite::Household,
        seed: 0,
        family: 0,
        rooms,
        doors,
        walls,
        objects,
        goals,
        robot_starts: f
            .robots
            .iter()
            .take(robots)
            .map(|r| Vec2::new(r.x as f32, r.y as f32))
            .collect(),
        horizon,
        bounds,
        grid,
        map_digest: brief.map_digest,
    };
    let spec = TaskSpec {
        name: f.name.clone(),
        suite: Suite::Household,
        house: Default::default(),
        goal: Vec::new(),
        distractors: Vec::new(),
        carry_containers: Vec::new(),
        placement: None,
        inside_closed: 0.0,
        robots: robots as u8,
        horizon,
    };
    Ok((spec, house))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_example_site_becomes_a_house_whose_brief_is_the_sites() {
        let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../sites/example/site.json");
        let site = elhplan_site::check(std::path::Path::new(p)).unwrap();
        let (spec, house) = house_of_site(&site, None, 3000).unwrap();
        assert_eq!((spec.robots, house.robot_starts.len()), (2, 2));
        // what the agents are told is what the site says
        let mut from_site = site.brief(ClockMode::Lockstep, 3000);
        let mut from_house = house.brief();
        from_site.clock = 0;
        from_house.clock = 0;
        assert_eq!(from_house.rooms, from_site.rooms);
        assert_eq!(from_house.doors.len(), from_site.doors.len());
        assert_eq!(from_house.furniture.len(), from_site.furniture.len());
        for (a, b) in from_house.furniture.iter().zip(from_site.furniture.iter()) {
            assert_eq!((a.id, a.class, a.room), (b.id, b.class, b.room));
            let (fa, fb) = (
                [a.min_x, a.min_y, a.max_x, a.max_y, a.top_z],
                [b.min_x, b.min_y, b.max_x, b.max_y, b.top_z],
            );
            assert!(
                fa.iter().zip(fb).all(|(x, y)| (x - y).abs() < 1e-5),
                "{a:?} {b:?}"
            );
        }
        assert_eq!(from_house.goals, from_site.goals);
        assert_eq!(from_house.objects, from_site.objects);
        // the agents are told to overlay the site's occupancy map
        assert_eq!(from_house.map_digest, site.map.digest());
        assert_ne!(from_house.map_digest, 0);
        // the map's occupied cells are the walls, and every start is free
        assert!(!house.walls.is_empty());
        for s in &house.robot_starts {
            assert!(house.grid.free_at(*s), "{s}");
        }
        assert_eq!(house.statics(), 3);
        assert!(house_of_site(&site, Some(3), 3000).is_err());
    }
}
