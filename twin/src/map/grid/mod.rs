//! The 4D map: a uniform 3D grid whose every observed cell carries a FreMEn model of its
//! occupancy, so the map predicts the probability that a cell is occupied at any time.
//!
//! Layout, designed for the two hot paths:
//! - Storage is lazy, in blocks of 8×8×8 cells: a never-observed block costs one `u32` in the block
//!   table (and the two scratch bits per cell the sweep integration needs), nothing else.
//! - Each observed cell has a learning record (`records`): its counts and, per candidate period,
//!   the two sums Σ s·e^(−jωt) and Σ e^(−jωt) (f32), so the mean is removed exactly at any time;
//!   a cell whose observations all agree needs, and keeps, only the second.
//! - After every update the cell's *prediction record* is refreshed in its block: α0 and, for each
//!   of the n chosen components, the candidate index and 2γ. Predicting the whole grid then streams
//!   these compact arrays and evaluates cos/sin of each candidate period once per call.
//! - Cells are addressed inside the map in block-major order (block, then x, y, z inside the block);
//!   every buffer handed to or filled for a caller is in the usual linear order,
//!   `x + nx·(y + ny·z)`.
//!
//!
//! By concern: this module holds the map, its blocks, its queries and its digest; `integrate`
//! folds a sweep in, `predict` streams the prediction records, `model` refreshes one cell's
//! prediction record from its sums, `restore` is the public API a saved map is read and
//! written through (`store`). The grid's geometry, rays and sweeps are `map::geometry`.

use super::fremen::{self, Period, P_MAX, P_MIN};
use super::geometry::{GridGeometry, BLOCK, BLOCK_CELLS};
use super::records::{mix64, Records, NONE};
use super::MapError;
use crate::kernel::SimTime;
use model::{refresh_record, CellScratch};
use serde::{Deserialize, Serialize};

mod inspect;
mod integrate;
mod memo;
mod model;
mod predict;
mod restore;
#[cfg(test)]
mod tests;

pub use inspect::{Candidate, CellReport};
pub use integrate::Belief;
pub use predict::Forecast;
pub use restore::{Restorer, SavedBlock};

/// The last state a cell was observed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum CellState {
    Unknown = 0,
    Free = 1,
    Occupied = 2,
}

impl crate::plain::Plain for CellState {
    const BYTES: usize = 1;
    fn put(self, out: &mut [u8]) {
        out[0] = self as u8;
    }
    fn get(b: &[u8]) -> Option<Self> {
        CellState::from_u8(*b.first()?)
    }
}

impl CellState {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(CellState::Unknown),
            1 => Some(CellState::Free),
            2 => Some(CellState::Occupied),
            _ => None,
        }
    }
}

/// A block of 8×8×8 cells: the per-cell learning-record slots and last states, and the
/// prediction records once the block has a cell seen in both states.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Block {
    /// Index of the cell's learning record in the pool, `NONE` if never observed.
    #[serde(with = "crate::plain")]
    slot: Box<[u32]>,
    #[serde(with = "crate::plain")]
    state: Box<[u8]>,
    /// `None` while every cell of the block is uniform (or unknown): then a cell predicts its
    /// last state, which is what its record would say (α0 = 0 or 1, no components).
    pred: Option<Box<Pred>>,
    /// The map's `stamp` when a cell of the block last changed (a kept [`Forecast`] remakes the
    /// blocks changed since it was made).
    #[serde(skip)]
    changed: u64,
}

/// The prediction records of a block's cells: α0 and the `order` chosen components.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Pred {
    #[serde(with = "crate::plain")]
    alpha0: Box<[f32]>,
    /// Component `i` of cell `l` at `i * BLOCK_CELLS + l`.
    #[serde(with = "crate::plain")]
    comp: Box<[u16]>,
    #[serde(with = "crate::plain")]
    re: Box<[f32]>,
    #[serde(with = "crate::plain")]
    im: Box<[f32]>,
}

/// α0 of a cell that is uniform or never observed, from its last state.
const ALPHA0_OF_STATE: [f32; 3] = [0.5, 0.0, 1.0];
/// The probability of a cell that is uniform or never observed, from its last state.
const P_OF_STATE: [f32; 3] = [0.5, P_MIN as f32, P_MAX as f32];

impl Block {
    fn new() -> Self {
        Block { slot: vec![NONE; BLOCK_CELLS].into(), state: vec![0; BLOCK_CELLS].into(), pred: None, changed: 0 }
    }

    /// The prediction records, made (from the cells' states) the first time they are needed.
    fn pred_mut(&mut self, order: usize) -> &mut Pred {
        let state = &self.state;
        self.pred.get_or_insert_with(|| {
            Box::new(Pred {
                alpha0: state.iter().map(|&s| ALPHA0_OF_STATE[s as usize]).collect(),
                comp: vec![0; BLOCK_CELLS * order].into(),
                re: vec![0.0; BLOCK_CELLS * order].into(),
                im: vec![0.0; BLOCK_CELLS * order].into(),
            })
        })
    }

    /// Whether cell `l`'s model has a periodic component (a component of non-zero amplitude).
    fn periodic(&self, l: usize, order: usize) -> bool {
        self.pred
            .as_ref()
            .is_some_and(|p| (0..order).any(|i| p.re[i * BLOCK_CELLS + l] != 0.0 || p.im[i * BLOCK_CELLS + l] != 0.0))
    }

    /// Heap bytes of the block (its table entry not included).
    fn bytes(&self, order: usize) -> usize {
        let pred = match self.pred {
            Some(_) => BLOCK_CELLS * (4 + order * (2 + 4 + 4)) + std::mem::size_of::<Pred>(),
            None => 0,
        };
        BLOCK_CELLS * (4 + 1) + std::mem::size_of::<Block>() + pred
    }
}

/// An observed cell at a time: its prediction, and whether its model is periodic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellAt {
    pub cell: [u32; 3],
    pub p: f32,
    pub periodic: bool,
}

/// How a cell's periodic components are chosen among the candidates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Components {
    /// The paper's plain model: the `order` strongest components, however weak.
    Plain,
    /// The `order` strongest among the components significant at level `alpha`: a component of
    /// period c enters only where its power |γc|² exceeds what the cell's observations give by
    /// chance. Under no periodicity (independent observations with the cell's mean α0),
    /// E|γc|² = α0(1 − α0)(1 − |ēc|²)/N, with ēc = Σe^(−jωc t)/N of the cell's own sampling
    /// times, and |γc|²/E|γc|² is close to exponential (Schuster's periodogram test); with a
    /// Bonferroni correction over the K candidates the threshold is ln(K/alpha) times E|γc|².
    Significant { alpha: f64 },
}

impl Components {
    /// The threshold on |γ|²/E|γ|² (0: every component passes).
    fn threshold(self, candidates: usize) -> f32 {
        match self {
            Components::Plain => 0.0,
            Components::Significant { alpha } => libm::log(candidates as f64 / alpha).max(0.0) as f32,
        }
    }
}

/// The spatio-temporal occupancy grid (the paper's 4D map). Serializable whole, layout
/// included (a run's checkpoint): what a saved map file (`store`) keeps is its content.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Map4D {
    geom: GridGeometry,
    periods: Vec<Period>,
    order: usize,
    /// Block table: index into `blocks`, or `NONE`.
    #[serde(with = "crate::plain")]
    block_of: Vec<u32>,
    /// Allocated blocks, with their index in the block table.
    blocks: Vec<(u32, Block)>,
    /// The learning records of observed cells.
    records: Records,
    /// Per-sweep scratch over the box of the cells a sweep can touch: 0 unseen, 1 seen free,
    /// 2 seen occupied; and the cells where rays hit.
    #[serde(skip)]
    marks: integrate::Marks,
    #[serde(skip)]
    hits: Vec<u32>,
    /// The last sweep from each of the origins swept from lately (`memo`; results do not
    /// depend on it).
    #[serde(skip)]
    memos: memo::Memos,
    /// Threads that walk a sweep's rays (results do not depend on it).
    threads: usize,
    /// How components are chosen, and its threshold (see [`Components`]).
    components: Components,
    threshold: f32,
    /// Σ over observed cells of a hash of (position, state, record), kept up to date by every
    /// update while the records' hashes are (`keep_digest`): the map's digest in O(1), whatever
    /// the layout in memory.
    content: u64,
    /// Which map this is for a kept [`Forecast`] (no other map, clone or restored map has it),
    /// and the number of sweeps folded in since (each block keeps the one that last changed it).
    #[serde(skip)]
    lineage: predict::Lineage,
    #[serde(skip)]
    stamp: u64,
}
impl Map4D {
    /// An empty map (every cell unknown) over `geom`, with these candidate periods and order.
    pub fn new(geom: GridGeometry, periods: Vec<Period>, order: usize) -> Result<Self, MapError> {
        if periods.is_empty() {
            return Err(MapError::Config { key: "map.periods".into(), reason: "no candidate periods".into() });
        }
        if periods.len() > u16::MAX as usize {
            return Err(MapError::Config { key: "map.periods".into(), reason: "at most 65535 candidates".into() });
        }
        if order > periods.len() {
            return Err(MapError::Config {
                key: "map.order".into(),
                reason: format!("order {order} is more than the {} candidate periods", periods.len()),
            });
        }
        let nb: usize = geom.blocks().iter().product();
        Ok(Map4D {
            geom,
            records: Records::new(periods.len()),
            periods,
            order,
            block_of: vec![NONE; nb],
            blocks: Vec::new(),
            marks: integrate::Marks::default(),
            hits: Vec::new(),
            memos: memo::Memos::default(),
            threads: crate::host::worker_threads(),
            components: Components::Plain,
            threshold: 0.0,
            content: 0,
            lineage: predict::Lineage::default(),
            stamp: 0,
        })
    }

    /// How components are chosen.
    pub fn components(&self) -> Components {
        self.components
    }

    /// Chooses components this way from now on, and again for every cell seen in both states.
    /// The learning records (and so the digest) do not change: only what the cells predict.
    pub fn set_components(&mut self, c: Components) -> Result<(), MapError> {
        if let Components::Significant { alpha } = c {
            if !(alpha > 0.0 && alpha < 1.0) {
                return Err(MapError::Config { key: "map.significance".into(), reason: "must be in (0, 1)".into() });
            }
        }
        self.components = c;
        self.threshold = c.threshold(self.periods.len());
        self.lineage = predict::Lineage::default();
        let k = self.periods.len();
        let mut sc = CellScratch::new(k, self.threshold);
        for (_, block) in &mut self.blocks {
            for l in 0..BLOCK_CELLS {
                let slot = block.slot[l];
                if slot != NONE && Records::is_mixed(slot) {
                    let [n, o] = self.records.counts(slot, false);
                    refresh_record(
                        block.pred_mut(self.order),
                        l,
                        self.order,
                        n,
                        o,
                        self.records.mixed_sums(slot),
                        &mut sc,
                    );
                }
            }
        }
        Ok(())
    }

    pub fn geometry(&self) -> &GridGeometry {
        &self.geom
    }

    pub fn periods(&self) -> &[Period] {
        &self.periods
    }

    pub fn order(&self) -> usize {
        self.order
    }

    /// Cells observed at least once.
    pub fn observed_cells(&self) -> usize {
        self.records.len()
    }

    /// Observed cells that have been seen in both states.
    pub fn mixed_cells(&self) -> usize {
        self.records.mixed()
    }

    /// Observed cells whose model has a periodic component.
    pub fn periodic_cells(&self) -> usize {
        self.blocks
            .iter()
            .filter(|(_, b)| b.pred.is_some())
            .map(|(_, b)| (0..BLOCK_CELLS).filter(|&l| b.periodic(l, self.order)).count())
            .sum()
    }

    /// Histories shared by the uniform cells (cells always seen in one state, and by the same
    /// sweeps, share one record of their sums).
    pub fn histories(&self) -> usize {
        self.records.histories()
    }

    /// Forgets the sweeps remembered per origin (`memo`): the next sweep from any origin walks
    /// every ray (the same result; for timing the walks).
    pub fn forget_sweeps(&mut self) {
        self.memos = memo::Memos::default();
    }

    /// Sets the number of threads that walk a sweep's rays (at least 1). The map's state after an
    /// integration does not depend on it.
    pub fn set_threads(&mut self, n: usize) {
        self.threads = n.max(1);
    }

    /// Heap bytes the map holds: its tables, blocks and learning records (not the scratch of
    /// the last sweep, a few hundred kB whose size depends on the threads' shares).
    pub fn memory_bytes(&self) -> usize {
        self.block_of.len() * 4
            + self.blocks.iter().map(|(_, b)| b.bytes(self.order) + 4).sum::<usize>()
            + self.records.bytes()
            + self.periods.len() * std::mem::size_of::<Period>()
    }

    /// Block-table index and index inside the block of cell (x, y, z).
    #[inline]
    fn locate(&self, x: u32, y: u32, z: u32) -> (usize, usize) {
        let [bx, by, _] = self.geom.blocks();
        let b = (x as usize / BLOCK) + bx * ((y as usize / BLOCK) + by * (z as usize / BLOCK));
        let l = (x as usize % BLOCK) | (y as usize % BLOCK) << 3 | (z as usize % BLOCK) << 6;
        (b, l)
    }

    /// The learning records renumbered in the grid's linear order (x fastest, then y, then z),
    /// the order a sweep's updates walk the cells in (`Records::renumber`): the same content,
    /// every result the same.
    pub(super) fn renumber_records(&mut self) {
        let [dx, dy, dz] = self.geom.dims;
        let [bx, by, _] = self.geom.blocks();
        let (block_of, blocks, records) = (&self.block_of, &mut self.blocks, &mut self.records);
        records.renumber(|slot| {
            for z in 0..dz {
                for y in 0..dy {
                    for x in (0..dx).step_by(BLOCK) {
                        // `locate`'s block and row (it borrows the whole map).
                        let b = (x as usize / BLOCK) + bx * ((y as usize / BLOCK) + by * (z as usize / BLOCK));
                        let i = block_of[b];
                        if i == NONE {
                            continue;
                        }
                        let block = &mut blocks[i as usize].1;
                        let row = (y as usize % BLOCK) << 3 | (z as usize % BLOCK) << 6;
                        for l in row..row + (dx - x).min(BLOCK as u32) as usize {
                            if block.slot[l] != NONE {
                                block.slot[l] = slot(block.slot[l]);
                            }
                        }
                    }
                }
            }
        });
    }

    /// The last observed state of a cell (the SO map's value).
    pub fn state(&self, c: [u32; 3]) -> CellState {
        let (b, l) = self.locate(c[0], c[1], c[2]);
        match self.block_of[b] {
            NONE => CellState::Unknown,
            i => CellState::from_u8(self.blocks[i as usize].1.state[l]).unwrap_or(CellState::Unknown),
        }
    }

    /// Observations of a cell so far: (all, occupied).
    pub fn cell_counts(&self, c: [u32; 3]) -> (u32, u32) {
        let (b, l) = self.locate(c[0], c[1], c[2]);
        match self.block_of[b] {
            NONE => (0, 0),
            i => {
                let b = &self.blocks[i as usize].1;
                let [n, o] = self.records.counts(b.slot[l], b.state[l] == CellState::Occupied as u8);
                (n, o)
            }
        }
    }

    fn check_len(&self, n: usize) -> Result<(), MapError> {
        if n != self.geom.len() {
            return Err(MapError::BufferSize { expected: self.geom.len(), got: n });
        }
        Ok(())
    }

    /// Calls `f(block, x0, y0, z0, l0, width, out_row_start)` for every row of 8 cells (fewer at
    /// the grid's edge) of every block, allocated or not.
    fn for_each_row(&self, f: impl FnMut(Option<&Block>, usize, usize, usize)) {
        self.for_each_row_of(|_, _| true, f);
    }

    /// [`Self::for_each_row`] for the blocks `b` (table index) for which `keep(b, block)`.
    fn for_each_row_of(
        &self,
        mut keep: impl FnMut(usize, Option<&Block>) -> bool,
        mut f: impl FnMut(Option<&Block>, usize, usize, usize),
    ) {
        let [nx, ny, nz] = self.geom.dims.map(|d| d as usize);
        let [bx, by, bz] = self.geom.blocks();
        for kb in 0..bz {
            for jb in 0..by {
                for ib in 0..bx {
                    let b = ib + bx * (jb + by * kb);
                    let block = match self.block_of[b] {
                        NONE => None,
                        i => Some(&self.blocks[i as usize].1),
                    };
                    if !keep(b, block) {
                        continue;
                    }
                    let x0 = ib * BLOCK;
                    let w = BLOCK.min(nx - x0);
                    for dz in 0..BLOCK.min(nz - kb * BLOCK) {
                        for dy in 0..BLOCK.min(ny - jb * BLOCK) {
                            let (y, z) = (jb * BLOCK + dy, kb * BLOCK + dz);
                            let start = x0 + nx * (y + ny * z);
                            f(block, (dy << 3) | (dz << 6), start, w);
                        }
                    }
                }
            }
        }
    }

    /// The last observed map (the SO map) as probabilities: occupied 0.95, free 0.05, never
    /// observed 0.5.
    pub fn observed(&self, out: &mut [f32]) -> Result<(), MapError> {
        self.check_len(out.len())?;
        self.observed_rows(out, |_, _| true);
        Ok(())
    }

    /// The last observed state of every cell, in linear order.
    pub fn states(&self, out: &mut [CellState]) -> Result<(), MapError> {
        self.check_len(out.len())?;
        self.for_each_row(|block, l0, start, w| state_row(&mut out[start..start + w], block, l0));
        Ok(())
    }

    /// [`Self::states`] into `out` as it was last made by this map at `made` (lineage, stamp;
    /// `None`: not made, or the values changed since): only the blocks changed since are read
    /// again; `made` becomes now.
    pub fn states_again(&self, out: &mut [CellState], made: &mut Option<(u64, u64)>) -> Result<(), MapError> {
        self.check_len(out.len())?;
        let since = made.filter(|&(l, _)| l == self.lineage.0).map(|(_, stamp)| stamp);
        self.for_each_row_of(
            |_, block| since.is_none_or(|stamp| block.is_some_and(|b| b.changed > stamp)),
            |block, l0, start, w| state_row(&mut out[start..start + w], block, l0),
        );
        *made = Some((self.lineage.0, self.stamp));
        Ok(())
    }

    /// The FreMEn model of one cell, in full f64 form (for inspection and reports), or `None`
    /// for a cell never observed.
    pub fn cell_model(&self, c: [u32; 3]) -> Option<fremen::Model> {
        let (b, l) = self.locate(c[0], c[1], c[2]);
        let block = &self.blocks[*self.block_of.get(b).filter(|&&i| i != NONE)? as usize].1;
        if block.slot[l] == NONE {
            return None;
        }
        let Some(pred) = &block.pred else {
            return Some(fremen::Model { alpha0: ALPHA0_OF_STATE[block.state[l] as usize] as f64, components: vec![] });
        };
        let comps = (0..self.order)
            .map(|i| {
                let j = i * BLOCK_CELLS + l;
                let (re, im) = (pred.re[j] as f64, pred.im[j] as f64);
                fremen::Component {
                    period: self.periods[pred.comp[j] as usize],
                    amplitude: libm::hypot(re, im),
                    phase: libm::atan2(im, re),
                }
            })
            .filter(|c| c.amplitude > 0.0)
            .collect();
        Some(fremen::Model { alpha0: pred.alpha0[l] as f64, components: comps })
    }

    /// Every observed cell with its prediction at `t` and whether it is periodic (its model has
    /// a periodic component), ordered by its coordinates (x, then y, then z).
    pub fn cells_at(&self, t: SimTime) -> Result<Vec<CellAt>, MapError> {
        let mut pred = vec![0.0f32; self.geom.len()];
        self.predict(t, &mut pred)?;
        let [bx, by, _] = self.geom.blocks();
        let mut out = Vec::new();
        for (bi, b) in self.ordered_blocks() {
            let bi = bi as usize;
            let (x0, y0, z0) = ((bi % bx) * BLOCK, ((bi / bx) % by) * BLOCK, (bi / (bx * by)) * BLOCK);
            for l in 0..BLOCK_CELLS {
                if b.slot[l] == NONE {
                    continue;
                }
                let c = [(x0 + (l & 7)) as u32, (y0 + ((l >> 3) & 7)) as u32, (z0 + (l >> 6)) as u32];
                if c.iter().zip(self.geom.dims).any(|(&v, d)| v >= d) {
                    continue;
                }
                let p = pred[self.geom.index(c[0], c[1], c[2])];
                out.push(CellAt { cell: c, p, periodic: b.periodic(l, self.order) });
            }
        }
        out.sort_unstable_by_key(|c| c.cell);
        Ok(out)
    }

    /// The cells predicted occupied at `t` (p > 0.5), each with whether it is periodic (its model
    /// has a periodic component) or static: the map's picture as the paper's Fig. 1 draws it.
    pub fn occupied_cells(&self, t: SimTime) -> Vec<([u32; 3], bool)> {
        let cells = self.cells_at(t).unwrap_or_default();
        cells.into_iter().filter(|c| c.p > 0.5).map(|c| (c.cell, c.periodic)).collect()
    }

    /// The periodic cells (whose model has a periodic component) whose value in `pred` (a map of
    /// this grid, in linear order) is above 0.5, in linear order.
    pub fn periodic_occupied(&self, pred: &[f32]) -> Vec<[u32; 3]> {
        let [bx, by, _] = self.geom.blocks();
        let mut out = Vec::new();
        for (bi, b) in self.ordered_blocks().filter(|(_, b)| b.pred.is_some()) {
            let bi = bi as usize;
            let (x0, y0, z0) = ((bi % bx) * BLOCK, ((bi / bx) % by) * BLOCK, (bi / (bx * by)) * BLOCK);
            for l in 0..BLOCK_CELLS {
                if !Records::is_mixed(b.slot[l]) || !b.periodic(l, self.order) {
                    continue;
                }
                let c = [(x0 + (l & 7)) as u32, (y0 + ((l >> 3) & 7)) as u32, (z0 + (l >> 6)) as u32];
                if pred.get(self.geom.index(c[0], c[1], c[2])).is_some_and(|&p| p > 0.5) {
                    out.push(c);
                }
            }
        }
        out.sort_unstable_by_key(|c| self.geom.index(c[0], c[1], c[2]));
        out
    }

    /// A digest of the map's whole learned state: the grid, the order, and the sum over observed
    /// cells of a hash of each cell's position, last state, counts and the bits of its sums. Kept
    /// up to date by every update (O(1) to read) while the map keeps it ([`Map4D::keep_digest`]),
    /// else computed afresh from every cell (the same value); equal maps have equal digests,
    /// whatever their layout in memory (a loaded map's is the saved one's).
    pub fn digest(&self) -> u64 {
        if self.records.hashed() {
            self.digest_of(self.content)
        } else {
            self.digest_recomputed()
        }
    }

    /// Whether the digest is kept up to date by every update.
    pub fn keeps_digest(&self) -> bool {
        self.records.hashed()
    }

    /// The digest kept up to date by every update from now on (made afresh once, when it was
    /// not), or no longer: a map whose digest is read only now and then (a run whose events go
    /// nowhere) spares the hashing of every observation. No other result depends on it.
    pub fn keep_digest(&mut self, keep: bool) {
        if keep && !self.records.hashed() {
            self.records.keep_hashes(true);
            self.content = self.content_of(Records::record_hash);
        } else if !keep {
            self.records.keep_hashes(false);
            self.content = 0;
        }
    }

    fn digest_of(&self, content: u64) -> u64 {
        let d = self.geom.dims;
        let shape = mix64((d[0] as u64) << 42 ^ (d[1] as u64) << 21 ^ d[2] as u64 ^ (self.order as u64) << 60);
        mix64(content ^ shape ^ mix64(self.observed_cells() as u64))
    }

    /// The digest computed afresh from every cell.
    fn digest_recomputed(&self) -> u64 {
        self.digest_of(self.content_of(Records::record_hash_fresh))
    }

    /// Σ over observed cells of `cell_term`, each record's hash read by `hash`.
    fn content_of(&self, hash: fn(&Records, u32) -> u64) -> u64 {
        let mut content = 0u64;
        for (bi, b) in self.ordered_blocks() {
            for l in 0..BLOCK_CELLS {
                if b.slot[l] != NONE {
                    let key = (bi as usize * BLOCK_CELLS + l) as u64;
                    content = content.wrapping_add(cell_term(key, b.state[l], hash(&self.records, b.slot[l])));
                }
            }
        }
        content
    }
}

/// The states of one row of cells (`row`), from cell `l0` of `block` (`None`: never observed).
fn state_row(row: &mut [CellState], block: Option<&Block>, l0: usize) {
    match block {
        None => row.fill(CellState::Unknown),
        Some(b) => {
            for (dx, o) in row.iter_mut().enumerate() {
                *o = CellState::from_u8(b.state[l0 + dx]).unwrap_or(CellState::Unknown);
            }
        }
    }
}

/// One observed cell's share of the map's digest: its key (block-table index · 512 + index in
/// the block: a function of its position), its last state and its record's hash.
#[inline]
fn cell_term(key: u64, state: u8, record: u64) -> u64 {
    // The record hash is already mixed; an odd multiply and a shift keep the map from (key,
    // state, record) to terms one to one for each key.
    let x = key.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ record ^ (state as u64) << 62;
    (x ^ (x >> 31)).wrapping_mul(0xbf58_476d_1ce4_e5b9)
}
