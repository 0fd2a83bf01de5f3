//! A coarse occupancy grid of the floor plan, inflated by the robot radius:
//! the generator's reachability check and the scripted driver's planner.

use glam::Vec2;
use std::collections::VecDeque;

/// Grid cell edge, metres.
pub const CELL_M: f32 = 0.1;

/// An axis-aligned rectangle on the floor plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// Min corner.
    pub min: Vec2,
    /// Max corner.
    pub max: Vec2,
}

impl Rect {
    /// A rectangle from its centre and half extents.
    pub fn centred(c: Vec2, half: Vec2) -> Rect {
        Rect {
            min: c - half,
            max: c + half,
        }
    }

    /// Grows (or shrinks, for negative `d`) every side by `d`.
    pub fn inflate(&self, d: f32) -> Rect {
        Rect {
            min: self.min - Vec2::splat(d),
            max: self.max + Vec2::splat(d),
        }
    }

    /// Whether the point lies inside (borders included).
    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// Whether the two rectangles overlap with positive area.
    pub fn overlaps(&self, o: &Rect) -> bool {
        self.min.x < o.max.x && o.min.x < self.max.x && self.min.y < o.max.y && o.min.y < self.max.y
    }

    /// Planar distance from a point to the rectangle (0 inside).
    pub fn distance(&self, p: Vec2) -> f32 {
        let q = p.clamp(self.min, self.max);
        q.distance(p)
    }

    /// Centre point.
    pub fn centre(&self) -> Vec2 {
        (self.min + self.max) * 0.5
    }

    /// Half extents.
    pub fn half(&self) -> Vec2 {
        (self.max - self.min) * 0.5
    }
}

/// Free space for a robot's centre, on a regular grid.
#[derive(Clone, Debug)]
pub struct OccGrid {
    origin: Vec2,
    w: usize,
    h: usize,
    free: Vec<bool>,
}

impl OccGrid {
    /// Marks cells whose centre lies within `clearance` of any obstacle as blocked.
    pub fn build(bounds: Rect, obstacles: &[Rect], clearance: f32) -> OccGrid {
        let origin = bounds.min;
        let w = ((bounds.max.x - bounds.min.x) / CELL_M).ceil() as usize + 1;
        let h = ((bounds.max.y - bounds.min.y) / CELL_M).ceil() as usize + 1;
        let mut free = vec![true; w * h];
        for o in obstacles {
            let r = o.inflate(clearance);
            let x0 = ((r.min.x - origin.x) / CELL_M).floor().max(0.0) as usize;
            let y0 = ((r.min.y - origin.y) / CELL_M).floor().max(0.0) as usize;
            let x1 = (((r.max.x - origin.x) / CELL_M).ceil() as usize).min(w - 1);
            let y1 = (((r.max.y - origin.y) / CELL_M).ceil() as usize).min(h - 1);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let c = origin + Vec2::new(x as f32, y as f32) * CELL_M;
                    if o.distance(c) < clearance {
                        free[y * w + x] = false;
                    }
                }
            }
        }
        // The border of the grid is outside the house.
        for x in 0..w {
            free[x] = false;
            free[(h - 1) * w + x] = false;
        }
        for y in 0..h {
            free[y * w] = false;
            free[y * w + w - 1] = false;
        }
        OccGrid { origin, w, h, free }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.free.len()
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.free.is_empty()
    }

    /// The cell index of a point, if inside the grid.
    pub fn cell(&self, p: Vec2) -> Option<usize> {
        let x = ((p.x - self.origin.x) / CELL_M).round();
        let y = ((p.y - self.origin.y) / CELL_M).round();
        if x < 0.0 || y < 0.0 || x as usize >= self.w || y as usize >= self.h {
            return None;
        }
        Some(y as usize * self.w + x as usize)
    }

    /// Centre of a cell.
    pub fn point(&self, cell: usize) -> Vec2 {
        self.origin + Vec2::new((cell % self.w) as f32, (cell / self.w) as f32) * CELL_M
    }

    /// Whether a cell is free.
    pub fn is_free(&self, cell: usize) -> bool {
        self.free.get(cell).copied().unwrap_or(false)
    }

    /// Whether a point's cell is free.
    pub fn free_at(&self, p: Vec2) -> bool {
        self.cell(p).is_some_and(|c| self.is_free(c))
    }

    fn neighbours(&self, c: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let (x, y) = ((c % self.w) as i64, (c / self.w) as i64);
        const D: [(i64, i64, f32); 8] = [
            (1, 0, 1.0),
            (-1, 0, 1.0),
            (0, 1, 1.0),
            (0, -1, 1.0),
            (1, 1, 1.414),
            (1, -1, 1.414),
            (-1, 1, 1.414),
            (-1, -1, 1.414),
        ];
        D.iter().filter_map(move |&(dx, dy, cost)| {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= self.w as i64 || ny >= self.h as i64 {
                return None;
            }
            let n = ny as usize * self.w + nx as usize;
            // No corner cutting: both orthogonal neighbours must be free too.
            let a = y as usize * self.w + nx as usize;
            let b = ny as usize * self.w + x as usize;
            (self.free[n] && self.free[a] && self.free[b]).then_some((n, cost))
        })
    }

    /// Flood fill from a point: `true` for every cell a robot centred there can reach.
    pub fn reachable_from(&self, p: Vec2) -> Vec<bool> {
        let mut seen = vec![false; self.free.len()];
        let Some(start) = self.nearest_free(p) else {
            return seen;
        };
        let mut queue = VecDeque::new();
        seen[start] = true;
        queue.push_back(start);
        while let Some(c) = queue.pop_front() {
            for (n, _) in self.neighbours(c) {
                if !seen[n] {
                    seen[n] = true;
                    queue.push_back(n);
                }
            }
        }
        seen
    }

    /// The free cell nearest to a point (searching a small square around it).
    pub fn nearest_free(&self, p: Vec2) -> Option<usize> {
        let c = self.cell(p)?;
        if self.free[c] {
            return Some(c);
        }
        let (cx, cy) = ((c % self.w) as i64, (c / self.w) as i64);
        let mut best: Option<(f32, usize)> = None;
        for r in 1..8i64 {
            for dy in -r..=r {
                for dx in -r..=r {
                    let (x, y) = (cx + dx, cy + dy);
                    if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
                        continue;
                    }
                    let n = y as usize * self.w + x as usize;
                    if self.free[n] {
                        let d = self.point(n).distance(p);
                        if best.is_none_or(|(bd, _)| d < bd) {
                            best = Some((d, n));
                        }
                    }
                }
            }
            if best.is_some() {
                break;
            }
        }
        best.map(|(_, n)| n)
    }

    /// Whether any cell marked in `mask` lies within `radius` of `p`.
    pub fn any_within(&self, mask: &[bool], p: Vec2, radius: f32) -> bool {
        self.cells_within(p, radius).any(|c| mask[c])
    }

    fn cells_within(&self, p: Vec2, radius: f32) -> impl Iterator<Item = usize> + '_ {
        let r = (radius / CELL_M).ceil() as i64;
        let c = self.cell(p.clamp(
            self.origin,
            self.origin + Vec2::new((self.w - 1) as f32, (self.h - 1) as f32) * CELL_M,
        ));
        let (cx, cy) = c.map_or((0, 0), |c| ((c % self.w) as i64, (c / self.w) as i64));
        (-r..=r)
            .flat_map(move |dy| (-r..=r).map(move |dx| (cx + dx, cy + dy)))
            .filter_map(move |(x, y)| {
                if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
                    return None;
                }
                let n = y as usize * self.w + x as usize;
                (self.point(n).distance(p) <= radius).then_some(n)
            })
    }

    /// Shortest grid path (Dijkstra, 8-connected) from `from` to any free cell
    /// whose centre satisfies `goal`, smoothed by line of sight. `None` if unreachable.
    pub fn path(&self, from: Vec2, goal: impl Fn(Vec2) -> bool) -> Option<Vec<Vec2>> {
        let start = self.nearest_free(from)?;
        let mut dist = vec![f32::INFINITY; self.free.len()];
        let mut prev = vec![usize::MAX; self.free.len()];
        let mut heap = std::collections::BinaryHeap::new();
        dist[start] = 0.0;
        heap.push(Node(0.0, start));
        let mut end = None;
        while let Some(Node(d, c)) = heap.pop() {
            if d > dist[c] {
                continue;
            }
            if goal(self.point(c)) {
                end = Some(c);
                break;
            }
            for (n, cost) in self.neighbours(c) {
                let nd = d + cost;
                if nd < dist[n] {
                    dist[n] = nd;
                    prev[n] = c;
                    heap.push(Node(nd, n));
                }
            }
        }
        let mut c = end?;
        let mut cells = vec![c];
        while prev[c] != usize::MAX {
            c = prev[c];
            cells.push(c);
        }
        cells.reverse();
        let pts: Vec<Vec2> = cells.iter().map(|&c| self.point(c)).collect();
        Some(self.smooth(&pts))
    }

    fn line_free(&self, a: Vec2, b: Vec2) -> bool {
        let n = (a.distance(b) / (CELL_M * 0.5)).ceil().max(1.0) as usize;
        (0..=n).all(|i| self.free_at(a.lerp(b, i as f32 / n as f32)))
    }

    fn smooth(&self, pts: &[Vec2]) -> Vec<Vec2> {
        let mut out = Vec::new();
        let mut i = 0;
        while i + 1 < pts.len() {
            let mut j = pts.len() - 1;
            while j > i + 1 && !self.line_free(pts[i], pts[j]) {
                j -= 1;
            }
            out.push(pts[j]);
            i = j;
        }
        out
    }
}

#[derive(PartialEq)]
struct Node(f32, usize);
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Node {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}
