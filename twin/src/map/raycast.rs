//! Exact 3D ray traversal of the grid (Amanatides & Woo): every cell a segment crosses, in order,
//! each exactly once. Segments are first clipped to the grid's box, so a ray that starts or ends
//! outside still marks the cells it crosses inside. The number of steps is fixed in advance (the
//! Manhattan distance between the first and last cell), so rounding can never make the walk run
//! past its end or loop.

use super::grid::GridGeometry;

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

/// Walks the cells crossed by the segment `from → to` (world coordinates, metres), calling
/// `visit(x, y, z)` for each, in order from `from`. Both points must be finite.
pub fn traverse(g: &GridGeometry, from: [f64; 3], to: [f64; 3], mut visit: impl FnMut(u32, u32, u32)) -> Clip {
    // Grid coordinates: one unit per cell, the grid occupies [0, dims).
    let inv = 1.0 / g.resolution;
    let a = [(from[0] - g.origin[0]) * inv, (from[1] - g.origin[1]) * inv, (from[2] - g.origin[2]) * inv];
    let b = [(to[0] - g.origin[0]) * inv, (to[1] - g.origin[1]) * inv, (to[2] - g.origin[2]) * inv];
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let dims = [g.dims[0] as f64, g.dims[1] as f64, g.dims[2] as f64];

    // Clip the parameter range [0, 1] to the box (slab method).
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for i in 0..3 {
        if d[i] == 0.0 {
            if a[i] < 0.0 || a[i] >= dims[i] {
                return Clip::Missed;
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
        return Clip::Missed;
    }
    let end_inside = t1 >= 1.0 && g.contains_grid(b);
    let clip = if end_inside { Clip::Inside } else { Clip::EndOutside };

    let cell_at = |t: f64| -> [i64; 3] {
        let mut c = [0i64; 3];
        for i in 0..3 {
            let v = (a[i] + t * d[i]).floor() as i64;
            c[i] = v.clamp(0, g.dims[i] as i64 - 1);
        }
        c
    };
    let start = if t0 == 0.0 { cell_at(0.0) } else { cell_at(t0) };
    let end = if end_inside { cell_at(1.0) } else { cell_at(t1) };

    let mut cur = start;
    let mut step = [0i64; 3];
    let mut t_max = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    for i in 0..3 {
        if d[i] > 0.0 {
            step[i] = 1;
            t_delta[i] = 1.0 / d[i];
            t_max[i] = ((cur[i] + 1) as f64 - a[i]) / d[i];
        } else if d[i] < 0.0 {
            step[i] = -1;
            t_delta[i] = -1.0 / d[i];
            t_max[i] = (cur[i] as f64 - a[i]) / d[i];
        }
    }
    let mut remaining = [(end[0] - cur[0]) * step[0], (end[1] - cur[1]) * step[1], (end[2] - cur[2]) * step[2]];
    // Rounding at a clipped start can put the start cell a step beyond the end on one axis;
    // such an axis then has nothing left to walk.
    for r in &mut remaining {
        *r = (*r).max(0);
    }
    visit(cur[0] as u32, cur[1] as u32, cur[2] as u32);
    loop {
        // The axis whose next boundary comes first, among those with steps left.
        let mut axis = 3;
        let mut best = f64::INFINITY;
        for i in 0..3 {
            if remaining[i] > 0 && (axis == 3 || t_max[i] < best) {
                axis = i;
                best = t_max[i];
            }
        }
        if axis == 3 {
            break;
        }
        cur[axis] += step[axis];
        t_max[axis] += t_delta[axis];
        remaining[axis] -= 1;
        visit(cur[0] as u32, cur[1] as u32, cur[2] as u32);
    }
    clip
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
