//! The map predicted at one time, written for other tools: OctoMap's binary `.bt` (the
//! maximum-likelihood tree, pruned as OctoMap's `writeBinary` prunes it) and full `.ot` (every
//! observed cell a leaf holding the log-odds of p(t), inner nodes the maximum of their children
//! as OctoMap keeps them), and point clouds of the cells predicted occupied in PCD (binary) and
//! PLY (binary little endian), with fields x, y, z, p, periodic and the viewers' colours.
//!
//! OctoMap's voxels are aligned to whole multiples of the resolution from 0, and its files have
//! no origin: the grid's cells become the voxels of keys `round(origin / resolution) + i +
//! 32768`, so an octree's coordinates are the map's shifted by [`OctreeFrame::shift`] (the
//! origin's offset from that alignment: 0.05 m on each axis for the built-in office, whose
//! grid is shifted by half a cell). The point clouds are in the map's own frame.
//!
//! "Occupied" is the map's p > 0.5 everywhere; OctoMap's occupancy test is log-odds ≥ 0, so a
//! cell predicted exactly 0.5 is written in `.ot` with a log-odds just below 0 (−1e-6), to be
//! read free there too.

use super::grid::CellAt;
use super::{GridGeometry, Map4D, MapError};
use crate::kernel::SimTime;
use std::io::Write;

/// The formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// OctoMap's binary tree (`# Octomap OcTree binary file`).
    Bt,
    /// OctoMap's full tree (`# Octomap OcTree file`), log-odds per node.
    Ot,
    /// PCL's point cloud file, binary data.
    Pcd,
    /// The Stanford polygon format, binary little endian, vertices only.
    Ply,
}

impl Format {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Bt => "bt",
            Format::Ot => "ot",
            Format::Pcd => "pcd",
            Format::Ply => "ply",
        }
    }
}

/// The colours the viewers draw cells in: static green, periodic red.
pub const STATIC_GREEN: [u8; 3] = [30, 180, 30];
pub const PERIODIC_RED: [u8; 3] = [230, 30, 30];

/// Why a map cannot be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Map(#[from] MapError),
    #[error("writing: {0}")]
    Io(#[from] std::io::Error),
    #[error("the grid does not fit OctoMap's keys (16 bits an axis): {0}")]
    Keys(String),
}

/// What was written.
#[derive(Clone, Debug, PartialEq)]
pub struct Written {
    /// Observed cells, and those predicted occupied (p > 0.5).
    pub observed: usize,
    pub occupied: usize,
    /// Of the occupied, those whose model is periodic.
    pub periodic: usize,
    /// Points (point clouds) or nodes (octrees, every node counted as OctoMap's `size()`).
    pub items: u64,
    /// The octree's frame (octrees only).
    pub frame: Option<OctreeFrame>,
}

/// Where an octree's voxels lie: the key of the grid's cell (0, 0, 0) and the shift from the
/// map's coordinates to the octree's (octree = map − shift).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OctreeFrame {
    pub key0: [u16; 3],
    pub shift: [f64; 3],
}

/// OctoMap's tree depth and the key of the coordinate 0.
const DEPTH: u32 = 16;
const KEY_ZERO: i64 = 1 << 15;

impl OctreeFrame {
    /// The frame of a grid: an error if any of its cells falls outside OctoMap's keys.
    pub fn of(g: &GridGeometry) -> Result<OctreeFrame, ExportError> {
        let mut key0 = [0u16; 3];
        let mut shift = [0.0; 3];
        for a in 0..3 {
            let r = (g.origin[a] / g.resolution).round();
            if !r.is_finite() || r.abs() > 1e9 {
                return Err(ExportError::Keys(format!("origin {} m on axis {a}", g.origin[a])));
            }
            let k = r as i64 + KEY_ZERO;
            let last = k + i64::from(g.dims[a]) - 1;
            if k < 0 || last > i64::from(u16::MAX) {
                return Err(ExportError::Keys(format!(
                    "axis {a}: keys {k} to {last} (the grid spans {} to {} m; OctoMap's keys reach ±{} m at {} m)",
                    g.origin[a],
                    g.origin[a] + f64::from(g.dims[a]) * g.resolution,
                    KEY_ZERO as f64 * g.resolution,
                    g.resolution
                )));
            }
            key0[a] = k as u16;
            shift[a] = g.origin[a] - r * g.resolution;
        }
        Ok(OctreeFrame { key0, shift })
    }

    /// The octree key of a cell.
    pub fn key(&self, c: [u32; 3]) -> [u16; 3] {
        [0, 1, 2].map(|a| self.key0[a] + c[a] as u16)
    }
}

/// Writes `map` predicted at `t` in `format` to `w`.
pub fn export(map: &Map4D, t: SimTime, format: Format, w: &mut impl Write) -> Result<Written, ExportError> {
    let cells = map.cells_at(t)?;
    let g = *map.geometry();
    let occupied: Vec<&CellAt> = cells.iter().filter(|c| c.p > 0.5).collect();
    let mut written = Written {
        observed: cells.len(),
        occupied: occupied.len(),
        periodic: occupied.iter().filter(|c| c.periodic).count(),
        items: 0,
        frame: None,
    };
    match format {
        Format::Bt | Format::Ot => {
            let frame = OctreeFrame::of(&g)?;
            let mut leaves: Vec<(u64, f32)> = cells.iter().map(|c| (morton(frame.key(c.cell)), c.p)).collect();
            leaves.sort_unstable_by_key(|l| l.0);
            written.items = if format == Format::Bt {
                write_bt(&leaves, g.resolution, w)?
            } else {
                write_ot(&leaves, g.resolution, w)?
            };
            written.frame = Some(frame);
        }
        Format::Pcd => {
            write_pcd(&occupied, &g, t, w)?;
            written.items = occupied.len() as u64;
        }
        Format::Ply => {
            write_ply(&occupied, &g, t, w)?;
            written.items = occupied.len() as u64;
        }
    }
    Ok(written)
}

/// The Morton code of a key: at each level, from the root's (bit 15) down, the child index
/// OctoMap computes (bit x + 2·bit y + 4·bit z), three bits a level.
fn morton(k: [u16; 3]) -> u64 {
    let mut m = 0u64;
    for b in 0..DEPTH {
        let idx = u64::from((k[0] >> b) & 1) | u64::from((k[1] >> b) & 1) << 1 | u64::from((k[2] >> b) & 1) << 2;
        m |= idx << (3 * b);
    }
    m
}

/// The child index, at the level of height `h` (the root's children: h = 15), of a code.
fn child(m: u64, h: u32) -> usize {
    ((m >> (3 * h)) & 7) as usize
}

/// The leaves under one node split by child: (child index, its range in `leaves`).
fn children(leaves: &[(u64, f32)], h: u32) -> Vec<(usize, std::ops::Range<usize>)> {
    let mut out: Vec<(usize, std::ops::Range<usize>)> = Vec::with_capacity(8);
    for (i, l) in leaves.iter().enumerate() {
        let c = child(l.0, h);
        match out.last_mut() {
            Some((last, r)) if *last == c => r.end = i + 1,
            _ => out.push((c, i..i + 1)),
        }
    }
    out
}

fn header(kind: &str, nodes: u64, res: f64, w: &mut impl Write) -> std::io::Result<()> {
    write!(
        w,
        "# Octomap OcTree {kind}\n# (feel free to add / change comments, but leave the first line as it is!)\n#\n# written by lifelong-twin: the 4D map predicted at one time\nid OcTree\nsize {nodes}\nres {res}\ndata\n"
    )
}

/// `.bt`: OctoMap's `writeBinary` of the maximum-likelihood tree (occupied: p > 0.5), pruned (a
/// node whose eight children are leaves of one state is a leaf of that state). Per inner node
/// two bytes, two bits a child (children 0-3, then 4-7): 00 none, 01 occupied leaf, 10 free
/// leaf, 11 inner; then its inner children, in order. Returns the nodes counted.
fn write_bt(leaves: &[(u64, f32)], res: f64, w: &mut impl Write) -> std::io::Result<u64> {
    /// The state of a subtree of height `h` if it prunes to one leaf (complete and uniform).
    fn uniform(leaves: &[(u64, f32)], h: u32) -> Option<bool> {
        let occ = leaves.first()?.1 > 0.5;
        let complete = h < 21 && leaves.len() as u64 == 1u64 << (3 * h);
        (complete && leaves.iter().all(|l| (l.1 > 0.5) == occ)).then_some(occ)
    }
    /// Writes an inner node of height `h` (its children's height h − 1) into `out`.
    fn node(leaves: &[(u64, f32)], h: u32, out: &mut Vec<u8>, nodes: &mut u64) {
        let kids = children(leaves, h - 1);
        let mut bits = [0u8; 2];
        let mut inner = Vec::new();
        for (c, r) in kids {
            *nodes += 1;
            let two = match uniform(&leaves[r.clone()], h - 1) {
                Some(true) => 0b10,
                Some(false) => 0b01,
                None => {
                    inner.push(r);
                    0b11
                }
            };
            // Bit 2i is the "free" bit, bit 2i + 1 the "occupied" bit (both: inner).
            bits[c / 4] |= two << (2 * (c % 4));
        }
        out.extend_from_slice(&bits);
        for r in inner {
            node(&leaves[r], h - 1, out, nodes);
        }
    }
    let mut data = Vec::new();
    let mut nodes = 0;
    if !leaves.is_empty() {
        nodes = 1;
        node(leaves, DEPTH, &mut data, &mut nodes);
    }
    header("binary file", nodes, res, w)?;
    w.write_all(&data)?;
    Ok(nodes)
}

/// The log-odds OctoMap keeps for p (a cell at exactly 0.5 just below 0: see the module's doc).
fn log_odds(p: f32) -> f32 {
    let l = libm::logf(p / (1.0 - p));
    if p > 0.5 {
        l
    } else {
        l.min(-1e-6)
    }
}

/// `.ot`: OctoMap's `write` of an `OcTree`: per node its log-odds (f32), a byte of the
/// children it has (bit i: child i), then those children, in order; every observed cell a leaf
/// at the full depth, every inner node the maximum of its children's log-odds.
fn write_ot(leaves: &[(u64, f32)], res: f64, w: &mut impl Write) -> std::io::Result<u64> {
    fn node(leaves: &[(u64, f32)], h: u32, out: &mut Vec<u8>, nodes: &mut u64) {
        *nodes += 1;
        let value = leaves.iter().map(|l| log_odds(l.1)).fold(f32::NEG_INFINITY, f32::max);
        out.extend_from_slice(&value.to_le_bytes());
        if h == 0 {
            out.push(0);
            return;
        }
        let kids = children(leaves, h - 1);
        out.push(kids.iter().fold(0u8, |b, (c, _)| b | 1 << c));
        for (_, r) in kids {
            node(&leaves[r], h - 1, out, nodes);
        }
    }
    let mut data = Vec::new();
    let mut nodes = 0;
    if !leaves.is_empty() {
        node(leaves, DEPTH, &mut data, &mut nodes);
    }
    header("file", nodes, res, w)?;
    w.write_all(&data)?;
    Ok(nodes)
}

/// A point's fields: its cell's centre, p, periodic (0/1) and colour.
fn point(c: &CellAt, g: &GridGeometry) -> ([f32; 3], f32, u8, [u8; 3]) {
    let x = g.center(c.cell).map(|v| v as f32);
    let rgb = if c.periodic { PERIODIC_RED } else { STATIC_GREEN };
    (x, c.p, u8::from(c.periodic), rgb)
}

/// PCD v0.7, binary: x y z p (f32), periodic (u8), rgb (PCL's packed 0x00RRGGBB in an f32's
/// bits).
fn write_pcd(cells: &[&CellAt], g: &GridGeometry, t: SimTime, w: &mut impl Write) -> std::io::Result<()> {
    let n = cells.len();
    write!(
        w,
        "# .PCD v0.7 - Point Cloud Data file format\n# lifelong-twin: the cells predicted occupied at {t} (p > 0.5)\nVERSION 0.7\nFIELDS x y z p periodic rgb\nSIZE 4 4 4 4 1 4\nTYPE F F F F U F\nCOUNT 1 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )?;
    let mut data = Vec::with_capacity(21 * n);
    for c in cells {
        let (x, p, periodic, [r, gr, b]) = point(c, g);
        for v in x {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&p.to_le_bytes());
        data.push(periodic);
        let packed = u32::from(r) << 16 | u32::from(gr) << 8 | u32::from(b);
        data.extend_from_slice(&packed.to_le_bytes());
    }
    w.write_all(&data)
}

/// PLY, binary little endian: x y z p (float), periodic red green blue (uchar).
fn write_ply(cells: &[&CellAt], g: &GridGeometry, t: SimTime, w: &mut impl Write) -> std::io::Result<()> {
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment lifelong-twin: the cells predicted occupied at {t} (p > 0.5)\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float p\nproperty uchar periodic\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        cells.len()
    )?;
    let mut data = Vec::with_capacity(20 * cells.len());
    for c in cells {
        let (x, p, periodic, rgb) = point(c, g);
        for v in x {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&p.to_le_bytes());
        data.push(periodic);
        data.extend_from_slice(&rgb);
    }
    w.write_all(&data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leaf(k: [u16; 3], p: f32) -> (u64, f32) {
        (morton(k), p)
    }

    /// The data of a `.bt` after its header.
    fn bt(leaves: &mut [(u64, f32)]) -> (u64, Vec<u8>) {
        leaves.sort_unstable_by_key(|l| l.0);
        let mut out = Vec::new();
        let n = write_bt(leaves, 0.1, &mut out).unwrap();
        let text = String::from_utf8_lossy(&out);
        let at = text.find("data\n").unwrap() + 5;
        assert!(text.contains(&format!("\nsize {n}\nres 0.1\n")), "{text}");
        (n, out[at..].to_vec())
    }

    #[test]
    fn morton_codes_follow_octomaps_child_index() {
        // OctoMap: child index at depth level b is bit b of x + 2 · bit b of y + 4 · bit b of z.
        let m = morton([0x8001, 0x0001, 0x8000]);
        assert_eq!(child(m, 15), 1 + 4);
        assert_eq!(child(m, 0), 1 + 2);
        assert_eq!(child(m, 7), 0);
    }

    #[test]
    fn one_cell_is_a_path_of_sixteen_nodes_to_its_leaf() {
        let k = [KEY_ZERO as u16; 3];
        let (nodes, data) = bt(&mut [leaf(k, 0.9)]);
        // The root and 15 inner nodes of two bytes each, the leaf in its parent's bits.
        assert_eq!((nodes, data.len()), (17, 32));
        // Key 32768 = bit 15 only: child 7 (x, y and z bits set) under the root, child 0 below.
        assert_eq!(&data[..2], &[0, 0b11 << 6], "root: child 7 inner");
        assert_eq!(&data[2..4], &[0b11, 0], "then child 0, inner");
        assert_eq!(&data[30..32], &[0b10, 0], "the last: child 0, an occupied leaf");
        let (_, free) = bt(&mut [leaf(k, 0.5)]);
        assert_eq!(&free[30..32], &[0b01, 0], "p = 0.5 is free");
    }

    #[test]
    fn eight_alike_siblings_prune_to_one_leaf_and_a_differing_one_does_not() {
        let base = [KEY_ZERO as u16; 3];
        let block = |odd: Option<usize>| -> Vec<(u64, f32)> {
            (0..8)
                .map(|i| {
                    let k = [base[0] + (i & 1) as u16, base[1] + (i >> 1 & 1) as u16, base[2] + (i >> 2) as u16];
                    leaf(k, if Some(i) == odd { 0.9 } else { 0.1 })
                })
                .collect()
        };
        let (nodes, data) = bt(&mut block(None));
        assert_eq!((nodes, data.len()), (16, 30), "root, 14 inner, one free leaf at depth 15");
        assert_eq!(&data[28..30], &[0b01, 0]);
        let (nodes, data) = bt(&mut block(Some(3)));
        assert_eq!((nodes, data.len()), (17 + 7, 32));
        // Children 0-3: free, free, free, occupied; 4-7 free.
        assert_eq!(&data[30..32], &[0b10_01_01_01, 0b01_01_01_01]);
        // Seven alike of eight: not complete, not pruned.
        let mut seven = block(None);
        seven.pop();
        let (nodes, _) = bt(&mut seven);
        assert_eq!(nodes, 16 + 7);
    }

    #[test]
    fn ot_nodes_hold_log_odds_and_their_childrens_maximum() {
        let base = [KEY_ZERO as u16; 3];
        let mut leaves = vec![leaf(base, 0.2), leaf([base[0] + 1, base[1], base[2]], 0.8)];
        leaves.sort_unstable_by_key(|l| l.0);
        let mut out = Vec::new();
        let nodes = write_ot(&leaves, 0.1, &mut out).unwrap();
        assert_eq!(nodes, 16 + 2);
        let at = String::from_utf8_lossy(&out).find("data\n").unwrap() + 5;
        let data = &out[at..];
        // 16 nodes of 5 bytes on the path, then two leaves of 5.
        assert_eq!(data.len(), 18 * 5);
        let f = |i: usize| f32::from_le_bytes(data[5 * i..5 * i + 4].try_into().unwrap());
        let hi = libm::logf(0.8 / 0.2);
        assert!((f(0) - hi).abs() < 1e-6, "root: the maximum");
        assert_eq!(data[5 * 15 + 4], 0b11, "the last inner node has children 0 and 1");
        assert!((f(16) + hi).abs() < 1e-6 && (f(17) - hi).abs() < 1e-6);
        assert_eq!(data[5 * 16 + 4], 0, "a leaf has no children");
        assert!(log_odds(0.5) < 0.0, "p = 0.5 reads free in OctoMap too");
    }

    #[test]
    fn the_office_grid_is_shifted_by_half_a_cell_and_a_far_grid_is_an_error() {
        let g = GridGeometry::new([-5.55, 0.95, -0.05], 0.1, [161, 121, 30]).unwrap();
        let f = OctreeFrame::of(&g).unwrap();
        for a in 0..3 {
            assert!((f.shift[a].abs() - 0.05).abs() < 1e-9, "{:?}", f.shift);
            // The octree's voxel centre, shifted back, is the cell's centre.
            let c = [3, 5, 7];
            let centre = (f64::from(f.key(c)[a]) - KEY_ZERO as f64 + 0.5) * g.resolution + f.shift[a];
            assert!((centre - g.center(c)[a]).abs() < 1e-9);
        }
        let far = GridGeometry::new([4000.0, 0.0, 0.0], 0.1, [10, 10, 10]).unwrap();
        let e = OctreeFrame::of(&far).unwrap_err().to_string();
        assert!(e.contains("axis 0"), "{e}");
    }
}
