//! Room coverage for `[goexplore]`: a coarse bitmap of the room, a cell
//! counts as seen once it was within sensor range and line of sight (walls
//! and tall furniture occlude) of the robot. Fixed size, allocation-free.

use floorplan::grid::{Grid, HARD, OCCLUDES};
use shared_types::messages::RoomInfo;
use shared_types::physical::SENSOR_RANGE_M;

/// Coverage cells per side at most.
const SIDE: usize = 48;
/// Smallest coverage cell, metres.
const MIN_CELL_M: f32 = 0.5;

/// Which parts of one room have been in view.
#[derive(Debug, Clone)]
pub struct Coverage {
    min_x: f32,
    min_y: f32,
    cell: f32,
    nx: usize,
    ny: usize,
    /// 0 = ignore (obstacle), 1 = unseen, 2 = seen.
    state: [[u8; SIDE]; SIDE],
    total: u32,
    seen: u32,
    last: (u64, f32, f32),
}

impl Default for Coverage {
    fn default() -> Self {
        Coverage {
            min_x: 0.0,
            min_y: 0.0,
            cell: 1.0,
            nx: 0,
            ny: 0,
            state: [[0; SIDE]; SIDE],
            total: 0,
            seen: 0,
            last: (u64::MAX, 0.0, 0.0),
        }
    }
}

impl Coverage {
    /// Starts covering `room`: cells on hard obstacles do not count.
    pub fn reset(&mut self, grid: &Grid, room: &RoomInfo) {
        let (w, h) = (room.max_x - room.min_x, room.max_y - room.min_y);
        self.cell = MIN_CELL_M.max(w / SIDE as f32).max(h / SIDE as f32);
        self.nx = ((w / self.cell).ceil() as usize).clamp(1, SIDE);
        self.ny = ((h / self.cell).ceil() as usize).clamp(1, SIDE);
        self.min_x = room.min_x;
        self.min_y = room.min_y;
        self.total = 0;
        self.seen = 0;
        self.last = (u64::MAX, 0.0, 0.0);
        for iy in 0..SIDE {
            for ix in 0..SIDE {
                let inside = ix < self.nx && iy < self.ny;
                let (x, y) = self.centre(ix, iy);
                let ok = inside && grid.flags_at(x, y) & HARD == 0;
                self.state[iy][ix] = u8::from(ok);
                self.total += u32::from(ok);
            }
        }
    }

    fn centre(&self, ix: usize, iy: usize) -> (f32, f32) {
        (
            self.min_x + (ix as f32 + 0.5) * self.cell,
            self.min_y + (iy as f32 + 0.5) * self.cell,
        )
    }

    /// Marks what is visible from `(x, y)`; cheap to call every tick (it
    /// only works when the tick changed and the robot moved).
    pub fn update(&mut self, grid: &Grid, x: f32, y: f32, tick: u64) {
        let (t, lx, ly) = self.last;
        if t == tick || (t != u64::MAX && (x - lx).hypot(y - ly) < 0.05) {
            return;
        }
        self.last = (tick, x, y);
        for iy in 0..self.ny {
            for ix in 0..self.nx {
                if self.state[iy][ix] != 1 {
                    continue;
                }
                let c = self.centre(ix, iy);
                if (c.0 - x).hypot(c.1 - y) <= SENSOR_RANGE_M
                    && grid.segment_clear((x, y), c, OCCLUDES)
                {
                    self.state[iy][ix] = 2;
                    self.seen += 1;
                }
            }
        }
    }

    /// Seen fraction of the countable cells (1.0 for an empty room).
    pub fn fraction(&self) -> f32 {
        if self.total == 0 {
            1.0
        } else {
            self.seen as f32 / self.total as f32
        }
    }

    /// Centre of the nearest unseen cell whose centre the robot may stand on.
    pub fn nearest_uncovered(&self, grid: &Grid, x: f32, y: f32) -> Option<(f32, f32)> {
        let mut best: Option<(f32, (f32, f32))> = None;
        for iy in 0..self.ny {
            for ix in 0..self.nx {
                if self.state[iy][ix] != 1 {
                    continue;
                }
                let c = self.centre(ix, iy);
                let free = grid
                    .cell_of(c.0, c.1)
                    .is_some_and(|cell| grid.is_free(cell));
                let d = (c.0 - x).hypot(c.1 - y);
                if free && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, c));
                }
            }
        }
        best.map(|(_, c)| c)
    }

    /// Stops counting the cell at `(x, y)` (its spot is unreachable).
    pub fn give_up(&mut self, x: f32, y: f32) {
        let ix = ((x - self.min_x) / self.cell).floor();
        let iy = ((y - self.min_y) / self.cell).floor();
        if ix < 0.0 || iy < 0.0 {
            return;
        }
        let (ix, iy) = (ix as usize, iy as usize);
        if ix < self.nx && iy < self.ny && self.state[iy][ix] == 1 {
            self.state[iy][ix] = 0;
            self.total = self.total.saturating_sub(1);
        }
    }
}
