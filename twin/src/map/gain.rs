//! Information gain of a sweep: how much a 360° depth sweep from a given position would tell about
//! a map (the ST map predicted for a time, or the SO map of last observations).
//!
//! The sum of I(p) = H(p) − H(0.95) over every cell the sweep would see once, a ray stopping at
//! the first cell predicted occupied (p ≥ a threshold, 0.7 by default).
//!
//! The ray set is precomputed once per grid as a *ray tree*: every cell of the sensor's field of
//! view (the 4 m ball cut to the tilt band) is a node, and its parent is the cell before it on the
//! exact 3D DDA ray from the sensor cell's centre to its centre. Rays sharing their first cells
//! share nodes, every cell appears once (no "seen" bookkeeping), and an occupied cell prunes the
//! whole subtree it hides: the tree is stored in depth-first order with, per node, the index just
//! past its subtree. The sensor position is taken at the centre of the cell that contains it.
//!
//! Each cell's information is held in fixed point (I · 2^31, rounded), so a gain is an exact
//! integer sum: it does not depend on the order of its terms, which lets a kept walk ([`KeptWalk`]) be
//! brought up to date from the cells that changed since (the same bits as a new walk).

use super::fremen::{information, P_MAX, P_MIN};
use super::geometry::GridGeometry;
use super::raycast;
use super::MapError;
use serde::{Deserialize, Serialize};

/// The sensor's field of view, for sweeps and for their expected gain.
///
/// The defaults are the paper's unit, as the authors' code states it (`CFremenGrid.cpp`, the
/// information estimate: elevation ψ from −0.6 to 0.9 rad with z = −r·sin ψ, sensor at 1.69 m,
/// range 4 m): 0.6 rad (34.4°) above the horizontal and 0.9 rad (51.6°) below it, 86° in all.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FieldOfView {
    /// Height of the pan-tilt unit above the floor, metres.
    pub height: f64,
    /// Maximum range, metres.
    pub range: f64,
    /// Lowest and highest tilt, degrees from horizontal.
    pub tilt_min_deg: f64,
    pub tilt_max_deg: f64,
    /// A cell predicted at least this likely to be occupied stops a ray (for the gain).
    pub occupied_threshold: f64,
    /// Whether a ray that returns nothing (no surface within the range) carves free space out to
    /// the range. Off by default: a depth camera returns no depth there, and the authors' code
    /// (`fremenGrid.cpp`, the subscribed depth callback) gives such a pixel a ray of length zero.
    pub carve_no_return: bool,
}

impl Default for FieldOfView {
    fn default() -> Self {
        FieldOfView {
            height: 1.69,
            range: 4.0,
            tilt_min_deg: -(0.9f64.to_degrees()),
            tilt_max_deg: 0.6f64.to_degrees(),
            occupied_threshold: 0.7,
            carve_no_return: false,
        }
    }
}

impl FieldOfView {
    /// The symmetric 360° × 90° band (±45°) at 1.7 m, carving to the range: the map's benchmark
    /// sweeps and the demo room.
    pub fn band_90() -> Self {
        FieldOfView { height: 1.7, tilt_min_deg: -45.0, tilt_max_deg: 45.0, carve_no_return: true, ..Self::default() }
    }
}

impl FieldOfView {
    pub fn validate(&self, prefix: &str) -> Result<(), MapError> {
        let bad = |k: &str, r: &str| Err(MapError::Config { key: format!("{prefix}.{k}"), reason: r.into() });
        if !(self.range.is_finite() && self.range > 0.0) {
            return bad("range", "must be a positive number of metres");
        }
        if !self.height.is_finite() {
            return bad("height", "must be finite");
        }
        if !(self.tilt_min_deg >= -90.0 && self.tilt_min_deg < self.tilt_max_deg && self.tilt_max_deg <= 90.0) {
            return bad("tilt_min_deg", "tilt must satisfy -90 <= tilt_min_deg < tilt_max_deg <= 90");
        }
        if !(self.occupied_threshold > 0.0 && self.occupied_threshold <= 1.0) {
            return bad("occupied_threshold", "must be in (0, 1]");
        }
        Ok(())
    }

    /// Unit ray directions of a sweep: `pan` steps over 360°, `tilt` steps over the tilt band
    /// (both ends included), pan-major.
    pub fn directions(&self, pan: usize, tilt: usize) -> Vec<[f64; 3]> {
        let mut v = Vec::with_capacity(pan * tilt);
        let (t0, t1) = (self.tilt_min_deg.to_radians(), self.tilt_max_deg.to_radians());
        for i in 0..pan {
            let a = std::f64::consts::TAU * i as f64 / pan as f64;
            for j in 0..tilt {
                let e = if tilt == 1 { 0.0 } else { t0 + (t1 - t0) * j as f64 / (tilt - 1) as f64 };
                v.push([libm::cos(e) * libm::cos(a), libm::cos(e) * libm::sin(a), libm::sin(e)]);
            }
        }
        v
    }

    /// Pan and tilt steps for about `rays` rays with square angular spacing.
    pub fn steps_for(&self, rays: usize) -> (usize, usize) {
        let band = self.tilt_max_deg - self.tilt_min_deg;
        let step = (360.0 * band / rays.max(1) as f64).sqrt();
        let pan = ((360.0 / step).round() as usize).max(1);
        let tilt = ((band / step).round() as usize + 1).max(2);
        (pan, tilt)
    }
}

/// The fixed point of the information map: a cell holds round(I · 2^31).
const SCALE: f64 = (1u64 << 31) as f64;
/// The bit of a cell that stops rays.
const STOP: u32 = 1 << 31;

/// A map ready for gain queries: per cell, the information I(p) of observing it in fixed point
/// (round(I · 2^31): I < 0.72 bit, so 31 bits), its top bit set when the cell stops a ray (p at
/// or above the occupied threshold): one 4-byte load per cell visited, and a gain that is an
/// exact integer sum. The grid is surrounded, in x and y, by a margin as wide as the sensor's
/// range, of cells that stop rays and hold nothing: a ray that leaves the grid stops there,
/// exactly as if it had been cut off, so the walk needs no bounds check. Built by
/// [`RayTree::info_map`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InfoMap {
    /// Per cell of the padded grid (x fastest): the stop bit and the information in fixed point.
    pub cells: Vec<u32>,
    /// The margin in x and y, and the padded grid's size in x and y.
    pad: [usize; 2],
    padded: [usize; 2],
}

impl InfoMap {
    /// Keeps the information of the cells of `geom` (linear index) for which `keep` holds, and
    /// sets the others' to zero; which cells stop rays does not change.
    pub fn keep_only(&mut self, geom: &GridGeometry, keep: impl Fn(usize) -> bool) {
        let [nx, ny, nz] = geom.dims.map(|d| d as usize);
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    if !keep(x + nx * (y + ny * z)) {
                        let at = self.at(x, y, z);
                        if let Some(c) = self.cells.get_mut(at) {
                            *c &= STOP;
                        }
                    }
                }
            }
        }
    }

    /// Index in the padded grid of real cell (x, y, z).
    #[inline]
    fn at(&self, x: usize, y: usize, z: usize) -> usize {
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

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

/// A sum of fixed-point cells in bits: exact (a walk visits fewer than 2^22 cells, so the sum
/// is below 2^53).
#[inline]
fn bits_of(sum: u64) -> f64 {
    sum as f64 / SCALE
}

/// I(p) in fixed point.
fn fixed(i: f64) -> u32 {
    ((i * SCALE).round() as u32).min(STOP - 1)
}

/// A cell of the weighted information map: round(I(p) · w · 2^31), with the stop bit.
#[inline]
fn weighted_value(p: f32, thr: f32, w: f32, half_bits: f64) -> u32 {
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
fn cell_value(p: f32, thr: f32, half: u32) -> u32 {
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

/// Tiles of columns the changes are gathered by.
const TILE: usize = 8;

/// The cells that changed between two information maps ([`RayTree::changes`]), gathered by tiles
/// of 8 × 8 columns of the padded grid.
#[derive(Clone, Debug, Default)]
pub struct Changes {
    /// Tiles in x and y.
    tiles: [usize; 2],
    /// Per tile (x fastest), where its changes start in `cells`; and the end.
    start: Vec<u32>,
    cells: Vec<Change>,
}

impl Changes {
    /// Whether no cell changed.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

/// A changed cell: its place in the padded grid, its value before and after.
#[derive(Clone, Copy, Debug)]
struct Change {
    x: u32,
    y: u32,
    z: u32,
    old: u32,
    new: u32,
}

/// A walk kept for [`RayTree::update_walk`]: the sensor's cell, the fixed-point sum, and which
/// nodes of the level tree it visited (a bit each).
#[derive(Clone, Debug, Default)]
pub struct KeptWalk {
    cell: Option<[u32; 3]>,
    sum: u64,
    visited: Vec<u64>,
    /// The update's working list (kept for its allocation).
    flips: Vec<(u32, u32, u32)>,
    /// Whether the walk was kept (a level walk, or a sensor outside the grid).
    valid: bool,
}

/// The level walk of the nodes `from..to` (the whole tree, or a node's subtree) on `map` from
/// the sensor cell at `base`, a ray stopping at a cell that stops rays (the margin's included):
/// the fixed-point sum; `seen` is told each visited cell's padded index, and with `RECORD` the
/// visited nodes' bits are set in `visited` (a register word at a time: the walk only moves
/// forward).
#[inline(always)]
fn walk_nodes<const RECORD: bool>(
    nodes: &[LevelNode],
    map: &InfoMap,
    base: i64,
    (from, to): (usize, usize),
    visited: &mut [u64],
    mut seen: impl FnMut(usize),
) -> u64 {
    let (mut sum, mut i) = (0u64, from);
    let (mut at, mut word) = (from >> 6, 0u64);
    while i < to {
        let node = nodes[i];
        let idx = (base + node.off as i64) as usize;
        let v = map.cells[idx];
        sum += (v & !STOP) as u64;
        seen(idx);
        if RECORD {
            if i >> 6 != at {
                visited[at] |= word;
                (at, word) = (i >> 6, 0);
            }
            word |= 1 << (i & 63);
        }
        i = if v & STOP != 0 { node.skip as usize } else { i + 1 };
    }
    if RECORD && word != 0 {
        visited[at] |= word;
    }
    sum
}

/// The nodes `from..to` set in `visited`, taken out: their values on `map` summed, their bits
/// cleared.
fn take_out(nodes: &[LevelNode], map: &InfoMap, base: i64, from: usize, to: usize, visited: &mut [u64]) -> u64 {
    let mut sum = 0u64;
    if from >= to {
        return 0;
    }
    let first = from >> 6;
    for (at, word) in visited.iter_mut().enumerate().take(to.div_ceil(64)).skip(first) {
        // The bits of this word within from..to.
        let lo = if at == first { from & 63 } else { 0 };
        let hi = if at == (to - 1) >> 6 { ((to - 1) & 63) + 1 } else { 64 };
        let mask = (u64::MAX >> (64 - (hi - lo))) << lo;
        let mut bits = *word & mask;
        *word &= !mask;
        while bits != 0 {
            let i = (at << 6) + bits.trailing_zeros() as usize;
            sum += (map.cells[(base + nodes[i].off as i64) as usize] & !STOP) as u64;
            bits &= bits - 1;
        }
    }
    sum
}

/// A node of a level tree: its offset in the padded information map, and the end of its subtree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct LevelNode {
    off: i32,
    skip: u32,
}

/// The precomputed ray tree of a field of view on one grid.
#[derive(Clone, Debug)]
pub struct RayTree {
    geom: GridGeometry,
    /// Per node, in depth-first order: offset from the sensor cell, linear offset, end of subtree.
    d: Vec<[i16; 3]>,
    off: Vec<i64>,
    skip: Vec<u32>,
    /// The largest |offset| along each axis.
    reach: [i32; 3],
    /// The information map's margin in x and y (the range in cells).
    pad: usize,
    /// The tree for a sensor in cell layer `level.0` (the field of view's height, where every
    /// candidate's sensor is): only the nodes inside the grid's layers, each as its offset and the
    /// end of its subtree — 8 bytes a node, no check at all (x and y are the margin's business).
    level: (u32, Vec<LevelNode>),
    /// The level tree's node at each offset (dx, dy) within the reach and real layer z, at
    /// `(dx + rx) + (2 rx + 1) · ((dy + ry) + (2 ry + 1) · z)`; `u32::MAX` where there is none.
    level_at: Vec<u32>,
    /// Per node of the level tree, its offset from the sensor's cell (for [`RayTree::visit`]).
    level_d: Vec<[i16; 3]>,
}

impl RayTree {
    pub fn new(geom: &GridGeometry, fov: &FieldOfView) -> Result<Self, MapError> {
        fov.validate("sensor")?;
        let r = fov.range / geom.resolution;
        let ri = r.ceil() as i64;
        if ri > 4000 {
            return Err(MapError::Config {
                key: "sensor.range".into(),
                reason: "more than 4000 cells of range".into(),
            });
        }
        let side = (2 * ri + 1) as usize;
        let local = GridGeometry { origin: [0.0; 3], resolution: 1.0, dims: [side as u32; 3] };
        let id = |d: [i64; 3]| ((d[0] + ri) as usize) + side * ((d[1] + ri) as usize + side * (d[2] + ri) as usize);
        let (s0, s1) = (libm::sin(fov.tilt_min_deg.to_radians()), libm::sin(fov.tilt_max_deg.to_radians()));
        // parent[id] = id of the parent cell; usize::MAX for cells not in the tree.
        let mut parent = vec![usize::MAX; side * side * side];
        let root = id([0, 0, 0]);
        parent[root] = root;
        let mut order = Vec::new();
        let mut path = Vec::new();
        for dz in -ri..=ri {
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    let len2 = (dx * dx + dy * dy + dz * dz) as f64;
                    if len2 == 0.0 || len2 > r * r {
                        continue;
                    }
                    let sin_e = dz as f64 / len2.sqrt();
                    if sin_e < s0 - 1e-12 || sin_e > s1 + 1e-12 {
                        continue;
                    }
                    let c = |v: i64| (v + ri) as f64 + 0.5;
                    path.clear();
                    raycast::traverse(&local, [c(0); 3], [c(dx), c(dy), c(dz)], |x, y, z| {
                        path.push(x as usize + side * (y as usize + side * z as usize))
                    });
                    // Link the path into the tree (adding cells a parent needs even if they lie
                    // just outside the band).
                    for w in path.windows(2) {
                        if parent[w[1]] == usize::MAX {
                            parent[w[1]] = w[0];
                            order.push(w[1]);
                        }
                    }
                }
            }
        }
        // Children lists, then an iterative depth-first walk.
        let n = order.len() + 1;
        let mut index = vec![u32::MAX; side * side * side];
        index[root] = 0;
        let mut cells = vec![root];
        for &c in &order {
            index[c] = cells.len() as u32;
            cells.push(c);
        }
        let mut first_child = vec![u32::MAX; n];
        let mut next_sibling = vec![u32::MAX; n];
        for i in (1..n).rev() {
            let p = index[parent[cells[i]]] as usize;
            next_sibling[i] = first_child[p];
            first_child[p] = i as u32;
        }
        // Offsets in the padded grid of the information map (a margin of `ri` cells in x and y).
        let pad = ri as usize;
        let (nx, ny) = ((geom.dims[0] as usize + 2 * pad) as i64, (geom.dims[1] as usize + 2 * pad) as i64);
        let mut t = RayTree {
            pad,
            level: (0, Vec::new()),
            level_at: Vec::new(),
            level_d: Vec::new(),
            geom: *geom,

            d: Vec::with_capacity(n),
            off: Vec::with_capacity(n),
            skip: vec![0; n],
            reach: [0; 3],
        };
        let mut stack: Vec<(u32, bool)> = vec![(0, false)];
        let mut pos_of = vec![0u32; n];
        while let Some((i, done)) = stack.pop() {
            let i = i as usize;
            if done {
                t.skip[pos_of[i] as usize] = t.d.len() as u32;
                continue;
            }
            pos_of[i] = t.d.len() as u32;
            let c = cells[i];
            let d = [(c % side) as i64 - ri, ((c / side) % side) as i64 - ri, (c / (side * side)) as i64 - ri];
            t.d.push(d.map(|v| v as i16));
            t.off.push(d[0] + nx * (d[1] + ny * d[2]));
            stack.push((i as u32, true));
            // Push children in reverse so they are visited in list order.
            let mut kids = Vec::new();
            let mut ch = first_child[i];
            while ch != u32::MAX {
                kids.push(ch);
                ch = next_sibling[ch as usize];
            }
            for &k in kids.iter().rev() {
                stack.push((k, false));
            }
        }
        for d in &t.d {
            for (r, &v) in t.reach.iter_mut().zip(d) {
                *r = (*r).max((v as i32).abs());
            }
        }
        let cz = ((fov.height - geom.origin[2]) / geom.resolution).floor();
        if cz >= 0.0 && cz < geom.dims[2] as f64 {
            let (nodes, at, d) = t.level_tree(cz as i32);
            t.level = (cz as u32, nodes);
            t.level_at = at;
            t.level_d = d;
        }
        Ok(t)
    }

    /// The nodes inside the grid's layers for a sensor in layer `cz`, their subtrees remapped;
    /// each one's index at its offset (`level_at`); and each one's offset.
    fn level_tree(&self, cz: i32) -> (Vec<LevelNode>, Vec<u32>, Vec<[i16; 3]>) {
        let n = self.d.len();
        let nz = self.geom.dims[2] as i32;
        let mut kept = vec![false; n];
        let mut i = 0;
        while i < n {
            let z = cz + self.d[i][2] as i32;
            if z < 0 || z >= nz {
                // A ray that has left the grid's layers never comes back.
                i = self.skip[i] as usize;
            } else {
                kept[i] = true;
                i += 1;
            }
        }
        // New index of every old position (and of the end).
        let mut new_at = vec![0u32; n + 1];
        for i in 0..n {
            new_at[i + 1] = new_at[i] + kept[i] as u32;
        }
        let [rx, ry] = [self.reach[0] as usize, self.reach[1] as usize];
        let (wx, wy) = (2 * rx + 1, 2 * ry + 1);
        let mut at = vec![u32::MAX; wx * wy * nz as usize];
        for i in (0..n).filter(|&i| kept[i]) {
            let [dx, dy, dz] = self.d[i].map(|v| v as i32);
            let (x, y, z) = ((dx + rx as i32) as usize, (dy + ry as i32) as usize, (cz + dz) as usize);
            at[x + wx * (y + wy * z)] = new_at[i];
        }
        let nodes = (0..n)
            .filter(|&i| kept[i])
            .map(|i| LevelNode { off: self.off[i] as i32, skip: new_at[self.skip[i] as usize] })
            .collect();
        let d = (0..n).filter(|&i| kept[i]).map(|i| self.d[i]).collect();
        (nodes, at, d)
    }

    /// Nodes (cells of the field of view).
    pub fn len(&self) -> usize {
        self.d.len()
    }

    pub fn is_empty(&self) -> bool {
        self.d.is_empty()
    }

    /// The expected information (bits) of a sweep from `sensor` (world coordinates of the pan-tilt
    /// unit) on `map`. A sensor outside the grid sees nothing of it and gains 0.
    pub fn gain(&self, map: &InfoMap, sensor: [f64; 3]) -> Result<f64, MapError> {
        self.check(map)?;
        Ok(self.gain_unchecked(map, sensor))
    }

    /// Whether `map` was built by this tree's [`RayTree::info_map`] (its margin and size): the
    /// walk reads it without bounds checks that would otherwise be needed.
    pub fn check(&self, map: &InfoMap) -> Result<(), MapError> {
        let [nx, ny, nz] = self.geom.dims.map(|d| d as usize);
        let padded = [nx + 2 * self.pad, ny + 2 * self.pad];
        if map.pad != [self.pad, self.pad] || map.padded != padded {
            return Err(MapError::Config {
                key: "information map".into(),
                reason: format!(
                    "margin {:?} and size {:?}, this tree needs {:?} and {:?}",
                    map.pad, map.padded, [self.pad; 2], padded
                ),
            });
        }
        if map.cells.len() != padded[0] * padded[1] * nz {
            return Err(MapError::BufferSize { expected: padded[0] * padded[1] * nz, got: map.cells.len() });
        }
        Ok(())
    }

    /// The cells that differ between the information maps `a` and `b` (both built by this
    /// tree's [`RayTree::info_map`]), by tiles of columns; `None` if they are not of one grid.
    pub fn changes(&self, a: &InfoMap, b: &InfoMap) -> Option<Changes> {
        if a.pad != b.pad || a.padded != b.padded || a.cells.len() != b.cells.len() || self.check(a).is_err() {
            return None;
        }
        let [px, py] = a.padded;
        let tiles = [px.div_ceil(TILE), py.div_ceil(TILE)];
        let tile_of = |x: usize, y: usize| x / TILE + tiles[0] * (y / TILE);
        let mut cells = Vec::new();
        for (k, (&u, &v)) in a.cells.iter().zip(&b.cells).enumerate() {
            if u != v {
                let (x, y, z) = (k % px, (k / px) % py, k / (px * py));
                cells.push(Change { x: x as u32, y: y as u32, z: z as u32, old: u, new: v });
            }
        }
        // Gathered by tile (a counting sort, stable).
        let mut start = vec![0u32; tiles[0] * tiles[1] + 1];
        for c in &cells {
            start[tile_of(c.x as usize, c.y as usize) + 1] += 1;
        }
        for t in 1..start.len() {
            start[t] += start[t - 1];
        }
        let mut next = start.clone();
        let mut sorted = cells.clone();
        for c in cells {
            let t = tile_of(c.x as usize, c.y as usize);
            sorted[next[t] as usize] = c;
            next[t] += 1;
        }
        Some(Changes { tiles, start, cells: sorted })
    }

    /// The gain from `sensor` on `map` (checked), walked again, with the walk kept in `w` for
    /// [`RayTree::update_walk`].
    pub fn walk_kept(&self, map: &InfoMap, sensor: [f64; 3], w: &mut KeptWalk) -> f64 {
        w.cell = self.geom.cell_of(sensor);
        w.valid = false;
        let Some(c) = w.cell else {
            // Outside the grid: it sees nothing, whatever changes.
            w.sum = 0;
            w.valid = true;
            return 0.0;
        };
        if c[2] != self.level.0 || self.level.1.is_empty() {
            return self.gain_unchecked(map, sensor);
        }
        let nodes = &self.level.1;
        w.visited.clear();
        w.visited.resize(nodes.len().div_ceil(64), 0);
        let base = map.at(c[0] as usize, c[1] as usize, c[2] as usize) as i64;
        w.sum = walk_nodes::<true>(nodes, map, base, (0, nodes.len()), &mut w.visited, |_| {});
        w.valid = true;
        bits_of(w.sum)
    }

    /// The gain of the walk `w` (kept by [`RayTree::walk_kept`] on the map the `changes` start
    /// from) on `new`, the map they end at: the same bits as walking `new` again. Its sum is
    /// exact, so each changed cell it visited adds the difference of its values; where such a
    /// cell starts stopping rays, the part of the walk it now hides is taken out, and where it
    /// stops no longer, the part it uncovers is walked. `None` (and `w` unchanged) for a walk not
    /// kept for this sensor.
    pub fn update_walk(&self, new: &InfoMap, changes: &Changes, sensor: [f64; 3], w: &mut KeptWalk) -> Option<f64> {
        let c = self.geom.cell_of(sensor);
        if !w.valid || w.cell != c {
            return None;
        }
        let Some(c) = c else { return Some(0.0) };
        let [rx, ry] = [self.reach[0] as i64, self.reach[1] as i64];
        let (wx, wy) = (2 * rx + 1, 2 * ry + 1);
        let (cx, cy) = (c[0] as i64 + self.pad as i64, c[1] as i64 + self.pad as i64);
        let t = TILE as i64;
        let (tx0, tx1) = ((cx - rx).max(0) / t, ((cx + rx) / t).min(changes.tiles[0] as i64 - 1));
        let (ty0, ty1) = ((cy - ry).max(0) / t, ((cy + ry) / t).min(changes.tiles[1] as i64 - 1));
        // Each changed cell the walk visited adds the difference of its values; those that start
        // or stop blocking rays are kept, as (node, old, new).
        let mut flips = std::mem::take(&mut w.flips);
        flips.clear();
        let mut sum = w.sum;
        for ty in ty0..=ty1 {
            let row = ty * changes.tiles[0] as i64;
            let (a, b) = (changes.start[(row + tx0) as usize], changes.start[(row + tx1 + 1) as usize]);
            for ch in &changes.cells[a as usize..b as usize] {
                let (dx, dy) = (ch.x as i64 - cx, ch.y as i64 - cy);
                if dx.abs() > rx || dy.abs() > ry {
                    continue;
                }
                let node = self.level_at[((dx + rx) + wx * ((dy + ry) + wy * ch.z as i64)) as usize];
                if node != u32::MAX && (w.visited[node as usize >> 6] >> (node & 63)) & 1 == 1 {
                    sum = sum.wrapping_sub((ch.old & !STOP) as u64).wrapping_add((ch.new & !STOP) as u64);
                    if (ch.old ^ ch.new) & STOP != 0 {
                        flips.push((node, ch.old, ch.new));
                    }
                }
            }
        }
        // In the walk's order, the outermost first: a flip inside a part hidden or uncovered is
        // that part's. A hidden part's cells (seen before, now each at its new value in the sum)
        // are taken out at their new values; an uncovered part is walked on `new`.
        flips.sort_unstable_by_key(|h| h.0);
        let nodes = &self.level.1;
        let base = new.at(c[0] as usize, c[1] as usize, c[2] as usize) as i64;
        let mut until = 0usize;
        for &(j, o, n) in &flips {
            let j = j as usize;
            if j < until {
                continue;
            }
            let end = nodes[j].skip as usize;
            if o & STOP == 0 && n & STOP != 0 {
                sum = sum.wrapping_sub(take_out(nodes, new, base, j + 1, end, &mut w.visited));
            } else if o & STOP != 0 && n & STOP == 0 {
                sum = sum.wrapping_add(walk_nodes::<true>(nodes, new, base, (j + 1, end), &mut w.visited, |_| {}));
            }
            until = end;
        }
        w.flips = flips;
        w.sum = sum;
        Some(bits_of(sum))
    }

    /// [`RayTree::gain`] on a map already [`RayTree::check`]ed.
    pub(crate) fn gain_unchecked(&self, map: &InfoMap, sensor: [f64; 3]) -> f64 {
        self.walk_padded(map, sensor, false, |_| {})
    }

    /// The information map of `prob` (from `Map4D::predict` or `Map4D::observed`) for this tree,
    /// rays stopping at `p >= occupied_threshold`, reusing `out`'s buffer.
    pub fn info_map(&self, prob: &[f32], occupied_threshold: f64, out: &mut InfoMap) {
        self.info_map_weighted(prob, occupied_threshold, None, out)
    }

    /// [`RayTree::info_map`], each cell's information multiplied by its weight in `weights`
    /// (linear order, as `prob`; the chance that a sweep resolves the cell, for the observable
    /// gain: `explore::Visibility`). Which cells stop rays does not depend on the weights.
    pub fn info_map_weighted(&self, prob: &[f32], occupied_threshold: f64, weights: Option<&[f32]>, out: &mut InfoMap) {
        let [nx, ny, nz] = self.geom.dims.map(|d| d as usize);
        let (px, py) = (nx + 2 * self.pad, ny + 2 * self.pad);
        out.pad = [self.pad, self.pad];
        out.padded = [px, py];
        out.cells.clear();
        out.cells.resize(px * py * nz, STOP);
        let (thr, half, half_bits) = (occupied_threshold as f32, fixed(information(0.5)), information(0.5));
        for z in 0..nz {
            for y in 0..ny {
                let src = &prob[nx * (y + ny * z)..nx * (y + ny * z) + nx];
                let start = out.at(0, y, z);
                match weights {
                    None => {
                        for (o, &p) in out.cells[start..start + nx].iter_mut().zip(src) {
                            *o = cell_value(p, thr, half);
                        }
                    }
                    Some(w) => {
                        let w = &w[nx * (y + ny * z)..nx * (y + ny * z) + nx];
                        for ((o, &p), &w) in out.cells[start..start + nx].iter_mut().zip(src).zip(w) {
                            *o = weighted_value(p, thr, w, half_bits);
                        }
                    }
                }
            }
        }
    }

    /// Like `gain`, also calling `seen(linear index)` for every cell of the grid the sweep would
    /// see.
    pub fn visit(&self, map: &InfoMap, sensor: [f64; 3], mut seen: impl FnMut(usize)) -> f64 {
        self.visit_values(map, sensor, true, |i, _| seen(i))
    }

    /// Like [`RayTree::visit`], telling `seen(linear index, cell value in bits)`; with `all`
    /// false, only the cells of nonzero value.
    pub fn visit_values(&self, map: &InfoMap, sensor: [f64; 3], all: bool, mut seen: impl FnMut(usize, f64)) -> f64 {
        let [nx, ny, _] = self.geom.dims.map(|d| d as usize);
        if let Some(c) = self.geom.cell_of(sensor) {
            if c[2] == self.level.0 && !self.level.1.is_empty() && self.check(map).is_ok() {
                // The level tree: each node's offset gives its cell without a division.
                let nodes = &self.level.1;
                let base = map.at(c[0] as usize, c[1] as usize, c[2] as usize) as i64;
                let (cx, cy, cz) = (c[0] as i64, c[1] as i64, c[2] as i64);
                let (mut sum, mut i) = (0u64, 0usize);
                while i < nodes.len() {
                    let node = nodes[i];
                    let v = map.cells[(base + node.off as i64) as usize];
                    let value = v & !STOP;
                    sum += value as u64;
                    if all || value != 0 {
                        let [dx, dy, dz] = self.level_d[i].map(|d| d as i64);
                        let (x, y) = (cx + dx, cy + dy);
                        if x >= 0 && y >= 0 && (x as usize) < nx && (y as usize) < ny {
                            seen(x as usize + nx * (y as usize + ny * (cz + dz) as usize), value as f64 / SCALE);
                        }
                    }
                    i = if v & STOP != 0 { node.skip as usize } else { i + 1 };
                }
                return bits_of(sum);
            }
        }
        let [px, py] = map.padded;
        let pad = self.pad;
        self.walk_padded(map, sensor, false, |idx| {
            let (x, y, z) = (idx % px, (idx / px) % py, idx / (px * py));
            let value = map.cells[idx] & !STOP;
            if (pad..pad + nx).contains(&x) && (pad..pad + ny).contains(&y) && (all || value != 0) {
                seen((x - pad) + nx * ((y - pad) + ny * z), value as f64 / SCALE);
            }
        })
    }

    /// The walk from the sensor's cell, reporting padded indices; `generic` forces the walk that
    /// checks layers (for any sensor height) even where the level tree applies.
    fn walk_padded(&self, map: &InfoMap, sensor: [f64; 3], generic: bool, mut seen: impl FnMut(usize)) -> f64 {
        let Some(c) = self.geom.cell_of(sensor) else {
            return 0.0;
        };
        let nz = self.geom.dims[2];
        let base = map.at(c[0] as usize, c[1] as usize, c[2] as usize) as i64;
        if !generic && c[2] == self.level.0 && !self.level.1.is_empty() {
            let nodes = &self.level.1;
            return bits_of(walk_nodes::<false>(nodes, map, base, (0, nodes.len()), &mut [], seen));
        }
        // Another height: check the layers as we go.
        let cz = c[2] as i32;
        let (mut sum, mut i, n) = (0u64, 0usize, self.d.len());
        while i < n {
            if ((cz + self.d[i][2] as i32) as u32) >= nz {
                i = self.skip[i] as usize;
                continue;
            }
            let idx = (base + self.off[i]) as usize;
            let v = map.cells[idx];
            sum += (v & !STOP) as u64;
            seen(idx);
            i = if v & STOP != 0 { self.skip[i] as usize } else { i + 1 };
        }
        bits_of(sum)
    }
}

/// The straightforward gain, for comparison: cast every ray of `dirs` with the DDA, compute
/// I(p) of each cell the first time any ray sees it, stop each ray at the first occupied cell.
pub fn gain_naive(
    geom: &GridGeometry,
    prob: &[f32],
    fov: &FieldOfView,
    dirs: &[[f64; 3]],
    sensor: [f64; 3],
    stamp: &mut Vec<u32>,
    epoch: u32,
) -> f64 {
    stamp.resize(geom.len(), 0);
    let mut sum = 0.0;
    let thr = fov.occupied_threshold as f32;
    for d in dirs {
        let to = [0, 1, 2].map(|i| sensor[i] + d[i] * fov.range);
        let mut stopped = false;
        raycast::traverse(geom, sensor, to, |x, y, z| {
            if stopped {
                return;
            }
            let i = geom.index(x, y, z);
            if stamp[i] != epoch {
                stamp[i] = epoch;
                sum += information(prob[i] as f64);
            }
            if prob[i] >= thr {
                stopped = true;
            }
        });
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sq(x: f64) -> f64 {
        x * x
    }

    fn geom() -> GridGeometry {
        GridGeometry::new([0.0; 3], 0.1, [100, 100, 40]).unwrap()
    }

    #[test]
    fn tree_covers_the_field_of_view_once() {
        let fov = FieldOfView { range: 1.0, ..FieldOfView::band_90() };
        let t = RayTree::new(&geom(), &fov).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for d in &t.d {
            assert!(seen.insert(*d), "cell {d:?} twice");
            let len = (sq(d[0] as f64) + sq(d[1] as f64) + sq(d[2] as f64)).sqrt();
            assert!(len <= 10.0 + 1e-9);
        }
        // Every cell in the band within range is there.
        for dz in -10i16..=10 {
            for dy in -10i16..=10 {
                for dx in -10i16..=10 {
                    let l2 = sq(dx as f64) + sq(dy as f64) + sq(dz as f64);
                    let h = (sq(dx as f64) + sq(dy as f64)).sqrt();
                    if l2 <= 100.0 && (dz as f64).abs() <= h {
                        assert!(seen.contains(&[dx, dy, dz]), "{dx} {dy} {dz} missing");
                    }
                }
            }
        }
        // Subtree ends are consistent with depth-first order.
        assert_eq!(t.skip[0] as usize, t.len());
        for i in 0..t.len() {
            assert!(t.skip[i] as usize > i && t.skip[i] as usize <= t.len());
        }
    }

    #[test]
    fn a_kept_walk_brought_up_to_date_is_the_same_bits_as_a_new_walk() {
        let g = geom();
        let t = RayTree::new(&g, &FieldOfView { range: 2.0, ..FieldOfView::band_90() }).unwrap();
        let mut seed = 5u64;
        let mut rand = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 33) as usize
        };
        let levels = [0.05, 0.3, 0.5, 0.6, 0.75, 0.95];
        let mut prob: Vec<f32> = (0..g.len()).map(|_| levels[rand() % levels.len()]).collect();
        // Sensors over the whole grid, in the level layer, and one outside it.
        let mut sensors: Vec<[f64; 3]> =
            (0..20).flat_map(|y| (0..20).map(move |x| [0.25 + 0.5 * x as f64, 0.25 + 0.5 * y as f64, 1.75])).collect();
        sensors.push([-1.0, 5.0, 1.75]);
        let mut map = InfoMap::default();
        t.info_map(&prob, 0.7, &mut map);
        let mut kept = vec![KeptWalk::default(); sensors.len()];
        for (s, k) in sensors.iter().zip(&mut kept) {
            assert_eq!(t.walk_kept(&map, *s, k).to_bits(), t.gain(&map, *s).unwrap().to_bits());
        }
        let (mut moved, mut reshaped) = (0, 0);
        for round in 0..6 {
            // Cells change: most keep whether they stop rays (0.3 ↔ 0.6, 0.75 ↔ 0.95), some
            // (fewer each round) start or stop blocking.
            let mut next = prob.clone();
            for _ in 0..4000 {
                let i = rand() % g.len();
                next[i] = match next[i] {
                    p if p < 0.7 => [0.3, 0.6, 0.5][rand() % 3],
                    _ => [0.75, 0.95][rand() % 2],
                };
            }
            for _ in 0..100 * (6 - round) {
                let i = rand() % g.len();
                next[i] = if next[i] >= 0.7 { 0.3 } else { 0.95 };
            }
            let mut new = InfoMap::default();
            t.info_map(&next, 0.7, &mut new);
            let changes = t.changes(&map, &new).unwrap();
            assert!(!changes.is_empty());
            for (s, k) in sensors.iter().zip(&mut kept) {
                let fresh = t.gain(&new, *s).unwrap();
                let before = t.gain(&map, *s).unwrap();
                let got = t.update_walk(&new, &changes, *s, k).expect("a kept walk");
                assert_eq!(got.to_bits(), fresh.to_bits(), "round {round}, sensor {s:?}");
                moved += (fresh != before) as u32;
                // Whether the cells seen changed (a cell started or stopped hiding others).
                let (mut a, mut b) = (Vec::new(), Vec::new());
                t.visit(&map, *s, |i| a.push(i));
                t.visit(&new, *s, |i| b.push(i));
                reshaped += (a != b) as u32;
            }
            (prob, map) = (next, new);
        }
        // Both paths were taken: gains moved by the values of their cells, and walks whose cells
        // seen changed (parts hidden and uncovered).
        assert!(moved > 500 && reshaped > 100, "{moved} moved, {reshaped} reshaped");
        // A walk not kept, or kept for another sensor, is walked again.
        let changes = t.changes(&map, &map).unwrap();
        assert!(t.update_walk(&map, &changes, sensors[0], &mut KeptWalk::default()).is_none());
        assert!(t.update_walk(&map, &changes, sensors[1], &mut kept[0]).is_none());
        // Maps of another grid have no changes to give.
        assert!(t.changes(&map, &InfoMap::default()).is_none());
        let _ = prob;
    }

    #[test]
    fn take_out_sums_and_clears_exactly_the_bits_of_its_range() {
        // 300 nodes, each its own cell of value i + 1; every third one visited.
        let nodes: Vec<LevelNode> = (0..300).map(|i| LevelNode { off: i, skip: i as u32 + 1 }).collect();
        let map = InfoMap { cells: (1..=300).collect(), pad: [0, 0], padded: [300, 1] };
        let all: Vec<u64> =
            (0..5).map(|w| (0..64).filter(|b| (w * 64 + b) % 3 == 0).fold(0u64, |m, b| m | 1 << b)).collect();
        for (from, to) in [(0, 300), (5, 5), (63, 64), (64, 128), (10, 200), (127, 129), (299, 300), (1, 2)] {
            let mut v = all.clone();
            let got = take_out(&nodes, &map, 0, from, to, &mut v);
            let want: u64 = (from..to).filter(|i| i % 3 == 0).map(|i| i as u64 + 1).sum();
            assert_eq!(got, want, "{from}..{to}");
            for i in 0..320 {
                let bit = (v[i >> 6] >> (i & 63)) & 1 == 1;
                assert_eq!(bit, i % 3 == 0 && !(from..to).contains(&i) && i < 320, "{from}..{to}: bit {i}");
            }
        }
    }

    #[test]
    fn the_level_walk_agrees_with_the_checked_one() {
        let g = geom();
        let t = RayTree::new(&g, &FieldOfView { range: 2.0, ..FieldOfView::band_90() }).unwrap();
        let mut seed = 11u64;
        let prob: Vec<f32> = (0..g.len())
            .map(|_| {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                [0.05, 0.3, 0.5, 0.75, 0.95][(seed >> 33) as usize % 5]
            })
            .collect();
        let mut m = InfoMap::default();
        t.info_map(&prob, 0.7, &mut m);
        // In the middle, and near the grid's edge (where the margin stops the rays).
        for sensor in [[5.05, 5.05, 1.75], [0.35, 9.65, 1.75]] {
            let c = g.cell_of(sensor).unwrap();
            assert_eq!(t.level.0, c[2], "the level tree is for the sensor's layer");
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let level = t.walk_padded(&m, sensor, false, |i| a.push(i));
            let generic = t.walk_padded(&m, sensor, true, |i| b.push(i));
            assert_eq!(a, b);
            assert_eq!(level, generic);
            assert!(!a.is_empty());
            // `visit` reports real cells only, each once, all within range: those of the checked
            // walk inside the grid, in its order (the level path finds them from its offsets).
            let mut cells = Vec::new();
            t.visit(&m, sensor, |i| cells.push(i));
            let [nx, ny, _] = g.dims.map(|d| d as usize);
            let [px, py] = m.padded;
            let real: Vec<usize> = b
                .iter()
                .map(|&idx| (idx % px, (idx / px) % py, idx / (px * py)))
                .filter(|&(x, y, _)| (t.pad..t.pad + nx).contains(&x) && (t.pad..t.pad + ny).contains(&y))
                .map(|(x, y, z)| (x - t.pad) + nx * ((y - t.pad) + ny * z))
                .collect();
            assert_eq!(cells, real);
            let mut valued = Vec::new();
            t.visit_values(&m, sensor, false, |i, v| valued.push((i, v)));
            assert!(valued.iter().all(|&(i, v)| v > 0.0 && v == m.value(g.coords(i)).0));
            assert_eq!(valued.len(), real.iter().filter(|&&i| m.value(g.coords(i)).0 > 0.0).count());
            let unique: std::collections::BTreeSet<usize> = cells.iter().copied().collect();
            assert_eq!(unique.len(), cells.len());
            for &i in &cells {
                let q = g.center(g.coords(i));
                let d = (sq(q[0] - sensor[0]) + sq(q[1] - sensor[1]) + sq(q[2] - 1.75)).sqrt();
                assert!(d <= 2.0 + 0.15, "{d}");
            }
        }
    }

    #[test]
    fn unknown_map_gains_the_information_of_every_visible_cell_and_walls_block() {
        let g = geom();
        let fov = FieldOfView { range: 2.0, ..FieldOfView::band_90() };
        let t = RayTree::new(&g, &fov).unwrap();
        let mut prob = vec![0.5f32; g.len()];
        let sensor = [5.05, 5.05, 2.05];
        let mut m = InfoMap::default();
        t.info_map(&prob, 0.7, &mut m);
        let open = t.gain(&m, sensor).unwrap();
        let per_cell = information(0.5);
        assert!((open - per_cell * t.len() as f64).abs() < 1e-6 * open);
        // A certain wall 0.5 m away on +x hides what is behind it.
        for z in 0..40 {
            for y in 0..100 {
                prob[g.index(55, y, z)] = 0.95;
            }
        }
        t.info_map(&prob, 0.7, &mut m);
        let walled = t.gain(&m, sensor).unwrap();
        assert!(walled < open * 0.75, "{walled} vs {open}");
        // And the naive caster agrees on what the wall hides (to within its sampling).
        // The naive caster counts every cell its rays touch, a slightly larger set than the
        // cells whose centres lie in the field of view; the share the wall hides must agree.
        let dirs = fov.directions(360, 91);
        let mut stamp = Vec::new();
        let naive_open = gain_naive(&g, &vec![0.5f32; g.len()], &fov, &dirs, sensor, &mut stamp, 1);
        let naive = gain_naive(&g, &prob, &fov, &dirs, sensor, &mut stamp, 2);
        let (rn, rt) = (naive / naive_open, walled / open);
        assert!((rn - rt).abs() < 0.02, "hidden share: naive {rn} tree {rt}");
        // A sensor outside the grid gains nothing.
        assert_eq!(t.gain(&m, [-1.0, 0.0, 0.0]).unwrap(), 0.0);
        // A map this tree did not build is refused, not read out of bounds.
        let e = t.gain(&InfoMap::default(), sensor).unwrap_err().to_string();
        assert!(e.contains("information map"), "{e}");
    }
}
