//! Broad phase: which shapes and robots are near enough to a robot to matter.
//!
//! Everything a robot interacts with is short range (IR rays reach 15 cm
//! beyond the sensors, contacts a few millimetres), so uniform grids keep the
//! cost of a step linear in the number of robots:
//!
//! * [`StaticGrid`]: the fixed shapes of a round, each registered in every
//!   cell within `reach` of its bounding box, so one cell lookup at a robot's
//!   position returns every shape within `reach` of it, without duplicates.
//! * [`RobotGrid`]: the robots bucketed by cell, rebuilt every control step;
//!   a query scans the 3 x 3 cells around a point. It needs no bounds, which
//!   the unbounded flocking arena requires.

use crate::geometry::{Aabb, floor};

/// Fixed shapes bucketed by cell (compressed rows: `starts[c]..starts[c+1]`
/// indexes `items`).
#[derive(Clone, Debug, Default)]
pub(crate) struct StaticGrid {
    origin: [f64; 2],
    cell: f64,
    /// 1 / `cell`.
    inverse_cell: f64,
    nx: usize,
    ny: usize,
    /// `nx` and `ny` as floats, for the bounds test of a lookup.
    width: f64,
    height: f64,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl StaticGrid {
    /// Buckets shapes given by their bounding boxes so that
    /// [`near`](Self::near) returns every shape within `reach` of a point.
    pub fn new(aabbs: &[Aabb], reach: f64, cell: f64) -> StaticGrid {
        if aabbs.is_empty() {
            return StaticGrid { cell, inverse_cell: 1.0 / cell, starts: vec![0], ..StaticGrid::default() };
        }
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for b in aabbs {
            lo = [lo[0].min(b[0] - reach), lo[1].min(b[1] - reach)];
            hi = [hi[0].max(b[2] + reach), hi[1].max(b[3] + reach)];
        }
        let nx = (((hi[0] - lo[0]) / cell).ceil() as usize).max(1);
        let ny = (((hi[1] - lo[1]) / cell).ceil() as usize).max(1);
        let mut grid = StaticGrid {
            origin: lo,
            cell,
            inverse_cell: 1.0 / cell,
            nx,
            ny,
            width: nx as f64,
            height: ny as f64,
            starts: vec![0; nx * ny + 1],
            items: Vec::new(),
        };
        // Two passes: count per cell, then fill.
        let ranges: Vec<_> = aabbs.iter().map(|b| grid.cell_range(b, reach)).collect();
        for &(x0, x1, y0, y1) in &ranges {
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    grid.starts[iy * nx + ix + 1] += 1;
                }
            }
        }
        for c in 0..nx * ny {
            grid.starts[c + 1] += grid.starts[c];
        }
        let mut fill = grid.starts.clone();
        grid.items = vec![0; grid.starts[nx * ny] as usize];
        for (i, &(x0, x1, y0, y1)) in ranges.iter().enumerate() {
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    let slot = &mut fill[iy * nx + ix];
                    grid.items[*slot as usize] = i as u32;
                    *slot += 1;
                }
            }
        }
        grid
    }

    fn cell_range(&self, b: &Aabb, reach: f64) -> (usize, usize, usize, usize) {
        let ix = |x: f64| (((x - self.origin[0]) / self.cell).floor().max(0.0) as usize).min(self.nx - 1);
        let iy = |y: f64| (((y - self.origin[1]) / self.cell).floor().max(0.0) as usize).min(self.ny - 1);
        (ix(b[0] - reach), ix(b[2] + reach), iy(b[1] - reach), iy(b[3] + reach))
    }

    /// Indices of the shapes whose bounding box is within the grid's reach of
    /// `p` (and possibly a few more, up to one cell diagonal further).
    #[inline]
    pub fn near(&self, p: [f64; 2]) -> &[u32] {
        // A point that rounding puts in a neighbouring cell is still within
        // a hair of it, and the reach its shapes were registered with has
        // that hair to spare (the world adds 1e-6).
        let fx = (p[0] - self.origin[0]) * self.inverse_cell;
        let fy = (p[1] - self.origin[1]) * self.inverse_cell;
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.width && fy < self.height) {
            return &[];
        }
        // In range, so the conversions are exact truncations (through u32:
        // fewer instructions than to usize).
        let c = fy as u32 as usize * self.nx + fx as u32 as usize;
        match (self.starts.get(c), self.starts.get(c + 1)) {
            (Some(&a), Some(&b)) => self.items.get(a as usize..b as usize).unwrap_or(&[]),
            _ => &[],
        }
    }
}

/// Robots sorted by grid cell. Robots that interact (within the cell size of
/// each other) are always in neighbouring cells.
///
/// Cells are those of side `cell` from the origin, wherever the robots are.
/// While the robots' cells span a box of at most [`DENSE_CELLS_PER_ROBOT`]
/// cells a robot (a crowded bounded arena), the box's cells are counted out
/// in one array (a counting sort: linear in robots and cells, and a query is
/// three slices); beyond that (robots strewn over an unbounded arena) the
/// robots are sorted by cell key and a query searches them. Both list a
/// query's robots in the same order: by row, then column, then index.
#[derive(Clone, Debug, Default)]
pub(crate) struct RobotGrid {
    cell: f64,
    /// Whether the dense layout (`origin`, `nx`, `ny`, `starts`, `items`)
    /// holds the robots, rather than `entries`.
    dense: bool,
    /// Column and row of the dense box's first cell, and its columns and
    /// rows.
    origin: (i64, i64),
    nx: usize,
    ny: usize,
    /// The robots of cell c (row major in the box) are
    /// `items[starts[c]..starts[c + 1]]`, in index order.
    starts: Vec<u32>,
    items: Vec<u32>,
    /// Each robot's (column, row), for the rebuild.
    coords: Vec<(i64, i64, u32)>,
    /// (cell key, robot index), sorted, when the box is too sparse.
    entries: Vec<(u64, u32)>,
}

/// Largest box of cells, per robot (plus a constant), laid out densely.
const DENSE_CELLS_PER_ROBOT: usize = 16;
const DENSE_CELLS_EXTRA: usize = 256;

/// Cell coordinates packed into a sortable key: row major, rows of 2^32.
fn key(ix: i64, iy: i64) -> u64 {
    (((iy as i32 as u32) ^ 0x8000_0000) as u64) << 32 | ((ix as i32 as u32) ^ 0x8000_0000) as u64
}

impl RobotGrid {
    /// Sorts the robots at `positions` (`None`: no body) into cells of side
    /// `cell`.
    pub fn rebuild(&mut self, cell: f64, positions: impl Iterator<Item = Option<[f64; 2]>>) {
        self.cell = cell;
        self.coords.clear();
        let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
        for (i, p) in positions.enumerate() {
            if let Some(p) = p {
                let (ix, iy) = self.coords(p);
                lo = (lo.0.min(ix), lo.1.min(iy));
                hi = (hi.0.max(ix), hi.1.max(iy));
                self.coords.push((ix, iy, i as u32));
            }
        }
        let robots = self.coords.len();
        let span = |a: i64, b: i64| usize::try_from(b.saturating_sub(a)).ok().and_then(|d| d.checked_add(1));
        let cells = if robots == 0 {
            Some((0, 0))
        } else {
            span(lo.0, hi.0).zip(span(lo.1, hi.1)).filter(|&(nx, ny)| {
                nx.checked_mul(ny).is_some_and(|c| c <= DENSE_CELLS_PER_ROBOT * robots + DENSE_CELLS_EXTRA)
            })
        };
        self.dense = cells.is_some();
        if let Some((nx, ny)) = cells {
            (self.origin, self.nx, self.ny) = (lo, nx, ny);
            self.starts.clear();
            self.starts.resize(nx * ny + 1, 0);
            for &(ix, iy, _) in &self.coords {
                self.starts[(iy - lo.1) as usize * nx + (ix - lo.0) as usize + 1] += 1;
            }
            for c in 1..self.starts.len() {
                self.starts[c] += self.starts[c - 1];
            }
            // Fill each cell from its start, robots in index order; `starts`
            // is left shifted by one cell and restored below.
            self.items.clear();
            self.items.resize(robots, 0);
            for &(ix, iy, i) in &self.coords {
                let c = (iy - lo.1) as usize * nx + (ix - lo.0) as usize;
                self.items[self.starts[c] as usize] = i;
                self.starts[c] += 1;
            }
            for c in (1..self.starts.len()).rev() {
                self.starts[c] = self.starts[c - 1];
            }
            self.starts[0] = 0;
        } else {
            self.entries.clear();
            self.entries.extend(self.coords.iter().map(|&(ix, iy, i)| (key(ix, iy), i)));
            self.entries.sort_unstable();
        }
    }

    fn coords(&self, p: [f64; 2]) -> (i64, i64) {
        (floor(p[0] / self.cell), floor(p[1] / self.cell))
    }

    /// Appends to `out` every robot in the 3 x 3 cells around `p`: a superset
    /// of the robots within one cell size of `p`.
    pub fn near(&self, p: [f64; 2], out: &mut Vec<u32>) {
        let (ix, iy) = self.coords(p);
        if self.dense {
            for [a, b] in self.dense_ranges(ix, iy) {
                // A row holds a robot or two: pushes cost less than a copy.
                for &i in &self.items[a as usize..b as usize] {
                    out.push(i);
                }
            }
            return;
        }
        self.sorted_near(ix, iy, out);
    }

    /// The ranges of `items` holding the robots of the 3 x 3 cells around
    /// cell (ix, iy) in the dense layout, row by row (empty rows, and
    /// columns, outside the box).
    fn dense_ranges(&self, ix: i64, iy: i64) -> [[u32; 2]; 3] {
        let mut ranges = [[0; 2]; 3];
        if self.nx == 0 || self.ny == 0 {
            return ranges; // no robot: no box
        }
        let (x0, y0) = self.origin;
        // The columns ix - 1..=ix + 1 within the box, as offsets.
        let (first, last) = ((ix - 1).max(x0) - x0, (ix + 1).min(x0 + self.nx as i64 - 1) - x0);
        if first > last {
            return ranges;
        }
        for (r, y) in ((iy - 1).max(y0)..=(iy + 1).min(y0 + self.ny as i64 - 1)).enumerate() {
            let row = (y - y0) as usize * self.nx;
            ranges[r] = [self.starts[row + first as usize], self.starts[row + last as usize + 1]];
        }
        ranges
    }

    /// [`near`](Self::near) of the sorted layout, around cell (ix, iy).
    fn sorted_near(&self, ix: i64, iy: i64, out: &mut Vec<u32>) {
        for y in iy - 1..=iy + 1 {
            let (lo, hi) = (key(ix - 1, y), key(ix + 1, y));
            let start = self.entries.partition_point(|e| e.0 < lo);
            for e in &self.entries[start..] {
                if e.0 > hi {
                    break;
                }
                out.push(e.1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn dist_to_aabb(p: [f64; 2], b: &Aabb) -> f64 {
        let dx = (b[0] - p[0]).max(p[0] - b[2]).max(0.0);
        let dy = (b[1] - p[1]).max(p[1] - b[3]).max(0.0);
        dx.hypot(dy)
    }

    proptest! {
        #[test]
        fn static_grid_finds_everything_within_reach(
            boxes in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0, 0.0f64..0.5, 0.0f64..0.5), 0..30),
            points in prop::collection::vec((-3.0f64..3.0, -3.0f64..3.0), 1..50),
        ) {
            let aabbs: Vec<Aabb> = boxes.iter().map(|&(x, y, w, h)| [x, y, x + w, y + h]).collect();
            let grid = StaticGrid::new(&aabbs, 0.22, 0.1);
            for (x, y) in points {
                let near = grid.near([x, y]);
                let mut sorted = near.to_vec();
                sorted.dedup();
                prop_assert_eq!(sorted.len(), near.len(), "duplicates");
                for (i, b) in aabbs.iter().enumerate() {
                    if dist_to_aabb([x, y], b) <= 0.22 {
                        prop_assert!(near.contains(&(i as u32)), "missed shape {} at ({}, {})", i, x, y);
                    }
                }
            }
        }

        /// The dense layout and the sorted one list the same robots in the
        /// same order (the world's contacts depend on it).
        #[test]
        fn both_robot_grids_list_the_same_robots_in_order(
            robots in prop::collection::vec(prop::option::weighted(0.9, (-3.0f64..3.0, -3.0f64..3.0)), 0..80),
            cell in 0.1f64..1.0,
            probes in prop::collection::vec((-4.0f64..4.0, -4.0f64..4.0), 1..20),
            far in 0usize..2,
        ) {
            let mut robots: Vec<Option<[f64; 2]>> = robots.into_iter().map(|r| r.map(|(x, y)| [x, y])).collect();
            if far == 1 && !robots.is_empty() {
                // One robot far away makes the box too sparse for the dense layout.
                robots[0] = Some([1e4, -1e4]);
            }
            let mut grid = RobotGrid::default();
            grid.rebuild(cell, robots.iter().copied());
            // Both layouts are exercised: a box of at most 13 x 13 cells is
            // dense, one spanning 1e4 m is not.
            if far == 0 && cell >= 0.5 {
                prop_assert!(grid.dense);
            }
            if far == 1 && robots.iter().flatten().count() >= 2 {
                prop_assert!(!grid.dense);
            }
            let mut sorted = grid.clone();
            sorted.dense = false;
            sorted.entries = grid.coords.iter().map(|&(ix, iy, i)| (key(ix, iy), i)).collect();
            sorted.entries.sort_unstable();
            let points = robots.iter().flatten().copied().chain(probes.iter().map(|&(x, y)| [x, y]));
            for p in points {
                let (mut a, mut b) = (Vec::new(), Vec::new());
                grid.near(p, &mut a);
                sorted.near(p, &mut b);
                prop_assert_eq!(a, b);
            }
        }

        #[test]
        fn robot_grid_finds_every_neighbour(
            robots in prop::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 1..80),
            cell in 0.1f64..1.0,
        ) {
            let mut grid = RobotGrid::default();
            grid.rebuild(cell, robots.iter().map(|&(x, y)| Some([x, y])));
            let mut out = Vec::new();
            for &(x, y) in &robots {
                out.clear();
                grid.near([x, y], &mut out);
                for (j, &(a, b)) in robots.iter().enumerate() {
                    if (a - x).hypot(b - y) <= cell {
                        prop_assert!(out.contains(&(j as u32)));
                    }
                }
            }
        }
    }
}
