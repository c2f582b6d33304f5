//! Sweeps remembered by their sensor origin. A robot sweeps again and again from the same goals,
//! and most rays of a sweep end where they ended the last time it swept from there. For each
//! origin remembered, the last sweep's rays and, over a box of cells around the origin, how many
//! of their walks cross each cell and how many end in it on a surface. A new sweep from the same
//! origin walks only the rays whose end point changed (the old walk taken out, the new one put
//! in): the cells it observes are those crossed at least once, occupied those a surface ray ends
//! in, the same cells in the same states as walking every ray (`integrate`). Nothing here
//! changes a result; a map without its memos (a clone, a map read back) gives the same bits.
//! A sweep given by codes along a fixed grid of directions (`Map4D::integrate_coded`) is
//! remembered by its codes instead: the rays of the directions whose code changed are made and
//! walked, the others never made at all.

use super::integrate::cell_box;
use crate::map::geometry::{DirectionGrid, GridGeometry, IntegrateStats, Ray, Sweep};
use crate::map::raycast::{Clip, Walker};

/// Origins remembered per map (a memo holds about 3 MB for a sweep of 100,000 rays).
const CAPACITY: usize = 16;
/// Cells of margin around the box of a sweep's end points when a memo is counted, so that a
/// later sweep from the same origin reaching a little farther still fits.
const MARGIN: u32 = 4;

/// One origin's last sweep and, once counted, its walks per cell.
#[derive(Debug)]
pub(super) struct Memo {
    origin: [u64; 3],
    /// The remembered rays, and each one's key (its direction, or its place in the sweep).
    rays: Vec<Ray>,
    keys: Vec<u32>,
    /// Or, for a sweep given by codes (then `rays` and `keys` are empty): its grid's name, its
    /// code along each direction, and how many of them gave a ray.
    grid: Option<u64>,
    codes: Vec<u16>,
    coded_rays: u64,
    /// Whether the counts below are those of `rays` (an origin seen once, or whose last sweep
    /// changed too much to be worth counting, has its rays only).
    counted: bool,
    /// The box's first cell, its widths.
    pub(super) lo: [u32; 3],
    pub(super) w: [usize; 3],
    /// Per cell of the box: walks crossing it, and surface rays ending in it.
    pub(super) cross: Vec<u32>,
    pub(super) ends: Vec<u32>,
    /// Of the rays remembered: dropped as non-finite, ending outside the grid, missing it.
    counts: [u64; 3],
    used: u64,
}

/// The memos of one map, the least recently used forgotten first.
#[derive(Debug, Default)]
pub(super) struct Memos {
    list: Vec<Memo>,
    tick: u64,
    /// Sweeps answered from a memo: brought up to date, or counted afresh.
    answered: u64,
}

impl Clone for Memos {
    fn clone(&self) -> Self {
        Memos::default()
    }
}

fn bits(o: [f64; 3]) -> [u64; 3] {
    o.map(f64::to_bits)
}

fn same(a: &Ray, b: &Ray) -> bool {
    a.hit == b.hit && a.end.map(f32::to_bits) == b.end.map(f32::to_bits)
}

impl Memos {
    /// Sweeps brought up to date from their origin's memo, and sweeps counted afresh.
    #[cfg(test)]
    pub(super) fn answered(&self) -> (u64, usize) {
        (self.answered, self.list.iter().filter(|m| m.counted).count())
    }

    /// The counts of `sweep`'s walks, from the memo of its origin: brought up to `sweep` by
    /// walking the rays that changed, or counted afresh when the sweep is most like the last one
    /// from there. `None` when the origin is new, or when most of its rays changed (a noisy
    /// sensor): the caller walks every ray, on its threads, and the sweep's rays are kept for the
    /// next one. `lo`/`hi` are the box of the cells this sweep can touch.
    pub(super) fn update(
        &mut self,
        geom: &GridGeometry,
        (sweep, keys): (&Sweep, Option<&[u32]>),
        (lo, hi): ([u32; 3], [u32; 3]),
    ) -> Option<&Memo> {
        let key = bits(sweep.origin);
        self.tick += 1;
        let Some(i) = self.list.iter().position(|m| m.origin == key) else {
            let memo = Memo { rays: sweep.rays.clone(), ..Memo::new(key, self.tick) };
            let i = crate::lru::put(&mut self.list, CAPACITY, memo, |m| m.used);
            self.list[i].set_keys(keys, sweep.rays.len());
            return None;
        };
        let m = &mut self.list[i];
        m.used = self.tick;
        if m.grid.is_some() {
            // Remembered by codes: remembered by rays from now on.
            *m = Memo { rays: sweep.rays.clone(), ..Memo::new(key, self.tick) };
            m.set_keys(keys, sweep.rays.len());
            return None;
        }
        let shared = m.shared(sweep, keys);
        // Taking out and putting in the rays not shared walks no more rays than the new sweep has.
        let worth = m.rays.len() + sweep.rays.len() - 2 * shared <= sweep.rays.len();
        let fits = (0..3).all(|a| lo[a] >= m.lo[a] && hi[a] < m.lo[a] + m.w[a] as u32);
        if worth && m.counted && fits {
            m.apply(geom, sweep, keys);
            self.answered += 1;
        } else if worth {
            m.recount(geom, (sweep, keys), (lo, hi));
        } else {
            m.counted = false;
            m.rays.clone_from(&sweep.rays);
            m.set_keys(keys, sweep.rays.len());
            return None;
        }
        Some(&self.list[i])
    }

    /// [`Memos::update`] for a sweep from `origin` given by `codes` along `grid`'s directions:
    /// brought up to date by making and walking the rays of the directions whose code changed
    /// (the old code's ray taken out, the new one's put in), or counted afresh from `all()` (every
    /// ray, and the box of cells they can touch). `None` when the origin is new, its memo was of
    /// rays or of another grid, or most codes changed: the caller walks every ray.
    pub(super) fn update_coded<G: DirectionGrid>(
        &mut self,
        geom: &GridGeometry,
        (origin, codes, grid): ([f64; 3], &[u16], &G),
        all: impl FnOnce() -> (Vec<Ray>, ([u32; 3], [u32; 3])),
    ) -> Option<&Memo> {
        let key = bits(origin);
        self.tick += 1;
        let name = grid.name();
        let rays = codes.iter().filter(|&&c| grid.kept(c)).count() as u64;
        let coded = |tick| Memo { grid: Some(name), codes: codes.to_vec(), coded_rays: rays, ..Memo::new(key, tick) };
        let Some(i) = self.list.iter().position(|m| m.origin == key) else {
            crate::lru::put(&mut self.list, CAPACITY, coded(self.tick), |m| m.used);
            return None;
        };
        let m = &mut self.list[i];
        if m.grid != Some(name) || m.codes.len() != codes.len() {
            *m = coded(self.tick);
            return None;
        }
        m.used = self.tick;
        let changed: Vec<usize> = (0..codes.len()).filter(|&k| m.codes[k] != codes[k]).collect();
        let walks: u64 =
            changed.iter().map(|&k| u64::from(grid.kept(m.codes[k])) + u64::from(grid.kept(codes[k]))).sum();
        // As for rays: taking out and putting in walks no more rays than the new sweep has.
        let worth = walks <= rays;
        let mut answered = false;
        if worth && m.counted {
            let new: Vec<Ray> =
                changed.iter().filter(|&&k| grid.kept(codes[k])).map(|&k| grid.ray(origin, k, codes[k])).collect();
            // The rays kept fit the box (they were counted in it); the new ones must too.
            let fits = new.iter().all(|r| {
                let end = r.end.map(f64::from);
                let (lo, hi) = (cell_box(geom, end, -1.0), cell_box(geom, end, 1.0));
                (0..3).all(|a| lo[a] >= m.lo[a] && hi[a] < m.lo[a] + m.w[a] as u32)
            });
            if fits {
                let walker = Walker::new(geom, origin);
                for &k in &changed {
                    let old = m.codes[k];
                    if grid.kept(old) {
                        m.walk(&walker, &grid.ray(origin, k, old), false);
                    }
                }
                for r in &new {
                    m.walk(&walker, r, true);
                }
                self.answered += 1;
                answered = true;
            }
        }
        if worth && !answered {
            let (all, bounds) = all();
            m.count(geom, origin, &all, bounds);
        }
        m.codes.copy_from_slice(codes);
        m.coded_rays = rays;
        if !worth {
            m.counted = false;
            return None;
        }
        Some(&self.list[i])
    }
}

impl Memo {
    /// A memo of nothing yet for the origin of `key`.
    fn new(key: [u64; 3], tick: u64) -> Self {
        Memo {
            origin: key,
            rays: Vec::new(),
            keys: Vec::new(),
            grid: None,
            codes: Vec::new(),
            coded_rays: 0,
            counted: false,
            lo: [0; 3],
            w: [0; 3],
            cross: Vec::new(),
            ends: Vec::new(),
            counts: [0; 3],
            used: tick,
        }
    }

    /// Rays of the sweep remembered.
    pub(super) fn rays(&self) -> u64 {
        if self.grid.is_some() {
            self.coded_rays
        } else {
            self.rays.len() as u64
        }
    }

    /// Counts `sweep`'s walks afresh, over the box `lo`..`hi` grown by a margin.
    fn recount(
        &mut self,
        geom: &GridGeometry,
        (sweep, keys): (&Sweep, Option<&[u32]>),
        (lo, hi): ([u32; 3], [u32; 3]),
    ) {
        self.count(geom, sweep.origin, &sweep.rays, (lo, hi));
        self.rays.clone_from(&sweep.rays);
        self.set_keys(keys, sweep.rays.len());
    }

    /// Counts the walks of `rays` from `origin` afresh, over the box `lo`..`hi` grown by a margin.
    fn count(&mut self, geom: &GridGeometry, origin: [f64; 3], rays: &[Ray], (lo, hi): ([u32; 3], [u32; 3])) {
        let lo = lo.map(|v| v.saturating_sub(MARGIN));
        let hi = [0, 1, 2].map(|a| (hi[a] + MARGIN).min(geom.dims[a] - 1));
        self.lo = lo;
        self.w = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as usize);
        let n = self.w[0] * self.w[1] * self.w[2];
        for v in [&mut self.cross, &mut self.ends] {
            v.clear();
            v.resize(n, 0);
        }
        self.counts = [0; 3];
        let walker = Walker::new(geom, origin);
        for ray in rays {
            self.walk(&walker, ray, true);
        }
        self.counted = true;
    }

    /// Rays of `sweep` the same (by key and bits) as the remembered ones.
    fn shared(&self, sweep: &Sweep, keys: Option<&[u32]>) -> usize {
        let (old, new) = (&self.rays, &sweep.rays);
        let key = |j: usize| keys.map_or(j as u32, |k| k[j]);
        let (mut i, mut j, mut n) = (0, 0, 0);
        while i < old.len() && j < new.len() {
            match self.keys[i].cmp(&key(j)) {
                std::cmp::Ordering::Equal => {
                    n += usize::from(same(&old[i], &new[j]));
                    (i, j) = (i + 1, j + 1);
                }
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
            }
        }
        n
    }

    fn set_keys(&mut self, keys: Option<&[u32]>, n: usize) {
        self.keys.clear();
        match keys {
            Some(k) => self.keys.extend_from_slice(k),
            None => self.keys.extend(0..n as u32),
        }
    }

    /// Brings the counts from the last sweep to `sweep` (same origin): the two sweeps' rays are
    /// merged by key, a ray the same in both is left as it is, every other old ray taken out
    /// and every other new one put in. Whatever the keys, what is counted afterwards is the walks
    /// of `sweep`'s rays, each once (keys only decide how many walks are spared).
    fn apply(&mut self, geom: &GridGeometry, sweep: &Sweep, keys: Option<&[u32]>) {
        let walker = Walker::new(geom, sweep.origin);
        let (old, old_keys) = (std::mem::take(&mut self.rays), std::mem::take(&mut self.keys));
        self.merge(&walker, (&old, &old_keys), &sweep.rays, |j| keys.map_or(j as u32, |k| k[j]));
        self.rays = old;
        self.rays.clone_from(&sweep.rays);
        self.keys = old_keys;
        self.set_keys(keys, sweep.rays.len());
    }

    /// Takes out the walks of the `old` rays not in `new` (by key, and by bits) and puts in
    /// those of the `new` rays not in `old`.
    fn merge(
        &mut self,
        walker: &Walker<'_>,
        (old, old_keys): (&[Ray], &[u32]),
        new: &[Ray],
        key: impl Fn(usize) -> u32,
    ) {
        let same = |a: &Ray, b: &Ray| a.hit == b.hit && a.end.map(f32::to_bits) == b.end.map(f32::to_bits);
        let (mut i, mut j) = (0, 0);
        while i < old.len() || j < new.len() {
            let (ko, kn) = (old_keys.get(i).copied(), (j < new.len()).then(|| key(j)));
            match (ko, kn) {
                (Some(a), Some(b)) if a == b => {
                    if !same(&old[i], &new[j]) {
                        self.walk(walker, &old[i], false);
                        self.walk(walker, &new[j], true);
                    }
                    (i, j) = (i + 1, j + 1);
                }
                (Some(a), Some(b)) if a < b => {
                    self.walk(walker, &old[i], false);
                    i += 1;
                }
                (Some(_), None) => {
                    self.walk(walker, &old[i], false);
                    i += 1;
                }
                _ => {
                    self.walk(walker, &new[j], true);
                    j += 1;
                }
            }
        }
    }

    /// Adds (`add`) or takes out one ray's walk.
    fn walk(&mut self, walker: &Walker<'_>, ray: &Ray, add: bool) {
        let step = |c: &mut u32| *c = if add { *c + 1 } else { *c - 1 };
        let count = |v: &mut u64| *v = if add { *v + 1 } else { *v - 1 };
        let end = ray.end.map(f64::from);
        if !end.iter().all(|v| v.is_finite()) {
            count(&mut self.counts[0]);
            return;
        }
        let Some(mut walk) = walker.walk(end) else {
            count(&mut self.counts[2]);
            return;
        };
        let (lo, w) = (self.lo, self.w);
        let stride = [1isize, w[0] as isize, (w[0] * w[1]) as isize];
        let deltas = [0, 1, 2].map(|a| walk.step[a] as isize * stride[a]);
        let s = walk.start;
        let mut idx = (s[0] - lo[0]) as usize + w[0] * ((s[1] - lo[1]) as usize + w[1] * (s[2] - lo[2]) as usize);
        step(&mut self.cross[idx]);
        for _ in 0..walk.len() {
            idx = idx.wrapping_add_signed(walk.next_delta(deltas));
            step(&mut self.cross[idx]);
        }
        match walk.clip {
            Clip::Inside if ray.hit => step(&mut self.ends[idx]),
            Clip::Inside => {}
            Clip::EndOutside => count(&mut self.counts[1]),
            Clip::Missed => count(&mut self.counts[2]),
        }
    }

    /// The per-ray counts of the remembered sweep, into `st`.
    pub(super) fn add_counts(&self, st: &mut IntegrateStats) {
        st.dropped_nonfinite += self.counts[0];
        st.end_outside += self.counts[1];
        st.missed += self.counts[2];
    }
}
