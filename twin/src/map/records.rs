//! The learning records of observed cells: per cell, its counts and the FreMEn sums of every
//! candidate period, in two classes.
//!
//! - A **uniform** cell (every observation so far alike, free or occupied: most of a map) keeps
//!   its observation count and Σ e^(−jωt) only: its Σ s·e^(−jωt) is either 0 or exactly Σ e^(−jωt)
//!   (the same additions in the same order), and its spectrum is exactly zero.
//! - A **mixed** cell keeps both counts and both sums.
//!
//! When a uniform cell sees its first different state it moves to the mixed class; its
//! Σ s·e^(−jωt) is rebuilt exactly (0, or Σ e^(−jωt)), so the result is bit for bit what keeping
//! both sums all along gives. Its uniform record is taken out by moving the last uniform record
//! into its place (each uniform record knows the cell that owns it, so that cell's slot can be
//! updated): the pool has no holes, and its layout is a pure function of the observations.

/// Slot of a cell never observed.
pub(crate) const NONE: u32 = u32::MAX;
/// Slot bit of a uniform record (the rest is its index).
const UNIFORM: u32 = 1 << 31;

/// Makes room for one more record of `stride` items, growing by an eighth (at least 64
/// records) rather than doubling, so that at most about an eighth of the pool is ever slack.
fn grow<T>(v: &mut Vec<T>, stride: usize) {
    if v.len() + stride > v.capacity() {
        let records = (v.len() / stride / 8).max(64);
        v.reserve_exact(records * stride);
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Records {
    k: usize,
    /// Uniform cells: observation count, and Re Σe, Im Σe over the K candidates (2K floats).
    uni_n: Vec<u32>,
    uni_bal: Vec<f32>,
    /// The cell owning each uniform record (its key: block index · 512 + index in the block).
    uni_owner: Vec<u32>,
    /// Mixed cells: [observations, occupied], and Re Σe, Im Σe, Re Σs·e, Im Σs·e (4K floats).
    mix_counts: Vec<[u32; 2]>,
    mix_sums: Vec<f32>,
}

impl Records {
    pub(crate) fn new(k: usize) -> Self {
        Records {
            k,
            uni_n: Vec::new(),
            uni_bal: Vec::new(),
            uni_owner: Vec::new(),
            mix_counts: Vec::new(),
            mix_sums: Vec::new(),
        }
    }

    /// Cells observed at least once.
    pub(crate) fn len(&self) -> usize {
        self.uni_n.len() + self.mix_counts.len()
    }

    /// Cells in the mixed class.
    pub(crate) fn mixed(&self) -> usize {
        self.mix_counts.len()
    }

    /// Heap bytes held.
    pub(crate) fn bytes(&self) -> usize {
        self.uni_n.capacity() * 4
            + self.uni_bal.capacity() * 4
            + self.uni_owner.capacity() * 4
            + self.mix_counts.capacity() * 8
            + self.mix_sums.capacity() * 4
    }

    /// Adds one observation at the sweep's unit vectors `e` (Re over K, then Im over K) to the
    /// cell in `slot` (`NONE` for a new cell), whose observations so far were occupied if
    /// `was_occupied` (for a uniform cell, its last state is the state of them all); `owner` is
    /// the cell's key. Returns the cell's slot after the update and, when another cell's record
    /// was moved, that cell's key and new slot.
    pub(crate) fn observe(
        &mut self,
        slot: u32,
        owner: u32,
        was_occupied: bool,
        occupied: bool,
        e: &[f32],
    ) -> (u32, Option<(u32, u32)>) {
        let k2 = 2 * self.k;
        if slot == NONE {
            let i = self.uni_n.len();
            assert!(i < (UNIFORM - 1) as usize, "more than 2^31 uniform cells");
            grow(&mut self.uni_n, 1);
            grow(&mut self.uni_owner, 1);
            grow(&mut self.uni_bal, k2);
            self.uni_n.push(1);
            self.uni_owner.push(owner);
            self.uni_bal.extend(e.iter().map(|y| 0.0 + *y));
            return (UNIFORM | i as u32, None);
        }
        if slot & UNIFORM != 0 {
            let i = (slot & !UNIFORM) as usize;
            let bal = &mut self.uni_bal[i * k2..(i + 1) * k2];
            if was_occupied == occupied {
                self.uni_n[i] += 1;
                for (x, y) in bal.iter_mut().zip(e) {
                    *x += *y;
                }
                return (slot, None);
            }
            // The first different state: become mixed, rebuilding Σ s·e exactly.
            let n = self.uni_n[i];
            let m = self.mix_counts.len();
            grow(&mut self.mix_counts, 1);
            grow(&mut self.mix_sums, 2 * k2);
            self.mix_counts.push([n + 1, if was_occupied { n } else { 0 } + occupied as u32]);
            let start = self.mix_sums.len();
            self.mix_sums.extend_from_slice(bal);
            if was_occupied {
                self.mix_sums.extend_from_slice(bal);
            } else {
                self.mix_sums.resize(start + 2 * k2, 0.0);
            }
            let moved = self.remove_uniform(i);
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
            assert!(m < UNIFORM as usize, "more than 2^31 mixed cells");
            return (m as u32, moved);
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
        (slot, None)
    }

    /// Takes uniform record `i` out by moving the last one into its place; returns the moved
    /// record's owner and its new slot.
    fn remove_uniform(&mut self, i: usize) -> Option<(u32, u32)> {
        let k2 = 2 * self.k;
        let last = self.uni_n.len() - 1;
        self.uni_n.swap_remove(i);
        self.uni_owner.swap_remove(i);
        if i != last {
            self.uni_bal.copy_within(last * k2..(last + 1) * k2, i * k2);
        }
        self.uni_bal.truncate(last * k2);
        if self.uni_n.capacity() > 2 * self.uni_n.len() + 128 {
            let keep = self.uni_n.len() + self.uni_n.len() / 8;
            self.uni_n.shrink_to(keep);
            self.uni_owner.shrink_to(keep);
            self.uni_bal.shrink_to(keep * k2);
        }
        (i != last).then(|| (self.uni_owner[i], UNIFORM | i as u32))
    }

    /// The owner key of a uniform slot (for consistency checks).
    #[cfg(test)]
    pub(crate) fn uniform_owner(&self, slot: u32) -> Option<u32> {
        (slot != NONE && slot & UNIFORM != 0).then(|| self.uni_owner[(slot & !UNIFORM) as usize])
    }

    pub(crate) fn is_mixed(slot: u32) -> bool {
        slot != NONE && slot & UNIFORM == 0
    }

    /// [observations, occupied] of the cell in `slot`, whose last state is `occupied`.
    pub(crate) fn counts(&self, slot: u32, occupied: bool) -> [u32; 2] {
        match slot {
            NONE => [0, 0],
            s if s & UNIFORM != 0 => {
                let n = self.uni_n[(s & !UNIFORM) as usize];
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
    /// digests.
    pub(crate) fn sums(&self, slot: u32, occupied: bool, out: &mut Vec<f32>) {
        out.clear();
        if slot & UNIFORM != 0 {
            let k2 = 2 * self.k;
            let i = (slot & !UNIFORM) as usize;
            let bal = &self.uni_bal[i * k2..(i + 1) * k2];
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
    pub(crate) fn restore(&mut self, counts: [u32; 2], sums: &[f32], owner: u32) -> u32 {
        let [n, o] = counts;
        let k2 = 2 * self.k;
        if o == 0 || o == n {
            let i = self.uni_n.len();
            self.uni_n.push(n);
            self.uni_owner.push(owner);
            self.uni_bal.extend_from_slice(&sums[..k2]);
            UNIFORM | i as u32
        } else {
            self.mix_counts.push(counts);
            self.mix_sums.extend_from_slice(&sums[..2 * k2]);
            (self.mix_counts.len() - 1) as u32
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The two-class records give, bit for bit, the sums of keeping both all along.
    #[test]
    fn classes_are_exact() {
        let k = 3;
        let mut r = Records::new(k);
        let mut reference = [vec![0.0f32; 4 * k], vec![0.0f32; 4 * k]];
        let states = [[true, true, true, false, true, false], [false, false, true, true, false, false]];
        let mut slots = [NONE, NONE];
        let mut last = [false, false];
        #[allow(clippy::needless_range_loop)]
        for step in 0..6 {
            let e: Vec<f32> = (0..2 * k).map(|j| ((step * 7 + j) as f32 * 0.37).sin()).collect();
            for c in 0..2 {
                let occ = states[c][step];
                let (slot, moved) = r.observe(slots[c], c as u32, last[c], occ, &e);
                slots[c] = slot;
                if let Some((owner, s)) = moved {
                    slots[owner as usize] = s;
                }
                last[c] = occ;
                for j in 0..2 * k {
                    reference[c][j] += e[j];
                    if occ {
                        reference[c][2 * k + j] += e[j];
                    }
                }
                let mut got = Vec::new();
                r.sums(slots[c], occ, &mut got);
                assert_eq!(
                    got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    reference[c].iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                );
            }
        }
        assert_eq!(r.counts(slots[0], last[0]), [6, 4]);
        assert_eq!(r.counts(slots[1], last[1]), [6, 2]);
        assert_eq!(r.len(), 2);
        assert_eq!(r.mixed(), 2);
        // Both uniform records are gone; a new cell takes the first place again.
        let (s, moved) = r.observe(NONE, 9, false, false, &[0.0; 6]);
        assert_eq!((s, moved), (UNIFORM, None));
        assert_eq!(r.len(), 3);
        assert!(r.bytes() > 0);
    }
}
