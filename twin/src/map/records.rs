//! The learning records of observed cells: per cell, its counts and the FreMEn sums of every
//! candidate period, in two classes.
//!
//! - A **uniform** cell (every observation so far alike, free or occupied: most of a map) needs
//!   only its observation count and Σ e^(−jωt): its Σ s·e^(−jωt) is either 0 or exactly Σ e^(−jωt)
//!   (the same additions in the same order), and its spectrum is exactly zero. Both depend only on
//!   *when* the cell was observed, and cells seen by the same sweeps (a room's free space seen from
//!   the same stops) have the same history: uniform cells share a **history** record (count,
//!   Σ e^(−jωt), the number of cells referring to it). A sweep moves the cells of one history that
//!   it observes to one new history, made once (`e` added once, not once per cell); a history
//!   that only one cell refers to is updated in place, and one no cell refers to any more is
//!   reused. The sums are bit for bit those of keeping one record per cell: each is the same
//!   additions in the same order.
//! - A **mixed** cell keeps both counts and both sums of its own.
//!
//! When a uniform cell sees its first different state it moves to the mixed class; its
//! Σ s·e^(−jωt) is rebuilt exactly (0, or Σ e^(−jωt)), so the result is bit for bit what keeping
//! both sums all along gives. Histories are reused last-freed first and cells are updated in
//! linear order, and every 128 sweeps the records are renumbered in the grid's linear order
//! (`Records::renumber`, so that a sweep's updates walk the pools in order), so the layout is a
//! pure function of the observations.

use std::collections::HashMap;

/// Slot of a cell never observed.
pub(crate) const NONE: u32 = u32::MAX;
/// Slot bit of a uniform cell (the rest is the index of its history).
const UNIFORM: u32 = 1 << 31;

/// Makes room for one more record of `stride` items, growing by an eighth (at least 64
/// records) rather than doubling, so that at most about an eighth of the pool is ever slack.
fn grow<T>(v: &mut Vec<T>, stride: usize) {
    if v.len() + stride > v.capacity() {
        let records = (v.len() / stride / 8).max(64);
        v.reserve_exact(records * stride);
    }
}

/// A pool serialized with its capacity (a run's checkpoint): the map's memory figure counts
/// capacity, which a resumed run must find as the run left it.
mod keep_capacity {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::plain::{Of, Plain};

    pub fn serialize<T: Plain, S: Serializer>(v: &Vec<T>, s: S) -> Result<S::Ok, S::Error> {
        (v.capacity() as u64, Of(v.as_slice())).serialize(s)
    }

    pub fn deserialize<'de, T: Plain, D: Deserializer<'de>>(d: D) -> Result<Vec<T>, D::Error> {
        let (cap, Of(v)): (u64, Of<Vec<T>>) = Deserialize::deserialize(d)?;
        let cap = usize::try_from(cap).map_err(serde::de::Error::custom)?;
        if cap < v.len() || cap > v.len().saturating_mul(2).max(1 << 20) {
            return Err(serde::de::Error::custom(format!("a pool of {} records with a capacity of {cap}", v.len())));
        }
        // The deserializer grew `v` as it read it (past a megabyte, by doubling from a cautious
        // first guess): it may hold more than `cap`. Its records go into a pool of exactly `cap`.
        let mut pool = Vec::new();
        pool.reserve_exact(cap);
        pool.extend(v);
        Ok(pool)
    }

    #[cfg(test)]
    mod tests {
        #[derive(serde::Serialize, serde::Deserialize)]
        struct Pool(#[serde(with = "super")] Vec<f32>);

        #[test]
        fn a_large_pool_reads_back_with_its_capacity() {
            // More than the megabyte a deserializer reserves before it knows better.
            for (len, cap) in [(10usize, 64usize), (3_000_001, 3_375_000), (700_000, 700_000)] {
                let mut v = Vec::with_capacity(cap);
                v.extend((0..len).map(|i| i as f32));
                assert_eq!(v.capacity(), cap);
                let bytes = postcard::to_stdvec(&Pool(v)).unwrap();
                let back: Pool = postcard::from_bytes(&bytes).unwrap();
                assert_eq!((back.0.len(), back.0.capacity()), (len, cap));
            }
        }
    }
}

/// Puts record `old[i]` (`stride` items each) of `v` at `i`, in place (cycle by cycle);
/// `old` is a permutation of the records. `done` is scratch.
fn permute<T: Copy>(v: &mut [T], stride: usize, old: &[u32], done: &mut Vec<bool>) {
    debug_assert_eq!(v.len(), old.len() * stride);
    done.clear();
    done.resize(old.len(), false);
    let mut tmp: Vec<T> = Vec::with_capacity(stride);
    for start in 0..old.len() {
        if done[start] || old[start] as usize == start {
            done[start] = true;
            continue;
        }
        tmp.clear();
        tmp.extend_from_slice(&v[start * stride..(start + 1) * stride]);
        let mut at = start;
        loop {
            done[at] = true;
            let from = old[at] as usize;
            if from == start {
                v[at * stride..(at + 1) * stride].copy_from_slice(&tmp);
                break;
            }
            v.copy_within(from * stride..(from + 1) * stride, at * stride);
            at = from;
        }
    }
}

/// A 64-bit mix (the finaliser of SplitMix64).
#[inline]
pub(crate) fn mix64(mut x: u64) -> u64 {
    x ^= x >> 30;
    x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x ^= x >> 27;
    x = x.wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// A hash of a record's content: its class `tag`, counts and the bits of its sums (each word
/// times an odd constant of its position, so that moving or changing any word changes it).
fn content_hash(tag: u64, counts: [u32; 2], sums: &[f32]) -> u64 {
    // Eight 32-bit lanes (the loop vectorises), mixed together at the end.
    let mut acc = [0u32; 8];
    for (i, chunk) in sums.chunks(8).enumerate() {
        for (j, v) in chunk.iter().enumerate() {
            let k = (((i * 8 + j) as u32) << 1 | 1).wrapping_mul(0x9e37_79b9);
            acc[j] = acc[j].wrapping_add((v.to_bits() ^ 0x5bd1_e995).wrapping_mul(k));
        }
    }
    let mut h = mix64(tag ^ mix64((counts[0] as u64) << 32 | counts[1] as u64));
    for pair in acc.chunks(2) {
        h = mix64(h ^ ((pair[0] as u64) << 32 | pair[1] as u64));
    }
    h
}

/// Per history: what it moves to in the current sweep.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Next {
    /// The sweep (`Records::sweep`) in which `to` was made; 0 never.
    sweep: u32,
    to: u32,
}

impl crate::plain::Plain for Next {
    const BYTES: usize = 8;
    fn put(self, out: &mut [u8]) {
        crate::plain::Plain::put([self.sweep, self.to], out);
    }
    fn get(b: &[u8]) -> Option<Self> {
        <[u32; 2] as crate::plain::Plain>::get(b).map(|[sweep, to]| Next { sweep, to })
    }
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub(crate) struct Records {
    k: usize,
    /// Uniform histories: observation count, cells referring to it (0: free), Re Σe, Im Σe over
    /// the K candidates (2K floats), and what it moves to in the current sweep.
    #[serde(with = "keep_capacity")]
    hist_n: Vec<u32>,
    #[serde(with = "keep_capacity")]
    hist_refs: Vec<u32>,
    #[serde(with = "keep_capacity")]
    hist_bal: Vec<f32>,
    #[serde(with = "keep_capacity")]
    hist_next: Vec<Next>,
    /// A hash of each history's content (count and sums' bits), for the map's digest.
    #[serde(with = "keep_capacity")]
    hist_hash: Vec<u64>,
    /// Histories no cell refers to, reused last first.
    #[serde(with = "keep_capacity")]
    free: Vec<u32>,
    uniform_cells: usize,
    /// The current sweep (1, 2, …), and the history of the cells it observes for the first time.
    sweep: u32,
    first: Next,
    /// While a map is loaded: the history of each (count, Σe bits) seen so far.
    #[serde(skip)]
    restoring: HashMap<(u32, Vec<u32>), u32>,
    /// Mixed cells: [observations, occupied], and Re Σe, Im Σe, Re Σs·e, Im Σs·e (4K floats).
    #[serde(with = "keep_capacity")]
    mix_counts: Vec<[u32; 2]>,
    #[serde(with = "keep_capacity")]
    mix_sums: Vec<f32>,
    /// A hash of each mixed record's content, for the map's digest.
    #[serde(with = "keep_capacity")]
    mix_hash: Vec<u64>,
    /// Whether the hashes are kept up to date as records change (`Map4D::keep_digest`); when
    /// not, they are stale and read afresh.
    hashed: bool,
}

impl Records {
    pub(crate) fn new(k: usize) -> Self {
        Records {
            k,
            hist_n: Vec::new(),
            hist_refs: Vec::new(),
            hist_bal: Vec::new(),
            hist_next: Vec::new(),
            hist_hash: Vec::new(),
            free: Vec::new(),
            uniform_cells: 0,
            sweep: 0,
            first: Next::default(),
            restoring: HashMap::new(),
            mix_counts: Vec::new(),
            mix_sums: Vec::new(),
            mix_hash: Vec::new(),
            hashed: true,
        }
    }

    /// Whether each record's hash is kept up to date.
    pub(crate) fn hashed(&self) -> bool {
        self.hashed
    }

    /// Each record's hash kept up to date from now on (every one made afresh, when they were
    /// not), or no longer.
    pub(crate) fn keep_hashes(&mut self, keep: bool) {
        if keep && !self.hashed {
            self.hashed = true;
            (0..self.hist_n.len()).for_each(|h| self.rehash_history(h));
            (0..self.mix_counts.len()).for_each(|m| self.rehash_mixed(m));
        }
        self.hashed = keep;
    }

    /// Cells observed at least once.
    pub(crate) fn len(&self) -> usize {
        self.uniform_cells + self.mix_counts.len()
    }

    /// Cells in the mixed class.
    pub(crate) fn mixed(&self) -> usize {
        self.mix_counts.len()
    }

    /// Histories in use (shared by the uniform cells).
    pub(crate) fn histories(&self) -> usize {
        self.hist_n.len() - self.free.len()
    }

    /// Heap bytes held.
    pub(crate) fn bytes(&self) -> usize {
        self.hist_n.capacity() * 4
            + self.hist_refs.capacity() * 4
            + self.hist_bal.capacity() * 4
            + self.hist_next.capacity() * std::mem::size_of::<Next>()
            + self.free.capacity() * 4
            + self.mix_counts.capacity() * 8
            + self.mix_sums.capacity() * 4
            + self.hist_hash.capacity() * 8
            + self.mix_hash.capacity() * 8
    }

    /// Starts a sweep: the observations that follow, until the next call, are at one time.
    pub(crate) fn begin_sweep(&mut self) {
        self.sweep = self.sweep.wrapping_add(1);
        if self.sweep == 0 {
            // After 2^32 sweeps: forget every stamp once, so none can be taken for the current one.
            self.hist_next.iter_mut().for_each(|n| n.sweep = 0);
            self.first.sweep = 0;
            self.sweep = 1;
        }
    }

    /// A new history of `n` observations whose sums are `bal` (or, when `bal` is `None`, copied
    /// from history `from` plus `e`), referred to by no cell yet.
    fn new_history(&mut self, n: u32, from: Option<usize>, e: &[f32]) -> u32 {
        let k2 = 2 * self.k;
        let h = if let Some(h) = self.free.pop() {
            h as usize
        } else {
            let h = self.hist_n.len();
            assert!(h < (UNIFORM - 1) as usize, "more than 2^31 histories");
            grow(&mut self.hist_n, 1);
            grow(&mut self.hist_refs, 1);
            grow(&mut self.hist_next, 1);
            grow(&mut self.hist_hash, 1);
            grow(&mut self.hist_bal, k2);
            self.hist_n.push(0);
            self.hist_refs.push(0);
            self.hist_next.push(Next::default());
            self.hist_hash.push(0);
            self.hist_bal.resize((h + 1) * k2, 0.0);
            h
        };
        self.hist_n[h] = n;
        self.hist_refs[h] = 0;
        self.hist_next[h] = Next::default();
        match from {
            Some(f) => {
                let (a, b) = if f < h {
                    let (lo, hi) = self.hist_bal.split_at_mut(h * k2);
                    (&lo[f * k2..(f + 1) * k2], &mut hi[..k2])
                } else {
                    let (lo, hi) = self.hist_bal.split_at_mut(f * k2);
                    (&hi[..k2], &mut lo[h * k2..(h + 1) * k2])
                };
                for ((out, x), y) in b.iter_mut().zip(a).zip(e) {
                    *out = *x + *y;
                }
            }
            None => {
                for (out, y) in self.hist_bal[h * k2..(h + 1) * k2].iter_mut().zip(e) {
                    *out = 0.0 + *y;
                }
            }
        }
        self.rehash_history(h);
        h as u32
    }

    fn rehash_history(&mut self, h: usize) {
        if !self.hashed {
            return;
        }
        let k2 = 2 * self.k;
        self.hist_hash[h] = content_hash(1, [self.hist_n[h], 0], &self.hist_bal[h * k2..(h + 1) * k2]);
    }

    fn rehash_mixed(&mut self, m: usize) {
        if !self.hashed {
            return;
        }
        let k4 = 4 * self.k;
        self.mix_hash[m] = content_hash(2, self.mix_counts[m], &self.mix_sums[m * k4..(m + 1) * k4]);
    }

    /// The hash of the record in `slot` (cached), for the map's digest.
    pub(crate) fn record_hash(&self, slot: u32) -> u64 {
        match slot {
            NONE => 0,
            s if s & UNIFORM != 0 => self.hist_hash[(s & !UNIFORM) as usize],
            s => self.mix_hash[s as usize],
        }
    }

    /// The hash of the record in `slot`, computed afresh from its content.
    pub(crate) fn record_hash_fresh(&self, slot: u32) -> u64 {
        match slot {
            NONE => 0,
            s if s & UNIFORM != 0 => {
                let (n, bal) = self.history(s & !UNIFORM);
                content_hash(1, [n, 0], bal)
            }
            s => content_hash(2, self.mix_counts[s as usize], self.mixed_sums(s)),
        }
    }

    /// One cell leaves history `h`.
    fn release(&mut self, h: usize) {
        self.hist_refs[h] -= 1;
        if self.hist_refs[h] == 0 {
            self.free.push(h as u32);
        }
    }

    /// Adds one observation at the sweep's unit vectors `e` (Re over K, then Im over K) to the
    /// cell in `slot` (`NONE` for a new cell), whose observations so far were occupied if
    /// `was_occupied` (for a uniform cell, its last state is the state of them all). Returns the
    /// cell's slot after the update. Every cell is observed at most once between two
    /// `begin_sweep` calls.
    pub(crate) fn observe(&mut self, slot: u32, was_occupied: bool, occupied: bool, e: &[f32]) -> u32 {
        let k2 = 2 * self.k;
        if slot == NONE {
            if self.first.sweep != self.sweep {
                self.first = Next { sweep: self.sweep, to: self.new_history(1, None, e) };
            }
            let h = self.first.to;
            self.hist_refs[h as usize] += 1;
            self.uniform_cells += 1;
            return UNIFORM | h;
        }
        if slot & UNIFORM != 0 {
            let h = (slot & !UNIFORM) as usize;
            if was_occupied == occupied {
                let next = self.hist_next[h];
                let to = if next.sweep == self.sweep {
                    next.to
                } else if self.hist_refs[h] == 1 {
                    // This cell alone has this history: update it in place.
                    self.hist_n[h] += 1;
                    for (x, y) in self.hist_bal[h * k2..(h + 1) * k2].iter_mut().zip(e) {
                        *x += *y;
                    }
                    self.rehash_history(h);
                    return slot;
                } else {
                    let to = self.new_history(self.hist_n[h] + 1, Some(h), e);
                    self.hist_next[h] = Next { sweep: self.sweep, to };
                    to
                };
                self.hist_refs[to as usize] += 1;
                self.release(h);
                return UNIFORM | to;
            }
            // The first different state: become mixed, rebuilding Σ s·e exactly.
            let n = self.hist_n[h];
            let m = self.mix_counts.len();
            assert!(m < UNIFORM as usize, "more than 2^31 mixed cells");
            grow(&mut self.mix_counts, 1);
            grow(&mut self.mix_sums, 2 * k2);
            self.mix_counts.push([n + 1, if was_occupied { n } else { 0 } + occupied as u32]);
            let start = self.mix_sums.len();
            self.mix_sums.extend_from_slice(&self.hist_bal[h * k2..(h + 1) * k2]);
            if was_occupied {
                self.mix_sums.extend_from_within(start..start + k2);
            } else {
                self.mix_sums.resize(start + 2 * k2, 0.0);
            }
            self.release(h);
            self.uniform_cells -= 1;
            let sums = &mut self.mix_sums[start..];
            let (b, s) = sums.split_at_mut(k2);
            for (x, y) in b.iter_mut().zip(e) {
                *x += *y;
            }
            if occupied {
                for (x, y) in s.iter_mut().zip(e) {
                    *x += *y;
                }
            }
            grow(&mut self.mix_hash, 1);
            self.mix_hash.push(0);
            self.rehash_mixed(m);
            return m as u32;
        }
        let m = slot as usize;
        let c = &mut self.mix_counts[m];
        c[0] += 1;
        c[1] += occupied as u32;
        let sums = &mut self.mix_sums[m * 2 * k2..(m + 1) * 2 * k2];
        let (b, s) = sums.split_at_mut(k2);
        for (x, y) in b.iter_mut().zip(e) {
            *x += *y;
        }
        if occupied {
            for (x, y) in s.iter_mut().zip(e) {
                *x += *y;
            }
        }
        self.rehash_mixed(m);
        slot
    }

    /// The current sweep's number (1, 2, …; it wraps after 2^32 sweeps).
    pub(crate) fn sweep(&self) -> u32 {
        self.sweep
    }

    /// Renumbers the records in the order their cells are visited: `visit` is called once and
    /// must call `slot` once with the slot of every observed cell (never twice for one cell),
    /// storing back the cell's new slot it returns. Histories get their numbers as cells first
    /// refer to them, the free ones the numbers after (reused lowest first), mixed records as
    /// their cells come; every pool keeps its length and capacity, the content and the counts
    /// are unchanged. A sweep's updates then walk the pools in the order they walk the cells.
    /// Only between sweeps (what each history moved to in the current sweep is forgotten).
    pub(crate) fn renumber(&mut self, visit: impl FnOnce(&mut dyn FnMut(u32) -> u32)) {
        let (nh, nm) = (self.hist_n.len(), self.mix_counts.len());
        let mut new_of_old = vec![NONE; nh];
        let mut hist_old: Vec<u32> = Vec::with_capacity(nh);
        let mut mix_old: Vec<u32> = Vec::with_capacity(nm);
        visit(&mut |slot| match slot {
            NONE => NONE,
            s if s & UNIFORM != 0 => {
                let h = (s & !UNIFORM) as usize;
                if new_of_old[h] == NONE {
                    new_of_old[h] = hist_old.len() as u32;
                    hist_old.push(h as u32);
                }
                UNIFORM | new_of_old[h]
            }
            s => {
                mix_old.push(s);
                (mix_old.len() - 1) as u32
            }
        });
        assert_eq!(hist_old.len(), nh - self.free.len(), "a history in use that no cell refers to");
        assert_eq!(mix_old.len(), nm, "a mixed record that no cell refers to");
        // The free histories after those in use, in their old order.
        hist_old.extend((0..nh as u32).filter(|&h| new_of_old[h as usize] == NONE));
        let mut done = Vec::new();
        permute(&mut self.hist_n, 1, &hist_old, &mut done);
        permute(&mut self.hist_refs, 1, &hist_old, &mut done);
        permute(&mut self.hist_hash, 1, &hist_old, &mut done);
        permute(&mut self.hist_bal, 2 * self.k, &hist_old, &mut done);
        permute(&mut self.mix_counts, 1, &mix_old, &mut done);
        permute(&mut self.mix_hash, 1, &mix_old, &mut done);
        permute(&mut self.mix_sums, 4 * self.k, &mix_old, &mut done);
        self.hist_next.iter_mut().for_each(|n| *n = Next::default());
        self.first = Next::default();
        let live = (nh - self.free.len()) as u32;
        self.free.clear();
        // Popped from the back: the lowest first.
        self.free.extend((live..nh as u32).rev());
    }

    /// The cells referring to each history, and the free histories (for consistency checks).
    #[cfg(test)]
    pub(crate) fn history_refs(&self) -> (&[u32], &[u32]) {
        (&self.hist_refs, &self.free)
    }

    pub(crate) fn is_mixed(slot: u32) -> bool {
        slot != NONE && slot & UNIFORM == 0
    }

    /// [observations, occupied] of the cell in `slot`, whose last state is `occupied`.
    pub(crate) fn counts(&self, slot: u32, occupied: bool) -> [u32; 2] {
        match slot {
            NONE => [0, 0],
            s if s & UNIFORM != 0 => {
                let n = self.hist_n[(s & !UNIFORM) as usize];
                [n, if occupied { n } else { 0 }]
            }
            s => self.mix_counts[s as usize],
        }
    }

    /// The 4K sums of a mixed cell.
    pub(crate) fn mixed_sums(&self, slot: u32) -> &[f32] {
        let k4 = 4 * self.k;
        &self.mix_sums[slot as usize * k4..(slot as usize + 1) * k4]
    }

    /// The 4K sums of any observed cell (Σe, then Σs·e), as if both were kept: for saving and
    /// for digests.
    pub(crate) fn sums(&self, slot: u32, occupied: bool, out: &mut Vec<f32>) {
        out.clear();
        if slot & UNIFORM != 0 {
            let k2 = 2 * self.k;
            let i = (slot & !UNIFORM) as usize;
            let bal = &self.hist_bal[i * k2..(i + 1) * k2];
            out.extend_from_slice(bal);
            if occupied {
                out.extend_from_slice(bal);
            } else {
                out.resize(2 * k2, 0.0);
            }
        } else {
            out.extend_from_slice(self.mixed_sums(slot));
        }
    }

    /// Restores a cell from its counts and 4K sums (as `sums` gives them); returns its slot.
    /// Uniform cells with the same count and sums, bit for bit, share one history again (they
    /// behave identically from here on, whether or not they were one history when saved).
    /// `end_restore` ends a load.
    pub(crate) fn restore(&mut self, counts: [u32; 2], sums: &[f32]) -> u32 {
        let [n, o] = counts;
        let k2 = 2 * self.k;
        if o == 0 || o == n {
            let key = (n, sums[..k2].iter().map(|v| v.to_bits()).collect::<Vec<u32>>());
            let h = if let Some(&h) = self.restoring.get(&key) {
                h
            } else {
                let h = self.restore_history(n, &sums[..k2]);
                self.restoring.insert(key, h);
                h
            };
            self.hist_refs[h as usize] += 1;
            self.uniform_cells += 1;
            UNIFORM | h
        } else {
            self.mix_counts.push(counts);
            self.mix_sums.extend_from_slice(&sums[..2 * k2]);
            self.mix_hash.push(0);
            self.rehash_mixed(self.mix_counts.len() - 1);
            (self.mix_counts.len() - 1) as u32
        }
    }

    /// The count and Σe of history `h` (for saving).
    pub(crate) fn history(&self, h: u32) -> (u32, &[f32]) {
        let k2 = 2 * self.k;
        let h = h as usize;
        (self.hist_n[h], &self.hist_bal[h * k2..(h + 1) * k2])
    }

    /// The history of a uniform slot.
    pub(crate) fn history_of_slot(slot: u32) -> Option<u32> {
        (slot != NONE && slot & UNIFORM != 0).then_some(slot & !UNIFORM)
    }

    /// A history of `n` observations with sums `bal` (2K floats), no cell referring to it yet
    /// (for loading).
    pub(crate) fn restore_history(&mut self, n: u32, bal: &[f32]) -> u32 {
        let k2 = 2 * self.k;
        let h = self.new_history(n, None, &[]);
        self.hist_bal[h as usize * k2..(h as usize + 1) * k2].copy_from_slice(&bal[..k2]);
        self.rehash_history(h as usize);
        h
    }

    /// One more uniform cell of history `h` (for loading); its slot.
    pub(crate) fn restore_uniform(&mut self, h: u32) -> u32 {
        self.hist_refs[h as usize] += 1;
        self.uniform_cells += 1;
        UNIFORM | h
    }

    /// Ends a load (drops its table of histories).
    pub(crate) fn end_restore(&mut self) {
        self.restoring = HashMap::new();
        // A history no loaded cell refers to is free.
        let mut free = vec![false; self.hist_refs.len()];
        for &h in &self.free {
            free[h as usize] = true;
        }
        for (h, was_free) in free.into_iter().enumerate() {
            if self.hist_refs[h] == 0 && !was_free {
                self.free.push(h as u32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Shared histories and the two classes give, bit for bit, the sums of keeping both sums of
    /// every cell all along, whatever subset of the cells each sweep observes.
    #[test]
    fn classes_and_histories_are_exact() {
        let k = 3;
        let cells = 12;
        let mut r = Records::new(k);
        let mut reference = vec![vec![0.0f32; 4 * k]; cells];
        let mut slots = vec![NONE; cells];
        let mut last = vec![false; cells];
        let mut count = vec![[0u32; 2]; cells];
        for step in 0..40usize {
            r.begin_sweep();
            let e: Vec<f32> = (0..2 * k).map(|j| libm::sinf((step * 7 + j) as f32 * 0.37)).collect();
            for c in 0..cells {
                // Cells 0-3 seen at every sweep, 4-7 at every other, 8-11 at a pseudo-random
                // third; cells 0, 4 and 8 change state now and then.
                let seen = match c / 4 {
                    0 => true,
                    1 => step % 2 == 0,
                    _ => (step * 31 + c * 17) % 3 == 0,
                };
                if !seen {
                    continue;
                }
                let occ = if c % 4 == 0 { (step / 5 + c) % 3 == 0 } else { c % 2 == 1 };
                slots[c] = r.observe(slots[c], last[c], occ, &e);
                last[c] = occ;
                count[c][0] += 1;
                count[c][1] += occ as u32;
                for j in 0..2 * k {
                    reference[c][j] += e[j];
                    if occ {
                        reference[c][2 * k + j] += e[j];
                    }
                }
            }
            for c in 0..cells {
                if slots[c] == NONE {
                    continue;
                }
                let mut got = Vec::new();
                r.sums(slots[c], last[c], &mut got);
                assert_eq!(
                    got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    reference[c].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "cell {c} after sweep {step}"
                );
                assert_eq!(r.counts(slots[c], last[c]), count[c]);
            }
            // Every history in use is referred to by as many cells as it counts.
            let mut refs = vec![0u32; r.hist_refs.len()];
            for &s in &slots {
                if let Some(h) = Records::history_of_slot(s).map(|h| h as usize) {
                    refs[h] += 1;
                }
            }
            assert_eq!(refs, r.hist_refs);
        }
        assert_eq!(r.len(), cells);
        assert_eq!(r.mixed(), 3);
        // Cells 1-3 share one history, 5-7 another; 9-11 were seen by different sweeps.
        let h = |c: usize| Records::history_of_slot(slots[c]).unwrap();
        assert!(h(1) == h(2) && h(2) == h(3));
        assert!(h(5) == h(6) && h(6) == h(7));
        assert!(h(1) != h(5));
        assert!(r.histories() <= 2 + 3);
        assert!(r.bytes() > 0);
    }

    /// A history no cell refers to any more is reused.
    #[test]
    fn free_histories_are_reused() {
        let mut r = Records::new(1);
        r.begin_sweep();
        let a = r.observe(NONE, false, false, &[1.0, 0.0]);
        let b = r.observe(NONE, false, false, &[1.0, 0.0]);
        assert_eq!(a, b, "two cells first seen by one sweep share a history");
        r.begin_sweep();
        let a = r.observe(a, false, false, &[0.0, 1.0]);
        let b = r.observe(b, false, true, &[0.0, 1.0]);
        assert!(Records::is_mixed(b));
        assert_eq!(r.histories(), 1);
        // The first history was left by both cells; the next new cell takes it.
        r.begin_sweep();
        let c = r.observe(NONE, false, false, &[0.5, 0.5]);
        assert_ne!(a, c);
        assert_eq!(r.hist_n.len(), 2, "no third history allocated");
        assert_eq!(r.counts(a, false), [2, 0]);
        assert_eq!(r.counts(b, true), [2, 1]);
        assert_eq!(r.counts(c, false), [1, 0]);
    }
}
