//! `twin run`: the main job, the paper's experiment. Both strategies (ST plans on the map predicted
//! for the slot, SO on the last observed map) run in the same office timeline, five business days
//! by default; the report (`report.md`, `summary.json`, CSVs, PNG plots) goes to `--out`.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;
use twin::experiment::report::{day_of, Analysis};
use twin::experiment::{run_experiment, Config, Strategy};
use twin::world::World;
use viewers::{hour_bars, line_plot, Series, SO_COLOR, ST_COLOR};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Which {
    St,
    So,
    Both,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// A TOML config file (every key optional; see `twin::experiment::config`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The master seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Days to run from Monday (overrides the config; weekends included as they fall).
    #[arg(long)]
    pub days: Option<i64>,
    /// Which strategies to run.
    #[arg(long, value_enum, default_value = "both")]
    pub strategy: Which,
    /// An activity file in the real database's format, e.g. ../shared/data/witham_wharf/ww_july.txt.
    #[arg(long)]
    pub activity: Option<PathBuf>,
    /// Output directory (default: runs/<config name, or "default">).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(a: &RunArgs) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    if let Some(s) = a.seed {
        cfg.experiment.seed = s;
    }
    if let Some(d) = a.days {
        cfg.experiment.days = d;
    }
    if let Some(p) = &a.activity {
        cfg.experiment.activity = Some(p.clone());
    }
    let source = a.config.as_ref().map_or("command line".to_string(), |p| p.display().to_string());
    cfg.validate(&source)?;
    let name = a
        .config
        .as_ref()
        .and_then(|p| p.file_stem())
        .map_or("default".to_string(), |s| s.to_string_lossy().into_owned());
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&name));
    let strategies = match a.strategy {
        Which::St => vec![Strategy::St],
        Which::So => vec![Strategy::So],
        Which::Both => vec![Strategy::St, Strategy::So],
    };

    let wall = Instant::now();
    let world = World::new(cfg.world_file()?);
    let activity = cfg.activity(&world)?;
    let bar = ProgressBar::new(1);
    if std::io::stderr().is_terminal() {
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} slots ({eta} left)").unwrap(),
        );
    } else {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    let results = run_experiment(&cfg, &world, &activity, &strategies, |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    })?;
    bar.finish_and_clear();
    let wall_s = wall.elapsed().as_secs_f64();

    let analysis = Analysis::new(&results, cfg.experiment.days, wall_s);
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let color = |s: Strategy| if s == Strategy::St { ST_COLOR } else { SO_COLOR };
    let changes: Vec<Series> = results
        .iter()
        .map(|r| Series {
            name: r.strategy.name(),
            points: r.record.tours.iter().map(|t| (day_of(t.start), t.changes as f64)).collect(),
            color: color(r.strategy),
        })
        .collect();
    let errors: Vec<Series> = results
        .iter()
        .map(|r| Series {
            name: r.strategy.name(),
            points: r.record.errors.iter().map(|e| (day_of(e.time), 100.0 * e.error())).collect(),
            color: color(r.strategy),
        })
        .collect();
    let by_hour = analysis.tours_by_hour();
    let bars: Vec<(&str, [usize; 24], _)> = by_hour.iter().map(|(s, h)| (s.name(), *h, color(*s))).collect();
    line_plot(
        &out.join("changes_per_tour.png"),
        "Changes observed per tour (Fig. 3)",
        "day",
        "cells changed",
        &changes,
    )
    .map_err(anyhow::Error::msg)?;
    line_plot(&out.join("model_error.png"), "Model error (Fig. 6)", "day", "error (% of observed cells)", &errors)
        .map_err(anyhow::Error::msg)?;
    hour_bars(&out.join("tours_by_hour.png"), "Tours by hour of the day", "tours", &bars)
        .map_err(anyhow::Error::msg)?;
    let plots = [
        ("changes_per_tour.png", "changes observed per tour over time"),
        ("model_error.png", "model error over time"),
        ("tours_by_hour.png", "tours by hour of the day"),
    ];
    let title = format!(
        "{}: {} day{}, seed {}, activity {}",
        world.file.office.name,
        cfg.experiment.days,
        if cfg.experiment.days == 1 { "" } else { "s" },
        cfg.experiment.seed,
        cfg.experiment.activity.as_ref().map_or("generated office life".to_string(), |p| p.display().to_string())
    );
    analysis.write(&out, &title, &plots).with_context(|| format!("{}: cannot write the report", out.display()))?;
    // Each robot's events and map, and the MCAP log (every event and sweep of every robot, merged
    // in time order, ST before SO at a tie, with the map's configuration for replays), written
    // side by side: each file is the same whatever the order they are written in.
    let mcap_path = out.join("run.mcap");
    std::thread::scope(|scope| -> Result<()> {
        let mut jobs = Vec::new();
        for r in &results {
            let out = &out;
            jobs.push(scope.spawn(move || -> Result<()> {
                let tag = r.strategy.name().to_lowercase();
                let events = out.join(format!("events_{tag}.json"));
                std::fs::write(&events, serde_json::to_string_pretty(&r.events)?)
                    .with_context(|| format!("{}: cannot write", events.display()))?;
                if let Some(map) = &r.map {
                    twin::map::store::save(map, &out.join(format!("map_{tag}.t4d")))?;
                }
                Ok(())
            }));
        }
        jobs.push(scope.spawn(|| write_rrd(&out.join("run.rrd"), &cfg, &world, &activity, &results)));
        write_log(&mcap_path, &cfg, &world, &results)?;
        for j in jobs {
            j.join().expect("a writer thread panicked")?;
        }
        Ok(())
    })?;
    if !viewers::fonts_found() {
        eprintln!("note: no DejaVu Sans font found; the plots have no text");
    }

    println!("{title}");
    for d in analysis.day_rows() {
        let pct = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{:.2} %", 100.0 * v));
        println!(
            "day {}: error ST {} SO {} (p = {}), changes ST {} SO {}",
            d.day,
            pct(d.st_error),
            pct(d.so_error),
            d.p_value.map_or("–".into(), |p| format!("{p:.3}")),
            d.st_changes.map_or("–".into(), |c| c.to_string()),
            d.so_changes.map_or("–".into(), |c| c.to_string())
        );
    }
    for r in &results {
        let s = &r.summary;
        println!(
            "{}: {} tours, {} sweeps, {} goals blocked ({} failed), {} cells observed",
            r.strategy.name(),
            s.tours,
            s.sweeps,
            s.blocked,
            s.failed_goals,
            s.cells_observed
        );
    }
    println!("report in {}, every event in {} ({:.1} s)", out.join("report.md").display(), mcap_path.display(), wall_s);
    Ok(())
}

/// Writes `run.mcap`: the configuration the replay needs, then every event and sweep.
fn write_log(
    path: &std::path::Path,
    cfg: &Config,
    world: &World,
    results: &[twin::experiment::report::StrategyResult],
) -> Result<()> {
    let mut log = events::mcap_log::McapLog::create(path)?;
    let config = std::collections::BTreeMap::from([
        ("map".to_string(), serde_json::to_string(&cfg.map)?),
        ("sensor_fov".to_string(), serde_json::to_string(&cfg.robot.sensor.fov)?),
        ("seed".to_string(), cfg.experiment.seed.to_string()),
        ("days".to_string(), cfg.experiment.days.to_string()),
    ]);
    log.write_metadata("twin.config", config)?;
    // (time, robot, order within the robot, what): an event index or a sweep index.
    let mut items: Vec<(twin::kernel::SimTime, usize, usize, Result<usize, usize>)> = Vec::new();
    for (k, r) in results.iter().enumerate() {
        let mut order = 0;
        let mut sweeps = r.sweeps.iter().enumerate().peekable();
        for (i, e) in r.events.iter().enumerate() {
            while let Some((j, _)) = sweeps.next_if(|(_, s)| s.0 <= i) {
                items.push((r.sweeps[j].1, k, order, Err(j)));
                order += 1;
            }
            items.push((e.time(), k, order, Ok(i)));
            order += 1;
        }
        for (j, s) in sweeps {
            items.push((s.1, k, order, Err(j)));
            order += 1;
        }
    }
    items.sort_by_key(|&(t, k, o, _)| (t, k, o));
    for (_, k, _, what) in items {
        let r = &results[k];
        let robot = r.strategy.name().to_lowercase();
        match what {
            Ok(i) => log.write(&format!("/{robot}/events"), &r.events[i])?,
            Err(j) => log.write_sweep(&format!("/{robot}/sweeps"), r.sweeps[j].1, &r.sweeps[j].2)?,
        }
    }
    write_foxglove(&mut log, cfg, world, results)?;
    log.finish()?;
    Ok(())
}

/// Foxglove's channels, for people: each robot's pose and frame, the events as a text log, the
/// map's occupied cells at every digest (static green, periodic red), the reachability map at
/// every tour.
fn write_foxglove<W: std::io::Write + std::io::Seek>(
    log: &mut events::mcap_log::McapLog<W>,
    cfg: &Config,
    world: &World,
    results: &[twin::experiment::report::StrategyResult],
) -> Result<()> {
    use twin::experiment::Event;
    use viewers::foxglove as fg;
    let geom = cfg.map.geometry()?;
    let dock = world.file.office.dock;
    let (pose_s, tf_s, log_s, scene_s, grid_s) = (
        fg::pose_in_frame_schema(),
        fg::frame_transform_schema(),
        fg::log_schema(),
        fg::scene_update_schema(),
        fg::grid_schema(),
    );
    for r in results {
        let robot = r.strategy.name().to_lowercase();
        let pose = |log: &mut events::mcap_log::McapLog<W>,
                    t: twin::kernel::SimTime,
                    x: f64,
                    y: f64,
                    yaw: f64|
         -> Result<()> {
            log.write_json(
                &format!("/{robot}/robot"),
                "foxglove.PoseInFrame",
                &pose_s,
                t,
                &fg::pose_in_frame(t.ms(), x, y, yaw),
            )?;
            let child = format!("{robot}/base_link");
            log.write_json(
                "/tf",
                "foxglove.FrameTransform",
                &tf_s,
                t,
                &fg::frame_transform(t.ms(), "map", &child, x, y, yaw),
            )?;
            Ok(())
        };
        let mut heading = dock[2].to_radians();
        let mut target = [dock[0], dock[1]];
        for e in &r.events {
            let t = e.time();
            match e {
                Event::NavigationStarted { from, to, .. } => {
                    heading = (to[1] - from[1]).atan2(to[0] - from[0]);
                    target = *to;
                    pose(log, t, from[0], from[1], heading)?;
                }
                Event::NavigationEnded { success: true, .. } => pose(log, t, target[0], target[1], heading)?,
                Event::Docked { .. } => pose(log, t, dock[0], dock[1], dock[2].to_radians())?,
                _ => {}
            }
            let warning = matches!(
                e,
                Event::GoalBlocked { .. } | Event::GoalsDropped { .. } | Event::NavigationEnded { success: false, .. }
            );
            let text = serde_json::to_string(e)?;
            log.write_json("/log", "foxglove.Log", &log_s, t, &fg::log(t.ms(), &robot, &text, warning))?;
        }
        for (t, cells) in &r.snapshots {
            let centres: Vec<([f64; 3], bool)> = cells.iter().map(|(c, p)| (geom.center(*c), *p)).collect();
            let msg = fg::scene_update(t.ms(), &format!("{robot}/map"), &centres, geom.resolution);
            log.write_json(&format!("/{robot}/map"), "foxglove.SceneUpdate", &scene_s, *t, &msg)?;
        }
        let g = &r.reach_grid;
        for (t, p) in &r.reach_snapshots {
            let msg = fg::grid(t.ms(), g.origin, g.resolution, g.dims[0], "p_reach", p);
            log.write_json(&format!("/{robot}/reachability"), "foxglove.Grid", &grid_s, *t, &msg)?;
        }
    }
    Ok(())
}

/// Writes `run.rrd`, the Rerun recording of the run (see `viewers::rerun_sink`).
fn write_rrd(
    path: &std::path::Path,
    cfg: &Config,
    world: &World,
    activity: &twin::world::activity::Activity,
    results: &[twin::experiment::report::StrategyResult],
) -> Result<()> {
    use twin::experiment::Event;
    use viewers::rerun_sink::RerunRecording;
    let e = |m: String| anyhow::anyhow!(m);
    let rr = RerunRecording::create(path).map_err(e)?;
    let shape = |b: &twin::world::Placed| {
        let (lo, hi) = b.aabb();
        ([0, 1, 2].map(|i| ((lo[i] + hi[i]) / 2.0) as f32), [0, 1, 2].map(|i| ((hi[i] - lo[i]) / 2.0) as f32))
    };
    rr.at(0, Some(0), None);
    let statics = world.statics();
    rr.office(&statics.iter().map(shape).collect::<Vec<_>>()).map_err(e)?;
    let slot_ms = cfg.experiment.slot_minutes as i64 * 60_000;
    let slots = cfg.experiment.days * 24 * 60 / cfg.experiment.slot_minutes as i64;
    for s in 0..slots {
        let t = twin::kernel::SimTime(s * slot_ms);
        rr.at(t.ms(), Some(s), None);
        let boxes = world.boxes_at(activity, t);
        rr.objects(&boxes[statics.len()..].iter().map(shape).collect::<Vec<_>>()).map_err(e)?;
    }
    let geom = cfg.map.geometry()?;
    let fov = cfg.robot.sensor.fov;
    for r in results {
        let robot = r.strategy.name().to_lowercase();
        let (mut tour, mut path): (i64, Vec<[f32; 3]>) = (0, Vec::new());
        let mut target = [0.0f64; 2];
        for ev in &r.events {
            let t = ev.time();
            rr.at(t.ms(), Some(t.ms() / slot_ms), Some(tour));
            match ev {
                Event::PlanMade { .. } => {
                    tour += 1;
                    path.clear();
                    rr.at(t.ms(), None, Some(tour));
                }
                Event::NavigationStarted { from, to, .. } => {
                    target = *to;
                    path.push([from[0] as f32, from[1] as f32, 0.05]);
                    rr.robot(&robot, [from[0] as f32, from[1] as f32, 0.35]).map_err(e)?;
                }
                Event::NavigationEnded { success: true, .. } => {
                    path.push([target[0] as f32, target[1] as f32, 0.05]);
                    rr.robot(&robot, [target[0] as f32, target[1] as f32, 0.35]).map_err(e)?;
                    rr.path(&robot, &path).map_err(e)?;
                }
                _ => {}
            }
            let warning = matches!(ev, Event::GoalBlocked { .. } | Event::GoalsDropped { .. });
            rr.text(&format!("{robot}: {}", serde_json::to_string(ev)?), warning).map_err(e)?;
        }
        let mut dirs_cache: BTreeMap<(u32, u32), Vec<[f64; 3]>> = BTreeMap::new();
        for (_, at, sweep) in &r.sweeps {
            rr.at(at.ms(), Some(at.ms() / slot_ms), None);
            let dirs = dirs_cache.entry((sweep.pan, sweep.tilt)).or_insert_with(|| {
                twin::map::FieldOfView { tilt_min_deg: sweep.tilt_min_deg, tilt_max_deg: sweep.tilt_max_deg, ..fov }
                    .directions(sweep.pan as usize, sweep.tilt as usize)
            });
            let rays = twin::world::rays_from_ranges(sweep.origin, dirs, &sweep.ranges, sweep.range);
            let points: Vec<[f32; 3]> = rays.iter().filter(|r| r.hit).step_by(20).map(|r| r.end).collect();
            rr.sweep(&robot, &points).map_err(e)?;
        }
        for (t, cells) in &r.snapshots {
            rr.at(t.ms(), Some(t.ms() / slot_ms), None);
            let centres: Vec<([f32; 3], bool)> =
                cells.iter().map(|(c, p)| (geom.center(*c).map(|v| v as f32), *p)).collect();
            rr.map(&robot, &centres, geom.resolution as f32).map_err(e)?;
        }
        let g = &r.reach_grid;
        for (t, p) in &r.reach_snapshots {
            rr.at(t.ms(), Some(t.ms() / slot_ms), None);
            let cells: Vec<([f32; 3], f32)> = p
                .iter()
                .enumerate()
                .map(|(i, &v)| {
                    let c = g.center(i);
                    ([c[0] as f32, c[1] as f32, 0.02], v)
                })
                .collect();
            rr.reachability(&robot, &cells).map_err(e)?;
        }
        for err in &r.record.errors {
            rr.at(err.time.ms(), Some(err.time.ms() / slot_ms), None);
            rr.scalar(&format!("metrics/error/{robot}"), 100.0 * err.error()).map_err(e)?;
        }
    }
    rr.finish().map_err(e)?;
    Ok(())
}
