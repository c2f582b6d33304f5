//! Predicting the whole grid at a time: cos and sin of each candidate period once, then the
//! prediction records of every block streamed row by row (specialised for orders 0 to 4).

use super::{Map4D, Pred, NONE, P_OF_STATE};
use crate::kernel::SimTime;
use crate::map::fremen::{P_MAX, P_MIN};
use crate::map::geometry::BLOCK_CELLS;
use crate::map::MapError;

impl Map4D {
    /// Predicts the occupancy probability of every cell at time `t` into `out` (linear order,
    /// length `geometry().len()`): the ST map. Never-observed cells are 0.5.
    pub fn predict(&self, t: SimTime, out: &mut [f32]) -> Result<(), MapError> {
        self.check_len(out.len())?;
        let cs = self.cos_sin(t);
        let (cos_t, sin_t) = cs.split_at(self.periods.len());
        match self.order {
            0 => self.predict_with::<0>(out, cos_t, sin_t),
            1 => self.predict_with::<1>(out, cos_t, sin_t),
            2 => self.predict_with::<2>(out, cos_t, sin_t),
            3 => self.predict_with::<3>(out, cos_t, sin_t),
            4 => self.predict_with::<4>(out, cos_t, sin_t),
            _ => self.predict_with::<ANY_ORDER>(out, cos_t, sin_t),
        }
        Ok(())
    }

    /// The prediction of every row at order `N` (a constant, so that the components' loop is
    /// unrolled for orders 0 to 4), or at the map's order when `N` is [`ANY_ORDER`]: one body.
    fn predict_with<const N: usize>(&self, out: &mut [f32], cos_t: &[f32], sin_t: &[f32]) {
        let n = if N == ANY_ORDER { self.order } else { N };
        self.for_each_row(|block, l0, start, w| {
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
