//! The gain's tests: the tree covers the field of view once, kept walks are the bits of new
//! walks, the level walk agrees with the checked one, walls block.

use super::kept::take_out;
use super::tree::LevelNode;
use super::*;
use crate::map::baseline::gain_naive;
use crate::map::fremen::information;
use crate::map::geometry::GridGeometry;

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
#[expect(
    clippy::too_many_lines,
    reason = "one sequence of maps, each step checked by every way of bringing walks up to date"
)]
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
    let pool: Vec<usize> = (0..5000).map(|_| rand() % g.len()).collect();
    let mut map = InfoMap::default();
    t.info_map(&prob, 0.7, &mut map);
    // The same maps brought up to date in place, with their changes; and weighted.
    let mut inplace = InfoMap::default();
    assert!(t.info_map_update(&prob, 0.7, None, &mut inplace).is_none(), "no map of this grid before");
    assert_eq!(inplace, map);
    let weights: Vec<f32> = (0..g.len()).map(|i| (i % 7) as f32 / 6.0).collect();
    let (mut weighted, mut weighted_fresh) = (InfoMap::default(), InfoMap::default());
    t.info_map_weighted(&prob, 0.7, Some(&weights), &mut weighted);
    let mut kept = vec![KeptWalk::default(); sensors.len()];
    for (s, k) in sensors.iter().zip(&mut kept) {
        assert_eq!(t.walk_kept(&map, *s, k).to_bits(), t.gain(&map, *s).unwrap().to_bits());
    }
    // The same walks brought up to date through slots, with a limit the rounds go past (slots
    // start again), and some walks made anew on the way (their bits made again).
    let mut slotted = kept.clone();
    let mut slots = Slots::with_limits(3000, 6000);
    // And through slots given to no plan of these rounds' sizes but every other round's (the
    // walks look the changes up, their bits made again where their visits changed).
    let mut sometimes = kept.clone();
    let mut small = Slots::with_limits(6000, 6000);
    let mut never = Slots::with_limits(6000, 100);
    let (mut moved, mut reshaped) = (0, 0);
    for round in 0..6 {
        // Cells change: most keep whether they stop rays (0.3 ↔ 0.6, 0.75 ↔ 0.95), some
        // (fewer each round) start or stop blocking.
        let mut next = prob.clone();
        for _ in 0..4000 {
            // Mostly cells of the pool, which change again and again (as periodic cells do).
            let i = if rand() % 4 == 0 { rand() % g.len() } else { pool[rand() % pool.len()] };
            next[i] = match next[i] {
                p if p < 0.7 => [0.3, 0.6, 0.5][rand() % 3],
                _ => [0.75, 0.95][rand() % 2],
            };
        }
        for _ in 0..100 * (6 - round) {
            let i = if rand() % 2 == 0 { rand() % g.len() } else { pool[rand() % pool.len()] };
            next[i] = if next[i] >= 0.7 { 0.3 } else { 0.95 };
        }
        let mut new = InfoMap::default();
        t.info_map(&next, 0.7, &mut new);
        let changes = t.changes(&map, &new).unwrap();
        assert!(!changes.is_empty());
        let made = inplace.made();
        assert_eq!(t.info_map_update(&next, 0.7, None, &mut inplace), Some(changes.clone()));
        assert_eq!(inplace, new);
        assert_ne!(inplace.made(), made, "a new making");
        let before = weighted.clone();
        let wchanges = t.info_map_update(&next, 0.7, Some(&weights), &mut weighted).unwrap();
        t.info_map_weighted(&next, 0.7, Some(&weights), &mut weighted_fresh);
        assert_eq!(weighted, weighted_fresh);
        assert_eq!(Some(wchanges), t.changes(&before, &weighted_fresh));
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
        slots.assign(&new, &changes);
        for (i, (s, k)) in sensors.iter().zip(&mut slotted).enumerate() {
            let got = if (i + round) % 11 == 0 {
                t.walk_kept(&new, *s, k)
            } else {
                t.update_walk_slotted(&new, &changes, &slots, *s, k).expect("a kept walk")
            };
            assert_eq!(got.to_bits(), t.gain(&new, *s).unwrap().to_bits(), "slotted: round {round}, sensor {s:?}");
        }
        let by = if round % 2 == 0 { &mut small } else { &mut never };
        by.assign(&new, &changes);
        for (s, k) in sensors.iter().zip(&mut sometimes) {
            let got = t.update_walk_slotted(&new, &changes, by, *s, k).expect("a kept walk");
            assert_eq!(got.to_bits(), t.gain(&new, *s).unwrap().to_bits(), "sometimes: round {round}, sensor {s:?}");
        }
        (prob, map) = (next, new);
    }
    assert!(slots.starts() >= 3, "the slots started again ({} starts)", slots.starts());
    // Slots given to changes without keys are none: the walk looks each change up.
    let mut unkeyed = t.changes(&map, &map).unwrap();
    unkeyed.keys.clear();
    slots.assign(&map, &unkeyed);
    assert!(t.update_walk_slotted(&map, &unkeyed, &slots, sensors[3], &mut slotted[3]).is_some());
    // Another threshold: every row computed again.
    let mut other = InfoMap::default();
    t.info_map(&prob, 0.9, &mut other);
    let mut again = map.clone();
    t.info_map_update(&prob, 0.9, None, &mut again).unwrap();
    assert_eq!(again, other);
    assert_ne!(other, map, "the threshold changes which cells stop rays");
    // A map made with weights, brought up to date without: every row computed again.
    let before = weighted.clone();
    let changes = t.info_map_update(&prob, 0.7, None, &mut weighted).unwrap();
    assert_eq!(weighted, map);
    assert_eq!(Some(changes), t.changes(&before, &map));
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
    let map = InfoMap { cells: (1..=300).collect(), pad: [0, 0], padded: [300, 1], made: 0, from: (Vec::new(), 0) };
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
