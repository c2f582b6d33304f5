//! Kept walks: a candidate's walk kept ([`KeptWalk`]) and brought up to date from the cells that
//! changed since ([`Changes`]), the same bits as a new walk; the cells that changed in recent
//! plans given slots ([`Slots`]), so that a walk reads whether it visits a changed cell from a
//! bit of its own a slot ([`RayTree::update_walk_slotted`]).

use super::info::{bits_of, InfoMap, STOP};
use super::tree::{walk_nodes, LevelNode, RayTree};

/// Tiles of columns the changes are gathered by.
pub(super) const TILE: usize = 8;

/// The cells that changed between two information maps ([`RayTree::changes`], or a map and
/// itself brought up to date: [`RayTree::info_map_update`]), gathered by tiles of 8 × 8 columns
/// of the padded grid.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Changes {
    /// Tiles in x and y.
    pub(super) tiles: [usize; 2],
    /// Per tile (x fastest), where its changes start in `cells`; and the end.
    pub(super) start: Vec<u32>,
    pub(super) cells: Vec<Change>,
    /// Per cell of `cells`, its place in the tree's offset table (`x + wx · (y + wy · z)`, with
    /// `wx`, `wy` the widths of `RayTree::level_at`: a kept walk adds its own offset), and the
    /// top bit set where it starts or stops blocking rays; with its value's difference, new minus
    /// old. Empty where a place does not fit in 31 bits (a walk then checks every cell).
    pub(super) keys: Vec<u32>,
    pub(super) deltas: Vec<i32>,
}

/// The bit of a change's key that marks a cell starting or stopping blocking rays.
const FLIP: u32 = 1 << 31;

impl Changes {
    /// Whether no cell changed.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

/// A changed cell: its place in the padded grid, its value before and after.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Change {
    pub(super) x: u32,
    pub(super) y: u32,
    pub(super) z: u32,
    pub(super) old: u32,
    pub(super) new: u32,
}

/// A walk kept for [`RayTree::update_walk`]: the sensor's cell, the fixed-point sum, and which
/// nodes of the level tree it visited (a bit each).
#[derive(Clone, Debug, Default)]
pub struct KeptWalk {
    pub(super) cell: Option<[u32; 3]>,
    pub(super) sum: u64,
    pub(super) visited: Vec<u64>,
    /// The update's working list (kept for its allocation).
    pub(super) flips: Vec<(u32, u32, u32)>,
    /// Whether the walk was kept (a level walk, or a sensor outside the grid).
    pub(super) valid: bool,
    /// Per slot of [`Slots`] (of its start `slots_start`), whether the walk visits the slot's
    /// cell (a bit a slot); only the first `slots_known` are up to date.
    pub(super) slot_bits: Vec<u64>,
    pub(super) slots_known: usize,
    pub(super) slots_start: u64,
}

/// A cell of [`Slots::of_cell`] that has not changed since the slots started, and one that
/// changed once: a cell gets a slot when it changes a second time (most cells a plan changes
/// early in a run change once, as they are first seen).
const NO_SLOT: u32 = u32::MAX;
const ONCE: u32 = u32::MAX - 1;
/// A change of [`Slots::now`] without a slot (its cell's first change): looked up.
const UNSLOTTED: u32 = !FLIP;

/// Slots for the cells that changed in the plans since the last start ([`Slots::assign`]): a
/// planner's, kept from plan to plan beside its walks. The cells a robot's belief changes from
/// slot to slot are mostly the same (the periodic ones), so a walk keeps a bit a slot (whether
/// it visits the slot's cell) and reads a change's bit from its own small array where it would
/// look up the change's node in the tree and then its bit. Past `limit` slots, the next plan
/// starts again from none. Never a result: a walk's bits mirror its visited nodes exactly.
#[derive(Clone, Debug)]
pub struct Slots {
    /// Starts so far (a walk's bits of an earlier start are stale).
    start: u64,
    /// Per cell of the padded information map, its slot ([`NO_SLOT`]: none).
    of_cell: Vec<u32>,
    /// Per slot, its cell: place in the padded map, and padded x, y, z.
    cells: Vec<(u32, [u32; 3])>,
    /// The places of the cells that changed once.
    once: Vec<u32>,
    /// Per change of the last [`Slots::assign`], its slot ([`UNSLOTTED`]: none), with [`FLIP`]
    /// where the change starts or stops blocking rays; empty when those changes had no keys.
    now: Vec<u32>,
    /// The number of slots past which the next plan starts again, and the most changes a plan
    /// gives slots to.
    limit: usize,
    most: usize,
}

impl Default for Slots {
    fn default() -> Self {
        Slots::with_limit(1 << 16)
    }
}

impl Slots {
    /// Slots starting again past `limit` of them (or past four times as many cells changed
    /// once), given to the changes of plans of at most that many.
    pub fn with_limit(limit: usize) -> Self {
        Slots::with_limits(limit, limit)
    }

    /// Slots starting again past `limit` of them, given to the changes of plans of at most
    /// `most` (a plan of more changes looks each of them up).
    pub fn with_limits(limit: usize, most: usize) -> Self {
        let limit = limit.clamp(1, UNSLOTTED as usize - 1);
        Slots { start: 1, of_cell: Vec::new(), cells: Vec::new(), once: Vec::new(), now: Vec::new(), limit, most }
    }

    /// Slots in use.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// How many times they started again from none (the first start included).
    pub fn starts(&self) -> u64 {
        self.start
    }

    /// Gives every cell of `changes` (between two maps like `map`) that changed before its slot,
    /// new ones after the others, starting again from none first if they would go past the
    /// limit; a cell's first change is marked, without a slot. More changes
    /// than a plan gives slots to (a map seen anew, early in a run) get none: the walks look each
    /// of them up, as without slots (a walk's bits, made for every slot it does not know, would
    /// cost more than the lookups they save).
    pub fn assign(&mut self, map: &InfoMap, changes: &Changes) {
        self.now.clear();
        if changes.keys.len() != changes.cells.len() || changes.cells.len() > self.most {
            return;
        }
        let [px, py] = map.padded;
        let place = |c: &Change| c.x as usize + px * (c.y as usize + py * c.z as usize);
        if self.of_cell.len() != map.cells.len() {
            self.of_cell = vec![NO_SLOT; map.cells.len()];
            self.cells.clear();
            self.once.clear();
            self.start += 1;
        }
        let of = |s: u32| changes.cells.iter().filter(|c| self.of_cell.get(place(c)).is_some_and(|&o| o == s)).count();
        let (new, first) = (of(ONCE), of(NO_SLOT));
        if self.cells.len() + new > self.limit || self.once.len() + first > 4 * self.limit {
            for p in self.cells.iter().map(|c| c.0).chain(self.once.iter().copied()) {
                self.of_cell[p as usize] = NO_SLOT;
            }
            self.cells.clear();
            self.once.clear();
            self.start += 1;
        }
        for (c, &k) in changes.cells.iter().zip(&changes.keys) {
            let p = place(c);
            let Some(&s) = self.of_cell.get(p) else {
                // Not a cell of this map: no slot, the walks look each change up.
                self.now.clear();
                return;
            };
            let s = match s {
                NO_SLOT => {
                    self.of_cell[p] = ONCE;
                    self.once.push(p as u32);
                    UNSLOTTED
                }
                ONCE => {
                    let s = self.cells.len() as u32;
                    self.of_cell[p] = s;
                    self.cells.push((p as u32, [c.x, c.y, c.z]));
                    s
                }
                s => s,
            };
            self.now.push(s | (k & FLIP));
        }
    }
}

/// The cells of a row that differ between `old` and `new` (the row's first cell at `x0`, `y`,
/// `z` of the padded grid), pushed onto `cells` in order.
pub(super) fn push_row_changes(cells: &mut Vec<Change>, (x0, y, z): (u32, u32, u32), old: &[u32], new: &[u32]) {
    for (x, (&u, &v)) in (x0..).zip(old.iter().zip(new)) {
        if u != v {
            cells.push(Change { x, y, z, old: u, new: v });
        }
    }
}

/// The nodes `from..to` set in `visited`, taken out: their values on `map` summed, their bits
/// cleared.
#[cfg(test)]
pub(super) fn take_out(
    nodes: &[LevelNode],
    map: &InfoMap,
    base: i64,
    from: usize,
    to: usize,
    visited: &mut [u64],
) -> u64 {
    take_out_telling(nodes, map, base, (from, to), visited, |_| {})
}

/// [`take_out`], calling `cleared(place)` with the place in `map` of every node taken out.
pub(super) fn take_out_telling(
    nodes: &[LevelNode],
    map: &InfoMap,
    base: i64,
    (from, to): (usize, usize),
    visited: &mut [u64],
    mut cleared: impl FnMut(usize),
) -> u64 {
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
            let place = (base + nodes[i].off as i64) as usize;
            sum += (map.cells[place] & !STOP) as u64;
            cleared(place);
            bits &= bits - 1;
        }
    }
    sum
}

impl RayTree {
    /// The cells that differ between the information maps `a` and `b` (both built by this
    /// tree's [`RayTree::info_map`]), by tiles of columns; `None` if they are not of one grid.
    pub fn changes(&self, a: &InfoMap, b: &InfoMap) -> Option<Changes> {
        if a.pad != b.pad || a.padded != b.padded || a.cells.len() != b.cells.len() || self.check(a).is_err() {
            return None;
        }
        let [px, py] = a.padded;
        let tiles = [px.div_ceil(TILE), py.div_ceil(TILE)];
        let mut cells = Vec::new();
        // Row by row (a row alike in both is one comparison of memory), in linear order.
        for (r, (ra, rb)) in a.cells.chunks(px).zip(b.cells.chunks(px)).enumerate() {
            if ra == rb {
                continue;
            }
            push_row_changes(&mut cells, (0, (r % py) as u32, (r / py) as u32), ra, rb);
        }
        Some(self.keyed(Changes::gathered(tiles, cells)))
    }

    /// `changes` with its keys and differences (see [`Changes::keys`]).
    pub(super) fn keyed(&self, mut changes: Changes) -> Changes {
        let [rx, ry] = [self.reach[0] as u64, self.reach[1] as u64];
        let (wx, wy) = (2 * rx + 1, 2 * ry + 1);
        let key = |c: &Change| c.x as u64 + wx * (c.y as u64 + wy * c.z as u64);
        if changes.cells.iter().map(key).max().unwrap_or(0) >= FLIP as u64 {
            return changes;
        }
        changes.keys =
            changes.cells.iter().map(|c| key(c) as u32 | if (c.old ^ c.new) & STOP != 0 { FLIP } else { 0 }).collect();
        // Both values are below 2^31: the difference fits.
        changes.deltas = changes.cells.iter().map(|c| (c.new & !STOP) as i32 - (c.old & !STOP) as i32).collect();
        changes
    }
}

impl Changes {
    /// The changed `cells` (in linear order) gathered by tiles of columns, `tiles` in x and y.
    pub(super) fn gathered(tiles: [usize; 2], cells: Vec<Change>) -> Changes {
        let tile_of = |x: usize, y: usize| x / TILE + tiles[0] * (y / TILE);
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
        Changes { tiles, start, cells: sorted, keys: Vec::new(), deltas: Vec::new() }
    }
}

impl RayTree {
    /// The gain from `sensor` on `map` (checked), walked again, with the walk kept in `w` for
    /// [`RayTree::update_walk`].
    pub fn walk_kept(&self, map: &InfoMap, sensor: [f64; 3], w: &mut KeptWalk) -> f64 {
        w.cell = self.geom.cell_of(sensor);
        w.valid = false;
        w.slots_known = 0;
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
        let c = match self.kept_cell(sensor, w) {
            Some(Ok(c)) => c,
            Some(Err(gain)) => return Some(gain),
            None => return None,
        };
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
        let keyed = changes.keys.len() == changes.cells.len();
        // A change's place in `level_at`: its key plus this walk's offset.
        let off = (rx - cx) + wx * (ry - cy);
        let visited = &w.visited;
        let seen = |node: u32| node != u32::MAX && (visited[node as usize >> 6] >> (node & 63)) & 1 == 1;
        for ty in ty0..=ty1 {
            let row = ty * changes.tiles[0] as i64;
            // Whether the tiles of this row lie within the reach in y (and below, in x).
            let y_in = ty * t >= cy - ry && ty * t + t - 1 <= cy + ry;
            for tx in tx0..=tx1 {
                let (a, b) =
                    (changes.start[(row + tx) as usize] as usize, changes.start[(row + tx + 1) as usize] as usize);
                if keyed && y_in && tx * t >= cx - rx && tx * t + t - 1 <= cx + rx {
                    // A tile within the reach: no cell of it to check.
                    for (j, (&k, &d)) in changes.keys[a..b].iter().zip(&changes.deltas[a..b]).enumerate() {
                        let node = self.level_at[((k & !FLIP) as i64 + off) as usize];
                        if seen(node) {
                            sum = sum.wrapping_add(d as i64 as u64);
                            if k & FLIP != 0 {
                                let ch = changes.cells[a + j];
                                flips.push((node, ch.old, ch.new));
                            }
                        }
                    }
                    continue;
                }
                for ch in &changes.cells[a..b] {
                    let (dx, dy) = (ch.x as i64 - cx, ch.y as i64 - cy);
                    if dx.abs() > rx || dy.abs() > ry {
                        continue;
                    }
                    let node = self.level_at[((dx + rx) + wx * ((dy + ry) + wy * ch.z as i64)) as usize];
                    if seen(node) {
                        sum = sum.wrapping_sub((ch.old & !STOP) as u64).wrapping_add((ch.new & !STOP) as u64);
                        if (ch.old ^ ch.new) & STOP != 0 {
                            flips.push((node, ch.old, ch.new));
                        }
                    }
                }
            }
        }
        w.flips = flips;
        let sum = self.apply_flips(new, c, sum, w, |_, _| {});
        w.sum = sum;
        Some(bits_of(sum))
    }

    /// The sensor's cell of a walk kept for `sensor` (`Err`: its gain, 0, outside the grid;
    /// `None`: a walk not kept for it), what both updates start from.
    fn kept_cell(&self, sensor: [f64; 3], w: &KeptWalk) -> Option<Result<[u32; 3], f64>> {
        let c = self.geom.cell_of(sensor);
        if !w.valid || w.cell != c {
            return None;
        }
        Some(c.ok_or(0.0))
    }

    /// The flips of `w.flips` (node, old value, new value; the walk's sum `sum` brought up to
    /// date by every changed cell's difference) applied to the walk on `new` from cell `c`: its
    /// new sum. `told(place, visited)` hears of every node whose visited bit it clears or sets.
    fn apply_flips(
        &self,
        new: &InfoMap,
        c: [u32; 3],
        mut sum: u64,
        w: &mut KeptWalk,
        mut told: impl FnMut(usize, bool),
    ) -> u64 {
        // In the walk's order, the outermost first: a flip inside a part hidden or uncovered is
        // that part's. A hidden part's cells (seen before, now each at its new value in the sum)
        // are taken out at their new values; an uncovered part is walked on `new`.
        let mut flips = std::mem::take(&mut w.flips);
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
                let out = take_out_telling(nodes, new, base, (j + 1, end), &mut w.visited, |p| told(p, false));
                sum = sum.wrapping_sub(out);
            } else if o & STOP != 0 && n & STOP == 0 {
                sum = sum.wrapping_add(walk_nodes::<true>(nodes, new, base, (j + 1, end), &mut w.visited, |p| {
                    told(p, true);
                }));
            }
            until = end;
        }
        w.flips = flips;
        sum
    }

    /// [`RayTree::update_walk`] with the changes' slots (`slots`, given them by
    /// [`Slots::assign`]): the same bits. The walk's bit of each slot is made once (from its
    /// visited nodes, as `update_walk` tests a change), then read for every change of the slot's
    /// cell, and kept as the walk's visited nodes change. Without slots for these changes (no
    /// keys), `update_walk` itself.
    pub fn update_walk_slotted(
        &self,
        new: &InfoMap,
        changes: &Changes,
        slots: &Slots,
        sensor: [f64; 3],
        w: &mut KeptWalk,
    ) -> Option<f64> {
        let slotted = slots.now.len() == changes.cells.len()
            && changes.keys.len() == changes.cells.len()
            && slots.of_cell.len() == new.cells.len();
        if !slotted || changes.is_empty() {
            let gain = self.update_walk(new, changes, sensor, w);
            if !w.flips.is_empty() {
                // Its visited nodes changed: its bits are made again when next read.
                w.slots_known = 0;
            }
            return gain;
        }
        let c = match self.kept_cell(sensor, w) {
            Some(Ok(c)) => c,
            Some(Err(gain)) => return Some(gain),
            None => return None,
        };
        let [rx, ry] = [self.reach[0] as i64, self.reach[1] as i64];
        let (wx, wy) = (2 * rx + 1, 2 * ry + 1);
        let (cx, cy) = (c[0] as i64 + self.pad as i64, c[1] as i64 + self.pad as i64);
        // The walk's bits of the slots made since it last looked (all of them, for bits of an
        // earlier start or a walk made anew).
        if w.slots_start != slots.start {
            (w.slots_start, w.slots_known) = (slots.start, 0);
        }
        w.slot_bits.resize(slots.cells.len().div_ceil(64), 0);
        {
            let visited = &w.visited;
            let level_at = &self.level_at;
            let seen = |x: u32, y: u32, z: u32| {
                let (dx, dy) = (x as i64 - cx, y as i64 - cy);
                if dx.abs() > rx || dy.abs() > ry {
                    return false;
                }
                let node = level_at[((dx + rx) + wx * ((dy + ry) + wy * z as i64)) as usize];
                node != u32::MAX && (visited[node as usize >> 6] >> (node & 63)) & 1 == 1
            };
            for (s, &(_, [x, y, z])) in slots.cells.iter().enumerate().skip(w.slots_known) {
                let bit = 1u64 << (s & 63);
                if seen(x, y, z) {
                    w.slot_bits[s >> 6] |= bit;
                } else {
                    w.slot_bits[s >> 6] &= !bit;
                }
            }
        }
        w.slots_known = slots.cells.len();
        let t = TILE as i64;
        let (tx0, tx1) = ((cx - rx).max(0) / t, ((cx + rx) / t).min(changes.tiles[0] as i64 - 1));
        let (ty0, ty1) = ((cy - ry).max(0) / t, ((cy + ry) / t).min(changes.tiles[1] as i64 - 1));
        let mut flips = std::mem::take(&mut w.flips);
        flips.clear();
        let mut sum = w.sum;
        // A change's place in `level_at`: its key plus this walk's offset (a change whose bit is
        // set is within the reach).
        let off = (rx - cx) + wx * (ry - cy);
        let (bits, visited) = (&w.slot_bits, &w.visited);
        for ty in ty0..=ty1 {
            let row = ty * changes.tiles[0] as i64;
            let (a, b) =
                (changes.start[(row + tx0) as usize] as usize, changes.start[(row + tx1 + 1) as usize] as usize);
            // Without a branch on the bit (a walk visits about half the cells within its reach):
            // the difference masked by it.
            for (j, (&sf, &d)) in (a..b).zip(slots.now[a..b].iter().zip(&changes.deltas[a..b])) {
                let s = sf & !FLIP;
                let bit = if s == UNSLOTTED {
                    // A cell's first change: its node looked up (a change whose tile is not
                    // wholly within the reach is checked first).
                    let ch = changes.cells[j];
                    let (dx, dy) = (ch.x as i64 - cx, ch.y as i64 - cy);
                    if dx.abs() > rx || dy.abs() > ry {
                        0
                    } else {
                        let node = self.level_at[((changes.keys[j] & !FLIP) as i64 + off) as usize];
                        u64::from(node != u32::MAX && (visited[node as usize >> 6] >> (node & 63)) & 1 == 1)
                    }
                } else {
                    let s = s as usize;
                    (bits[s >> 6] >> (s & 63)) & 1
                };
                sum = sum.wrapping_add(d as i64 as u64 & bit.wrapping_neg());
                if sf & FLIP != 0 && bit == 1 {
                    let node = self.level_at[((changes.keys[j] & !FLIP) as i64 + off) as usize];
                    let ch = changes.cells[j];
                    flips.push((node, ch.old, ch.new));
                }
            }
        }
        w.flips = flips;
        // The nodes whose visited bits the flips change change their slots' bits too.
        let (of_cell, known) = (&slots.of_cell, w.slots_known);
        let mut bits = std::mem::take(&mut w.slot_bits);
        let sum = self.apply_flips(new, c, sum, w, |place, visited| {
            let s = of_cell[place] as usize;
            // (A cell without a slot reads as `u32::MAX`, past every known slot.)
            if s < known {
                let bit = 1u64 << (s & 63);
                if visited {
                    bits[s >> 6] |= bit;
                } else {
                    bits[s >> 6] &= !bit;
                }
            }
        });
        w.slot_bits = bits;
        w.sum = sum;
        Some(bits_of(sum))
    }
}
