//! One cell of the map, explained: its observations, every candidate period's power against
//! what its own sampling times give by chance (the significance test of
//! [`Components::Significant`]), the components its model kept, and p(t) over a span
//! (`twin map inspect`).

use super::{CellState, Components, Map4D, NONE};
use crate::kernel::SimTime;
use crate::map::fremen::{self, Period};
use crate::map::records::Records;

/// A candidate period of one cell: its power |γ|², the power its sampling times give by chance
/// under no periodicity (E|γ|² = α0(1 − α0)(1 − |ē|²)/N), their ratio, and whether the model
/// kept it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    pub period: Period,
    pub power: f64,
    pub chance: f64,
    /// One-sided amplitude 2|γ| and phase arg γ.
    pub amplitude: f64,
    pub phase: f64,
    pub kept: bool,
}

impl Candidate {
    /// |γ|² over its chance level (infinite where the chance level is 0 and the power is not).
    pub fn ratio(&self) -> f64 {
        if self.chance > 0.0 {
            self.power / self.chance
        } else if self.power > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    }
}

/// What a cell's model is, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct CellReport {
    pub cell: [u32; 3],
    pub center: [f64; 3],
    /// Observations in all, and of them occupied.
    pub observations: u32,
    pub occupied: u32,
    pub last_state: CellState,
    /// The map's component selection and its threshold on |γ|²/E|γ|² (0: every component
    /// passes; with `Significant`, ln(K/alpha) for K candidates).
    pub components: Components,
    pub threshold: f64,
    /// How many components a model keeps at most.
    pub order: usize,
    /// Every candidate period, in the map's order (empty for a cell whose observations are all
    /// alike: γ = 0 for every period, the model is its mean).
    pub candidates: Vec<Candidate>,
    /// The model the map predicts with.
    pub model: fremen::Model,
}

impl CellReport {
    /// p(t) from `from` to `to` every `step_ms`, as the map predicts it.
    pub fn series(&self, from: SimTime, to: SimTime, step_ms: i64) -> Vec<(SimTime, f64)> {
        let step = step_ms.max(1);
        (0..)
            .map(|i| SimTime(from.ms() + i * step))
            .take_while(|t| *t <= to)
            .map(|t| (t, self.model.predict(t)))
            .collect()
    }
}

impl Map4D {
    /// The report of cell `c`, `None` for a cell outside the grid or never observed.
    pub fn inspect(&self, c: [u32; 3]) -> Option<CellReport> {
        if c.iter().zip(self.geom.dims).any(|(&v, d)| v >= d) {
            return None;
        }
        let model = self.cell_model(c)?;
        let (b, l) = self.locate(c[0], c[1], c[2]);
        let block = &self.blocks[*self.block_of.get(b).filter(|&&i| i != NONE)? as usize].1;
        let slot = block.slot[l];
        let last_state = self.state(c);
        let [n, o] = self.records.counts(slot, last_state == CellState::Occupied);
        let k = self.periods.len();
        let mut candidates = Vec::new();
        if Records::is_mixed(slot) && n > 0 {
            let sums = self.records.mixed_sums(slot);
            let (b_re, rest) = sums.split_at(k);
            let (b_im, rest) = rest.split_at(k);
            let (s_re, s_im) = rest.split_at(k);
            let inv_n = 1.0 / f64::from(n);
            let a0 = f64::from(o) * inv_n;
            for i in 0..k {
                let gr = (f64::from(s_re[i]) - a0 * f64::from(b_re[i])) * inv_n;
                let gi = (f64::from(s_im[i]) - a0 * f64::from(b_im[i])) * inv_n;
                let (er, ei) = (f64::from(b_re[i]) * inv_n, f64::from(b_im[i]) * inv_n);
                let period = self.periods[i];
                candidates.push(Candidate {
                    period,
                    power: gr * gr + gi * gi,
                    chance: a0 * (1.0 - a0) * inv_n * (1.0 - (er * er + ei * ei)).max(0.0),
                    amplitude: 2.0 * libm::hypot(gr, gi),
                    phase: libm::atan2(gi, gr),
                    kept: model.components.iter().any(|m| m.period == period),
                });
            }
        }
        Some(CellReport {
            cell: c,
            center: self.geom.center(c),
            observations: n,
            occupied: o,
            last_state,
            components: self.components,
            threshold: f64::from(self.threshold),
            order: self.order,
            candidates,
            model,
        })
    }
}
