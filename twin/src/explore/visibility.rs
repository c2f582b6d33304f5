//! What the robot's own sweeps say about which cells a sweep can resolve: for the `observable`
//! information gain ([`GainKind::Observable`]).
//!
//! The paper's gain counts every cell a sweep would see, a never-observed cell (p = 0.5) earning
//! 0.72 bit and letting rays through. But a depth ray with no surface within range returns
//! nothing and resolves nothing, so the free cells along such directions stay unknown for ever,
//! and the paper's gain keeps promising them. [`Visibility`] keeps, per cell, how many of the
//! robot's sweeps had the cell in view (on the map the sweep's tour was planned on: within the
//! field of view, no cell that stops rays before it) and how many resolved it (a ray of the sweep
//! carved or hit it). The chance that the next sweep resolves the cell is estimated by Laplace's
//! rule of succession, (resolved + 1) / (in view + 2): 1/2 for a cell never in view, falling as
//! sweeps look at it in vain, near 1 for a cell every sweep resolves. The observable gain of a
//! cell is that chance times the paper's I(p). Only the robot's own sweeps enter it: no truth.

use serde::{Deserialize, Serialize};

/// Which information estimate the Planner uses (`[planner] gain`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum GainKind {
    /// The paper's: Σ I(p) over the cells a sweep would see (the faithful headline).
    #[default]
    Paper,
    /// Σ P(resolved) · I(p): each cell's I weighted by the chance that a sweep resolves it,
    /// learned from the robot's own sweeps ([`Visibility`]).
    Observable,
}

impl GainKind {
    pub fn name(self) -> &'static str {
        match self {
            GainKind::Paper => "paper",
            GainKind::Observable => "observable",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "paper" => Some(GainKind::Paper),
            "observable" => Some(GainKind::Observable),
            _ => None,
        }
    }
}

/// Per cell, sweeps that had it in view and sweeps that resolved it (saturating counts), and
/// the weights made of them.
///
/// A weight is the chance rounded to a quarter of an octave (2^(−k/4), the nearest in log scale):
/// a cell's weight then changes only when its chance moves by a factor of 2^(1/4) (a cell looked
/// at in vain some 16 times in its first 60 sweeps, not at each), so the plans' kept walks have
/// few cells to bring up to date.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Visibility {
    #[serde(with = "crate::plain")]
    in_view: Vec<u16>,
    #[serde(with = "crate::plain")]
    resolved: Vec<u16>,
    sweeps: u32,
    /// The sweep that last counted each cell (so a cell counts once a sweep; within a sweep only,
    /// so not kept).
    #[serde(skip)]
    stamp: Vec<u32>,
    /// The weights, and the cells whose counts changed since they were made (remade from the
    /// counts when absent: not kept).
    #[serde(skip)]
    weight: Vec<f32>,
    #[serde(skip)]
    dirty: Vec<u32>,
}

impl Visibility {
    pub fn new(cells: usize) -> Self {
        Visibility { in_view: vec![0; cells], resolved: vec![0; cells], ..Default::default() }
    }

    /// Starts counting a new sweep.
    pub fn begin_sweep(&mut self) {
        self.sweeps += 1;
        if self.stamp.len() != self.in_view.len() {
            self.stamp = vec![0; self.in_view.len()];
        }
    }

    /// Cell `i` was resolved by the sweep in progress (a ray carved or hit it).
    pub fn resolved(&mut self, i: usize) {
        if self.stamp[i] != self.sweeps {
            self.stamp[i] = self.sweeps;
            self.in_view[i] = self.in_view[i].saturating_add(1);
            self.resolved[i] = self.resolved[i].saturating_add(1);
            self.dirty.push(i as u32);
        }
    }

    /// Cell `i` was in view of the sweep in progress (counted once, with or without a ray).
    pub fn in_view(&mut self, i: usize) {
        if self.stamp[i] != self.sweeps {
            self.stamp[i] = self.sweeps;
            self.in_view[i] = self.in_view[i].saturating_add(1);
            self.dirty.push(i as u32);
        }
    }

    /// The chance that a sweep with cell `i` in view resolves it: (resolved + 1) / (in view + 2).
    #[inline]
    pub fn p_resolve(&self, i: usize) -> f64 {
        (self.resolved[i] as f64 + 1.0) / (self.in_view[i] as f64 + 2.0)
    }

    /// Cell `i`'s weight: [`Visibility::p_resolve`] rounded to the nearest 2^(−k/4).
    pub fn weight(&self, i: usize) -> f32 {
        let k = (-4.0 * libm::log2(self.p_resolve(i))).round();
        libm::exp2(-k / 4.0) as f32
    }

    /// Every cell's [`Visibility::weight`], for the information map (brought up to date from
    /// the cells counted since the last call).
    pub fn weights(&mut self) -> &[f32] {
        if self.weight.len() != self.in_view.len() {
            self.weight = (0..self.in_view.len()).map(|i| self.weight(i)).collect();
            self.dirty.clear();
        }
        let dirty = std::mem::take(&mut self.dirty);
        for &i in &dirty {
            self.weight[i as usize] = self.weight(i as usize);
        }
        self.dirty = dirty;
        self.dirty.clear();
        &self.weight
    }

    /// Sweeps counted, and per cell (in view, resolved).
    pub fn counts(&self, i: usize) -> (u16, u16) {
        (self.in_view[i], self.resolved[i])
    }

    pub fn sweeps(&self) -> u32 {
        self.sweeps
    }

    pub fn len(&self) -> usize {
        self.in_view.len()
    }

    pub fn is_empty(&self) -> bool {
        self.in_view.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_looked_at_in_vain_loses_its_chance() {
        let mut v = Visibility::new(3);
        assert_eq!(v.p_resolve(0), 0.5, "never in view: the uniform prior");
        for _ in 0..8 {
            v.begin_sweep();
            v.in_view(0);
            v.resolved(1);
            v.resolved(1);
            v.in_view(1);
        }
        assert_eq!(v.counts(0), (8, 0));
        assert_eq!(v.counts(1), (8, 8), "each cell once a sweep");
        assert!((v.p_resolve(0) - 0.1).abs() < 1e-12);
        assert!((v.p_resolve(1) - 0.9).abs() < 1e-12);
        assert_eq!(v.p_resolve(2), 0.5);
        // 0.1 is nearest 2^(-13/4) = 0.105, 0.9 is nearest 2^(-1/4) = 0.841 (in log scale).
        assert_eq!(v.weights().to_vec(), vec![libm::exp2(-3.25) as f32, libm::exp2(-0.25) as f32, 0.5]);
        // Brought up to date from the cells counted since, and the same as made afresh.
        v.begin_sweep();
        v.in_view(2);
        let kept = v.weights().to_vec();
        let mut fresh = v.clone();
        fresh.weight.clear();
        assert_eq!(kept, fresh.weights().to_vec());
        assert_eq!(kept[2], libm::exp2(-1.5) as f32, "1/3 is nearest 2^(-6/4) in log scale");
        assert_eq!(GainKind::from_name(GainKind::Observable.name()), Some(GainKind::Observable));
    }
}
