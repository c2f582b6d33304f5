//! `twin run`: the main job, the paper's experiment. Both strategies (ST plans on the map predicted
//! for the slot, SO on the last observed map) run in the same office timeline, five business days
//! by default; the report (`report.md`, `summary.json`, CSVs, PNG plots) goes to `--out`. With
//! `--seeds A..B` every seed runs in its own folder and the claims are judged over the seeds;
//! `--ablations` runs each ablation with the same seeds beside the headline.
//!
//! (A long file: one run, a set of seeds, the ablations and their plots, all timed with the wall
//! clock, which only the command line may read.)

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;
use twin::experiment::aggregate::SeedFigures;
use twin::experiment::checkpoint::{Checkpoint, Collector, Journal, CHECKPOINT, JOURNAL};
use twin::experiment::report::{day_of, Aggregate, Analysis, Conditions, Variant};
use twin::experiment::{run_experiment_with, Config, RunControl, Strategy};
use twin::explore::{GainKind, ScheduleKind};
use twin::map::ComponentChoice;
use twin::world::{SensorPreset, World};
use viewers::{band_plot, hour_bars, line_plot, Band, Series, SO_COLOR, ST_COLOR};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Which {
    St,
    So,
    Both,
}

/// Which logs a run writes beside its report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Logs {
    /// Reports only.
    None,
    /// The MCAP log, each robot's events and map: everything but the Rerun recording.
    Mcap,
    /// Everything: the MCAP log, the Rerun recording, each robot's events and map.
    All,
}

impl Logs {
    pub fn any(self) -> bool {
        self != Logs::None
    }
    pub fn rerun(self) -> bool {
        self == Logs::All
    }
    /// Its name, as `--logs`, a campaign file and a checkpoint say it.
    pub fn name(self) -> &'static str {
        match self {
            Logs::None => "none",
            Logs::Mcap => "mcap",
            Logs::All => "all",
        }
    }
    pub fn from_name(name: &str) -> Option<Logs> {
        [Logs::None, Logs::Mcap, Logs::All].into_iter().find(|l| l.name() == name)
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Gain {
    Paper,
    Observable,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Schedule {
    Proportional,
    Authors,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Sensor {
    /// The paper's simulation: exact depth, every ray returns.
    Ideal,
    /// An Asus Xtion-like camera: quadratic depth noise, 1 % dropouts.
    Xtion,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    /// A TOML config file (every key optional; see `twin::experiment::config`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The master seed (overrides the config).
    #[arg(long, conflicts_with = "seeds")]
    pub seed: Option<u64>,
    /// Seeds to run, `A..B` (both included) or one number: each seed in its own folder
    /// `seed-N/` (what a single run writes), then the claims over seeds in the output folder.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Days to run from Monday (overrides the config; five by default, the real week's length).
    #[arg(long)]
    pub days: Option<i64>,
    /// Which strategies to run.
    #[arg(long, value_enum, default_value = "both")]
    pub strategy: Which,
    /// The office's activity: `witham-july` (the real week, built in: the default), `generated`
    /// (the seeded office-life generator) or a file in the real database's format.
    #[arg(long)]
    pub activity: Option<PathBuf>,
    /// The sensor preset (overrides the config's noise and dropout).
    #[arg(long, value_enum)]
    pub sensor: Option<Sensor>,
    /// The Planner's information estimate (overrides `[planner] gain`): `paper` (the faithful
    /// headline) or `observable` (each cell weighted by the chance, learned from the robot's own
    /// sweeps, that a sweep resolves it).
    #[arg(long, value_enum)]
    pub gain: Option<Gain>,
    /// Rays that return nothing carve free space out to the range (the authors' other depth
    /// callback; overrides `[robot.sensor.fov] carve_no_return`).
    #[arg(long)]
    pub carve: bool,
    /// How the Scheduler draws the day's tours (overrides `[experiment] scheduler`):
    /// `proportional` (∝ E_G, the paper's text) or `authors` (the largest rand · E_G).
    #[arg(long, value_enum)]
    pub scheduler: Option<Schedule>,
    /// With --ablations: run only the ablations named (repeat the option; default: all).
    #[arg(long = "ablation", value_name = "NAME", requires = "ablations")]
    pub only: Vec<String>,
    /// Also run the ablations with the same seeds (ST with order 0, plain components, the
    /// `xtion` sensor, the generated office life, one map shared by both strategies), without
    /// their logs, and report them beside the headline.
    #[arg(long)]
    pub ablations: bool,
    /// Which logs to write beside the report: `all` (the MCAP log, the Rerun recording, each
    /// robot's events and map), `mcap` (all but the Rerun recording) or `none` (reports only).
    #[arg(long, value_enum, default_value = "all")]
    pub logs: Logs,
    /// The same as `--logs none` (kept for older scripts).
    #[arg(long, hide = true, conflicts_with = "logs")]
    pub no_logs: bool,
    /// With --seeds: run nothing; judge the claims again from the seeds' folders already in
    /// --out (each checked: its seed and its conditions must be the ones asked for).
    #[arg(long, requires = "seeds")]
    pub aggregate_only: bool,
    /// Output directory (default: runs/<config name, or "default">).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Go on with the run stopped in DIR (killed, or its machine gone) from its last checkpoint
    /// (every midnight inside a run): the finished folder is what the run uninterrupted writes.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "seed", "seeds", "days", "activity", "sensor", "gain", "carve", "scheduler", "ablations", "out", "aggregate_only", "logs", "no_logs", "strategy", "view_stride"])]
    pub resume: Option<PathBuf>,
    /// Viewers (Foxglove's point clouds, Rerun's sweeps) draw one hit point in this many of
    /// each sweep; 0: no points (the log keeps every ray either way).
    #[arg(long, default_value_t = 20)]
    pub view_stride: usize,
}

/// `A..B` (both included) or `N`.
fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    twin::campaign::seed_range(text, 10_000)
        .ok_or_else(|| anyhow::anyhow!("--seeds `{text}`: expected A..B (both included, A <= B) or one number"))
}

#[expect(
    clippy::too_many_lines,
    reason = "the seeds and ablations driven from the command line; to become the study layer's (issue 18)"
)]
pub fn run(a: &RunArgs) -> Result<()> {
    if let Some(dir) = &a.resume {
        let wall = resume(dir)?;
        println!("resumed and finished: report in {} ({wall:.1} s)", dir.join("report.md").display());
        return Ok(());
    }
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
    if let Some(s) = a.sensor {
        cfg.robot.sensor.apply_preset(match s {
            Sensor::Ideal => SensorPreset::Ideal,
            Sensor::Xtion => SensorPreset::Xtion,
        });
    }
    if let Some(g) = a.gain {
        cfg.planner.gain = match g {
            Gain::Paper => GainKind::Paper,
            Gain::Observable => GainKind::Observable,
        };
    }
    if a.carve {
        cfg.robot.sensor.fov.carve_no_return = true;
    }
    if let Some(k) = a.scheduler {
        cfg.experiment.scheduler = match k {
            Schedule::Proportional => ScheduleKind::Proportional,
            Schedule::Authors => ScheduleKind::Authors,
        };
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
    let logs = if a.no_logs { Logs::None } else { a.logs };
    if logs.rerun() && !cfg!(feature = "rerun") {
        bail!("--logs all: this build has no Rerun (built without the `rerun` feature); give --logs mcap or none");
    }
    let opts = RunOpts { strategies: &strategies, logs, view_stride: a.view_stride, quiet: false };
    let Some(seeds) = a.seeds.as_deref().map(parse_seeds).transpose()? else {
        if a.ablations {
            bail!("--ablations needs --seeds");
        }
        let (_, wall) = run_one(&cfg, &out, &opts)?;
        println!("report in {} ({wall:.1} s)", out.join("report.md").display());
        print_open(&out, opts.logs);
        return Ok(());
    };
    let wall = Instant::now();
    let world = World::new(cfg.world_file()?);
    let office = world.file.office.name.clone();
    let go = |name: &str, desc: &str, c: &Config, dir: &Path, o: &RunOpts| {
        if a.aggregate_only {
            read_seeds(name, desc, c, &seeds, dir, &office)
        } else {
            run_seeds(name, desc, c, &seeds, dir, o)
        }
    };
    let headline = go("headline", &describe(&cfg), &cfg, &out, &opts)?;
    let mut ablations = Vec::new();
    if a.ablations {
        let quiet = RunOpts { logs: Logs::None, quiet: true, ..opts };
        let all = ablation_configs(&cfg);
        if let Some(bad) = a.only.iter().find(|n| !all.iter().any(|(name, _, _)| name == n)) {
            let names: Vec<&str> = all.iter().map(|(n, _, _)| *n).collect();
            bail!("--ablation `{bad}`: no such ablation (there are: {})", names.join(", "));
        }
        for (name, desc, variant) in
            all.into_iter().filter(|(n, _, _)| a.only.is_empty() || a.only.iter().any(|o| o == n))
        {
            variant.validate(&format!("the ablation `{name}`"))?;
            let dir = out.join("ablations").join(name);
            ablations.push(go(name, desc, &variant, &dir, &quiet)?);
        }
    }
    let agg = Aggregate {
        headline: &headline,
        conditions: Conditions::of(&cfg, &world.file.office.name),
        ablations: &ablations,
    };
    let mut plots: Vec<(String, String)> =
        aggregate_plots(&agg, &out)?.into_iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
    // The map pictures of the first seed: the headline's, and those of the ablations that change the model.
    let first = format!("seed-{}", seeds[0]);
    for (dir, what) in [(first.clone(), format!("the headline ({})", describe(&cfg)))].into_iter().chain(
        ablations
            .iter()
            .filter(|v| v.name == "components" || v.name == "order0")
            .map(|v| (format!("ablations/{}/{first}", v.name), v.description.clone())),
    ) {
        let file = format!("{dir}/map_top_st.png");
        if out.join(&file).exists() {
            plots.push((file, format!("ST's map from above at the busiest hour of the last day, static green, periodic red: {what}, seed {}", seeds[0])));
        }
    }
    let plots: Vec<(&str, &str)> = plots.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
    let title = format!("The paper's claims over {} seeds: {}", seeds.len(), world.file.office.name);
    agg.write(&out, &title, &plots).with_context(|| format!("{}: cannot write the report", out.display()))?;
    let secs = wall.elapsed().as_secs_f64();
    write_timings(&out, &[("wall_s", secs)])?;
    println!("{}", twin::experiment::report::claims_table(&agg.claims(), &agg_ablation_claims(&agg)));
    println!("report over {} seeds in {} ({secs:.1} s)", seeds.len(), out.join("report.md").display());
    println!("the claims over the seeds: {}", out.join("report.md").display());
    print_open(&out.join(format!("seed-{}", seeds[0])), if a.aggregate_only { Logs::None } else { opts.logs });
    Ok(())
}

fn agg_ablation_claims(agg: &Aggregate) -> Vec<(String, Vec<twin::experiment::aggregate::Claim>)> {
    agg.ablations.iter().map(|v| (v.name.clone(), twin::experiment::aggregate::claims(&v.seeds))).collect()
}

/// What a config changes from the paper's conditions, in words computed from it.
fn describe(cfg: &Config) -> String {
    let s = &cfg.robot.sensor;
    format!(
        "activity `{}`, sensor `{}`, order {}, components `{}`, gain `{}`, scheduler `{}`{}",
        cfg.activity_name(),
        s.preset_name(),
        cfg.map.order,
        cfg.map.components,
        cfg.planner.gain.name(),
        cfg.experiment.scheduler.name(),
        if s.fov.carve_no_return { ", rays with no return carve" } else { "" }
    )
}

/// The ablations: each changes one thing of the headline's config.
fn ablation_configs(cfg: &Config) -> Vec<(&'static str, &'static str, Config)> {
    let mut order0 = cfg.clone();
    order0.map.order = 0;
    let plain_now = cfg.map.components == ComponentChoice::Plain;
    let mut components = cfg.clone();
    components.map.components = if plain_now { ComponentChoice::Significant } else { ComponentChoice::Plain };
    let other_components =
        if plain_now { "components `significant`" } else { "components `plain` (the paper's order-k, no test)" };
    let xtion_now = cfg.robot.sensor.preset() == Some(SensorPreset::Xtion);
    let mut sensor = cfg.clone();
    sensor.robot.sensor.apply_preset(if xtion_now { SensorPreset::Ideal } else { SensorPreset::Xtion });
    let other_sensor = if xtion_now { "sensor `ideal`" } else { "sensor `xtion` (noise and dropouts)" };
    let mut shared = cfg.clone();
    shared.experiment.shared_map = !cfg.experiment.shared_map;
    let other_map = if cfg.experiment.shared_map { "a map each" } else { "one map fed by both strategies' tours" };
    let mut life = cfg.clone();
    life.experiment.activity = Some(PathBuf::from(twin::experiment::config::GENERATED));
    let other_life = "the generated office life instead of the real week";
    let mut carve = cfg.clone();
    carve.robot.sensor.fov.carve_no_return = !cfg.robot.sensor.fov.carve_no_return;
    let other_carve = if cfg.robot.sensor.fov.carve_no_return {
        "rays with no return carve nothing (the authors' subscribed depth callback)"
    } else {
        "rays with no return carve free space to the range (the authors' other depth callback)"
    };
    let mut gain = cfg.clone();
    let observable_now = cfg.planner.gain == GainKind::Observable;
    gain.planner.gain = if observable_now { GainKind::Paper } else { GainKind::Observable };
    let other_gain = if observable_now {
        "the paper's gain (every cell a sweep would see)"
    } else {
        "the observable gain (each cell's information weighted by the chance, from the robot's own sweeps, that a sweep resolves it)"
    };
    let mut scheduler = cfg.clone();
    let authors_now = cfg.experiment.scheduler == ScheduleKind::Authors;
    scheduler.experiment.scheduler = if authors_now { ScheduleKind::Proportional } else { ScheduleKind::Authors };
    let other_scheduler = if authors_now {
        "tours drawn ∝ E_G without replacement (the paper's text)"
    } else {
        "the authors' schedule creator: the 24 slots of largest rand · E_G"
    };
    vec![
        ("carve", other_carve, carve),
        ("gain", other_gain, gain),
        ("scheduler", other_scheduler, scheduler),
        ("order0", "ST's model of order 0 (the mean: averaging without periods)", order0),
        ("components", other_components, components),
        ("sensor", other_sensor, sensor),
        ("life", other_life, life),
        ("shared-map", other_map, shared),
    ]
}

/// The figures of seeds already run in `dir/seed-N`, each checked against what is asked.
fn read_seeds(name: &str, description: &str, cfg: &Config, seeds: &[u64], dir: &Path, office: &str) -> Result<Variant> {
    let want = serde_json::to_value(Conditions::of(cfg, office))?;
    let mut figures = Vec::new();
    for &seed in seeds {
        let p = dir.join(format!("seed-{seed}")).join("summary.json");
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("{}: cannot read (run the seed first)", p.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))?;
        if v["conditions"] != want {
            bail!("{}: run in other conditions than the {name} asks for ({})", p.display(), v["conditions"]);
        }
        let f: SeedFigures =
            serde_json::from_value(v["figures"].clone()).with_context(|| format!("{}: key `figures`", p.display()))?;
        if f.seed != seed {
            bail!("{}: the figures of seed {}, not {seed}", p.display(), f.seed);
        }
        figures.push(f);
    }
    Ok(Variant { name: name.into(), description: description.into(), seeds: figures })
}

/// How one run is made.
#[derive(Clone, Copy)]
pub struct RunOpts<'a> {
    pub strategies: &'a [Strategy],
    pub logs: Logs,
    pub view_stride: usize,
    /// No progress bar, no per-run summary lines.
    pub quiet: bool,
}

/// Runs every seed (as many at once as the cores allow, each run's two robots counted), each in
/// `dir/seed-N` exactly as a single run; the variant's figures.
fn run_seeds(
    name: &str,
    description: &str,
    cfg: &Config,
    seeds: &[u64],
    dir: &Path,
    opts: &RunOpts,
) -> Result<Variant> {
    let cores = twin::host::cores();
    let at_once = (cores / (2 * opts.strategies.len()).max(1)).clamp(1, seeds.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<SeedFigures>>> = seeds.iter().map(|_| std::sync::Mutex::new(None)).collect();
    eprintln!(
        "{name}: {} seed{} ({description}), {at_once} at a time",
        seeds.len(),
        if seeds.len() == 1 { "" } else { "s" }
    );
    std::thread::scope(|scope| -> Result<()> {
        let workers: Vec<_> = (0..at_once)
            .map(|_| {
                scope.spawn(|| -> Result<()> {
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&seed) = seeds.get(k) else { return Ok(()) };
                        let mut c = cfg.clone();
                        c.experiment.seed = seed;
                        let out = dir.join(format!("seed-{seed}"));
                        let quiet = RunOpts { quiet: true, ..*opts };
                        let (f, wall) = run_one(&c, &out, &quiet)?;
                        eprintln!("{name}: seed {seed} done in {wall:.1} s");
                        *slots[k].lock().expect("a seed's slot") = Some(f);
                    }
                })
            })
            .collect();
        for w in workers {
            w.join().expect("a seed's thread panicked")?;
        }
        Ok(())
    })?;
    let figures = slots.into_iter().filter_map(|s| s.into_inner().expect("a seed's slot")).collect();
    Ok(Variant { name: name.into(), description: description.into(), seeds: figures })
}

fn write_timings(dir: &Path, figures: &[(&str, f64)]) -> Result<()> {
    let map: serde_json::Map<String, serde_json::Value> =
        figures.iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect();
    let p = dir.join("timings.json");
    std::fs::write(&p, serde_json::to_string_pretty(&map)?).with_context(|| format!("{}: cannot write", p.display()))
}

fn robot_names(strategies: &[Strategy]) -> Vec<String> {
    strategies.iter().map(|s| s.name().to_lowercase()).collect()
}

/// What every checkpoint of a run shares.
fn base_checkpoint(cfg: &Config, opts: &RunOpts) -> Checkpoint {
    Checkpoint {
        program: twin::experiment::checkpoint::PROGRAM.into(),
        config: twin::campaign::config_text(cfg),
        logs: opts.logs.name().into(),
        view_stride: opts.view_stride as u64,
        day: 0,
        items: 0,
        robots: Vec::new(),
    }
}

fn states_of(c: Checkpoint) -> Vec<Vec<u8>> {
    c.robots.into_iter().map(|(_, s)| s).collect()
}

fn report_checkpoint_error(c: &Collector) {
    if let Some(e) = c.error.lock().expect("the error").as_ref() {
        eprintln!("warning: a checkpoint could not be written ({e}); the run itself is whole");
    }
}

/// Where to look at a run's results.
fn print_open(dir: &Path, logs: Logs) {
    println!("open the results of {}:", dir.display());
    println!("  report:   {}", dir.join("report.md").display());
    if logs.rerun() {
        println!("  Rerun:    rerun {}", dir.join("run.rrd").display());
    }
    if logs.any() {
        println!("  Foxglove: open {} with the layout viewers/foxglove_layout.json", dir.join("run.mcap").display());
    }
}

/// The figures of the aggregate report: Fig. 6 and Fig. 3 with their bands over seeds.
fn aggregate_plots(agg: &Aggregate, out: &Path) -> Result<Vec<(&'static str, &'static str)>> {
    let color = |s: Strategy| if s == Strategy::St { ST_COLOR } else { SO_COLOR };
    let slot_days = |k: usize| k as f64 / 96.0;
    let day_mid = |k: usize| k as f64 + 0.5;
    let draw = |file: &str,
                title: &str,
                y: &str,
                bands: Vec<(Strategy, Vec<twin::experiment::report::BandPoint>)>,
                extra: &str|
     -> Result<()> {
        let names: Vec<String> = bands.iter().map(|(s, _)| format!("{}{extra}", s.name())).collect();
        let b: Vec<Band> =
            bands.iter().zip(&names).map(|((s, p), n)| Band { name: n, points: p.clone(), color: color(*s) }).collect();
        Ok(band_plot(&out.join(file), title, "day", y, &b)?)
    };
    draw(
        "model_error.png",
        "Model error over seeds, 95 % CI (Fig. 6)",
        "error (% of cells both maps observed)",
        agg.bands(|f| &f.slot_error, 100.0, slot_days),
        "",
    )?;
    // The changes fall by two orders of magnitude after the first day: drawn as log10.
    let log10 = |bands: Vec<(Strategy, Vec<twin::experiment::report::BandPoint>)>| {
        let l = |v: f64| v.max(1.0).log10();
        bands
            .into_iter()
            .map(|(s, p)| (s, p.into_iter().map(|(x, m, lo, hi)| (x, l(m), l(lo), l(hi))).collect()))
            .collect()
    };
    draw(
        "changes_per_tour.png",
        "Changes observed per tour over seeds, 95 % CI (Fig. 3)",
        "log10 of cells per tour",
        log10(agg.bands(|f| &f.changes, 1.0, day_mid)),
        " (paper's count)",
    )?;
    draw(
        "confirmed_flips.png",
        "Confirmed flips per tour over seeds, 95 % CI",
        "cells per tour",
        agg.bands(|f| &f.confirmed, 1.0, day_mid),
        " (confirmed flips)",
    )?;
    Ok(vec![
        ("model_error.png", "model error over seeds (Fig. 6)"),
        ("changes_per_tour.png", "changes observed per tour over seeds (Fig. 3)"),
        ("confirmed_flips.png", "flips the ground truth confirms, per tour, over seeds"),
    ])
}

/// One run (one seed) into `out`: its report, and with `logs` its MCAP log, Rerun recording,
/// event files and maps. Its figures and its wall time.
pub fn run_one(cfg: &Config, out: &Path, opts: &RunOpts) -> Result<(SeedFigures, f64)> {
    run_one_from(cfg, out, opts, None)
}

/// A stopped run to go on from: its last checkpoint, and the items of its stream before it.
pub struct Resumed {
    pub checkpoint: Checkpoint,
    pub items: Vec<(String, events::sink::Emitted)>,
}

/// Reads the checkpoint of the run in `dir` (and its journal, for a run with logs).
pub fn read_resumed(dir: &Path) -> Result<(Config, RunOptsOwned, Resumed)> {
    let checkpoint = twin::experiment::checkpoint::read(&dir.join(CHECKPOINT))?;
    let config_path = dir.join("config.toml");
    let on_disk =
        std::fs::read_to_string(&config_path).with_context(|| format!("{}: cannot read", config_path.display()))?;
    if on_disk != checkpoint.config {
        bail!("{}: not the configuration of {}", config_path.display(), dir.join(CHECKPOINT).display());
    }
    let cfg = Config::parse(&checkpoint.config, &config_path.display().to_string())?;
    let logs = Logs::from_name(&checkpoint.logs).unwrap_or(Logs::All);
    let items = if logs.any() {
        twin::experiment::checkpoint::read_journal(&dir.join(JOURNAL), checkpoint.items)?
    } else {
        Vec::new()
    };
    let strategies: Vec<Strategy> =
        checkpoint.robots.iter().map(|(n, _)| if n == "so" { Strategy::So } else { Strategy::St }).collect();
    let opts = RunOptsOwned { strategies, logs, view_stride: checkpoint.view_stride as usize };
    Ok((cfg, opts, Resumed { checkpoint, items }))
}

/// [`RunOpts`] that own their strategies (a resumed run's, from its checkpoint).
pub struct RunOptsOwned {
    pub strategies: Vec<Strategy>,
    pub logs: Logs,
    pub view_stride: usize,
}

/// `twin run --resume DIR`: the run in `dir` goes on from its last checkpoint.
pub fn resume(dir: &Path) -> Result<f64> {
    resume_from(dir, read_resumed(dir)?)
}

/// [`resume`] of what [`read_resumed`] read from `dir`.
pub fn resume_from(dir: &Path, (cfg, o, resumed): (Config, RunOptsOwned, Resumed)) -> Result<f64> {
    eprintln!(
        "{}: resuming at the start of day {} ({} items of its stream given again to its logs)",
        dir.display(),
        resumed.checkpoint.day + 1,
        resumed.items.len()
    );
    let opts = RunOpts { strategies: &o.strategies, logs: o.logs, view_stride: o.view_stride, quiet: false };
    Ok(run_one_from(&cfg, dir, &opts, Some(resumed))?.1)
}

/// [`run_one`], or going on from a checkpoint.
#[expect(clippy::too_many_lines, reason = "one run into its folder; to become the study layer's (issue 18)")]
pub fn run_one_from(cfg: &Config, out: &Path, opts: &RunOpts, resumed: Option<Resumed>) -> Result<(SeedFigures, f64)> {
    let wall = Instant::now();
    let world = World::new(cfg.world_file()?);
    let activity = cfg.activity(&world)?;
    let bar = ProgressBar::new(1);
    if std::io::stderr().is_terminal() && !opts.quiet {
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} slots ({eta} left)").unwrap(),
        );
    } else {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    // The run's whole configuration, every key (what `twin run --config` takes back).
    let config_path = out.join("config.toml");
    std::fs::write(&config_path, twin::campaign::config_text(cfg))
        .with_context(|| format!("{}: cannot write", config_path.display()))?;
    let progress = |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    };
    // The run's two sinks, fed as the robots go: the MCAP log and the Rerun recording.
    let mcap_path = out.join("run.mcap");
    let results = if cfg.experiment.shared_map {
        if opts.logs.any() {
            bail!("experiment.shared_map: a run with one shared map writes no logs (give --logs none)");
        }
        if opts.strategies.len() != 2 {
            bail!("experiment.shared_map: needs both strategies");
        }
        twin::experiment::run_shared(cfg, &world, &activity, progress)?
    } else if opts.logs.any() {
        // The journal of the stream (for a resume) goes first: then the logs.
        let items = resumed.as_ref().map_or(&[][..], |r| &r.items[..]);
        let mut journal = Journal::create(out, items)?;
        let collector = Collector::new(robot_names(opts.strategies), base_checkpoint(cfg, opts), out, Some(&journal));
        let mut mcap = open_mcap(&mcap_path, cfg, &world, opts.view_stride)?;
        #[cfg(feature = "rerun")]
        let mut rrd = match opts.logs.rerun() {
            true => Some(open_rerun(&out.join("run.rrd"), cfg, &world, &activity, opts.view_stride)?),
            false => None,
        };
        #[cfg_attr(not(feature = "rerun"), allow(unused_mut))]
        let mut sinks: Vec<&mut dyn events::sink::EventSink> = vec![&mut mcap];
        #[cfg(feature = "rerun")]
        if let Some(r) = rrd.as_mut() {
            sinks.push(r);
        }
        // A resumed run: its logs are given again what they took before the checkpoint.
        let mut logs = events::sink::Fanout(sinks);
        for (robot, item) in items {
            events::sink::EventSink::emit(&mut logs, robot, item.clone())
                .map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
        }
        let events::sink::Fanout(mut sinks) = logs;
        let hook = |day, k, state, emitted| collector.offer(day, k, state, emitted);
        let control = RunControl { checkpoint: Some(&hook), resume: resumed.map(|r| states_of(r.checkpoint)) };
        sinks.insert(0, &mut journal);
        let results = run_experiment_with(
            cfg,
            &world,
            &activity,
            opts.strategies,
            progress,
            &mut events::sink::Fanout(sinks),
            &control,
        )?;
        if !journal.skipped.is_empty() {
            eprintln!(
                "warning: no checkpoint at the midnights starting days {:?} (the stream was past them)",
                journal.skipped
            );
        }
        journal.finish()?;
        report_checkpoint_error(&collector);
        mcap.finish().map_err(|e| anyhow::anyhow!("{}: {e}", mcap_path.display()))?;
        #[cfg(feature = "rerun")]
        if let Some(r) = rrd {
            r.finish()?;
        }
        results
    } else {
        let collector = Collector::new(robot_names(opts.strategies), base_checkpoint(cfg, opts), out, None);
        let hook = |day, k, state, emitted| collector.offer(day, k, state, emitted);
        let control = RunControl { checkpoint: Some(&hook), resume: resumed.map(|r| states_of(r.checkpoint)) };
        let results = run_experiment_with(
            cfg,
            &world,
            &activity,
            opts.strategies,
            progress,
            &mut events::sink::NullSink,
            &control,
        )?;
        report_checkpoint_error(&collector);
        results
    };
    bar.finish_and_clear();
    let run_s = wall.elapsed().as_secs_f64();

    let analysis = Analysis::new(&results, cfg, &world.file.office.name);
    let color = |s: Strategy| if s == Strategy::St { ST_COLOR } else { SO_COLOR };
    let changes: Vec<Series> = results
        .iter()
        .flat_map(|r| {
            let paper = Series {
                name: if r.strategy == Strategy::St { "ST (paper's count)" } else { "SO (paper's count)" },
                points: r.record.tours.iter().map(|t| (day_of(t.start), t.changes.changes as f64)).collect(),
                color: color(r.strategy),
            };
            let confirmed = Series {
                name: if r.strategy == Strategy::St { "ST (confirmed flips)" } else { "SO (confirmed flips)" },
                points: r.record.tours.iter().map(|t| (day_of(t.start), t.changes.confirmed as f64)).collect(),
                color: {
                    let viewers::RGBColor(x, y, z) = color(r.strategy);
                    let light = |v: u8| u16::midpoint(v as u16, 255) as u8;
                    viewers::RGBColor(light(x), light(y), light(z))
                },
            };
            [paper, confirmed]
        })
        .collect();
    let errors: Vec<Series> = results
        .iter()
        .map(|r| Series {
            name: r.strategy.name(),
            points: r.scores.iter().filter(|e| e.cells > 0).map(|e| (day_of(e.time), 100.0 * e.error())).collect(),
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
    )?;
    line_plot(
        &out.join("model_error.png"),
        "Model error (Fig. 6)",
        "day",
        "error (% of cells both maps observed)",
        &errors,
    )?;
    hour_bars(&out.join("tours_by_hour.png"), "Tours by hour of the day", "tours", &bars)?;
    let mut plots = vec![
        ("changes_per_tour.png", "changes observed per tour over time"),
        ("model_error.png", "model error over time"),
        ("tours_by_hour.png", "tours by hour of the day"),
    ];
    let busy = busiest_hour(cfg, &world, &activity);
    for r in &results {
        if let Some(map) = &r.map {
            let file = if r.strategy == Strategy::St { "map_top_st.png" } else { "map_top_so.png" };
            top_view(map, busy, &out.join(file))?;
            plots.push((
                file,
                if r.strategy == Strategy::St {
                    "ST's map from above at the busiest hour of the last day (static green, periodic red)"
                } else {
                    "SO's map from above at the busiest hour of the last day (static green, periodic red)"
                },
            ));
        }
    }
    let title = format!(
        "{}: {} day{}, seed {}",
        world.file.office.name,
        cfg.experiment.days,
        if cfg.experiment.days == 1 { "" } else { "s" },
        cfg.experiment.seed
    );
    analysis.write(out, &title, &plots).with_context(|| format!("{}: cannot write the report", out.display()))?;
    if opts.logs.any() {
        // Each robot's events and map, side by side.
        std::thread::scope(|scope| -> Result<()> {
            let jobs: Vec<_> = results
                .iter()
                .map(|r| {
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
    }
    if !viewers::fonts_found() && !opts.quiet {
        eprintln!("note: no DejaVu Sans font found; the plots have no text");
    }
    // The run is over: its checkpoint and journal go (timings.json, written last, says it is whole).
    for f in [CHECKPOINT, JOURNAL] {
        let p = out.join(f);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("{}: cannot remove", p.display()))?;
        }
    }
    let total_s = wall.elapsed().as_secs_f64();
    write_timings(out, &[("experiment_s", run_s), ("wall_s", total_s)])?;
    if !opts.quiet {
        println!("{title}");
        println!("{}", analysis.conditions.line());
        for d in analysis.day_rows() {
            let pct = |v: Option<f64>| {
                v.filter(|v| v.is_finite()).map_or("–".to_string(), |v| format!("{:.2} %", 100.0 * v))
            };
            println!(
                "day {}: error ST {} SO {} (dynamic cells ST {} SO {}), changes per tour ST {} SO {}",
                d.day,
                pct(d.st.map(|x| x.error)),
                pct(d.so.map(|x| x.error)),
                pct(d.st.map(|x| x.error_dynamic)),
                pct(d.so.map(|x| x.error_dynamic)),
                d.st.map_or("–".into(), |x| format!("{:.0}", x.changes_per_tour)),
                d.so.map_or("–".into(), |x| format!("{:.0}", x.changes_per_tour))
            );
        }
        for r in &results {
            let s = &r.summary;
            println!(
                "{}: {} tours, {} sweeps, {} goals blocked ({} failed), {} cells observed, {} periodic; map {:.1} MB",
                r.strategy.name(),
                s.tours,
                s.sweeps,
                s.blocked,
                s.failed_goals,
                s.cells_observed,
                s.periodic_cells,
                s.map_bytes as f64 / 1e6,
            );
        }
    }
    Ok((analysis.figures.clone(), total_s))
}

/// The hour of the last day with the most workplaces in use (the first of equals).
fn busiest_hour(cfg: &Config, world: &World, activity: &twin::world::activity::Activity) -> twin::kernel::SimTime {
    let day = cfg.experiment.days - 1;
    let hours = (0..24).map(|h| twin::kernel::SimTime((day * 24 + h) * twin::kernel::HOUR_MS));
    let busy = |t: twin::kernel::SimTime| {
        world
            .file
            .objects
            .iter()
            .filter(|o| o.kind == twin::world::kind::Kind::Workplace && activity.state(o.column, t).0 > 0)
            .count()
    };
    hours
        .fold((twin::kernel::SimTime(day * twin::kernel::DAY_MS), 0), |best, t| {
            if busy(t) > best.1 {
                (t, busy(t))
            } else {
                best
            }
        })
        .0
}

/// The map seen from above at `t`: per column, red if a cell between 0.15 m and 2.0 m is
/// predicted occupied and periodic, else green if one is predicted occupied.
fn top_view(map: &twin::map::Map4D, t: twin::kernel::SimTime, path: &Path) -> Result<()> {
    let g = *map.geometry();
    let [nx, ny, _] = g.dims.map(|d| d as usize);
    let mut cols = vec![0u8; nx * ny];
    for (c, periodic) in map.occupied_cells(t) {
        let z = g.center(c)[2];
        if !(0.15..=2.0).contains(&z) {
            continue;
        }
        let k = c[0] as usize + nx * c[1] as usize;
        cols[k] = cols[k].max(if periodic { 2 } else { 1 });
    }
    Ok(viewers::top_view(path, [nx, ny], &cols, 4)?)
}

/// Every `stride`-th point where a logged sweep's rays hit (for viewers; the log keeps them all).
pub fn sweep_points(fov: twin::map::FieldOfView, stride: usize) -> viewers::mcap_sink::SweepPoints {
    let mut decoder = twin::world::SweepDecoder::new(fov);
    Box::new(move |sweep: &events::SweepData| {
        decoder.rays(sweep).iter().filter(|r| r.hit).step_by(stride.max(1)).map(|r| r.end).collect()
    })
}

type McapSink = viewers::mcap_sink::McapSink<std::io::BufWriter<std::fs::File>>;

/// Opens `run.mcap`, with the configuration a replay needs.
fn open_mcap(mcap_path: &Path, cfg: &Config, world: &World, view_stride: usize) -> Result<McapSink> {
    let points = |fov| (view_stride > 0).then(|| sweep_points(fov, view_stride));
    let mut log = events::mcap_log::McapLog::create(mcap_path)?;
    let header = twin::replay::RecordingHeader::of(cfg);
    log.write_metadata(twin::replay::HEADER, header.to_metadata())?;
    let fov = cfg.robot.sensor.fov;
    Ok(viewers::mcap_sink::McapSink::new(log, world.file.office.dock, points(fov)))
}

/// Opens `run.rrd`, with the office: its static part, and its objects at every slot.
#[cfg(feature = "rerun")]
fn open_rerun(
    rrd_path: &Path,
    cfg: &Config,
    world: &World,
    activity: &twin::world::activity::Activity,
    view_stride: usize,
) -> Result<viewers::rerun_sink::RerunSink> {
    use viewers::rerun_sink::{RerunRecording, RerunSink};
    let points = |fov| (view_stride > 0).then(|| sweep_points(fov, view_stride));
    let fov = cfg.robot.sensor.fov;
    let o = &world.file.office;
    let frame = viewers::blueprint::Frame {
        min: [o.min[0] as f32, o.min[1] as f32, 0.0],
        max: [o.max[0] as f32, o.max[1] as f32, o.height as f32],
    };
    let rr = RerunRecording::create(rrd_path, &frame)?;
    let shape = |b: &twin::world::Placed| {
        let (lo, hi) = b.aabb();
        ([0, 1, 2].map(|i| f64::midpoint(lo[i], hi[i]) as f32), [0, 1, 2].map(|i| ((hi[i] - lo[i]) / 2.0) as f32))
    };
    rr.at(0, Some(0), None);
    let statics = world.statics();
    // Not the ceiling (what lies at or above the office's height): it would hide the office.
    let below = |b: &&twin::world::Placed| b.aabb().0[2] < world.file.office.height - 1e-9;
    rr.office(&statics.iter().filter(below).map(shape).collect::<Vec<_>>())?;
    let slot_ms = cfg.experiment.slot_ms();
    let slots = cfg.experiment.slots() as i64;
    for s in 0..slots {
        let t = twin::kernel::SimTime(s * slot_ms);
        rr.at(t.ms(), Some(s), None);
        let boxes = world.boxes_at(activity, t);
        rr.objects(&boxes[statics.len()..].iter().map(shape).collect::<Vec<_>>())?;
    }
    Ok(RerunSink::new(rr, slot_ms, points(fov)))
}
