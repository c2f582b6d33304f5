//! Folding a sweep into the map: every ray walked (the exact DDA of `raycast`) into per-sweep
//! marks over the box of cells the sweep can touch, each thread its own share of the rays; hits
//! marked occupied; then each marked cell updated once, in linear order (its learning record,
//! its prediction record, the digest).

use super::{cell_term, refresh_record};
use super::{Block, CellScratch, CellState, Map4D, Records, NONE};
use crate::kernel::SimTime;
use crate::map::geometry::{DirectionGrid, GridGeometry, IntegrateStats, Ray, Sweep, BLOCK_CELLS};
use crate::map::raycast::{self, Clip};
use crate::map::MapError;
use std::sync::atomic::{AtomicU8, Ordering};

/// Sweeps between two renumberings of the learning records (`Map4D::renumber_records`): a pure
/// function of the sweep count, so the same on every machine and after a resume.
const RENUMBER_EVERY: u32 = 128;

impl Map4D {
    /// Integrates one sweep: the cells each ray crosses are observed free, the end cell of a ray
    /// that hit a surface is observed occupied; each cell counts once per sweep, occupied winning.
    /// Non-finite end points are dropped and counted; only a non-finite origin is an error.
    pub fn integrate(&mut self, sweep: &Sweep) -> Result<IntegrateStats, MapError> {
        self.integrate_with(sweep, |_, _| {})
    }

    /// Like `integrate`, calling `seen(linear index, occupied)` for every cell the sweep observes,
    /// in linear order, before that cell's update.
    pub fn integrate_with(
        &mut self,
        sweep: &Sweep,
        mut seen: impl FnMut(usize, bool),
    ) -> Result<IntegrateStats, MapError> {
        self.integrate_inner(sweep, None, None, |i, occupied, _| seen(i, occupied), true)
    }

    /// Like `integrate_with`, with `keys[i]` the direction ray `i` was cast along (see
    /// `integrate_keyed`: the keys change no result, only the work).
    pub fn integrate_with_keys(
        &mut self,
        sweep: &Sweep,
        keys: &[u32],
        mut seen: impl FnMut(usize, bool),
    ) -> Result<IntegrateStats, MapError> {
        Self::check_keys(sweep, keys)?;
        self.integrate_inner(sweep, Some(keys), None, |i, occupied, _| seen(i, occupied), true)
    }

    /// `keys` must give one key per ray.
    fn check_keys(sweep: &Sweep, keys: &[u32]) -> Result<(), MapError> {
        if keys.len() == sweep.rays.len() {
            return Ok(());
        }
        Err(MapError::BadSweep {
            time: sweep.time,
            reason: format!("{} keys for {} rays", keys.len(), sweep.rays.len()),
        })
    }

    /// Like `integrate_with`, giving `seen` also the cell's belief before the sweep: its value
    /// in `predict(sweep.time)` ([`Belief::Predicted`]) or in `observed` ([`Belief::Observed`]),
    /// the same bits, computed for the cells the sweep observes only.
    pub fn integrate_believing(
        &mut self,
        sweep: &Sweep,
        belief: Belief,
        seen: impl FnMut(usize, bool, f32),
    ) -> Result<IntegrateStats, MapError> {
        self.integrate_inner(sweep, None, Some(belief), seen, true)
    }

    /// Like `integrate_believing`, with `keys[i]` the direction ray `i` was cast along
    /// (increasing): a sweep from an origin swept from before then walks only the rays whose end
    /// changed, direction by direction, even when rays were left out of one of the two. The keys
    /// change no result (any keys give the same bits), only the work.
    pub fn integrate_keyed(
        &mut self,
        sweep: &Sweep,
        keys: &[u32],
        belief: Belief,
        seen: impl FnMut(usize, bool, f32),
    ) -> Result<IntegrateStats, MapError> {
        Self::check_keys(sweep, keys)?;
        self.integrate_inner(sweep, Some(keys), Some(belief), seen, true)
    }

    /// Like `integrate_keyed`, for the sweep at `time` from `origin` given by `codes[k]` along
    /// direction `k` of `grid`: its rays are those of the kept codes, keyed by their direction.
    /// From an origin swept from before along the same grid, only the rays of the directions whose
    /// code changed are made (`memo`). The same bits as `integrate_keyed` of those rays.
    pub fn integrate_coded<G: DirectionGrid>(
        &mut self,
        (time, origin): (SimTime, [f64; 3]),
        codes: &[u16],
        grid: &G,
        belief: Belief,
        mut seen: impl FnMut(usize, bool, f32),
    ) -> Result<IntegrateStats, MapError> {
        if origin.iter().any(|v| !v.is_finite()) {
            return Err(MapError::BadSweep { time, reason: format!("sensor origin {origin:?} is not finite") });
        }
        let all = || {
            let (mut rays, mut keys) = (Vec::with_capacity(codes.len()), Vec::with_capacity(codes.len()));
            for (k, &c) in (0u32..).zip(codes) {
                if grid.kept(c) {
                    rays.push(grid.ray(origin, k as usize, c));
                    keys.push(k);
                }
            }
            (rays, keys)
        };
        let geom = self.geom;
        let mut memos = std::mem::take(&mut self.memos);
        let answer = memos.update_coded(&geom, (origin, codes, grid), || {
            let rays = all().0;
            let bounds = sweep_box(&geom, origin, &rays);
            (rays, bounds)
        });
        if let Some(memo) = answer {
            let mut st = IntegrateStats { rays: memo.rays(), ..Default::default() };
            self.fold_memo(memo, time, Some(belief), &mut seen, &mut st);
            self.memos = memos;
            return Ok(st);
        }
        self.memos = memos;
        let (rays, keys) = all();
        self.integrate_inner(&Sweep { time, origin, rays }, Some(&keys), Some(belief), seen, false)
    }

    /// The sweep's cells observed and folded in: from its origin's memo (`remember`, and the
    /// memo can answer), or by walking every ray on the map's threads.
    fn integrate_inner(
        &mut self,
        sweep: &Sweep,
        keys: Option<&[u32]>,
        belief: Option<Belief>,
        mut seen: impl FnMut(usize, bool, f32),
        remember: bool,
    ) -> Result<IntegrateStats, MapError> {
        // Rays per chunk a thread takes (below).
        const CHUNK: usize = 1024;
        if sweep.origin.iter().any(|v| !v.is_finite()) {
            return Err(MapError::BadSweep {
                time: sweep.time,
                reason: format!("sensor origin {:?} is not finite", sweep.origin),
            });
        }
        let mut st = IntegrateStats { rays: sweep.rays.len() as u64, ..Default::default() };
        let geom = self.geom;
        let (lo, hi) = sweep_box(&geom, sweep.origin, &sweep.rays);
        // A sweep from an origin swept from before: only its changed rays are walked (`memo`).
        // (Not when the caller asked a memo already: `integrate_coded`.)
        let mut memos = std::mem::take(&mut self.memos);
        if let Some(memo) = remember.then(|| memos.update(&geom, (sweep, keys), (lo, hi))).flatten() {
            self.fold_memo(memo, sweep.time, belief, &mut seen, &mut st);
            self.memos = memos;
            return Ok(st);
        }
        self.memos = memos;
        let w = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as usize);
        let stride = [1isize, w[0] as isize, (w[0] * w[1]) as isize];
        let mut marks = std::mem::take(&mut self.marks.0);
        marks.clear();
        marks.resize_with(w[0] * w[1] * w[2], || AtomicU8::new(0));
        let mut hits = std::mem::take(&mut self.hits);
        hits.clear();
        let mbox = MarkBox { lo, w, stride };
        // Rays are walked on several threads: every walk only ever stores 1 into the marks, so the
        // marks are the same whatever the number of threads or their interleaving.
        // Each thread walks its own contiguous share of the rays (neighbouring rays write the
        // same cache lines, so shares must not interleave), chunk by chunk from its front; a
        // thread done with its share takes chunks from the back of the others' (walks differ in
        // length, and equal shares would leave one thread waiting on another).
        let threads = if sweep.rays.len() >= 8 * CHUNK { self.threads.max(1) } else { 1 };
        let parts: Vec<(IntegrateStats, Vec<u32>)> = if threads == 1 {
            vec![mark_rays(&geom, sweep.origin, &sweep.rays, &mbox, &marks, std::mem::take(&mut hits))]
        } else {
            let chunks: Vec<&[Ray]> = sweep.rays.chunks(CHUNK).collect();
            let n = chunks.len();
            let shares: Vec<std::sync::Mutex<(usize, usize)>> =
                (0..threads).map(|t| std::sync::Mutex::new((t * n / threads, (t + 1) * n / threads))).collect();
            let take = |share: usize, front: bool| -> Option<usize> {
                let mut s = shares[share].lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                (s.0 < s.1).then(|| {
                    if front {
                        s.0 += 1;
                        s.0 - 1
                    } else {
                        s.1 -= 1;
                        s.1
                    }
                })
            };
            let worker = |t: usize| {
                let (mut st, mut hits) = (IntegrateStats::default(), Vec::new());
                while let Some(c) = take(t, true).or_else(|| (1..threads).find_map(|o| take((t + o) % threads, false)))
                {
                    let (part, h) = mark_rays(&geom, sweep.origin, chunks[c], &mbox, &marks, hits);
                    hits = h;
                    st.dropped_nonfinite += part.dropped_nonfinite;
                    st.end_outside += part.end_outside;
                    st.missed += part.missed;
                }
                (st, hits)
            };
            std::thread::scope(|scope| {
                let handles: Vec<_> = (1..threads).map(|t| scope.spawn(move || worker(t))).collect();
                let mut parts = vec![worker(0)];
                parts.extend(handles.into_iter().map(|h| h.join().expect("ray-walking thread panicked")));
                parts
            })
        };
        for (part, part_hits) in parts {
            st.dropped_nonfinite += part.dropped_nonfinite;
            st.end_outside += part.end_outside;
            st.missed += part.missed;
            // Occupied wins over free within the sweep.
            for &h in &part_hits {
                *marks[h as usize].get_mut() = 2;
            }
            if hits.capacity() < part_hits.capacity() {
                hits = part_hits;
            }
        }

        self.fold_marked(sweep.time, belief, (lo, w), |i| marks[i].load(Ordering::Relaxed), &mut seen, &mut st);
        self.marks.0 = marks;
        self.hits = hits;
        Ok(st)
    }

    /// The sweep a memo answered for, folded in: its rays' counts into `st`, the cells its walks
    /// cross or end in observed.
    fn fold_memo(
        &mut self,
        memo: &super::memo::Memo,
        time: SimTime,
        belief: Option<Belief>,
        seen: &mut impl FnMut(usize, bool, f32),
        st: &mut IntegrateStats,
    ) {
        memo.add_counts(st);
        let (cross, ends) = (&memo.cross, &memo.ends);
        self.fold_marked(time, belief, (memo.lo, memo.w), |i| u8::from(cross[i] > 0) + u8::from(ends[i] > 0), seen, st);
    }

    /// Updates every marked cell of the box (`lo`, widths `w`) once, in linear order: `mark(i)`
    /// of the box's `i`-th cell is 0 unseen, 1 seen free, 2 seen occupied.
    fn fold_marked(
        &mut self,
        time: SimTime,
        belief: Option<Belief>,
        (lo, w): ([u32; 3], [usize; 3]),
        mark: impl Fn(usize) -> u8,
        seen: &mut impl FnMut(usize, bool, f32),
        st: &mut IntegrateStats,
    ) {
        let geom = self.geom;
        // e^(−jωt) of every candidate, once for the whole sweep.
        let k = self.periods.len();
        let mut e = vec![0.0f32; 2 * k];
        for (i, p) in self.periods.iter().enumerate() {
            let u = p.unit(time);
            e[i] = u[0] as f32;
            e[k + i] = u[1] as f32;
        }
        // The belief's cos and sin at the sweep's time, as `predict` makes them.
        let cs = (belief == Some(Belief::Predicted)).then(|| self.cos_sin(time));
        // Now and then, the records put back in the order the cells are walked (the histories
        // made since were numbered as they came).
        if self.records.sweep().is_multiple_of(RENUMBER_EVERY) {
            self.renumber_records();
        }
        self.records.begin_sweep();
        self.stamp += 1;
        let mut scratch = CellScratch::new(k, self.threshold);
        for r in 0..w[1] * w[2] {
            let (y, z) = (lo[1] + (r % w[1]) as u32, lo[2] + (r / w[1]) as u32);
            for dx in 0..w[0] {
                let m = mark(r * w[0] + dx);
                if m != 0 {
                    let x = lo[0] + dx as u32;
                    let (b, l) = self.locate(x, y, z);
                    let p = if belief.is_some() { self.cell_belief(b, l, cs.as_deref()) } else { 0.0 };
                    seen(geom.index(x, y, z), m == 2, p);
                    self.observe(b, l, m == 2, &e, &mut scratch, st);
                }
            }
        }
    }

    /// One observation of cell `l` of block `b`, with the sweep's unit vectors `e`.
    fn observe(
        &mut self,
        b: usize,
        l: usize,
        occupied: bool,
        e: &[f32],
        sc: &mut CellScratch,
        st: &mut IntegrateStats,
    ) {
        if self.block_of[b] == NONE {
            self.block_of[b] = self.blocks.len() as u32;
            self.blocks.push((b as u32, Block::new()));
        }
        let bi = self.block_of[b] as usize;
        let block = &mut self.blocks[bi].1;
        block.changed = self.stamp;
        let slot = block.slot[l];
        let old_state = block.state[l];
        if slot == NONE {
            st.cells_new += 1;
        }
        let new_state = if occupied { CellState::Occupied } else { CellState::Free } as u8;
        if old_state != 0 && old_state != new_state {
            st.cells_changed += 1;
        }
        if occupied {
            st.cells_occupied += 1;
        } else {
            st.cells_free += 1;
        }
        let was_occupied = old_state == CellState::Occupied as u8;
        let key = (b * BLOCK_CELLS + l) as u64;
        let hashed = self.records.hashed();
        if hashed && slot != NONE {
            self.content = self.content.wrapping_sub(cell_term(key, old_state, self.records.record_hash(slot)));
        }
        let slot = self.records.observe(slot, was_occupied, occupied, e);
        if hashed {
            self.content = self.content.wrapping_add(cell_term(key, new_state, self.records.record_hash(slot)));
        }
        block.slot[l] = slot;
        block.state[l] = new_state;
        if Records::is_mixed(slot) {
            let [n, o] = self.records.counts(slot, occupied);
            refresh_record(block.pred_mut(self.order), l, self.order, n, o, self.records.mixed_sums(slot), sc);
        } else if let Some(pred) = &mut block.pred {
            // A uniform cell: its mean, and no periodic component (they stay zero).
            pred.alpha0[l] = if occupied { 1.0 } else { 0.0 };
        }
    }
}

/// What a sweep's observations are counted against (`Map4D::integrate_believing`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Belief {
    /// The map predicted for the sweep's time (ST).
    Predicted,
    /// The last observed map (SO).
    Observed,
}

/// The cell of point `p` moved by `margin` cells along each axis, clamped to the grid.
pub(super) fn cell_box(geom: &GridGeometry, p: [f64; 3], margin: f64) -> [u32; 3] {
    let inv = 1.0 / geom.resolution;
    [0, 1, 2].map(|i| {
        let v = ((p[i] - geom.origin[i]) * inv).floor() + margin;
        v.clamp(0.0, geom.dims[i] as f64 - 1.0) as u32
    })
}

/// The box of cells a sweep from `origin` with `rays` can touch: a segment's cells lie in the
/// box of its two end points (clamped to the grid). The walks compute cells as
/// (p − origin) · (1 / resolution), and their last cell from a + 1·(b − a): rounding can put a
/// walk's cell one step beyond the box of the end points' cells, so the box has a margin of one
/// cell (within the grid).
fn sweep_box(geom: &GridGeometry, origin: [f64; 3], rays: &[Ray]) -> ([u32; 3], [u32; 3]) {
    // (The cell of a point is monotone in each coordinate: the cells of the least and the
    // greatest coordinates bound them all.)
    // In f32, the rays' own type (widening to f64 is exact and keeps the order); a
    // non-finite end point leaves the bounds as they are.
    let (mut emin, mut emax) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for ray in rays {
        let e = ray.end;
        let finite = e[0].is_finite() & e[1].is_finite() & e[2].is_finite();
        for a in 0..3 {
            let (lo, hi) = if finite { (e[a], e[a]) } else { (f32::INFINITY, f32::NEG_INFINITY) };
            emin[a] = emin[a].min(lo);
            emax[a] = emax[a].max(hi);
        }
    }
    let pmin = [0, 1, 2].map(|a| origin[a].min(emin[a] as f64));
    let pmax = [0, 1, 2].map(|a| origin[a].max(emax[a] as f64));
    (cell_box(geom, pmin, -1.0), cell_box(geom, pmax, 1.0))
}

/// Per-sweep marks (scratch: a clone of the map starts without them).
#[derive(Debug, Default)]
pub(super) struct Marks(pub(super) Vec<AtomicU8>);

impl Clone for Marks {
    fn clone(&self) -> Self {
        Marks::default()
    }
}

/// The box of cells a sweep can touch, and its strides.
struct MarkBox {
    lo: [u32; 3],
    w: [usize; 3],
    stride: [isize; 3],
}

/// Walks `rays` from `origin`, storing 1 into the mark of every cell crossed; returns the counts
/// of dropped rays and the marks of the cells where rays hit a surface.
fn mark_rays(
    geom: &GridGeometry,
    origin: [f64; 3],
    rays: &[Ray],
    b: &MarkBox,
    marks: &[AtomicU8],
    mut hits: Vec<u32>,
) -> (IntegrateStats, Vec<u32>) {
    let mut st = IntegrateStats::default();
    let (lo, w) = (b.lo, b.w);
    let walker = raycast::Walker::new(geom, origin);
    for ray in rays {
        let end = [ray.end[0] as f64, ray.end[1] as f64, ray.end[2] as f64];
        if !(end[0].is_finite() && end[1].is_finite() && end[2].is_finite()) {
            st.dropped_nonfinite += 1;
            continue;
        }
        let Some(mut walk) = walker.walk(end) else {
            st.missed += 1;
            continue;
        };
        let deltas = [
            walk.step[0] as isize * b.stride[0],
            walk.step[1] as isize * b.stride[1],
            walk.step[2] as isize * b.stride[2],
        ];
        let s = walk.start;
        let mut idx = (s[0] - lo[0]) as usize + w[0] * ((s[1] - lo[1]) as usize + w[1] * (s[2] - lo[2]) as usize);
        // Relaxed stores of the same value: plain stores, no read-modify-write from step to step.
        marks[idx].store(1, Ordering::Relaxed);
        for _ in 0..walk.len() {
            idx = idx.wrapping_add_signed(walk.next_delta(deltas));
            marks[idx].store(1, Ordering::Relaxed);
        }
        match walk.clip {
            Clip::Inside => {
                if ray.hit {
                    hits.push(idx as u32);
                }
            }
            Clip::EndOutside => st.end_outside += 1,
            Clip::Missed => st.missed += 1,
        }
    }
    (st, hits)
}
