//! A ROS `map_server` map: the YAML file (`image`, `resolution`,
//! `origin`, `negate`, `occupied_thresh`, `free_thresh`, `mode`) and its
//! PGM occupancy image (P5 binary or P2 text), read into free / occupied /
//! unknown cells, as `nav2_map_server` reads them (trinary mode). Errors
//! name the key, or the image and what is wrong with it.

use std::path::{Path, PathBuf};

/// One cell's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// Below `free_thresh`.
    Free,
    /// Above `occupied_thresh`.
    Occupied,
    /// Between the two.
    Unknown,
}

/// A loaded occupancy grid in the `map` frame (REP 105): cell (0, 0) is
/// the bottom-left of the image, at `origin`.
#[derive(Clone, Debug)]
pub struct OccupancyMap {
    /// The image it came from.
    pub image: PathBuf,
    /// Metres per cell.
    pub resolution: f64,
    /// Map-frame position of cell (0, 0)'s lower-left corner, metres.
    pub origin: [f64; 2],
    /// Cells across (x).
    pub width: usize,
    /// Cells up (y).
    pub height: usize,
    /// Row-major from the bottom row (y = 0) up.
    cells: Vec<Cell>,
}

impl OccupancyMap {
    /// The cell at map coordinates, if inside.
    pub fn cell_at(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let cx = ((x - self.origin[0]) / self.resolution).floor();
        let cy = ((y - self.origin[1]) / self.resolution).floor();
        if cx < 0.0 || cy < 0.0 || cx >= self.width as f64 || cy >= self.height as f64 {
            return None;
        }
        Some((cx as usize, cy as usize))
    }

    /// State of cell (x, y).
    pub fn get(&self, cx: usize, cy: usize) -> Cell {
        self.cells
            .get(cy * self.width + cx)
            .copied()
            .unwrap_or(Cell::Unknown)
    }

    /// Whether map coordinates fall on a free cell (outside the map: no).
    pub fn is_free(&self, x: f64, y: f64) -> bool {
        self.cell_at(x, y)
            .is_some_and(|(cx, cy)| self.get(cx, cy) == Cell::Free)
    }

    /// The map's extent: min and max corners, metres.
    pub fn extent(&self) -> ([f64; 2], [f64; 2]) {
        let max = [
            self.origin[0] + self.width as f64 * self.resolution,
            self.origin[1] + self.height as f64 * self.resolution,
        ];
        (self.origin, max)
    }

    /// A stable digest of the map as the agents use it: FNV-1a 32 over the
    /// resolution, origin, width, height and every cell's class (free,
    /// occupied, unknown), never 0. The brief carries it (`map_digest`,
    /// where 0 means "no site map") so an agent given another site's map
    /// refuses at start-up instead of planning on the wrong walls.
    pub fn digest(&self) -> u32 {
        const OFFSET: u32 = 0x811c_9dc5;
        const PRIME: u32 = 0x0100_0193;
        let mut h = OFFSET;
        let mut eat = |bytes: &[u8]| {
            for &b in bytes {
                h ^= u32::from(b);
                h = h.wrapping_mul(PRIME);
            }
        };
        eat(&self.resolution.to_le_bytes());
        eat(&self.origin[0].to_le_bytes());
        eat(&self.origin[1].to_le_bytes());
        eat(&(self.width as u64).to_le_bytes());
        eat(&(self.height as u64).to_le_bytes());
        for c in &self.cells {
            eat(&[match c {
                Cell::Free => 0,
                Cell::Occupied => 1,
                Cell::Unknown => 2,
            }]);
        }
        if h == 0 { 1 } else { h }
    }

    /// Each row's runs of occupied cells, `(row, first column, end
    /// column)` with the end exclusive: the map's obstacles as the
    /// simulator's walls and the agents' grid overlay both take them (each
    /// in its own float width), so they agree on what is solid.
    pub fn occupied_cell_runs(&self) -> Vec<(usize, usize, usize)> {
        let mut runs = Vec::new();
        for cy in 0..self.height {
            let mut cx = 0;
            while cx < self.width {
                if self.get(cx, cy) != Cell::Occupied {
                    cx += 1;
                    continue;
                }
                let start = cx;
                while cx < self.width && self.get(cx, cy) == Cell::Occupied {
                    cx += 1;
                }
                runs.push((cy, start, cx));
            }
        }
        runs
    }

    /// [`OccupancyMap::occupied_cell_runs`] as `[min_x, min_y, max_x,
    /// max_y]` boxes in metres (`map` frame).
    pub fn occupied_runs(&self) -> Vec<[f64; 4]> {
        let res = self.resolution;
        let [ox, oy] = self.origin;
        self.occupied_cell_runs()
            .into_iter()
            .map(|(cy, start, end)| {
                [
                    ox + start as f64 * res,
                    oy + cy as f64 * res,
                    ox + end as f64 * res,
                    oy + (cy + 1) as f64 * res,
                ]
            })
            .collect()
    }

    /// Sets one cell (the digest tests edit a loaded map).
    #[cfg(test)]
    fn set(&mut self, cx: usize, cy: usize, cell: Cell) {
        if cx < self.width
            && let Some(c) = self.cells.get_mut(cy * self.width + cx)
        {
            *c = cell;
        }
    }

    /// (free, occupied, unknown) cells inside the rectangle.
    pub fn count_in(&self, min: [f64; 2], max: [f64; 2]) -> (usize, usize, usize) {
        let (mut f, mut o, mut u) = (0, 0, 0);
        let lo = self.cell_at(min[0], min[1]);
        let hi = self.cell_at(max[0] - 1e-9, max[1] - 1e-9);
        if let (Some(lo), Some(hi)) = (lo, hi) {
            for cy in lo.1..=hi.1 {
                for cx in lo.0..=hi.0 {
                    match self.get(cx, cy) {
                        Cell::Free => f += 1,
                        Cell::Occupied => o += 1,
                        Cell::Unknown => u += 1,
                    }
                }
            }
        }
        (f, o, u)
    }
}

fn num(key: &str, v: &str) -> Result<f64, String> {
    v.trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .ok_or_else(|| format!("`{key}`: `{}` is not a finite number", v.trim()))
}

/// Reads the map YAML at `path` and its image.
pub fn load(path: &Path) -> Result<OccupancyMap, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut keys = std::collections::BTreeMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let Some((k, v)) = line.split_once(':') else {
            return Err(format!("line {}: `{line}` is not `key: value`", n + 1));
        };
        keys.insert(
            k.trim().to_string(),
            v.trim().trim_matches('"').trim_matches('\'').to_string(),
        );
    }
    let get = |k: &str| keys.get(k).ok_or_else(|| format!("`{k}` is missing"));
    let resolution = num("resolution", get("resolution")?)?;
    if resolution <= 0.0 {
        return Err(format!("`resolution`: {resolution} is not above 0"));
    }
    let origin: Vec<f64> = get("origin")?
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split(',')
        .map(|v| num("origin", v))
        .collect::<Result<_, _>>()?;
    if origin.len() != 3 {
        return Err(format!(
            "`origin`: {} values, want [x, y, yaw]",
            origin.len()
        ));
    }
    if origin[2].abs() > 1e-9 {
        return Err(format!(
            "`origin`: yaw {} is not supported (rotate the image instead)",
            origin[2]
        ));
    }
    let negate = keys.get("negate").map_or(Ok(0.0), |v| num("negate", v))? != 0.0;
    let occupied = keys
        .get("occupied_thresh")
        .map_or(Ok(0.65), |v| num("occupied_thresh", v))?;
    let free = keys
        .get("free_thresh")
        .map_or(Ok(0.25), |v| num("free_thresh", v))?;
    if !(0.0..=1.0).contains(&occupied) || !(0.0..=1.0).contains(&free) || free >= occupied {
        return Err(format!(
            "`free_thresh` {free} and `occupied_thresh` {occupied}: want 0 <= free < occupied <= 1"
        ));
    }
    if let Some(mode) = keys.get("mode").filter(|m| m.as_str() != "trinary") {
        return Err(format!("`mode`: `{mode}` is not supported (trinary only)"));
    }
    let image = path.parent().unwrap_or(Path::new(".")).join(get("image")?);
    let (width, height, maxval, pixels) = read_pgm(&image)?;
    let mut cells = vec![Cell::Unknown; width * height];
    for (i, &v) in pixels.iter().enumerate() {
        let (row, col) = (i / width, i % width);
        let shade = f64::from(v) / f64::from(maxval);
        let p = if negate { shade } else { 1.0 - shade };
        let cell = if p > occupied {
            Cell::Occupied
        } else if p < free {
            Cell::Free
        } else {
            Cell::Unknown
        };
        // image row 0 is the top of the map
        cells[(height - 1 - row) * width + col] = cell;
    }
    Ok(OccupancyMap {
        image,
        resolution,
        origin: [origin[0], origin[1]],
        width,
        height,
        cells,
    })
}

/// Reads a PGM (P5 or P2, maxval up to 65535): width, height, maxval, pixels.
fn read_pgm(path: &Path) -> Result<(usize, usize, u16, Vec<u16>), String> {
    let shown = path.display();
    let bytes = std::fs::read(path).map_err(|e| format!("image {shown}: {e}"))?;
    let mut pos = 0;
    let mut token = || -> Result<String, String> {
        loop {
            while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if pos < bytes.len() && bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
                continue;
            }
            break;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(format!("image {shown}: the header ends early"));
        }
        Ok(String::from_utf8_lossy(&bytes[start..pos]).into_owned())
    };
    let magic = token()?;
    let dim = |t: String, what: &str| {
        t.parse::<usize>()
            .ok()
            .filter(|&v| v > 0 && v <= 20_000)
            .ok_or_else(|| format!("image {shown}: {what} `{t}` is not 1-20000"))
    };
    let width = dim(token()?, "width")?;
    let height = dim(token()?, "height")?;
    let maxval = token()?
        .parse::<u16>()
        .ok()
        .filter(|&m| m > 0)
        .ok_or_else(|| format!("image {shown}: maxval is not 1-65535"))?;
    let n = width * height;
    let pixels: Vec<u16> = match magic.as_str() {
        "P5" => {
            let body = &bytes[(pos + 1).min(bytes.len())..];
            let wide = maxval > 255;
            let need = if wide { 2 * n } else { n };
            if body.len() < need {
                return Err(format!(
                    "image {shown}: {} bytes of pixels, {width} x {height} needs {need}",
                    body.len()
                ));
            }
            if wide {
                body[..need]
                    .chunks(2)
                    .map(|c| u16::from_be_bytes([c[0], c[1]]))
                    .collect()
            } else {
                body[..n].iter().map(|&b| u16::from(b)).collect()
            }
        }
        "P2" => {
            // no more than the file could hold: a header may claim anything
            let mut v = Vec::with_capacity(n.min(bytes.len() / 2));
            for i in 0..n {
                let t =
                    token().map_err(|_| format!("image {shown}: pixel {i} of {n} is missing"))?;
                v.push(
                    t.parse::<u16>()
                        .map_err(|_| format!("image {shown}: pixel {i} `{t}` is not a number"))?,
                );
            }
            v
        }
        other => return Err(format!("image {shown}: `{other}` is not a PGM (P5 or P2)")),
    };
    if let Some(i) = pixels.iter().position(|&p| p > maxval) {
        return Err(format!("image {shown}: pixel {i} is above maxval {maxval}"));
    }
    Ok((width, height, maxval, pixels))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn example() -> OccupancyMap {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../sites/example/map.yaml");
        load(&p).unwrap()
    }

    #[test]
    fn the_same_map_has_the_same_digest_and_one_cell_changes_it() {
        let (a, b) = (example(), example());
        assert_eq!(a.digest(), b.digest());
        assert_ne!(a.digest(), 0);
        let mut c = example();
        let (cx, cy) = c.cell_at(2.0, 2.0).unwrap();
        assert_eq!(c.get(cx, cy), Cell::Free);
        c.set(cx, cy, Cell::Occupied);
        assert_ne!(c.digest(), a.digest());
        // unknown is a class of its own, not "free"
        c.set(cx, cy, Cell::Unknown);
        assert_ne!(c.digest(), a.digest());
        c.set(cx, cy, Cell::Free);
        assert_eq!(c.digest(), a.digest());
        // where the map lies counts too
        let mut d = example();
        d.origin[0] += 0.05;
        assert_ne!(d.digest(), a.digest());
    }

    #[test]
    fn occupied_runs_cover_exactly_the_occupied_cells() {
        let m = example();
        let runs = m.occupied_runs();
        let cells: f64 = runs
            .iter()
            .map(|r| (r[2] - r[0]) * (r[3] - r[1]) / (m.resolution * m.resolution))
            .sum();
        let (_, occ, _) = m.count_in(m.extent().0, m.extent().1);
        assert_eq!(cells.round() as usize, occ);
    }
}
