//! `twin run`: the main job. Runs the robot in the office for the configured days (one by default)
//! and prints a summary: tours, sweeps, blocked goals, cells observed, and the error of the 4D map
//! against the ground truth at the end.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use twin::experiment::{Config, Run};
use twin::world::World;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// A TOML config file (every key optional; see `twin::experiment::config`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The master seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Days to run (overrides the config).
    #[arg(long)]
    pub days: Option<i64>,
    /// An activity file in the real database's format, e.g. ../shared/data/witham_wharf/ww_july.txt.
    #[arg(long)]
    pub activity: Option<PathBuf>,
    /// Output directory (the saved 4D map and events.json go there).
    #[arg(long, default_value = "runs/default")]
    pub out: PathBuf,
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
    cfg.validate(a.config.as_ref().map_or("command line".to_string(), |p| p.display().to_string()).as_str())?;
    let wall = Instant::now();
    let world = World::new(cfg.world_file()?);
    let activity = cfg.activity(&world)?;
    let mut run = Run::new(&cfg, &world, &activity)?;
    run.run()?;
    let s = run.summary;
    let e = &cfg.experiment;
    println!(
        "{} ({} objects), {} day{} from Monday, seed {}, activity: {}",
        world.file.office.name,
        world.file.objects.len(),
        e.days,
        if e.days == 1 { "" } else { "s" },
        e.seed,
        e.activity.as_ref().map_or("generated office life".to_string(), |p| p.display().to_string())
    );
    println!("| tours | sweeps | goals blocked (then retried) | goals failed | goals dropped | driven (m) | cells observed | ST error | SO error |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    println!(
        "| {} | {} | {} | {} | {} | {:.0} | {} | {:.2} % | {:.2} % |",
        s.tours,
        s.sweeps,
        s.blocked,
        s.failed_goals,
        s.dropped_goals,
        s.driven_m,
        s.cells_observed,
        100.0 * s.st_error,
        100.0 * s.so_error
    );
    println!("(errors: observed cells whose predicted (ST) or last observed (SO) state differs from the ground truth at the end)");
    std::fs::create_dir_all(&a.out).with_context(|| format!("{}: cannot create", a.out.display()))?;
    twin::map::store::save(&run.map, &a.out.join("map.t4d"))?;
    let events = a.out.join("events.json");
    std::fs::write(&events, serde_json::to_string_pretty(&run.events)?)
        .with_context(|| format!("{}: cannot write", events.display()))?;
    println!(
        "{} events in {}, the map in {}; {:.1} s",
        run.events.len(),
        events.display(),
        a.out.join("map.t4d").display(),
        wall.elapsed().as_secs_f64()
    );
    Ok(())
}
