//! `twin map export` and `twin map inspect` on a demo's map: the OctoMap tree decoded here (a
//! reader written apart from the writer) holds the point clouds' occupied cells, the PCD and PLY
//! agree, a periodic cell is explained with its daily component, and damaged or foreign files
//! are one-line errors naming the file. (The real clients, OctoMap's tools, its Python binding
//! and Open3D, read the same files in `make clients`.)

mod common;
use common::*;
use std::collections::BTreeSet;
use std::path::Path;

/// A demo's saved map (two days of a small grid: a periodic desk and door).
fn demo_map(dir: &Path) -> std::path::PathBuf {
    let cfg = dir.join("config.toml");
    std::fs::write(&cfg, "[map]\nsize = [80, 60, 15]\nresolution = 0.2\n").unwrap();
    let out = dir.join("demo");
    twin_ok(&[
        "demo",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--days",
        "2",
        "--rays",
        "4000",
    ]);
    out.join("map.t4d")
}

fn export(map: &Path, at: &str, format: &str, out: &Path) -> String {
    twin_ok(&["map", "export", map.to_str().unwrap(), "--at", at, "--format", format, "--out", out.to_str().unwrap()])
}

/// The body after a header ending in `end` and the header as text.
fn split<'a>(bytes: &'a [u8], end: &str) -> (String, &'a [u8]) {
    let at = bytes.windows(end.len()).position(|w| w == end.as_bytes()).expect("header end") + end.len();
    (String::from_utf8_lossy(&bytes[..at]).into_owned(), &bytes[at..])
}

fn header_number(header: &str, key: &str) -> usize {
    let line = header.lines().find(|l| l.starts_with(key)).unwrap_or_else(|| panic!("no {key} in {header}"));
    line[key.len()..].trim().parse().unwrap()
}

/// Decodes a `.bt`: every occupied and free cell at the full depth (keys), and the nodes read.
fn decode_bt(data: &[u8]) -> (BTreeSet<[u32; 3]>, usize, u64) {
    fn node(
        data: &[u8],
        at: &mut usize,
        key: [u32; 3],
        h: u32,
        occ: &mut BTreeSet<[u32; 3]>,
        free: &mut usize,
        n: &mut u64,
    ) {
        let bits = u16::from(data[*at]) | u16::from(data[*at + 1]) << 8;
        *at += 2;
        let mut inner = Vec::new();
        for c in 0..8u32 {
            let two = (bits >> (2 * c)) & 3;
            if two == 0 {
                continue;
            }
            *n += 1;
            let h = h - 1;
            let k = [key[0] | (c & 1) << h, key[1] | (c >> 1 & 1) << h, key[2] | (c >> 2 & 1) << h];
            let side = 1u32 << h;
            match two {
                0b10 => {
                    for dz in 0..side {
                        for dy in 0..side {
                            for dx in 0..side {
                                occ.insert([k[0] + dx, k[1] + dy, k[2] + dz]);
                            }
                        }
                    }
                }
                0b01 => *free += (side as usize).pow(3),
                _ => inner.push((k, h)),
            }
        }
        for (k, h) in inner {
            node(data, at, k, h, occ, free, n);
        }
    }
    let (mut occ, mut free, mut n, mut at) = (BTreeSet::new(), 0, 1, 0);
    node(data, &mut at, [0; 3], 16, &mut occ, &mut free, &mut n);
    assert_eq!(at, data.len(), "the tree ends where the file does");
    (occ, free, n)
}

/// The points of our PLY: (x, y, z, p, periodic, rgb).
fn read_ply(bytes: &[u8]) -> Vec<([f32; 3], f32, u8, [u8; 3])> {
    let (header, body) = split(bytes, "end_header\n");
    let n = header_number(&header, "element vertex");
    assert_eq!(body.len(), 20 * n);
    body.chunks(20)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes(c[4 * i..4 * i + 4].try_into().unwrap());
            ([f(0), f(1), f(2)], f(3), c[16], [c[17], c[18], c[19]])
        })
        .collect()
}

#[test]
fn an_exported_octree_holds_the_point_clouds_cells_and_a_periodic_cell_is_explained() {
    let d = scratch("map-export");
    let map = demo_map(&d);
    let said = export(&map, "tue 10:00", "bt", &d.join("m.bt"));
    export(&map, "tue 10:00", "ply", &d.join("m.ply"));
    export(&map, "tue 10:00", "pcd", &d.join("m.pcd"));
    export(&map, "tue 10:00", "ot", &d.join("m.ot"));
    // The octree: OctoMap's header, then a tree whose node count is the header's.
    let bt = std::fs::read(d.join("m.bt")).unwrap();
    assert!(bt.starts_with(b"# Octomap OcTree binary file\n"));
    let (header, data) = split(&bt, "data\n");
    assert!(header.contains("\nid OcTree\n") && header.contains("\nres 0.2\n"), "{header}");
    let (occ, free, nodes) = decode_bt(data);
    assert_eq!(nodes as usize, header_number(&header, "size"));
    let observed: usize = said.split(": ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert_eq!(occ.len() + free, observed, "{said}");
    // The PLY's occupied cells, shifted into the octree's frame: the same cells.
    let points = read_ply(&std::fs::read(d.join("m.ply")).unwrap());
    assert!(said.contains(&format!("{} predicted occupied", points.len())), "{said}");
    assert_eq!(occ.len(), points.len());
    let shift: Vec<f64> = said
        .split("map coordinates − (")
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap()
        .split(", ")
        .map(|v| v.parse().unwrap())
        .collect();
    let keys: BTreeSet<[u32; 3]> = points
        .iter()
        .map(|(x, ..)| {
            [0, 1, 2].map(|a| ((f64::from(x[a]) - shift[a]) / 0.2 - 0.5).round() as i64 + 32768).map(|k| k as u32)
        })
        .collect();
    assert_eq!(keys, occ, "the octree's occupied cells are the point cloud's");
    // The PCD: the same points, x y z p periodic rgb.
    let pcd = std::fs::read(d.join("m.pcd")).unwrap();
    let (header, body) = split(&pcd, "DATA binary\n");
    assert!(header.contains("FIELDS x y z p periodic rgb\n"), "{header}");
    assert_eq!(header_number(&header, "POINTS"), points.len());
    assert_eq!(body.len(), 21 * points.len());
    for (c, p) in body.chunks(21).zip(&points) {
        let f = |i: usize| f32::from_le_bytes(c[4 * i..4 * i + 4].try_into().unwrap());
        assert_eq!(([f(0), f(1), f(2)], f(3), c[16]), (p.0, p.1, p.2));
        let rgb = u32::from_le_bytes(c[17..21].try_into().unwrap());
        assert_eq!(rgb, u32::from(p.3[0]) << 16 | u32::from(p.3[1]) << 8 | u32::from(p.3[2]));
        assert!(p.1 > 0.5 && (p.3 == [230, 30, 30]) == (p.2 == 1) && (p.3 == [30, 180, 30]) == (p.2 == 0));
    }
    // The full tree: one leaf per observed cell (5 bytes each node).
    let ot = std::fs::read(d.join("m.ot")).unwrap();
    assert!(ot.starts_with(b"# Octomap OcTree file\n"));
    let (header, data) = split(&ot, "data\n");
    assert_eq!(data.len(), 5 * header_number(&header, "size"));
    // A periodic cell: its daily component kept, p(t) plotted.
    let periodic = points.iter().find(|p| p.2 == 1).expect("the demo's desk is periodic");
    let point = format!("{},{},{}", periodic.0[0], periodic.0[1], periodic.0[2]);
    let png = d.join("cell.png");
    let text = twin_ok(&["map", "inspect", map.to_str().unwrap(), "--point", &point, "--plot", png.to_str().unwrap()]);
    let daily = text.lines().find(|l| l.trim_start().starts_with("24.000h")).unwrap_or_else(|| panic!("{text}"));
    assert!(daily.ends_with("yes"), "the daily component is kept: {text}");
    assert!(text.contains("model component: period 24.000 h"), "{text}");
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
}

#[test]
fn damaged_and_foreign_maps_and_bad_times_are_one_line_errors() {
    let d = scratch("map-export-bad");
    let map = demo_map(&d);
    let bytes = std::fs::read(&map).unwrap();
    let cut = d.join("cut.t4d");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let foreign = d.join("foreign.t4d");
    std::fs::write(&foreign, b"# Octomap OcTree binary file\nid OcTree\n").unwrap();
    for f in [&cut, &foreign, &d.join("absent.t4d")] {
        for args in [vec!["export", "--at", "mon 10:00", "--format", "bt"], vec!["inspect", "--cell", "1,1,1"]] {
            let mut a = vec!["map", args[0], f.to_str().unwrap()];
            a.extend(&args[1..]);
            let out = twin(&a);
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{a:?}");
            assert_eq!(err.trim().lines().count(), 1, "{err}");
            assert!(err.starts_with("error: ") && err.contains(f.to_str().unwrap()), "{err}");
        }
    }
    assert!(!d.join("cut.bt").exists() && !d.join("foreign.bt").exists(), "nothing written");
    let out = twin(&["map", "export", map.to_str().unwrap(), "--at", "tue 25:00", "--format", "bt"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("`tue 25:00` is not a time"));
    let out = twin(&["map", "inspect", map.to_str().unwrap(), "--cell", "1000,0,0"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("outside the grid"));
}
