//! The floor plan: which room kinds, room rectangles of the two layout
//! families, door gaps between linked rooms, and wall pieces with the gaps
//! cut out.

use super::{Door, Room};
use crate::grid::Rect;
use glam::Vec2;
use shared_types::catalog::RoomKind;
use shared_types::physical::{DOOR_WIDTH_M, WALL_THICKNESS_M};

/// Rooms, doors and walls of one layout attempt, before furniture.
pub(super) struct FloorPlan {
    /// Rooms in plan order.
    pub(super) rooms: Vec<Room>,
    /// Door gaps.
    pub(super) doors: Vec<Door>,
    /// Wall pieces.
    pub(super) walls: Vec<Rect>,
    /// Outer bounds, 0.5 m beyond the outer walls.
    pub(super) bounds: Rect,
}

/// Room kinds a seed picks when the file leaves them open: always the rooms
/// the goal needs, a bedroom, kitchen and living room, then random others.
pub(crate) fn choose_rooms(rng: &mut fastrand::Rng, needed: &[RoomKind]) -> Vec<RoomKind> {
    let n = rng.usize(5..=8);
    let mut rooms: Vec<RoomKind> = Vec::new();
    for k in
        needed
            .iter()
            .copied()
            .chain([RoomKind::Bedroom, RoomKind::Kitchen, RoomKind::Livingroom])
    {
        if !rooms.contains(&k) {
            rooms.push(k);
        }
    }
    while rooms.len() < n {
        rooms.push(RoomKind::ALL[rng.usize(..RoomKind::ALL.len())]);
    }
    rng.shuffle(&mut rooms);
    rooms
}

/// `n` room sizes in `lo..hi`, scaled so their sum lies in `total`, to 0.1 m.
fn sizes(rng: &mut fastrand::Rng, n: usize, lo: f32, hi: f32, total: (f32, f32)) -> Vec<f32> {
    let mut v: Vec<f32> = (0..n).map(|_| lo + rng.f32() * (hi - lo)).collect();
    let sum: f32 = v.iter().sum();
    let scale = if sum < total.0 {
        total.0 / sum
    } else if sum > total.1 {
        total.1 / sum
    } else {
        1.0
    };
    for s in &mut v {
        *s = (*s * scale * 10.0).round() / 10.0;
    }
    v
}

/// Running sums from 0: the grid lines of the plan.
fn prefix(v: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0];
    let mut acc = 0.0;
    for s in v {
        acc += s;
        out.push(acc);
    }
    out
}

/// A grid cell of the plan: (column, row).
type Cell = (usize, usize);

/// Lays out rooms (family 0: a 2xN ring; 1: an L-shaped chain), doors and walls.
pub(super) fn floor_plan(rng: &mut fastrand::Rng, kinds: &[RoomKind], family: u8) -> FloorPlan {
    let n = kinds.len();
    // cells: (col, row) per room, and door pairs
    let (cells, links, cols, rows): (Vec<Cell>, Vec<(usize, usize)>, usize, usize) = if family == 0
    {
        let nc = n.div_ceil(2);
        let top = n - nc;
        let mut cells: Vec<(usize, usize)> = (0..nc).map(|c| (c, 0)).collect();
        cells.extend((0..top).map(|c| (c, 1)));
        let mut links: Vec<(usize, usize)> = (0..nc - 1).map(|c| (c, c + 1)).collect();
        links.extend((0..top.saturating_sub(1)).map(|c| (nc + c, nc + c + 1)));
        links.push((0, nc));
        if top > 1 {
            links.push((top - 1, nc + top - 1));
        }
        (cells, links, nc, 2)
    } else {
        let k = n.div_ceil(2);
        let up = n - k;
        let mut cells: Vec<(usize, usize)> = (0..k).map(|c| (c, 0)).collect();
        cells.extend((1..=up).map(|r| (0, r)));
        let mut links: Vec<(usize, usize)> = (0..k - 1).map(|c| (c, c + 1)).collect();
        links.push((0, k));
        links.extend((0..up.saturating_sub(1)).map(|r| (k + r, k + r + 1)));
        (cells, links, k, up + 1)
    };
    let xs = prefix(&sizes(rng, cols, 4.6, 7.0, (16.0, 24.0)));
    let ys = prefix(&sizes(
        rng,
        rows,
        4.6,
        6.4,
        if rows > 2 { (12.0, 24.0) } else { (9.0, 13.0) },
    ));
    let rect = |(c, r): (usize, usize)| Rect {
        min: Vec2::new(xs[c], ys[r]),
        max: Vec2::new(xs[c + 1], ys[r + 1]),
    };
    let rooms: Vec<Room> = kinds
        .iter()
        .zip(&cells)
        .map(|(&kind, &cell)| Room {
            kind,
            rect: rect(cell),
        })
        .collect();
    let index_of = |cell: (usize, usize)| cells.iter().position(|&c| c == cell);
    let mut doors = Vec::new();
    for &(a, b) in &links {
        let (ca, cb) = (cells[a], cells[b]);
        let (ra, rb) = (rooms[a].rect, rooms[b].rect);
        let margin = 0.9 + DOOR_WIDTH_M / 2.0;
        let (axis, centre) = if ca.1 == cb.1 {
            // side by side: the wall runs along y at x = shared edge
            let x = ra.max.x.min(rb.max.x).max(ra.min.x.max(rb.min.x));
            let (lo, hi) = (
                ra.min.y.max(rb.min.y) + margin,
                ra.max.y.min(rb.max.y) - margin,
            );
            (1u8, Vec2::new(x, lo + rng.f32() * (hi - lo)))
        } else {
            let y = if ca.1 < cb.1 { ra.max.y } else { rb.max.y };
            let (lo, hi) = (
                ra.min.x.max(rb.min.x) + margin,
                ra.max.x.min(rb.max.x) - margin,
            );
            (0u8, Vec2::new(lo + rng.f32() * (hi - lo), y))
        };
        doors.push(Door {
            rooms: [a as u8, b as u8],
            axis,
            centre,
        });
    }
    // walls: every cell side; interior ones once (right and top sides).
    let t = WALL_THICKNESS_M / 2.0;
    let mut walls = Vec::new();
    let add_segment =
        |walls: &mut Vec<Rect>, vertical: bool, at: f32, a: f32, b: f32, gap: Option<f32>| {
            let mut pieces = vec![(a - t, b + t)];
            if let Some(g) = gap {
                pieces = vec![
                    (a - t, g - DOOR_WIDTH_M / 2.0),
                    (g + DOOR_WIDTH_M / 2.0, b + t),
                ];
            }
            for (lo, hi) in pieces {
                if hi - lo < 1e-3 {
                    continue;
                }
                walls.push(if vertical {
                    Rect {
                        min: Vec2::new(at - t, lo),
                        max: Vec2::new(at + t, hi),
                    }
                } else {
                    Rect {
                        min: Vec2::new(lo, at - t),
                        max: Vec2::new(hi, at + t),
                    }
                });
            }
        };
    let door_between = |a: usize, b: usize| {
        doors
            .iter()
            .find(|d| {
                (d.rooms[0] as usize == a && d.rooms[1] as usize == b)
                    || (d.rooms[0] as usize == b && d.rooms[1] as usize == a)
            })
            .map(|d| d.centre)
    };
    for (i, &(c, r)) in cells.iter().enumerate() {
        let rr = rooms[i].rect;
        // left
        if c == 0 || index_of((c - 1, r)).is_none() {
            add_segment(&mut walls, true, rr.min.x, rr.min.y, rr.max.y, None);
        }
        // right
        match index_of((c + 1, r)) {
            Some(j) => {
                let gap = door_between(i, j).map(|d| d.y);
                add_segment(&mut walls, true, rr.max.x, rr.min.y, rr.max.y, gap);
            }
            None => add_segment(&mut walls, true, rr.max.x, rr.min.y, rr.max.y, None),
        }
        // bottom
        if r == 0 || index_of((c, r - 1)).is_none() {
            add_segment(&mut walls, false, rr.min.y, rr.min.x, rr.max.x, None);
        }
        // top
        match index_of((c, r + 1)) {
            Some(j) => {
                let gap = door_between(i, j).map(|d| d.x);
                add_segment(&mut walls, false, rr.max.y, rr.min.x, rr.max.x, gap);
            }
            None => add_segment(&mut walls, false, rr.max.y, rr.min.x, rr.max.x, None),
        }
    }
    let bounds = Rect {
        min: Vec2::new(xs[0], ys[0]),
        max: Vec2::new(xs[cols], ys[rows]),
    }
    .inflate(0.5);
    FloorPlan {
        rooms,
        doors,
        walls,
        bounds,
    }
}
