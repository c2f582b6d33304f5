//! Exact 3D ray traversal of the grid (Amanatides & Woo): every cell a segment crosses, in order,
//! each exactly once. Segments are first clipped to the grid's box, so a ray that starts or ends
//! outside still marks the cells it crosses inside. The number of steps is fixed in advance (the
//! Manhattan distance between the first and last cell), so rounding can never make the walk run
//! past its end or loop.

use super::geometry::GridGeometry;

/// Where a segment met the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Clip {
    /// The whole segment is inside the grid: the last cell visited holds the end point.
    Inside,
    /// The end point lies outside the grid: the cells visited are those inside, the end is not.
    EndOutside,
    /// The segment does not cross the grid at all; nothing was visited.
    Missed,
}

/// Parameter values along a segment are fixed-point integers, `2^-40` of the segment per unit,
/// so that the walk's inner loop is integer compares and conditional moves.
const T_ONE: f64 = (1u64 << 40) as f64;
const T_NEVER: u64 = u64::MAX;

/// `x.floor() as i64` for a finite `x` of magnitude below 2^62, without a call into libm.
#[inline(always)]
fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i - ((i as f64) > x) as i64
}

/// The cell (clamped to the grid) at parameter `t` of the segment `a + t·d` (grid coordinates).
#[inline(always)]
fn cell_at(g: &GridGeometry, a: [f64; 3], d: [f64; 3], t: f64) -> [i64; 3] {
    let c = |i: usize| floor_i64(a[i] + t * d[i]).clamp(0, g.dims[i] as i64 - 1);
    [c(0), c(1), c(2)]
}

/// A prepared walk along a segment: the first cell, and per axis the step direction, the
/// parameter of the next boundary, the parameter between boundaries, and the steps left.
#[derive(Clone, Copy, Debug)]
pub struct Walk {
    pub start: [u32; 3],
    /// The last cell of the walk.
    pub end: [u32; 3],
    pub step: [i32; 3],
    pub clip: Clip,
    tx: u64,
    ty: u64,
    tz: u64,
    dx: u64,
    dy: u64,
    dz: u64,
    rx: u32,
    ry: u32,
    rz: u32,
}

/// The walks of many segments from one start point (a sweep's rays from its sensor): what they
/// share is computed once.
#[derive(Clone, Copy, Debug)]
pub struct Walker<'g> {
    g: &'g GridGeometry,
    /// 1 / resolution, and the start point in grid coordinates.
    inv: f64,
    a: [f64; 3],
    a_inside: bool,
}

impl<'g> Walker<'g> {
    /// Walks from `from` (world coordinates, metres, finite).
    pub fn new(g: &'g GridGeometry, from: [f64; 3]) -> Self {
        // Grid coordinates: one unit per cell, the grid occupies [0, dims).
        let inv = 1.0 / g.resolution;
        let o = g.origin;
        let a = [(from[0] - o[0]) * inv, (from[1] - o[1]) * inv, (from[2] - o[2]) * inv];
        Walker { g, inv, a, a_inside: g.contains_grid(a) }
    }

    /// Prepares the walk to `to` (finite), or `None` if the segment misses the grid.
    #[inline]
    pub fn walk(&self, to: [f64; 3]) -> Option<Walk> {
        Walk::prepared(self.g, self.a, self.a_inside, self.inv, to)
    }
}

impl Walk {
    /// Prepares the walk of the segment `from → to` (world coordinates, metres, both finite),
    /// or returns `None` if it misses the grid.
    #[inline]
    pub fn new(g: &GridGeometry, from: [f64; 3], to: [f64; 3]) -> Option<Walk> {
        Walker::new(g, from).walk(to)
    }

    #[inline]
    fn prepared(g: &GridGeometry, a: [f64; 3], a_inside: bool, inv: f64, to: [f64; 3]) -> Option<Walk> {
        let o = g.origin;
        let b = [(to[0] - o[0]) * inv, (to[1] - o[1]) * inv, (to[2] - o[2]) * inv];
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let dims = [g.dims[0] as f64, g.dims[1] as f64, g.dims[2] as f64];

        // Clip the parameter range [0, 1] to the box (slab method). A segment with both ends
        // inside (most rays of a sweep) keeps [0, 1]: the slabs give exactly that, so skip them.
        let (t0, t1, end_inside) = if a_inside && g.contains_grid(b) {
            (0.0, 1.0, true)
        } else {
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            for i in 0..3 {
                if d[i] == 0.0 {
                    if a[i] < 0.0 || a[i] >= dims[i] {
                        return None;
                    }
                } else {
                    let (mut lo, mut hi) = ((0.0 - a[i]) / d[i], (dims[i] - a[i]) / d[i]);
                    if lo > hi {
                        std::mem::swap(&mut lo, &mut hi);
                    }
                    t0 = t0.max(lo);
                    t1 = t1.min(hi);
                }
            }
            if t0 > t1 {
                return None;
            }
            (t0, t1, t1 >= 1.0 && g.contains_grid(b))
        };
        let start = cell_at(g, a, d, t0);
        let end = cell_at(g, a, d, if end_inside { 1.0 } else { t1 });
        let mut step = [0i32; 3];
        let mut t_max = [T_NEVER; 3];
        let mut t_delta = [T_NEVER; 3];
        let mut remaining = [0u32; 3];
        // Fixed point, saturating far beyond any value the walk can reach (and 0 for NaN).
        let fix = |t: f64| (t.max(0.0) * T_ONE).min((1u64 << 62) as f64) as i64 as u64;
        // Without branches on the signs of the direction (they are a coin toss from ray to ray):
        // an axis the segment does not move along has no steps, and its parameters are unused.
        for i in 0..3 {
            let (pos, neg) = (d[i] > 0.0, d[i] < 0.0);
            step[i] = pos as i32 - neg as i32;
            // 1/|d| is exactly −1/d for d < 0; the next boundary is the cell's upper face for
            // d > 0, its lower face for d < 0.
            t_delta[i] = fix(1.0 / d[i].abs());
            let boundary = (start[i] + pos as i64) as f64;
            t_max[i] = fix((boundary - a[i]) / d[i]);
            // Rounding at a clipped start can put the start cell a step beyond the end on one
            // axis; such an axis then has nothing left to walk.
            remaining[i] = ((end[i] - start[i]) * step[i] as i64).max(0) as u32;
            t_max[i] = if remaining[i] == 0 { T_NEVER } else { t_max[i] };
        }
        let last = |i: usize| (start[i] + remaining[i] as i64 * step[i] as i64) as u32;
        Some(Walk {
            start: [start[0] as u32, start[1] as u32, start[2] as u32],
            end: [last(0), last(1), last(2)],
            step,
            clip: if end_inside { Clip::Inside } else { Clip::EndOutside },
            tx: t_max[0],
            ty: t_max[1],
            tz: t_max[2],
            dx: t_delta[0],
            dy: t_delta[1],
            dz: t_delta[2],
            rx: remaining[0],
            ry: remaining[1],
            rz: remaining[2],
        })
    }

    /// Steps left in all.
    #[inline]
    pub fn len(&self) -> u32 {
        self.rx + self.ry + self.rz
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The axis of the next step (the one whose next boundary comes first among those with
    /// steps left; ties to the lower axis). Call only while `len() > 0`. Written with selects,
    /// not branches: the choice is data-dependent and would defeat branch prediction.
    #[inline(always)]
    pub fn next_axis(&mut self) -> usize {
        let axis = if self.tx <= self.ty {
            if self.tx <= self.tz {
                0
            } else {
                2
            }
        } else if self.ty <= self.tz {
            1
        } else {
            2
        };
        match axis {
            0 => {
                self.rx -= 1;
                self.tx = if self.rx == 0 { T_NEVER } else { self.tx + self.dx };
            }
            1 => {
                self.ry -= 1;
                self.ty = if self.ry == 0 { T_NEVER } else { self.ty + self.dy };
            }
            _ => {
                self.rz -= 1;
                self.tz = if self.rz == 0 { T_NEVER } else { self.tz + self.dz };
            }
        }
        axis
    }

    /// Like `next_axis`, returning the value of `deltas` for the axis stepped.
    #[inline(always)]
    pub fn next_delta(&mut self, deltas: [isize; 3]) -> isize {
        deltas[self.next_axis()]
    }
}

/// Walks the cells crossed by the segment `from → to` (world coordinates, metres), calling
/// `visit(x, y, z)` for each, in order from `from`. Both points must be finite.
pub fn traverse(g: &GridGeometry, from: [f64; 3], to: [f64; 3], mut visit: impl FnMut(u32, u32, u32)) -> Clip {
    let Some(mut w) = Walk::new(g, from, to) else { return Clip::Missed };
    let mut cur = w.start.map(|v| v as i32);
    visit(cur[0] as u32, cur[1] as u32, cur[2] as u32);
    for _ in 0..w.len() {
        let axis = w.next_axis();
        cur[axis] += w.step[axis];
        visit(cur[0] as u32, cur[1] as u32, cur[2] as u32);
    }
    w.clip
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geom() -> GridGeometry {
        GridGeometry::new([0.0, 0.0, 0.0], 0.1, [10, 10, 10]).unwrap()
    }

    fn cells(from: [f64; 3], to: [f64; 3]) -> (Vec<[u32; 3]>, Clip) {
        let mut v = Vec::new();
        let c = traverse(&geom(), from, to, |x, y, z| v.push([x, y, z]));
        (v, c)
    }

    #[test]
    fn axis_aligned_ray_crosses_each_cell_once() {
        let (v, c) = cells([0.05, 0.05, 0.05], [0.95, 0.05, 0.05]);
        assert_eq!(c, Clip::Inside);
        assert_eq!(v, (0..10).map(|x| [x, 0, 0]).collect::<Vec<_>>());
    }

    #[test]
    fn diagonal_ray_is_face_connected_and_ends_in_the_end_cell() {
        let (v, _) = cells([0.05, 0.02, 0.31], [0.87, 0.66, 0.04]);
        assert_eq!(v[0], [0, 0, 3]);
        assert_eq!(*v.last().unwrap(), [8, 6, 0]);
        assert_eq!(v.len(), 1 + 8 + 6 + 3);
        for w in v.windows(2) {
            let dist: i64 = (0..3).map(|i| (w[0][i] as i64 - w[1][i] as i64).abs()).sum();
            assert_eq!(dist, 1, "{:?} -> {:?}", w[0], w[1]);
        }
        // Each crossed cell really meets the segment: check the cell of a dense sample.
        let (a, b) = ([0.05, 0.02, 0.31], [0.87, 0.66, 0.04]);
        for k in 0..=1000 {
            let t = k as f64 / 1000.0;
            let p: Vec<u32> = (0..3).map(|i| ((a[i] + t * (b[i] - a[i])) / 0.1).floor() as u32).collect();
            assert!(v.contains(&[p[0], p[1], p[2]]), "sample {p:?} not visited");
        }
    }

    #[test]
    fn rays_are_clipped_to_the_grid() {
        let (v, c) = cells([-0.5, 0.05, 0.05], [0.35, 0.05, 0.05]);
        assert_eq!(c, Clip::Inside);
        assert_eq!(v, (0..4).map(|x| [x, 0, 0]).collect::<Vec<_>>());
        let (v, c) = cells([0.55, 0.05, 0.05], [3.0, 0.05, 0.05]);
        assert_eq!(c, Clip::EndOutside);
        assert_eq!(v, (5..10).map(|x| [x, 0, 0]).collect::<Vec<_>>());
        let (v, c) = cells([-1.0, -1.0, 0.5], [-0.5, 2.0, 0.5]);
        assert_eq!(c, Clip::Missed);
        assert!(v.is_empty());
    }

    #[test]
    fn a_point_ray_visits_its_cell() {
        let (v, c) = cells([0.42, 0.42, 0.42], [0.42, 0.42, 0.42]);
        assert_eq!((v, c), (vec![[4, 4, 4]], Clip::Inside));
    }
}
