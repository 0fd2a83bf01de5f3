//! The building map as the executor needs it: the inflated grid plus the
//! rooms and static furniture of the brief, copied into fixed-size tables.
//! On a site (the brief's `map_digest` is not 0) the site's occupancy map,
//! read from the same file the HAL provider serves ([`SiteMap`]), is laid
//! over the grid: its occupied cells are walls the brief cannot carry.

use floorplan::grid::{Grid, GridError};
use shared_types::messages::{FurnitureInfo, RoomInfo};
use shared_types::validate::{Limits, Validate, WireError};
use shared_types::{MAX_FURNITURE, MAX_ROOMS, TaskBrief};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a brief cannot become a map.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MapError {
    /// The brief failed `validate()`.
    #[error("invalid task brief: {0}")]
    Invalid(#[from] WireError),
    /// The grid could not be built.
    #[error(transparent)]
    Grid(#[from] GridError),
    /// The site file could not be read or failed its check.
    #[error("--site: {0}")]
    Site(String),
    /// The brief comes from a site, and this agent was given none.
    #[error(
        "the brief comes from a site whose occupancy map (digest {digest:#010x}) this agent was \
         not given: pass --site FILE (the site file the HAL provider serves)"
    )]
    SiteNeeded {
        /// The brief's `map_digest`.
        digest: u32,
    },
    /// The site given is not the one the brief was made from.
    #[error(
        "--site {path}: its occupancy map has digest {file:#010x}, the brief's `map_digest` is \
         {brief:#010x}: not the map the HAL provider serves (same site file on every host?)"
    )]
    SiteMismatch {
        /// The site file given.
        path: String,
        /// The digest of its map.
        file: u32,
        /// The brief's `map_digest`.
        brief: u32,
    },
    /// A site was given, but the brief is a generated house's.
    #[error(
        "--site {path} was given, but the brief's `map_digest` is 0: this brief is a generated \
         house, not that site (drop --site, or run the provider on the site)"
    )]
    NotASite {
        /// The site file given.
        path: String,
    },
}

/// A site's occupancy map as an agent lays it over the brief's grid: what
/// a site has and the brief cannot carry (walls off room edges, pillars)
/// reaches the path planner this way. Read once at start-up.
#[derive(Debug, Clone, PartialEq)]
pub struct SiteMap {
    /// The site file it was read from (named in errors).
    pub path: PathBuf,
    /// Its map's digest (`OccupancyMap::digest`), checked against the
    /// brief's `map_digest`.
    pub digest: u32,
    /// The map's occupied cells, per-row runs `[min_x, min_y, max_x, max_y]`.
    occupied: Vec<[f32; 4]>,
}

impl SiteMap {
    /// Reads and checks the site file at `path` (`elhplan-site`), as the
    /// HAL provider serving it does.
    pub fn load(path: &Path) -> Result<SiteMap, MapError> {
        let site = elhplan_site::check(path).map_err(|e| MapError::Site(e.to_string()))?;
        Ok(SiteMap::of(&site, path))
    }

    /// The overlay of a site already read (the in-process runner has it).
    pub fn of(site: &elhplan_site::Site, path: &Path) -> SiteMap {
        SiteMap {
            path: path.to_path_buf(),
            digest: site.map.digest(),
            occupied: site
                .map
                .occupied_runs()
                .iter()
                .map(|r| r.map(|v| v as f32))
                .collect(),
        }
    }

    /// The occupied boxes, metres.
    pub fn occupied(&self) -> &[[f32; 4]] {
        &self.occupied
    }

    /// Whether this map may be laid over `brief`'s grid: the brief names a
    /// site map (`map_digest` not 0) and it is this one.
    pub fn check(&self, brief: &TaskBrief) -> Result<(), MapError> {
        let path = self.path.display().to_string();
        match brief.map_digest {
            0 => Err(MapError::NotASite { path }),
            d if d != self.digest => Err(MapError::SiteMismatch {
                path,
                file: self.digest,
                brief: d,
            }),
            _ => Ok(()),
        }
    }
}

/// Grid + rooms + furniture of one house. Built once at start-up.
#[derive(Debug, Clone)]
pub struct Map {
    /// Inflated occupancy grid.
    pub grid: Grid,
    rooms: heapless::Vec<RoomInfo, MAX_ROOMS>,
    furniture: heapless::Vec<FurnitureInfo, MAX_FURNITURE>,
    limits: Limits,
}

impl Map {
    /// Validates the brief and builds the grid (`res` m cells, obstacles
    /// inflated by the robot radius plus `clearance_m`). A brief from a
    /// site (`map_digest` not 0) needs [`Map::from_brief_with`].
    pub fn from_brief(brief: &TaskBrief, res: f32, clearance_m: f32) -> Result<Map, MapError> {
        Self::from_brief_with(brief, res, clearance_m, None)
    }

    /// Like [`Map::from_brief`], with `site`'s occupancy map laid over the
    /// grid. Refuses, naming both sides, when the brief's `map_digest` and
    /// `site` disagree: a site brief without a site, another site's map, a
    /// site for a generated house's brief.
    pub fn from_brief_with(
        brief: &TaskBrief,
        res: f32,
        clearance_m: f32,
        site: Option<&SiteMap>,
    ) -> Result<Map, MapError> {
        brief.validate(&Limits::MAX)?;
        let overlay = match site {
            Some(s) => {
                s.check(brief)?;
                s.occupied()
            }
            None if brief.map_digest != 0 => {
                return Err(MapError::SiteNeeded {
                    digest: brief.map_digest,
                });
            }
            None => &[],
        };
        let grid = Grid::from_brief_with(brief, res, clearance_m, overlay)?;
        let mut rooms = heapless::Vec::new();
        for r in brief.rooms.iter() {
            let _ = rooms.push(*r);
        }
        let mut furniture = heapless::Vec::new();
        for f in brief.furniture.iter() {
            let _ = furniture.push(*f);
        }
        Ok(Map {
            grid,
            rooms,
            furniture,
            limits: brief.limits(),
        })
    }

    /// The id ranges every message of this run is validated against.
    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// A room by id.
    pub fn room(&self, id: u8) -> Option<&RoomInfo> {
        self.rooms.get(id as usize)
    }

    /// Every room.
    pub fn rooms(&self) -> &[RoomInfo] {
        &self.rooms
    }

    /// The static furniture piece or closed container with this id.
    pub fn furniture(&self, id: u16) -> Option<&FurnitureInfo> {
        self.furniture.iter().find(|f| f.id == id)
    }

    /// The room containing a point (first match; rooms tile the house).
    pub fn room_at(&self, x: f32, y: f32) -> Option<u8> {
        self.rooms
            .iter()
            .find(|r| x >= r.min_x && x <= r.max_x && y >= r.min_y && y <= r.max_y)
            .map(|r| r.id)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use floorplan::GoalRegion;
    use floorplan::grid::BLOCKED;
    use shared_types::ClockMode;

    fn example_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../sites/example")
    }

    /// The example site copied to a fresh folder, with a wall drawn into
    /// its occupancy map only (the semantic file, hence the brief's rooms
    /// and furniture, unchanged): across the living room at y 1.9-2.1 from
    /// its west wall to x = 2.5.
    fn site_with_a_map_only_wall(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("elhplan-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["site.json", "map.yaml"] {
            std::fs::copy(example_dir().join(f), dir.join(f)).unwrap();
        }
        let pgm = std::fs::read(example_dir().join("map.pgm")).unwrap();
        let header = b"\n160 100\n255\n";
        let at = pgm.windows(header.len()).position(|w| w == header).unwrap() + header.len();
        let (mut out, res, h) = (pgm.clone(), 0.05, 100usize);
        for row in 0..h {
            let y = (h - 1 - row) as f64 * res + res / 2.0;
            for col in 0..160 {
                let x = col as f64 * res + res / 2.0;
                if (1.9..2.1).contains(&y) && x < 2.5 {
                    out[at + row * 160 + col] = 0;
                }
            }
        }
        std::fs::write(dir.join("map.pgm"), out).unwrap();
        dir.join("site.json")
    }

    fn goal() -> GoalRegion {
        GoalRegion::Point {
            x: 1.0,
            y: 3.0,
            tol: 0.1,
            room: None,
        }
    }

    #[test]
    fn a_path_goes_around_an_obstacle_that_is_only_in_the_occupancy_map() {
        let file = site_with_a_map_only_wall("overlay");
        let site = SiteMap::load(&file).unwrap();
        let checked = elhplan_site::check(&file).unwrap();
        let brief = checked.brief(ClockMode::Lockstep, 3000);
        assert_eq!(brief.map_digest, site.digest);
        // the brief alone (no overlay, digest cleared) goes straight through
        let mut house = brief.clone();
        house.map_digest = 0;
        let plain = Map::from_brief(&house, 0.1, 0.02).unwrap();
        let straight = floorplan::plan(&plain.grid, (1.0, 1.0), &goal()).unwrap();
        assert!(
            straight.iter().all(|p| (p.0 - 1.0).abs() < 0.2),
            "{straight:?}"
        );
        // with the site's map laid over, around the wall's open end
        let on = Map::from_brief_with(&brief, 0.1, 0.02, Some(&site)).unwrap();
        assert!(on.grid.flags_at(1.0, 2.0) & BLOCKED != 0);
        let around = floorplan::plan(&on.grid, (1.0, 1.0), &goal()).unwrap();
        assert!(
            around
                .iter()
                .all(|&(x, y)| on.grid.flags_at(x, y) & BLOCKED == 0)
        );
        let east = around.iter().map(|p| p.0).fold(f32::MIN, f32::max);
        assert!(east > 2.5 + 0.25, "{around:?}");
        let _ = std::fs::remove_dir_all(file.parent().unwrap());
    }

    #[test]
    fn a_site_brief_and_the_agents_site_must_agree() {
        let file = example_dir().join("site.json");
        let site = SiteMap::load(&file).unwrap();
        let brief = elhplan_site::check(&file)
            .unwrap()
            .brief(ClockMode::Lockstep, 3000);
        assert!(Map::from_brief_with(&brief, 0.1, 0.02, Some(&site)).is_ok());
        // a site brief, no --site
        let e = Map::from_brief(&brief, 0.1, 0.02).unwrap_err();
        assert_eq!(
            e,
            MapError::SiteNeeded {
                digest: brief.map_digest
            }
        );
        let text = e.to_string();
        assert!(
            text.contains(&format!("{:#010x}", brief.map_digest)),
            "{text}"
        );
        assert!(text.contains("--site FILE"), "{text}");
        // another site's map
        let mut other = brief.clone();
        other.map_digest = brief.map_digest ^ 0x5a5a;
        let e = Map::from_brief_with(&other, 0.1, 0.02, Some(&site)).unwrap_err();
        assert!(matches!(e, MapError::SiteMismatch { file, brief: b, .. }
                if file == site.digest && b == other.map_digest));
        let text = e.to_string();
        for part in [
            format!("{:#010x}", site.digest),
            format!("{:#010x}", other.map_digest),
            file.display().to_string(),
        ] {
            assert!(text.contains(&part), "{text} lacks {part}");
        }
        // a generated house's brief, with --site
        let mut house = brief.clone();
        house.map_digest = 0;
        let e = Map::from_brief_with(&house, 0.1, 0.02, Some(&site)).unwrap_err();
        assert!(matches!(e, MapError::NotASite { .. }));
        assert!(e.to_string().contains("generated house"), "{e}");
        // a site file that does not load names it
        let e = SiteMap::load(Path::new("/nonexistent/site.json")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/site.json"), "{e}");
    }
}
