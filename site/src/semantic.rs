//! A site instead of a generated house (issue 29 item 2): a ROS
//! `map_server` map (YAML + PGM, [`crate::map`]) and a small semantic
//! file (JSON) naming rooms with kinds, doors, furniture and closed
//! containers with classes and footprints, movable objects, and robot
//! starts, all in the map frame (REP 105 `map`, metres, REP 103).
//! `elhplan site check FILE` reads both and checks them against each other
//! and against what today's `TaskBrief` carries: one axis-aligned
//! rectangle per room, at most 12 rooms, 24 doors and 96 pieces of
//! furniture. No DDS here: the harness links this crate, and no DDS.

use crate::map::OccupancyMap;
use serde::Deserialize;
use shared_types::catalog::{RoomKind, class, class_id, role};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A room: its kind and its floor, one rectangle `[min_x, min_y, max_x, max_y]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteRoom {
    /// Its id (the order of the list: 0, 1, ...).
    pub id: u8,
    /// `kitchen`, `livingroom`, `bedroom`, `office`, `bathroom`, `diningroom`.
    pub kind: String,
    /// The floor, `[[min_x, min_y, max_x, max_y]]` (one rectangle today).
    pub rects: Vec<[f64; 4]>,
}

/// A doorway between two rooms.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteDoor {
    /// The two rooms.
    pub rooms: [u8; 2],
    /// Its centre.
    pub x: f64,
    /// Its centre.
    pub y: f64,
    /// The gap, metres.
    pub width: f64,
}

/// Furniture or a closed container.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteFurniture {
    /// A name unique in the site (`table-1`).
    pub name: String,
    /// Its class (`table`, `fridge`, ...).
    pub class: String,
    /// The room it stands in.
    pub room: u8,
    /// Footprint `[min_x, min_y, max_x, max_y]`.
    pub footprint: [f64; 4],
    /// Height of its top surface.
    pub top_z: f64,
}

/// A movable object a detector reports (its id comes from this list).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteObject {
    /// A name unique in the site (`apple-1`).
    pub name: String,
    /// Its class.
    pub class: String,
    /// Where it is expected at the start.
    pub x: f64,
    /// Where it is expected at the start.
    pub y: f64,
    /// The furniture it stands on or in, if any.
    #[serde(default)]
    pub on: Option<String>,
}

/// Where a robot starts.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteRobot {
    /// Its ROS namespace (`/robot0`).
    pub namespace: String,
    /// Start pose.
    pub x: f64,
    /// Start pose.
    pub y: f64,
    /// Start heading, radians.
    #[serde(default)]
    pub yaw: f64,
}

/// The semantic file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteFile {
    /// A name for reports.
    pub name: String,
    /// The map_server YAML, relative to this file.
    pub map: PathBuf,
    /// Rooms.
    pub rooms: Vec<SiteRoom>,
    /// Doors.
    pub doors: Vec<SiteDoor>,
    /// Furniture and closed containers.
    #[serde(default)]
    pub furniture: Vec<SiteFurniture>,
    /// Movable objects.
    #[serde(default)]
    pub objects: Vec<SiteObject>,
    /// Robot starts.
    pub robots: Vec<SiteRobot>,
    /// The task: what must end where (none: a site to drive around in).
    #[serde(default)]
    pub goals: Vec<SiteGoal>,
}

/// One goal: `count` objects of `class` on or inside the furniture named
/// `location` (a name, not a class: a site knows which table it means).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteGoal {
    /// `on` or `inside`.
    pub relation: String,
    /// The class of the objects to place.
    pub class: String,
    /// How many.
    #[serde(default = "one")]
    pub count: u16,
    /// The furniture's name.
    pub location: String,
}

fn one() -> u16 {
    1
}

/// A checked site.
#[derive(Clone, Debug)]
pub struct Site {
    /// The semantic file.
    pub file: SiteFile,
    /// The map.
    pub map: OccupancyMap,
}

/// Everything wrong with a site, each naming its field (and, for the map,
/// the cell).
#[derive(Debug, thiserror::Error)]
#[error("{path}: {}", .errors.join("; "))]
pub struct SiteError {
    /// The site file.
    pub path: String,
    /// One line per problem.
    pub errors: Vec<String>,
}

fn inside(r: &[f64; 4], x: f64, y: f64, margin: f64) -> bool {
    x >= r[0] - margin && x <= r[2] + margin && y >= r[1] - margin && y <= r[3] + margin
}

fn overlap(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    w * h
}

/// Reads and checks a site (the semantic file and its map).
pub fn check(path: &Path) -> Result<Site, SiteError> {
    let fail = |errors: Vec<String>| SiteError {
        path: path.display().to_string(),
        errors,
    };
    let text = std::fs::read_to_string(path).map_err(|e| fail(vec![e.to_string()]))?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    let file: SiteFile = serde_path_to_error::deserialize(de)
        .map_err(|e| fail(vec![format!("`{}`: {}", e.path(), e.inner())]))?;
    let map_path = path.parent().unwrap_or(Path::new(".")).join(&file.map);
    let map = crate::map::load(&map_path)
        .map_err(|e| fail(vec![format!("`map` ({}): {e}", map_path.display())]))?;
    let errors = check_against(&file, &map);
    if errors.is_empty() {
        Ok(Site { file, map })
    } else {
        Err(fail(errors))
    }
}

fn cell_text(map: &OccupancyMap, x: f64, y: f64) -> String {
    match map.cell_at(x, y) {
        Some((cx, cy)) => format!("cell ({cx}, {cy}) is {:?}", map.get(cx, cy)).to_lowercase(),
        None => "outside the map".into(),
    }
}

fn check_against(f: &SiteFile, map: &OccupancyMap) -> Vec<String> {
    let mut e = Vec::new();
    let (lo, hi) = map.extent();
    let limit = |e: &mut Vec<String>, what: &str, n: usize, max: usize| {
        if n > max {
            e.push(format!("`{what}`: {n}, the brief carries at most {max}"));
        }
    };
    if f.rooms.is_empty() {
        e.push("`rooms`: none".into());
    }
    limit(&mut e, "rooms", f.rooms.len(), shared_types::MAX_ROOMS);
    limit(&mut e, "doors", f.doors.len(), shared_types::MAX_DOORS);
    limit(
        &mut e,
        "furniture",
        f.furniture.len(),
        shared_types::MAX_FURNITURE,
    );
    limit(&mut e, "robots", f.robots.len(), shared_types::MAX_ROBOTS);
    limit(
        &mut e,
        "objects",
        f.furniture.len() + f.objects.len(),
        shared_types::MAX_OBJECTS,
    );
    if f.robots.is_empty() {
        e.push("`robots`: none".into());
    }
    let mut rects: BTreeMap<u8, [f64; 4]> = BTreeMap::new();
    for (i, r) in f.rooms.iter().enumerate() {
        let at = format!("rooms[{i}]");
        if usize::from(r.id) != i {
            e.push(format!(
                "`{at}.id`: {}, want {i} (ids are the list order)",
                r.id
            ));
        }
        if RoomKind::from_name(&r.kind).is_none() {
            e.push(format!("`{at}.kind`: unknown room kind `{}`", r.kind));
        }
        match r.rects.as_slice() {
            [rect] => {
                if !(rect[0] < rect[2] && rect[1] < rect[3]) {
                    e.push(format!("`{at}.rects[0]`: min corner not below max corner"));
                    continue;
                }
                if rect[0] < lo[0] || rect[1] < lo[1] || rect[2] > hi[0] || rect[3] > hi[1] {
                    e.push(format!("`{at}.rects[0]`: outside the map ({:.2}, {:.2})-({:.2}, {:.2})", lo[0], lo[1], hi[0], hi[1]));
                }
                let (free, occ, unk) = map.count_in([rect[0], rect[1]], [rect[2], rect[3]]);
                let all = (free + occ + unk).max(1);
                if free * 2 < all {
                    e.push(format!("`{at}`: only {free} of {all} cells are free ({occ} occupied, {unk} unknown): not this room's floor?"));
                }
                rects.insert(r.id, *rect);
            }
            [] => e.push(format!("`{at}.rects`: none")),
            more => e.push(format!(
                "`{at}.rects`: {} rectangles; the brief carries one per room today (split the room into rooms joined by doorways)",
                more.len()
            )),
        }
    }
    let ids: Vec<u8> = rects.keys().copied().collect();
    for (a, ra) in &rects {
        for (b, rb) in rects.range(a + 1..) {
            if overlap(ra, rb) > 1e-6 {
                e.push(format!("`rooms[{a}]` and `rooms[{b}]` overlap"));
            }
        }
    }
    let mut links: BTreeMap<u8, BTreeSet<u8>> = BTreeMap::new();
    for (i, d) in f.doors.iter().enumerate() {
        let at = format!("doors[{i}]");
        let [a, b] = d.rooms;
        let (Some(ra), Some(rb)) = (rects.get(&a), rects.get(&b)) else {
            e.push(format!("`{at}.rooms`: {a} or {b} is not a room"));
            continue;
        };
        if a == b {
            e.push(format!("`{at}.rooms`: a door joins two different rooms"));
        }
        if !(d.width > 0.0 && d.width.is_finite()) {
            e.push(format!("`{at}.width`: {} is not above 0", d.width));
        }
        if !inside(ra, d.x, d.y, 0.3) || !inside(rb, d.x, d.y, 0.3) {
            e.push(format!(
                "`{at}`: ({}, {}) is not on the wall between rooms {a} and {b}",
                d.x, d.y
            ));
        }
        if !map.is_free(d.x, d.y) {
            e.push(format!(
                "`{at}`: the doorway is not free ({})",
                cell_text(map, d.x, d.y)
            ));
        }
        links.entry(a).or_default().insert(b);
        links.entry(b).or_default().insert(a);
    }
    let mut names = BTreeSet::new();
    let mut footprints: BTreeMap<&str, [f64; 4]> = BTreeMap::new();
    for (i, fu) in f.furniture.iter().enumerate() {
        let at = format!("furniture[{i}]");
        if !names.insert(fu.name.as_str()) {
            e.push(format!("`{at}.name`: `{}` is used twice", fu.name));
        }
        match class_id(&fu.class).and_then(class) {
            Some(c) if c.has(role::FURNITURE) || c.has(role::CLOSED) => {}
            Some(_) => e.push(format!(
                "`{at}.class`: `{}` is movable, not furniture (list it under objects)",
                fu.class
            )),
            None => e.push(format!("`{at}.class`: unknown class `{}`", fu.class)),
        }
        let p = fu.footprint;
        match rects.get(&fu.room) {
            Some(r) if inside(r, p[0], p[1], 0.05) && inside(r, p[2], p[3], 0.05) => {}
            Some(_) => e.push(format!("`{at}.footprint`: not inside room {}", fu.room)),
            None => e.push(format!("`{at}.room`: {} is not a room", fu.room)),
        }
        if !(p[0] < p[2] && p[1] < p[3] && (0.0..=3.0).contains(&fu.top_z)) {
            e.push(format!(
                "`{at}`: footprint min not below max, or top_z outside 0-3 m"
            ));
        }
        footprints.insert(fu.name.as_str(), p);
    }
    for (i, o) in f.objects.iter().enumerate() {
        let at = format!("objects[{i}]");
        if !names.insert(o.name.as_str()) {
            e.push(format!("`{at}.name`: `{}` is used twice", o.name));
        }
        match class_id(&o.class).and_then(class) {
            Some(c) if c.has(role::FURNITURE) || c.has(role::CLOSED) => e.push(format!(
                "`{at}.class`: `{}` is furniture, not movable",
                o.class
            )),
            Some(_) => {}
            None => e.push(format!("`{at}.class`: unknown class `{}`", o.class)),
        }
        if !rects.values().any(|r| inside(r, o.x, o.y, 0.0)) {
            e.push(format!("`{at}`: ({}, {}) is in no room", o.x, o.y));
        }
        match &o.on {
            Some(name) => match footprints.get(name.as_str()) {
                Some(p) if inside(p, o.x, o.y, 0.05) => {}
                Some(_) => e.push(format!("`{at}.on`: ({}, {}) is not on `{name}`", o.x, o.y)),
                None => e.push(format!("`{at}.on`: no furniture `{name}`")),
            },
            None => {
                if !map.is_free(o.x, o.y) {
                    e.push(format!(
                        "`{at}`: on the floor but {}",
                        cell_text(map, o.x, o.y)
                    ));
                }
            }
        }
    }
    for (i, g) in f.goals.iter().enumerate() {
        let at = format!("goals[{i}]");
        let Some(fu) = f.furniture.iter().find(|fu| fu.name == g.location) else {
            e.push(format!("`{at}.location`: no furniture `{}`", g.location));
            continue;
        };
        let container = class_id(&fu.class)
            .and_then(class)
            .is_some_and(|c| c.has(role::CLOSED));
        match g.relation.as_str() {
            "on" if container => e.push(format!(
                "`{at}.relation`: `{}` is a closed container: use `inside`",
                g.location
            )),
            "inside" if !container => e.push(format!(
                "`{at}.relation`: `{}` is not a container: use `on`",
                g.location
            )),
            "on" | "inside" => {}
            other => e.push(format!("`{at}.relation`: `{other}`, want `on` or `inside`")),
        }
        let have = f
            .objects
            .iter()
            .filter(|o| class_id(&o.class) == class_id(&g.class))
            .count();
        if class_id(&g.class).is_none() {
            e.push(format!("`{at}.class`: unknown class `{}`", g.class));
        } else if g.count == 0 || usize::from(g.count) > have {
            e.push(format!(
                "`{at}.count`: {}, the site has {have} `{}`",
                g.count, g.class
            ));
        }
    }
    limit(&mut e, "goals", f.goals.len(), shared_types::MAX_GOALS);
    let mut spaces = BTreeSet::new();
    for (i, r) in f.robots.iter().enumerate() {
        let at = format!("robots[{i}]");
        if !spaces.insert(r.namespace.as_str()) || !r.namespace.starts_with('/') {
            e.push(format!(
                "`{at}.namespace`: `{}` is not a unique `/name`",
                r.namespace
            ));
        }
        if !map.is_free(r.x, r.y) {
            e.push(format!(
                "`{at}`: the start is not free ({})",
                cell_text(map, r.x, r.y)
            ));
        }
        if !rects.values().any(|rc| inside(rc, r.x, r.y, 0.0)) {
            e.push(format!("`{at}`: ({}, {}) is in no room", r.x, r.y));
        }
        for (j, q) in f.robots.iter().enumerate().take(i) {
            if (r.x - q.x).hypot(r.y - q.y) < 0.5 {
                e.push(format!("`{at}` starts within 0.5 m of `robots[{j}]`"));
            }
        }
    }
    // every room reachable from the first robot's room through the doors
    if let Some(start) = f.robots.first().and_then(|r| {
        rects
            .iter()
            .find(|(_, rc)| inside(rc, r.x, r.y, 0.0))
            .map(|(id, _)| *id)
    }) {
        let mut seen = BTreeSet::from([start]);
        let mut todo = vec![start];
        while let Some(r) = todo.pop() {
            for n in links.get(&r).into_iter().flatten() {
                if seen.insert(*n) {
                    todo.push(*n);
                }
            }
        }
        for id in ids.iter().filter(|id| !seen.contains(id)) {
            e.push(format!(
                "`rooms[{id}]`: no door path from robot 0's room {start}"
            ));
        }
    }
    e
}

impl Site {
    /// The summary `site check` prints.
    pub fn describe(&self) -> String {
        let m = &self.map;
        let (free, occ, unk) = m.count_in(m.extent().0, m.extent().1);
        format!(
            "site {}: map {} x {} cells at {} m ({} free, {} occupied, {} unknown), {} rooms, {} doors, {} furniture, {} objects, {} robots: ok",
            self.file.name,
            m.width,
            m.height,
            m.resolution,
            free,
            occ,
            unk,
            self.file.rooms.len(),
            self.file.doors.len(),
            self.file.furniture.len(),
            self.file.objects.len(),
            self.file.robots.len()
        )
    }
}
