//! A sweep's casts against only the boxes that can stop its rays: the boxes within range of the
//! sensor, each listed in the direction bins its solid angle covers (a cube map around the
//! sensor), nearest first. A ray tests its bin's boxes with the same scalar ray-cuboid code as
//! [`Scene::cast_every_box`] and stops when the next box lies beyond its nearest hit, so its
//! distance is the same bits (`world`'s test
//! `the_bvh_and_the_culled_casts_give_the_bits_of_every_box_tested`); the BVH's tree
//! walk, the most of a ray's cost, is not done at all.

use super::{Placed, Scene};
use parry3d::math::Point;
use parry3d::query::{Ray as PRay, RayCast};

/// Bins along each side of a cube-map face.
const SIDE: usize = 32;
/// Bins in all: six faces of `SIDE × SIDE`.
const BINS: usize = 6 * SIDE * SIDE;
/// Boxes nearer than this (metres) are listed in every bin of the faces they reach.
const NEAR: f64 = 0.05;
/// The margin (in face coordinates, which span 2 per face) by which a box's bins are grown, for
/// the rounding of the rays' `f32` origins and directions and of parry's test (about 1e-6 m,
/// below 1e-4 in face coordinates at `NEAR`).
const MARGIN: f64 = 1e-3;

/// The boxes a sweep from one origin can hit, binned by direction.
pub struct Culled<'s> {
    scene: &'s Scene,
    origin: [f64; 3],
    range: f64,
    /// Per bin, the range of `entries` holding its boxes.
    starts: Vec<u32>,
    /// (lower bound of the distance to the box, box index), nearest first within each bin.
    entries: Vec<(f32, u32)>,
    /// The rays' `f32` origin in each box's own frame (what parry's `cast_ray` computes for
    /// every ray: the same for all of a sweep's rays), by box index.
    local: Vec<Point<f32>>,
}

/// The face and the two face coordinates (in [-1, 1]) of direction `d` (not zero): the face of
/// its largest component (ties to the lower axis), the other two components over that one.
#[inline(always)]
fn face_of(d: [f64; 3]) -> (usize, f64, f64) {
    let a = [d[0].abs(), d[1].abs(), d[2].abs()];
    let axis = if a[0] >= a[1] && a[0] >= a[2] {
        0
    } else if a[1] >= a[2] {
        1
    } else {
        2
    };
    let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
    let face = 2 * axis + usize::from(d[axis] < 0.0);
    (face, d[j] / a[axis], d[k] / a[axis])
}

/// The bin index along a face side of face coordinate `u` (clamped to the face).
#[inline(always)]
fn side_bin(u: f64) -> usize {
    let b = ((u + 1.0) * 0.5 * SIDE as f64).floor();
    b.clamp(0.0, (SIDE - 1) as f64) as usize
}

/// The least distance along a face's axis at which a point whose coordinate across it is in
/// `[lo, hi]` (relative to the origin) has face coordinate (that coordinate over the distance)
/// in `[ua, ub]`; `None` if no point in front does.
#[inline]
fn reach(lo: f64, hi: f64, ua: f64, ub: f64) -> Option<f64> {
    if lo > 0.0 {
        // Ahead on the positive side: f·u ≥ lo needs u > 0 and f ≥ lo / ub.
        (ub > 0.0).then(|| lo / ub)
    } else if hi < 0.0 {
        (ua < 0.0).then(|| hi / ua)
    } else {
        Some(0.0)
    }
}

/// The least square of a value in `[a, b]`.
#[inline]
fn least_square(a: f64, b: f64) -> f64 {
    if a <= 0.0 && b >= 0.0 {
        0.0
    } else {
        (a * a).min(b * b)
    }
}

/// The bin of direction `d` (not zero).
#[inline(always)]
pub(super) fn bin_of(d: [f64; 3]) -> usize {
    let (face, u, v) = face_of(d);
    (face * SIDE + side_bin(u)) * SIDE + side_bin(v)
}

/// Bins in all.
pub(super) const fn bins() -> usize {
    BINS
}

/// The bins of the directions from `origin` in which box `b` can stop a ray below `range`, each
/// with a lower bound of its distance there: `push(bin, bound)`.
pub(super) fn bin_box(b: &Placed, origin: [f64; 3], range: f64, mut push: impl FnMut(usize, f32)) {
    let (lo, hi) = b.aabb();
    // The distance from the origin to the box's AABB: no point of the box is nearer.
    let gap: [f64; 3] = [0, 1, 2].map(|a| (lo[a] - origin[a]).max(origin[a] - hi[a]).max(0.0));
    let near = (gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]).sqrt();
    // Rays hit below the range only; a margin for the f32 ray's origin.
    if near > range + 1e-3 {
        return;
    }
    let rel_lo = [0, 1, 2].map(|a| lo[a] - origin[a]);
    let rel_hi = [0, 1, 2].map(|a| hi[a] - origin[a]);
    for face in 0..6 {
        let axis = face / 2;
        let sign = if face % 2 == 0 { 1.0 } else { -1.0 };
        let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
        // The box's extent along the face's axis, seen from the origin.
        let (f_lo, f_hi) = if sign > 0.0 { (rel_lo[axis], rel_hi[axis]) } else { (-rel_hi[axis], -rel_lo[axis]) };
        if f_hi <= 0.0 {
            // Wholly behind the face's plane: no direction of this face reaches it.
            continue;
        }
        // A box reaching the origin's plane projects without bound: the whole face. Else
        // the central projection of the box (convex, in front) lies in the rectangle of
        // its corners' projections.
        let (u0, u1, v0, v1) = if f_lo <= 1e-9 || near < NEAR {
            (-1.0, 1.0, -1.0, 1.0)
        } else {
            let (mut u0, mut u1, mut v0, mut v1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
            for f in [f_lo, f_hi] {
                for cj in [rel_lo[j], rel_hi[j]] {
                    for ck in [rel_lo[k], rel_hi[k]] {
                        let (u, v) = (cj / f, ck / f);
                        u0 = u0.min(u);
                        u1 = u1.max(u);
                        v0 = v0.min(v);
                        v1 = v1.max(v);
                    }
                }
            }
            (u0, u1, v0, v1)
        };
        if u0 > 1.0 + MARGIN || u1 < -1.0 - MARGIN || v0 > 1.0 + MARGIN || v1 < -1.0 - MARGIN {
            continue;
        }
        let (bu0, bu1) = (side_bin(u0 - MARGIN), side_bin(u1 + MARGIN));
        let (bv0, bv1) = (side_bin(v0 - MARGIN), side_bin(v1 + MARGIN));
        let edge = |b: usize| -1.0 + 2.0 * b as f64 / SIDE as f64;
        for bu in bu0..=bu1 {
            let (ua, ub) = (edge(bu) - MARGIN, edge(bu + 1) + MARGIN);
            let Some(fu) = reach(rel_lo[j], rel_hi[j], ua, ub) else { continue };
            for bv in bv0..=bv1 {
                let (va, vb) = (edge(bv) - MARGIN, edge(bv + 1) + MARGIN);
                let Some(fv) = reach(rel_lo[k], rel_hi[k], va, vb) else { continue };
                // The nearest point of the box within the bin's directions lies at least
                // this far along the face's axis, and its direction's other two face
                // coordinates are at least this large.
                let f = f_lo.max(fu).max(fv).max(0.0);
                if f > f_hi {
                    continue;
                }
                let (mu, mv) = (least_square(ua, ub), least_square(va, vb));
                let bound = (f * (1.0 + mu + mv).sqrt()).max(near) - 1e-3;
                if bound > range {
                    continue;
                }
                push((face * SIDE + bu) * SIDE + bv, bound.max(0.0) as f32);
            }
        }
    }
}

impl<'s> Culled<'s> {
    /// The boxes of `scene` within `range` of `origin`, binned.
    pub fn new(scene: &'s Scene, origin: [f64; 3], range: f64) -> Self {
        // Every (bin, bound, box) in one list, sorted by bin, then nearest first, equal bounds in
        // box order (the order within a bin only decides when to stop; a box is listed in a bin
        // at most once, so the order is total).
        let mut all: Vec<(u32, f32, u32)> = Vec::new();
        for (i, b) in scene.boxes.iter().enumerate() {
            bin_box(b, origin, range, |bin, bound| all.push((bin as u32, bound, i as u32)));
        }
        all.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut starts = vec![0u32; BINS + 1];
        for e in &all {
            starts[e.0 as usize + 1] += 1;
        }
        for b in 1..starts.len() {
            starts[b] += starts[b - 1];
        }
        let entries = all.into_iter().map(|(_, bound, i)| (bound, i)).collect();
        let o = super::f32_ray(origin, [0.0; 3]).origin;
        let local = scene.shapes.iter().map(|(_, iso)| iso.inverse_transform_point(&o)).collect();
        Culled { scene, origin, range, starts, entries, local }
    }

    /// Boxes listed over all bins (a bin's list counts each of its boxes once).
    pub fn listed(&self) -> usize {
        self.entries.len()
    }

    /// The distance along unit `d` from the origin to the first surface, if below the range: the
    /// bits of [`Scene::cast_every_box`].
    pub fn cast(&self, d: [f64; 3]) -> Option<f64> {
        let dir = super::f32_ray(self.origin, d).dir;
        let bin = bin_of(d);
        let (a, z) = (self.starts[bin] as usize, self.starts[bin + 1] as usize);
        let mut best: Option<f32> = None;
        let range = self.range as f32;
        for &(near, i) in &self.entries[a..z] {
            let max = best.unwrap_or(range);
            if near >= max {
                break;
            }
            let (shape, iso) = &self.scene.shapes[i as usize];
            // parry's `cast_ray` (the ray into the box's frame, then its local cast), with the
            // origin's part done once for the sweep: the same operations, the same bits.
            let ray = PRay::new(self.local[i as usize], iso.inverse_transform_vector(&dir));
            // A hit counts below the range (or the nearest so far), not at it.
            if let Some(toi) = shape.cast_local_ray(&ray, max, true) {
                if toi < max {
                    best = Some(toi);
                }
            }
        }
        best.map(f64::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Placed;

    #[test]
    fn turned_boxes_near_and_around_the_origin_are_found() {
        // Turned boxes on every side, one the origin stands in, one touching the origin's plane,
        // one beyond the range: every direction of a dense sphere agrees with every box tested.
        let mut boxes = Vec::new();
        for k in 0..16 {
            let a = k as f64 * 0.4;
            let r = 0.6 + 0.25 * k as f64;
            boxes.push(Placed {
                center: [r * libm::cos(a), r * libm::sin(a), 0.3 * (k as f64 - 8.0)],
                half: [0.3, 0.1, 0.2],
                yaw: a,
            });
        }
        boxes.push(Placed { center: [0.0, 0.0, 0.0], half: [0.05, 0.05, 0.05], yaw: 0.3 });
        boxes.push(Placed { center: [0.5, 0.0, 0.2], half: [0.5, 0.1, 0.2], yaw: 0.0 });
        boxes.push(Placed { center: [9.0, 0.0, 0.0], half: [1.0, 1.0, 1.0], yaw: 0.0 });
        let scene = Scene::new(boxes);
        let mut hits = 0;
        // Inside the small box; on the plane of a box's faces (where parry's BVH can miss a ray
        // lying in the face: the directions of azimuth 0 do); 3 cm from one; among them.
        for o in [[0.0, 0.0, 0.0], [0.0, 0.3, 0.0], [-0.3, 0.1, 0.1], [0.0, 0.13, 0.1], [-0.2, 0.15, 0.1]] {
            let culled = Culled::new(&scene, o, 4.0);
            for i in 0..400 {
                for j in 0..=100 {
                    let (az, el) =
                        (std::f64::consts::TAU * i as f64 / 400.0, std::f64::consts::PI * (j as f64 / 100.0 - 0.5));
                    let d = [libm::cos(el) * libm::cos(az), libm::cos(el) * libm::sin(az), libm::sin(el)];
                    let b = scene.cast_every_box(o, d, 4.0);
                    assert_eq!(culled.cast(d).map(f64::to_bits), b.map(f64::to_bits), "from {o:?} along {d:?}");
                    hits += usize::from(b.is_some_and(|t| t > 0.0));
                }
            }
        }
        assert!(hits > 10_000, "{hits} hits");
    }
}
