//! The 2D navigation map and A* paths.
//!
//! A cell is an obstacle when any box of the scene reaches into the robot's height band above it
//! (from 2 cm to 1.5 m); obstacles are then inflated by the robot's radius (every cell whose centre
//! lies within the radius of an obstacle cell's centre is blocked). A* runs on 8-connected cells
//! with the octile distance; ties are broken on the cell index, so paths are deterministic.

use crate::world::Placed;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Heights (m) a box must reach into to be an obstacle for the base.
const BAND: (f64, f64) = (0.02, 1.5);

/// A uniform 2D grid over a rectangle of the floor: cells addressed row-major (x fastest).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Grid2 {
    pub origin: [f64; 2],
    pub resolution: f64,
    pub dims: [usize; 2],
}

impl Grid2 {
    /// The grid of `resolution` cells covering `min`..`max`.
    pub fn new(min: [f64; 2], max: [f64; 2], resolution: f64) -> Self {
        let dims = [((max[0] - min[0]) / resolution).ceil() as usize, ((max[1] - min[1]) / resolution).ceil() as usize];
        Grid2 { origin: min, resolution, dims }
    }

    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1]
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cell holding `p`, if it is on the grid.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<usize> {
        let x = ((p[0] - self.origin[0]) / self.resolution).floor();
        let y = ((p[1] - self.origin[1]) / self.resolution).floor();
        (x >= 0.0 && y >= 0.0 && (x as usize) < self.dims[0] && (y as usize) < self.dims[1])
            .then(|| x as usize + self.dims[0] * y as usize)
    }

    /// The centre of cell `i`.
    pub fn center(&self, i: usize) -> [f64; 2] {
        let (x, y) = (i % self.dims[0], i / self.dims[0]);
        [self.origin[0] + (x as f64 + 0.5) * self.resolution, self.origin[1] + (y as f64 + 0.5) * self.resolution]
    }
}

/// An inflated 2D obstacle grid.
#[derive(Clone, Debug)]
pub struct NavMap {
    pub grid: Grid2,
    /// Blocked cells (obstacles and their inflation), row-major (x fastest).
    pub blocked: Vec<bool>,
}

/// A path: the cells' centres from start to goal, and its length.
#[derive(Clone, Debug, PartialEq)]
pub struct Path {
    pub points: Vec<[f64; 2]>,
    pub length: f64,
}

impl NavMap {
    /// Builds the map of `boxes` over the rectangle `min`..`max`, inflated by `radius`.
    pub fn new(boxes: &[Placed], min: [f64; 2], max: [f64; 2], resolution: f64, radius: f64) -> Self {
        let grid = Grid2::new(min, max, resolution);
        let dims = grid.dims;
        let mut obstacle = vec![false; grid.len()];
        let half = resolution / 2.0;
        for b in boxes {
            let (lo, hi) = b.aabb();
            if hi[2] < BAND.0 || lo[2] > BAND.1 {
                continue;
            }
            let cx = |v: f64| ((v - min[0]) / resolution).floor();
            let cy = |v: f64| ((v - min[1]) / resolution).floor();
            let (x0, x1) = (cx(lo[0]).max(0.0) as usize, (cx(hi[0]).min(dims[0] as f64 - 1.0)).max(-1.0));
            let (y0, y1) = (cy(lo[1]).max(0.0) as usize, (cy(hi[1]).min(dims[1] as f64 - 1.0)).max(-1.0));
            if x1 < 0.0 || y1 < 0.0 {
                continue;
            }
            let turn = libm::sincos(b.yaw);
            for y in y0..=y1 as usize {
                for x in x0..=x1 as usize {
                    let c = [
                        min[0] + (x as f64 + 0.5) * resolution,
                        min[1] + (y as f64 + 0.5) * resolution,
                        f64::midpoint(lo[2], hi[2]),
                    ];
                    if b.contains_turned(c, [half, half, 0.0], turn) {
                        obstacle[x + dims[0] * y] = true;
                    }
                }
            }
        }
        // Inflate: a disc of the robot's radius around every obstacle cell.
        let r = (radius / resolution).ceil() as i64;
        let disc: Vec<(i64, i64)> = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64).sqrt() * resolution <= radius)
            .collect();
        let mut blocked = obstacle.clone();
        for y in 0..dims[1] as i64 {
            for x in 0..dims[0] as i64 {
                if !obstacle[x as usize + dims[0] * y as usize] {
                    continue;
                }
                for &(dx, dy) in &disc {
                    let (u, v) = (x + dx, y + dy);
                    if u >= 0 && v >= 0 && (u as usize) < dims[0] && (v as usize) < dims[1] {
                        blocked[u as usize + dims[0] * v as usize] = true;
                    }
                }
            }
        }
        NavMap { grid, blocked }
    }

    /// Whether a robot centred at `p` is free of obstacles.
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        self.grid.cell_of(p).is_some_and(|i| !self.blocked[i])
    }

    /// The shortest 8-connected path from `from` to `to`, or `None` if either end is blocked or
    /// no path joins them.
    pub fn path(&self, from: [f64; 2], to: [f64; 2]) -> Option<Path> {
        let (s, g) = (self.grid.cell_of(from)?, self.grid.cell_of(to)?);
        if self.blocked[s] || self.blocked[g] {
            return None;
        }
        let Grid2 { resolution, dims, .. } = self.grid;
        let w = dims[0];
        let n = self.blocked.len();
        let h = |i: usize| {
            let (dx, dy) = ((i % w).abs_diff(g % w) as f64, (i / w).abs_diff(g / w) as f64);
            (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)) * resolution
        };
        // Costs as integer micrometres, so the heap's order is total and exact.
        let um = |v: f64| (v * 1e6).round() as u64;
        let mut g_cost = vec![u64::MAX; n];
        let mut came = vec![usize::MAX; n];
        let mut open = BinaryHeap::new();
        g_cost[s] = 0;
        open.push(Reverse((um(h(s)), s)));
        let step = [um(resolution), um(resolution * std::f64::consts::SQRT_2)];
        while let Some(Reverse((_, i))) = open.pop() {
            if i == g {
                break;
            }
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let (u, v) = (x + dx, y + dy);
                if u < 0 || v < 0 || u as usize >= w || v as usize >= dims[1] {
                    continue;
                }
                let j = u as usize + w * v as usize;
                if self.blocked[j] {
                    continue;
                }
                // No corner cutting: a diagonal needs both side cells free.
                if dx != 0
                    && dy != 0
                    && (self.blocked[u as usize + w * y as usize] || self.blocked[x as usize + w * v as usize])
                {
                    continue;
                }
                let c = g_cost[i] + step[(dx != 0 && dy != 0) as usize];
                if c < g_cost[j] {
                    g_cost[j] = c;
                    came[j] = i;
                    open.push(Reverse((c + um(h(j)), j)));
                }
            }
        }
        if g_cost[g] == u64::MAX {
            return None;
        }
        let mut cells = vec![g];
        while *cells.last().unwrap() != s {
            cells.push(came[*cells.last().unwrap()]);
        }
        cells.reverse();
        let mut points: Vec<[f64; 2]> = cells.iter().map(|&i| self.grid.center(i)).collect();
        points[0] = from;
        *points.last_mut().unwrap() = to;
        let length = points.windows(2).map(|p| libm::hypot(p[1][0] - p[0][0], p[1][1] - p[0][1])).sum();
        Some(Path { points, length })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(min: [f64; 3], max: [f64; 3]) -> Placed {
        Placed::from_box(&crate::world::BoxSpec { name: String::new(), min, max })
    }

    #[test]
    fn paths_go_around_walls_and_blocked_goals_are_refused() {
        // A 10 × 6 m room with a wall across it, open at its top end.
        let boxes = vec![wall([4.9, 0.0, 0.0], [5.1, 4.5, 2.0])];
        let m = NavMap::new(&boxes, [0.0, 0.0], [10.0, 6.0], 0.1, 0.35);
        let p = m.path([1.0, 1.0], [9.0, 1.0]).unwrap();
        // Round the wall's inflated end (y = 4.5 + 0.35): at least twice the straight line there.
        let around = 2.0 * libm::hypot(4.0, 4.85 - 1.0);
        assert!(p.length > around - 0.05 && p.length < around * 1.05, "must go round the wall: {}", p.length);
        assert!(p.points.iter().all(|q| m.is_free(*q)));
        // The goal inside the wall's inflation is blocked.
        assert!(m.path([1.0, 1.0], [5.3, 2.0]).is_none());
        assert!(!m.is_free([5.3, 2.0]));
        // Close the gap: no path.
        let boxes = vec![wall([4.9, 0.0, 0.0], [5.1, 6.0, 2.0])];
        let m = NavMap::new(&boxes, [0.0, 0.0], [10.0, 6.0], 0.1, 0.35);
        assert!(m.path([1.0, 1.0], [9.0, 1.0]).is_none());
        // A straight corridor: the path is straight and as long as the distance.
        let p = m.path([1.0, 1.0], [1.0, 5.0]).unwrap();
        assert!((p.length - 4.0).abs() < 0.11, "{}", p.length);
    }

    #[test]
    fn boxes_above_the_base_are_no_obstacle() {
        let boxes = vec![wall([4.0, 0.0, 1.6], [6.0, 6.0, 2.0])];
        let m = NavMap::new(&boxes, [0.0, 0.0], [10.0, 6.0], 0.1, 0.35);
        assert!(m.is_free([5.0, 3.0]));
    }
}
