//! The public API a saved map is written and read through (`map::store`): the map's blocks in
//! table order as a file holds them ([`SavedBlock`]), and a [`Restorer`] that rebuilds a map
//! from them, cell by cell, with the digest and the prediction records of a map that had learned
//! the same.

use super::{cell_term, refresh_record, Block, CellScratch, CellState, Map4D, Records, NONE};
use crate::map::geometry::BLOCK_CELLS;
use crate::map::MapError;

/// A block of the map as a saved file holds it.
pub struct SavedBlock<'a> {
    map: &'a Map4D,
    index: u32,
    block: &'a Block,
}

impl<'a> SavedBlock<'a> {
    /// Its index in the block table.
    pub fn index(&self) -> u32 {
        self.index
    }

    /// Its cells' last states (0 unknown, 1 free, 2 occupied), cell `l` at `l`.
    pub fn states(&self) -> &'a [u8] {
        &self.block.state
    }

    /// Whether cell `l` has been observed.
    pub fn observed(&self, l: usize) -> bool {
        self.block.slot[l] != NONE
    }

    /// The history uniform cell `l` shares with the cells seen by the same sweeps: its number in
    /// the map, its count and its Σe (none for a cell seen in both states or never seen).
    pub fn history(&self, l: usize) -> Option<(u32, u32, &'a [f32])> {
        let h = Records::history_of_slot(self.block.slot[l])?;
        let (n, bal) = self.map.records.history(h);
        Some((h, n, bal))
    }

    /// The counts (all, occupied) and the 4K sums of observed cell `l`, the sums into `sums`.
    pub fn record(&self, l: usize, sums: &mut Vec<f32>) -> [u32; 2] {
        let occupied = self.block.state[l] == CellState::Occupied as u8;
        self.map.records.sums(self.block.slot[l], occupied, sums);
        self.map.records.counts(self.block.slot[l], occupied)
    }
}

impl Map4D {
    /// The allocated blocks in block-table order (independent of the order they were allocated in).
    pub fn saved_blocks(&self) -> impl Iterator<Item = SavedBlock<'_>> {
        self.ordered_blocks().map(|(index, block)| SavedBlock { map: self, index, block })
    }

    pub(super) fn ordered_blocks(&self) -> impl Iterator<Item = (u32, &Block)> {
        self.block_of.iter().filter(|&&i| i != NONE).map(|&i| {
            let (b, block) = &self.blocks[i as usize];
            (*b, block)
        })
    }

    /// Adds block `b` if it is not allocated yet; its index in `blocks`.
    fn block_mut(&mut self, b: usize) -> &mut Block {
        if self.block_of[b] == NONE {
            self.block_of[b] = self.blocks.len() as u32;
            self.blocks.push((b as u32, Block::new()));
        }
        &mut self.blocks[self.block_of[b] as usize].1
    }
}

/// Rebuilds a map read from a file: its histories first, then its cells, then [`finish`].
///
/// [`finish`]: Restorer::finish
pub struct Restorer {
    map: Map4D,
}

impl Restorer {
    /// A restorer into `map`, which must be fresh (nothing observed).
    pub fn new(map: Map4D) -> Result<Self, MapError> {
        if map.observed_cells() != 0 || !map.blocks.is_empty() {
            return Err(MapError::Config {
                key: "restore".into(),
                reason: "a map is restored into a fresh one".into(),
            });
        }
        Ok(Restorer { map })
    }

    /// The size of the block table.
    pub fn block_count(&self) -> usize {
        self.map.block_of.len()
    }

    /// Adds a history of `n` observations and sums `bal`; its number (0, 1, 2… in the order
    /// added).
    pub fn history(&mut self, n: u32, bal: &[f32]) -> u32 {
        self.map.records.restore_history(n, bal)
    }

    /// Restores cell `l` of block `b`: last seen in `state`, with `counts` (all, occupied) and its
    /// 4K `sums`; counts of 0 restore only a state.
    pub fn cell(&mut self, b: usize, l: usize, state: u8, counts: [u32; 2], sums: &[f32]) {
        let m = &mut self.map;
        let (k, order, threshold) = (m.periods.len(), m.order, m.threshold);
        m.block_mut(b);
        let block = &mut m.blocks[m.block_of[b] as usize].1;
        block.state[l] = state;
        if counts[0] == 0 {
            return;
        }
        let slot = m.records.restore(counts, sums);
        block.slot[l] = slot;
        m.content = m.content.wrapping_add(cell_term((b * BLOCK_CELLS + l) as u64, state, m.records.record_hash(slot)));
        if Records::is_mixed(slot) {
            let mut sc = CellScratch::new(k, threshold);
            let sums = m.records.mixed_sums(slot);
            refresh_record(block.pred_mut(order), l, order, counts[0], counts[1], sums, &mut sc);
        } else if let Some(pred) = &mut block.pred {
            pred.alpha0[l] = if counts[1] == counts[0] { 1.0 } else { 0.0 };
        }
    }

    /// Restores uniform cell `l` of block `b`, of history `h` (of [`Restorer::history`]), last
    /// seen in `state`.
    pub fn uniform_cell(&mut self, b: usize, l: usize, state: u8, h: u32) {
        let m = &mut self.map;
        m.block_mut(b);
        let block = &mut m.blocks[m.block_of[b] as usize].1;
        block.state[l] = state;
        block.slot[l] = m.records.restore_uniform(h);
        m.content = m.content.wrapping_add(cell_term(
            (b * BLOCK_CELLS + l) as u64,
            state,
            m.records.record_hash(block.slot[l]),
        ));
        if let Some(pred) = &mut block.pred {
            pred.alpha0[l] = if state == CellState::Occupied as u8 { 1.0 } else { 0.0 };
        }
    }

    /// The map restored.
    pub fn finish(mut self) -> Map4D {
        self.map.records.end_restore();
        self.map.lineage = super::predict::Lineage::default();
        self.map
    }
}
