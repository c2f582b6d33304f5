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
//! (A long file: geometry, blocks, integration, prediction and the digest share the block layout
//! the hot paths are designed around, and 300 lines are tests; splitting it by concern is open.)

use super::fremen::{self, Period, P_MAX, P_MIN};
use super::raycast::{self, Clip};
use super::records::{mix64, Records, NONE};
use super::MapError;
use crate::kernel::SimTime;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU8, Ordering};

/// Cells per block edge, and per block.
pub const BLOCK: usize = 8;
pub const BLOCK_CELLS: usize = BLOCK * BLOCK * BLOCK;

/// The placement and size of the grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    /// World coordinates of the grid's minimum corner, metres.
    pub origin: [f64; 3],
    /// Edge of a cell, metres.
    pub resolution: f64,
    /// Cells along x, y, z.
    pub dims: [u32; 3],
}

impl GridGeometry {
    pub fn new(origin: [f64; 3], resolution: f64, dims: [u32; 3]) -> Result<Self, MapError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(MapError::Config {
                key: "map.resolution".into(),
                reason: "must be a positive number of metres".into(),
            });
        }
        if origin.iter().any(|v| !v.is_finite()) {
            return Err(MapError::Config { key: "map.origin".into(), reason: "must be finite".into() });
        }
        if dims.iter().any(|&d| d == 0 || d > 1 << 16) {
            return Err(MapError::Config {
                key: "map.size".into(),
                reason: "each dimension must be 1..=65536 cells".into(),
            });
        }
        if dims.iter().map(|&d| d as u64).product::<u64>() > (1u64 << 32) - 1 {
            return Err(MapError::Config { key: "map.size".into(), reason: "more than 2³² − 1 cells".into() });
        }
        Ok(GridGeometry { origin, resolution, dims })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Linear index `x + nx·(y + ny·z)`.
    pub fn index(&self, x: u32, y: u32, z: u32) -> usize {
        x as usize + self.dims[0] as usize * (y as usize + self.dims[1] as usize * z as usize)
    }

    /// Cell coordinates of a linear index.
    pub fn coords(&self, i: usize) -> [u32; 3] {
        let nx = self.dims[0] as usize;
        let ny = self.dims[1] as usize;
        [(i % nx) as u32, ((i / nx) % ny) as u32, (i / (nx * ny)) as u32]
    }

    /// The cell containing a world point, if it is in the grid.
    pub fn cell_of(&self, p: [f64; 3]) -> Option<[u32; 3]> {
        let mut c = [0u32; 3];
        for i in 0..3 {
            let v = ((p[i] - self.origin[i]) / self.resolution).floor();
            if !(v >= 0.0 && v < self.dims[i] as f64) {
                return None;
            }
            c[i] = v as u32;
        }
        Some(c)
    }

    /// World coordinates of a cell's centre.
    pub fn center(&self, c: [u32; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| self.origin[i] + (c[i] as f64 + 0.5) * self.resolution)
    }

    /// The world box the grid covers: (min, max).
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        (self.origin, [0, 1, 2].map(|i| self.origin[i] + self.dims[i] as f64 * self.resolution))
    }

    /// Whether a point in grid units (cells) lies inside.
    #[inline]
    pub(crate) fn contains_grid(&self, g: [f64; 3]) -> bool {
        (0..3).all(|i| g[i] >= 0.0 && g[i] < self.dims[i] as f64)
    }

    /// Blocks along each axis.
    pub fn blocks(&self) -> [usize; 3] {
        self.dims.map(|d| (d as usize).div_ceil(BLOCK))
    }
}

/// The last state a cell was observed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum CellState {
    Unknown = 0,
    Free = 1,
    Occupied = 2,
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

/// One ray of a sweep: where it ended, and whether it ended on a surface (`hit`) or at the
/// sensor's maximum range.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ray {
    pub end: [f32; 3],
    pub hit: bool,
}

/// A depth sweep: all rays share the sensor origin and the time of observation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    pub time: SimTime,
    pub origin: [f64; 3],
    pub rays: Vec<Ray>,
}

pub use events::IntegrateStats;

/// A block of 8×8×8 cells: the per-cell learning-record slots and last states, and the
/// prediction records once the block has a cell seen in both states.
#[derive(Clone, Debug)]
pub(crate) struct Block {
    /// Index of the cell's learning record in the pool, `NONE` if never observed.
    pub(crate) slot: Box<[u32]>,
    pub(crate) state: Box<[u8]>,
    /// `None` while every cell of the block is uniform (or unknown): then a cell predicts its
    /// last state, which is what its record would say (α0 = 0 or 1, no components).
    pub(crate) pred: Option<Box<Pred>>,
}

/// The prediction records of a block's cells: α0 and the `order` chosen components.
#[derive(Clone, Debug)]
pub(crate) struct Pred {
    pub(crate) alpha0: Box<[f32]>,
    /// Component `i` of cell `l` at `i * BLOCK_CELLS + l`.
    pub(crate) comp: Box<[u16]>,
    pub(crate) re: Box<[f32]>,
    pub(crate) im: Box<[f32]>,
}

/// α0 of a cell that is uniform or never observed, from its last state.
const ALPHA0_OF_STATE: [f32; 3] = [0.5, 0.0, 1.0];
/// The probability of a cell that is uniform or never observed, from its last state.
const P_OF_STATE: [f32; 3] = [0.5, P_MIN as f32, P_MAX as f32];

impl Block {
    fn new() -> Self {
        Block { slot: vec![NONE; BLOCK_CELLS].into(), state: vec![0; BLOCK_CELLS].into(), pred: None }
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

/// How a cell's periodic components are chosen among the candidates.
#[derive(Clone, Copy, Debug, PartialEq)]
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
            Components::Significant { alpha } => (candidates as f64 / alpha).ln().max(0.0) as f32,
        }
    }
}

/// The spatio-temporal occupancy grid (the paper's 4D map).
#[derive(Clone, Debug)]
pub struct Map4D {
    geom: GridGeometry,
    periods: Vec<Period>,
    order: usize,
    /// Block table: index into `blocks`, or `NONE`.
    block_of: Vec<u32>,
    /// Allocated blocks, with their index in the block table.
    pub(crate) blocks: Vec<(u32, Block)>,
    /// The learning records of observed cells.
    records: Records,
    /// Per-sweep scratch over the box of the cells a sweep can touch: 0 unseen, 1 seen free,
    /// 2 seen occupied; and the cells where rays hit.
    marks: Marks,
    hits: Vec<u32>,
    /// Threads that walk a sweep's rays (results do not depend on it).
    threads: usize,
    /// How components are chosen, and its threshold (see [`Components`]).
    components: Components,
    threshold: f32,
    /// Σ over observed cells of a hash of (position, state, record), kept up to date by every
    /// update: the map's digest in O(1), whatever the layout in memory.
    content: u64,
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
            marks: Marks::default(),
            hits: Vec::new(),
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()).min(4),
            components: Components::Plain,
            threshold: 0.0,
            content: 0,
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

    /// Integrates one sweep: the cells each ray crosses are observed free, the end cell of a ray
    /// that hit a surface is observed occupied; each cell counts once per sweep, occupied winning.
    /// Non-finite end points are dropped and counted; only a non-finite origin is an error.
    pub fn integrate(&mut self, sweep: &Sweep) -> Result<IntegrateStats, MapError> {
        self.integrate_with(sweep, |_, _| {})
    }

    /// Like `integrate`, calling `seen(linear index, occupied)` for every cell the sweep observes,
    /// in linear order, before that cell's update.
    pub fn integrate_with(
        &mut self,
        sweep: &Sweep,
        mut seen: impl FnMut(usize, bool),
    ) -> Result<IntegrateStats, MapError> {
        if sweep.origin.iter().any(|v| !v.is_finite()) {
            return Err(MapError::BadSweep {
                time: sweep.time,
                reason: format!("sensor origin {:?} is not finite", sweep.origin),
            });
        }
        let mut st = IntegrateStats { rays: sweep.rays.len() as u64, ..Default::default() };
        let geom = self.geom;
        // The box of cells this sweep can touch: a segment's cells lie in the box of its two
        // end points (clamped to the grid).
        // The walks compute cells as (p − origin) · (1 / resolution), and their last cell from
        // a + 1·(b − a): rounding can put a walk's cell one step beyond the box of the end
        // points' cells, so the box has a margin of one cell (within the grid).
        let inv = 1.0 / geom.resolution;
        let clamp_cell = |p: [f64; 3], margin: f64| -> [u32; 3] {
            [0, 1, 2].map(|i| {
                let v = ((p[i] - geom.origin[i]) * inv).floor() + margin;
                v.clamp(0.0, geom.dims[i] as f64 - 1.0) as u32
            })
        };
        // (The cell of a point is monotone in each coordinate: the cells of the least and the
        // greatest coordinates bound them all.)
        // In f32, the rays' own type (widening to f64 is exact and keeps the order); a
        // non-finite end point leaves the bounds as they are.
        let (mut emin, mut emax) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for ray in &sweep.rays {
            let e = ray.end;
            let finite = e[0].is_finite() & e[1].is_finite() & e[2].is_finite();
            for a in 0..3 {
                let (lo, hi) = if finite { (e[a], e[a]) } else { (f32::INFINITY, f32::NEG_INFINITY) };
                emin[a] = emin[a].min(lo);
                emax[a] = emax[a].max(hi);
            }
        }
        let pmin = [0, 1, 2].map(|a| sweep.origin[a].min(emin[a] as f64));
        let pmax = [0, 1, 2].map(|a| sweep.origin[a].max(emax[a] as f64));
        let (lo, hi) = (clamp_cell(pmin, -1.0), clamp_cell(pmax, 1.0));
        let w = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as usize);
        let stride = [1isize, w[0] as isize, (w[0] * w[1]) as isize];
        let mut marks = std::mem::take(&mut self.marks.0);
        marks.clear();
        marks.resize_with(w[0] * w[1] * w[2], || AtomicU8::new(0));
        let mut hits = std::mem::take(&mut self.hits);
        hits.clear();
        let mbox = MarkBox { lo, w, stride };
        // Rays are walked on several threads: every walk only ever stores 1 into the marks, so the
        // marks are the same whatever the number of threads or their interleaving.
        // Each thread walks its own contiguous share of the rays (neighbouring rays write the
        // same cache lines, so shares must not interleave), chunk by chunk from its front; a
        // thread done with its share takes chunks from the back of the others' (walks differ in
        // length, and equal shares would leave one thread waiting on another).
        const CHUNK: usize = 1024;
        let threads = if sweep.rays.len() >= 8 * CHUNK { self.threads.max(1) } else { 1 };
        let parts: Vec<(IntegrateStats, Vec<u32>)> = if threads == 1 {
            vec![mark_rays(&geom, sweep.origin, &sweep.rays, &mbox, &marks, std::mem::take(&mut hits))]
        } else {
            let chunks: Vec<&[Ray]> = sweep.rays.chunks(CHUNK).collect();
            let n = chunks.len();
            let shares: Vec<std::sync::Mutex<(usize, usize)>> =
                (0..threads).map(|t| std::sync::Mutex::new((t * n / threads, (t + 1) * n / threads))).collect();
            let take = |share: usize, front: bool| -> Option<usize> {
                let mut s = shares[share].lock().unwrap_or_else(|e| e.into_inner());
                (s.0 < s.1).then(|| {
                    if front {
                        s.0 += 1;
                        s.0 - 1
                    } else {
                        s.1 -= 1;
                        s.1
                    }
                })
            };
            let worker = |t: usize| {
                let (mut st, mut hits) = (IntegrateStats::default(), Vec::new());
                while let Some(c) = take(t, true).or_else(|| (1..threads).find_map(|o| take((t + o) % threads, false)))
                {
                    let (part, h) = mark_rays(&geom, sweep.origin, chunks[c], &mbox, &marks, hits);
                    hits = h;
                    st.dropped_nonfinite += part.dropped_nonfinite;
                    st.end_outside += part.end_outside;
                    st.missed += part.missed;
                }
                (st, hits)
            };
            std::thread::scope(|scope| {
                let handles: Vec<_> = (1..threads).map(|t| scope.spawn(move || worker(t))).collect();
                let mut parts = vec![worker(0)];
                parts.extend(handles.into_iter().map(|h| h.join().expect("ray-walking thread panicked")));
                parts
            })
        };
        for (part, part_hits) in parts {
            st.dropped_nonfinite += part.dropped_nonfinite;
            st.end_outside += part.end_outside;
            st.missed += part.missed;
            // Occupied wins over free within the sweep.
            for &h in &part_hits {
                *marks[h as usize].get_mut() = 2;
            }
            if hits.capacity() < part_hits.capacity() {
                hits = part_hits;
            }
        }

        // e^(−jωt) of every candidate, once for the whole sweep.
        let k = self.periods.len();
        let mut e = vec![0.0f32; 2 * k];
        for (i, p) in self.periods.iter().enumerate() {
            let u = p.unit(sweep.time);
            e[i] = u[0] as f32;
            e[k + i] = u[1] as f32;
        }
        // Update every marked cell once, in linear order.
        self.records.begin_sweep();
        let mut scratch = CellScratch::new(k, self.threshold);
        for (r, row) in marks.chunks_exact_mut(w[0]).enumerate() {
            let (y, z) = (lo[1] + (r % w[1]) as u32, lo[2] + (r / w[1]) as u32);
            for (dx, m) in row.iter_mut().enumerate() {
                let m = *m.get_mut();
                if m != 0 {
                    let x = lo[0] + dx as u32;
                    seen(geom.index(x, y, z), m == 2);
                    let (b, l) = self.locate(x, y, z);
                    self.observe(b, l, m == 2, &e, &mut scratch, &mut st);
                }
            }
        }
        self.marks.0 = marks;
        self.hits = hits;
        Ok(st)
    }

    /// One observation of cell `l` of block `b`, with the sweep's unit vectors `e`.
    fn observe(
        &mut self,
        b: usize,
        l: usize,
        occupied: bool,
        e: &[f32],
        sc: &mut CellScratch,
        st: &mut IntegrateStats,
    ) {
        if self.block_of[b] == NONE {
            self.block_of[b] = self.blocks.len() as u32;
            self.blocks.push((b as u32, Block::new()));
        }
        let bi = self.block_of[b] as usize;
        let block = &mut self.blocks[bi].1;
        let slot = block.slot[l];
        let old_state = block.state[l];
        if slot == NONE {
            st.cells_new += 1;
        }
        let new_state = if occupied { CellState::Occupied } else { CellState::Free } as u8;
        if old_state != 0 && old_state != new_state {
            st.cells_changed += 1;
        }
        if occupied {
            st.cells_occupied += 1;
        } else {
            st.cells_free += 1;
        }
        let was_occupied = old_state == CellState::Occupied as u8;
        let key = (b * BLOCK_CELLS + l) as u64;
        if slot != NONE {
            self.content = self.content.wrapping_sub(cell_term(key, old_state, self.records.record_hash(slot)));
        }
        let slot = self.records.observe(slot, was_occupied, occupied, e);
        self.content = self.content.wrapping_add(cell_term(key, new_state, self.records.record_hash(slot)));
        block.slot[l] = slot;
        block.state[l] = new_state;
        if Records::is_mixed(slot) {
            let [n, o] = self.records.counts(slot, occupied);
            refresh_record(block.pred_mut(self.order), l, self.order, n, o, self.records.mixed_sums(slot), sc);
        } else if let Some(pred) = &mut block.pred {
            // A uniform cell: its mean, and no periodic component (they stay zero).
            pred.alpha0[l] = if occupied { 1.0 } else { 0.0 };
        }
    }

    /// Predicts the occupancy probability of every cell at time `t` into `out` (linear order,
    /// length `geometry().len()`): the ST map. Never-observed cells are 0.5.
    pub fn predict(&self, t: SimTime, out: &mut [f32]) -> Result<(), MapError> {
        self.check_len(out.len())?;
        let k = self.periods.len();
        let mut cs = vec![0.0f32; 2 * k];
        for (i, p) in self.periods.iter().enumerate() {
            let (s, c) = p.phase(t).sin_cos();
            cs[i] = c as f32;
            cs[k + i] = s as f32;
        }
        let (cos_t, sin_t) = cs.split_at(k);
        match self.order {
            0 => self.predict_with::<0>(out, cos_t, sin_t),
            1 => self.predict_with::<1>(out, cos_t, sin_t),
            2 => self.predict_with::<2>(out, cos_t, sin_t),
            3 => self.predict_with::<3>(out, cos_t, sin_t),
            4 => self.predict_with::<4>(out, cos_t, sin_t),
            _ => self.predict_generic(out, cos_t, sin_t),
        }
        Ok(())
    }

    fn check_len(&self, n: usize) -> Result<(), MapError> {
        if n != self.geom.len() {
            return Err(MapError::BufferSize { expected: self.geom.len(), got: n });
        }
        Ok(())
    }

    /// Calls `f(block, x0, y0, z0, l0, width, out_row_start)` for every row of 8 cells (fewer at
    /// the grid's edge) of every block, allocated or not.
    fn for_each_row(&self, mut f: impl FnMut(Option<&Block>, usize, usize, usize)) {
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

    fn predict_with<const N: usize>(&self, out: &mut [f32], cos_t: &[f32], sin_t: &[f32]) {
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
                let l = l0 + dx;
                let mut v = pr.alpha0[l];
                for i in 0..N {
                    let j = i * BLOCK_CELLS + l;
                    let c = pr.comp[j] as usize;
                    v += pr.re[j] * cos_t[c] - pr.im[j] * sin_t[c];
                }
                // A never-observed cell of an allocated block has α0 = 0.5 and no components.
                *o = v.clamp(P_MIN as f32, P_MAX as f32);
            }
        });
    }

    fn predict_generic(&self, out: &mut [f32], cos_t: &[f32], sin_t: &[f32]) {
        let n = self.order;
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
                let l = l0 + dx;
                let mut v = pr.alpha0[l];
                for i in 0..n {
                    let j = i * BLOCK_CELLS + l;
                    let c = pr.comp[j] as usize;
                    v += pr.re[j] * cos_t[c] - pr.im[j] * sin_t[c];
                }
                *o = v.clamp(P_MIN as f32, P_MAX as f32);
            }
        });
    }

    /// The last observed map (the SO map) as probabilities: occupied 0.95, free 0.05, never
    /// observed 0.5.
    pub fn observed(&self, out: &mut [f32]) -> Result<(), MapError> {
        self.check_len(out.len())?;
        self.for_each_row(|block, l0, start, w| {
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
        Ok(())
    }

    /// The last observed state of every cell, in linear order.
    pub fn states(&self, out: &mut [CellState]) -> Result<(), MapError> {
        self.check_len(out.len())?;
        self.for_each_row(|block, l0, start, w| {
            let row = &mut out[start..start + w];
            match block {
                None => row.fill(CellState::Unknown),
                Some(b) => {
                    for (dx, o) in row.iter_mut().enumerate() {
                        *o = CellState::from_u8(b.state[l0 + dx]).unwrap_or(CellState::Unknown);
                    }
                }
            }
        });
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
                    amplitude: re.hypot(im),
                    phase: im.atan2(re),
                }
            })
            .filter(|c| c.amplitude > 0.0)
            .collect();
        Some(fremen::Model { alpha0: pred.alpha0[l] as f64, components: comps })
    }

    /// The cells predicted occupied at `t` (p > 0.5), each with whether it is periodic (its model
    /// has a periodic component) or static: the map's picture as the paper's Fig. 1 draws it.
    pub fn occupied_cells(&self, t: SimTime) -> Vec<([u32; 3], bool)> {
        let mut pred = vec![0.0f32; self.geom.len()];
        if self.predict(t, &mut pred).is_err() {
            return Vec::new();
        }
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
                if pred[self.geom.index(c[0], c[1], c[2])] > 0.5 {
                    out.push((c, b.periodic(l, self.order)));
                }
            }
        }
        out.sort_unstable();
        out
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
    /// up to date by every update (O(1) to read); equal maps have equal digests, whatever their
    /// layout in memory (a loaded map's is the saved one's).
    pub fn digest(&self) -> u64 {
        self.digest_of(self.content)
    }

    fn digest_of(&self, content: u64) -> u64 {
        let d = self.geom.dims;
        let shape = mix64((d[0] as u64) << 42 ^ (d[1] as u64) << 21 ^ d[2] as u64 ^ (self.order as u64) << 60);
        mix64(content ^ shape ^ mix64(self.observed_cells() as u64))
    }

    /// The digest computed afresh from every cell (for checks of the one kept up to date).
    #[cfg(test)]
    pub(crate) fn digest_recomputed(&self) -> u64 {
        let mut content = 0u64;
        for (bi, b) in self.ordered_blocks() {
            for l in 0..BLOCK_CELLS {
                if b.slot[l] != NONE {
                    let key = (bi as usize * BLOCK_CELLS + l) as u64;
                    content =
                        content.wrapping_add(cell_term(key, b.state[l], self.records.record_hash_fresh(b.slot[l])));
                }
            }
        }
        self.digest_of(content)
    }

    /// Allocated blocks in block-table order (independent of the order they were allocated in).
    pub(crate) fn ordered_blocks(&self) -> impl Iterator<Item = (u32, &Block)> {
        self.block_of.iter().filter(|&&i| i != NONE).map(|&i| {
            let (b, block) = &self.blocks[i as usize];
            (*b, block)
        })
    }

    /// The counts and the 4K sums of cell `l` of a block (for saving).
    pub(crate) fn cell_record(&self, b: &Block, l: usize, sums: &mut Vec<f32>) -> [u32; 2] {
        let occupied = b.state[l] == CellState::Occupied as u8;
        self.records.sums(b.slot[l], occupied, sums);
        self.records.counts(b.slot[l], occupied)
    }

    /// Restores one observed cell (used by `store::load`): block `b`, local `l`.
    pub(crate) fn restore_cell(&mut self, b: usize, l: usize, state: u8, counts: [u32; 2], sums: &[f32]) {
        let k = self.periods.len();
        if self.block_of[b] == NONE {
            self.block_of[b] = self.blocks.len() as u32;
            self.blocks.push((b as u32, Block::new()));
        }
        let block = &mut self.blocks[self.block_of[b] as usize].1;
        block.state[l] = state;
        if counts[0] == 0 {
            return;
        }
        let slot = self.records.restore(counts, sums);
        block.slot[l] = slot;
        self.content =
            self.content.wrapping_add(cell_term((b * BLOCK_CELLS + l) as u64, state, self.records.record_hash(slot)));
        if Records::is_mixed(slot) {
            let mut sc = CellScratch::new(k, self.threshold);
            let sums = self.records.mixed_sums(slot);
            refresh_record(block.pred_mut(self.order), l, self.order, counts[0], counts[1], sums, &mut sc);
        } else if let Some(pred) = &mut block.pred {
            pred.alpha0[l] = if counts[1] == counts[0] { 1.0 } else { 0.0 };
        }
    }

    /// The history of a uniform cell `l` of a block, and that history's count and Σe (for saving).
    pub(crate) fn cell_history(&self, b: &Block, l: usize) -> Option<(u32, u32, &[f32])> {
        let h = Records::history_of_slot(b.slot[l])?;
        let (n, bal) = self.records.history(h);
        Some((h, n, bal))
    }

    /// Adds a history for loading (see `Records::restore_history`).
    pub(crate) fn restore_history(&mut self, n: u32, bal: &[f32]) -> u32 {
        self.records.restore_history(n, bal)
    }

    /// Restores one uniform cell of history `h` (of `restore_history`), last seen in `state`.
    pub(crate) fn restore_uniform_cell(&mut self, b: usize, l: usize, state: u8, h: u32) {
        if self.block_of[b] == NONE {
            self.block_of[b] = self.blocks.len() as u32;
            self.blocks.push((b as u32, Block::new()));
        }
        let block = &mut self.blocks[self.block_of[b] as usize].1;
        block.state[l] = state;
        block.slot[l] = self.records.restore_uniform(h);
        self.content = self.content.wrapping_add(cell_term(
            (b * BLOCK_CELLS + l) as u64,
            state,
            self.records.record_hash(block.slot[l]),
        ));
        if let Some(pred) = &mut block.pred {
            pred.alpha0[l] = if state == CellState::Occupied as u8 { 1.0 } else { 0.0 };
        }
    }

    /// Ends a load (see `store::load`).
    pub(crate) fn end_restore(&mut self) {
        self.records.end_restore();
    }

    pub(crate) fn block_count(&self) -> usize {
        self.block_of.len()
    }
}

/// Per-sweep marks (scratch: a clone of the map starts without them).
#[derive(Debug, Default)]
struct Marks(Vec<AtomicU8>);

impl Clone for Marks {
    fn clone(&self) -> Self {
        Marks::default()
    }
}

/// The box of cells a sweep can touch, and its strides.
struct MarkBox {
    lo: [u32; 3],
    w: [usize; 3],
    stride: [isize; 3],
}

/// Walks `rays` from `origin`, storing 1 into the mark of every cell crossed; returns the counts
/// of dropped rays and the marks of the cells where rays hit a surface.
fn mark_rays(
    geom: &GridGeometry,
    origin: [f64; 3],
    rays: &[Ray],
    b: &MarkBox,
    marks: &[AtomicU8],
    mut hits: Vec<u32>,
) -> (IntegrateStats, Vec<u32>) {
    let mut st = IntegrateStats::default();
    let (lo, w) = (b.lo, b.w);
    let walker = raycast::Walker::new(geom, origin);
    for ray in rays {
        let end = [ray.end[0] as f64, ray.end[1] as f64, ray.end[2] as f64];
        if !(end[0].is_finite() && end[1].is_finite() && end[2].is_finite()) {
            st.dropped_nonfinite += 1;
            continue;
        }
        let Some(mut walk) = walker.walk(end) else {
            st.missed += 1;
            continue;
        };
        let deltas = [
            walk.step[0] as isize * b.stride[0],
            walk.step[1] as isize * b.stride[1],
            walk.step[2] as isize * b.stride[2],
        ];
        let s = walk.start;
        let mut idx = (s[0] - lo[0]) as usize + w[0] * ((s[1] - lo[1]) as usize + w[1] * (s[2] - lo[2]) as usize);
        // Relaxed stores of the same value: plain stores, no read-modify-write from step to step.
        marks[idx].store(1, Ordering::Relaxed);
        for _ in 0..walk.len() {
            idx = idx.wrapping_add_signed(walk.next_delta(deltas));
            marks[idx].store(1, Ordering::Relaxed);
        }
        match walk.clip {
            Clip::Inside => {
                if ray.hit {
                    hits.push(idx as u32);
                }
            }
            Clip::EndOutside => st.end_outside += 1,
            Clip::Missed => st.missed += 1,
        }
    }
    (st, hits)
}

/// Scratch space for refreshing a cell's prediction record, and the significance threshold.
struct CellScratch {
    mags: Vec<f32>,
    gre: Vec<f32>,
    gim: Vec<f32>,
    top: Vec<usize>,
    /// A component enters only if |γ|² > threshold · E|γ|² under no periodicity (0: all do).
    threshold: f32,
}

impl CellScratch {
    fn new(k: usize, threshold: f32) -> Self {
        CellScratch { mags: vec![0.0; k], gre: vec![0.0; k], gim: vec![0.0; k], top: Vec::new(), threshold }
    }
}

/// Recomputes α0 and the `order` strongest components of one cell from its exact sums.
fn refresh_record(block: &mut Pred, l: usize, order: usize, n: u32, o: u32, sums: &[f32], sc: &mut CellScratch) {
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

/// One observed cell's share of the map's digest: its key (block-table index · 512 + index in
/// the block: a function of its position), its last state and its record's hash.
#[inline]
fn cell_term(key: u64, state: u8, record: u64) -> u64 {
    // The record hash is already mixed; an odd multiply and a shift keep the map from (key,
    // state, record) to terms one to one for each key.
    let x = key.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ record ^ (state as u64) << 62;
    (x ^ (x >> 31)).wrapping_mul(0xbf58_476d_1ce4_e5b9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{DAY_MS, HOUR_MS};
    use crate::map::fremen::{preset_day, Fremen};

    fn map() -> Map4D {
        Map4D::new(GridGeometry::new([0.0; 3], 0.1, [40, 30, 20]).unwrap(), preset_day(), 2).unwrap()
    }

    fn ray(end: [f32; 3], hit: bool) -> Ray {
        Ray { end, hit }
    }

    /// One cell (x = 2 of a 3-cell row) seen `days` days, every 15 minutes from 7:00 to 19:00 at
    /// a jittered minute, occupied when `state(t)` says so; its model's components.
    fn one_cell(components: Components, days: i64, state: impl Fn(SimTime, u64) -> bool) -> usize {
        let mut m = Map4D::new(GridGeometry::new([0.0; 3], 1.0, [3, 1, 1]).unwrap(), preset_day(), 2).unwrap();
        m.set_components(components).unwrap();
        let mut seed = 7u64;
        for d in 0..days {
            for q in 28..76 {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let t = SimTime(d * DAY_MS + q * 15 * 60_000 + ((seed >> 40) % 600_000) as i64);
                let occ = state(t, seed >> 20);
                let end = if occ { [2.5, 0.5, 0.5] } else { [2.9, 0.5, 0.5] };
                let sweep = Sweep { time: t, origin: [0.5, 0.5, 0.5], rays: vec![ray(end, occ)] };
                m.integrate(&sweep).unwrap();
            }
        }
        assert_eq!(m.mixed_cells(), 1);
        m.cell_model([2, 0, 0]).unwrap().components.len()
    }

    #[test]
    fn only_significant_components_enter_a_model() {
        let significant = Components::Significant { alpha: 0.05 };
        // Coin flips: the plain model fits two components to the noise, the tested one none.
        let coin = |_: SimTime, r: u64| r.is_multiple_of(2);
        assert_eq!(one_cell(Components::Plain, 5, coin), 2);
        assert_eq!(one_cell(significant, 5, coin), 0, "no periodic component in noise");
        // A desk taken from 9:00 to 17:00 every day: the daily component is there.
        let desk = |t: SimTime, _: u64| (9.0..17.0).contains(&t.hour_of_day());
        assert!(one_cell(significant, 5, desk) >= 1);
        // A map refreshes its cells when the selection changes, and not its digest.
        let mut m = Map4D::new(GridGeometry::new([0.0; 3], 1.0, [3, 1, 1]).unwrap(), preset_day(), 2).unwrap();
        for (k, occ) in [true, false, true, false, false, true].into_iter().enumerate() {
            let t = SimTime(k as i64 * 7 * HOUR_MS);
            let end = if occ { [2.5, 0.5, 0.5] } else { [2.9, 0.5, 0.5] };
            m.integrate(&Sweep { time: t, origin: [0.5, 0.5, 0.5], rays: vec![ray(end, occ)] }).unwrap();
        }
        let d = m.digest();
        assert_eq!(m.periodic_cells(), 1);
        m.set_components(significant).unwrap();
        assert_eq!((m.periodic_cells(), m.digest()), (0, d), "six observations show no period by chance");
        assert!(m.set_components(Components::Significant { alpha: 1.5 }).is_err());
    }

    /// Rays ending on cell faces (where the box of the end points' cells and the walks' cells can
    /// round differently) and outside the grid: the cells observed are exactly those the
    /// reference traversal visits, each ray on its own, on one thread and on several.
    #[test]
    fn integration_observes_exactly_the_cells_of_each_rays_traversal() {
        let geom = GridGeometry::new([-0.3, 0.7, -0.1], 0.1, [60, 50, 20]).unwrap();
        let mut rng = crate::kernel::Seeds::new(7).stream("test.rays");
        let origin = [2.05, 3.15, 1.0];
        let rays: Vec<Ray> = (0..20_000)
            .map(|i| {
                // On a face (a whole number of cells from the origin of the grid), or anywhere,
                // sometimes past the grid.
                let end = [0, 1, 2].map(|a| {
                    let cells = rng.below(-5, geom.dims[a] as i64 + 5) as f64;
                    let v = if i % 2 == 0 { cells } else { cells + rng.unit() };
                    (geom.origin[a] + v * geom.resolution) as f32
                });
                Ray { end, hit: i % 3 != 0 }
            })
            .collect();
        let mut want = std::collections::BTreeMap::new();
        for r in &rays {
            let end = r.end.map(|v| v as f64);
            let mut last = None;
            let clip = raycast::traverse(&geom, origin, end, |x, y, z| {
                want.entry(geom.index(x, y, z)).or_insert(false);
                last = Some(geom.index(x, y, z));
            });
            if r.hit && clip == Clip::Inside {
                want.insert(last.unwrap(), true);
            }
        }
        for threads in [1, 2, 3] {
            let mut m = Map4D::new(geom, crate::map::fremen::preset_day(), 2).unwrap();
            m.set_threads(threads);
            let mut got = std::collections::BTreeMap::new();
            let sweep = Sweep { time: SimTime::from_hours(1), origin, rays: rays.clone() };
            m.integrate_with(&sweep, |i, occ| {
                got.insert(i, occ);
            })
            .unwrap();
            assert_eq!(got, want, "{threads} threads");
        }
    }

    #[test]
    fn a_ray_frees_what_it_crosses_and_occupies_where_it_hits() {
        let mut m = map();
        let sw = Sweep { time: SimTime(0), origin: [0.05, 0.05, 0.05], rays: vec![ray([0.95, 0.05, 0.05], true)] };
        let st = m.integrate(&sw).unwrap();
        assert_eq!((st.cells_free, st.cells_occupied, st.cells_new), (9, 1, 10));
        for x in 0..9 {
            assert_eq!(m.state([x, 0, 0]), CellState::Free);
        }
        assert_eq!(m.state([9, 0, 0]), CellState::Occupied);
        assert_eq!(m.state([10, 0, 0]), CellState::Unknown);
        assert_eq!(m.observed_cells(), 10);
    }

    #[test]
    fn each_cell_counts_once_per_sweep_and_occupied_wins() {
        let mut m = map();
        // The first ray ends in cell (5,0,0); the second passes through it; a third repeats the first.
        let sw = Sweep {
            time: SimTime(0),
            origin: [0.05, 0.05, 0.05],
            rays: vec![ray([0.55, 0.05, 0.05], true), ray([0.95, 0.05, 0.05], false), ray([0.55, 0.05, 0.05], true)],
        };
        m.integrate(&sw).unwrap();
        assert_eq!(m.state([5, 0, 0]), CellState::Occupied);
        assert_eq!(m.cell_counts([5, 0, 0]), (1, 1));
        assert_eq!(m.cell_counts([2, 0, 0]), (1, 0));
        assert_eq!(m.state([9, 0, 0]), CellState::Free);
    }

    #[test]
    fn bad_points_are_dropped_and_counted() {
        let mut m = map();
        let sw = Sweep {
            time: SimTime(0),
            origin: [1.05, 1.05, 1.05],
            rays: vec![
                ray([f32::NAN, 0.0, 0.0], true),
                ray([f32::INFINITY, 1.0, 1.0], true),
                ray([9.0, 1.05, 1.05], true),
                ray([1.55, 1.05, 1.05], true),
            ],
        };
        let st = m.integrate(&sw).unwrap();
        assert_eq!((st.dropped_nonfinite, st.end_outside, st.missed), (2, 1, 0));
        // The ray that left the grid still freed the cells it crossed, without occupying any.
        assert_eq!(m.state([39, 10, 10]), CellState::Free);
        assert_eq!(m.state([15, 10, 10]), CellState::Occupied);
        let bad = Sweep { origin: [f64::NAN, 0.0, 0.0], ..sw };
        assert!(matches!(m.integrate(&bad), Err(MapError::BadSweep { .. })));
    }

    #[test]
    fn storage_is_lazy() {
        let mut m = map();
        let empty = m.memory_bytes();
        assert!(empty as f64 / m.geometry().len() as f64 <= 1.0, "{empty} bytes");
        let sw = Sweep { time: SimTime(0), origin: [0.05, 0.05, 0.05], rays: vec![ray([0.35, 0.05, 0.05], true)] };
        m.integrate(&sw).unwrap();
        assert_eq!(m.blocks.len(), 1);
        let mut p = vec![0.0; m.geometry().len()];
        m.predict(SimTime(0), &mut p).unwrap();
        assert_eq!(p.iter().filter(|&&v| v != 0.5).count(), 4);
        assert_eq!(
            m.predict(SimTime(0), &mut p[1..]).unwrap_err().to_string(),
            "buffer of 23999 cells for a grid of 24000"
        );
    }

    #[test]
    fn the_digest_kept_up_to_date_is_the_digest_computed_afresh() {
        use crate::demo::{demo_times, Scene, DEMO_STOPS};
        let fov = crate::map::FieldOfView::band_90();
        let dirs = fov.directions(120, 40);
        let scene = Scene::builtin();
        let mut m =
            crate::map::MapConfig { size: [80, 60, 15], resolution: 0.2, ..Default::default() }.build().unwrap();
        let mut seen = std::collections::HashSet::new();
        assert!(seen.insert(m.digest()));
        for (i, t) in demo_times(2).into_iter().enumerate() {
            let s = DEMO_STOPS[i % DEMO_STOPS.len()];
            m.integrate(&scene.sweep([s[0], s[1], fov.height], t, &fov, &dirs)).unwrap();
            assert_eq!(m.digest(), m.digest_recomputed(), "after sweep {i}");
            assert!(seen.insert(m.digest()), "every sweep changes the map and its digest");
        }
        assert!(m.mixed_cells() > 50);
    }

    #[test]
    fn every_history_counts_the_cells_that_refer_to_it() {
        use crate::demo::{demo_times, Scene, DEMO_STOPS};
        let fov = crate::map::FieldOfView::band_90();
        let dirs = fov.directions(120, 40);
        let scene = Scene::builtin();
        let mut m =
            crate::map::MapConfig { size: [80, 60, 15], resolution: 0.2, ..Default::default() }.build().unwrap();
        for (i, t) in demo_times(2).into_iter().enumerate() {
            let s = DEMO_STOPS[i % DEMO_STOPS.len()];
            m.integrate(&scene.sweep([s[0], s[1], fov.height], t, &fov, &dirs)).unwrap();
        }
        assert!(m.mixed_cells() > 50, "the scene must make cells change state ({})", m.mixed_cells());
        let (refs, free) = m.records.history_refs();
        let mut counted = vec![0u32; refs.len()];
        let mut uniform = 0;
        for (_, b) in m.ordered_blocks() {
            for l in 0..BLOCK_CELLS {
                if let Some(h) = Records::history_of_slot(b.slot[l]).map(|h| h as usize) {
                    counted[h] += 1;
                    uniform += 1;
                }
            }
        }
        assert_eq!(counted, refs);
        let mut unused: Vec<u32> = (0..refs.len() as u32).filter(|&h| refs[h as usize] == 0).collect();
        let mut free = free.to_vec();
        free.sort_unstable();
        unused.sort_unstable();
        assert_eq!(free, unused, "the free histories are exactly those no cell refers to");
        assert_eq!(uniform + m.mixed_cells(), m.observed_cells());
        assert!(m.histories() * 20 < uniform, "{} histories for {uniform} uniform cells", m.histories());
    }

    #[test]
    fn thread_count_does_not_change_the_map() {
        use crate::demo::{demo_times, Scene, DEMO_STOPS};
        let fov = crate::map::FieldOfView::band_90();
        let dirs = fov.directions(200, 60);
        let scene = Scene::builtin();
        let mut maps: Vec<Map4D> = (1..=3)
            .map(|n| {
                let mut m = crate::map::MapConfig { size: [80, 60, 30], resolution: 0.2, ..Default::default() }
                    .build()
                    .unwrap();
                m.set_threads(n);
                m
            })
            .collect();
        for (i, t) in demo_times(1).into_iter().enumerate() {
            let s = DEMO_STOPS[i % DEMO_STOPS.len()];
            let sweep = scene.sweep([s[0], s[1], fov.height], t, &fov, &dirs);
            assert!(sweep.rays.len() >= 8192, "the sweep must be large enough to be walked in parallel");
            let stats: Vec<IntegrateStats> = maps.iter_mut().map(|m| m.integrate(&sweep).unwrap()).collect();
            assert!(stats.windows(2).all(|w| w[0] == w[1]));
        }
        assert_eq!(maps[0].digest(), maps[1].digest());
        assert_eq!(maps[0].digest(), maps[2].digest());
        assert_eq!(crate::map::store::to_bytes(&maps[0]), crate::map::store::to_bytes(&maps[1]));
    }

    /// A cell occupied 09:00-17:00 every day, observed every 90 minutes: the grid's prediction
    /// must follow the f64 reference model of the same observations.
    #[test]
    fn grid_prediction_matches_the_reference_model() {
        let mut m = map();
        let mut f = Fremen::new(preset_day()).unwrap();
        let origin = [0.05, 1.05, 1.05];
        let mut t = 7 * 60_000;
        while t < 10 * DAY_MS {
            let h = SimTime(t).hour_of_day();
            let busy = (9.0..17.0).contains(&h);
            let end = if busy { [2.05f32, 1.05, 1.05] } else { [3.95, 1.05, 1.05] };
            m.integrate(&Sweep { time: SimTime(t), origin, rays: vec![ray(end, true)] }).unwrap();
            f.add(SimTime(t), busy as u8 as f64);
            t += 90 * 60_000 + 1234;
        }
        let reference = f.model(2).unwrap();
        let mut p = vec![0.0; m.geometry().len()];
        let i = m.geometry().index(20, 10, 10);
        for h in 0..48 {
            let t = SimTime(10 * DAY_MS + h * HOUR_MS / 2);
            m.predict(t, &mut p).unwrap();
            assert!((p[i] as f64 - reference.predict(t)).abs() < 1e-4, "at {t}: {} vs {}", p[i], reference.predict(t));
        }
        m.predict(SimTime(10 * DAY_MS + 12 * HOUR_MS), &mut p).unwrap();
        assert!(p[i] > 0.8);
        m.predict(SimTime(10 * DAY_MS + 2 * HOUR_MS), &mut p).unwrap();
        assert!(p[i] < 0.2);
        // The SO map holds the last observation; the cell model is the reference's.
        let mut so = vec![0.0; m.geometry().len()];
        m.observed(&mut so).unwrap();
        assert!(so[i] == 0.05 || so[i] == 0.95);
        let cm = m.cell_model([20, 10, 10]).unwrap();
        assert_eq!(cm.components[0].period, reference.components[0].period);
    }
}
