//! `twin run`: the main job, the paper's experiment. Both strategies (ST plans on the map predicted
//! for the slot, SO on the last observed map) run in the same office timeline, five business days
//! by default; the report (`report.md`, `summary.json`, CSVs, PNG plots) goes to `--out`.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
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
    /// Viewers (Foxglove's point clouds, Rerun's sweeps) draw one hit point in this many of
    /// each sweep; 0: no points (the log keeps every ray either way).
    #[arg(long, default_value_t = 20)]
    pub view_stride: usize,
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
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    // The run's two sinks, fed as the robots go: the MCAP log and the Rerun recording.
    let mcap_path = out.join("run.mcap");
    let (mut mcap, mut rrd) = open_sinks(&mcap_path, &out.join("run.rrd"), &cfg, &world, &activity, a.view_stride)?;
    let results = run_experiment(
        &cfg,
        &world,
        &activity,
        &strategies,
        |done, total| {
            bar.set_length(total);
            bar.set_position(done);
        },
        &mut events::sink::Fanout(vec![&mut mcap, &mut rrd]),
    )?;
    bar.finish_and_clear();
    let wall_s = wall.elapsed().as_secs_f64();
    mcap.finish().map_err(|e| anyhow::anyhow!("{}: {e}", mcap_path.display()))?;
    rrd.finish().map_err(anyhow::Error::msg)?;

    let analysis = Analysis::new(&results, cfg.experiment.days, wall_s);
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
    // Each robot's events and map, side by side.
    std::thread::scope(|scope| -> Result<()> {
        let jobs: Vec<_> = results
            .iter()
            .map(|r| {
                let out = &out;
                scope.spawn(move || -> Result<()> {
                    let tag = r.strategy.name().to_lowercase();
                    let events = out.join(format!("events_{tag}.json"));
                    std::fs::write(&events, serde_json::to_string_pretty(&r.events)?)
                        .with_context(|| format!("{}: cannot write", events.display()))?;
                    if let Some(map) = &r.map {
                        twin::map::store::save(map, &out.join(format!("map_{tag}.t4d")))?;
                    }
                    Ok(())
                })
            })
            .collect();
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
            "{}: {} tours, {} sweeps, {} goals blocked ({} failed), {} cells observed; map {:.1} MB ({:.1} B per observed cell, {} histories shared by its uniform cells)",
            r.strategy.name(),
            s.tours,
            s.sweeps,
            s.blocked,
            s.failed_goals,
            s.cells_observed,
            s.map_bytes as f64 / 1e6,
            s.map_bytes as f64 / s.cells_observed.max(1) as f64,
            s.histories
        );
    }
    println!("report in {}, every event in {} ({:.1} s)", out.join("report.md").display(), mcap_path.display(), wall_s);
    Ok(())
}

/// Every `stride`-th point where a logged sweep's rays hit (for viewers; the log keeps them all).
pub fn sweep_points(fov: twin::map::FieldOfView, stride: usize) -> viewers::mcap_sink::SweepPoints {
    let mut decoder = twin::world::SweepDecoder::new(fov);
    Box::new(move |sweep: &events::SweepData| {
        decoder.rays(sweep).iter().filter(|r| r.hit).step_by(stride.max(1)).map(|r| r.end).collect()
    })
}

type McapSink = viewers::mcap_sink::McapSink<std::io::BufWriter<std::fs::File>>;

/// Opens `run.mcap` (with the configuration a replay needs) and `run.rrd` (with the office: its
/// static part, and its objects at every slot).
fn open_sinks(
    mcap_path: &std::path::Path,
    rrd_path: &std::path::Path,
    cfg: &Config,
    world: &World,
    activity: &twin::world::activity::Activity,
    view_stride: usize,
) -> Result<(McapSink, viewers::rerun_sink::RerunSink)> {
    let points = |fov| (view_stride > 0).then(|| sweep_points(fov, view_stride));
    let mut log = events::mcap_log::McapLog::create(mcap_path)?;
    let config = std::collections::BTreeMap::from([
        ("map".to_string(), serde_json::to_string(&cfg.map)?),
        ("sensor_fov".to_string(), serde_json::to_string(&cfg.robot.sensor.fov)?),
        ("seed".to_string(), cfg.experiment.seed.to_string()),
        ("days".to_string(), cfg.experiment.days.to_string()),
    ]);
    log.write_metadata("twin.config", config)?;
    let fov = cfg.robot.sensor.fov;
    let mcap = viewers::mcap_sink::McapSink::new(log, world.file.office.dock, points(fov));

    use viewers::rerun_sink::{RerunRecording, RerunSink};
    let e = |m: String| anyhow::anyhow!(m);
    let rr = RerunRecording::create(rrd_path).map_err(e)?;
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
    Ok((mcap, RerunSink::new(rr, slot_ms, points(fov))))
}
