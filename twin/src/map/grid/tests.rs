//! Tests of the 4D map against per-cell references.

use super::*;
use crate::demo::demo_sweeps;
use crate::kernel::{DAY_MS, HOUR_MS};
use crate::map::fremen::{preset_day, Fremen};
use crate::map::geometry::{IntegrateStats, Ray, Sweep};
use crate::map::raycast::{self, Clip};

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
    let mut m = crate::map::MapConfig { size: [80, 60, 15], resolution: 0.2, ..Default::default() }.build().unwrap();
    let mut seen = std::collections::HashSet::new();
    assert!(seen.insert(m.digest()));
    for (i, sweep) in demo_sweeps(2, 120, 40).iter().enumerate() {
        m.integrate(sweep).unwrap();
        assert_eq!(m.digest(), m.digest_recomputed(), "after sweep {i}");
        assert!(seen.insert(m.digest()), "every sweep changes the map and its digest");
    }
    assert!(m.mixed_cells() > 50);
}

#[test]
fn a_map_that_does_not_keep_its_digest_has_the_same_digest_and_takes_it_up_again() {
    let cfg = crate::map::MapConfig { size: [80, 60, 15], resolution: 0.2, ..Default::default() };
    let (mut kept, mut spared) = (cfg.build().unwrap(), cfg.build().unwrap());
    spared.keep_digest(false);
    assert!(kept.keeps_digest() && !spared.keeps_digest());
    let sweeps = demo_sweeps(2, 120, 40);
    let (sweeps, more) = sweeps.split_at(sweeps.len() - 1);
    for (i, sweep) in sweeps.iter().enumerate() {
        kept.integrate(sweep).unwrap();
        spared.integrate(sweep).unwrap();
        // Off for the first sweeps, on again, off and on (its hashes made afresh each time).
        if [15, 30, 31, 60].contains(&i) {
            spared.keep_digest(!spared.keeps_digest());
        }
        assert_eq!(spared.digest(), kept.digest(), "after sweep {i}");
        let (mut a, mut b) = (vec![0.0; kept.geometry().len()], vec![0.0; kept.geometry().len()]);
        kept.predict(sweep.time, &mut a).unwrap();
        spared.predict(sweep.time, &mut b).unwrap();
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "after sweep {i}");
    }
    assert!(spared.keeps_digest() && kept.mixed_cells() > 50);
    // Kept again, it is kept up to date: one more sweep, and the digest read in O(1) is right.
    spared.integrate(&more[0]).unwrap();
    kept.integrate(&more[0]).unwrap();
    assert_eq!((spared.digest(), spared.digest()), (kept.digest(), spared.digest_recomputed()));
}

#[test]
fn every_history_counts_the_cells_that_refer_to_it() {
    let mut m = crate::map::MapConfig { size: [80, 60, 15], resolution: 0.2, ..Default::default() }.build().unwrap();
    for sweep in demo_sweeps(2, 120, 40) {
        m.integrate(&sweep).unwrap();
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
    let mut maps: Vec<Map4D> = (1..=3)
        .map(|n| {
            let mut m =
                crate::map::MapConfig { size: [80, 60, 30], resolution: 0.2, ..Default::default() }.build().unwrap();
            m.set_threads(n);
            m
        })
        .collect();
    for sweep in demo_sweeps(1, 200, 60) {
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

/// The belief `integrate_believing` gives each observed cell is that cell's value in
/// `predict(sweep.time)` (or `observed`) made before the sweep, bit for bit, periodic cells
/// included.
#[test]
fn the_belief_of_a_sweeps_cells_is_the_whole_maps() {
    let mut m = crate::map::MapConfig { size: [80, 60, 30], resolution: 0.2, ..Default::default() }.build().unwrap();
    let (mut whole, mut checked) = (vec![0.0f32; m.geometry().len()], 0usize);
    for sweep in demo_sweeps(3, 120, 40) {
        let mut so = m.clone();
        so.observed(&mut whole).unwrap();
        so.integrate_believing(&sweep, Belief::Observed, |c, _, p| assert_eq!(p.to_bits(), whole[c].to_bits()))
            .unwrap();
        m.predict(sweep.time, &mut whole).unwrap();
        m.integrate_believing(&sweep, Belief::Predicted, |c, _, p| {
            assert_eq!(p.to_bits(), whole[c].to_bits(), "cell {c} at {}", sweep.time);
            checked += usize::from(p != 0.5 && p != P_MIN as f32 && p != P_MAX as f32);
        })
        .unwrap();
    }
    assert!(m.mixed_cells() > 0 && checked > 100, "{} mixed cells, {checked} periodic beliefs", m.mixed_cells());
}

/// Sweeps from origins swept from before walk only their changed rays (`memo`): the cells seen,
/// their states and beliefs, the counts and the map's bytes are those of walking every ray.
#[test]
fn remembered_origins_change_nothing() {
    let cfg = crate::map::MapConfig { size: [80, 60, 30], resolution: 0.2, ..Default::default() };
    let mut sweeps = demo_sweeps(3, 120, 40);
    // Rays that change between visits of a stop: some dropped, some beyond the grid, some
    // shortened to free rays.
    for (k, s) in sweeps.iter_mut().enumerate() {
        // Now and then every ray changes (a noisy sensor): the memo counts afresh.
        if k % 5 == 4 {
            s.rays.iter_mut().for_each(|r| r.end[2] += 0.013);
        }
        for (j, r) in s.rays.iter_mut().enumerate() {
            match (j + 7 * k) % 97 {
                0 => r.end[0] = f32::NAN,
                1 => r.end = [r.end[0] * 40.0, r.end[1], r.end[2]],
                2 => (r.end, r.hit) = ([0.5 * r.end[0] + 0.5 * s.origin[0] as f32, r.end[1], r.end[2]], false),
                _ => {}
            }
        }
    }
    for threads in [1, 2] {
        let (mut m, mut reference) = (cfg.build().unwrap(), cfg.build().unwrap());
        m.set_threads(threads);
        for (k, sweep) in sweeps.iter().enumerate() {
            let belief = if k % 2 == 0 { Belief::Predicted } else { Belief::Observed };
            let (mut a, mut b) = (Vec::new(), Vec::new());
            // Rays left out, different ones each time: the rest keyed by their direction.
            let (mut kept, mut keys) = (sweep.clone(), Vec::new());
            kept.rays.clear();
            for (j, r) in (0u32..).zip(&sweep.rays) {
                if !(j as usize + k).is_multiple_of(13) {
                    kept.rays.push(*r);
                    keys.push(j);
                }
            }
            let sweep = &kept;
            let sa = if k % 3 == 0 {
                m.integrate_believing(sweep, belief, |i, o, p| a.push((i, o, p.to_bits())))
            } else {
                m.integrate_keyed(sweep, &keys, belief, |i, o, p| a.push((i, o, p.to_bits())))
            }
            .unwrap();
            // A clone has no memos: every ray walked.
            reference = reference.clone();
            let sb = reference.integrate_believing(sweep, belief, |i, o, p| b.push((i, o, p.to_bits()))).unwrap();
            assert_eq!(sa, sb, "sweep {k}");
            assert!(a == b, "sweep {k}: the cells seen differ");
        }
        let (answered, counted) = m.memos.answered();
        assert!(answered >= 4 && counted >= 1, "{answered} sweeps brought up to date, {counted} origins counted");
        assert_eq!(crate::map::store::to_bytes(&m), crate::map::store::to_bytes(&reference));
    }
}

/// A kept forecast (`predict_again`, `observed_again`) holds the bits of the whole prediction
/// or last observed map after any sweeps, at any time, switched between the two, handed to a
/// clone or a restored map; and it remakes only some blocks when it can.
#[test]
fn a_kept_forecast_is_the_whole_maps_belief() {
    let cfg = crate::map::MapConfig { size: [80, 60, 30], resolution: 0.2, ..Default::default() };
    let mut m = cfg.build().unwrap();
    let n = m.geometry().len();
    let nb: usize = m.geometry().blocks().iter().product();
    let (mut st, mut so, mut whole) =
        (Forecast::from_values(vec![0.0; n]), Forecast::from_values(vec![7.0; n]), vec![0.0f32; n]);
    let bits = |v: &[f32]| v.iter().map(|p| p.to_bits()).collect::<Vec<_>>();
    let (mut kept_st, mut kept_so) = (0, 0);
    let (mut kept_states, mut states, mut states_made) = (vec![CellState::Free; n], vec![CellState::Free; n], None);
    for (k, sweep) in demo_sweeps(3, 120, 40).iter().enumerate() {
        m.integrate(sweep).unwrap();
        for dt in [0, 17 * 60_000, 5 * HOUR_MS + 1] {
            let t = SimTime(sweep.time.ms() + dt);
            m.predict_again(t, &mut st).unwrap();
            m.predict(t, &mut whole).unwrap();
            assert!(bits(st.values()) == bits(&whole), "sweep {k}, +{dt} ms: predicted");
            kept_st += usize::from(st.remade() < nb);
        }
        if k % 3 == 0 {
            m.states_again(&mut kept_states, &mut states_made).unwrap();
            m.states(&mut states).unwrap();
            assert!(kept_states == states, "sweep {k}: states");
        }
        m.observed_again(&mut so).unwrap();
        m.observed(&mut whole).unwrap();
        assert!(bits(so.values()) == bits(&whole), "sweep {k}: observed");
        kept_so += usize::from(so.remade() < nb);
        m.observed_again(&mut so).unwrap();
        assert!(so.remade() == 0 && bits(so.values()) == bits(&whole), "sweep {k}: nothing changed");
        if k % 7 == 3 {
            // The same forecast made the other way, then back.
            m.observed_again(&mut st).unwrap();
            assert!(st.remade() == nb && bits(st.values()) == bits(&whole));
        }
    }
    assert!(m.periodic_cells() > 0 && kept_st > 10 && kept_so > 10, "{kept_st} {kept_so}");
    // Another map with the same stamps, a clone, a restored map, a change of components: every
    // block remade.
    let t = SimTime(4 * DAY_MS);
    let c = m.clone();
    c.predict_again(t, &mut st).unwrap();
    assert_eq!(st.remade(), nb);
    let mut other = cfg.build().unwrap();
    other.integrate(&demo_sweeps(1, 120, 40)[0]).unwrap();
    other.states_again(&mut kept_states, &mut states_made).unwrap();
    other.states(&mut states).unwrap();
    assert!(kept_states == states, "another map's states, read whole");
    let restored = crate::map::store::from_bytes(&crate::map::store::to_bytes(&m)).unwrap();
    restored.predict_again(t, &mut st).unwrap();
    assert_eq!(st.remade(), nb);
    m.predict_again(t, &mut st).unwrap();
    m.set_components(Components::Significant { alpha: 0.05 }).unwrap();
    m.predict_again(t, &mut st).unwrap();
    m.predict(t, &mut whole).unwrap();
    assert!(st.remade() == nb && bits(st.values()) == bits(&whole));
    assert!(m.predict_again(t, &mut Forecast::from_values(vec![0.0; 3])).is_err());
}

#[test]
fn renumbered_records_change_nothing_but_their_order() {
    let cfg = crate::map::MapConfig { size: [80, 60, 15], resolution: 0.2, ..Default::default() };
    let (mut plain, mut renumbered) = (cfg.build().unwrap(), cfg.build().unwrap());
    for (i, sweep) in demo_sweeps(2, 120, 40).iter().enumerate() {
        plain.integrate(sweep).unwrap();
        renumbered.integrate(sweep).unwrap();
        renumbered.renumber_records();
        assert_eq!(renumbered.digest(), plain.digest(), "after sweep {i}");
        assert_eq!(renumbered.digest_recomputed(), plain.digest(), "after sweep {i}");
        assert_eq!(
            (renumbered.histories(), renumbered.mixed_cells(), renumbered.memory_bytes()),
            (plain.histories(), plain.mixed_cells(), plain.memory_bytes()),
            "after sweep {i}"
        );
        let (mut a, mut b) = (vec![0.0; plain.geometry().len()], vec![0.0; plain.geometry().len()]);
        plain.predict(sweep.time, &mut a).unwrap();
        renumbered.predict(sweep.time, &mut b).unwrap();
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "after sweep {i}");
    }
    assert!(plain.mixed_cells() > 50);
    assert_eq!(crate::map::store::to_bytes(&renumbered), crate::map::store::to_bytes(&plain));
    // In the grid's linear order, histories come as 0, 1, 2, … and mixed records as 0, 1, 2, ….
    let g = *renumbered.geometry();
    let (mut next_h, mut next_m) = (0u32, 0u32);
    let (refs, free) = renumbered.records.history_refs();
    for i in 0..g.len() {
        let c = g.coords(i);
        let (b, l) = renumbered.locate(c[0], c[1], c[2]);
        let slot = match renumbered.block_of[b] {
            NONE => continue,
            bi => renumbered.blocks[bi as usize].1.slot[l],
        };
        match Records::history_of_slot(slot) {
            _ if slot == NONE => {}
            Some(h) => {
                assert!(h <= next_h, "history {h} before {next_h}");
                assert!(refs[h as usize] > 0);
                next_h = next_h.max(h + 1);
            }
            None => {
                assert_eq!(slot, next_m);
                next_m += 1;
            }
        }
    }
    assert_eq!(next_h as usize, refs.len() - free.len());
    assert_eq!(next_m as usize, renumbered.mixed_cells());
    // The free histories are the numbers after those in use, the lowest reused first.
    assert!(free.iter().rev().copied().eq(next_h..refs.len() as u32));
}

/// Sweeps given by ranges along a sensor's grid (`integrate_coded`) give the cells, states,
/// beliefs, counts and map bytes of their rays walked in full, whatever changed between two
/// sweeps from one origin: a few ranges, every range, returns dropped, rays reaching beyond the
/// remembered box, another grid, a sweep given by rays in between.
#[test]
fn coded_sweeps_are_their_rays() {
    use crate::world::{rays_from_ranges, RangeGrid, RANGE_DROPPED, RANGE_MAX};
    // A grid much larger than the room, so that the boxes counted are not the whole grid.
    let cfg = crate::map::MapConfig { size: [200, 150, 40], resolution: 0.2, ..Default::default() };
    let fov = crate::map::FieldOfView::band_90();
    let dirs = fov.directions(120, 40);
    let names = [true, false].map(|carve| RangeGrid::name_of(&dirs, fov.range, carve));
    assert_ne!(names[0], names[1]);
    let (mut m, mut reference) = (cfg.build().unwrap(), cfg.build().unwrap());
    let mut by_rays = 0;
    for (k, sweep) in demo_sweeps(3, 120, 40).iter().enumerate() {
        assert_eq!(sweep.rays.len(), dirs.len());
        let mut ranges: Vec<u16> = sweep
            .rays
            .iter()
            .map(|r| {
                let d = libm::sqrt((0..3).map(|a| r.end[a] as f64 - sweep.origin[a]).map(|v| v * v).sum::<f64>());
                if r.hit {
                    (d * 1000.0).round() as u16
                } else {
                    RANGE_MAX
                }
            })
            .collect();
        for (j, r) in ranges.iter_mut().enumerate() {
            match (j + 7 * k) % 97 {
                0 => *r = RANGE_DROPPED,
                // In the fourth round of the stops, rays beyond the box counted before.
                1 if k / 6 == 3 => *r = 60_000,
                2 => *r /= 2,
                3 => *r = RANGE_MAX,
                _ => {}
            }
            // Now and then every range changes (a noisy sensor).
            if k % 9 == 8 && *r < 50_000 {
                *r += 13;
            }
        }
        // Once, another grid (no-returns not carved).
        let carve = k != 27;
        let grid = RangeGrid::new(&dirs, fov.range, carve, names[usize::from(!carve)]);
        let belief = if k % 2 == 0 { Belief::Predicted } else { Belief::Observed };
        let rays = rays_from_ranges(sweep.origin, &dirs, &ranges, fov.range, carve);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let sa = if k == 13 || k == 29 {
            by_rays += 1;
            let keys = crate::world::ray_keys(&ranges, carve);
            m.integrate_keyed(&Sweep { rays: rays.clone(), ..sweep.clone() }, &keys, belief, |i, o, p| {
                a.push((i, o, p.to_bits()));
            })
        } else {
            m.integrate_coded((sweep.time, sweep.origin), &ranges, &grid, belief, |i, o, p| a.push((i, o, p.to_bits())))
        }
        .unwrap();
        // A clone has no memos: every ray walked.
        reference = reference.clone();
        let sb = reference
            .integrate_believing(&Sweep { rays, ..sweep.clone() }, belief, |i, o, p| b.push((i, o, p.to_bits())))
            .unwrap();
        assert_eq!(sa, sb, "sweep {k}");
        assert!(a == b, "sweep {k}: the cells seen differ");
    }
    let (answered, counted) = m.memos.answered();
    assert!(by_rays == 2 && answered >= 12 && counted >= 3, "{answered} sweeps brought up to date, {counted} counted");
    assert_eq!(crate::map::store::to_bytes(&m), crate::map::store::to_bytes(&reference));
    // A non-finite origin is refused.
    let grid = RangeGrid::new(&dirs, fov.range, true, names[0]);
    assert!(m
        .integrate_coded((SimTime(0), [f64::NAN, 1.0, 1.0]), &[1000], &grid, Belief::Observed, |_, _, _| {})
        .is_err());
}
