//! Predicting the whole grid at a time: cos and sin of each candidate period once, then the
//! prediction records of every block streamed row by row (specialised for orders 0 to 4). A
//! [`Forecast`] kept between calls remakes only what can differ: the blocks changed since (a
//! sweep folded in), whole, and in the others the cells with a periodic component; every other
//! cell's value is the same bits whatever the time.

use super::{Block, Map4D, Pred, NONE, P_OF_STATE};
use crate::kernel::SimTime;
use crate::map::fremen::{P_MAX, P_MIN};
use crate::map::geometry::{BLOCK, BLOCK_CELLS};
use crate::map::MapError;
use std::sync::atomic::{AtomicU64, Ordering};

impl Map4D {
    /// Predicts the occupancy probability of every cell at time `t` into `out` (linear order,
    /// length `geometry().len()`): the ST map. Never-observed cells are 0.5.
    pub fn predict(&self, t: SimTime, out: &mut [f32]) -> Result<(), MapError> {
        self.check_len(out.len())?;
        self.predict_rows(t, out, |_, _| true);
        Ok(())
    }

    /// [`Self::predict`] into a kept forecast: the same values, remaking only the blocks that
    /// can differ from the forecast's last values (all of them the first time, or after it was
    /// made by another map or as [`Self::observed_again`]).
    pub fn predict_again(&self, t: SimTime, f: &mut Forecast) -> Result<(), MapError> {
        self.check_len(f.values.len())?;
        let (made, order) = (f.made(self, true), self.order);
        let Forecast { values, moving, remade, .. } = f;
        *remade = 0;
        // The blocks changed since, whole; then the periodic cells of the others.
        let mut periodic = Vec::new();
        self.predict_rows(t, values, |b, block| {
            let redo = made.is_none_or(|stamp| block.is_some_and(|bl| bl.changed > stamp));
            if redo {
                moving[b] = block.map_or([0; 8], |bl| bl.periodic_cells(order));
                *remade += 1;
            } else if moving[b] != [0; 8] {
                periodic.push(b);
            }
            redo
        });
        let cs = self.cos_sin(t);
        let (cos_t, sin_t) = cs.split_at(self.periods.len());
        for b in periodic {
            let Some(pr) = self.blocks[self.block_of[b] as usize].1.pred.as_deref() else { continue };
            let first = self.block_corner(b);
            for (w, &word) in moving[b].iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let l = (w << 6) + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    let i = first + self.offset_in_block(l);
                    values[i] = cell_of(pr, l, order, cos_t, sin_t);
                }
            }
        }
        Ok(())
    }

    /// The linear index of the first cell of block `b` (table index).
    fn block_corner(&self, b: usize) -> usize {
        let [bx, by, _] = self.geom.blocks();
        let (ib, jb, kb) = (b % bx, (b / bx) % by, b / (bx * by));
        self.geom.index((ib * BLOCK) as u32, (jb * BLOCK) as u32, (kb * BLOCK) as u32)
    }

    /// The linear offset of cell `l` of a block from its first cell.
    fn offset_in_block(&self, l: usize) -> usize {
        let [nx, ny, _] = self.geom.dims.map(|d| d as usize);
        (l & 7) + nx * (((l >> 3) & 7) + ny * (l >> 6))
    }

    /// [`Self::observed`] into a kept forecast: the same values, remaking only the blocks
    /// changed since it was last made so.
    pub fn observed_again(&self, f: &mut Forecast) -> Result<(), MapError> {
        self.check_len(f.values.len())?;
        let made = f.made(self, false);
        let Forecast { values, remade, .. } = f;
        *remade = 0;
        self.observed_rows(values, |_, block| {
            let redo = made.is_none_or(|stamp| block.is_some_and(|bl| bl.changed > stamp));
            *remade += usize::from(redo);
            redo
        });
        Ok(())
    }

    /// The prediction at `t` of the rows of the blocks `keep` keeps.
    fn predict_rows(&self, t: SimTime, out: &mut [f32], keep: impl FnMut(usize, Option<&Block>) -> bool) {
        let cs = self.cos_sin(t);
        let (cos_t, sin_t) = cs.split_at(self.periods.len());
        match self.order {
            0 => self.predict_with::<0>(out, cos_t, sin_t, keep),
            1 => self.predict_with::<1>(out, cos_t, sin_t, keep),
            2 => self.predict_with::<2>(out, cos_t, sin_t, keep),
            3 => self.predict_with::<3>(out, cos_t, sin_t, keep),
            4 => self.predict_with::<4>(out, cos_t, sin_t, keep),
            _ => self.predict_with::<ANY_ORDER>(out, cos_t, sin_t, keep),
        }
    }

    /// The prediction of every row kept at order `N` (a constant, so that the components' loop
    /// is unrolled for orders 0 to 4), or at the map's order when `N` is [`ANY_ORDER`]: one body.
    fn predict_with<const N: usize>(
        &self,
        out: &mut [f32],
        cos_t: &[f32],
        sin_t: &[f32],
        keep: impl FnMut(usize, Option<&Block>) -> bool,
    ) {
        let n = if N == ANY_ORDER { self.order } else { N };
        self.for_each_row_of(keep, |block, l0, start, w| {
            let row = &mut out[start..start + w];
            let Some(b) = block else {
                row.fill(0.5);
                return;
            };
            let Some(pr) = &b.pred else {
                for (dx, o) in row.iter_mut().enumerate() {
                    *o = P_OF_STATE[b.state[l0 + dx] as usize];
                }
                return;
            };
            for (dx, o) in row.iter_mut().enumerate() {
                *o = cell_of(pr, l0 + dx, n, cos_t, sin_t);
            }
        });
    }

    /// The last observed map's rows of the blocks `keep` keeps.
    pub(super) fn observed_rows(&self, out: &mut [f32], keep: impl FnMut(usize, Option<&Block>) -> bool) {
        self.for_each_row_of(keep, |block, l0, start, w| {
            let row = &mut out[start..start + w];
            match block {
                None => row.fill(0.5),
                Some(b) => {
                    for (dx, o) in row.iter_mut().enumerate() {
                        *o = P_OF_STATE[b.state[l0 + dx] as usize];
                    }
                }
            }
        });
    }
}

impl Block {
    /// The cells of the block with a periodic component (their prediction moves with time), a
    /// bit each (cell `l` at bit `l % 64` of word `l / 64`).
    fn periodic_cells(&self, order: usize) -> [u64; 8] {
        let mut m = [0u64; 8];
        if self.pred.is_some() {
            for l in 0..BLOCK_CELLS {
                if self.periodic(l, order) {
                    m[l >> 6] |= 1 << (l & 63);
                }
            }
        }
        m
    }
}

/// A map's belief kept between calls of [`Map4D::predict_again`] or [`Map4D::observed_again`],
/// so that a call remakes only what may have changed: the values, and what they were made of.
/// A clone starts afresh.
#[derive(Debug, Default)]
pub struct Forecast {
    values: Vec<f32>,
    /// The map's lineage and stamp when the values were last made, and whether they were a
    /// prediction (true) or the last observed map.
    made: Option<(u64, u64, bool)>,
    /// Per block of the table, its cells with a periodic component then (bits).
    moving: Vec<[u64; 8]>,
    /// The blocks the last call remade.
    remade: usize,
}

impl Clone for Forecast {
    fn clone(&self) -> Self {
        Forecast::from_values(self.values.clone())
    }
}

impl Forecast {
    /// A forecast of these values, made by no map yet (the first call remakes every block).
    pub fn from_values(values: Vec<f32>) -> Self {
        Forecast { values, made: None, moving: Vec::new(), remade: 0 }
    }

    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// The blocks of the table the last call remade (the others kept their values).
    pub fn remade(&self) -> usize {
        self.remade
    }

    /// The stamp the values were made at, if they were last made by `map` (its lineage) the
    /// same way (`predicted`); marks them made now.
    fn made(&mut self, map: &Map4D, predicted: bool) -> Option<u64> {
        let nb = map.block_of.len();
        let now = (map.lineage.0, map.stamp, predicted);
        let was = self.made.replace(now).filter(|&(l, _, p)| l == now.0 && p == predicted && self.moving.len() == nb);
        if was.is_none() {
            self.moving = vec![[0; 8]; nb];
        }
        was.map(|(_, stamp, _)| stamp)
    }
}

/// Which map a [`Forecast`] was made by: a number no other map has, a clone or a restored map
/// included (results never depend on it).
#[derive(Debug)]
pub(super) struct Lineage(pub(super) u64);

static LINEAGES: AtomicU64 = AtomicU64::new(1);

impl Default for Lineage {
    fn default() -> Self {
        Lineage(LINEAGES.fetch_add(1, Ordering::Relaxed))
    }
}

impl Clone for Lineage {
    fn clone(&self) -> Self {
        Lineage::default()
    }
}

/// Cell `l` of a block's prediction records at order `n`: the one body of every prediction
/// (inlined, so a constant `n` unrolls its loop). A never-observed cell of an allocated block has
/// α0 = 0.5 and no components.
#[inline(always)]
fn cell_of(pr: &Pred, l: usize, n: usize, cos_t: &[f32], sin_t: &[f32]) -> f32 {
    let mut v = pr.alpha0[l];
    for i in 0..n {
        let j = i * BLOCK_CELLS + l;
        let c = pr.comp[j] as usize;
        v += pr.re[j] * cos_t[c] - pr.im[j] * sin_t[c];
    }
    v.clamp(P_MIN as f32, P_MAX as f32)
}

impl Map4D {
    /// cos(ωt) of every candidate period, then sin(ωt): what a prediction at `t` needs.
    pub(super) fn cos_sin(&self, t: SimTime) -> Vec<f32> {
        let k = self.periods.len();
        let mut cs = vec![0.0f32; 2 * k];
        for (i, p) in self.periods.iter().enumerate() {
            let (s, c) = libm::sincos(p.phase(t));
            cs[i] = c as f32;
            cs[k + i] = s as f32;
        }
        cs
    }

    /// Cell `l` of block `b` as `predict` gives it with `cs` (from `cos_sin`), or as `observed`
    /// gives it without: the same body (`cell_of`), so the same bits.
    pub(super) fn cell_belief(&self, b: usize, l: usize, cs: Option<&[f32]>) -> f32 {
        let block = match self.block_of[b] {
            NONE => return 0.5,
            i => &self.blocks[i as usize].1,
        };
        match (&block.pred, cs) {
            // A cell not in the mixed class has no periodic component (its `re` and `im` stay
            // zero, and α0 + 0·cos − 0·sin is α0): `cell_of`'s bits, reading α0 alone.
            (Some(pr), Some(_)) if !super::Records::is_mixed(block.slot[l]) => {
                pr.alpha0[l].clamp(P_MIN as f32, P_MAX as f32)
            }
            (Some(pr), Some(cs)) => {
                let (cos_t, sin_t) = cs.split_at(self.periods.len());
                cell_of(pr, l, self.order, cos_t, sin_t)
            }
            _ => P_OF_STATE[block.state[l] as usize],
        }
    }
}

/// `predict_with`'s order taken from the map at run time (orders above 4).
const ANY_ORDER: usize = usize::MAX;
