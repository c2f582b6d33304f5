//! One cell's prediction record from its exact sums: α0, and the `order` strongest components
//! (among the significant ones, with `Components::Significant`).

use super::Pred;
use crate::map::fremen;
use crate::map::geometry::BLOCK_CELLS;

/// Scratch space for refreshing a cell's prediction record, and the significance threshold.
pub(super) struct CellScratch {
    mags: Vec<f32>,
    gre: Vec<f32>,
    gim: Vec<f32>,
    top: Vec<usize>,
    /// A component enters only if |γ|² > threshold · E|γ|² under no periodicity (0: all do).
    threshold: f32,
}

impl CellScratch {
    pub(super) fn new(k: usize, threshold: f32) -> Self {
        CellScratch { mags: vec![0.0; k], gre: vec![0.0; k], gim: vec![0.0; k], top: Vec::new(), threshold }
    }
}

/// Recomputes α0 and the `order` strongest components of one cell from its exact sums.
pub(super) fn refresh_record(
    block: &mut Pred,
    l: usize,
    order: usize,
    n: u32,
    o: u32,
    sums: &[f32],
    sc: &mut CellScratch,
) {
    let k = sums.len() / 4;
    let inv_n = 1.0 / n as f32;
    let a0 = o as f32 * inv_n;
    block.alpha0[l] = a0;
    if order == 0 {
        return;
    }
    if o == 0 || o == n {
        // Every observation alike: Σ s·e is 0 or exactly Σ e (the same additions in the same
        // order), so γ = 0 for every period and the model is its mean.
        for i in 0..order {
            let j = i * BLOCK_CELLS + l;
            block.comp[j] = 0;
            block.re[j] = 0.0;
            block.im[j] = 0.0;
        }
        return;
    }
    let (b_re, rest) = sums.split_at(k);
    let (b_im, rest) = rest.split_at(k);
    let (s_re, s_im) = rest.split_at(k);
    for i in 0..k {
        let gr = (s_re[i] - a0 * b_re[i]) * inv_n;
        let gi = (s_im[i] - a0 * b_im[i]) * inv_n;
        sc.gre[i] = gr;
        sc.gim[i] = gi;
        sc.mags[i] = gr * gr + gi * gi;
    }
    if sc.threshold > 0.0 {
        // Schuster's test (see `Components::Significant`): the power a period shows by chance in
        // this cell's own sampling times, scaled by the threshold; weaker components are out.
        let var = a0 * (1.0 - a0) * inv_n;
        for i in 0..k {
            let (er, ei) = (b_re[i] * inv_n, b_im[i] * inv_n);
            let chance = var * (1.0 - (er * er + ei * ei)).max(0.0);
            if sc.mags[i] <= sc.threshold * chance {
                sc.mags[i] = -1.0;
            }
        }
    }
    fremen::top_n(&sc.mags, order, &mut sc.top);
    for i in 0..order {
        let j = i * BLOCK_CELLS + l;
        match sc.top.get(i).filter(|&&c| sc.mags[c] >= 0.0) {
            // A static cell (all observations alike) has γ = 0 exactly; its zero components
            // still predict its mean.
            Some(&c) => {
                block.comp[j] = c as u16;
                block.re[j] = 2.0 * sc.gre[c];
                block.im[j] = 2.0 * sc.gim[c];
            }
            None => {
                block.comp[j] = 0;
                block.re[j] = 0.0;
                block.im[j] = 0.0;
            }
        }
    }
}
