//! `twin replay RUN.mcap`: feeds a recorded run's sweeps, in order, into a fresh 4D map per robot
//! and checks, at every recorded map digest, that the replayed map is identical. Exits non-zero at
//! the first divergence, naming the event. With `--map-config FILE`, the same sweeps also go into
//! maps of other settings (order, periods, resolution), and both are scored as the robot met each
//! sweep (each map's prediction for the sweep's time against what the sweep observed): a report
//! (`report.md`, `replay.json`) compares the models offline on one recording.

use anyhow::{bail, Context, Result};
use clap::Args;
use events::mcap_log::{read_log, Entry};
use events::Event;
use std::collections::BTreeMap;
use std::path::PathBuf;
use twin::map::{FieldOfView, Map4D, MapConfig, Sweep};

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// A run's MCAP log (`run.mcap`), or with `--ros2` a ROS 2 bag in MCAP.
    pub log: PathBuf,
    /// A TOML file with a `[map]` table: replay into maps of these settings instead.
    #[arg(long)]
    pub map_config: Option<PathBuf>,
    /// The file is a ROS 2 bag (`ros2 bag record -s mcap`): depth images or point clouds.
    #[arg(long)]
    pub ros2: bool,
    /// ROS 2: the depth image topic (default: the first sensor_msgs/msg/Image).
    #[arg(long)]
    pub depth_topic: Option<String>,
    /// ROS 2: the camera info topic (default: the first sensor_msgs/msg/CameraInfo).
    #[arg(long)]
    pub info_topic: Option<String>,
    /// ROS 2: the point cloud topic (default: the first sensor_msgs/msg/PointCloud2).
    #[arg(long)]
    pub cloud_topic: Option<String>,
    /// ROS 2: the frame to map in (default: the root of the transforms).
    #[arg(long)]
    pub frame: Option<String>,
    /// Where the output goes: with `--ros2` the map, `run.mcap`, `run.rrd` and `replay.json`
    /// (default runs/ros2); with `--map-config` the comparison's `report.md` and `replay.json`
    /// (default runs/replay-<map config name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Prequential scores of one map on a recording: before each sweep is folded in, the map's
/// prediction for the sweep's time is scored on every cell the sweep observes that the map had
/// observed before.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
struct Score {
    observations: u64,
    wrong: u64,
    brier_sum: f64,
    bits_sum: f64,
}

impl Score {
    fn add(&mut self, o: &Score) {
        self.observations += o.observations;
        self.wrong += o.wrong;
        self.brier_sum += o.brier_sum;
        self.bits_sum += o.bits_sum;
    }
    fn error(&self) -> f64 {
        self.wrong as f64 / self.observations.max(1) as f64
    }
    fn brier(&self) -> f64 {
        self.brier_sum / self.observations.max(1) as f64
    }
    fn bits(&self) -> f64 {
        self.bits_sum / self.observations.max(1) as f64
    }
    fn json(&self) -> serde_json::Value {
        serde_json::json!({ "observations": self.observations, "error": self.error(), "brier": self.brier(), "bits": self.bits() })
    }
}

/// A map being replayed, with its scratch for scoring.
struct Scored {
    map: Map4D,
    pred: Vec<f32>,
    states: Vec<twin::map::CellState>,
    /// Per day.
    days: BTreeMap<i64, Score>,
}

impl Scored {
    fn new(cfg: &MapConfig) -> Result<Self> {
        let map = cfg.build()?;
        let n = map.geometry().len();
        Ok(Scored { map, pred: vec![0.5; n], states: vec![twin::map::CellState::Unknown; n], days: BTreeMap::new() })
    }

    /// Scores the map on `sweep`, then folds it in.
    fn integrate(&mut self, sweep: &Sweep, score: bool) -> Result<(), twin::map::MapError> {
        if !score {
            self.map.integrate(sweep)?;
            return Ok(());
        }
        self.map.predict(sweep.time, &mut self.pred)?;
        self.map.states(&mut self.states)?;
        let (pred, states) = (&self.pred, &self.states);
        let mut s = Score::default();
        self.map.integrate_with(sweep, |i, occupied| {
            if states[i] == twin::map::CellState::Unknown {
                return;
            }
            let p = pred[i] as f64;
            let truth = if occupied { 1.0 } else { 0.0 };
            s.observations += 1;
            s.wrong += u64::from((p >= 0.5) != occupied);
            s.brier_sum += (p - truth) * (p - truth);
            s.bits_sum -= if occupied { p } else { 1.0 - p }.log2();
        })?;
        self.days.entry(sweep.time.day()).or_default().add(&s);
        Ok(())
    }

    fn total(&self) -> Score {
        let mut t = Score::default();
        for s in self.days.values() {
            t.add(s);
        }
        t
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MapOnly {
    /// Parsed only to check the file's keys and types.
    #[allow(dead_code)]
    map: MapConfig,
}

/// The `[map]` table of a TOML file, its keys overriding those of `base` (the others stay).
fn read_map_config(p: &std::path::Path, base: &MapConfig) -> Result<MapConfig> {
    let text = std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
    let invalid = || format!("{}: invalid map config", p.display());
    // Unknown keys and wrong types, with their place in the text.
    let _: MapOnly = toml::from_str(&text).with_context(invalid)?;
    let mut over: toml::Table = toml::from_str(&text).with_context(invalid)?;
    let mut merged = toml::Table::try_from(base).with_context(invalid)?;
    if let Some(toml::Value::Table(m)) = over.remove("map") {
        twin::experiment::config::merge(&mut merged, m);
    }
    toml::Value::Table(merged).try_into().with_context(invalid)
}

pub fn replay(a: &ReplayArgs) -> Result<()> {
    if a.ros2 {
        return replay_ros2(a);
    }
    let file = a.log.display().to_string();
    let log = read_log(&a.log)?;
    let config = log
        .metadata
        .get("twin.config")
        .with_context(|| format!("{file}: no `twin.config` metadata: not a run of this program"))?;
    let recorded: MapConfig =
        serde_json::from_str(config.get("map").with_context(|| format!("{file}: `twin.config` has no map"))?)
            .with_context(|| format!("{file}: the recorded map configuration"))?;
    let fov: FieldOfView = serde_json::from_str(config.get("sensor_fov").map_or("{}", |s| s.as_str()))
        .with_context(|| format!("{file}: the recorded sensor field of view"))?;
    let other: Option<MapConfig> = match &a.map_config {
        Some(p) => {
            let m = read_map_config(p, &recorded)?;
            m.build().with_context(|| p.display().to_string())?;
            Some(m)
        }
        None => None,
    };
    let score = other.is_some();
    let wall = std::time::Instant::now();
    // Per robot: the map of the recorded settings (checked against the digests) and, with
    // --map-config, the map of the other settings; both scored when there is another.
    let mut maps: BTreeMap<String, (Scored, Option<Scored>)> = BTreeMap::new();
    let mut decoder = twin::world::SweepDecoder::new(fov);
    let (mut sweeps, mut checked) = (BTreeMap::<String, usize>::new(), 0usize);
    for (index, entry) in log.entries.iter().enumerate() {
        match entry {
            Entry::Sweep { topic, sweep, .. } => {
                let robot = topic.trim_end_matches("/sweeps").to_string();
                if !maps.contains_key(&robot) {
                    let alt = other.as_ref().map(Scored::new).transpose()?;
                    maps.insert(robot.clone(), (Scored::new(&recorded)?, alt));
                }
                let (base, alt) = maps.get_mut(&robot).expect("just inserted");
                let sweep = Sweep { time: sweep.time, origin: sweep.origin, rays: decoder.rays(sweep) };
                let at = || format!("{file}: message {index} on {topic}");
                base.integrate(&sweep, score).with_context(at)?;
                if let Some(alt) = alt {
                    alt.integrate(&sweep, score).with_context(at)?;
                }
                *sweeps.entry(robot).or_default() += 1;
            }
            Entry::Event { topic, event: Event::MapUpdated { time, digest, .. } } => {
                let robot = topic.trim_end_matches("/events").to_string();
                let got = maps.get(&robot).map(|m| m.0.map.digest());
                if got != Some(*digest) {
                    let got = got.map_or("no sweep replayed yet".to_string(), |g| format!("{g:016x}"));
                    bail!(
                        "{file}: divergence at message {index} ({topic}, map_updated at {time}): the replayed map's digest is {got}, the recorded one {digest:016x}"
                    );
                }
                checked += 1;
            }
            Entry::Event { topic, event: Event::MapDigest { time, digest, cells_observed } } => {
                let robot = topic.trim_end_matches("/events").to_string();
                let (got, cells) = maps
                    .get(&robot)
                    .map_or((recorded.build()?.digest(), 0), |m| (m.0.map.digest(), m.0.map.observed_cells()));
                if got != *digest {
                    bail!(
                        "{file}: divergence at message {index} ({topic}, map_digest at {time}): the replayed map's digest is {got:016x} with {cells} cells observed, the recorded one {digest:016x} with {cells_observed}"
                    );
                }
                checked += 1;
            }
            Entry::Event { .. } => {}
        }
    }
    for (robot, n) in &sweeps {
        let m = &maps[robot].0.map;
        println!("{robot}: {n} sweeps replayed, {} cells observed, digest {:016x}", m.observed_cells(), m.digest());
    }
    if checked == 0 {
        bail!("{file}: no map digest recorded: nothing to check the replay against");
    }
    println!("{checked} recorded map digests checked (after every sweep, at midnight and at the end): the replayed maps are identical");
    if let (Some(other), Some(p)) = (&other, &a.map_config) {
        let name = p.file_stem().map_or("other".into(), |s| s.to_string_lossy().into_owned());
        let out = a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("replay-{name}")));
        write_comparison(&out, &file, &p.display().to_string(), &recorded, other, &maps, wall.elapsed().as_secs_f64())?;
    }
    Ok(())
}

fn describe(c: &MapConfig) -> String {
    format!(
        "{} × {} × {} cells of {} m from ({}, {}, {}), periods `{}`, order {}, components `{}`",
        c.size[0],
        c.size[1],
        c.size[2],
        c.resolution,
        c.origin[0],
        c.origin[1],
        c.origin[2],
        c.periods,
        c.order,
        c.components
    )
}

/// `report.md` and `replay.json` of a replay into other map settings.
fn write_comparison(
    out: &std::path::Path,
    file: &str,
    other_file: &str,
    recorded: &MapConfig,
    other: &MapConfig,
    maps: &BTreeMap<String, (Scored, Option<Scored>)>,
    wall_s: f64,
) -> Result<()> {
    use std::fmt::Write as _;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Replay of {file} into other map settings
"
    );
    let _ = writeln!(md, "- recorded: {}", describe(recorded));
    let _ = writeln!(
        md,
        "- other ({other_file}): {}
",
        describe(other)
    );
    let _ = writeln!(
        md,
        "Scored as the robot would have met each sweep: before a sweep is folded into a map, that map's prediction for the sweep's time is scored on every cell the sweep observes and the map had observed before (error: p ≥ 0.5 against the observed state; Brier: (p − s)²; bits: −log₂ p(observed state)). The same recorded sweeps go into both maps; the recorded one is checked against the log's digests.\n"
    );
    let _ = writeln!(
        md,
        "| robot | day | observations (recorded) | error recorded | error other | Brier recorded | Brier other | bits recorded | bits other |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut json = serde_json::Map::new();
    for (robot, (base, alt)) in maps {
        let alt = alt.as_ref().expect("a map of the other settings");
        let mut days = Vec::new();
        let rows: Vec<(String, Score, Score)> = base
            .days
            .iter()
            .map(|(d, s)| ((d + 1).to_string(), *s, alt.days.get(d).copied().unwrap_or_default()))
            .chain(std::iter::once(("all".to_string(), base.total(), alt.total())))
            .collect();
        for (day, b, o) in &rows {
            let _ = writeln!(
                md,
                "| {robot} | {day} | {} | {:.3} % | {:.3} % | {:.4} | {:.4} | {:.4} | {:.4} |",
                b.observations,
                100.0 * b.error(),
                100.0 * o.error(),
                b.brier(),
                o.brier(),
                b.bits(),
                o.bits()
            );
            days.push(serde_json::json!({
                "day": day,
                "recorded": b.json(),
                "other": o.json(),
            }));
        }
        let maps_json = |m: &Map4D| {
            serde_json::json!({
                "cells_observed": m.observed_cells(),
                "cells_seen_in_both_states": m.mixed_cells(),
                "bytes": m.memory_bytes(),
                "digest": format!("{:016x}", m.digest()),
            })
        };
        json.insert(
            robot.clone(),
            serde_json::json!({ "days": days, "recorded_map": maps_json(&base.map), "other_map": maps_json(&alt.map) }),
        );
    }
    let _ = writeln!(
        md,
        "
| robot | map | cells observed | seen in both states | memory (MB) |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|---:|");
    for (robot, (base, alt)) in maps {
        for (name, m) in [("recorded", &base.map), ("other", &alt.as_ref().expect("other").map)] {
            let _ = writeln!(
                md,
                "| {robot} | {name} | {} | {} | {:.1} |",
                m.observed_cells(),
                m.mixed_cells(),
                m.memory_bytes() as f64 / 1e6
            );
        }
    }
    let _ = writeln!(md, "\nThe replay's wall time is in `timings.json`.");
    let report = serde_json::json!({
        "file": file,
        "recorded": recorded,
        "other": other,
        "robots": json,
    });
    let timings = out.join("timings.json");
    std::fs::write(&timings, serde_json::to_string_pretty(&serde_json::json!({ "wall_s": wall_s }))?)
        .with_context(|| format!("{}: cannot write", timings.display()))?;
    std::fs::write(out.join("report.md"), &md).with_context(|| format!("{}: cannot write", out.display()))?;
    std::fs::write(out.join("replay.json"), serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("{}: cannot write", out.display()))?;
    for (robot, (base, alt)) in maps {
        let (b, o) = (base.total(), alt.as_ref().expect("other").total());
        println!(
            "{robot}: error {:.3} % (recorded settings) vs {:.3} % (other), Brier {:.4} vs {:.4}, {:.4} vs {:.4} bits per observation",
            100.0 * b.error(),
            100.0 * o.error(),
            b.brier(),
            o.brier(),
            b.bits(),
            o.bits()
        );
    }
    println!("comparison in {}", out.join("report.md").display());
    Ok(())
}

/// What a ROS 2 replay read and built (`replay.json`).
#[derive(serde::Serialize)]
struct Ros2Report {
    file: String,
    target_frame: String,
    messages_per_topic: BTreeMap<String, u64>,
    sweeps_integrated: usize,
    points_used: u64,
    points_dropped: u64,
    rays_outside_grid: u64,
    cells_observed: usize,
    cells_occupied: usize,
    map: MapConfig,
}

/// `twin replay --ros2 BAG.mcap`: every depth frame or cloud into a fresh 4D map.
fn replay_ros2(a: &ReplayArgs) -> Result<()> {
    use events::ros2::{read_bag, Topics};
    let file = a.log.display().to_string();
    let topics = Topics {
        depth: a.depth_topic.clone(),
        camera_info: a.info_topic.clone(),
        cloud: a.cloud_topic.clone(),
        target_frame: a.frame.clone(),
    };
    let bag = read_bag(&a.log, &topics)?;
    if bag.frames.is_empty() {
        bail!("{file}: no depth frame or point cloud to replay");
    }
    // The map: the configured one, or a 5 cm grid around everything seen.
    let map_cfg = match &a.map_config {
        Some(p) => read_map_config(p, &MapConfig::default())?,
        None => {
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for f in &bag.frames {
                for p in f.points.iter().chain(std::iter::once(&f.origin)) {
                    for i in 0..3 {
                        lo[i] = lo[i].min(p[i]);
                        hi[i] = hi[i].max(p[i]);
                    }
                }
            }
            let res = 0.05;
            let origin = lo.map(|v| (v / res).floor() * res - res);
            let size = [0, 1, 2].map(|i| (((hi[i] - origin[i]) / res).ceil() as u32 + 2).min(4096));
            MapConfig { origin, size, resolution: res, ..MapConfig::default() }
        }
    };
    let mut map = map_cfg.build().with_context(|| format!("{file}: the map for the replay"))?;
    let t0 = bag.frames[0].stamp_ns;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("runs/ros2"));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    // The outputs: run.mcap (the events, Foxglove's point clouds and map) and run.rrd, two sinks.
    let mcap_path = out.join("run.mcap");
    let log = events::mcap_log::McapLog::create(&mcap_path)?;
    let mut mcap = viewers::mcap_sink::McapSink::new(log, [0.0; 3], None);
    let rrd_path = out.join("run.rrd");
    let rr = viewers::rerun_sink::RerunRecording::create(&rrd_path).map_err(anyhow::Error::msg)?;
    let mut rrd = viewers::rerun_sink::RerunSink::new(rr, 60_000, None);
    let (mut used, mut dropped, mut outside) = (0u64, 0u64, 0u64);
    let mut last = twin::kernel::SimTime(0);
    use events::sink::{Emitted, EventSink, Fanout};
    let fail = |e: events::sink::SinkError| anyhow::anyhow!("{}: {e}", out.display());
    for (k, f) in bag.frames.iter().enumerate() {
        let time = twin::kernel::SimTime((f.stamp_ns - t0).max(0) / 1_000_000);
        last = time;
        let rays: Vec<twin::map::Ray> =
            f.points.iter().map(|p| twin::map::Ray { end: p.map(|v| v as f32), hit: true }).collect();
        let stats = map.integrate(&Sweep { time, origin: f.origin, rays })?;
        used += f.points.len() as u64 - stats.dropped_nonfinite - stats.end_outside - stats.missed;
        dropped += f.dropped + stats.dropped_nonfinite;
        outside += stats.end_outside + stats.missed;
        let position = [f.origin[0], f.origin[1]];
        let n = f.points.len();
        let mut sinks = Fanout(vec![&mut mcap, &mut rrd]);
        sinks
            .emit("ros2", Emitted::Event(Event::SweepTaken { time, goal: k, position, rays: n, hits: n }))
            .map_err(fail)?;
        let digest = map.digest();
        sinks.emit("ros2", Emitted::Event(Event::MapUpdated { time, stats, digest })).map_err(fail)?;
        // The frame's points for the viewers (one in ten).
        let pts: Vec<[f32; 3]> = f.points.iter().step_by(10).map(|p| p.map(|v| v as f32)).collect();
        mcap.point_cloud("ros2", time, &pts).map_err(fail)?;
        rrd.points("ros2", time, &pts).map_err(anyhow::Error::msg)?;
    }
    let (digest, cells_observed) = (map.digest(), map.observed_cells() as u64);
    let cells = map.occupied_cells(last);
    let geom = *map.geometry();
    let centres: Vec<([f64; 3], bool)> = cells.iter().map(|(c, p)| (geom.center(*c), *p)).collect();
    let mut sinks = Fanout(vec![&mut mcap, &mut rrd]);
    sinks.emit("ros2", Emitted::Event(Event::MapDigest { time: last, digest, cells_observed })).map_err(fail)?;
    sinks.emit("ros2", Emitted::MapCells { time: last, size: geom.resolution, cells: centres }).map_err(fail)?;
    mcap.finish().map_err(|e| anyhow::anyhow!("{}: {e}", mcap_path.display()))?;
    rrd.finish().map_err(|e| anyhow::anyhow!("{}: {e}", rrd_path.display()))?;
    twin::map::store::save(&map, &out.join("map.t4d"))?;
    let report = Ros2Report {
        file: file.clone(),
        target_frame: bag.target_frame.clone(),
        messages_per_topic: bag.messages_per_topic.clone(),
        sweeps_integrated: bag.frames.len(),
        points_used: used,
        points_dropped: dropped,
        rays_outside_grid: outside,
        cells_observed: map.observed_cells(),
        cells_occupied: cells.len(),
        map: map_cfg,
    };
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(out.join("replay.json"), &json).with_context(|| format!("{}: cannot write", out.display()))?;
    println!(
        "{file}: {} frames in `{}`, {} points used, {} dropped, {} cells observed, {} occupied; map, replay.json, run.mcap and run.rrd in {}",
        report.sweeps_integrated,
        report.target_frame,
        used,
        dropped,
        report.cells_observed,
        report.cells_occupied,
        out.display()
    );
    Ok(())
}
