//! Saving and loading a whole 4D map, so a lifelong robot keeps its map across restarts.
//!
//! Format (little endian), version 3:
//! `b"TWIN4DM\0"`, version `u32`, the grid (origin 3×f64, resolution f64, size 3×u32), the order
//! `u32`, the component selection (`u32`: 0 plain, 1 significant, then its level `f64`), the
//! candidate periods (`u32` count, then base ms `u64` and divisor `u32` each); the
//! histories of the uniform cells (`u32` count; per history its count `u32` and its 2K sums Σe
//! `f32`, numbered in the order cells first refer to them, equal ones written once); the allocated
//! blocks (`u32` count; per block: its index `u32`, 512 state bytes, the number of observed cells
//! `u32`, and per observed cell its index in the block `u16` and a `u32`: with the top bit set, the
//! number of its history; else its observation count, then its occupied count `u32` and its 4K
//! sums `f32` (a cell seen in both states)); and last a CRC-32 of everything before it. The same
//! map content gives the same bytes, whatever its layout in memory.
//!
//! Version 2 (still read): no component selection (plain). Version 1 (still read): no selection,
//! no histories; every observed cell with its two counts and 4K sums.
//!
//! Prediction records are not stored: they are recomputed from the sums on load with the same
//! code as after an update, so a loaded map predicts bit for bit what the saved one did.

use super::fremen::Period;
use super::geometry::{GridGeometry, BLOCK_CELLS};
use super::grid::{Map4D, Restorer, SavedBlock};
use super::MapError;
use std::path::Path;

const MAGIC: &[u8; 8] = b"TWIN4DM\0";
pub const VERSION: u32 = 3;
/// More observations than a cell can take in a lifetime (the counts must not overflow later).
const MAX_COUNT: u32 = 1 << 31;
/// A cell's word in version 2: its history's number follows.
const HISTORY_BIT: u32 = 1 << 31;

/// Serialises the map to bytes.
pub fn to_bytes(map: &Map4D) -> Vec<u8> {
    let mut w = Vec::new();
    w.extend_from_slice(MAGIC);
    w.extend_from_slice(&VERSION.to_le_bytes());
    let g = map.geometry();
    for v in g.origin {
        w.extend_from_slice(&v.to_le_bytes());
    }
    w.extend_from_slice(&g.resolution.to_le_bytes());
    for d in g.dims {
        w.extend_from_slice(&d.to_le_bytes());
    }
    w.extend_from_slice(&(map.order() as u32).to_le_bytes());
    match map.components() {
        super::Components::Plain => w.extend_from_slice(&0u32.to_le_bytes()),
        super::Components::Significant { alpha } => {
            w.extend_from_slice(&1u32.to_le_bytes());
            w.extend_from_slice(&alpha.to_le_bytes());
        }
    }
    w.extend_from_slice(&(map.periods().len() as u32).to_le_bytes());
    for p in map.periods() {
        w.extend_from_slice(&p.base_ms.to_le_bytes());
        w.extend_from_slice(&p.divisor.to_le_bytes());
    }
    let blocks: Vec<SavedBlock> = map.saved_blocks().collect();
    // The histories, numbered as cells first refer to them; equal ones (same count, same bits)
    // once.
    let mut file_of: std::collections::HashMap<u32, u32> = std::collections::HashMap::new();
    let mut by_content: std::collections::HashMap<(u32, Vec<u32>), u32> = std::collections::HashMap::new();
    let mut histories: Vec<(u32, &[f32])> = Vec::new();
    for b in &blocks {
        for l in 0..BLOCK_CELLS {
            if let Some((h, n, bal)) = b.history(l) {
                if let std::collections::hash_map::Entry::Vacant(slot) = file_of.entry(h) {
                    let key = (n, bal.iter().map(|v| v.to_bits()).collect::<Vec<u32>>());
                    let next = histories.len() as u32;
                    let f = *by_content.entry(key).or_insert(next);
                    if f == next {
                        histories.push((n, bal));
                    }
                    slot.insert(f);
                }
            }
        }
    }
    w.extend_from_slice(&(histories.len() as u32).to_le_bytes());
    for (n, bal) in &histories {
        w.extend_from_slice(&n.to_le_bytes());
        for v in *bal {
            w.extend_from_slice(&v.to_le_bytes());
        }
    }
    let mut sums = Vec::new();
    w.extend_from_slice(&(blocks.len() as u32).to_le_bytes());
    for b in blocks {
        w.extend_from_slice(&b.index().to_le_bytes());
        w.extend_from_slice(b.states());
        let observed: Vec<usize> = (0..BLOCK_CELLS).filter(|&l| b.observed(l)).collect();
        w.extend_from_slice(&(observed.len() as u32).to_le_bytes());
        for l in observed {
            w.extend_from_slice(&(l as u16).to_le_bytes());
            if let Some((h, _, _)) = b.history(l) {
                w.extend_from_slice(&(HISTORY_BIT | file_of[&h]).to_le_bytes());
                continue;
            }
            write_full_record(&mut w, &b, l, &mut sums);
        }
    }
    let crc = crc32fast::hash(&w);
    w.extend_from_slice(&crc.to_le_bytes());
    w
}

/// A cell's two counts and 4K sums, as version 1 wrote every cell and version 2 a cell seen in
/// both states.
fn write_full_record(w: &mut Vec<u8>, b: &SavedBlock, l: usize, sums: &mut Vec<f32>) {
    let [n, o] = b.record(l, sums);
    w.extend_from_slice(&n.to_le_bytes());
    w.extend_from_slice(&o.to_le_bytes());
    for v in sums.iter() {
        w.extend_from_slice(&v.to_le_bytes());
    }
}

/// Saves the map to `path`, atomically: it is written to a temporary file beside it and renamed,
/// so an interrupted save never destroys the previous map.
pub fn save(map: &Map4D, path: &Path) -> Result<(), MapError> {
    let io = |source| MapError::Io { path: path.to_path_buf(), source };
    let bytes = to_bytes(map);
    crate::host::write_atomic(path, &bytes).map_err(io)
}

/// Loads a map saved by [`save`].
pub fn load(path: &Path) -> Result<Map4D, MapError> {
    let bytes = std::fs::read(path).map_err(|source| MapError::Io { path: path.to_path_buf(), source })?;
    from_bytes(&bytes).map_err(|e| MapError::File { path: path.to_path_buf(), reason: e.to_string() })
}

/// Why bytes are not a map file ([`from_bytes`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapFileError {
    #[error("not a twin 4D map file (bad magic)")]
    Magic,
    #[error("format version {0}, this program reads versions 1 to {VERSION}")]
    Version(u32),
    #[error("truncated at byte {at} while reading {what}")]
    Truncated { at: usize, what: &'static str },
    #[error("checksum mismatch: the file is corrupt")]
    Checksum,
    /// Values that do not fit together (a count out of range, a cell repeated, a sum not finite).
    #[error("{0}")]
    Invalid(String),
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], MapFileError> {
        if self.b.len() - self.pos < n {
            return Err(MapFileError::Truncated { at: self.b.len(), what });
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u16(&mut self, what: &'static str) -> Result<u16, MapFileError> {
        Ok(u16::from_le_bytes(self.take(2, what)?.try_into().unwrap()))
    }
    fn u32(&mut self, what: &'static str) -> Result<u32, MapFileError> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }
    fn u64(&mut self, what: &'static str) -> Result<u64, MapFileError> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().unwrap()))
    }
    fn f64(&mut self, what: &'static str) -> Result<f64, MapFileError> {
        Ok(f64::from_bits(self.u64(what)?))
    }
}

/// Parses bytes written by [`to_bytes`]; the error says what is wrong and where.
#[expect(clippy::too_many_lines, reason = "the file's layout read in order, each field checked where it is read")]
pub fn from_bytes(bytes: &[u8]) -> Result<Map4D, MapFileError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(MapFileError::Magic);
    }
    if bytes.len() < MAGIC.len() + 8 {
        return Err(MapFileError::Truncated { at: bytes.len(), what: "the header" });
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
    if !(1..=VERSION).contains(&version) {
        return Err(MapFileError::Version(version));
    }
    let (body, crc) = bytes.split_at(bytes.len() - 4);
    let mut r = Reader { b: body, pos: 12 };
    let origin = [r.f64("the origin")?, r.f64("the origin")?, r.f64("the origin")?];
    let resolution = r.f64("the resolution")?;
    let dims = [r.u32("the size")?, r.u32("the size")?, r.u32("the size")?];
    let order = r.u32("the order")? as usize;
    let components = if version >= 3 {
        match r.u32("the component selection")? {
            0 => super::Components::Plain,
            1 => super::Components::Significant { alpha: r.f64("the significance level")? },
            c => {
                return Err(MapFileError::Invalid(format!(
                    "component selection {c} at byte {}: expected 0 or 1",
                    r.pos - 4
                )))
            }
        }
    } else {
        super::Components::Plain
    };
    let k = r.u32("the period count")? as usize;
    if k > u16::MAX as usize {
        return Err(MapFileError::Invalid(format!("{k} candidate periods is more than any map has")));
    }
    let mut periods = Vec::with_capacity(k);
    for _ in 0..k {
        let base = r.u64("a period")?;
        let div = r.u32("a period")?;
        periods.push(Period::new(base, div).map_err(|e| MapFileError::Invalid(e.to_string()))?);
    }
    // The checksum is checked only once the header looks sane, so that a truncated file is
    // reported as truncated rather than as corrupt.
    let stored = u32::from_le_bytes(crc.try_into().unwrap());
    let geom = GridGeometry::new(origin, resolution, dims).map_err(|e| MapFileError::Invalid(e.to_string()))?;
    let mut map = Map4D::new(geom, periods, order).map_err(|e| MapFileError::Invalid(e.to_string()))?;
    map.set_components(components).map_err(|e| MapFileError::Invalid(e.to_string()))?;
    let mut map = Restorer::new(map).map_err(|e| MapFileError::Invalid(e.to_string()))?;
    // Version 2: the histories (their numbers in the map are those of the file: it is fresh).
    let mut hist_n: Vec<u32> = Vec::new();
    if version >= 2 {
        let nh = r.u32("the history count")? as usize;
        if nh > geom.len() {
            return Err(MapFileError::Invalid(format!("{nh} histories for a grid of {} cells", geom.len())));
        }
        let mut bal = vec![0.0f32; 2 * k];
        for i in 0..nh {
            let n = r.u32("a history's count")?;
            if n > MAX_COUNT {
                return Err(MapFileError::Invalid(format!("history {i}: {n} observations")));
            }
            let raw = r.take(8 * k, "a history's sums")?;
            for (v, c) in bal.iter_mut().zip(raw.chunks_exact(4)) {
                *v = f32::from_le_bytes(c.try_into().unwrap());
            }
            if n == 0 || bal.iter().any(|v| !v.is_finite()) {
                return Err(MapFileError::Invalid(format!("history {i}: {n} observations or a sum not finite")));
            }
            let h = map.history(n, &bal);
            debug_assert_eq!(h as usize, i);
            hist_n.push(n);
        }
    }
    let nblocks = r.u32("the block count")? as usize;
    if nblocks > map.block_count() {
        return Err(MapFileError::Invalid(format!("{nblocks} blocks in a grid of {}", map.block_count())));
    }
    let mut sums = vec![0.0f32; 4 * k];
    let mut hist_refs = vec![0u32; hist_n.len()];
    let mut last_block: Option<usize> = None;
    for _ in 0..nblocks {
        let bi = r.u32("a block index")? as usize;
        if bi >= map.block_count() {
            return Err(MapFileError::Invalid(format!("block index {bi} at byte {} outside the grid", r.pos - 4)));
        }
        // Blocks are written in increasing order, each once.
        if last_block.is_some_and(|p| bi <= p) {
            return Err(MapFileError::Invalid(format!(
                "block index {bi} at byte {} repeated or out of order",
                r.pos - 4
            )));
        }
        last_block = Some(bi);
        let states = r.take(BLOCK_CELLS, "block states")?.to_vec();
        if let Some(s) = states.iter().find(|&&s| s > 2) {
            return Err(MapFileError::Invalid(format!("cell state {s} in block {bi}")));
        }
        let nobs = r.u32("an observed-cell count")? as usize;
        if nobs > BLOCK_CELLS {
            return Err(MapFileError::Invalid(format!("{nobs} observed cells in block {bi}")));
        }
        let mut observed = [false; BLOCK_CELLS];
        for _ in 0..nobs {
            let l = r.u16("a cell index")? as usize;
            if l >= BLOCK_CELLS || observed[l] {
                return Err(MapFileError::Invalid(format!("cell index {l} in block {bi} out of range or repeated")));
            }
            observed[l] = true;
            let word = r.u32("a cell's counts")?;
            if version >= 2 && word & HISTORY_BIT != 0 {
                let h = (word & !HISTORY_BIT) as usize;
                if h >= hist_n.len() {
                    return Err(MapFileError::Invalid(format!(
                        "cell {l} of block {bi}: history {h} of {}",
                        hist_n.len()
                    )));
                }
                if states[l] == 0 {
                    return Err(MapFileError::Invalid(format!(
                        "cell {l} of block {bi}: observed but its state is unknown"
                    )));
                }
                map.uniform_cell(bi, l, states[l], h as u32);
                hist_refs[h] += 1;
                continue;
            }
            let n = word;
            let o = r.u32("a cell's counts")?;
            if n > MAX_COUNT {
                return Err(MapFileError::Invalid(format!("cell {l} of block {bi}: {n} observations")));
            }
            if n == 0 || o > n {
                return Err(MapFileError::Invalid(format!("cell {l} of block {bi}: {o} occupied of {n} observations")));
            }
            // A cell seen in one state only has that state as its last.
            let uniform_state = if o == n {
                Some(2)
            } else if o == 0 {
                Some(1)
            } else {
                None
            };
            if states[l] == 0 || uniform_state.is_some_and(|s| s != states[l]) {
                return Err(MapFileError::Invalid(format!(
                    "cell {l} of block {bi}: last state {} does not fit its counts",
                    states[l]
                )));
            }
            let raw = r.take(16 * k, "a cell's sums")?;
            for (v, c) in sums.iter_mut().zip(raw.chunks_exact(4)) {
                *v = f32::from_le_bytes(c.try_into().unwrap());
            }
            if sums.iter().any(|v| !v.is_finite()) {
                return Err(MapFileError::Invalid(format!("cell {l} of block {bi}: a sum is not finite")));
            }
            map.cell(bi, l, states[l], [n, o], &sums);
        }
        for (l, &s) in states.iter().enumerate() {
            if !observed[l] && s != 0 {
                map.cell(bi, l, s, [0, 0], &[]);
            }
        }
    }
    if let Some(h) = hist_refs.iter().position(|&c| c == 0) {
        return Err(MapFileError::Invalid(format!("history {h} is referred to by no cell")));
    }
    if r.pos != body.len() {
        return Err(MapFileError::Invalid(format!(
            "{} bytes of unexpected data after the last block",
            body.len() - r.pos
        )));
    }
    // The fuzz build (`cfg(fuzzing)`) reads past a damaged checksum to reach what follows.
    if crc32fast::hash(body) != stored && !cfg!(fuzzing) {
        return Err(MapFileError::Checksum);
    }
    Ok(map.finish())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::{demo_sweeps, demo_times, Room, DEMO_STOPS};
    use crate::kernel::SimTime;
    use crate::map::{FieldOfView, MapConfig};

    /// A learned map, its components chosen the plain way (the layout the older versions knew).
    fn learned() -> Map4D {
        learned_with(crate::map::ComponentChoice::Plain)
    }

    fn learned_with(components: crate::map::ComponentChoice) -> Map4D {
        let cfg = MapConfig { size: [80, 60, 30], resolution: 0.2, components, ..Default::default() };
        let mut m = cfg.build().unwrap();
        for sweep in demo_sweeps(2, 180, 46) {
            m.integrate(&sweep).unwrap();
        }
        m
    }

    #[test]
    fn load_gives_identical_predictions_bit_for_bit() {
        let m = learned_with(crate::map::ComponentChoice::Significant);
        assert!(m.periodic_cells() < m.mixed_cells(), "the test leaves some mixed cells without components");
        let dir = std::env::temp_dir().join(format!("twin-store-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("map.t4d");
        save(&m, &path).unwrap();
        let l = load(&path).unwrap();
        assert_eq!(m.digest(), l.digest());
        assert_eq!(m.components(), l.components());
        assert_eq!(m.observed_cells(), l.observed_cells());
        let n = m.geometry().len();
        let (mut a, mut b) = (vec![0.0f32; n], vec![0.0f32; n]);
        for h in [0, 7, 13, 100, 1_000_000] {
            m.predict(SimTime::from_hours(h), &mut a).unwrap();
            l.predict(SimTime::from_hours(h), &mut b).unwrap();
            assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Version 1's layout (every cell with its counts and sums), as earlier programs wrote it.
    fn to_bytes_v1(map: &Map4D) -> Vec<u8> {
        let v2 = to_bytes(map);
        // The header up to the periods is the same in both versions, but for version 3's
        // component selection (4 bytes for the plain one).
        let pre = 8 + 4 + 24 + 8 + 12 + 4;
        let head = pre + 4 + 4 + 12 * map.periods().len();
        let mut w = v2[..pre].to_vec();
        w.extend_from_slice(&v2[pre + 4..head]);
        w[8..12].copy_from_slice(&1u32.to_le_bytes());
        let blocks: Vec<SavedBlock> = map.saved_blocks().collect();
        let mut sums = Vec::new();
        w.extend_from_slice(&(blocks.len() as u32).to_le_bytes());
        for b in blocks {
            w.extend_from_slice(&b.index().to_le_bytes());
            w.extend_from_slice(b.states());
            let observed: Vec<usize> = (0..BLOCK_CELLS).filter(|&l| b.observed(l)).collect();
            w.extend_from_slice(&(observed.len() as u32).to_le_bytes());
            for l in observed {
                w.extend_from_slice(&(l as u16).to_le_bytes());
                write_full_record(&mut w, &b, l, &mut sums);
            }
        }
        let crc = crc32fast::hash(&w);
        w.extend_from_slice(&crc.to_le_bytes());
        w
    }

    #[test]
    fn histories_are_saved_once_and_a_loaded_map_goes_on_as_the_saved_one() {
        let m = learned();
        let bytes = to_bytes(&m);
        let v1 = to_bytes_v1(&m);
        assert!(bytes.len() * 3 < v1.len(), "version 2 {} bytes, version 1 {}", bytes.len(), v1.len());
        let (a, b) = (from_bytes(&bytes).unwrap(), from_bytes(&v1).unwrap());
        for l in [&a, &b] {
            assert_eq!(l.digest(), m.digest());
            assert_eq!(l.histories(), m.histories(), "the loaded map shares its histories again");
            // The same content, the same bytes.
            assert_eq!(to_bytes(l), bytes);
        }
        // Both go on exactly as the original does.
        let fov = FieldOfView::band_90();
        let dirs = fov.directions(180, 46);
        let scene = Room::builtin();
        let (mut m, mut a) = (m, a);
        for (i, t) in demo_times(1).into_iter().enumerate() {
            let s = DEMO_STOPS[(i + 3) % DEMO_STOPS.len()];
            let sweep = scene.sweep([s[0], s[1], fov.height], t + SimTime::from_hours(24 * 7).ms(), &fov, &dirs);
            m.integrate(&sweep).unwrap();
            a.integrate(&sweep).unwrap();
            assert_eq!(m.digest(), a.digest());
        }
        assert_eq!(m.histories(), a.histories());
    }

    /// Version 3 bytes (plain selection) rebuilt with their histories and blocks changed by `f`,
    /// checksum renewed.
    fn edited(bytes: &[u8], k: usize, f: impl FnOnce(&mut Vec<Vec<u8>>, &mut Vec<Vec<u8>>)) -> Vec<u8> {
        let head = 8 + 4 + 24 + 8 + 12 + 4 + 4 + 4 + 12 * k;
        let u32_at = |b: &[u8], at: usize| u32::from_le_bytes(b[at..at + 4].try_into().unwrap()) as usize;
        let mut at = head;
        let nh = u32_at(bytes, at);
        at += 4;
        let mut hist = Vec::new();
        for _ in 0..nh {
            hist.push(bytes[at..at + 4 + 8 * k].to_vec());
            at += 4 + 8 * k;
        }
        let nb = u32_at(bytes, at);
        at += 4;
        let mut blocks = Vec::new();
        for _ in 0..nb {
            let start = at;
            at += 4 + BLOCK_CELLS;
            let nobs = u32_at(bytes, at);
            at += 4;
            for _ in 0..nobs {
                let word = u32_at(bytes, at + 2) as u32;
                at += 2 + 4;
                if word & HISTORY_BIT == 0 {
                    at += 4 + 16 * k;
                }
            }
            blocks.push(bytes[start..at].to_vec());
        }
        f(&mut hist, &mut blocks);
        let mut w = bytes[..head].to_vec();
        w.extend_from_slice(&(hist.len() as u32).to_le_bytes());
        hist.iter().for_each(|h| w.extend_from_slice(h));
        w.extend_from_slice(&(blocks.len() as u32).to_le_bytes());
        blocks.iter().for_each(|b| w.extend_from_slice(b));
        let crc = crc32fast::hash(&w);
        w.extend_from_slice(&crc.to_le_bytes());
        w
    }

    #[test]
    fn inconsistent_files_are_refused_even_with_a_good_checksum() {
        let m = learned();
        let k = m.periods().len();
        let bytes = to_bytes(&m);
        assert_eq!(edited(&bytes, k, |_, _| {}), bytes, "the editor rebuilds the file as written");
        let e = from_bytes(&edited(&bytes, k, |h, _| h.push(h[0].clone()))).unwrap_err().to_string();
        assert!(e.contains("referred to by no cell"), "{e}");
        let e = from_bytes(&edited(&bytes, k, |_, b| b.push(b[0].clone()))).unwrap_err().to_string();
        assert!(e.contains("repeated or out of order"), "{e}");
        let e = from_bytes(&edited(&bytes, k, |_, b| b.swap(0, 1))).unwrap_err().to_string();
        assert!(e.contains("repeated or out of order"), "{e}");
        let e = from_bytes(&edited(&bytes, k, |h, _| h[0][..4].copy_from_slice(&u32::MAX.to_le_bytes())))
            .unwrap_err()
            .to_string();
        assert!(e.contains("observations"), "{e}");
    }

    #[test]
    fn truncated_foreign_and_corrupt_files_are_errors() {
        let bytes = to_bytes(&learned());
        for cut in [3, 20, 100, bytes.len() / 2, bytes.len() - 1] {
            let e = from_bytes(&bytes[..cut]).unwrap_err().to_string();
            assert!(e.contains("truncated") || e.contains("magic") || e.contains("checksum"), "cut {cut}: {e}");
        }
        assert!(from_bytes(b"PK\x03\x04 a zip file").unwrap_err().to_string().contains("bad magic"));
        let mut bad = bytes.clone();
        let mid = bad.len() - 100;
        bad[mid] ^= 0x40;
        assert!(from_bytes(&bad).is_err());
        let err = load(std::path::Path::new("/nonexistent/map.t4d")).unwrap_err().to_string();
        assert!(err.starts_with("/nonexistent/map.t4d"), "{err}");
        let dir = std::env::temp_dir().join(format!("twin-store-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("cut.t4d");
        std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        let err = load(&p).unwrap_err().to_string();
        assert!(err.contains("cut.t4d") && err.contains("truncated"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
