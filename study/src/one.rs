//! One run into its folder: its whole config (`config.toml`), its logs (the MCAP log and the
//! Rerun recording, fed as the robots go), the journal of their stream and the checkpoints
//! (every midnight by default, `--checkpoint-hours`, and where a stop is agreed), `--resume`
//! from them, the report with its figures and plots, each robot's
//! events and map, and `timings.json` (written last: the run is whole).

use crate::Logs;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use std::time::Instant;
use twin::experiment::aggregate::SeedFigures;
use twin::experiment::checkpoint::{
    Checkpoint, Collector, Journal, RecordsFile, Stop, CHECKPOINT, JOURNAL, JOURNAL_PART, RECORDS,
};
use twin::experiment::report::Analysis;
use twin::experiment::{run_experiment_with, Config, RunControl, Strategy};
use twin::world::World;

/// A finished run: its figures, its wall time, and what it prints.
pub struct Done {
    pub figures: SeedFigures,
    pub wall_s: f64,
    pub title: String,
    /// Its conditions, a line per day and per robot.
    pub lines: Vec<String>,
}

/// How one run is made.
#[derive(Clone, Copy)]
pub struct RunOpts<'a> {
    pub strategies: &'a [Strategy],
    pub logs: Logs,
    pub view_stride: usize,
    /// No progress bar, no per-run summary lines.
    pub quiet: bool,
    /// A Rerun viewer's gRPC proxy to stream the recording to, beside `run.rrd`.
    pub live: Option<&'a str>,
    /// Set from outside (SIGTERM, Ctrl-C: [`crate::signals`]): the run checkpoints at its next
    /// slot start and stops ([`twin::experiment::RunError::Stopped`]).
    pub stop: Option<&'a std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// A checkpoint every this many simulated hours from the run's start (0: only at a stop;
    /// see [`checkpoint_slots`]); [`EVERY_MIDNIGHT`] by default.
    pub checkpoint_hours: f64,
}

/// The checkpoint interval of a run unless told otherwise: every midnight.
pub const EVERY_MIDNIGHT: f64 = 24.0;

/// A checkpoint every `h` simulated hours as a number of slots of `cfg` (0: none but a stop's):
/// a whole number of slots, or the one-line error naming the option.
pub fn checkpoint_slots(cfg: &Config, h: f64) -> Result<u32> {
    if h == 0.0 {
        return Ok(0);
    }
    let slot_ms = cfg.experiment.slot_ms();
    let ms = h * 3_600_000.0;
    let slots = ms / slot_ms as f64;
    if !(h.is_finite() && h > 0.0) || (slots - slots.round()).abs() > 1e-9 || slots.round() > f64::from(u32::MAX) {
        bail!(
            "--checkpoint-hours {h}: expected 0 (only when stopped) or a whole number of slots ({} min each), e.g. 24 or 0.25",
            slot_ms / 60_000
        );
    }
    Ok(slots.round() as u32)
}

/// One run (one seed) into `out`: its report, and with `logs` its MCAP log, Rerun recording,
/// event files and maps. Its figures and its wall time.
pub fn run_one(cfg: &Config, out: &Path, opts: &RunOpts) -> Result<Done> {
    run_one_from(cfg, out, opts, None)
}

/// A stopped run to go on from: its last checkpoint, and the journal of its stream before it (a
/// run with logs: checked whole, read again item by item as its logs are rewritten). The frames
/// of its records file the checkpoint counts are checked, and read again at the run's end.
pub struct Resumed {
    pub checkpoint: Checkpoint,
    pub journal: Option<std::path::PathBuf>,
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
    let journal = if logs.any() {
        let path = dir.join(JOURNAL);
        twin::experiment::checkpoint::check_journal(&path, checkpoint.items)?;
        Some(path)
    } else {
        None
    };
    let strategies: Vec<Strategy> =
        checkpoint.robots.iter().map(|(n, _)| if n == "so" { Strategy::So } else { Strategy::St }).collect();
    let records_path = dir.join(RECORDS);
    let records = twin::experiment::checkpoint::read_records(&records_path, checkpoint.records_len)?;
    let days: Vec<u32> = records.iter().map(|f| f.day).collect();
    if days != (1..=checkpoint.day).collect::<Vec<_>>() || records.iter().any(|f| f.robots.len() != strategies.len()) {
        bail!(
            "{}: its days {days:?} are not those before the checkpoint's day {}",
            records_path.display(),
            checkpoint.day
        );
    }
    let opts = RunOptsOwned {
        strategies,
        logs,
        view_stride: checkpoint.view_stride as usize,
        every_slots: checkpoint.every_slots,
    };
    Ok((cfg, opts, Resumed { checkpoint, journal }))
}

/// [`RunOpts`] that own their strategies (a resumed run's, from its checkpoint).
pub struct RunOptsOwned {
    pub strategies: Vec<Strategy>,
    pub logs: Logs,
    pub view_stride: usize,
    /// The checkpoint interval the run was started with, in slots.
    pub every_slots: u32,
}

/// `twin run --resume DIR`: the run in `dir` goes on from its last checkpoint.
pub fn resume(dir: &Path) -> Result<Done> {
    resume_from(dir, read_resumed(dir)?, false)
}

/// [`resume`] of what [`read_resumed`] read from `dir` (`quiet`: no progress bar).
pub fn resume_from(dir: &Path, (cfg, o, resumed): (Config, RunOptsOwned, Resumed), quiet: bool) -> Result<Done> {
    eprintln!(
        "{}: resuming at {} ({} items of its stream given again to its logs)",
        dir.display(),
        slot_clock(&cfg, resumed.checkpoint.slot),
        if resumed.journal.is_some() { resumed.checkpoint.items } else { 0 }
    );
    let opts = RunOpts {
        strategies: &o.strategies,
        logs: o.logs,
        view_stride: o.view_stride,
        quiet,
        live: None,
        stop: Some(crate::signals::requested()),
        checkpoint_hours: 0.0,
    };
    run_one_from_every(&cfg, dir, &opts, Some(resumed), o.every_slots)
}

/// The start of slot `slot` on the office's clock: `Tue 14:15:00 (slot 153)`.
pub fn slot_clock(cfg: &Config, slot: u32) -> String {
    format!("{} (slot {slot})", twin::kernel::SimTime(i64::from(slot) * cfg.experiment.slot_ms()).clock())
}

/// [`run_one`], or going on from a checkpoint.
pub fn run_one_from(cfg: &Config, out: &Path, opts: &RunOpts, resumed: Option<Resumed>) -> Result<Done> {
    let every = checkpoint_slots(cfg, opts.checkpoint_hours)?;
    run_one_from_every(cfg, out, opts, resumed, every)
}

/// [`run_one_from`] with a checkpoint every `every` slots.
fn run_one_from_every(cfg: &Config, out: &Path, opts: &RunOpts, resumed: Option<Resumed>, every: u32) -> Result<Done> {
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
    // The folder checked and locked before anything is written into it (one writer a folder).
    let config_text = twin::campaign::config_text(cfg);
    crate::folder::check_writable(out)?;
    crate::folder::check_run_folder(out, &config_text)?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let _lock = crate::folder::FolderLock::take(out)?;
    // States spilled by a run of this folder killed before their checkpoint was written.
    twin::experiment::spill::remove_spilled(out)
        .with_context(|| format!("{}: cannot remove its spilled states", out.display()))?;
    // The run's whole configuration, every key (what `twin run --config` takes back).
    let config_path = out.join("config.toml");
    std::fs::write(&config_path, config_text).with_context(|| format!("{}: cannot write", config_path.display()))?;
    // Along the run, at the end of each simulated day (both robots' slots counted): the wall
    // time and the resident memory (for timings.json, as the wall clock: no result reads them).
    let per_day = (opts.strategies.len() as u64 * u64::from(cfg.experiment.slots_per_day())).max(1);
    let along = std::sync::Mutex::new(Vec::new());
    let progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
        if done.is_multiple_of(per_day) {
            let (rss_mb, _) = resident_mb().unwrap_or((f64::NAN, f64::NAN));
            let day =
                serde_json::json!({ "days": done / per_day, "wall_s": wall.elapsed().as_secs_f64(), "rss_mb": rss_mb });
            along.lock().expect("the day figures").push(day);
        }
    };
    // At each midnight both robots have reached: each robot's map's heap bytes (the run's
    // end's from the results), for timings.json beside the resident memory.
    let maps = MapsAlong::default();
    let results = simulate(cfg, &world, &activity, out, (opts, every), resumed, (&progress, &maps))?;
    bar.finish_and_clear();
    let run_s = wall.elapsed().as_secs_f64();

    let analysis = Analysis::new(&results, cfg, &world.file.office.name);
    let plots = crate::plots::run_plots(&results, &analysis, cfg, &world, &activity, out)?;
    let title = format!(
        "{}: {} day{}, seed {}",
        world.file.office.name,
        cfg.experiment.days,
        if cfg.experiment.days == 1 { "" } else { "s" },
        cfg.experiment.seed
    );
    analysis.write(out, &title, &plots).with_context(|| format!("{}: cannot write the report", out.display()))?;
    if opts.logs.any() {
        // Each robot's map, side by side (their events were written as they went).
        std::thread::scope(|scope| -> Result<()> {
            let jobs: Vec<_> = results
                .iter()
                .map(|r| {
                    scope.spawn(move || -> Result<()> {
                        let tag = r.strategy.name().to_lowercase();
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
    // The run is over: its checkpoint, journal and records file go (timings.json, written last,
    // says it is whole).
    for f in [CHECKPOINT, JOURNAL, JOURNAL_PART, RECORDS] {
        let p = out.join(f);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("{}: cannot remove", p.display()))?;
        }
    }
    twin::experiment::spill::remove_spilled(out)
        .with_context(|| format!("{}: cannot remove its spilled states", out.display()))?;
    let total_s = wall.elapsed().as_secs_f64();
    let mut figures = serde_json::Map::new();
    figures.insert("experiment_s".into(), run_s.into());
    figures.insert("wall_s".into(), total_s.into());
    if let Some((_, peak)) = resident_mb() {
        figures.insert("peak_rss_mb".into(), peak.into());
    }
    // The days this process simulated, counted from its start (a resumed run's from its checkpoint).
    figures.insert("along".into(), along.into_inner().expect("the day figures").into());
    figures.insert("maps_along".into(), maps_along(maps, cfg, opts.strategies, &results).into());
    write_timings_map(out, &figures)?;
    let lines = summary_lines(&title, &analysis, &results);
    Ok(Done { figures: analysis.figures.clone(), wall_s: total_s, title, lines })
}

/// Both robots run into the logs `opts` asks for (the journal of their stream first, then the
/// MCAP log and the Rerun recording, fed as the robots go), with a checkpoint every `every`
/// slots and where a stop is agreed; from `resumed`'s, the logs given again what they took
/// before it.
fn simulate(
    cfg: &Config,
    world: &World,
    activity: &twin::world::activity::Activity,
    out: &Path,
    (opts, every): (&RunOpts, u32),
    resumed: Option<Resumed>,
    (progress, maps): (&(dyn Fn(u64, u64) + Sync), &MapsAlong),
) -> Result<Vec<twin::experiment::StrategyResult>> {
    let from = resumed.as_ref().map_or(0, |r| r.checkpoint.slot);
    let stop = opts.stop.map(|r| std::sync::Arc::new(Stop::new(r.clone(), opts.strategies.len(), from)));
    // The run's two sinks, fed as the robots go: the MCAP log and the Rerun recording.
    let mcap_path = out.join("run.mcap");
    Ok(if cfg.experiment.shared_map {
        if opts.logs.any() {
            bail!("experiment.shared_map: a run with one shared map writes no logs (give --logs none)");
        }
        if opts.strategies.len() != 2 {
            bail!("experiment.shared_map: needs both strategies");
        }
        twin::experiment::run_shared(cfg, world, activity, progress)?
    } else if opts.logs.any() {
        let records = records_file(out, resumed.as_ref())?;
        let mut mcap = open_mcap(&mcap_path, cfg, world, opts.view_stride)?;
        #[cfg(feature = "rerun")]
        let mut rrd = match opts.logs.rerun() {
            true => Some(open_rerun(&out.join("run.rrd"), cfg, world, activity, opts)?),
            false => None,
        };
        let mut event_files = crate::event_files::EventFiles::create(out, &robot_names(opts.strategies))?;
        #[cfg_attr(not(feature = "rerun"), allow(unused_mut))]
        let mut sinks: Vec<&mut dyn events::sink::EventSink> = vec![&mut mcap, &mut event_files];
        #[cfg(feature = "rerun")]
        if let Some(r) = rrd.as_mut() {
            sinks.push(r);
        }
        // The journal of the stream (for a resume) goes before the logs; a resumed run's logs are
        // given again, item by item, what they took before the checkpoint, as its journal is
        // written anew.
        let mut logs = events::sink::Fanout(sinks);
        let from = match resumed.as_ref().and_then(|r| r.journal.as_ref().map(|p| (p, r.checkpoint.items))) {
            Some((path, n)) => Some(twin::experiment::checkpoint::JournalReader::open(path, n)?),
            None => None,
        };
        let mut journal =
            Journal::create(out, from, |robot, item| events::sink::EventSink::emit(&mut logs, robot, item))?;
        let base = base_checkpoint(cfg, opts, every);
        let mut collector = Collector::new(robot_names(opts.strategies), base, out, Some(&journal), records);
        if let Some(stop) = &stop {
            journal.stop_with(stop.clone());
            collector.stop_with(stop.clone());
        }
        let events::sink::Fanout(mut sinks) = logs;
        sinks.insert(0, &mut journal);
        let resume = resumed.map(states_of).transpose()?;
        let run = Robots { cfg, world, activity, opts, progress, maps, every };
        let results = run.collected(&collector, resume, &mut events::sink::Fanout(sinks));
        // The stream is over (the robots at its end, or stopped): a checkpoint that waited for
        // the last items before it is written now.
        let settled = journal.settle_now();
        let results = stopped_whole(cfg, results, stop.as_deref(), &collector, settled.as_ref().err())?;
        settled?;
        if !journal.skipped.is_empty() {
            eprintln!("warning: no checkpoint at the slots {:?} (the stream was past them)", journal.skipped);
        }
        journal.finish()?;
        report_checkpoint_error(&collector);
        mcap.finish().map_err(|e| anyhow::anyhow!("{}: {e}", mcap_path.display()))?;
        event_files.finish()?;
        #[cfg(feature = "rerun")]
        if let Some(r) = rrd {
            r.finish()?;
        }
        results
    } else {
        let records = records_file(out, resumed.as_ref())?;
        let base = base_checkpoint(cfg, opts, every);
        let mut collector = Collector::new(robot_names(opts.strategies), base, out, None, records);
        if let Some(stop) = &stop {
            collector.stop_with(stop.clone());
        }
        let resume = resumed.map(states_of).transpose()?;
        let run = Robots { cfg, world, activity, opts, progress, maps, every };
        let results = run.collected(&collector, resume, &mut events::sink::NullSink);
        let results = stopped_whole(cfg, results, stop.as_deref(), &collector, None)?;
        report_checkpoint_error(&collector);
        results
    })
}

/// A run stopped on request whose checkpoint at the stop was written is
/// [`twin::experiment::RunError::Stopped`]; one whose checkpoint could not be written says so
/// (the checkpoint before it, if any, is intact: `--resume` goes on from there), with the error
/// of the journal that was to write it (`settle`) or of the collector.
fn stopped_whole<T>(
    cfg: &Config,
    results: Result<T>,
    stop: Option<&Stop>,
    c: &Collector,
    settle: Option<&events::sink::SinkError>,
) -> Result<T> {
    let Err(e) = results else { return results };
    let Some(&twin::experiment::RunError::Stopped { slot, .. }) = e.downcast_ref::<twin::experiment::RunError>() else {
        return Err(e);
    };
    if stop.and_then(Stop::written_at) == Some(slot) {
        return Err(e);
    }
    let why = settle
        .map(|e| e.0.clone())
        .or_else(|| c.error.lock().expect("the error").clone())
        .unwrap_or_else(|| "the stream was past it".into());
    bail!(
        "stopped on request at {}, but its checkpoint could not be written: {why} (the checkpoint before it, if any, is intact)",
        slot_clock(cfg, slot)
    )
}

/// What both branches of [`simulate`] run: the robots of `opts` in the office.
struct Robots<'a> {
    cfg: &'a Config,
    world: &'a World,
    activity: &'a twin::world::activity::Activity,
    opts: &'a RunOpts<'a>,
    progress: &'a (dyn Fn(u64, u64) + Sync),
    maps: &'a MapsAlong,
    every: u32,
}

/// Each robot's map's heap bytes at the midnights (by day), as the robots reach them.
type MapsAlong = std::sync::Mutex<std::collections::BTreeMap<u32, Vec<Option<usize>>>>;

/// `timings.json`'s `maps_along`: at each midnight every robot reached, and at the run's end,
/// the simulated day and each robot's map's heap MB (`st_mb`, `so_mb`) and their sum (`mb`).
fn maps_along(
    maps: MapsAlong,
    cfg: &Config,
    strategies: &[Strategy],
    results: &[twin::experiment::StrategyResult],
) -> Vec<serde_json::Value> {
    let mut days = maps.into_inner().expect("the maps along");
    // The run's end: the referee's figure of each map (the summary's `map_bytes`).
    let end: Vec<Option<usize>> = results.iter().map(|r| Some(r.summary.map_bytes)).collect();
    if end.len() == strategies.len() {
        days.insert(u32::try_from(cfg.experiment.days).unwrap_or(u32::MAX), end);
    }
    days.into_iter()
        .filter_map(|(day, robots)| {
            let bytes: Option<Vec<usize>> = robots.into_iter().collect();
            let bytes = bytes?;
            let mut o = serde_json::Map::new();
            o.insert("days".into(), day.into());
            for (s, b) in strategies.iter().zip(&bytes) {
                o.insert(format!("{}_mb", s.name().to_lowercase()), (*b as f64 / 1e6).into());
            }
            o.insert("mb".into(), (bytes.iter().sum::<usize>() as f64 / 1e6).into());
            Some(o.into())
        })
        .collect()
}

impl Robots<'_> {
    /// The robots run into `sink` (from the states `resume`, when given), each midnight's states
    /// offered to `collector`.
    fn collected(
        &self,
        collector: &Collector,
        resume: Option<twin::experiment::Resume>,
        sink: &mut dyn events::sink::EventSink,
    ) -> Result<Vec<twin::experiment::StrategyResult>> {
        let n = self.opts.strategies.len();
        let hook = |m: twin::experiment::Moment| {
            if let Some(b) = m.map_bytes {
                let mut maps = self.maps.lock().expect("the maps along");
                maps.entry(m.day).or_insert_with(|| vec![None; n])[m.robot] = Some(b);
            }
            collector.offer(m);
        };
        let stop = collector.stop.as_deref();
        let control = RunControl {
            checkpoint: Some(&hook),
            every_slots: self.every,
            resume,
            keep_events: false,
            stop,
            spill: Some(collector.spill_dir()),
        };
        let (cfg, world, activity) = (self.cfg, self.world, self.activity);
        let results = run_experiment_with(cfg, world, activity, self.opts.strategies, self.progress, sink, &control);
        // The last checkpoints in their file before the run's outcome is judged.
        collector.flush();
        let mut results = results?;
        // The records and scores of the days before the last midnight, from the records file
        // (the robots and the scorer kept none).
        let n = results.len();
        let (mut earlier, mut scores) = (vec![twin::experiment::DayRecords::default(); n], vec![Vec::new(); n]);
        for f in collector.frames()? {
            for (k, day) in f.robots.into_iter().enumerate().take(n) {
                earlier[k].extend(day);
            }
            for (k, s) in f.scores.into_iter().enumerate().take(n) {
                scores[k].extend(s);
            }
        }
        for ((r, e), mut s) in results.iter_mut().zip(earlier).zip(scores) {
            r.record.prepend(e);
            s.append(&mut r.scores);
            r.scores = s;
        }
        Ok(results)
    }
}

/// What a run prints when it is over: its title, its conditions, a line per day and per robot.
fn summary_lines(title: &str, analysis: &Analysis, results: &[twin::experiment::StrategyResult]) -> Vec<String> {
    let mut lines = Vec::new();
    lines.push(title.to_string());
    lines.push(analysis.conditions.line());
    for d in analysis.day_rows() {
        let pct =
            |v: Option<f64>| v.filter(|v| v.is_finite()).map_or("–".to_string(), |v| format!("{:.2} %", 100.0 * v));
        lines.push(format!(
            "day {}: error ST {} SO {} (dynamic cells ST {} SO {}), changes per tour ST {} SO {}",
            d.day,
            pct(d.st.map(|x| x.error)),
            pct(d.so.map(|x| x.error)),
            pct(d.st.map(|x| x.error_dynamic)),
            pct(d.so.map(|x| x.error_dynamic)),
            d.st.map_or("–".into(), |x| format!("{:.0}", x.changes_per_tour)),
            d.so.map_or("–".into(), |x| format!("{:.0}", x.changes_per_tour))
        ));
    }
    for r in results {
        let s = &r.summary;
        lines.push(format!(
            "{}: {} tours, {} sweeps, {} goals blocked ({} failed), {} cells observed, {} periodic; map {:.1} MB",
            r.strategy.name(),
            s.tours,
            s.sweeps,
            s.blocked,
            s.failed_goals,
            s.cells_observed,
            s.periodic_cells,
            s.map_bytes as f64 / 1e6,
        ));
    }
    lines
}

pub(crate) fn write_timings(dir: &Path, figures: &[(&str, f64)]) -> Result<()> {
    write_timings_map(dir, &figures.iter().map(|(k, v)| ((*k).to_string(), serde_json::json!(v))).collect())
}

/// This process's resident memory now and at its peak, in MB (Linux's `/proc/self/status`;
/// none where there is no such file).
pub fn resident_mb() -> Option<(f64, f64)> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb = |key: &str| -> Option<f64> {
        let line = status.lines().find(|l| l.starts_with(key))?;
        line[key.len()..].trim().trim_end_matches("kB").trim().parse::<f64>().ok()
    };
    Some((kb("VmRSS:")? / 1024.0, kb("VmHWM:")? / 1024.0))
}

/// `timings.json` of `dir`: what the wall clock and the machine said of the run.
fn write_timings_map(dir: &Path, map: &serde_json::Map<String, serde_json::Value>) -> Result<()> {
    let p = dir.join("timings.json");
    std::fs::write(&p, serde_json::to_string_pretty(map)?).with_context(|| format!("{}: cannot write", p.display()))
}

fn robot_names(strategies: &[Strategy]) -> Vec<String> {
    strategies.iter().map(|s| s.name().to_lowercase()).collect()
}

/// What every checkpoint of a run shares.
fn base_checkpoint(cfg: &Config, opts: &RunOpts, every_slots: u32) -> Checkpoint {
    Checkpoint {
        program: twin::experiment::checkpoint::PROGRAM.into(),
        config: twin::campaign::config_text(cfg),
        logs: opts.logs.name().into(),
        view_stride: opts.view_stride as u64,
        every_slots,
        slot: 0,
        day: 0,
        items: 0,
        robots: Vec::new(),
        records_len: 0,
        scores: Vec::new(),
    }
}

/// Where the robots go on from: the checkpoint's states, and the scores of the slots since the
/// last midnight (the days' before it are in the records file, read again at the end).
fn states_of(r: Resumed) -> std::io::Result<twin::experiment::Resume> {
    let n = r.checkpoint.robots.len();
    let scores: Vec<_> = r.checkpoint.scores.into_iter().take(n).collect();
    let states = r.checkpoint.robots.into_iter().map(|(_, s)| s.into_bytes()).collect::<std::io::Result<_>>()?;
    Ok(twin::experiment::Resume { slot: r.checkpoint.slot, states, scores })
}

/// The run's records file: new, or a resumed run's cut to what its checkpoint counts.
fn records_file(out: &Path, resumed: Option<&Resumed>) -> Result<RecordsFile> {
    Ok(match resumed {
        Some(r) => RecordsFile::reopen(out, r.checkpoint.records_len)?,
        None => RecordsFile::create(out)?,
    })
}

fn report_checkpoint_error(c: &Collector) {
    if let Some(e) = c.error.lock().expect("the error").as_ref() {
        eprintln!("warning: a checkpoint could not be written ({e}); the run itself is whole");
    }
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
    opts: &RunOpts,
) -> Result<viewers::rerun_sink::RerunSink> {
    use viewers::rerun_sink::{RerunRecording, RerunSink};
    let view_stride = opts.view_stride;
    let points = |fov| (view_stride > 0).then(|| sweep_points(fov, view_stride));
    let fov = cfg.robot.sensor.fov;
    let o = &world.file.office;
    let frame = viewers::blueprint::Frame {
        min: [o.min[0] as f32, o.min[1] as f32, 0.0],
        max: [o.max[0] as f32, o.max[1] as f32, o.height as f32],
    };
    let live = match opts.live {
        Some(url) => Some(viewers::live::proxy_uri(url)?),
        None => None,
    };
    let rr = RerunRecording::create(rrd_path, &frame, cfg.life.origin_ns(), live.as_ref())?;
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
