//! Sweeps the office remembers, per sensor origin: a robot sweeps again from the goals it swept
//! from before, and between two visits only a few boxes of the office (people, chairs, doors)
//! have changed. A ray's range is the nearest hit among the boxes listed in its direction's bin
//! (`cull`), a function of those boxes alone; so a ray whose bin lists no box that was added or
//! taken out since the last sweep from this origin has the range it had then. Only the rays of
//! the other bins are cast again, against the new scene: the same ranges, bit for bit, as casting
//! every ray (a test compares them). A sensor that draws noise or dropouts casts every ray.

use super::cull::{bin_box, bin_of, bins, Culled};
use super::{DepthSensor, Placed, Scene};
use crate::kernel::Stream;

/// Origins remembered (an origin's sweep of 100,000 rays costs 200 kB).
const CAPACITY: usize = 64;

/// One origin's last sweep: the office's boxes then (in `key` order) and the ranges measured.
#[derive(Debug)]
struct Entry {
    key: [u64; 5],
    boxes: Vec<Placed>,
    ranges: Vec<u16>,
    used: u64,
}

/// The sweeps remembered for one robot's sensor, the least recently used forgotten first.
#[derive(Debug, Default)]
pub struct SensorMemo {
    /// The direction grid the entries were made for, and the bin of each of its directions.
    dirs: DirectionBins,
    list: Vec<Entry>,
    tick: u64,
    /// Rays cast again and rays in all, over the sweeps answered from an entry.
    pub recast: u64,
    pub answered: u64,
}

/// A box's bits, for a total order of the boxes of a scene.
fn box_bits(b: &Placed) -> [u64; 7] {
    let [c0, c1, c2] = b.center.map(f64::to_bits);
    let [h0, h1, h2] = b.half.map(f64::to_bits);
    [c0, c1, c2, h0, h1, h2, b.yaw.to_bits()]
}

/// `boxes` in a total order of their bits (what [`changed_bins`] compares).
pub fn sorted(boxes: &[Placed]) -> Vec<Placed> {
    let mut v = boxes.to_vec();
    v.sort_by_key(box_bits);
    v
}

/// The direction bins, seen from `origin`, of the boxes of one scene and not the other (`old`
/// and `new`, both [`sorted`], duplicates counted) within `range`: a ray from `origin` whose bin
/// is not marked has the same range in both (it is the nearest hit among its bin's boxes).
/// `None` when no bin is.
pub fn changed_bins(old: &[Placed], new: &[Placed], origin: [f64; 3], range: f64) -> Option<Vec<bool>> {
    let mut dirty = vec![false; bins()];
    let mut any = false;
    let mut mark = |b: &Placed| {
        bin_box(b, origin, range, |bin, _| {
            dirty[bin] = true;
            any = true;
        });
    };
    let (mut a, mut b) = (0, 0);
    while a < old.len() || b < new.len() {
        let order = match (old.get(a), new.get(b)) {
            (Some(x), Some(y)) => box_bits(x).cmp(&box_bits(y)),
            (Some(_), None) => std::cmp::Ordering::Less,
            _ => std::cmp::Ordering::Greater,
        };
        match order {
            std::cmp::Ordering::Equal => (a, b) = (a + 1, b + 1),
            std::cmp::Ordering::Less => {
                mark(&old[a]);
                a += 1;
            }
            std::cmp::Ordering::Greater => {
                mark(&new[b]);
                b += 1;
            }
        }
    }
    any.then_some(dirty)
}

/// A direction grid and the bin of each of its directions (what [`changed_bins`] marks), kept
/// by a memo of ranges along it.
#[derive(Debug, Default)]
pub struct DirectionBins {
    dirs: Vec<[f64; 3]>,
    bins: Vec<u32>,
    /// The shared grid last kept (`keep_shared`): held, so it cannot change.
    shared: Option<std::sync::Arc<[[f64; 3]]>>,
}

/// Whether `a` and `b` (of one length) hold the same bits: 16 values at a time, their
/// differences gathered without a branch (a loop the compiler vectorises), one test a block.
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.chunks(16)
        .zip(b.chunks(16))
        .all(|(x, y)| x.iter().zip(y).fold(0u64, |d, (p, q)| d | (p.to_bits() ^ q.to_bits())) == 0)
}

impl DirectionBins {
    /// Made for `dirs` unless it already is (the same directions, bit for bit: a comparison of
    /// memory, cheaper than hashing them, and no hash can collide); whether it was remade.
    pub fn keep(&mut self, dirs: &[[f64; 3]]) -> bool {
        let same = self.dirs.len() == dirs.len() && same_bits(self.dirs.as_flattened(), dirs.as_flattened());
        if !same {
            self.dirs = dirs.to_vec();
            self.bins = dirs.iter().map(|&d| bin_of(d) as u32).collect();
        }
        !same
    }

    /// [`DirectionBins::keep`] of a shared grid: the very grid kept last is known without
    /// reading it (it is held here, so no one can have changed it), another compared.
    pub fn keep_shared(&mut self, dirs: &std::sync::Arc<[[f64; 3]]>) -> bool {
        if self.shared.as_ref().is_some_and(|s| std::sync::Arc::ptr_eq(s, dirs)) {
            return false;
        }
        self.shared = Some(dirs.clone());
        self.keep(dirs)
    }

    /// The bin of each direction.
    pub fn bins(&self) -> &[u32] {
        &self.bins
    }
}

impl SensorMemo {
    /// The ranges `sensor.ranges(scene, position, dirs, rng, threads)` gives, casting again only
    /// the rays whose bins changed since the last sweep from this origin.
    pub fn ranges(
        &mut self,
        sensor: &DepthSensor,
        scene: &Scene,
        position: [f64; 2],
        dirs: &std::sync::Arc<[[f64; 3]]>,
        rng: &mut Stream,
        threads: usize,
    ) -> Vec<u16> {
        if sensor.dropout > 0.0 || sensor.noise_at_1m > 0.0 {
            return sensor.ranges(scene, position, dirs, rng, threads);
        }
        if self.dirs.keep_shared(dirs) {
            self.list.clear();
        }
        let o = sensor.origin(position);
        let range = sensor.fov.range;
        let [o0, o1, o2] = o.map(f64::to_bits);
        let key = [o0, o1, o2, range.to_bits(), sensor.range_min.to_bits()];
        self.tick += 1;
        let Some(i) = self.list.iter().position(|e| e.key == key) else {
            let ranges = sensor.ranges(scene, position, dirs, rng, threads);
            let entry = Entry { key, boxes: sorted(&scene.boxes), ranges: ranges.clone(), used: self.tick };
            crate::lru::put(&mut self.list, CAPACITY, entry, |e| e.used);
            return ranges;
        };
        // What `ranges` draws from the robot's stream: one seed per sweep.
        let _ = rng.seed();
        let boxes = sorted(&scene.boxes);
        let entry = &mut self.list[i];
        entry.used = self.tick;
        self.answered += dirs.len() as u64;
        if let Some(dirty) = changed_bins(&entry.boxes, &boxes, o, range) {
            let culled = Culled::new(scene, o, range);
            // The sensor draws nothing: its stream is not read.
            let mut none = Stream::sub(0, 0);
            for (k, d) in dirs.iter().enumerate() {
                if dirty[self.dirs.bins()[k] as usize] {
                    entry.ranges[k] = sensor.range(&culled, *d, &mut none);
                    self.recast += 1;
                }
            }
        }
        entry.boxes = boxes;
        entry.ranges.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::Seeds;

    #[test]
    fn same_bits_is_bitwise_equality() {
        let a: Vec<f64> = (0..37).map(|i| i as f64 * 0.1).collect();
        assert!(same_bits(&a, &a.clone()));
        for at in [0, 15, 16, 36] {
            let mut b = a.clone();
            b[at] = f64::from_bits(b[at].to_bits() ^ 1);
            assert!(!same_bits(&a, &b), "a change at {at}");
        }
        // Bits, not values: −0 is not +0, and a NaN is itself.
        assert!(!same_bits(&[0.0], &[-0.0]));
        assert!(same_bits(&[f64::NAN], &[f64::NAN]));
        let mut bins = DirectionBins::default();
        let dirs = vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(bins.keep(&dirs) && !bins.keep(&dirs.clone()));
        assert!(bins.keep(&[[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]));
        // A shared grid: known again by itself, another one read (the same bits: not remade).
        let shared: std::sync::Arc<[[f64; 3]]> = dirs.clone().into();
        assert!(bins.keep_shared(&shared) && !bins.keep_shared(&shared));
        assert!(!bins.keep_shared(&dirs.clone().into()) && bins.keep_shared(&vec![[0.0, 0.0, 1.0]].into()));
        assert!(bins.keep_shared(&shared) && bins.bins().len() == 2);
    }

    /// Two stops visited in turn while boxes come, go and move: every sweep's ranges, and the
    /// robot's stream after it, are those of casting every ray; few rays are cast again.
    #[test]
    fn remembered_sweeps_give_the_ranges_of_every_ray_cast() {
        let sensor = DepthSensor::default();
        let dirs: std::sync::Arc<[[f64; 3]]> = sensor.fov.directions(180, 60).into();
        let wall = |x: f64, y: f64, hx: f64, hy: f64| Placed { center: [x, y, 1.0], half: [hx, hy, 1.0], yaw: 0.0 };
        let base = vec![
            wall(0.0, -3.0, 6.0, 0.1),
            wall(0.0, 3.0, 6.0, 0.1),
            wall(-4.0, 0.0, 0.1, 3.0),
            wall(1.0, 1.0, 0.4, 0.3),
        ];
        let (mut memo, mut a, mut b) = (SensorMemo::default(), Seeds::new(3).stream("s"), Seeds::new(3).stream("s"));
        for k in 0..12 {
            let mut boxes = base.clone();
            // A person walking about, a chair turned, a door that is there every third sweep.
            let s = k as f64 * 0.37;
            boxes.push(Placed { center: [-1.0 + s, 0.5, 0.9], half: [0.2, 0.15, 0.9], yaw: 0.0 });
            boxes.push(Placed { center: [2.0, -1.5, 0.45], half: [0.25, 0.25, 0.45], yaw: 0.2 * (k % 4) as f64 });
            if k % 3 == 0 {
                boxes.push(Placed { center: [3.5, 0.0, 1.0], half: [0.05, 0.5, 1.0], yaw: 0.0 });
            }
            // Box order is not the scene's business.
            if k % 2 == 1 {
                boxes.reverse();
            }
            let scene = Scene::new(boxes);
            let at = if k % 2 == 0 { [0.0, 0.0] } else { [-2.0, 1.5] };
            let got = memo.ranges(&sensor, &scene, at, &dirs, &mut a, 1);
            let want = sensor.ranges(&scene, at, &dirs, &mut b, 2);
            assert!(got == want, "sweep {k}: the ranges differ");
            assert_eq!(a.seed(), b.seed(), "sweep {k}: the robot's stream");
        }
        assert_eq!(memo.answered, 10 * dirs.len() as u64, "ten sweeps answered from a stop's last");
        assert!(memo.recast > 0 && memo.recast * 4 < memo.answered, "{} of {} cast again", memo.recast, memo.answered);
    }
}
