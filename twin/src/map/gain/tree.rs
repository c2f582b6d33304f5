//! The ray tree of a field of view on one grid, its level tree (a sensor at the field of view's
//! height), and the walks that sum a sweep's gain on an [`InfoMap`].

use super::fov::FieldOfView;
use super::info::{bits_of, cell_value, fixed, next_made, weighted_value, InfoMap, SCALE, STOP};
use super::kept::{push_row_changes, Change, Changes, TILE};
use crate::map::fremen::information;
use crate::map::geometry::GridGeometry;
use crate::map::{raycast, MapError};

/// The level walk of the nodes `from..to` (the whole tree, or a node's subtree) on `map` from
/// the sensor cell at `base`, a ray stopping at a cell that stops rays (the margin's included):
/// the fixed-point sum; `seen` is told each visited cell's padded index, and with `RECORD` the
/// visited nodes' bits are set in `visited` (a register word at a time: the walk only moves
/// forward).
#[inline(always)]
pub(super) fn walk_nodes<const RECORD: bool>(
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

/// A node of a level tree: its offset in the padded information map, and the end of its subtree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct LevelNode {
    pub(super) off: i32,
    pub(super) skip: u32,
}

/// The precomputed ray tree of a field of view on one grid.
#[derive(Clone, Debug)]
pub struct RayTree {
    pub(super) geom: GridGeometry,
    /// Per node, in depth-first order: offset from the sensor cell, linear offset, end of subtree.
    pub(super) d: Vec<[i16; 3]>,
    pub(super) off: Vec<i64>,
    pub(super) skip: Vec<u32>,
    /// The largest |offset| along each axis.
    pub(super) reach: [i32; 3],
    /// The information map's margin in x and y (the range in cells).
    pub(super) pad: usize,
    /// The tree for a sensor in cell layer `level.0` (the field of view's height, where every
    /// candidate's sensor is): only the nodes inside the grid's layers, each as its offset and the
    /// end of its subtree — 8 bytes a node, no check at all (x and y are the margin's business).
    pub(super) level: (u32, Vec<LevelNode>),
    /// The level tree's node at each offset (dx, dy) within the reach and real layer z, at
    /// `(dx + rx) + (2 rx + 1) · ((dy + ry) + (2 ry + 1) · z)`; `u32::MAX` where there is none.
    pub(super) level_at: Vec<u32>,
    /// Per node of the level tree, its offset from the sensor's cell (for [`RayTree::visit`]).
    pub(super) level_d: Vec<[i16; 3]>,
}

impl RayTree {
    #[expect(
        clippy::too_many_lines,
        reason = "the tree's construction in one pass (rays, parents, depth-first order, subtree ends), whose invariants hold only together"
    )]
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
                        path.push(x as usize + side * (y as usize + side * z as usize));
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
    pub(super) fn level_tree(&self, cz: i32) -> (Vec<LevelNode>, Vec<u32>, Vec<[i16; 3]>) {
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

    /// [`RayTree::gain`] on a map already [`RayTree::check`]ed.
    pub(crate) fn gain_unchecked(&self, map: &InfoMap, sensor: [f64; 3]) -> f64 {
        self.walk_padded(map, sensor, false, |_| {})
    }

    /// The information map of `prob` (from `Map4D::predict` or `Map4D::observed`) for this tree,
    /// rays stopping at `p >= occupied_threshold`, reusing `out`'s buffer.
    pub fn info_map(&self, prob: &[f32], occupied_threshold: f64, out: &mut InfoMap) {
        self.info_map_weighted(prob, occupied_threshold, None, out);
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
        out.made = next_made();
        out.from.0.clear();
        if weights.is_none() {
            out.from = (prob.to_vec(), occupied_threshold.to_bits());
        }
        let mut row = vec![0u32; nx];
        for z in 0..nz {
            for y in 0..ny {
                self.info_row(prob, occupied_threshold, weights, (y, z), &mut row);
                let start = out.at(0, y, z);
                out.cells[start..start + nx].copy_from_slice(&row);
            }
        }
    }

    /// Real row (`y`, `z`) of [`RayTree::info_map_weighted`]'s map, into `row`.
    #[inline]
    fn info_row(
        &self,
        prob: &[f32],
        occupied_threshold: f64,
        weights: Option<&[f32]>,
        (y, z): (usize, usize),
        row: &mut [u32],
    ) {
        let [nx, ny, _] = self.geom.dims.map(|d| d as usize);
        let (thr, half, half_bits) = (occupied_threshold as f32, fixed(information(0.5)), information(0.5));
        let at = nx * (y + ny * z);
        let src = &prob[at..at + nx];
        match weights {
            None => {
                for (o, &p) in row.iter_mut().zip(src) {
                    *o = cell_value(p, thr, half);
                }
            }
            Some(w) => {
                for ((o, &p), &w) in row.iter_mut().zip(src).zip(&w[at..at + nx]) {
                    *o = weighted_value(p, thr, w, half_bits);
                }
            }
        }
    }

    /// [`RayTree::info_map_weighted`] into `out` in place, with the cells that changed: when
    /// `out` is a map of this tree's grid, the same changes as [`RayTree::changes`] from `out`
    /// before to `out` after (and `None` otherwise). One pass, without a second map to compare.
    pub fn info_map_update(
        &self,
        prob: &[f32],
        occupied_threshold: f64,
        weights: Option<&[f32]>,
        out: &mut InfoMap,
    ) -> Option<Changes> {
        if self.check(out).is_err() {
            self.info_map_weighted(prob, occupied_threshold, weights, out);
            return None;
        }
        let [nx, ny, nz] = self.geom.dims.map(|d| d as usize);
        let [px, py] = out.padded;
        out.made = next_made();
        let mut row = vec![0u32; nx];
        let mut cells = Vec::new();
        // Without weights, a row whose probabilities equal those it was made from has the same
        // values (equal probabilities, ±0 included, give equal values).
        let known = weights.is_none() && out.from.0.len() == prob.len() && out.from.1 == occupied_threshold.to_bits();
        if !known {
            out.from.0.clear();
        }
        let (thr, half) = (occupied_threshold as f32, fixed(information(0.5)));
        // Real rows only (the margin never changes), in linear order, as `changes` finds them.
        for z in 0..nz {
            for y in 0..ny {
                if known {
                    let at = nx * (y + ny * z);
                    let (start, pad) = (out.at(0, y, z), self.pad as u32);
                    let (was, now) = (&mut out.from.0[at..at + nx], &prob[at..at + nx]);
                    if *was == *now {
                        continue;
                    }
                    // Only the cells whose probability changed can change value (a value is a
                    // function of the probability alone), in the row's order.
                    for (x, (&w, &p)) in was.iter().zip(now).enumerate() {
                        if w == p {
                            continue;
                        }
                        let (old, new) = (out.cells[start + x], cell_value(p, thr, half));
                        if old != new {
                            out.cells[start + x] = new;
                            cells.push(Change { x: pad + x as u32, y: (y + self.pad) as u32, z: z as u32, old, new });
                        }
                    }
                    was.copy_from_slice(now);
                    continue;
                }
                self.info_row(prob, occupied_threshold, weights, (y, z), &mut row);
                let start = out.at(0, y, z);
                let old = &mut out.cells[start..start + nx];
                if *old == *row {
                    continue;
                }
                push_row_changes(&mut cells, (self.pad as u32, (y + self.pad) as u32, z as u32), old, &row);
                old.copy_from_slice(&row);
            }
        }
        if weights.is_none() && !known {
            out.from = (prob.to_vec(), occupied_threshold.to_bits());
        }
        Some(self.keyed(Changes::gathered([px.div_ceil(TILE), py.div_ceil(TILE)], cells)))
    }

    /// Like `gain`, also calling `seen(linear index)` for every cell of the grid the sweep would
    /// see.
    pub fn visit(&self, map: &InfoMap, sensor: [f64; 3], mut seen: impl FnMut(usize)) -> f64 {
        self.visit_values(map, sensor, true, |i, _| seen(i))
    }

    /// Like [`RayTree::visit`], telling `seen(linear index, cell value in bits)`; with `all`
    /// false, only the cells of nonzero value.
    pub fn visit_values(&self, map: &InfoMap, sensor: [f64; 3], all: bool, mut seen: impl FnMut(usize, f64)) -> f64 {
        self.visit_values_at(map, sensor, all, |i, _, v| seen(i, v))
    }

    /// Like [`RayTree::visit_values`], telling also each cell's coordinates:
    /// `seen(linear index, cell, value in bits)`.
    pub fn visit_values_at(
        &self,
        map: &InfoMap,
        sensor: [f64; 3],
        all: bool,
        mut seen: impl FnMut(usize, [u32; 3], f64),
    ) -> f64 {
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
                            let z = (cz + dz) as usize;
                            seen(
                                x as usize + nx * (y as usize + ny * z),
                                [x as u32, y as u32, z as u32],
                                value as f64 / SCALE,
                            );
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
                let (x, y) = (x - pad, y - pad);
                seen(x + nx * (y + ny * z), [x as u32, y as u32, z as u32], value as f64 / SCALE);
            }
        })
    }

    /// The walk from the sensor's cell, reporting padded indices; `generic` forces the walk that
    /// checks layers (for any sensor height) even where the level tree applies.
    pub(super) fn walk_padded(
        &self,
        map: &InfoMap,
        sensor: [f64; 3],
        generic: bool,
        mut seen: impl FnMut(usize),
    ) -> f64 {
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
