//! Occupancy grid of the building, built once from the latched `TaskBrief`
//! (moved here from `agent-runtime`, unchanged, so the planner can share it).
//!
//! Walls are centred on room boundaries (`WALL_THICKNESS_M` thick) with door
//! gaps cut out; furniture and closed-container footprints are obstacles.
//! A site's occupancy map may add obstacles the brief cannot carry (a wall
//! off a room edge, a pillar): [`Grid::from_brief_with`] marks them as walls.
//! Every obstacle is inflated by the robot radius, so a path through free
//! cells is a path for the robot's centre. Building allocates; queries never do.

use shared_types::catalog;
use shared_types::physical::{ROBOT_RADIUS_M, WALL_THICKNESS_M};
use shared_types::{ClassId, TaskBrief};
use thiserror::Error;

/// Cell flag: part of a wall.
pub const WALL: u8 = 1 << 0;
/// Cell flag: under a furniture or container footprint.
pub const FURNITURE: u8 = 1 << 1;
/// Cell flag: outside every room.
pub const OUTSIDE: u8 = 1 << 2;
/// Cell flag: within the robot radius (plus clearance) of an obstacle.
pub const INFLATED: u8 = 1 << 3;
/// Cell flag: blocks the object sensor's line of sight (walls, tall furniture).
pub const OCCLUDES: u8 = 1 << 4;
/// Any of these makes a cell impassable for the robot's centre.
pub const BLOCKED: u8 = WALL | FURNITURE | OUTSIDE | INFLATED;
/// Physical obstacles, without inflation.
pub const HARD: u8 = WALL | FURNITURE | OUTSIDE;

/// Furniture taller than this hides what is behind it from the sensor.
const OCCLUDER_HEIGHT_M: f32 = 0.9;
/// Largest grid side, cells: bounds memory and A* time.
const MAX_SIDE: usize = 1024;

/// Why a grid cannot be built from a brief.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GridError {
    /// The brief has no rooms.
    #[error("the task brief has no rooms")]
    NoRooms,
    /// The house is too large for the chosen resolution.
    #[error("house of {w} x {h} cells exceeds {MAX_SIDE} per side")]
    TooLarge {
        /// Cells along x.
        w: usize,
        /// Cells along y.
        h: usize,
    },
    /// Cell size must be positive and finite.
    #[error("invalid cell size {0}")]
    BadResolution(f32),
}

/// A cell index `(ix, iy)`.
pub type Cell = (u16, u16);

/// The inflated occupancy grid.
#[derive(Debug, Clone)]
pub struct Grid {
    origin_x: f32,
    origin_y: f32,
    res: f32,
    w: usize,
    h: usize,
    flags: Vec<u8>,
}

impl Grid {
    /// Builds the grid of a brief with `res`-metre cells; obstacles are
    /// inflated by `ROBOT_RADIUS_M + clearance_m`.
    pub fn from_brief(brief: &TaskBrief, res: f32, clearance_m: f32) -> Result<Grid, GridError> {
        Self::from_brief_with(brief, res, clearance_m, &[])
    }

    /// Like [`Grid::from_brief`], with `overlay`'s boxes (`[min_x, min_y,
    /// max_x, max_y]`, metres: a site occupancy map's occupied cells) as
    /// walls: every cell a box overlaps blocks paths and the sensor's line of
    /// sight, and is inflated like any wall, door gaps included (the map is
    /// the building as measured). An empty overlay gives `from_brief`'s grid.
    pub fn from_brief_with(
        brief: &TaskBrief,
        res: f32,
        clearance_m: f32,
        overlay: &[[f32; 4]],
    ) -> Result<Grid, GridError> {
        if !(res.is_finite() && res > 0.01) {
            return Err(GridError::BadResolution(res));
        }
        let rooms: &[shared_types::messages::RoomInfo] = &brief.rooms;
        if rooms.is_empty() {
            return Err(GridError::NoRooms);
        }
        let margin = 2.0 * res;
        let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
        for r in rooms {
            x0 = x0.min(r.min_x);
            y0 = y0.min(r.min_y);
            x1 = x1.max(r.max_x);
            y1 = y1.max(r.max_y);
        }
        let (x0, y0) = (x0 - margin, y0 - margin);
        let w = ((x1 + margin - x0) / res).ceil() as usize;
        let h = ((y1 + margin - y0) / res).ceil() as usize;
        if w > MAX_SIDE || h > MAX_SIDE || w == 0 || h == 0 {
            return Err(GridError::TooLarge { w, h });
        }
        let mut g = Grid {
            origin_x: x0,
            origin_y: y0,
            res,
            w,
            h,
            flags: vec![OUTSIDE; w * h],
        };
        // Room interiors.
        for r in rooms {
            g.mark_rect(r.min_x, r.min_y, r.max_x, r.max_y, 0.0, |f| *f &= !OUTSIDE);
        }
        // Walls on every room edge (shared edges are marked twice, harmlessly).
        let t = WALL_THICKNESS_M * 0.5;
        for r in rooms {
            for (ax, ay, bx, by) in [
                (r.min_x, r.min_y, r.max_x, r.min_y),
                (r.min_x, r.max_y, r.max_x, r.max_y),
                (r.min_x, r.min_y, r.min_x, r.max_y),
                (r.max_x, r.min_y, r.max_x, r.max_y),
            ] {
                g.mark_rect(ax - t, ay - t, bx + t, by + t, 0.0, |f| {
                    *f |= WALL | OCCLUDES
                });
            }
        }
        // Door gaps: axis 0 = wall along x (gap spans x), axis 1 = along y.
        for d in brief.doors.iter() {
            let half = d.width * 0.5;
            let across = t + res;
            let (ax, ay, bx, by) = if d.axis == 0 {
                (d.x - half, d.y - across, d.x + half, d.y + across)
            } else {
                (d.x - across, d.y - half, d.x + across, d.y + half)
            };
            g.mark_rect(ax, ay, bx, by, 0.0, |f| *f &= !(WALL | OCCLUDES | OUTSIDE));
        }
        for f in brief.furniture.iter() {
            let tall = f.top_z > OCCLUDER_HEIGHT_M
                || catalog::class(ClassId(f.class)).is_some_and(|c| {
                    c.has(catalog::role::CLOSED) && c.half_extents[2] * 2.0 > OCCLUDER_HEIGHT_M
                });
            let add = if tall {
                FURNITURE | OCCLUDES
            } else {
                FURNITURE
            };
            g.mark_rect(f.min_x, f.min_y, f.max_x, f.max_y, res * 0.5, |c| *c |= add);
        }
        for b in overlay {
            g.mark_overlap(b, WALL | OCCLUDES);
        }
        g.inflate(ROBOT_RADIUS_M + clearance_m.max(0.0));
        Ok(g)
    }

    /// Marks every cell whose centre lies in the rect grown by `grow`.
    fn mark_rect(
        &mut self,
        ax: f32,
        ay: f32,
        bx: f32,
        by: f32,
        grow: f32,
        mut f: impl FnMut(&mut u8),
    ) {
        let (ax, bx) = (ax.min(bx) - grow, ax.max(bx) + grow);
        let (ay, by) = (ay.min(by) - grow, ay.max(by) + grow);
        let ix0 = ((ax - self.origin_x) / self.res - 0.5).ceil().max(0.0) as usize;
        let iy0 = ((ay - self.origin_y) / self.res - 0.5).ceil().max(0.0) as usize;
        let ix1 = ((bx - self.origin_x) / self.res - 0.5).floor();
        let iy1 = ((by - self.origin_y) / self.res - 0.5).floor();
        if ix1 < 0.0 || iy1 < 0.0 {
            return;
        }
        let ix1 = (ix1 as usize).min(self.w - 1);
        let iy1 = (iy1 as usize).min(self.h - 1);
        for iy in iy0..=iy1 {
            for ix in ix0..=ix1 {
                f(&mut self.flags[iy * self.w + ix]);
            }
        }
    }

    /// Adds `add` to every cell the box overlaps by more than a sliver (a
    /// box edge on a cell edge does not spill into the next cell); a box
    /// off the grid or not finite marks nothing.
    fn mark_overlap(&mut self, b: &[f32; 4], add: u8) {
        if !b.iter().all(|v| v.is_finite()) {
            return;
        }
        let eps = self.res * 1e-3;
        let fx0 = (b[0].min(b[2]) - self.origin_x + eps) / self.res;
        let fy0 = (b[1].min(b[3]) - self.origin_y + eps) / self.res;
        let fx1 = (b[0].max(b[2]) - self.origin_x - eps) / self.res;
        let fy1 = (b[1].max(b[3]) - self.origin_y - eps) / self.res;
        if fx1 < 0.0 || fy1 < 0.0 || fx0 >= self.w as f32 || fy0 >= self.h as f32 || fx1 < fx0 {
            return;
        }
        let (ix0, iy0) = (fx0.max(0.0) as usize, fy0.max(0.0) as usize);
        let ix1 = (fx1 as usize).min(self.w - 1);
        let iy1 = (fy1 as usize).min(self.h - 1);
        for iy in iy0..=iy1 {
            for ix in ix0..=ix1 {
                self.flags[iy * self.w + ix] |= add;
            }
        }
    }

    fn inflate(&mut self, radius: f32) {
        let r = (radius / self.res).ceil() as isize;
        let r2 = (radius / self.res).powi(2);
        let hard: Vec<bool> = self.flags.iter().map(|f| f & HARD != 0).collect();
        for iy in 0..self.h as isize {
            for ix in 0..self.w as isize {
                if !hard[iy as usize * self.w + ix as usize] {
                    continue;
                }
                for dy in -r..=r {
                    for dx in -r..=r {
                        if ((dx * dx + dy * dy) as f32) > r2 {
                            continue;
                        }
                        let (x, y) = (ix + dx, iy + dy);
                        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
                            self.flags[y as usize * self.w + x as usize] |= INFLATED;
                        }
                    }
                }
            }
        }
    }

    /// Cell size, metres.
    pub fn resolution(&self) -> f32 {
        self.res
    }

    /// Grid size in cells `(w, h)`.
    pub fn size(&self) -> (usize, usize) {
        (self.w, self.h)
    }

    /// The cell containing a world point, if inside the grid.
    pub fn cell_of(&self, x: f32, y: f32) -> Option<Cell> {
        let fx = (x - self.origin_x) / self.res;
        let fy = (y - self.origin_y) / self.res;
        if !(fx.is_finite() && fy.is_finite()) || fx < 0.0 || fy < 0.0 {
            return None;
        }
        let (ix, iy) = (fx as usize, fy as usize);
        (ix < self.w && iy < self.h).then_some((ix as u16, iy as u16))
    }

    /// World coordinates of a cell centre.
    pub fn centre(&self, c: Cell) -> (f32, f32) {
        (
            self.origin_x + (c.0 as f32 + 0.5) * self.res,
            self.origin_y + (c.1 as f32 + 0.5) * self.res,
        )
    }

    /// Flags of a cell; out-of-grid cells read as `OUTSIDE`.
    pub fn flags(&self, c: Cell) -> u8 {
        let (x, y) = (c.0 as usize, c.1 as usize);
        if x < self.w && y < self.h {
            self.flags[y * self.w + x]
        } else {
            OUTSIDE
        }
    }

    /// Flags at a world point.
    pub fn flags_at(&self, x: f32, y: f32) -> u8 {
        self.cell_of(x, y).map_or(OUTSIDE, |c| self.flags(c))
    }

    /// Whether the robot's centre may be in this cell.
    pub fn is_free(&self, c: Cell) -> bool {
        self.flags(c) & BLOCKED == 0
    }

    /// Whether no cell with any of `mask` lies on the segment (sampled at
    /// quarter cells). Allocation-free.
    pub fn segment_clear(&self, a: (f32, f32), b: (f32, f32), mask: u8) -> bool {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = (dx * dx + dy * dy).sqrt();
        let steps = ((len / (self.res * 0.25)).ceil() as usize).max(1);
        (0..=steps).all(|i| {
            let t = i as f32 / steps as f32;
            self.flags_at(a.0 + dx * t, a.1 + dy * t) & mask == 0
        })
    }

    /// The free cell nearest to `c` within `max_r` cells (ring search), for
    /// starts and goals that fall on an inflated cell.
    pub fn nearest_free(&self, c: Cell, max_r: u16) -> Option<Cell> {
        if self.is_free(c) {
            return Some(c);
        }
        let (cx, cy) = (c.0 as i32, c.1 as i32);
        let mut best: Option<(i32, Cell)> = None;
        for r in 1..=max_r as i32 {
            for dy in -r..=r {
                for dx in -r..=r {
                    if dx.abs() != r && dy.abs() != r {
                        continue;
                    }
                    let (x, y) = (cx + dx, cy + dy);
                    if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
                        continue;
                    }
                    let cell = (x as u16, y as u16);
                    let d = dx * dx + dy * dy;
                    if self.is_free(cell) && best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, cell));
                    }
                }
            }
            if best.is_some() {
                break;
            }
        }
        best.map(|(_, c)| c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testmaps::two_rooms;

    #[test]
    fn walls_doors_and_inflation() {
        let brief = two_rooms(true);
        let g = Grid::from_brief(&brief, 0.1, 0.02).unwrap();
        // Middle of a room is free; the shared wall at x = 5 is blocked away
        // from the door (door at y = 2).
        assert!(g.is_free(g.cell_of(2.5, 2.0).unwrap()));
        assert!(g.flags_at(5.0, 0.5) & WALL != 0);
        // The door gap itself is passable for the robot's centre.
        assert!(g.is_free(g.cell_of(5.0, 2.0).unwrap()));
        // Close to a wall (closer than the radius) is inflated.
        assert!(!g.is_free(g.cell_of(0.15, 2.0).unwrap()));
        // Outside the house.
        assert_eq!(g.flags_at(-5.0, -5.0), OUTSIDE);
    }

    #[test]
    fn an_overlay_box_is_a_wall_inflated_like_one() {
        let brief = two_rooms(true);
        // a 0.2 m pillar in the middle of room 0, and a sliver (one 5 cm
        // map cell) that touches grid cells only at their edges elsewhere
        let pillar = [2.4, 1.9, 2.6, 2.1];
        let g = Grid::from_brief_with(&brief, 0.1, 0.02, &[pillar]).unwrap();
        let plain = Grid::from_brief(&brief, 0.1, 0.02).unwrap();
        assert_eq!(plain.flags_at(2.5, 2.0) & HARD, 0);
        assert_eq!(g.flags_at(2.5, 2.0) & (WALL | OCCLUDES), WALL | OCCLUDES);
        // inflated by the robot radius plus clearance, as walls are
        // (the pillar's top row of cells is centred at 2.05: 2.25 is 0.2 m
        // off, inside the robot radius 0.25 + 0.02; 2.45 is 0.4 m off)
        assert!(!g.is_free(g.cell_of(2.5, 2.25).unwrap()));
        assert!(g.is_free(g.cell_of(2.5, 2.45).unwrap()));
        // a box on cell edges marks the cells under it, not their neighbours
        let edge = Grid::from_brief_with(&brief, 0.1, 0.02, &[[1.9, 0.9, 2.0, 1.0]]).unwrap();
        let (x0, y0) = edge.centre(edge.cell_of(1.95, 0.95).unwrap());
        assert!(edge.flags_at(x0, y0) & WALL != 0);
        assert_eq!(edge.flags_at(x0 + 0.1, y0) & WALL, 0);
        assert_eq!(edge.flags_at(x0, y0 + 0.1) & WALL, 0);
        // off the grid or not finite: nothing, no panic
        let odd = Grid::from_brief_with(
            &brief,
            0.1,
            0.02,
            &[[-50.0, -50.0, -40.0, -40.0], [f32::NAN, 0.0, 1.0, 1.0]],
        )
        .unwrap();
        assert_eq!(odd.flags, plain.flags);
        // an empty overlay is the brief's grid, cell for cell
        let empty = Grid::from_brief_with(&brief, 0.1, 0.02, &[]).unwrap();
        assert_eq!(empty.flags, plain.flags);
    }

    #[test]
    fn an_empty_brief_is_an_error_not_a_panic() {
        assert_eq!(
            Grid::from_brief(&TaskBrief::default(), 0.1, 0.0).unwrap_err(),
            GridError::NoRooms
        );
        assert!(matches!(
            Grid::from_brief(&two_rooms(true), f32::NAN, 0.0),
            Err(GridError::BadResolution(_))
        ));
    }
}
