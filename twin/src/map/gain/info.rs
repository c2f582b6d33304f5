//! The information map: per cell, the information of observing it in fixed point
//! (round(I · 2^31)), with a bit for the cells that stop rays.

use crate::map::fremen::{information, P_MAX, P_MIN};
use serde::{Deserialize, Serialize};

/// The fixed point of the information map: a cell holds round(I · 2^31).
pub(super) const SCALE: f64 = (1u64 << 31) as f64;
/// The bit of a cell that stops rays.
pub(super) const STOP: u32 = 1 << 31;

/// A map ready for gain queries: per cell, the information I(p) of observing it in fixed point
/// (round(I · 2^31): I < 0.72 bit, so 31 bits), its top bit set when the cell stops a ray (p at
/// or above the occupied threshold): one 4-byte load per cell visited, and a gain that is an
/// exact integer sum. The grid is surrounded, in x and y, by a margin as wide as the sensor's
/// range, of cells that stop rays and hold nothing: a ray that leaves the grid stops there,
/// exactly as if it had been cut off, so the walk needs no bounds check. Built by
/// [`RayTree::info_map`](super::RayTree::info_map).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct InfoMap {
    /// Per cell of the padded grid (x fastest): the stop bit and the information in fixed point.
    #[serde(with = "crate::plain")]
    pub(crate) cells: Vec<u32>,
    /// The margin in x and y, and the padded grid's size in x and y.
    pub(super) pad: [usize; 2],
    pub(super) padded: [usize; 2],
    /// Which making of a map this content is (a number no other making has; 0 for a map read
    /// back or never made): a plan's kept walks name the map they were kept on, so that the next
    /// plan can bring it up to date in place ([`RayTree::info_map_update`]). Neither saved nor
    /// compared.
    ///
    /// [`RayTree::info_map_update`]: super::RayTree::info_map_update
    #[serde(skip)]
    pub(super) made: u64,
    /// The probabilities the map was made from, when it was made without weights (else
    /// empty), and the occupied threshold's bits: rows alike in the next with the same threshold
    /// are not computed again. Neither saved nor compared.
    #[serde(skip)]
    pub(super) from: (Vec<f32>, u64),
}

impl PartialEq for InfoMap {
    fn eq(&self, other: &Self) -> bool {
        self.cells == other.cells && self.pad == other.pad && self.padded == other.padded
    }
}

/// A number for a new making of an information map, none given twice in a process.
pub(super) fn next_made() -> u64 {
    static MADE: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    MADE.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl InfoMap {
    /// Index in the padded grid of real cell (x, y, z).
    #[inline]
    pub(super) fn at(&self, x: usize, y: usize, z: usize) -> usize {
        (x + self.pad[0]) + self.padded[0] * ((y + self.pad[1]) + self.padded[1] * z)
    }

    /// Real cell `c`: the information of observing it (bits, as the gain counts it), and whether
    /// it stops rays.
    pub fn value(&self, c: [u32; 3]) -> (f64, bool) {
        let v = self.cells[self.at(c[0] as usize, c[1] as usize, c[2] as usize)];
        ((v & !STOP) as f64 / SCALE, v & STOP != 0)
    }

    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Which making of a map this content is (0: read back, or never made).
    pub fn made(&self) -> u64 {
        self.made
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

/// A sum of fixed-point cells in bits: exact (a walk visits fewer than 2^22 cells, so the sum
/// is below 2^53).
#[inline]
pub(super) fn bits_of(sum: u64) -> f64 {
    sum as f64 / SCALE
}

/// I(p) in fixed point.
pub(super) fn fixed(i: f64) -> u32 {
    ((i * SCALE).round() as u32).min(STOP - 1)
}

/// A cell of the weighted information map: round(I(p) · w · 2^31), with the stop bit.
#[inline]
pub(super) fn weighted_value(p: f32, thr: f32, w: f32, half_bits: f64) -> u32 {
    let i = if p <= P_MIN as f32 || p >= P_MAX as f32 {
        0
    } else if p == 0.5 {
        fixed(half_bits * w as f64)
    } else {
        fixed(information(p as f64) * w as f64)
    };
    if p >= thr {
        i | STOP
    } else {
        i
    }
}

/// One probability's cell: its information in fixed point, with the stop bit when it stops rays.
#[inline]
pub(super) fn cell_value(p: f32, thr: f32, half: u32) -> u32 {
    // Most cells are certain (0.05 or 0.95: no information) or unknown (0.5).
    let i = if p <= P_MIN as f32 || p >= P_MAX as f32 {
        0
    } else if p == 0.5 {
        half
    } else {
        fixed(information(p as f64))
    };
    if p >= thr {
        i | STOP
    } else {
        i
    }
}
