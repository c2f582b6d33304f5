//! `twin bench`: the speed and memory figures of the 4D map, each beside a straightforward
//! baseline run in the same process, so every figure is also a ratio. Each time is the median of
//! repeated runs. Wall-clock time is measured here, in the study layer, never in the library.
//! Three parts, run in turn: the map's kernels (memory, predict, integrate, gain), the office's
//! ground truth and sensor, the Planner in the office.

use serde::Serialize;
use std::time::Instant;
use twin::demo::{demo_times, Room, DEMO_STOPS};
use twin::kernel::{SimTime, HOUR_MS};
use twin::map::baseline::gain_naive;
use twin::map::fremen::Fremen;
use twin::map::{FieldOfView, InfoMap, Map4D, MapConfig, Ray, RayTree, Sweep};

#[derive(Serialize, Debug)]
pub struct Figures {
    pub plan_ms: f64,
    pub plan_naive_ms: f64,
    pub plan_candidates: usize,
    pub schedule_ms: f64,
    /// The same 48 plans with every gain walked again (no walk kept from plan to plan).
    pub schedule_walked_ms: f64,
    pub predict_ms: f64,
    pub predict_naive_ms: f64,
    pub integrate_ms: f64,
    pub integrate_naive_ms: f64,
    pub integrate_1thread_ms: f64,
    pub integrate_all_mixed_ms: f64,
    pub integrate_again_ms: f64,
    pub integrate_threads: usize,
    pub integrate_rays: usize,
    pub gain_ms: f64,
    pub gain_naive_ms: f64,
    pub gain_naive_rays: usize,
    pub gain_tree_nodes: usize,
    pub info_map_ms: f64,
    pub bytes_per_observed_cell: f64,
    pub bytes_per_unobserved_cell: f64,
    pub bytes_per_observed_cell_naive: f64,
    pub bytes_per_observed_cell_all_mixed: f64,
    pub learned_observed_cells: usize,
    pub learned_mixed_cells: usize,
    pub all_mixed_fraction: f64,
    pub truth_ms: f64,
    pub visible_ms: f64,
    pub run_truth_ms: f64,
    pub run_truth_scenes: u64,
    pub sweep_ms: f64,
    pub sweep_rays: usize,
    /// The sweep's rays cast on one thread, each testing first the box the ray before hit, and
    /// through the BVH alone.
    pub cast_ms: f64,
    pub cast_bvh_ms: f64,
    pub cells: usize,
    pub candidates: usize,
    pub order: usize,
    pub runs: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        f64::midpoint(v[n / 2 - 1], v[n / 2])
    }
}

fn time_ms(runs: usize, mut f: impl FnMut(usize)) -> f64 {
    f(0); // warm-up
    median(
        (0..runs)
            .map(|i| {
                let t = Instant::now();
                f(i + 1);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

/// One timed run, for figures too slow to repeat.
fn time_once(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64() * 1e3
}

/// A deterministic pseudo-random stream for the synthetic map (benchmarks only).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The deployment-sized map with every cell observed in both states: a pass of rays along x
/// (cells crossed free), one sweep whose rays end in every cell (all occupied), then passes of
/// rays along x ending at random cells, at random times.
fn full_map(cfg: &MapConfig, sweeps: usize) -> Map4D {
    let mut m = cfg.build().expect("bench config");
    let g = *m.geometry();
    let [nx, ny, nz] = g.dims;
    let mut rng = Lcg(42);
    let mut time = || SimTime((rng.next() * 7.0 * 24.0 * HOUR_MS as f64) as i64);
    let all: Vec<Ray> = (0..g.len()).map(|i| Ray { end: g.center(g.coords(i)).map(|v| v as f32), hit: true }).collect();
    let t = time();
    m.integrate(&Sweep { time: t, origin: g.center([0, 0, 0]), rays: all }).expect("bench sweep");
    let mut rng = Lcg(7);
    for k in 0..sweeps {
        let t = SimTime((rng.next() * 7.0 * 24.0 * HOUR_MS as f64) as i64);
        // Each row is its own one-ray sweep from the row's first cell.
        for z in 0..nz {
            for y in 0..ny {
                let o = g.center([0, y, z]);
                let x_end = if k == 0 { nx - 1 } else { (rng.next() * nx as f64) as u32 };
                let e = g.center([x_end, y, z]);
                let ray = Ray { end: e.map(|v| v as f32), hit: k > 0 && rng.next() < 0.7 };
                m.integrate(&Sweep { time: t, origin: o, rays: vec![ray] }).expect("bench sweep");
            }
        }
    }
    m
}

/// Every figure, the three parts side by side in one run (`runs` repetitions each, at least 3).
pub fn run(runs: usize) -> Figures {
    let runs = runs.max(3);
    let m = map_part(runs);
    let o = office_part(runs);
    let p = planning_part(runs);
    Figures {
        plan_ms: p.plan_ms,
        plan_naive_ms: p.plan_naive_ms,
        plan_candidates: p.plan_candidates,
        schedule_ms: p.schedule_ms,
        schedule_walked_ms: p.schedule_walked_ms,
        truth_ms: o.truth_ms,
        visible_ms: o.visible_ms,
        run_truth_ms: o.run_truth_ms,
        run_truth_scenes: o.run_truth_scenes,
        sweep_ms: o.sweep_ms,
        sweep_rays: o.sweep_rays,
        cast_ms: o.cast_ms,
        cast_bvh_ms: o.cast_bvh_ms,
        predict_ms: m.predict_ms,
        predict_naive_ms: m.predict_naive_ms,
        integrate_ms: m.integrate_ms,
        integrate_naive_ms: m.integrate_naive_ms,
        integrate_1thread_ms: m.integrate_1thread_ms,
        integrate_all_mixed_ms: m.integrate_all_mixed_ms,
        integrate_again_ms: m.integrate_again_ms,
        integrate_threads: m.integrate_threads,
        integrate_rays: m.integrate_rays,
        gain_ms: m.gain_ms,
        gain_naive_ms: m.gain_naive_ms,
        gain_naive_rays: m.gain_naive_rays,
        gain_tree_nodes: m.gain_tree_nodes,
        info_map_ms: m.info_map_ms,
        bytes_per_observed_cell: m.bytes_per_observed_cell,
        bytes_per_unobserved_cell: m.bytes_per_unobserved_cell,
        bytes_per_observed_cell_naive: m.bytes_per_observed_cell_naive,
        bytes_per_observed_cell_all_mixed: m.bytes_per_observed_cell_all_mixed,
        learned_observed_cells: m.learned_observed_cells,
        learned_mixed_cells: m.learned_mixed_cells,
        all_mixed_fraction: m.all_mixed_fraction,
        cells: m.cells,
        candidates: m.candidates,
        order: m.order,
        runs,
    }
}

/// The map's kernels' figures.
struct MapPart {
    predict_ms: f64,
    predict_naive_ms: f64,
    integrate_ms: f64,
    integrate_naive_ms: f64,
    integrate_1thread_ms: f64,
    integrate_all_mixed_ms: f64,
    integrate_again_ms: f64,
    integrate_threads: usize,
    integrate_rays: usize,
    gain_ms: f64,
    gain_naive_ms: f64,
    gain_naive_rays: usize,
    gain_tree_nodes: usize,
    info_map_ms: f64,
    bytes_per_observed_cell: f64,
    bytes_per_unobserved_cell: f64,
    bytes_per_observed_cell_naive: f64,
    bytes_per_observed_cell_all_mixed: f64,
    learned_observed_cells: usize,
    learned_mixed_cells: usize,
    all_mixed_fraction: f64,
    cells: usize,
    candidates: usize,
    order: usize,
}

/// The office's ground truth and sensor.
struct OfficePart {
    truth_ms: f64,
    visible_ms: f64,
    run_truth_ms: f64,
    run_truth_scenes: u64,
    sweep_ms: f64,
    sweep_rays: usize,
    cast_ms: f64,
    cast_bvh_ms: f64,
}

/// The Planner in the office.
struct PlanningPart {
    plan_ms: f64,
    plan_naive_ms: f64,
    plan_candidates: usize,
    schedule_ms: f64,
    schedule_walked_ms: f64,
}

/// The built-in office and its real week, as a run reads them.
fn office() -> (twin::world::World, twin::world::activity::Activity) {
    let world = twin::world::World::builtin();
    let seeds = twin::kernel::Seeds::new(1);
    let activity = twin::world::activity::Activity::parse_ww(
        twin::world::activity::WITHAM_JULY_TEXT,
        "witham-july",
        &world.file,
        &mut seeds.stream(twin::kernel::streams::ACTIVITY),
    )
    .expect("the built-in week");
    (world, activity)
}

/// The gain's baseline rays: 360 × 91 directions.
fn gain_naive_dirs() -> Vec<[f64; 3]> {
    FieldOfView::band_90().directions(360, 91)
}

/// Memory, predict, integrate and gain of the deployment-sized map.
#[expect(clippy::too_many_lines, reason = "the map's kernels each beside its baseline, in the order printed")]
fn map_part(runs: usize) -> MapPart {
    let cfg = MapConfig::default();
    let geom = cfg.geometry().expect("default geometry");
    let n = geom.len();

    // Two maps of the deployment's size: `learned`, the demo room observed from its six stops
    // every two hours for three days (what a robot's map looks like: most cells seen in one
    // state only); `full`, every cell observed in both states at random (the worst case).
    let empty = cfg.build().expect("default map").memory_bytes();
    let scene = Room::builtin();
    let fov = FieldOfView::band_90();
    let mut learned = cfg.build().unwrap();
    let ldirs = fov.directions(fov.steps_for(40_000).0, fov.steps_for(40_000).1);
    for t in demo_times(3) {
        for s in DEMO_STOPS {
            learned.integrate(&scene.sweep([s[0], s[1], fov.height], t, &fov, &ldirs)).unwrap();
        }
    }
    let full = full_map(&cfg, 4);
    assert_eq!(full.observed_cells(), n);
    let bytes_per_observed_cell = (learned.memory_bytes() - empty) as f64 / learned.observed_cells() as f64;
    let bytes_per_observed_cell_all_mixed = (full.memory_bytes() - empty) as f64 / n as f64;
    let bytes_per_unobserved_cell = empty as f64 / n as f64;
    // The naive layout: a dense array of f64 learners, one per cell (sums of both kinds).
    let k = full.periods().len();
    let bytes_per_observed_cell_naive = (std::mem::size_of::<Fremen>() + 2 * k * 16) as f64;

    let mut out = vec![0.0f32; n];
    let predict_ms = time_ms(runs, |i| {
        full.predict(SimTime(i as i64 * 977 * 1000), &mut out).unwrap();
        std::hint::black_box(&out);
    });
    let naive = twin::map::baseline::naive_cells(&full);
    let predict_naive_ms = time_ms(runs, |i| {
        twin::map::baseline::predict_naive(&naive, SimTime(i as i64 * 977 * 1000), &mut out);
        std::hint::black_box(&out);
    });

    // Integrate: one 100,000-ray sweep of the demo room into the learned map, and into the full one.
    let (pan, tilt) = fov.steps_for(100_000);
    let dirs = fov.directions(pan, tilt);
    let origin = [7.0, 6.0, fov.height];
    let sweep = scene.sweep(origin, SimTime::from_hours(10), &fov, &dirs);
    // The sweep is taken again at another hour each run (the clock is all that changes, so
    // nothing but `integrate` is timed), the map's memory of earlier sweeps forgotten before
    // each, so that every ray is walked.
    let mut worst = full.clone();
    let mut s = sweep.clone();
    let integrate_all_mixed_ms = time_ms(runs, |i| {
        s.time = SimTime::from_hours(10 + i as i64);
        worst.forget_sweeps();
        std::hint::black_box(worst.integrate(&s).unwrap());
    });
    drop(worst);
    let mut m = learned.clone();
    let integrate_ms = time_ms(runs, |i| {
        s.time = SimTime::from_hours(10 + i as i64);
        m.forget_sweeps();
        std::hint::black_box(m.integrate(&s).unwrap());
    });
    // The same rays again from their origin, remembered: only the cells' updates.
    let integrate_again_ms = time_ms(runs, |i| {
        s.time = SimTime::from_hours(50 + i as i64);
        std::hint::black_box(m.integrate(&s).unwrap());
    });
    let integrate_threads = twin::host::worker_threads();
    m.set_threads(1);
    let integrate_1thread_ms = time_ms(runs, |i| {
        s.time = SimTime::from_hours(100 + i as i64);
        m.forget_sweeps();
        std::hint::black_box(m.integrate(&s).unwrap());
    });
    let integrate_naive_ms = time_ms(runs.min(5), |i| {
        std::hint::black_box(twin::map::baseline::integrate_naive(&geom, &sweep, SimTime::from_hours(10 + i as i64)));
    });

    // Gain: one location on the predicted map of the demo scene, learned over two days.
    let mut demo = cfg.build().unwrap();
    let ddirs = fov.directions(240, 61);
    for (i, t) in demo_times(2).into_iter().enumerate() {
        for (j, s) in DEMO_STOPS.iter().enumerate() {
            if (i + j) % 2 == 0 {
                demo.integrate(&scene.sweep([s[0], s[1], fov.height], t, &fov, &ddirs)).unwrap();
            }
        }
    }
    demo.predict(SimTime::from_hours(24 * 3 + 11), &mut out).unwrap();
    let mut info = InfoMap::default();
    let tree = RayTree::new(&geom, &fov).unwrap();
    let info_map_ms = time_ms(runs, |_| tree.info_map(&out, fov.occupied_threshold, &mut info));
    let gain_ms = time_ms(runs * 3, |i| {
        let x = 5.0 + (i % 5) as f64 * 0.5;
        std::hint::black_box(tree.gain(&info, [x, 6.0, fov.height]).expect("the tree's own map"));
    });
    let gdirs = gain_naive_dirs();
    let mut stamp = Vec::new();
    let gain_naive_ms = time_ms(runs, |i| {
        let x = 5.0 + (i % 5) as f64 * 0.5;
        std::hint::black_box(gain_naive(&geom, &out, &fov, &gdirs, [x, 6.0, fov.height], &mut stamp, i as u32 + 1));
    });

    MapPart {
        predict_ms,
        predict_naive_ms,
        integrate_ms,
        integrate_naive_ms,
        integrate_1thread_ms,
        integrate_all_mixed_ms,
        integrate_again_ms,
        integrate_threads,
        integrate_rays: sweep.rays.len(),
        gain_ms,
        gain_naive_ms,
        gain_naive_rays: gdirs.len(),
        gain_tree_nodes: tree.len(),
        info_map_ms,
        bytes_per_observed_cell,
        bytes_per_unobserved_cell,
        bytes_per_observed_cell_naive,
        bytes_per_observed_cell_all_mixed,
        learned_observed_cells: learned.observed_cells(),
        learned_mixed_cells: learned.mixed_cells(),
        all_mixed_fraction: full.mixed_cells() as f64 / n as f64,
        cells: n,
        candidates: k,
        order: full.order(),
    }
}

/// The office's ground truth (of the grid, the visible truth, a whole run's) and one sweep.
fn office_part(runs: usize) -> OfficePart {
    // The office world: ground truth of the whole grid, and a synthetic 100,000-ray sweep.
    let (world, activity) = office();
    let seeds = twin::kernel::Seeds::new(1);
    let office_geom = twin::map::GridGeometry::new([-5.5, 1.0, -0.1], 0.1, [160, 120, 30]).unwrap();
    let busy = SimTime(24 * HOUR_MS + 11 * HOUR_MS);
    let mut truth = Vec::new();
    let truth_ms = time_ms(runs, |_| {
        let scene = world.scene_at(&activity, busy);
        scene.voxelize(&office_geom, &mut truth);
        std::hint::black_box(&truth);
    });
    // The experiment's ground truth (`twin::experiment::metrics`): the visible truth of one
    // scene, and the whole of one 5-day run's (the dynamic cells over its 480 slots, then both
    // maps scored at every slot on the cells both observed; the robots' own per-scene truths
    // during the run cost the same per scene).
    let cfg = twin::experiment::Config::default();
    let rgeom = cfg.map.geometry().unwrap();
    let mut vis = Vec::new();
    let visible_ms = time_ms(runs, |_| {
        world.scene_at(&activity, busy).voxelize(&rgeom, &mut truth);
        twin::experiment::metrics::visible_truth(&truth, &rgeom, &mut vis);
        std::hint::black_box(&vis);
    });
    let times: Vec<SimTime> = (0..480).map(|k| SimTime(k * 15 * 60_000)).collect();
    let mut maps =
        [twin::experiment::metrics::SlotMaps::new(rgeom.len()), twin::experiment::metrics::SlotMaps::new(rgeom.len())];
    let p: Vec<f32> = (0..rgeom.len()).map(|i| if i % 7 == 0 { 0.9 } else { 0.1 }).collect();
    for m in &mut maps {
        m.first_seen = (0..rgeom.len()).map(|i| (i % 200) as u32).collect();
        for &t in &times {
            m.push(t, &p);
        }
    }
    let mut run_scenes = 0u64;
    let run_truth_ms = time_ms(runs.min(3), |_| {
        let (dynamic, a) = twin::experiment::metrics::dynamic_cells(&world, &activity, &rgeom, &times);
        let (scores, b) =
            twin::experiment::metrics::score_slots(&world, &activity, &rgeom, &dynamic, &[&maps[0], &maps[1]]);
        run_scenes = a + b;
        std::hint::black_box(scores);
    });
    let sensor = twin::world::DepthSensor::default();
    let (sp, stt) = sensor.fov.steps_for(sensor.rays);
    let sdirs = sensor.fov.directions(sp, stt);
    let scene = world.scene_at(&activity, busy);
    let mut srng = seeds.stream("robot.sensor");
    let sweep_ms = time_ms(runs, |_| {
        std::hint::black_box(sensor.sweep(&scene, [4.5, 6.5], busy, &sdirs, &mut srng));
    });

    let o = sensor.origin([4.5, 6.5]);
    let range = sensor.fov.range;
    let cast_ms = time_ms(runs, |_| {
        let culled = twin::world::cull::Culled::new(&scene, o, range);
        for d in &sdirs {
            std::hint::black_box(culled.cast(*d));
        }
    });
    let cast_bvh_ms = time_ms(runs, |_| {
        for d in &sdirs {
            std::hint::black_box(scene.cast(o, *d, range));
        }
    });
    OfficePart {
        truth_ms,
        visible_ms,
        run_truth_ms,
        run_truth_scenes: run_scenes,
        sweep_ms,
        sweep_rays: sdirs.len(),
        cast_ms,
        cast_bvh_ms,
    }
}

/// A plan and a day's schedule in the office, beside the plan with every gain cast ray by ray.
fn planning_part(runs: usize) -> PlanningPart {
    let (world, activity) = office();
    let seeds = twin::kernel::Seeds::new(1);
    let sensor = twin::world::DepthSensor::default();
    let gdirs = gain_naive_dirs();
    // Planning in the office: a map from 60 sweeps at random free locations and times, then one
    // plan (predict, information map, E of every candidate, greedy choice), and a day's schedule
    // (48 plans). Baseline: the same plan with every candidate's gain cast ray by ray.
    let ocfg = twin::experiment::Config::default();
    let omap_geom = ocfg.map.geometry().unwrap();
    let mut omap = ocfg.map.build().unwrap();
    let o = &world.file.office;
    let nav = twin::robot::nav::NavMap::new(world.statics(), o.min, o.max, 0.1, 0.35);
    let reach = twin::explore::ReachabilityMap::new(o.min, o.max, 0.5, &nav);
    let free: Vec<usize> = (0..reach.len()).filter(|&i| reach.p(i) > 0.0).collect();
    let mut prng = seeds.stream("bench.plan");
    let pdirs = sensor.fov.directions(sensor.fov.steps_for(40_000).0, sensor.fov.steps_for(40_000).1);
    for _ in 0..60 {
        let c = reach.center(free[prng.below(0, free.len() as i64) as usize]);
        let t = SimTime((prng.unit() * 5.0 * 24.0 * HOUR_MS as f64) as i64);
        let scene = world.scene_at(&activity, t);
        omap.integrate(&sensor.sweep(&scene, c, t, &pdirs, &mut prng)).unwrap();
    }
    let otree = RayTree::new(&omap_geom, &sensor.fov).unwrap();
    let planner =
        twin::explore::Planner { tree: &otree, height: sensor.fov.height, config: Default::default(), weights: None };
    let threads = twin::host::worker_threads();
    let mut opred = vec![0.0f32; omap_geom.len()];
    let mut oinfo = InfoMap::default();
    // A plan with every gain walked (`last` None), or with the walks kept in `last` brought up to
    // date, as a robot plans.
    let mut plan_at = |t: SimTime, last: Option<&mut twin::explore::LastGains>| {
        omap.predict(t, &mut opred).unwrap();
        planner
            .plan_on_reusing(&opred, sensor.fov.occupied_threshold, &mut oinfo, &reach, threads, last)
            .expect("the tree's own map")
    };
    let plan_ms = time_ms(runs, |i| {
        std::hint::black_box(plan_at(SimTime(5 * 24 * HOUR_MS + i as i64 * 15 * 60_000), None));
    });
    let mut schedule = |keep: bool| {
        let mut last = twin::explore::LastGains::default();
        let plans: Vec<_> =
            (0..48).map(|s| plan_at(SimTime(5 * 24 * HOUR_MS + s * 30 * 60_000), keep.then_some(&mut last))).collect();
        (plans, last.walked)
    };
    let schedule_walked_ms = time_once(|| {
        std::hint::black_box(schedule(false));
    });
    let (mut kept, mut walked) = (None, 0);
    let schedule_ms = time_once(|| {
        let (plans, w) = schedule(true);
        (kept, walked) = (Some(plans), w);
    });
    // Kept or walked, the same plans.
    assert_eq!(kept, Some(schedule(false).0), "the schedule's plans with the walks kept differ");
    assert_eq!(walked, free.len() as u64, "a schedule walks each candidate once, its first plan");
    let plan_naive_ms = time_once(|| {
        std::hint::black_box(planner.plan_naive(&omap_geom, &opred, &sensor.fov, &gdirs, &reach));
    });

    PlanningPart { plan_ms, plan_naive_ms, plan_candidates: free.len(), schedule_ms, schedule_walked_ms }
}

/// The figures as a Markdown table, each beside its baseline and the ratio.
pub fn table(f: &Figures) -> String {
    let mut out = String::new();
    let mut line = |l: String| {
        out.push_str(&l);
        out.push('\n');
    };
    let ratio = |a: f64, b: f64| if a > 0.0 { b / a } else { f64::NAN };
    line("| figure | ours | baseline | baseline / ours | target |".into());
    line("|---|---:|---:|---:|---:|".into());
    line(format!(
        "| predict, {} cells, order {}, {} candidates (ms) | {:.3} | {:.3} | {:.1}× | ≤ 2 |",
        f.cells,
        f.order,
        f.candidates,
        f.predict_ms,
        f.predict_naive_ms,
        ratio(f.predict_ms, f.predict_naive_ms)
    ));
    line(format!(
        "| integrate, one sweep of {} rays into the learned room, {} threads (ms) | {:.3} | {:.3} | {:.1}× | ≤ 10 |",
        f.integrate_rays,
        f.integrate_threads,
        f.integrate_ms,
        f.integrate_naive_ms,
        ratio(f.integrate_ms, f.integrate_naive_ms)
    ));
    for (what, ms) in [
        ("the same on one thread", f.integrate_1thread_ms),
        ("the same into a map of cells all seen in both states", f.integrate_all_mixed_ms),
        ("the same rays again from their origin, remembered (only the cells' updates)", f.integrate_again_ms),
    ] {
        let (naive, r) = (f.integrate_naive_ms, ratio(ms, f.integrate_naive_ms));
        line(format!("| integrate, {what} (ms) | {ms:.3} | {naive:.3} | {r:.1}× | |"));
    }
    line(format!(
        "| gain, one location ({} tree nodes; baseline {} rays) (ms) | {:.4} | {:.3} | {:.1}× | ≤ 0.3 |",
        f.gain_tree_nodes,
        f.gain_naive_rays,
        f.gain_ms,
        f.gain_naive_ms,
        ratio(f.gain_ms, f.gain_naive_ms)
    ));
    line(format!("| information map of a predicted grid, once per plan (ms) | {:.3} | | | |", f.info_map_ms));
    line(format!(
        "| bytes per observed cell, learned room ({} cells, {} seen in both states) | {:.1} | {:.1} | {:.1}× | ≤ 200 |",
        f.learned_observed_cells,
        f.learned_mixed_cells,
        f.bytes_per_observed_cell,
        f.bytes_per_observed_cell_naive,
        ratio(f.bytes_per_observed_cell, f.bytes_per_observed_cell_naive)
    ));
    line(format!(
        "| bytes per observed cell, {:.1} % of cells seen in both states | {:.1} | {:.1} | {:.1}× | |",
        100.0 * f.all_mixed_fraction,
        f.bytes_per_observed_cell_all_mixed,
        f.bytes_per_observed_cell_naive,
        ratio(f.bytes_per_observed_cell_all_mixed, f.bytes_per_observed_cell_naive)
    ));
    line(format!("| bytes per never-observed cell | {:.3} | | | ≤ 1 |", f.bytes_per_unobserved_cell));
    line(format!(
        "| one plan, {} candidates of the office ({} threads; baseline: one thread, rays cast one by one) (ms) | {:.1} | {:.0} | {:.0}× | ≤ 50 |",
        f.plan_candidates,
        twin::host::worker_threads(),
        f.plan_ms,
        f.plan_naive_ms,
        ratio(f.plan_ms, f.plan_naive_ms)
    ));
    line(format!(
        "| a day's schedule, 48 plans, the walks kept from plan to plan (baseline: every gain walked) (ms) | {:.0} | {:.0} | {:.1}× | ≤ 2000 |",
        f.schedule_ms,
        f.schedule_walked_ms,
        ratio(f.schedule_ms, f.schedule_walked_ms)
    ));
    line(format!("| ground truth of the whole grid, office at 11:00 (ms) | {:.3} | | | ≤ 20 |", f.truth_ms));
    line(format!(
        "| visible truth of one scene (voxelized, then free and surface cells) (ms) | {:.3} | | | |",
        f.visible_ms
    ));
    line(format!(
        "| the whole ground truth of a 5-day run after it: dynamic cells over 480 slots and both maps scored on their common cells ({} scenes voxelized) (ms) | {:.0} | | | ≤ 6000 |",
        f.run_truth_scenes, f.run_truth_ms
    ));
    line(format!(
        "| synthetic sweep of {} rays in the office, parry3d (ms) | {:.3} | | | ≤ 20 |",
        f.sweep_rays, f.sweep_ms
    ));
    line(format!(
        "| its rays cast on one thread against the boxes within range, binned by direction, the bins built included (baseline: the BVH) (ms) | {:.1} | {:.1} | {:.2}× | |",
        f.cast_ms,
        f.cast_bvh_ms,
        ratio(f.cast_ms, f.cast_bvh_ms)
    ));
    line(format!("(median of {} runs each; release build)", f.runs));
    out
}
